"""Prepared CPL and consensus programs: factorize once, re-solve every frame.

A robot re-solves the same program at every frame: the scene graph, the constraint matrix ``C``
and the weights ``W`` stay fixed while the observations ``x_hat`` (and possibly the cycle targets
``tau``) change. :func:`prepare_projection` and :func:`prepare_consensus` build, once, what the
structured solver builds on every call, and keep it:

* Laplacian route (``C`` spans the cycle space): the QDLDL factor of the grounded Laplacian
  ``B1r' W B1r`` (CPL) or of the reduced Hessian ``B1r'(W + L1)B1r`` (consensus), and the LU of the
  closing-edge block ``M = C[:, closing]``. A frame costs one pair of triangular solves and a few
  sparse products: ``x0[closing] = M^-1 tau``, ``(B1r' P B1r) phi = B1r'(W x_hat - P x0)``,
  ``x = x0 + B1r phi``, ``y = -M^-T (P x - W x_hat)[closing]``.
* Schur route (CPL, any full-row-rank ``C``): the factor of ``C W^-1 C'``;
  ``y = (C W^-1 C')^-1 (C x_hat - tau)``, ``x = x_hat - W^-1 C'y``.
* KKT route (consensus, any full-row-rank ``C``): the LU of ``[[W + L1, C'], [C, 0]]``.

Every frame's residuals (primal ``||Cx - tau||``, stationarity ``||Px + c + C'y||``, duality gap;
relative, infinity norms, scaled exactly as :func:`solvers.compute_residuals` scales them) are
recomputed from the frame's own data, never taken from the factorization: a frame the factor
answered badly is reported ``accurate=False``, not hidden.

On the Laplacian route a frame (and each frame of a batch) runs through
:class:`onnverify._internal.frame_kernel.FrameKernel`: the same arithmetic in about twenty
compiled calls (stacked CSR products into one per-thread work buffer, the eight residual norms
in one reduction), or (the CPL with a QDLDL factor and ``M`` the identity) in sixteen: its
sparse steps (right-hand side, both triangular solves with the factor's entries, ``x``) fused
into one compiled product whose rows read what earlier rows wrote, ``C'y`` and ``Cx`` in a
second, and the frame's :class:`ProgramResult` built from a template
(``benchmarks/bench_per_frame.py``); where the optional compiled module is built
(:mod:`onnverify._internal.compiled`), those steps run in one compiled call, with the same
numbers (``details["frame_kernel"]`` says which). A frame is safe to solve from several threads
at once.

The weights are part of the factorization: to change them, prepare again (the prepared object
copies them, so later edits of the caller's array change nothing).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify.errors import InvalidValueError, ShapeError, SingularSystemError
from onnverify.programs._base import _QP_BOUNDS, ProgramResiduals, ProgramResult, resolve_tolerance

__all__ = [
    "PreparedBatch",
    "PreparedConsensus",
    "PreparedProjection",
    "prepare_consensus",
    "prepare_projection",
]


_F64 = np.dtype(float)

# A frame's result is built without the dataclass machinery (a frozen dataclass's __init__ sets
# each of its 12 fields through object.__setattr__, and ProgramResiduals re-converts its ten
# floats: ~10 us together, a fifth of a 1e3-edge frame). Only while the two classes have exactly
# the fields filled here; otherwise their constructors are used.
_RESULT_FIELDS = ("program", "backend", "x", "f", "solution", "accurate", "residuals",
                  "objective", "tolerance", "multipliers", "solve_time_s", "details")
_FAST_RESULT = (tuple(f.name for f in fields(ProgramResult)) == _RESULT_FIELDS
                and getattr(ProgramResult, "__slots__", None) is None)
_FAST_RESIDUALS = ProgramResiduals.__slots__ == ("_values", "_bounds", "qp")
_BOUNDS = dict(_QP_BOUNDS)
_new = object.__new__
_set_attribute = object.__setattr__
_perf_counter = time.perf_counter


def _residuals_record(values: dict[str, float]) -> ProgramResiduals:
    """``ProgramResiduals(values)`` for a dict of Python floats with the QP bounds."""
    if not _FAST_RESIDUALS:
        return ProgramResiduals(values)
    record = object.__new__(ProgramResiduals)
    record._values = values
    record._bounds = _BOUNDS
    record.qp = None
    return record


def _result_record(**values: Any) -> ProgramResult:
    """``ProgramResult(**values)`` (every field given, ``residuals`` a ProgramResiduals)."""
    if not _FAST_RESULT:
        return ProgramResult(**values)
    record = object.__new__(ProgramResult)
    record.__dict__.update(values)
    return record


def _inf_cols(a: np.ndarray) -> np.ndarray:
    """Column-wise infinity norm of a ``(k, B)`` array (0 for ``k = 0``)."""
    if a.shape[0] == 0:
        return np.zeros(a.shape[1])
    return np.abs(a).max(axis=0)


def _inf(v: np.ndarray) -> float:
    """Infinity norm of a 1-D array (0 when empty; NaN propagates)."""
    return float(np.abs(v).max()) if v.size else 0.0


def _rel(value: float, scale: float) -> float:
    """``value / max(1, scale)`` as :func:`solvers.compute_residuals` scales it (NaN for a NaN
    value or a non-finite scale, inf for an infinite value)."""
    if not math.isfinite(value):
        return math.nan if math.isnan(value) else math.inf
    return value / max(1.0, scale) if math.isfinite(scale) else math.nan


def _frames(value: Any, name: str, width: int, batch: int | None) -> np.ndarray:
    """``value`` as a finite ``(B, width)`` float array, or a named error."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidValueError(f"{name}: expected an array of numbers, got {type(value).__name__}",
                                field=name) from err
    if arr.ndim == 1 and arr.shape[0] == width:
        arr = arr[None, :]
    elif not (arr.ndim == 2 and arr.shape[1] == width and arr.shape[0] >= 1):
        raise ShapeError(f"{name}: expected shape ({width},) or (frames, {width}), got {arr.shape}",
                         field=name)
    if batch is not None and arr.shape[0] not in (1, batch):
        raise ShapeError(f"{name}: expected {batch} frames (as x_hat) or one, got {arr.shape[0]}",
                         field=name)
    bad = ~np.isfinite(arr)
    if bad.any():
        f, k = (int(i) for i in np.argwhere(bad)[0])
        raise InvalidValueError(f"{name}[{f}, {k}]: expected a finite number, got {arr[f, k]!r} "
                                f"(frame {f}, entry {k})", field=name)
    if batch is not None and arr.shape[0] == 1 and batch > 1:
        arr = np.broadcast_to(arr, (batch, width))
    return arr


