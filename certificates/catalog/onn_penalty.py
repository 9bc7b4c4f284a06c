"""Theorem 5 (thm:exact_penalty, def:constraint_violation, eq:penalty_function).

Theorem 5 on a quadratic task ``L(x) = 1/2 x'Px + c'x`` (a scene's ``1/2 ||x - x_hat||_W^2``,
or a user's own ``P``, ``c``), ``v(x) = ||Cx - tau||_2``, ``E_rho = L + rho v``. For linear
constraints with full row rank (LICQ) the tight threshold is ``rho* = ||lambda*||_2`` (the dual
norm of the multiplier of ``min_{Cx=tau} L``): for ``rho >= rho*`` the unique minimizer of
``E_rho`` is the constrained one, for ``rho < rho*`` it is infeasible. On a scene the penalty
problems are solved by onnverify.build_penalty (exact dual root, or cvxpy); on a user's program by
the same dual root computed here, densely (:func:`dense_penalty_solve`).

Ids: ``T5.exact_penalty`` (the theorem), ``T5.infeasible`` (the interpretation's informal
sentence: never judged as the paper's statement, see its docstring) and the named reading
``T5.infeasible.least_violation``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property
from typing import Any

import numpy as np

import certificates
from certificates.registry import Claim, Evidence, band_for, tolerance_value
from certificates.core import Assumption, FreeConstant, LiteralAssumption, Quantity, Rigor, SolveRecord, decide
from certificates.errors import ClaimInputError
from certificates.catalog import _onn_common as common
from certificates.catalog._onn_common import ProgramInput
from certificates.catalog._onn_exact import _exact_lstsq, _pivot_rows

__all__ = ["PenaltyInput", "ProgramInput", "dense_penalty_solve", "inconsistent_scene"]


# ============================================================================ Theorem 5


@dataclass(frozen=True, eq=False)
class PenaltyInput:
    """Theorem 5's input: a scene (its ``C``, ``tau``, ``x_hat``, weights) or a user's own
    ``program`` (:class:`ProgramInput`: ``P``, ``c``, ``C``, ``tau``), optionally the user's
    threshold ``rho_star`` (checked instead of the tight one), and the relative ``margin`` of the
    penalty weights just above and below the tight threshold (where the layer is cross-checked;
    not a constant of the statement)."""

    scene: Any = None
    rho_star: float | None = None
    margin: float = 1e-2
    program: ProgramInput | None = None

    def __post_init__(self) -> None:
        common.check_scene_or_program(self.scene, self.program)
        if self.rho_star is not None:
            r = float(self.rho_star)
            if not (math.isfinite(r) and r > 0):
                raise ClaimInputError(f"rho_star={self.rho_star!r}: expected a finite number > 0", field="rho_star")
            object.__setattr__(self, "rho_star", r)
        if not (isinstance(self.margin, (int, float)) and 0 < float(self.margin) < 1):
            raise ClaimInputError(f"margin={self.margin!r}: expected a number in (0, 1)", field="margin")


def dense_penalty_solve(P: np.ndarray, c: np.ndarray, C: np.ndarray, tau: np.ndarray, rho: float
                        ) -> tuple[np.ndarray, np.ndarray, float]:
    """``argmin 1/2 x'Px + c'x + rho ||Cx - tau||_2`` (``P`` positive definite) through its dual
    (the method of onnverify.programs.penalty, dense): with ``K = P^-1``, ``S = C K C'``,
    ``g = tau + C K c``, the multiplier solves ``(S + nu I) lambda = -g``, ``||lambda|| <= rho``,
    ``nu (rho - ||lambda||) = 0``; ``nu`` is the root of ``1/||lambda(nu)|| = 1/rho`` (or 0).
    Returns ``(x, lambda, nu)``; ``C x - tau = nu lambda``."""
    import scipy.linalg as la
    import scipy.optimize as opt

    factor = la.cho_factor(P)
    Kc = la.cho_solve(factor, c)
    KCt = la.cho_solve(factor, C.T) if C.shape[0] else np.zeros((P.shape[0], 0))
    S = C @ KCt
    S = 0.5 * (S + S.T)
    g = tau + C @ Kc
    s, V = np.linalg.eigh(S)
    ghat = V.T @ g
    cut = 1e-12 * max(1.0, float(np.abs(s).max(initial=0.0)))
    zero = s <= cut
    consistent = bool(np.all(np.abs(ghat[zero]) <= 1e-10 * max(1.0, float(np.linalg.norm(g)))))

    def lam(nu: float) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            coef = np.where(zero & (nu == 0), 0.0, -ghat / (s + nu))
        return V @ coef

    nu = 0.0
    if not consistent or float(np.linalg.norm(lam(0.0))) > rho:
        hi = max(float(np.linalg.norm(g)) / rho, 1e-300)
        # ||lambda(nu)|| >= ||g_N|| / nu (g_N: the part of g on ker S), so nu >= ||g_N|| / rho.
        lo = 0.5 * float(np.linalg.norm(ghat[zero])) / rho if not consistent else 0.0
        nu = float(opt.brentq(lambda t: 1.0 / max(float(np.linalg.norm(lam(t))), 1e-300) - 1.0 / rho,
                              lo, hi * 2.0, xtol=1e-300, rtol=1e-15, maxiter=500))
    y = lam(nu)
    return -(Kc + KCt @ y), y, nu


# ---------------------------------------------------------------- the sparse route (large scenes)

#: Scenes with more than this many edges (the unknowns ``m`` of Theorem 5's task) take the sparse
#: route: ``P = W`` kept as its diagonal, ``C`` sparse, rank(C) decided exactly from its structure
#: (:func:`structural_rank`), the multiplier and the penalty minimizers from sparse symmetric
#: factorizations of ``C W^-1 C' + nu I`` (:func:`sparse_penalty_solve`). At or below it the
#: dense route runs unchanged (the audit's inputs). User programs always take the dense route.
#: 400: the dense route took 12 s of CPU (60 s wall on a loaded machine) per claim at 1,450 edges
#: against 0.3-1 s for the sparse one at 10,025 (certify, geometric scenes).
SPARSE_ABOVE = 400
#: The rows of ``C`` without a private column (the rank *core*) are reduced exactly in rationals
#: (FLINT) up to this many entries of the core; beyond, rank(C) is left undecided (INCONCLUSIVE).
CORE_EXACT_MAX = 2_000_000


def _fmpq_matrix(M: np.ndarray) -> Any:
    """``M`` (binary64, dense) as a FLINT ``fmpq_mat``, entry by entry exactly."""
    from flint import fmpq, fmpq_mat

    out = fmpq_mat(*M.shape)
    for (i, j), x in np.ndenumerate(M):
        if x != 0:
            num, den = float(x).as_integer_ratio()
            out[i, j] = fmpq(num, den)
    return out


def structural_rank(C: Any, tau: np.ndarray | None = None) -> dict[str, Any]:
    """rank(C) decided exactly, without a decomposition of ``C`` (sparse, ``q x m``).

    A row ``i`` with a *private* column (a column whose only nonzero is in row ``i``: the closing
    edge of a fundamental cycle) is independent of all the other rows together, so with ``R1``
    the rows that have one, ``rank C = |R1| + rank C[R2]`` (``R2`` the others, the *core*). The
    core (restricted to its nonzero columns) is reduced exactly in rationals (FLINT RREF of the
    binary64 entries) up to :data:`CORE_EXACT_MAX` entries. For the fundamental-cycle ``C``
    (identity on the closing edges) the core is empty and the rank is ``q`` by the permutation
    alone. With ``tau``: ``C x = tau`` is consistent iff ``C[R2] x = tau[R2]`` is (the private
    columns then satisfy the rows ``R1``), decided exactly as rank([C_core | tau_core]) = rank(C_core).

    Returns:
        ``{"rank", "clear", "q", "private_rows", "core_rows", "core_cols", "pivots"}`` (``pivots``:
        the core rows of a maximal independent set, indices into ``C``), plus ``"consistent"``
        when ``tau`` is given, and ``"method"`` in words; ``rank`` is ``None`` (``clear`` False)
        when the core is over the budget.
    """
    import scipy.sparse as sp

    Cc = sp.csc_array(C, dtype=float)
    Cc.eliminate_zeros()
    q = Cc.shape[0]
    counts = np.diff(Cc.indptr)
    single = np.flatnonzero(counts == 1)
    owners = np.zeros(q, dtype=bool)
    owners[Cc.indices[Cc.indptr[single]]] = True
    private_rows = np.flatnonzero(owners)
    core_rows = np.flatnonzero(~owners)
    out: dict[str, Any] = {"q": q, "private_rows": private_rows, "core_rows": core_rows,
                           "core_cols": np.zeros(0, dtype=int), "pivots": np.zeros(0, dtype=int)}
    if core_rows.size == 0:
        out.update(rank=q, clear=True, consistent=True if tau is not None else None,
                   method=f"every row has a private column (a {q} x {q} generalized permutation submatrix)")
        return out
    core = sp.csr_array(Cc)[core_rows]
    cols = np.unique(core.indices)
    out["core_cols"] = cols
    if core_rows.size * max(cols.size, 1) > CORE_EXACT_MAX:
        out.update(rank=None, clear=False, consistent=None,
                   method=(f"{private_rows.size} rows with a private column; the core of {core_rows.size} rows x "
                           f"{cols.size} columns is over the exact budget of {CORE_EXACT_MAX:,} entries"))
        return out
    dense_core = core[:, cols].toarray()
    R, r = _fmpq_matrix(dense_core.T).rref()
    pivots, row = [], 0
    for k in range(core_rows.size):
        if row < r and R[row, k] != 0:
            pivots.append(k)
            row += 1
    out.update(rank=private_rows.size + int(r), clear=True, pivots=core_rows[pivots],
               method=(f"{private_rows.size} rows with a private column and an exact rational rank {int(r)} of the "
                       f"{core_rows.size} x {cols.size} core"))
    if tau is not None:
        aug = np.column_stack([dense_core, np.asarray(tau, dtype=float)[core_rows]])
        out["consistent"] = int(_fmpq_matrix(aug).rank()) == int(r)
    return out


def sparse_penalty_solve(w: np.ndarray, c: np.ndarray, C: Any, tau: np.ndarray, rho: float, *,
                         nu_lower: float = 0.0, max_iter: int = 100) -> tuple[np.ndarray, np.ndarray, float, int]:
    """:func:`dense_penalty_solve` for a diagonal ``P = diag(w)`` and a sparse ``C``: the same
    dual root, with ``S + nu I = C W^-1 C' + nu I`` factored sparsely (never formed densely).

    ``nu = 0`` when ``C`` has full row rank and ``||lambda(0)|| <= rho``; otherwise the root of
    ``1/||lambda(nu)|| = 1/rho`` by Newton's method from ``nu_lower`` (a point at or below the
    root: 0 for a consistent ``tau``, ``violation / rho`` for an inconsistent one), which
    increases monotonically to the root (the function is concave and increasing in ``nu``).
    Each step solves ``(S + nu I) lambda = -g`` with one step of iterative refinement; the
    caller recomputes every residual from the returned point.

    Returns:
        ``(x, lambda, nu, iterations)`` with ``x = -W^-1 (c + C' lambda)``.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    def spd_factor(M: Any) -> Any:
        # SuperLU in symmetric mode with diagonal pivots and a minimum-degree ordering of M' + M (an
        # SPD matrix: no pivoting needed), a factorization independent of the layer's QDLDL
        return spla.splu(sp.csc_array(M), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                         options={"SymmetricMode": True})

    C = sp.csr_array(C, dtype=float)
    inv_w = 1.0 / np.asarray(w, dtype=float)
    Kc = inv_w * c
    S = sp.csc_array(C @ sp.diags_array(inv_w) @ C.T)
    g = tau + C @ Kc
    eye = sp.identity(S.shape[0], format="csc")

    def lam_at(nu: float) -> tuple[np.ndarray, Any]:
        M = sp.csc_array(S + nu * eye) if nu else S
        F = spd_factor(M)
        lam = -F.solve(g)
        lam = lam - F.solve(M @ lam + g)  # one step of iterative refinement
        return lam, F

    nu, it = float(nu_lower), 0
    lam, F = lam_at(nu)
    norm = float(np.linalg.norm(lam))
    if nu == 0.0 and norm <= rho:
        return -(Kc + inv_w * (C.T @ lam)), lam, 0.0, 0
    while it < max_iter:
        it += 1
        if abs(norm - rho) <= 4 * np.finfo(float).eps * rho:
            break
        u = F.solve(lam)
        step = (norm - rho) / rho * norm * norm / float(lam @ u)
        if not (math.isfinite(step) and step > 0):
            break
        nu += step
        lam, F = lam_at(nu)
        norm = float(np.linalg.norm(lam))
        if step <= 1e-15 * nu:
            break
    return -(Kc + inv_w * (C.T @ lam)), lam, nu, it


def _penalty_record(label: str, method: str, Px: np.ndarray, c: np.ndarray, C: Any, tau: np.ndarray, x: np.ndarray,
                    y: np.ndarray, nu: float, rho: float, tolerance: Any, iterations: int | None = None) -> SolveRecord:
    """The residuals of a dual-root penalty solution recomputed from the data: stationarity
    ``P x + c + C' lambda = 0``, the ball ``||lambda|| <= rho`` (``= rho`` when ``nu > 0``) and
    ``C x - tau = nu lambda``."""
    stat = float(np.linalg.norm(Px + c + C.T @ y))
    scale = 1.0 + float(np.linalg.norm(c)) + float(np.linalg.norm(C.T @ y))
    r = C @ x - tau
    ball = abs(float(np.linalg.norm(y)) - rho) / max(1.0, rho) if nu > 0 else max(0.0, float(np.linalg.norm(y)) - rho)
    kkt = float(np.linalg.norm(r - nu * y)) / (1.0 + float(np.linalg.norm(tau)))
    tol = tolerance_value(tolerance)
    return common.own_record(label, method, accurate=max(stat / scale, ball, kkt) <= tol, iterations=iterations,
                             residuals={"stationarity_rel": stat / scale, "ball_rel": ball, "ball_kkt_rel": kkt})


class _Data:
    """A Theorem 5 input as dense matrices, with the layer (scene) or the dense route (program);
    a scene over :data:`SPARSE_ABOVE` edges as ``w`` and a sparse ``C`` (``sparse`` is True)."""

    def __init__(self, inp: PenaltyInput) -> None:
        self.inp = inp
        self.sparse = inp.scene is not None and inp.scene.n_edges > SPARSE_ABOVE
        if self.sparse:
            import scipy.sparse as sp

            scene = inp.scene
            self.w = np.asarray(scene.edge_weights, dtype=float)
            self.P = None  # diag(w), never formed
            self.x_hat = np.asarray(scene.x_hat, dtype=float)
            self.c = -self.w * self.x_hat
            self.C = sp.csr_array(scene.C, dtype=float)
            self.tau = np.asarray(scene.tau, dtype=float)
            self.n, self.q = self.w.size, self.C.shape[0]
            return
        if inp.scene is not None:
            scene = inp.scene
            # the size budget before the dense m x m P and q x m C (at 9,846 edges building them
            # took 265 s of a 341 s certify that then refused on this same check)
            common.check_size(scene.n_edges, "n")
            self.w = np.asarray(scene.edge_weights, dtype=float)
            self.P = np.diag(self.w)
            self.x_hat = np.asarray(scene.x_hat, dtype=float)
            self.c = -self.w * self.x_hat
            self.C = common.dense(scene.C).reshape(-1, scene.n_edges)
            self.tau = np.asarray(scene.tau, dtype=float)
        else:
            prog = inp.program
            self.P, self.c, self.C, self.tau = prog.P, prog.c, prog.C, prog.tau
        self.n, self.q = self.P.shape[0], self.C.shape[0]
        common.check_size(self.n, "n")

    @cached_property
    def layer(self) -> Any:
        from onnverify.programs import build_penalty

        return build_penalty(self.inp.scene, 1.0)

    @cached_property
    def mu(self) -> float:
        if self.sparse:  # the eigenvalues of diag(w) are its entries
            return float(self.w.min()) if self.n else 0.0
        return float(np.linalg.eigvalsh(self.P)[0]) if self.n else 0.0

    @cached_property
    def structure(self) -> dict[str, Any]:
        """:func:`structural_rank` of ``C`` with the consistency of ``tau`` (sparse route)."""
        return structural_rank(self.C, self.tau)

    @cached_property
    def sparse_least_violation(self) -> dict[str, Any]:
        """The least-violation point on the sparse route: ``tau`` projected on range(C) on the
        core (its pivot rows keep the projection of ``tau[core]``, the private rows ``tau``), then
        ``x_LV = argmin L s.t. C_r x = t_r`` (``C_r`` independent rows) by one sparse solve of
        ``C_r W^-1 C_r' y = -(t_r + C_r W^-1 c)``; ``W (x - x_hat) + C_r' y = 0`` by construction."""
        st = self.structure
        if st["rank"] is None:
            from onnverify.errors import OverBudgetError

            raise OverBudgetError(f"C: {st['method']}", field="C")
        private, pivots, core = st["private_rows"], st["pivots"], st["core_rows"]
        t_core = np.zeros(0)
        if core.size:
            A = self.C[core][:, st["core_cols"]].toarray()
            sol = np.linalg.lstsq(A, self.tau[core], rcond=None)[0]
            t_core = A @ sol  # the projection of tau[core] on range(C[core])
        rows = np.concatenate([private, pivots]).astype(int)
        pos = {int(r): k for k, r in enumerate(core)}
        t = np.concatenate([self.tau[private], t_core[[pos[int(r)] for r in pivots]]]) if rows.size else np.zeros(0)
        Cr = self.C[rows]
        x, y, _, _ = sparse_penalty_solve(self.w, self.c, Cr, t, math.inf)
        return {"x": x, "y": y, "rows": rows, "Cr": Cr, "violation": float(np.linalg.norm(self.C @ x - self.tau)),
                "consistent": bool(st["consistent"])}

    def exact_P_c(self) -> tuple[np.ndarray, np.ndarray]:
        """``P`` and ``-c`` over Q (for a scene ``-c = W x_hat`` exactly, not its float product)."""
        from certificates.exact import to_fractions

        if self.inp.scene is not None:
            wf = to_fractions(self.w)
            return to_fractions(self.P), wf * to_fractions(self.x_hat)
        return to_fractions(self.P), -to_fractions(self.c)

    def constrained_qp(self) -> Any:
        if self.inp.scene is not None:
            return self.layer.constrained_qp
        import scipy.sparse as sp
        from solvers import QP

        return QP(P=sp.csc_array(self.P), q=self.c, A=sp.csc_array(self.C), b=self.tau)

    def violation(self, x: np.ndarray) -> float:
        return float(np.linalg.norm(self.C @ np.asarray(x, dtype=float) - self.tau))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        if self.sparse:
            return self.w * np.asarray(x, dtype=float) + self.c
        return self.P @ np.asarray(x, dtype=float) + self.c

    def least_violation(self) -> tuple[np.ndarray, float, bool]:
        """``(x_LV, min ||Cx - tau||, tau in range(C))``: ``x_LV`` minimizes ``L`` over the least-violation set."""
        if self.sparse:
            lv = self.sparse_least_violation
            return lv["x"], lv["violation"], lv["consistent"]
        if self.inp.scene is not None:
            lv = self.layer.least_violation()
            return np.asarray(lv.x), float(lv.violation), bool(lv.consistent)
        if self.q == 0:
            return np.linalg.solve(self.P, -self.c), 0.0, True
        U, sv, Vt = np.linalg.svd(self.C, full_matrices=False)
        r = int(np.sum(sv > common.rank_tolerance(sv, self.C.shape)))
        t = (U[:, :r].T @ self.tau) / sv[:r]
        Vr = Vt[:r].T
        K = np.block([[self.P, Vr], [Vr.T, np.zeros((r, r))]])
        x_lv = np.linalg.solve(K, np.concatenate([-self.c, t]))[:self.n]
        viol = self.violation(x_lv)
        consistent = viol <= 1e-9 * max(1.0, float(np.linalg.norm(self.tau)))
        return x_lv, viol, bool(consistent)

    def penalty_solve(self, rho: float, *, backend: str, tolerance: Any, label: str) -> tuple[np.ndarray, SolveRecord]:
        """The minimizer of ``E_rho``: the layer on a scene, :func:`dense_penalty_solve` on a program;
        on the sparse route the layer where its own sparse route applies (full row rank and
        ``rho >= rho*``), else :func:`sparse_penalty_solve` (the layer's dual would be dense)."""
        if self.sparse and not backend.startswith("cvxpy") and not (
                self.structure["rank"] == self.q and rho >= float(self.layer.rho_star)):
            lv = self.sparse_least_violation
            nu_lower = 0.0 if lv["consistent"] else lv["violation"] / rho
            if lv["consistent"] and self.structure["rank"] != self.q:
                from onnverify.errors import OverBudgetError

                raise OverBudgetError("C: rank-deficient with consistent tau: the minimum-norm multiplier is not "
                                      "computed on the sparse route", field="C")
            x, y, nu, it = sparse_penalty_solve(self.w, self.c, self.C, self.tau, rho, nu_lower=nu_lower)
            record = _penalty_record(label, "sparse dual root (certificates: SuperLU of C W^-1 C' + nu I)",
                                     self.w * x, self.c, self.C, self.tau, x, y, nu, rho, tolerance, it)
            return x, record
        if self.inp.scene is not None:
            from onnverify.programs import build_penalty, solve

            program = build_penalty(self.inp.scene, rho)
            method = "cvxpy" if backend.startswith("cvxpy") else "structured"
            result = solve(program, backend=method, tolerance=common.solver_tolerance(tolerance))
            record = common.own_record(label, f"onnverify.build_penalty/{method}", accurate=bool(result.accurate),
                                       residuals={k: v for k, v in result.residuals.items() if isinstance(v, float)})
            return np.asarray(result.x), record
        x, y, nu = dense_penalty_solve(self.P, self.c, self.C, self.tau, rho)
        stat = float(np.linalg.norm(self.P @ x + self.c + self.C.T @ y))
        scale = 1.0 + float(np.linalg.norm(self.c)) + float(np.linalg.norm(self.C.T @ y))
        r = self.C @ x - self.tau
        ball = abs(float(np.linalg.norm(y)) - rho) / max(1.0, rho) if nu > 0 else max(0.0, float(np.linalg.norm(y)) - rho)
        kkt = float(np.linalg.norm(r - nu * y)) / (1.0 + float(np.linalg.norm(self.tau)))
        tol = tolerance_value(tolerance)
        record = common.own_record(label, "dense dual root (certificates)", accurate=max(stat / scale, ball, kkt) <= tol,
                                   residuals={"stationarity_rel": stat / scale, "ball_rel": ball, "ball_kkt_rel": kkt})
        return x, record


def _sparse_no_recheck(m: int) -> str:
    """Why a float violation on the sparse route stays at float rigor (its reason's last words)."""
    return (f"no exact recheck: the scene's {m} edges take the sparse route (over {SPARSE_ABOVE}), whose exact "
            "system is over the exact budget")


def _exact_multiplier_norm_sq(data: _Data) -> Fraction:
    """||lambda*||^2 exactly: the KKT system [[P, C'], [C, 0]] [x; y] = [-c; tau] over Q."""
    from certificates.exact import solve, to_fractions

    m, q = data.n, data.q
    if data.sparse:
        from certificates.errors import ExactArithmeticError

        raise ExactArithmeticError(f"C: the exact KKT system of side m + q = {m + q} is over the exact budget "
                                   "of the sparse route", field="C")
    Pf, mc = data.exact_P_c()
    K = np.empty((m + q, m + q), dtype=object)
    K[:, :] = Fraction(0)
    K[:m, :m] = Pf
    Cf = to_fractions(data.C)
    K[:m, m:], K[m:, :m] = Cf.T, Cf
    rhs = np.concatenate([mc, to_fractions(data.tau)])
    y = solve(K, rhs)[m:]
    return common.frac_dot(y, y)


#: thm:exact_penalty, as stated.
T5_LITERAL = (
    LiteralAssumption("rank_C_equals_q", "The constraint qualification rank(C) = q holds", "thm:exact_penalty"),
    LiteralAssumption("licq_threshold", "there exists a finite threshold rho* > 0 such that the linear independence "
                      "constraint qualification (LICQ) is satisfied", "thm:exact_penalty"),
)


def _rank_assumptions(data: _Data) -> tuple[list[Assumption], dict[str, Any]]:
    if data.sparse:
        info = data.structure
        holds = (info["rank"] == data.q) if info["clear"] else None
        rank = Assumption("rank_C_equals_q", T5_LITERAL[0].statement, holds,
                          f"rank(C) = {info['rank']}, q = {data.q} (exact, structural: {info['method']})",
                          None if info["rank"] is None else float(info["rank"] - data.q), source=T5_LITERAL[0].source)
    else:
        info = common.numerical_rank(data.C) if data.q else {"rank": 0, "clear": True}
        holds = (info["rank"] == data.q) if info["clear"] else None
        rank = Assumption("rank_C_equals_q", T5_LITERAL[0].statement, holds, f"rank(C) = {info['rank']}, q = {data.q}",
                          float(info["rank"] - data.q), source=T5_LITERAL[0].source)
    licq = Assumption("licq_threshold", T5_LITERAL[1].statement, holds,
                      "the constraints Cx = tau are linear: LICQ is rank(C) = q (their gradients are the rows of C); "
                      "the tight threshold ||lambda*||_2 is finite wherever they are consistent", None,
                      source=T5_LITERAL[1].source)
    return [rank, licq], info


def _convex_assumption(data: _Data) -> Assumption:
    return Assumption("task_strongly_convex", "L(x) = 1/2 x'Px + c'x with P positive definite (a precondition of this "
                      "computation: E_rho then has exactly one minimizer)", data.mu > 1e-12 * max(1.0, abs(data.mu)),
                      f"lambda_min(P) = {data.mu:.6g}", data.mu, literal=False)


class _T5Base(Claim):
    input_kind = "penalty"
    units = "1"
    source = "thm:exact_penalty, def:constraint_violation, eq:penalty_function"
    literal_assumptions = T5_LITERAL

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, PenaltyInput):
            raise TypeError(f"expected a PenaltyInput, got {type(input).__name__}")
        return {"scene": None if input.scene is None else common.encode_scene(input.scene),
                "program": None if input.program is None else input.program.to_dict(),
                "rho_star": input.rho_star, "margin": input.margin}

    def decode(self, data: Mapping[str, Any]) -> PenaltyInput:
        scene = data.get("scene")
        program = data.get("program")
        return PenaltyInput(None if scene is None else common.decode_scene(scene), rho_star=data.get("rho_star"),
                            margin=data.get("margin", 1e-2),
                            program=None if program is None else ProgramInput.from_dict(program))

    def from_user(self, scene: Any = None, design: Any = None) -> PenaltyInput | None:
        if scene is None or getattr(scene, "n_constraints", 0) == 0:
            return None
        return PenaltyInput(scene)

    def from_program(self, *, P: Any, c: Any, C: Any, tau: Any, rho_star: float | None = None,
                     name: str = "user program") -> PenaltyInput:
        """A user's own program ``min 1/2 x'Px + c'x + rho ||Cx - tau||_2`` (fields validated, named in
        :class:`ClaimInputError`; rank(C) < q or P not positive definite are reported as assumptions)."""
        return PenaltyInput(program=ProgramInput(P=P, c=c, C=C, tau=tau, name=name), rho_star=rho_star)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from certificates.catalog.onn_consensus import consensus_inputs

        # The theorem's threshold is the tight one (rho_star=None): a user's guess below it would
        # be rejected as a guess (ASSUMPTIONS_UNMET), never "refute" the theorem.
        scenes = consensus_inputs(with_eta=False, min_cycles=1).map(lambda c: PenaltyInput(c.scene))
        programs = common.program_strategy(rows="full").map(lambda p: PenaltyInput(program=p))
        return st.one_of(scenes, programs)


