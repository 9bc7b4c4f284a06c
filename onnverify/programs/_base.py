"""What every program shares: the quadratic task energy, the result type, and the rule that
accuracy is decided from residuals recomputed from the program's own data."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify.errors import InvalidValueError, ShapeError

__all__ = ["ProgramResult", "QuadraticTask", "residual_dict", "resolve_tolerance", "task_for"]


def resolve_tolerance(tolerance: Any):
    """Return the :class:`solvers.Tolerance` of a tier name (``"low"``, ``"default"``,
    ``"high"``) or pass a ``solvers.Tolerance`` through."""
    from solvers.tolerance import resolve_tolerance as _resolve

    return _resolve(tolerance)


@dataclass(frozen=True, eq=False)
class QuadraticTask:
    """The task energy ``L(x) = 1/2 x'Qx + c'x + const`` (def:energy_operator).

    ``Q`` is symmetric positive definite for Theorem 1's ``mu > 0``. The default task of a scene
    is ``L(x) = 1/2 ||x - x_hat||_W^2``: ``Q = W``, ``c = -W x_hat``, ``const = 1/2 x_hat'W x_hat``.
    """

    Q: sp.csr_array
    c: np.ndarray
    const: float = 0.0
    name: str = "quadratic"

    def __post_init__(self) -> None:
        Q = sp.csr_array(self.Q, dtype=float)
        n = Q.shape[0]
        if Q.shape != (n, n):
            raise ShapeError(f"task.Q: expected a square matrix, got {Q.shape}", field="task.Q")
        c = np.asarray(self.c, dtype=float)
        if c.shape != (n,):
            raise ShapeError(f"task.c: expected shape ({n},), got {c.shape}", field="task.c")
        if not (np.all(np.isfinite(Q.data)) and np.all(np.isfinite(c))):
            raise InvalidValueError("task: Q and c must be finite", field="task")
        object.__setattr__(self, "Q", Q)
        object.__setattr__(self, "c", c)

    def value(self, x: np.ndarray) -> float:
        return float(0.5 * x @ (self.Q @ x) + self.c @ x + self.const)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self.Q @ x + self.c

    @property
    def is_diagonal(self) -> bool:
        Q = sp.coo_array(self.Q)
        return bool(np.all(Q.row == Q.col))

    def curvature(self) -> tuple[float, float, str]:
        """Return ``(L, mu, method)``: the largest and smallest eigenvalue of ``Q``, i.e. the
        smoothness and strong-convexity constants of the task (def:energy_operator)."""
        n = self.Q.shape[0]
        if self.is_diagonal:
            d = self.Q.diagonal()
            return float(d.max()), float(d.min()), "diagonal"
        if n <= 1500:
            ev = np.linalg.eigvalsh(self.Q.toarray())
            return float(ev[-1]), float(ev[0]), "dense"
        import scipy.sparse.linalg as spla

        hi = spla.eigsh(self.Q, k=1, which="LA", return_eigenvectors=False, tol=1e-10)[0]
        lo = spla.eigsh(self.Q, k=1, sigma=0, which="LM", return_eigenvectors=False, tol=1e-10)[0]
        return float(hi), float(lo), "lanczos"


def edge_products(w: np.ndarray, v: np.ndarray, source: str, what: str) -> np.ndarray:
    """``-w * v`` for per-edge weights ``w`` and values ``v`` (the linear term of a scene's QP),
    with an overflow named by the scene's field (``edges[2].signal``), not the QP's (``q``)."""
    with np.errstate(over="ignore", invalid="ignore"):
        out = -(w * v) if v.ndim == 1 else -(w[:, None] * v)
    finite = np.isfinite(out) if out.ndim == 1 else np.all(np.isfinite(out), axis=1)
    bad = np.flatnonzero(~finite)
    if bad.size:
        k = int(bad[0])
        raise InvalidValueError(
            f"edges[{k}].{source}: {what} overflows a float (weight {w[k]:.3g}); rescale the "
            f"{source}s or the weights",
            field=f"edges[{k}].{source}",
        )
    return out


def task_for(scene, task: QuadraticTask | None) -> QuadraticTask:
    """Return ``task``, or the scene's default ``1/2 ||x - x_hat||_W^2``."""
    if task is not None:
        if task.Q.shape[0] != scene.n_edges:
            raise ShapeError(
                f"task.Q: expected {scene.n_edges}x{scene.n_edges} (one row per edge), got {task.Q.shape}",
                field="task.Q",
            )
        return task
    w = np.asarray(scene.edge_weights, dtype=float)
    xh = np.asarray(scene.x_hat, dtype=float)
    c = edge_products(w, xh, "signal", "-weight*signal")
    with np.errstate(over="ignore", invalid="ignore"):
        terms = 0.5 * xh * (w * xh)
        const = float(np.sum(terms))
    if not np.isfinite(const):
        bad = np.flatnonzero(~np.isfinite(terms))
        k = int(bad[0]) if bad.size else int(np.argmax(np.abs(terms)))
        raise InvalidValueError(
            f"edges[{k}].signal: the fidelity term weight*signal^2/2 overflows a float "
            f"(weight {w[k]:.3g}, signal {xh[k]:.3g}); rescale the signals or weights",
            field=f"edges[{k}].signal",
        )
    return QuadraticTask(
        Q=sp.diags_array(w).tocsr(), c=c, const=const,
        name="fidelity 1/2||x - x_hat||_W^2",
    )


def residual_dict(res) -> dict[str, float]:
    """Flatten a :class:`solvers.Residuals` into a plain dict of floats."""
    names = (
        "primal_abs", "primal_rel", "stationarity_abs", "stationarity_rel", "dual_sign_abs",
        "dual_sign_rel", "complementarity_abs", "complementarity_rel", "gap_abs", "gap_rel",
    )
    return {n: float(getattr(res, n)) for n in names}


@dataclass(frozen=True, eq=False)
class ProgramResult:
    """The answer to one program.

    Attributes:
        program: the program solved (which knows its scene).
        backend: ``"structured"`` (our own method) or the :mod:`solvers` backend name.
        x: edge signal (``(m,)``) for edge programs, else ``None``.
        f: node variables ``(n, d)`` for the connection program, else ``None``.
        solution: the :class:`solvers.Solution`, or ``None`` for a structured method.
        accurate: whether the residuals recomputed from the program's data meet ``tolerance``
            (and, for a backend, whether its status is OPTIMAL); never the backend's flag alone.
        residuals: the recomputed residuals by name (absolute and relative, infinity norms).
        objective: the program's objective at the answer, in the paper's form.
        tolerance: the :class:`solvers.Tolerance` judged against.
        multipliers: multipliers of the program's equality constraints (``C x = tau`` or
            ``A f = a``), sign ``grad + C'y = 0``.
        solve_time_s: wall time of the solve in seconds.
        details: program-specific extras (penalty ``nu``, hierarchy levels, ...).
    """

    program: Any
    backend: str
    x: np.ndarray | None
    f: np.ndarray | None
    solution: Any
    accurate: bool
    residuals: dict[str, float]
    objective: float
    tolerance: Any
    multipliers: np.ndarray | None = None
    solve_time_s: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)

    @property
    def status(self) -> str:
        """``"accurate"`` or ``"inaccurate"``, plus the backend status when there is one."""
        base = "accurate" if self.accurate else "inaccurate"
        if self.solution is not None:
            return f"{base} ({self.solution.status.name})"
        return base

    def __repr__(self) -> str:
        worst = max(
            (v for k, v in self.residuals.items() if k.endswith("_rel")), default=float("nan")
        )
        return (
            f"ProgramResult(kind={getattr(self.program, 'kind', '?')!r}, backend={self.backend!r}, "
            f"status={self.status!r}, objective={self.objective:.10g}, worst_rel_residual={worst:.3g})"
        )