@dataclass(frozen=True, eq=False)
class PreparedBatch:
    """The answers to a batch of frames (leading axis of ``x_hat``).

    Attributes:
        program: the prepared program that solved them.
        x: ``(B, m)`` the minimizers, one row per frame.
        multipliers: ``(B, q)`` the multipliers of ``C x = tau`` (sign ``Px + c + C'y = 0``).
        accurate: ``(B,)`` whether each frame's recomputed residuals meet ``tolerance``.
        residuals: one :class:`ProgramResiduals` per frame.
        objective: ``(B,)`` the program's objective at each frame's answer.
        tolerance: the :class:`solvers.Tolerance` judged against.
        solve_time_s: wall time of the whole batch (residual checks included).
    """

    program: Any
    x: np.ndarray
    multipliers: np.ndarray
    accurate: np.ndarray
    residuals: tuple
    objective: np.ndarray
    tolerance: Any
    solve_time_s: float
    details: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.x.shape[0])

    def __getitem__(self, k: int) -> ProgramResult:
        """Frame ``k`` as a :class:`ProgramResult`."""
        return ProgramResult(
            program=self.program, backend="prepared", x=self.x[k], f=None, solution=None,
            accurate=bool(self.accurate[k]), residuals=self.residuals[k],
            objective=float(self.objective[k]), tolerance=self.tolerance,
            multipliers=self.multipliers[k], solve_time_s=self.solve_time_s / len(self),
            details={**self.details, "frame": int(k)},
        )

    @property
    def frames(self) -> list[ProgramResult]:
        """Every frame as a :class:`ProgramResult`."""
        return [self[k] for k in range(len(self))]

    @property
    def inaccurate_frames(self) -> np.ndarray:
        """Indices of the frames whose residuals miss the tolerance."""
        return np.flatnonzero(~self.accurate)

    def check_accurate(self) -> PreparedBatch:
        """Return ``self`` when every frame is accurate, else raise
        :class:`onnverify.programs.NotAccurate` for the first frame that is not."""
        bad = self.inaccurate_frames
        if bad.size:
            from solvers.solution import NotAccurate

            raise NotAccurate(self[int(bad[0])])
        return self