@certificates.register
class ExactPenalty(_T5Base):
    """T5.exact_penalty on a scene (``from_user(scene=...)``) or on a user's own program
    (``certificates.claim("T5.exact_penalty").from_program(P=..., c=..., C=..., tau=...)``).

    A user's ``rho_star`` below the tight threshold ``||lambda*||_2`` is rejected as a threshold
    (ASSUMPTIONS_UNMET, ``supplied_threshold_valid``): Theorem 5's ``rho*`` is existential, so a
    wrong guess says nothing about the theorem.
    """

    id = "T5.exact_penalty"
    for_all = True
    search_space = ("small connected scenes (3-6 nodes, >= 1 cycle, weights in [0.25, 4]) with their fundamental-"
                    "cycle C, and user programs on 2-5 unknowns (P = B'B + dI, random C with fewer rows than unknowns)")
    statement = ("For rho >= rho*, every (local) minimizer of L(x) + rho ||Cx - tau||_2 is feasible and solves "
                 "min_{Cx=tau} L (rank C = q, LICQ).")
    reading = ("rho* is existential in the paper ('there exists a finite threshold'); the smallest valid one is "
               "rho*_tight = ||lambda*||_2, lambda* the multiplier of min_{Cx=tau} L (solved through solvers with the "
               "chosen backend): for rho >= ||lambda*|| the constrained minimizer x_c satisfies 0 in grad L(x_c) + "
               "rho C' d||.||(0) (the subgradient ball contains lambda*/rho) and E_rho is strictly convex, so x_c is "
               "its only minimizer. Checked: at rho = the user's rho* if given (after checking it is >= ||lambda*||, "
               "exactly over the rationals where it is close), else rho*_tight (1 + margin), the minimizer x_rho of "
               "E_rho (onnverify.build_penalty on a scene, the dense dual root on a program) equals x_c: measured "
               "||x_rho - x_c|| / max(1, ||x_c||) == 0. Also reported: at rho*_tight (1 - margin) the minimizer is "
               "infeasible (the threshold is tight). Scenes over 400 edges: rank(C) = q exactly from C's structure "
               "(private columns, an exact rational core), lambda_min(P) = min w, and the penalty below rho* by the "
               "same dual root on a sparse factorization of C W^-1 C' + nu I, residuals recomputed.")
    assumption_statements = ("rank(C) = q", "LICQ with a finite threshold", "P positive definite")

    def canonical_input(self) -> PenaltyInput:
        from certificates.catalog.onn_consensus import canonical_scene

        return PenaltyInput(canonical_scene())

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import solvers

        if not isinstance(input, PenaltyInput):
            raise ClaimInputError(f"input: expected a PenaltyInput, got {type(input).__name__}", field="input")
        data = _Data(input)
        literal, info = _rank_assumptions(data)
        assumptions = literal + [_convex_assumption(data)]
        if any(a.holds is not True for a in assumptions):
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), 0.0, None, (), tuple(assumptions))
        stol = common.solver_tolerance(tolerance)
        sol_c = solvers.solve(data.constrained_qp(), backend=backend, tolerance=stol)
        records = [SolveRecord.from_solution("constrained min_{Cx=tau} L", sol_c, tolerance=stol)]
        if sol_c.x is None or sol_c.y is None:
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions, solutions=records), 0.0, None, (), tuple(assumptions),
                            tuple(records))
        x_c = np.asarray(sol_c.x)
        rho_tight = float(np.linalg.norm(sol_c.y))
        quantities = [Quantity("rho_star_tight", rho_tight, "1", "||lambda*||_2 from the constrained solve")]
        if input.scene is not None:
            quantities.append(Quantity("rho_star_layer", float(data.layer.rho_star), "1",
                                       "onnverify's rho* (min-norm multiplier)"))
        constants = [FreeConstant(
            "rho_star", "user" if input.rho_star is not None else "tightest",
            input.rho_star if input.rho_star is not None else rho_tight, "1",
            "rho* is existential ('there exists a finite threshold rho* > 0'); every rho* >= ||lambda*||_2 is a valid "
            "one and ||lambda*||_2 is the smallest, so the conclusion at it implies the conclusion for every valid rho*",
            f"the conclusion holds for every rho >= ||lambda*||_2 = {rho_tight:.6g} and fails for rho < it (the "
            "minimizer of E_rho is then infeasible)", rho_tight)]
        if input.rho_star is not None:
            user = input.rho_star
            near = abs(user - rho_tight) <= 1e-6 * max(1.0, rho_tight)
            valid: bool | None = user >= rho_tight
            how = "float"
            if near and common.exact_allowed(data.n + data.q):
                from certificates.exact import to_fraction

                valid, how = to_fraction(user) ** 2 >= _exact_multiplier_norm_sq(data), "exact"
            elif near:
                valid = None
            assumptions.append(Assumption(
                "supplied_threshold_valid", "the supplied rho* is a valid threshold: rho* >= ||lambda*||_2 (the "
                "smallest rho for which the conclusion holds)", valid,
                f"rho* = {user:.6g} {'>=' if valid else '<'} ||lambda*||_2 = {rho_tight:.6g} ({how})" +
                ("" if valid else "; this rejects the supplied rho*, not Theorem 5 (its rho* is existential and "
                 "||lambda*||_2 is a valid one); below ||lambda*||_2 the minimizer of E_rho is infeasible"),
                user - rho_tight, source="thm:exact_penalty", literal=False))
            if valid is not True:
                return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                       assumptions=assumptions, solutions=records), 0.0, None, tuple(quantities),
                                tuple(assumptions), tuple(records), constants=tuple(constants))
        rho_check = input.rho_star if input.rho_star is not None else rho_tight * (1 + input.margin)
        x_above, rec_above = data.penalty_solve(max(rho_check, 1e-300), backend=backend, tolerance=tolerance,
                                                label=f"penalty at rho = {rho_check:.6g}")
        records.append(rec_above)
        quantities += [
            Quantity("rho_checked", rho_check, "1", "the penalty weight the claim is checked at"),
            Quantity("margin", input.margin, "1", "relative offset of the cross-check weights from rho*_tight"),
            Quantity("violation_at_rho_checked", data.violation(x_above), "1", "||C x_rho - tau||_2"),
        ]
        if rho_tight > 0:
            rho_below = rho_tight * (1 - input.margin)
            x_below, rec_below = data.penalty_solve(rho_below, backend=backend, tolerance=tolerance,
                                                    label=f"penalty just below rho* ({rho_below:.6g})")
            records.append(rec_below)
            quantities += [
                Quantity("rho_below", rho_below, "1", "rho*_tight (1 - margin)"),
                Quantity("violation_below", data.violation(x_below), "1",
                         "||C x_rho - tau||_2 just below the threshold (> 0: the threshold is tight)"),
            ]
        scale = max(1.0, float(np.linalg.norm(x_c)))
        measured = float(np.linalg.norm(x_above - x_c)) / scale
        quantities.append(Quantity("distance_to_constrained", measured, "1", "||x_rho - x_c|| / max(1, ||x_c||)"))
        band = band_for(tolerance, 1.0, factor=100.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, to_fraction

            # At a valid rho (>= ||lambda*||, exactly) x_c is the minimizer: a float disagreement
            # is then the solver's, not the theorem's (the recheck does not confirm it).
            if data.sparse:
                return None, Rigor.EXACT  # the sparse route is over the exact KKT budget: no recheck here
            # carried out: an exactly singular KKT system decided nothing and does not confirm (False)
            return common.carried_out(recheck_violation(
                lambda: (to_fraction(rho_check) ** 2, _exact_multiplier_norm_sq(data)), sense=">=")())

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=records, recheck=recheck,
                          no_recheck=_sparse_no_recheck(data.n))
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(records),
                        constants=tuple(constants))


