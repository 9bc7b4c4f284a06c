"""The lexicographic hierarchy of Theorem 6 (def:pareto_hierarchy, eq:onn_hierarchical).

Level ``k`` minimizes ``L_k(x) = 1/2 ||A_k x - b_k||^2 + 1/2 ||max(0, G_k x - h_k)||^2`` over
``S_{k-1}``, the optimal set of the levels above (``S_0``: the base constraints). The optimal
residual of a least-squares task is unique, so ``S_k = S_{k-1} ∩ {A_k x = A_k x_k*}`` exactly;
that equality is imposed through a null-space basis (``x = x_p + Z u``, ``Z`` orthonormal,
updated by the SVD of ``A_k Z`` with an explicit rank tolerance), never by fixing an optimal
value with a slack. An inequality task's optimal slack ``w* = max(0, G_k x* - h_k)`` is unique,
so the levels below keep ``G_k x <= h_k + w*``.

Equality-only levels are least-squares problems in the row space of ``A_k Z`` (a strictly
convex QP, solved by any backend or in closed form by ``backend="structured"``); a level with
inequalities (its own or inherited) is a QP in ``(u, w)`` for a backend that handles
inequalities.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp

from onnverify.errors import ConstraintError, InvalidValueError, OverBudgetError, ShapeError
from onnverify.programs._base import (
    DEFAULT_BACKEND,
    ProgramResiduals,
    ProgramResult,
    residual_dict,
    resolve_tolerance,
    solve_options,
)

__all__ = [
    "HierarchyLevel",
    "HierarchyProgram",
    "LevelResult",
    "build_hierarchy",
    "build_paper_hierarchy",
]

_DENSE_MAX_VARS = 3000
# the tolerance component each worst-over-levels residual must meet
_LEVEL_BOUNDS = {"primal_rel": "primal", "stationarity_rel": "dual", "dual_sign_rel": "dual",
                 "complementarity_rel": "gap", "gap_rel": "gap"}
_ZERO_RESIDUALS = {
    k: 0.0 for k in ("primal_abs", "primal_rel", "stationarity_abs", "stationarity_rel",
                     "dual_sign_abs", "dual_sign_rel", "complementarity_abs",
                     "complementarity_rel", "gap_abs", "gap_rel")
}


def _dense(M: Any) -> np.ndarray:
    return M.toarray() if sp.issparse(M) else np.asarray(M, dtype=float)


@dataclass(frozen=True, eq=False)
class HierarchyLevel:
    """One task ``1/2 ||A x - b||^2 (+ 1/2 ||max(0, G x - h)||^2)``; ``A``/``b`` and ``G``/``h``
    are each optional, but a level needs one of them."""

    name: str
    A: Any = None
    b: Any = None
    G: Any = None
    h: Any = None

    def value(self, x: np.ndarray) -> float:
        v = 0.0
        if self.A is not None:
            r = self.A @ x - self.b
            v += 0.5 * float(r @ r)
        if self.G is not None:
            w = np.maximum(self.G @ x - self.h, 0.0)
            v += 0.5 * float(w @ w)
        return v


@dataclass(frozen=True, eq=False)
class LevelResult:
    """The answer of one level: ``x`` after it, its objective ``L_k(x)``, the multipliers of the
    equalities it inherited (base and higher levels, stacked in order, sign
    ``grad L_k + E'lambda = 0``), ``nullspace_dim`` left after it, the ``rank`` of ``A_k Z`` it
    decided with ``rank_tolerance`` (relative to the largest singular value), its
    ``singular_values``, and the level QP with its solution (``None`` for structured)."""

    name: str
    x: np.ndarray
    objective: float
    multipliers: np.ndarray | None
    inequality_multipliers: np.ndarray | None
    nullspace_dim: int
    rank: int
    singular_values: np.ndarray
    rank_tolerance: float
    qp: Any
    solution: Any
    accurate: bool
    residuals: dict[str, float]


@dataclass(frozen=True, eq=False)
class HierarchyProgram:
    """Ordered levels over ``n_vars`` unknowns, with base constraints ``E x = e`` (and
    ``G0 x <= h0``). ``blocks`` names slices of the unknown (``{"x": slice(0, m)}``).
    ``qp`` is the first level's QP in ``x`` (the later ones depend on the answers above)."""

    scene: Any
    levels: tuple[HierarchyLevel, ...]
    base: tuple[np.ndarray, np.ndarray] | None
    base_inequalities: tuple[np.ndarray, np.ndarray] | None
    rank_tolerance: float
    n_vars: int
    blocks: dict = field(default_factory=dict)
    qp: Any = None
    kind: str = "hierarchy"

    def objective(self, x: np.ndarray) -> float:
        """The first level's objective (the one with top priority)."""
        return self.levels[0].value(np.asarray(x, dtype=float))

    def level_values(self, x: np.ndarray) -> np.ndarray:
        """``(L_1(x), ..., L_K(x))``."""
        x = np.asarray(x, dtype=float)
        return np.array([lv.value(x) for lv in self.levels])

    @property
    def default_backend(self) -> str:
        """:data:`onnverify.programs.DEFAULT_BACKEND` (``"structured"``: closed-form levels)."""
        return DEFAULT_BACKEND

    def solve(self, backend: str | None = None, *, tolerance: Any = "default",
              max_iter: int | None = None, time_limit_s: float | None = None,
              options: dict[str, Any] | None = None) -> ProgramResult:
        """Solve the levels in order; see :func:`onnverify.solve` (``backend=None``: the
        :attr:`default_backend`)."""
        backend = self.default_backend if backend is None else backend
        return self._solve(backend, resolve_tolerance(tolerance),
                           solve_options(max_iter, time_limit_s, options))

    def _solve(self, backend: str, tolerance, options: dict) -> ProgramResult:
        from solvers import QP, Status, compute_residuals
        from solvers import solve as qp_solve

        tol = resolve_tolerance(tolerance)
        t0 = time.perf_counter()
        N = self.n_vars
        rt = self.rank_tolerance
        if self.base is not None:
            E, e = self.base
            xp = np.linalg.lstsq(E, e, rcond=None)[0]
            gap = float(np.abs(E @ xp - e).max(initial=0.0))
            if gap > 1e-9 * (1.0 + float(np.abs(e).max(initial=0.0))):
                raise ConstraintError(
                    f"base constraints: E x = e is inconsistent (least-squares residual {gap:.3g}); "
                    "the hierarchy needs a nonempty S_0", field="base",
                )
            Z = la.null_space(E, rcond=rt) if E.shape[0] else np.eye(N)
            eq_rows = [E]
        else:
            xp, Z, eq_rows = np.zeros(N), np.eye(N), []
        if self.base_inequalities is not None:
            Gacc, hacc = (np.array(v, dtype=float) for v in self.base_inequalities)
        else:
            Gacc, hacc = np.zeros((0, N)), np.zeros(0)
        out: list[LevelResult] = []
        for level in self.levels:
            A = None if level.A is None else _dense(level.A)
            b = None if level.b is None else np.asarray(level.b, dtype=float)
            p = Z.shape[1]
            inequality = level.G is not None or Gacc.shape[0] > 0
            M = A @ Z if A is not None else np.zeros((0, p))
            r = b - A @ xp if A is not None else np.zeros(0)
            if M.size:
                _, S, Vt = np.linalg.svd(M, full_matrices=True)
            else:
                S, Vt = np.zeros(0), np.eye(p)
            smax = S.max(initial=0.0)
            # rank_tolerance is relative to max(1, sigma_max): entries far below unit scale are noise
            rank = int(np.sum(S > rt * max(smax, 1.0)))
            sol = None
            z_ineq = None
            if p == 0 and not inequality:
                qp_k, ok_status, res, u = None, True, None, np.zeros(0)
            elif p == 0:
                # x is already fixed: nothing to optimize, the slack is what it is.
                qp_k, ok_status, res, u, sol = None, True, None, np.zeros(0), None
            elif not inequality:
                if rank == 0:
                    # A_k Z = 0: the level cannot move x; nothing to solve.
                    qp_k, ok_status, res, u = None, True, None, np.zeros(p)
                else:
                    Sr = S[:rank]
                    U = M @ Vt[:rank].T / Sr
                    qp_k = QP(P=sp.diags_array(Sr ** 2).tocsc(), q=-(Sr * (U.T @ r)))
                    if backend == "structured":
                        s_opt = (U.T @ r) / Sr
                        ok_status = True
                    else:
                        sol = qp_solve(qp_k, backend, tolerance=tol, **options)
                        s_opt = np.zeros(qp_k.n) if sol.x is None else np.asarray(sol.x)
                        ok_status = sol.status is Status.OPTIMAL
                    res = compute_residuals(qp_k, s_opt, None if sol is None else sol.y,
                                            None if sol is None else sol.z,
                                            None if sol is None else sol.z_box)
                    u = Vt[:rank].T @ s_opt
            else:
                if backend in ("structured", "direct"):
                    raise InvalidValueError(
                        f"backend: level {level.name!r} has inequalities; use a backend that "
                        "handles them (osqp, proxsuite, cvxpy, casadi:<plugin>)", field="backend",
                    )
                Gk = None if level.G is None else _dense(level.G)
                hk = None if level.h is None else np.asarray(level.h, dtype=float)
                nw = 0 if Gk is None else Gk.shape[0]
                P = la.block_diag(M.T @ M, np.eye(nw))
                q = np.concatenate([-(M.T @ r) if M.size else np.zeros(p), np.zeros(nw)])
                rows, rhs = [], []
                if nw:
                    rows.append(np.hstack([Gk @ Z, -np.eye(nw)]))
                    rhs.append(hk - Gk @ xp)
                if Gacc.shape[0]:
                    rows.append(np.hstack([Gacc @ Z, np.zeros((Gacc.shape[0], nw))]))
                    rhs.append(hacc - Gacc @ xp)
                qp_k = QP(P=sp.csc_array(P), q=q, G=sp.csc_array(np.vstack(rows)), h=np.concatenate(rhs))
                sol = qp_solve(qp_k, backend, tolerance=tol, **options)
                ok_status = sol.status is Status.OPTIMAL and sol.x is not None
                uw = np.zeros(qp_k.n) if sol.x is None else np.asarray(sol.x)
                res = compute_residuals(qp_k, uw, sol.y, sol.z, sol.z_box)
                u = uw[:p]
                z_ineq = sol.z
            x = xp + Z @ u
            accurate = bool(ok_status and (res is None or res.is_accurate(tol)) and np.all(np.isfinite(x)))
            # multipliers of the inherited equalities: grad L_k + E' lambda = 0
            lam = None
            if eq_rows and A is not None:
                Eacc = np.vstack(eq_rows)
                grad = A.T @ (A @ x - b)
                lam = np.linalg.lstsq(Eacc.T, -grad, rcond=None)[0]
            if A is not None and rank:
                Z = Z @ Vt[rank:].T
                eq_rows.append(A)
            if level.G is not None:
                Gk = _dense(level.G)
                wstar = np.maximum(Gk @ x - level.h, 0.0)
                Gacc = np.vstack([Gacc, Gk])
                hacc = np.concatenate([hacc, np.asarray(level.h, dtype=float) + wstar])
            xp = x
            out.append(LevelResult(
                name=level.name, x=x, objective=level.value(x), multipliers=lam,
                inequality_multipliers=z_ineq, nullspace_dim=int(Z.shape[1]), rank=rank,
                singular_values=S, rank_tolerance=rt, qp=qp_k, solution=sol, accurate=accurate,
                residuals=_ZERO_RESIDUALS if res is None else residual_dict(res),
            ))
        x = xp
        base_violation = 0.0
        if self.base is not None:
            E, e = self.base
            base_violation = float(np.abs(E @ x - e).max(initial=0.0)) / (1.0 + float(np.abs(e).max(initial=0.0)))
        elapsed = time.perf_counter() - t0
        worst = {}
        for key in ("primal_rel", "stationarity_rel", "dual_sign_rel", "complementarity_rel", "gap_rel"):
            worst[key] = max((lv.residuals[key] for lv in out), default=0.0)
        worst["base_violation_rel"] = base_violation
        accurate = all(lv.accurate for lv in out) and base_violation <= tol.primal
        xs = x[self.blocks["x"]] if "x" in self.blocks else x
        f = x[self.blocks["f"]].reshape(self.scene.n_nodes, -1) if "f" in self.blocks else None
        return ProgramResult(
            program=self, backend=backend, x=xs, f=f, solution=None, accurate=accurate,
            residuals=ProgramResiduals(worst, {**_LEVEL_BOUNDS, "base_violation_rel": "primal"}),
            objective=out[0].objective if out else 0.0, tolerance=tol,
            solve_time_s=elapsed,
            details={"levels": tuple(out), "z": x, "nullspace_dims": [lv.nullspace_dim for lv in out],
                     "rank_tolerance": rt},
        )


def _check_matrix(M: Any, name: str, N: int | None) -> np.ndarray:
    D = _dense(M)
    if D.ndim != 2 or (N is not None and D.shape[1] != N):
        raise ShapeError(f"{name}: expected a matrix with {N} columns, got shape {D.shape}", field=name)
    if not np.all(np.isfinite(D)):
        raise InvalidValueError(f"{name}: contains NaN or inf", field=name)
    return D


def build_hierarchy(
    scene,
    levels,
    *,
    constraints: tuple[Any, Any] | None = None,
    inequalities: tuple[Any, Any] | None = None,
    rank_tolerance: float = 1e-9,
    blocks: dict | None = None,
) -> HierarchyProgram:
    """Build a lexicographic hierarchy (Theorem 6) over the unknown ``x``.

    Args:
        scene: the scene the levels were built from (kept for reports).
        levels: :class:`HierarchyLevel` objects in priority order (or ``(name, A, b)`` tuples).
        constraints: base equalities ``(E, e)``: ``S_0 = {E x = e}`` (default: none).
        inequalities: base inequalities ``(G0, h0)``.
        rank_tolerance: singular values of ``A_k Z`` below ``rank_tolerance * max(1, sigma_max)`` count
            as zero when deciding the null space left after each level.
        blocks: names for slices of ``x`` (``{"x": slice(0, m), "f": slice(m, N)}``).
    """
    from solvers import QP

    lv = []
    for k, item in enumerate(levels):
        if not isinstance(item, HierarchyLevel):
            item = HierarchyLevel(*item)
        lv.append(item)
    if not lv:
        raise InvalidValueError("levels: expected at least one level", field="levels")
    N = None
    for k, item in enumerate(lv):
        for mat in ("A", "G"):
            M = getattr(item, mat)
            if M is not None:
                N = _dense(M).shape[1] if N is None else N
    if N is None:
        raise InvalidValueError("levels: every level is empty (no A and no G)", field="levels")
    if N > _DENSE_MAX_VARS:
        raise OverBudgetError(
            f"levels: {N} unknowns exceed the dense null-space budget of {_DENSE_MAX_VARS}", field="levels"
        )
    checked = []
    for k, item in enumerate(lv):
        A = b = G = h = None
        if item.A is None and item.G is None:
            raise InvalidValueError(f"levels[{k}]: needs A (and b) or G (and h)", field=f"levels[{k}]")
        if item.A is not None:
            A = _check_matrix(item.A, f"levels[{k}].A", N)
            b = np.asarray(item.b, dtype=float) if item.b is not None else None
            if b is None or b.shape != (A.shape[0],):
                raise ShapeError(f"levels[{k}].b: expected shape ({A.shape[0]},), got {None if b is None else b.shape}", field=f"levels[{k}].b")
        if item.G is not None:
            G = _check_matrix(item.G, f"levels[{k}].G", N)
            h = np.asarray(item.h, dtype=float) if item.h is not None else None
            if h is None or h.shape != (G.shape[0],):
                raise ShapeError(f"levels[{k}].h: expected shape ({G.shape[0]},)", field=f"levels[{k}].h")
        checked.append(HierarchyLevel(item.name, A, b, G, h))
    base = None
    if constraints is not None:
        E = _check_matrix(constraints[0], "constraints.E", N)
        e = np.asarray(constraints[1], dtype=float)
        if e.shape != (E.shape[0],):
            raise ShapeError(f"constraints.e: expected shape ({E.shape[0]},), got {e.shape}", field="constraints.e")
        base = (E, e)
    base_ineq = None
    if inequalities is not None:
        G0 = _check_matrix(inequalities[0], "inequalities.G", N)
        base_ineq = (G0, np.asarray(inequalities[1], dtype=float))
    if not (isinstance(rank_tolerance, float) and 0 < rank_tolerance < 1):
        raise InvalidValueError(f"rank_tolerance: expected a float in (0, 1), got {rank_tolerance!r}", field="rank_tolerance")
    first = checked[0]
    qp = None
    if first.A is not None and first.G is None and base_ineq is None:
        qp = QP(P=sp.csc_array(first.A.T @ first.A), q=-(first.A.T @ first.b),
                A=None if base is None else base[0], b=None if base is None else base[1])
    return HierarchyProgram(
        scene=scene, levels=tuple(checked), base=base, base_inequalities=base_ineq,
        rank_tolerance=rank_tolerance, n_vars=N, blocks=dict(blocks or {}), qp=qp,
    )


def build_paper_hierarchy(scene, *, constrained: bool = True, rank_tolerance: float = 1e-9) -> HierarchyProgram:
    """The paper's hierarchy (eq:onn_hierarchical) over ``z = (x, f)``:

    1. consensus ``1/2 ||x - x_hat||_W^2 + 1/2 x'L1 x`` (eq:onn_consensus_loss),
    2. connection ``Phi(f)`` (eq:onn_connection_loss),
    3. context ``1/2 ||C x - tau||^2`` (eq:onn_context_loss, halved),

    with base constraints the gauge anchors ``A f = a`` and, if ``constrained``
    (def:pareto_hierarchy: ``S_0 = C``), ``C x = tau``. Level 1 is strictly convex in ``x``, so
    it leaves no freedom in ``x`` for level 3: the reported null-space dimensions show it.

    Args:
        scene: the scene (signal, weights, transforms, offsets, constraints, anchors).
        constrained: include ``C x = tau`` in ``S_0``.
        rank_tolerance: as in :func:`build_hierarchy`.
    """
    from onnverify._internal.program_connection import assemble

    scene.require_connected(program="build_paper_hierarchy")
    m, n, d = scene.n_edges, scene.n_nodes, scene.state_dim
    N = m + n * d
    if N > _DENSE_MAX_VARS:
        raise OverBudgetError(f"scene: {N} unknowns exceed the dense hierarchy budget {_DENSE_MAX_VARS}", field="scene")
    sw = np.sqrt(scene.edge_weights)
    B1T = scene.B1.T.toarray()
    A1 = np.vstack([np.hstack([np.diag(sw), np.zeros((m, n * d))]), np.hstack([B1T, np.zeros((n, n * d))])])
    b1 = np.concatenate([sw * scene.x_hat, np.zeros(n)])
    D, r, w = assemble(scene)
    swd = np.sqrt(w)
    A2 = np.hstack([np.zeros((m * d, m)), (D.toarray() * swd[:, None])])
    b2 = swd * r
    Cd = scene.C.toarray()
    A3 = np.hstack([Cd, np.zeros((Cd.shape[0], n * d))])
    b3 = np.asarray(scene.tau, dtype=float)
    Aa, a = scene.anchors
    E = [np.hstack([np.zeros((Aa.shape[0], m)), Aa.toarray()])]
    e = [np.asarray(a, dtype=float)]
    if constrained and Cd.shape[0]:
        E.append(A3)
        e.append(b3)
    levels = [HierarchyLevel("consensus", A1, b1), HierarchyLevel("connection", A2, b2)]
    if Cd.shape[0]:
        levels.append(HierarchyLevel("context", A3, b3))
    return build_hierarchy(
        scene, levels, constraints=(np.vstack(E), np.concatenate(e)), rank_tolerance=rank_tolerance,
        blocks={"x": slice(0, m), "f": slice(m, N)},
    )