class _PreparedEquality:
    """``min 1/2 x'Px + c'x  s.t.  Cx = tau`` with ``P`` fixed and ``c = -W x_hat``, ``tau``
    changing per frame; subclasses set ``P`` and the objective."""

    kind = "prepared"

    def __init__(self, program, weights: np.ndarray, P: sp.sparray, *, diagonal: bool) -> None:
        t0 = time.perf_counter()
        self.program = program
        self.scene = program.scene
        self.weights = np.array(weights, dtype=float)
        self.weights.setflags(write=False)
        self.P = sp.csr_array(P)
        self.C = sp.csr_array(self.scene.C)
        self.CT = sp.csr_array(self.C.T)
        self.tau = np.array(self.scene.tau, dtype=float)
        self.m = int(self.scene.n_edges)
        self.q = int(self.C.shape[0])
        self._diagonal = diagonal
        affine = program.affine
        self._affine = affine
        if affine.laplacian:
            self.route = "laplacian"
            self._Z = affine.B1r
            self._ZT = sp.csr_array(self._Z.T)
            self._closing = affine.closing
            if self._Z.shape[1] == 0:
                self._factor = None
            elif diagonal:
                self._factor = affine._laplacian_factor(self.weights)
            else:
                from onnverify._internal.laplacian_solve import reduced_hessian_solver

                self._factor = reduced_hessian_solver(self._Z, sp.csc_array(self.P), None, rtol=None,
                                                      small_world=False)
        elif diagonal:
            from onnverify._internal.program_factor import spd_factor

            self.route = "schur"
            self._winv = 1.0 / self.weights
            S = sp.csc_array(self.C @ (sp.diags_array(self._winv) @ self.CT))
            try:
                self._factor = spd_factor(S) if self.q else None
            except RuntimeError as err:
                raise SingularSystemError("C W^-1 C' is singular (C is rank-deficient)",
                                          field="C") from err
        else:
            from onnverify._internal.program_factor import symmetric_factor

            self.route = "kkt"
            K = sp.bmat([[self.P, self.CT], [self.C, None]], format="csc") if self.q else sp.csc_array(self.P)
            try:
                self._factor = symmetric_factor(K)
            except RuntimeError as err:
                raise SingularSystemError("the KKT matrix [[P, C'], [C, 0]] is singular",
                                          field="P") from err
        self._kernel = self._frame_kernel()
        self._tolerances: dict[str, tuple] = {}
        self._details = {"route": self.route, "factorization": self.factorization,
                         "frame_kernel": ("none" if self._kernel is None
                                          else self._kernel.implementation),
                         "prepare_time_s": 0.0}
        self.prepare_time_s = time.perf_counter() - t0
        self._details["prepare_time_s"] = self.prepare_time_s
        self._shapes = ((self.m,), (self.q,))
        # what every frame's ProgramResult shares (see _frame_result)
        self._frame_details = {**self._details, "frame": 0}
        self._result_template = dict.fromkeys(_RESULT_FIELDS)
        self._result_template["backend"] = "prepared"

    def _inner_factor(self):
        """The factorization object itself (inside the :class:`SPDSolver` wrapper, if any)."""
        from onnverify._internal.laplacian_solve import SPDSolver

        factor = self._factor
        if isinstance(factor, SPDSolver) and not factor.iterative:
            factor = factor._exact()
        return factor

    def _frame_kernel(self):
        """The one-frame fast path (:class:`FrameKernel`) on the Laplacian route with at least
        one constraint and one unknown node, else ``None`` (the general path serves)."""
        if self.route != "laplacian" or self._factor is None or self.q == 0:
            return None
        from onnverify._internal.frame_kernel import FrameKernel
        from onnverify._internal.program_factor import _LDLFactor

        inner = self._inner_factor()
        # QDLDL's own 1-D solve, without the wrapper's checks (the kernel passes a contiguous
        # float64 vector and checks what comes back); any other factor's solve as it is
        solve = (inner._solver.solve if type(inner) is _LDLFactor and hasattr(inner, "_solver")
                 else inner.solve)
        energy = None if self._diagonal else sp.csr_array(self.scene.B1.T)
        # QDLDL's L, D and permutation: the kernel then runs a frame as one fused product
        ldl = (inner._solver.factors() if type(inner) is _LDLFactor and hasattr(inner, "_solver")
               else None)
        return FrameKernel(self._Z, self.C, self._closing, self._affine.analysis.lu_M,
                           self.weights, None if self._diagonal else self.P, solve, energy, ldl)

    @property
    def factorization(self) -> str:
        """The factorization kept across frames (``"cholmod"``, ``"qdldl"``, ``"superlu"`` or
        ``"none"``), as the factor object records it."""
        if self._factor is None:
            return "none"
        inner = self._inner_factor()
        method = getattr(inner, "method", None)
        if method is None:  # a factor object that does not say: QDLDL's wrapper or SuperLU
            method = "qdldl" if hasattr(inner, "_solver") else "superlu"
        return str(method)

    def _tolerance(self, tolerance: Any) -> tuple:
        """``(Tolerance, ((residual, bound), ...))`` of ``tolerance``: the bounds every judged
        residual must meet (those of :meth:`ProgramResiduals.is_accurate`); tier names cached."""
        cached = self._tolerances.get(tolerance) if type(tolerance) is str else None
        if cached is None:
            tol = resolve_tolerance(tolerance)
            cached = (tol, tuple((k, float(getattr(tol, part))) for k, part in _BOUNDS.items()))
            if type(tolerance) is str and len(self._tolerances) < 16:
                self._tolerances[tolerance] = cached
        return cached

    # ------------------------------------------------------------------ linear algebra
    def _solve_columns(self, rhs: np.ndarray) -> np.ndarray:
        """``factor^-1 rhs`` for ``rhs`` of shape ``(k, B)``."""
        if rhs.shape[1] == 1:
            return self._factor.solve(rhs[:, 0])[:, None]
        return np.reshape(self._factor.solve(rhs), rhs.shape)

    def _solve_frames(self, X: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(x, y)`` rows for ``x_hat`` rows ``X`` and ``tau`` rows ``T`` (computed on columns:
        one contiguous ``(m, B)`` block, so that the sparse products stream over it once)."""
        Xc, Yc = self._solve_columns_of(np.ascontiguousarray(X.T), np.ascontiguousarray(T.T))
        return Xc.T, Yc.T

    def _solve_columns_of(self, Xc: np.ndarray, Tc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = self.weights[:, None]
        a = Xc * w  # = -c, one column per frame
        B = Xc.shape[1]
        if self.route == "laplacian":
            aff = self._affine
            X0 = np.zeros((self.m, B))
            if self._closing.size:
                X0[self._closing] = np.reshape(aff._M_solve(Tc), (self.q, B))
            PX0 = X0 * w if self._diagonal else self.P @ X0
            if self._factor is None:
                Xs = X0
            else:
                Xs = X0 + self._Z @ self._solve_columns(self._ZT @ (a - PX0))
            G = (Xs * w if self._diagonal else self.P @ Xs) - a  # P x + c
            if self.q:
                Y = -np.reshape(aff._M_solve(G[self._closing], trans=True), (self.q, B))
            else:
                Y = np.zeros((0, B))
            return Xs, Y
        if self.route == "schur":
            if not self.q:
                return Xc.copy(), np.zeros((0, B))
            Y = self._solve_columns(self.C @ Xc - Tc)
            return Xc - self._winv[:, None] * (self.CT @ Y), Y
        sol = self._solve_columns(np.vstack([a, Tc]))
        return sol[: self.m], sol[self.m:]

    # ------------------------------------------------------------------ residuals
    def _residuals(self, X, Y, T, Xhat) -> list[dict[str, float]]:
        """The residuals of :func:`solvers.compute_residuals` for each frame (rows of ``X``,
        ``Y``, ``T``, ``Xhat``), recomputed from ``P``, ``c = -W x_hat``, ``C`` and ``tau`` (no
        inequalities: sign and complementarity are zero by construction)."""
        Xc, Yc = np.ascontiguousarray(X.T), np.ascontiguousarray(Y.T)
        Tc, Hc = np.ascontiguousarray(T.T), np.ascontiguousarray(Xhat.T)
        with np.errstate(invalid="ignore", over="ignore"):
            PX = Xc * self.weights[:, None] if self._diagonal else self.P @ Xc
            c = -(Hc * self.weights[:, None])
            CTY = self.CT @ Yc if self.q else np.zeros_like(Xc)
            CX = self.C @ Xc if self.q else np.zeros((0, Xc.shape[1]))
            stat_abs = _inf_cols(PX + c + CTY)
            stat_scale = np.maximum(np.maximum(_inf_cols(PX), _inf_cols(c)), _inf_cols(CTY))
            prim_abs = _inf_cols(CX - Tc)
            prim_scale = np.maximum(np.maximum(_inf_cols(Xc), _inf_cols(CX)), _inf_cols(Tc))
            terms = np.stack([np.einsum("ij,ij->j", Xc, PX), np.einsum("ij,ij->j", c, Xc),
                              np.einsum("ij,ij->j", Tc, Yc)])
            gap_abs = np.abs(terms.sum(axis=0))
            gap_scale = np.max(np.abs(terms), axis=0)
        out = []
        for f in range(Xc.shape[1]):
            row = {"primal_abs": float(prim_abs[f]), "stationarity_abs": float(stat_abs[f]),
                   "gap_abs": float(gap_abs[f])}
            for key, scale in (("primal", prim_scale[f]), ("stationarity", stat_scale[f]),
                               ("gap", gap_scale[f])):
                row[key + "_rel"] = _rel(row[key + "_abs"], float(scale))
            row.update(dual_sign_abs=0.0, dual_sign_rel=0.0, complementarity_abs=0.0,
                       complementarity_rel=0.0)
            out.append(row)
        return out

    def _residuals_one(self, x: np.ndarray, y: np.ndarray, tau: np.ndarray,
                       x_hat: np.ndarray) -> dict[str, float]:
        """:meth:`_residuals` of one frame on 1-D vectors (the same formulas, less overhead)."""
        with np.errstate(invalid="ignore", over="ignore"):
            px = x * self.weights if self._diagonal else self.P @ x
            c = -(x_hat * self.weights)
            cty = self.CT @ y if self.q else np.zeros_like(x)
            cx = self.C @ x if self.q else np.zeros(0)
            stat_abs = _inf(px + c + cty)
            stat_scale = max(_inf(px), _inf(c), _inf(cty))
            prim_abs = _inf(cx - tau)
            prim_scale = max(_inf(x), _inf(cx), _inf(tau))
            terms = (float(x @ px), float(c @ x), float(tau @ y))
        gap_abs = abs(sum(terms))
        gap_scale = max(abs(t) for t in terms)
        return {
            "primal_abs": prim_abs, "primal_rel": _rel(prim_abs, prim_scale),
            "stationarity_abs": stat_abs, "stationarity_rel": _rel(stat_abs, stat_scale),
            "dual_sign_abs": 0.0, "dual_sign_rel": 0.0,
            "complementarity_abs": 0.0, "complementarity_rel": 0.0,
            "gap_abs": gap_abs, "gap_rel": _rel(gap_abs, gap_scale),
        }

    def _objectives(self, X: np.ndarray, Xhat: np.ndarray) -> np.ndarray:
        r = X - Xhat
        return 0.5 * np.einsum("ij,ij->i", r * self.weights, r)

    # ------------------------------------------------------------------ public
    def solve(self, x_hat: Any, tau: Any = None, *, tolerance: Any = "default"):
        """Re-solve with new observations ``x_hat`` (and cycle targets ``tau``), reusing the
        factorization.

        Args:
            x_hat: ``(m,)`` one frame's edge signal, or ``(B, m)`` a batch of frames.
            tau: ``(q,)`` or ``(B, q)`` cycle targets; default the scene's ``tau`` (a single
                ``(q,)`` applies to every frame of a batch).
            tolerance: the tier every frame's recomputed residuals must meet
                (``"low"``/``"default"``/``"high"``, a number, or a :class:`solvers.Tolerance`).

        Returns:
            For a 1-D ``x_hat`` a :class:`ProgramResult` (``backend="prepared"``); for a 2-D one
            a :class:`PreparedBatch` (``batch[k]`` is frame ``k``'s ``ProgramResult``).

        Raises:
            ShapeError: ``x_hat`` or ``tau`` has the wrong shape or number of frames.
            InvalidValueError: a NaN, an infinity or a non-number in ``x_hat`` or ``tau``
                (names the frame and entry).
        """
        t0 = _perf_counter()
        cached = self._tolerances.get(tolerance) if type(tolerance) is str else None
        tol, bounds = cached if cached is not None else self._tolerance(tolerance)
        kernel = self._kernel
        if kernel is not None and type(x_hat) is np.ndarray and x_hat.dtype == _F64:
            shape_m, shape_q = self._shapes
            if tau is None:
                tau = self.tau
            if (x_hat.shape == shape_m and type(tau) is np.ndarray and tau.dtype == _F64
                    and tau.shape == shape_q):
                out = kernel.frame(x_hat, tau)
                if out is not None:
                    x, y, values, objective = out
                    # the judgement of ProgramResiduals.is_accurate; a finite stationarity
                    # and gap imply finite x and y (W > 0, and every row of C is nonzero), and
                    # a NaN anywhere fails its comparison
                    accurate = True
                    for key, bound in bounds:
                        if not values[key] <= bound:
                            accurate = False
                            break
                    return self._frame_result(x, y, values, objective, accurate, tol, t0)
        single = np.ndim(x_hat) == 1
        Xhat = _frames(x_hat, "x_hat", self.m, None)
        B = Xhat.shape[0]
        T = _frames(self.tau if tau is None else tau, "tau", self.q, B)
        if kernel is not None and not single:
            batch = self._kernel_batch(Xhat, T, tol, bounds, t0)
            if batch is not None:
                return batch
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            X, Y = self._solve_frames(Xhat, T)
        details = self._details.copy()
        if single:
            x, y = X[0], Y[0]
            values = self._residuals_one(x, y, T[0], Xhat[0])
            accurate = (all(values[k] <= bound for k, bound in bounds)
                        and bool(np.isfinite(x).all()) and bool(np.isfinite(y).all()))
            objective = float(self._objectives(X, Xhat)[0])
            details["frame"] = 0
            return _result_record(
                program=self, backend="prepared", x=x, f=None, solution=None, accurate=accurate,
                residuals=_residuals_record(values), objective=objective, tolerance=tol,
                multipliers=y, solve_time_s=time.perf_counter() - t0, details=details,
            )
        res = self._residuals(X, Y, T, Xhat)
        elapsed = time.perf_counter() - t0
        residuals = tuple(_residuals_record(r) for r in res)
        finite = np.all(np.isfinite(X), axis=1) & np.all(np.isfinite(Y), axis=1)
        accurate = np.array([all(r[k] <= bound for k, bound in bounds) for r in res]) & finite
        batch = PreparedBatch(program=self, x=X, multipliers=Y, accurate=accurate,
                              residuals=residuals, objective=self._objectives(X, Xhat),
                              tolerance=tol, solve_time_s=elapsed, details=details)
        return batch

    def _frame_result(self, x: np.ndarray, y: np.ndarray, values: dict, objective: float,
                      accurate: bool, tol, t0: float) -> ProgramResult:
        """The kernel's frame as the :class:`ProgramResult` ``_result_record`` builds (the same
        fields and values), from a per-object template: a copy of a 12-entry dict and nine
        stores, the residuals' record by its slots (a fifth of what the keyword call cost)."""
        if not (_FAST_RESULT and _FAST_RESIDUALS):
            details = self._details.copy()
            details["frame"] = 0
            return _result_record(
                program=self, backend="prepared", x=x, f=None, solution=None, accurate=accurate,
                residuals=_residuals_record(values), objective=objective, tolerance=tol,
                multipliers=y, solve_time_s=_perf_counter() - t0, details=details)
        residuals = _new(ProgramResiduals)
        residuals._values = values
        residuals._bounds = _BOUNDS
        residuals.qp = None
        d = self._result_template.copy()
        d["program"] = self
        d["x"] = x
        d["accurate"] = accurate
        d["residuals"] = residuals
        d["objective"] = objective
        d["tolerance"] = tol
        d["multipliers"] = y
        d["details"] = self._frame_details.copy()
        record = _new(ProgramResult)
        d["solve_time_s"] = _perf_counter() - t0
        _set_attribute(record, "__dict__", d)
        return record

    def _kernel_batch(self, Xhat: np.ndarray, T: np.ndarray, tol, bounds, t0: float):
        """A validated batch solved frame by frame by the kernel (faster than the column-block
        path at every size measured: per-column triangular solves do not batch, and the
        kernel's residual check is fused), or ``None`` when a frame's data overflow."""
        B = Xhat.shape[0]
        X = np.empty((B, self.m))
        Y = np.empty((B, self.q))
        objective = np.empty(B)
        accurate = np.empty(B, dtype=bool)
        res = []
        Xhat = np.ascontiguousarray(Xhat)
        frame = self._kernel.frame
        for f in range(B):
            out = frame(Xhat[f], np.ascontiguousarray(T[f]))
            if out is None:
                return None
            X[f], Y[f], values, objective[f] = out
            accurate[f] = all(values[k] <= bound for k, bound in bounds)
            res.append(_residuals_record(values))
        return PreparedBatch(program=self, x=X, multipliers=Y, accurate=accurate,
                             residuals=tuple(res), objective=objective, tolerance=tol,
                             solve_time_s=time.perf_counter() - t0, details=self._details.copy())

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(edges={self.m}, constraints={self.q}, route={self.route!r}, "
                f"factorization={self.factorization!r})")