def _exact_least_violation(data: _Data) -> tuple[np.ndarray, np.ndarray]:
    """x_LV = argmin {L(x) : x in argmin ||Cx - tau||} and grad L(x_LV), exactly over Q."""
    from certificates.exact import solve, to_fractions

    C, m = data.C, data.n
    if data.sparse:
        from certificates.errors import ExactArithmeticError

        raise ExactArithmeticError(f"C: the exact least-violation system on {m} unknowns is over the exact budget "
                                   "of the sparse route", field="C")
    Cf, tau = to_fractions(C), to_fractions(data.tau)
    x_ls = _exact_lstsq(Cf, tau)
    pivots = _pivot_rows(C)
    Cp = Cf[pivots]
    t = Cp @ x_ls  # the reachable part of tau on independent rows
    p = len(pivots)
    Pf, mc = data.exact_P_c()
    K = np.empty((m + p, m + p), dtype=object)
    K[:, :] = Fraction(0)
    K[:m, :m] = Pf
    K[:m, m:], K[m:, :m] = Cp.T, Cp
    rhs = np.concatenate([mc, t])
    x = solve(K, rhs)[:m]
    return x, common.fmat_mul(Pf, x) - mc


def _infeasible_assumptions(data: _Data) -> tuple[list[Assumption], tuple[np.ndarray, float, bool]]:
    literal, _ = _rank_assumptions(data)
    lv = data.least_violation()
    x_lv, violation, consistent = lv
    premise = Assumption("constraints_infeasible", INFEASIBLE_LITERAL[2].statement, not consistent,
                         f"least violation min ||Cx - tau|| = {violation:.3g}", violation,
                         source=INFEASIBLE_LITERAL[2].source)
    return literal + [premise], lv