def no_point_result(program, solution, tolerance) -> ProgramResult:
    """The inaccurate :class:`ProgramResult` of a backend that returned no point."""
    return ProgramResult(
        program=program, backend=solution.backend, x=None, f=None, solution=solution,
        accurate=False, residuals={}, objective=float("nan"),
        tolerance=resolve_tolerance(tolerance),
        solve_time_s=solution.setup_time_s + solution.solve_time_s,
    )


def qp_result(program, backend: str, x, y, solution, tolerance, *, solve_time_s: float,
              objective: float, f=None, details: dict | None = None, z=None, z_box=None,
              vector=None, residuals=None) -> ProgramResult:
    """Build a :class:`ProgramResult` whose residuals are recomputed on ``program.qp`` (or are
    ``residuals``, when the caller already computed them there, at this very point)."""
    from solvers import Status, compute_residuals

    tol = resolve_tolerance(tolerance)
    if vector is None:
        vector = x if f is None else np.asarray(f).reshape(-1)
    vec = np.asarray(vector, dtype=float)
    # ``residuals``: those the caller already computed from program.qp at this very point
    res = compute_residuals(program.qp, vec, y, z, z_box) if residuals is None else residuals
    accurate = bool(res.is_accurate(tol)) and bool(np.all(np.isfinite(vec)))
    if solution is not None:
        accurate = accurate and solution.status is Status.OPTIMAL
    return ProgramResult(
        program=program, backend=backend, x=x, f=f, solution=solution, accurate=accurate,
        residuals=residual_dict(res), objective=float(objective), tolerance=tol,
        multipliers=None if y is None else np.asarray(y), solve_time_s=solve_time_s,
        details=dict(details or {}),
    )


