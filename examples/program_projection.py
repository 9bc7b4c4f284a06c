"""CPL: project the tabletop scene's edge signal onto its cycle constraints C x = tau.

Run: python examples/program_projection.py
"""

from pathlib import Path

import numpy as np

import onnverify as ov

scene = ov.Scene.from_file(Path(__file__).parent / "scenes" / "tabletop.json")
program = ov.build_projection(scene)
print(scene)
print("violation before:", np.linalg.norm(scene.C @ scene.x_hat - scene.tau))
for backend in ("structured", "direct", "osqp", "proxsuite", "cvxpy"):
    result = ov.solve(program, backend=backend, tolerance="default")
    verdict = f"{'accurate' if result.accurate else 'inaccurate'} ({result.status.name})"
    print(f"{backend:>10}: {verdict:<24} objective={result.objective:.12f} "
          f"violation={np.linalg.norm(scene.C @ result.x - scene.tau):.2e}")
exact = program.closed_form()
print("max |structured - closed form|:", np.abs(ov.solve(program, backend="structured").x - exact).max())