#: The sentence's own premise and the theorem it interprets (thm:exact_penalty).
INFEASIBLE_LITERAL = T5_LITERAL + (
    LiteralAssumption("constraints_infeasible", "the contextual constraints become infeasible (tau not in range(C))",
                      "line 590 (thm:exact_penalty, Interpretation)"),
)


@certificates.register
class Infeasible(_T5Base):
    """T5.infeasible: the interpretation's sentence, which no computation can judge as stated.

    "When contextual constraints become infeasible ..., the exact penalty method gracefully handles
    infeasibility" is informal ("gracefully" is not defined) and lies outside Theorem 5: the theorem
    assumes rank(C) = q, which makes Cx = tau consistent, so infeasible constraints need rank(C) < q.
    The two premises exclude each other, so this id is ASSUMPTIONS_UNMET on every input (naming
    the one that fails) and is never REFUTED; what the penalty does on inconsistent constraints
    is reported here and judged under the named reading ``T5.infeasible.least_violation``.
    """

    id = "T5.infeasible"
    source = "thm:exact_penalty (interpretation), def:constraint_violation"
    literal_assumptions = INFEASIBLE_LITERAL
    search_space = "small scenes and user programs whose first constraint row is repeated with another right-hand side"
    statement = "When Cx = tau is inconsistent, the exact penalty method handles the infeasibility gracefully."
    reading = ("Not judged: the sentence is informal and outside Theorem 5's hypotheses (rank(C) = q makes Cx = tau "
               "consistent; inconsistent constraints need rank(C) < q). Every certificate checks both premises and "
               "says ASSUMPTIONS_UNMET naming the one that fails; on inconsistent constraints it reports the "
               "least-violation point x_LV and ||grad L(x_LV)|| (0 iff the penalty is exact there). The named "
               "reading T5.infeasible.least_violation formalizes 'gracefully' as 'exactness carries over'.")
    assumption_statements = ("rank(C) = q (Theorem 5)", "tau is not in range(C) (the sentence's premise)")

    def canonical_input(self) -> PenaltyInput:
        return PenaltyInput(inconsistent_scene())

    def strategy(self) -> Any:
        return _inconsistent_inputs()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, PenaltyInput):
            raise ClaimInputError(f"input: expected a PenaltyInput, got {type(input).__name__}", field="input")
        data = _Data(input)
        assumptions, (x_lv, violation, consistent) = _infeasible_assumptions(data)
        note = ("the sentence is informal and outside Theorem 5's hypotheses (rank(C) = q makes Cx = tau consistent); "
                "the named reading T5.infeasible.least_violation judges what the penalty does")
        assumptions = [a if a.holds is not False else Assumption(a.name, a.statement, False, f"{a.witness}; {note}",
                                                                 a.margin, source=a.source) for a in assumptions]
        quantities = [Quantity("least_violation", violation, "1", "min_x ||Cx - tau||_2")]
        if not consistent:
            grad = data.gradient(x_lv)
            quantities.append(Quantity("grad_L_at_x_LV", float(np.linalg.norm(grad)), "1",
                                       "||grad L(x_LV)|| (0 iff x_LV minimizes E_rho for every rho)"))
        if not any(a.holds is False for a in assumptions):
            # Both premises at once cannot happen (rank(C) = q makes tau reachable): only an
            # unclear rank decision gets here, and then nothing is decided.
            assumptions.append(Assumption("premises_compatible", "rank(C) = q and tau not in range(C) at once", None,
                                          "contradictory premises (numerically unclear input)", None, literal=False))
        decision = decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
        return Evidence(decision, 0.0, None, tuple(quantities), tuple(assumptions))


