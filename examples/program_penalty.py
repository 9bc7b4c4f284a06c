"""Theorem 5: the exact l2 penalty on the tabletop scene, below and above the threshold rho*,
solved exactly (dual root) and through cvxpy; then a scene whose tau is not in range(C).

Run: python examples/program_penalty.py
"""

from pathlib import Path

import numpy as np

import onnverify as ov

scene = ov.Scene.from_file(Path(__file__).parent / "scenes" / "tabletop.json")
rho_star = ov.build_penalty(scene, 1.0).rho_star
print(f"rho* = ||lambda*||_2 = {rho_star:.6f}")
for factor in (0.5, 0.99, 1.01, 2.0):
    program = ov.build_penalty(scene, factor * rho_star)
    exact = ov.solve(program, backend="structured")
    conic = ov.solve(program, backend="cvxpy", tolerance="low")
    print(f"rho = {factor:4.2f} rho*: violation = {exact.details['violation']:.3e}, "
          f"|exact - cvxpy| = {np.abs(exact.x - conic.x).max():.1e}, accurate: {exact.accurate}")
l1 = ov.build_penalty(scene, 2.0 * rho_star, "l1")
print("l1 variant (osqp):", ov.solve(l1, backend="osqp", tolerance="high").status.name,
      "rho*_l1 =", round(l1.rho_star, 6))
# Contradictory constraints: the same cycle twice with different tau.
C = scene.C.toarray()
bad = scene.replace_constraints(np.vstack([C, C[:1]]), np.concatenate([scene.tau, [scene.tau[0] + 0.5]]))
program = ov.build_penalty(bad, 10.0)
lv = program.least_violation()
print(f"inconsistent tau: rho* = {program.rho_star}, least violation = {lv.violation:.4f}, "
      f"penalty violation at rho=10: {ov.solve(program, backend='structured').details['violation']:.4f}")
