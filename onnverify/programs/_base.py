"""What every program shares: the quadratic task energy, the result type, and the rule that
accuracy is decided from residuals recomputed from the program's own data."""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import scipy.sparse as sp

from onnverify.errors import InvalidValueError, ShapeError

__all__ = [
    "DEFAULT_BACKEND",
    "Program",
    "ProgramResiduals",
    "ProgramResult",
    "QuadraticTask",
    "residual_dict",
    "resolve_tolerance",
    "task_for",
]

#: The backend ``ov.solve`` and ``onnverify solve`` use when none is named: the program's own
#: method (Laplacian-based projection, exact dual root of the l2 penalty, gauge-anchored KKT
#: of the CCL, closed-form hierarchy levels). It exploits the scene's graph structure that a
#: generic QP backend cannot see, is exact where a first-order method is approximate, and has
#: no optional dependency; a program without one (the l1 penalty, a plain QP) names its own
#: :attr:`Program.default_backend` (``"direct"``, our sparse KKT solver).
DEFAULT_BACKEND = "structured"


def resolve_tolerance(tolerance: Any):
    """The :class:`solvers.Tolerance` of ``tolerance``: :meth:`solvers.Tolerance.coerce` (a tier
    name ``"low"``/``"default"``/``"high"``, a positive number, or a ``Tolerance``)."""
    from solvers.tolerance import Tolerance

    return Tolerance.coerce(tolerance)


@runtime_checkable
class Program(Protocol):
    """What every ONN program built by ``onnverify.build_*`` implements; :func:`onnverify.solve`
    dispatches through it (never on ``kind``).

    Attributes:
        scene: the scene the program was built from.
        kind: a display name (``"projection"``, ``"consensus"``, ``"connection"``,
            ``"penalty"``, ``"hierarchy"``); informational only.
        default_backend: the backend used when none is named (:data:`DEFAULT_BACKEND` where
            the program has its own method).
    """

    scene: Any
    kind: str

    @property
    def default_backend(self) -> str:
        """The backend used when none is named."""

    def solve(self, backend: str | None = None, *, tolerance: Any = "default",
              max_iter: int | None = None, time_limit_s: float | None = None,
              options: dict[str, Any] | None = None) -> ProgramResult:
        """Solve the program and return its :class:`ProgramResult`."""


def solve_options(max_iter: int | None, time_limit_s: float | None,
                  options: dict[str, Any] | None) -> dict[str, Any]:
    """The keywords passed on to :func:`solvers.solve` (only those given)."""
    kw: dict[str, Any] = {}
    if max_iter is not None:
        kw["max_iter"] = max_iter
    if time_limit_s is not None:
        kw["time_limit_s"] = time_limit_s
    if options is not None:
        kw["options"] = options
    return kw


class QPProgramMixin:
    """:meth:`solve` for a program that has a :class:`solvers.QP` (``.qp``), its own method
    (``_structured(tol)``) and a map from a QP solution back to its variables
    (``_invert(solution, tol)``). A program whose backends differ (the l2 penalty) overrides
    ``_solve_backend``."""

    @property
    def default_backend(self) -> str:
        """:data:`DEFAULT_BACKEND`: this program has its own method."""
        return DEFAULT_BACKEND

    def solve(self, backend: str | None = None, *, tolerance: Any = "default",
              max_iter: int | None = None, time_limit_s: float | None = None,
              options: dict[str, Any] | None = None) -> ProgramResult:
        """Solve this program; see :func:`onnverify.solve` (``backend=None``: the
        :attr:`default_backend`)."""
        tol = resolve_tolerance(tolerance)
        backend = self.default_backend if backend is None else backend
        if backend == "structured":
            return self._structured(tol)
        return self._solve_backend(backend, tol, solve_options(max_iter, time_limit_s, options))

    def _solve_backend(self, backend: str, tol, kw: dict[str, Any]) -> ProgramResult:
        from solvers import solve as qp_solve

        solution = qp_solve(self.qp, backend, tolerance=tol, **kw)
        return self._invert(solution, tol)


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


_QP_BOUNDS: dict[str, str] = {
    "primal_rel": "primal", "stationarity_rel": "dual", "dual_sign_rel": "dual",
    "complementarity_rel": "gap", "gap_rel": "gap",
}