@certificates.register
class InfeasibleLeastViolation(_T5Base):
    """T5.infeasible.least_violation: "gracefully" read as "exactness carries over" (a named reading)."""

    id = "T5.infeasible.least_violation"
    reading_of = "T5.infeasible"
    for_all = True
    relaxes = ("rank_C_equals_q", "licq_threshold")
    relaxation = ("Theorem 5's rank(C) = q (and LICQ) is dropped: it makes Cx = tau consistent, while the sentence "
                  "is about inconsistent constraints, which need rank(C) < q; 'handles gracefully' is read in the "
                  "strongest way, as exactness carrying over to the least-violation problem")
    source = "thm:exact_penalty (interpretation), def:constraint_violation"
    literal_assumptions = INFEASIBLE_LITERAL
    search_space = "small scenes and user programs whose first constraint row is repeated with another right-hand side"
    statement = ("(reading of T5.infeasible) When Cx = tau is inconsistent, for all large rho the minimizer of "
                 "L + rho ||Cx - tau||_2 is the least-violation solution x_LV = argmin {L(x) : C'Cx = C'tau}.")
    reading = ("Since v is differentiable at x_LV (v(x_LV) > 0) with C'(C x_LV - tau) = 0, grad E_rho(x_LV) = "
               "grad L(x_LV) for every rho, so x_LV minimizes E_rho for some (then every) rho iff grad L(x_LV) = 0: "
               "measured ||grad L(x_LV)|| / max(1, ||c||) == 0, confirmed exactly over the rationals for a "
               "refutation. The penalty solves at rho_j = s 10^j, j = 0..3, s = max(1, ||grad L(x_LV)||), show "
               "x_rho -> x_LV only as O(1/rho) (distances and fitted slope reported). The l1 penalty, being "
               "polyhedral, is exact for the l1 least-violation problem; the paper's l2 one is not. A REFUTED here "
               "is about this reading, never about T5.infeasible or Theorem 5.")
    assumption_statements = ("tau is not in range(C) (the constraints are inconsistent)", "P positive definite")

    def canonical_input(self) -> PenaltyInput:
        return PenaltyInput(inconsistent_scene())

    def strategy(self) -> Any:
        return _inconsistent_inputs()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, PenaltyInput):
            raise ClaimInputError(f"input: expected a PenaltyInput, got {type(input).__name__}", field="input")
        data = _Data(input)
        reported, (x_lv, violation, consistent) = _infeasible_assumptions(data)
        reported = [a if a.name not in self.relaxes else
                    Assumption(a.name, a.statement, a.holds, f"{a.witness} (relaxed by this reading: reported, "
                               "not required)", a.margin, source=a.source) for a in reported]
        convex = _convex_assumption(data)
        assumptions = reported + [convex]
        decide_on = [a for a in assumptions if a.name not in self.relaxes]
        if any(a.holds is False for a in decide_on):
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=decide_on), 0.0, None, (), tuple(assumptions))
        grad = data.gradient(x_lv)
        normal = data.C.T @ (data.C @ x_lv - data.tau)
        tol = tolerance_value(tolerance)
        gscale = max(1.0, float(abs(data.C).max()) * float(np.abs(data.tau).max(initial=1.0)))
        # x_LV must satisfy the normal equations C'(Cx - tau) = 0 and minimize L on that set:
        # grad L(x_LV) orthogonal to ker C.
        if data.sparse:
            # dist(grad, range C') <= ||grad + C_r' y|| for the multiplier y of the reduced rows
            # (an upper bound of the dense route's max |Z' grad|, Z orthonormal in ker C)
            lv = data.sparse_least_violation
            reduced = float(np.linalg.norm(grad + lv["Cr"].T @ lv["y"]))
        else:
            Z, _ = common.orthonormal_null_basis(data.C, data.n)
            reduced = float(np.abs(Z.T @ grad).max(initial=0.0))
        lv_ok = (float(np.abs(normal).max(initial=0.0)) <= 10 * tol * gscale
                 and reduced <= 10 * tol * max(1.0, float(np.abs(data.c).max(initial=0.0))))
        records = [common.own_record("least-violation solution", "least_violation", accurate=lv_ok,
                                     residuals={"normal_equations_abs": float(np.abs(normal).max(initial=0.0)),
                                                "reduced_gradient_abs": reduced})]
        s = max(1.0, float(np.linalg.norm(grad)))
        rhos = [s * 10.0**j for j in range(4)]
        dists, viols = [], []
        for rho in rhos:
            x_rho, rec = data.penalty_solve(rho, backend=backend, tolerance=tolerance, label=f"penalty at rho = {rho:.4g}")
            records.append(rec)
            dists.append(float(np.linalg.norm(x_rho - x_lv)))
            viols.append(data.violation(x_rho))
        scale = max(1.0, float(np.linalg.norm(x_lv)))
        # x_LV minimizes E_rho for some (then every) rho iff grad L(x_LV) = 0: see the reading.
        measured = float(np.linalg.norm(grad)) / max(1.0, float(np.linalg.norm(data.c)))
        pos = [(r, d) for r, d in zip(rhos, dists) if d > 0]
        slope = (float(np.polyfit(np.log([p[0] for p in pos]), np.log([p[1] for p in pos]), 1)[0])
                 if len(pos) >= 2 else None)
        quantities = [
            Quantity("least_violation", violation, "1", "min_x ||Cx - tau||_2"),
            Quantity("grad_L_at_x_LV", float(np.linalg.norm(grad)), "1", "||grad L(x_LV)|| (0 iff the penalty is exact)"),
            Quantity("distance_at_largest_rho", dists[-1] / scale, "1", "||x_rho - x_LV|| / max(1, ||x_LV||)"),
            Quantity("distance_at_smallest_rho", dists[0] / scale, "1", "||x_rho - x_LV|| / max(1, ||x_LV||)"),
            Quantity("excess_violation_at_largest_rho", viols[-1] - violation, "1", "v(x_rho) - min v"),
            Quantity("fitted_slope_log_distance_vs_log_rho", slope, "1", "-1 for an O(1/rho) approach"),
        ]
        artifacts = {"plots": [{"type": "series", "title": "T5.infeasible: ||x_rho - x_LV|| vs rho",
                                "x": rhos, "ys": {"||x_rho - x_LV||": dists, "v(x_rho) - min v":
                                                  [v - violation for v in viols]},
                                "xlabel": "rho", "ylabel": "distance", "logx": True, "logy": True}]}
        band = band_for(tolerance, 1.0, factor=100.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, to_fractions

            if data.sparse:
                return None, Rigor.EXACT  # the sparse route is over the exact budget: no recheck here

            def compute() -> tuple[Any, Any]:
                x, g = _exact_least_violation(data)
                r = common.fmat_mul(to_fractions(data.C), x) - to_fractions(data.tau)
                if common.frac_dot(r, r) == 0:
                    from certificates.errors import ExactArithmeticError

                    raise ExactArithmeticError("tau: exactly in range(C)", field="tau")
                return common.frac_dot(g, g), 0

            # carried out: tau exactly in range(C) (the float infeasibility is not real) or a failed exact
            # step decided nothing and does not confirm (False)
            return common.carried_out(recheck_violation(compute, sense="==")())

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=decide_on, solutions=records, recheck=recheck,
                          no_recheck=_sparse_no_recheck(data.n))
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(records), artifacts)


