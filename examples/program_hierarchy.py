"""Theorem 6: the paper's hierarchy (consensus, then connection, then context) on the tabletop
scene, and the null space each level leaves.

Run: python examples/program_hierarchy.py
"""

from pathlib import Path

import onnverify as ov

scene = ov.Scene.from_file(Path(__file__).parent / "scenes" / "tabletop.json")
for constrained in (True, False):
    program = ov.build_paper_hierarchy(scene, constrained=constrained)
    result = ov.solve(program, backend="structured")
    print(f"S_0 = {'{Cx = tau}' if constrained else 'R^m'} (rank tolerance {program.rank_tolerance:g}):")
    for level in result.details["levels"]:
        print(f"  {level.name:>10}: objective {level.objective:.6g}, rank {level.rank}, "
              f"null space left {level.nullspace_dim}")
    check = ov.solve(program, backend="osqp")
    print(f"  accurate: structured {result.accurate}, osqp {check.accurate}")