class EqualityProgramMixin:
    """Shared by the projection and consensus programs: ``min 1/2 x'Px + c'x  s.t.  Cx = tau``.

    Subclasses provide ``scene``, ``qp``, ``affine`` (an ``AffineSet``) and ``objective``.
    """

    def _structured(self, tolerance):
        """Our own method: the grounded-Laplacian route when ``C`` spans the cycle space, else
        one KKT factorization. On small-world graphs the Laplacian system is first tried by CG
        to ``1e-3`` of the tier; the answer is accepted only when the residuals recomputed from
        ``qp`` meet the tier, otherwise the factorization answers (both inside the timing)."""
        import time

        from onnverify._internal.laplacian_solve import cg_target
        from solvers import compute_residuals

        tol = resolve_tolerance(tolerance)
        t0 = time.perf_counter()
        q = np.asarray(self.qp.q)
        solve = self.affine.minimizer(self.qp.P, q, rtol=cg_target(tol),
                                      factors=self._hessian_factors())
        x, y = solve(q)
        lap = solve.laplacian_solver
        checked = None
        if lap is not None and lap.method == "pcg":
            checked = compute_residuals(self.qp, x, y)
            if not checked.is_accurate(tol):
                lap.fall_back()
                x, y = solve(q)
                checked = None
        elapsed = time.perf_counter() - t0
        details = {"route": "laplacian" if self.affine.laplacian else "kkt"}
        if lap is not None:
            details["laplacian_solver"] = lap.method
            details["cg_iterations"] = lap.iterations
        return qp_result(self, "structured", x, y, None, tol, solve_time_s=elapsed,
                         objective=self.objective(x), details=details, residuals=checked)

    def _hessian_factors(self):
        """``(Q, K)`` with ``qp.P = Q + K K'`` when the program knows them (consensus), so that
        the reduced Hessian can be applied without being formed; ``None`` otherwise."""
        return None

    def _invert(self, solution, tolerance):
        x = solution.x
        if x is None:
            return no_point_result(self, solution, tolerance)
        return qp_result(self, solution.backend, np.asarray(x), solution.y, solution, tolerance,
                         solve_time_s=solution.setup_time_s + solution.solve_time_s,
                         objective=self.objective(np.asarray(x)))