def _inconsistent_inputs() -> Any:
    """Small scenes whose first fundamental cycle is constrained twice, to tau_0 and tau_0 + offset
    (inconsistent unless offset = 0), and user programs built the same way."""
    from hypothesis import strategies as st

    from certificates.catalog.onn_consensus import consensus_inputs

    def duplicate(c: Any, offset: float) -> PenaltyInput:
        import scipy.sparse as sp

        scene = c.scene
        C = common.dense(scene.C)
        tau = np.asarray(scene.tau, dtype=float)
        return PenaltyInput(scene.replace_constraints(sp.csr_array(np.vstack([C, C[:1]])),
                                                      np.concatenate([tau, tau[:1] + offset])))

    scenes = st.builds(duplicate, consensus_inputs(with_eta=False, min_cycles=1),
                       st.floats(0.1, 3.0) | st.floats(-3.0, -0.1))
    programs = common.program_strategy(rows="duplicate").map(lambda p: PenaltyInput(program=p))
    return st.one_of(scenes, programs)


def inconsistent_scene(*, offset: float = 1.0, x_hat: Sequence[float] = (1.0, -0.5, 0.25)) -> Any:
    """A triangle whose one cycle is constrained twice, to ``tau = 0.5`` and ``0.5 + offset``
    (inconsistent for ``offset != 0``)."""
    import scipy.sparse as sp

    from onnverify.scene import Scene

    row = [1.0, 1.0, -1.0]
    return Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c"), ("a", "c")],
                 x_hat=list(x_hat), C=sp.csr_array(np.array([row, row])), tau=[0.5, 0.5 + offset],
                 name="T5 inconsistent triangle")
