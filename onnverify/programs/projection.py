"""The cycle-constraint projection layer (CPL): ``min 1/2 ||x - x_hat||_W^2  s.t.  C x = tau``
(section "Core Mathematical Framework", eq:contextual_constraint)."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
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
        qp: the :class:`solvers.QP`, built (and validated) on first use: the structured
            solver works from the same data (``W``, ``x_hat``, ``C``, ``tau``) without it.
        analysis: rank of ``C`` and whether it spans the cycle space (then the structured
            solver needs only a grounded graph-Laplacian solve).
        affine: the feasible set ``{x : C x = tau}`` and its solvers.
        linear: ``q = -W x_hat`` (``None``: computed from ``weights`` and the scene on use).
    """

    scene: Any
    weights: np.ndarray
    analysis: ConstraintAnalysis
    affine: AffineSet
    kind: str = "projection"
    linear: np.ndarray | None = field(default=None, repr=False)

    @cached_property
    def qp(self) -> Any:
        """The :class:`solvers.QP` ``P = W``, ``q = -W x_hat``, ``A = C``, ``b = tau``.

        ``W`` is a canonical diagonal CSC made straight from the weights (no DIA -> CSR -> CSC
        round trip); writable (the QP then copies it: native solvers such as ProxSuite refuse
        read-only buffers). ``C`` goes in as the scene's frozen CSR: adopted, never converted
        on the structured path.
        """
        from solvers import QP

        w = self.weights
        n = w.size
        P = sp.csc_matrix((w, np.arange(n), np.arange(n + 1)), shape=(n, n), copy=True)
        P.has_canonical_format = True
        return QP(P=P, q=self._q(), A=self.scene.C, b=self.scene.tau)

    def _q(self) -> np.ndarray:
        if self.linear is not None:
            return self.linear
        from onnverify.programs._base import edge_products

        return edge_products(self.weights, np.asarray(self.scene.x_hat), "signal", "-weight*signal")

    def _hessian_diagonal(self) -> np.ndarray:
        """``qp.P = W = diag(weights)`` (built so by :func:`build_projection`)."""
        return self.weights

    def _linear_term(self) -> np.ndarray:
        """``q = -W x_hat`` without building :attr:`qp`."""
        return self._q()

    def _hessian(self) -> sp.sparray | None:
        """``None`` on the Laplacian route (the minimizer needs only ``W``'s diagonal), else
        :attr:`qp`'s ``P = W``."""
        return None if self.affine.laplacian else self.qp.P

    def _data_residuals(self, q: np.ndarray, x: np.ndarray, y: np.ndarray):
        """On the Laplacian route with at least one constraint, the residuals from ``W``, ``q``,
        ``C`` and ``tau`` without building :attr:`qp`, by
        :func:`~onnverify._internal.frame_kernel.equality_residuals` (the numbers
        :func:`solvers.compute_residuals` gives on :attr:`qp`, bit for bit); else ``None``."""
        C = self.scene.C
        if not self.affine.laplacian or C.shape[0] == 0:
            return None
        from onnverify._internal.frame_kernel import equality_residuals
        from solvers import Residuals

        tau = np.asarray(self.scene.tau, dtype=float)
        return Residuals(**equality_residuals(self.weights, q, C, tau, x, y))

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
    from onnverify._internal.scene_validate import as_float_array, check_positive

    scene.require_connected(program="build_projection")
    if weights is None:  # the scene's own, checked finite and positive when it was built
        w = np.asarray(scene.edge_weights, dtype=float)
    else:
        w = as_float_array(weights, "weights", (scene.n_edges,))
        check_positive(w, "weights")
    analysis = analyze_constraints(scene, program="build_projection")
    from onnverify.programs._base import edge_products, task_for

    w = np.asarray(w, dtype=float)
    x_hat = np.asarray(scene.x_hat)
    # the QP (P = W, q, A = C, b = tau) is built on first use of program.qp: the structured
    # solver works from the same data without it (0.45 ms of a 1e4-edge CPL)
    if weights is None:
        with np.errstate(over="ignore", invalid="ignore"):
            fidelity = float(np.sum(0.5 * x_hat * (w * x_hat)))
        if not np.isfinite(fidelity):
            task_for(scene, None)  # names the edge whose fidelity term w*x_hat^2/2 overflows
        # every term w x^2 / 2 >= 0 is finite, hence every w x (|w x| <= w below |x| = 1, <= w x^2
        # above): edge_products' overflow check would find nothing
        q = -(w * x_hat)
    else:
        q = edge_products(w, x_hat, "signal", "-weight*signal")
    return ProjectionProgram(
        scene=scene, weights=np.asarray(w), analysis=analysis, affine=AffineSet(scene, analysis),
        linear=q,
    )
