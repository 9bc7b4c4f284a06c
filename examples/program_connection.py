"""Theorem 2: the connection-consistency layer on the sensor network, whose cycle through the
edge s1 -> s3 has a non-trivial holonomy on purpose, and what that does to dim ker L_conn.

Run: python examples/program_connection.py
"""

from pathlib import Path

import numpy as np

import onnverify as ov

scene = ov.Scene.from_file(Path(__file__).parent / "scenes" / "sensor_network.json")
program = ov.build_connection(scene)
diag = program.diagnostics()
print(f"d = {scene.state_dim}, dim ker L_conn = {diag.kernel_dim} (the paper's proof says d)")
for e, defect in zip(diag.closing_edges, diag.holonomy_defects):
    s, t = scene.edges[e]
    print(f"  cycle closed by {scene.node_ids[s]}->{scene.node_ids[t]}: ||H - I||_F = {defect:.3e}")
print(f"gauge fixed by the anchors: {diag.gauge_fixed}; lambda_min(L_conn + A'A) = {diag.lambda_min:.4g}; "
      f"KKT condition = {diag.kkt_condition:.4g} ({diag.kkt_condition_method})")
ours = ov.solve(program, backend="structured")
ref = ov.solve(program, backend="direct")
print(f"Phi(f*) = {ours.objective:.10f}; |structured - direct| = {np.abs(ours.f - ref.f).max():.2e}")
print(f"accurate: structured {ours.accurate}, direct {ref.accurate}")