class ProgramResiduals(Mapping):
    """The residuals of a :class:`ProgramResult`, recomputed from the program's data: a
    read-only mapping ``name -> float`` with the :class:`solvers.Residuals` methods
    (:meth:`is_accurate`, :meth:`worst`, :meth:`summary`) and attribute access
    (``r.primal_rel``), so that code written for a ``Solution`` reads a program's residuals
    the same way (``solvers.solution.ResidualsLike``).

    ``bounds`` maps each residual that decides accuracy to the :class:`solvers.Tolerance`
    component it must meet (``"primal"``, ``"dual"`` or ``"gap"``); the others (the penalty's
    ``nu``, ``violation``) are reported, never judged. ``qp`` is the :class:`solvers.Residuals`
    when the program was judged on its QP, else ``None``.
    """

    __slots__ = ("_values", "_bounds", "qp")

    def __init__(self, values: Mapping[str, float], bounds: Mapping[str, str] | None = None,
                 qp: Any = None) -> None:
        self._values = {str(k): float(v) for k, v in values.items()}
        self._bounds = dict(_QP_BOUNDS if bounds is None else bounds)
        self.qp = qp

    @classmethod
    def from_qp(cls, res: Any) -> ProgramResiduals:
        """The ten residuals of a :class:`solvers.Residuals`, judged as it judges them."""
        return cls(residual_dict(res), _QP_BOUNDS, qp=res)

    def __getitem__(self, key: str) -> float:
        return self._values[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._values)

    def __len__(self) -> int:
        return len(self._values)

    def __getattr__(self, name: str) -> float:
        try:
            return object.__getattribute__(self, "_values")[name]
        except KeyError:
            raise AttributeError(f"ProgramResiduals has no residual {name!r} "
                                 f"(it has {', '.join(self._values)})") from None

    @property
    def bounds(self) -> dict[str, str]:
        """The residuals judged, each with its tolerance component."""
        return dict(self._bounds)

    def is_accurate(self, tolerance: Any = "default") -> bool:
        """Whether every judged residual meets its component of ``tolerance``; NaN fails."""
        tol = resolve_tolerance(tolerance)
        return bool(all(self._values.get(k, float("nan")) <= getattr(tol, part)
                        for k, part in self._bounds.items()))

    def worst(self, tolerance: Any = "default") -> tuple[str, float]:
        """The judged residual furthest above its bound, ``(name, residual / bound)``."""
        tol = resolve_tolerance(tolerance)
        ratios = {k.removesuffix("_rel"): self._values.get(k, float("nan")) / getattr(tol, part)
                  for k, part in self._bounds.items()}
        if not ratios:
            return "none", 0.0
        name = max(ratios, key=lambda k: np.nan_to_num(ratios[k], nan=np.inf))
        return name, float(ratios[name])

    def summary(self) -> str:
        """One line with the relative residuals."""
        return " ".join(f"{k.removesuffix('_rel')}={v:.2e}" for k, v in self._values.items()
                        if k.endswith("_rel")) or "none"

    def __repr__(self) -> str:
        return f"ProgramResiduals({self.summary()})"


