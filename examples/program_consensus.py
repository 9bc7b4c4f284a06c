"""Theorem 1: the consensus energy on the tabletop scene, and the projection-consensus
iteration converging to its minimizer, with the measured per-step contraction.

Run: python examples/program_consensus.py
"""

from pathlib import Path

import numpy as np

import onnverify as ov

scene = ov.Scene.from_file(Path(__file__).parent / "scenes" / "tabletop.json")
program = ov.build_consensus(scene)
qp = ov.solve(program, backend="direct")
trace = ov.consensus_iteration(program, max_iter=2000, rtol=1e-13)
print(f"L = {trace.L:.4g}, mu = {trace.mu:.4g}, ||L1|| = {trace.norm_L1.value:.4g} "
      f"({'exact' if trace.norm_L1.exact else 'Lanczos'}), eta = {trace.eta:.4g}")
print(f"iterations: {trace.iterations}, converged: {trace.converged}")
print(f"|x_K - x*| = {np.linalg.norm(trace.x - qp.x):.2e} (x* from the direct QP backend)")
print(f"worst measured contraction: {np.nanmax(trace.error_ratios[:-5]):.6f}; "
      f"exact rate of the linear iteration on ker C: {trace.exact_rate:.6f}")
print(f"max constraint violation after step 1: {trace.violations[1:].max():.2e}")
