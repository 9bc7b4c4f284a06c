"""The cycle-constraint projection layer (CPL): ``min 1/2 ||x - x_hat||_W^2  s.t.  C x = tau``
(section "Core Mathematical Framework", eq:contextual_constraint)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify._internal.program_affine import AffineSet
from onnverify._internal.program_constraints import ConstraintAnalysis, analyze_constraints
from onnverify.programs._base import EqualityProgramMixin

__all__ = ["ProjectionProgram", "build_projection"]


@dataclass(frozen=True, eq=False)
class ProjectionProgram(EqualityProgramMixin):
    """CPL as a QP: ``P = W``, ``q = -W x_hat``, ``A = C``, ``b = tau``.

    Attributes:
        scene: the scene it came from.
        weights: the diagonal of ``W`` (default the scene's edge weights).
        qp: the :class:`solvers.QP`.
        analysis: rank of ``C`` and whether it spans the cycle space (then the structured
            solver needs only a grounded graph-Laplacian solve).
    """

    scene: Any
    weights: np.ndarray
    qp: Any
    analysis: ConstraintAnalysis
    affine: AffineSet
    kind: str = "projection"

    def _hessian_diagonal(self) -> np.ndarray:
        """``qp.P = W = diag(weights)`` (built so by :func:`build_projection`)."""
        return self.weights

    def objective(self, x: np.ndarray) -> float:
        """``1/2 ||x - x_hat||_W^2``."""
        r = np.asarray(x) - self.scene.x_hat
        return float(0.5 * np.sum(self.weights * r * r))

    def closed_form(self) -> np.ndarray:
        """``x_hat - W^-1 C'(C W^-1 C')^-1 (C x_hat - tau)``, densely (small scenes, tests)."""
        C = self.scene.C.toarray()
        winv = 1.0 / self.weights
        S = (C * winv) @ C.T
        y = np.linalg.solve(S, C @ self.scene.x_hat - self.scene.tau)
        return self.scene.x_hat - winv * (C.T @ y)

    def project(self, v: np.ndarray) -> np.ndarray:
        """Return the ``W``-projection of any edge signal ``v`` onto ``{Cx = tau}``."""
        return self.affine.projector(self.weights)(np.asarray(v, dtype=float))[0]


def build_projection(scene, *, weights: np.ndarray | None = None) -> ProjectionProgram:
    """Build the CPL program ``min 1/2 ||x - x_hat||_W^2  s.t.  C x = tau``.

    Args:
        scene: the scene (``x_hat``, ``C``, ``tau``, ``edge_weights``).
        weights: diagonal of ``W``; default ``scene.edge_weights``.

    Raises:
        ConnectivityError: the graph is disconnected (names the components).
        ConstraintError: ``C`` is rank-deficient or ``tau`` inconsistent (names the rows).
    """
    from solvers import QP

    from onnverify._internal.scene_validate import as_float_array, check_positive

    scene.require_connected(program="build_projection")
    w = scene.edge_weights if weights is None else as_float_array(weights, "weights", (scene.n_edges,))
    check_positive(w, "weights")
    analysis = analyze_constraints(scene, program="build_projection")
    from onnverify.programs._base import edge_products, task_for

    w = np.asarray(w, dtype=float)
    x_hat = np.asarray(scene.x_hat)
    if weights is None:
        with np.errstate(over="ignore", invalid="ignore"):
            fidelity = float(np.sum(0.5 * x_hat * (w * x_hat)))
        if not np.isfinite(fidelity):
            task_for(scene, None)  # names the edge whose fidelity term w*x_hat^2/2 overflows

    # W as a canonical diagonal CSC straight from the weights (no DIA -> CSR -> CSC round trip);
    # writable (the QP then copies it: native solvers such as ProxSuite refuse read-only
    # buffers). C goes in as the scene's frozen CSR: adopted, never converted on the
    # structured path.
    n = w.size
    P = sp.csc_matrix((w, np.arange(n), np.arange(n + 1)), shape=(n, n), copy=True)
    P.has_canonical_format = True
    qp = QP(P=P, q=edge_products(w, x_hat, "signal", "-weight*signal"), A=scene.C, b=scene.tau)
    return ProjectionProgram(
        scene=scene, weights=np.asarray(w), qp=qp, analysis=analysis, affine=AffineSet(scene, analysis)
    )