class PreparedProjection(_PreparedEquality):
    """CPL ``min 1/2 ||x - x_hat||_W^2  s.t.  Cx = tau`` with ``W`` and ``C`` factorized once.

    Attributes:
        program: the :class:`ProjectionProgram` built at preparation (its scene's graph, ``C``,
            weights; its ``x_hat`` is only the scene's first frame).
        scene, weights, route (``"laplacian"`` or ``"schur"``), factorization, prepare_time_s.
    """

    kind = "projection"

    def objective(self, x: np.ndarray, x_hat: np.ndarray) -> float:
        """``1/2 ||x - x_hat||_W^2``."""
        r = np.asarray(x, dtype=float) - np.asarray(x_hat, dtype=float)
        return float(0.5 * np.sum(self.weights * r * r))


class PreparedConsensus(_PreparedEquality):
    """Theorem 1's ``min 1/2 ||x - x_hat||_W^2 + 1/2 <x, L1 x>  s.t.  Cx = tau`` with
    ``P = W + L1`` factorized once (the reduced Hessian ``B1r'(W + L1)B1r`` on the Laplacian
    route, the KKT matrix otherwise).

    Attributes:
        program: the :class:`ConsensusProgram` built at preparation.
        scene, weights, route (``"laplacian"`` or ``"kkt"``), factorization, prepare_time_s.
    """

    kind = "consensus"

    def _objectives(self, X: np.ndarray, Xhat: np.ndarray) -> np.ndarray:
        BX = (sp.csr_array(self.scene.B1.T) @ X.T).T
        return super()._objectives(X, Xhat) + 0.5 * np.einsum("ij,ij->i", BX, BX)

    def objective(self, x: np.ndarray, x_hat: np.ndarray) -> float:
        """``E(x) = 1/2 ||x - x_hat||_W^2 + 1/2 ||B1' x||^2`` (eq:consensus_energy)."""
        x = np.asarray(x, dtype=float)
        return float(self._objectives(x[None, :], np.asarray(x_hat, dtype=float)[None, :])[0])


