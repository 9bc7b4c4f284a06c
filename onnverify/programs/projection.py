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

    def _structured(self, tolerance):
        """The structured CPL (see :meth:`EqualityProgramMixin._structured`): on the Laplacian
        route from the program's data alone, without building :attr:`qp`, its residuals
        recomputed by :func:`~onnverify._internal.frame_kernel.equality_residuals` (the numbers
        :func:`solvers.compute_residuals` gives on :attr:`qp`, bit for bit); the other routes
        as every equality program."""
        scene = self.scene
        if not self.affine.laplacian or scene.C.shape[0] == 0:
            return super()._structured(tolerance)
        import time

        from onnverify._internal.frame_kernel import equality_residuals
        from onnverify._internal.laplacian_solve import cg_target
        from onnverify.programs._base import qp_result, resolve_tolerance
        from solvers import Residuals

        tol = resolve_tolerance(tolerance)
        t0 = time.perf_counter()
        w, C = self.weights, scene.C
        tau = np.asarray(scene.tau, dtype=float)
        q = self._q()
        solve = self.affine.minimizer(None, q, rtol=cg_target(tol), diagonal=w)
        x, y = solve(q)
        res = Residuals(**equality_residuals(w, q, C, tau, x, y))
        lap = solve.laplacian_solver
        if lap is not None and lap.method == "pcg" and not res.is_accurate(tol):
            lap.fall_back()  # CG missed the tier: the factorization answers (inside the timing)
            x, y = solve(q)
            res = Residuals(**equality_residuals(w, q, C, tau, x, y))
        elapsed = time.perf_counter() - t0
        details = {"route": "laplacian"}
        if lap is not None:
            details["laplacian_solver"] = lap.method
            details["cg_iterations"] = lap.iterations
        details["factorization"] = lap.factorization if lap is not None else "none"
        return qp_result(self, "structured", x, y, None, tol, solve_time_s=elapsed,
                         objective=self.objective(x), details=details, residuals=res)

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

    # the QP (P = W, q, A = C, b = tau) is built on first use of program.qp: the structured
    # solver works from the same data without it (0.45 ms of a 1e4-edge CPL)
    q = edge_products(w, x_hat, "signal", "-weight*signal")
    return ProjectionProgram(
        scene=scene, weights=np.asarray(w), analysis=analysis, affine=AffineSet(scene, analysis),
        linear=q,
    )