@dataclass(frozen=True, eq=False)
class ProgramResult:
    """The answer to one program (``solvers.solution.SolveResult``: the attributes of a
    :class:`solvers.Solution` with the same types, plus the program's own).

    Attributes:
        program: the program solved (which knows its scene).
        backend: ``"structured"`` (our own method) or the :mod:`solvers` backend name.
        x: edge signal (``(m,)``) for edge programs, else ``None``.
        f: node variables ``(n, d)`` for the connection program, else ``None``.
        solution: the :class:`solvers.Solution`, or ``None`` for a structured method.
        accurate: whether the residuals recomputed from the program's data meet ``tolerance``
            (and, for a backend, whether its status is OPTIMAL); never the backend's flag alone.
        residuals: a :class:`ProgramResiduals` (absolute and relative, infinity norms); empty
            when there is no point.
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
    residuals: ProgramResiduals
    objective: float
    tolerance: Any
    multipliers: np.ndarray | None = None
    solve_time_s: float = 0.0
    details: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.residuals, ProgramResiduals):
            object.__setattr__(self, "residuals", ProgramResiduals(self.residuals))

    @property
    def status(self):
        """A :class:`solvers.Status`: OPTIMAL when ``accurate``; else the backend's status when
        it is not OPTIMAL (an infeasibility, a budget, no point), else INACCURATE."""
        from solvers import Status

        if self.accurate:
            return Status.OPTIMAL
        if self.solution is not None and self.solution.status is not Status.OPTIMAL:
            return self.solution.status
        return Status.INACCURATE

    @property
    def native_status(self) -> Any:
        """The backend's own status (``solution.native_status``); ``None`` for a structured
        method."""
        return None if self.solution is None else self.solution.native_status

    def check_accurate(self) -> ProgramResult:
        """Return ``self`` if accurate, else raise :class:`onnverify.programs.NotAccurate` naming the
        backend, the status and the worst residual against the tolerance."""
        if not self.accurate:
            from solvers.solution import NotAccurate

            raise NotAccurate(self)
        return self

    def __repr__(self) -> str:
        worst = max(
            (v for k, v in self.residuals.items() if k.endswith("_rel")), default=float("nan")
        )
        return (
            f"ProgramResult(kind={getattr(self.program, 'kind', '?')!r}, backend={self.backend!r}, "
            f"status={self.status.name}, accurate={self.accurate}, objective={self.objective:.10g}, "
            f"worst_rel_residual={worst:.3g})"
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
        residuals=ProgramResiduals.from_qp(res), objective=float(objective), tolerance=tol,
        multipliers=None if y is None else np.asarray(y), solve_time_s=solve_time_s,
        details=dict(details or {}),
    )


class EqualityProgramMixin(QPProgramMixin):
    """Shared by the projection and consensus programs: ``min 1/2 x'Px + c'x  s.t.  Cx = tau``.

    Subclasses provide ``scene``, ``qp``, ``affine`` (an ``AffineSet``) and ``objective``.
    """

    def _structured(self, tolerance):
        """Our own method: the grounded-Laplacian route when ``C`` spans the cycle space, else
        one KKT factorization. On small-world graphs the Laplacian system is first tried by CG
        to ``1e-3`` of the tier; the answer is accepted only when the residuals recomputed from
        the program's data meet the tier, otherwise the factorization answers (both inside the
        timing).

        The hooks: :meth:`_linear_term` and :meth:`_hessian` (``q`` and ``P``, by default
        ``qp.q`` and ``qp.P``), :meth:`_hessian_diagonal` and :meth:`_hessian_factors` (what the
        program knows of ``P``), and :meth:`_data_residuals` (the residuals from the program's
        data without its QP, or ``None``: then they are recomputed on ``qp``)."""
        import time

        from onnverify._internal.laplacian_solve import cg_target
        from solvers import compute_residuals

        tol = resolve_tolerance(tolerance)
        t0 = time.perf_counter()
        q = self._linear_term()
        solve = self.affine.minimizer(self._hessian(), q, rtol=cg_target(tol),
                                      factors=self._hessian_factors(),
                                      diagonal=self._hessian_diagonal(), cold=True)
        x, y = solve(q)
        checked = self._data_residuals(q, x, y)
        lap = solve.laplacian_solver
        if lap is not None and lap.method == "pcg":
            if checked is None:
                checked = compute_residuals(self.qp, x, y)
            if not checked.is_accurate(tol):
                lap.fall_back()  # CG missed the tier: the factorization answers (inside the timing)
                x, y = solve(q)
                checked = self._data_residuals(q, x, y)
        elapsed = time.perf_counter() - t0
        details = {"route": "laplacian" if self.affine.laplacian else "kkt"}
        if lap is not None:
            details["laplacian_solver"] = lap.method
            details["cg_iterations"] = lap.iterations
        # the factorization that answered: spd_factor's choice (CHOLMOD or QDLDL, SuperLU on a
        # zero pivot), "none" when CG alone did, SuperLU's LU on the KKT route
        details["factorization"] = (lap.factorization if lap is not None
                                    else "none" if self.affine.laplacian else "superlu")
        return qp_result(self, "structured", x, y, None, tol, solve_time_s=elapsed,
                         objective=self.objective(x), details=details, residuals=checked)

    def _linear_term(self) -> np.ndarray:
        """``q`` of the program's QP (by default read off :attr:`qp`)."""
        return np.asarray(self.qp.q)

    def _hessian(self) -> sp.sparray | None:
        """``P`` of the program's QP (by default :attr:`qp`'s); ``None`` where the minimizer
        needs only :meth:`_hessian_diagonal`."""
        return self.qp.P

    def _data_residuals(self, q: np.ndarray, x: np.ndarray, y: np.ndarray):
        """The :class:`solvers.Residuals` of ``(x, y)`` recomputed from the program's own data
        (the numbers :func:`solvers.compute_residuals` gives on :attr:`qp`) where the program
        can do so without building its QP, else ``None``."""
        return None

    def _hessian_diagonal(self) -> np.ndarray | None:
        """The diagonal of ``qp.P`` when the program knows ``qp.P`` is that diagonal matrix
        (the CPL's ``W``), else ``None`` (then it is read off ``qp.P`` where needed)."""
        return None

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