def _weights(scene, weights: Any) -> np.ndarray:
    from onnverify._internal.scene_validate import as_float_array, check_positive

    w = scene.edge_weights if weights is None else as_float_array(weights, "weights", (scene.n_edges,))
    check_positive(w, "weights")
    return np.asarray(w, dtype=float)


def prepare_projection(scene, *, weights: np.ndarray | None = None) -> PreparedProjection:
    """Prepare the CPL ``min 1/2 ||x - x_hat||_W^2  s.t.  Cx = tau`` for many frames.

    Builds the program and its factorization once (see the module docstring); each
    ``prepared.solve(x_hat, tau)`` then costs a pair of triangular solves, and equals
    ``build_projection(scene.with_(x_hat=x_hat, tau=tau)).solve()`` to rounding.

    Args:
        scene: the scene (graph, ``C``, ``tau``, ``edge_weights``); its ``x_hat`` is not used by
            later frames.
        weights: diagonal of ``W`` (default ``scene.edge_weights``); fixed for the prepared
            object's life, so a change of weights needs a new ``prepare_projection``.

    Raises:
        ConnectivityError, ConstraintError: as :func:`build_projection`.
        InvalidValueError: a weight that is not positive and finite.
        SingularSystemError: ``C W^-1 C'`` singular on the Schur route.
    """
    from onnverify.programs.projection import build_projection

    w = _weights(scene, weights)
    program = build_projection(scene, weights=w)
    return PreparedProjection(program, w, sp.diags_array(w), diagonal=True)


def prepare_consensus(scene, *, weights: np.ndarray | None = None) -> PreparedConsensus:
    """Prepare Theorem 1's consensus program with the fidelity task
    ``L(x) = 1/2 ||x - x_hat||_W^2`` for many frames (``P = W + L1`` factorized once).

    Args:
        scene: the scene; its ``x_hat`` is not used by later frames.
        weights: diagonal of ``W`` (default ``scene.edge_weights``); a change needs a new
            ``prepare_consensus``.

    Raises:
        ConnectivityError, ConstraintError: as :func:`build_consensus`.
        InvalidValueError: a weight that is not positive and finite.
        SingularSystemError: the reduced Hessian or the KKT matrix is singular.
    """
    from onnverify.programs._base import QuadraticTask
    from onnverify.programs.consensus import build_consensus

    w = _weights(scene, weights)
    xh = np.asarray(scene.x_hat, dtype=float)
    task = QuadraticTask(Q=sp.diags_array(w).tocsr(), c=-(w * xh), const=0.5 * float(xh @ (w * xh)),
                         name="fidelity 1/2||x - x_hat||_W^2")
    program = build_consensus(scene, task=task)
    return PreparedConsensus(program, w, program.qp.P, diagonal=False)
