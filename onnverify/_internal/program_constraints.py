"""Rank and consistency of ``C x = tau``, with the conflicting rows named.

Fundamental-cycle constraints are full row rank by construction (``C`` restricted to the
closing edges is the identity), so they pass without work. When ``C`` lies in the cycle space
(``C B1 = 0``) and has one row per fundamental cycle, ``C = M C_f`` with ``M = C[:, closing]``,
and rank is decided by a sparse LU of ``M``. Otherwise a dense pivoted QR of ``C^T`` finds
the first dependent row and the combination of earlier rows that reproduces it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from onnverify.errors import ConstraintError, OverBudgetError

# Dense QR of C^T beyond this many entries would dominate every build.
_DENSE_BUDGET = 8_000_000


@dataclass(frozen=True, eq=False)
class ConstraintAnalysis:
    """How ``C`` relates to the cycle space of the graph.

    ``spans_cycle_space``: the rows of ``C`` are a basis of ``ker B1^T``, so
    ``{x : Cx = tau} = x0 + Im(B1)``; then ``M = C[:, closing]`` is nonsingular and ``lu_M`` its
    factorization (``None`` when ``M`` is the identity).
    """

    full_row_rank: bool
    spans_cycle_space: bool
    in_cycle_space: bool
    closing_edges: np.ndarray
    lu_M: object | None
    method: str


def _in_cycle_space(C: sp.sparray, B1: sp.sparray) -> bool:
    CB = sp.csr_array(C @ B1)
    scale = max(1.0, float(abs(C).max()) if C.nnz else 1.0)
    return CB.nnz == 0 or float(abs(CB).max()) <= 1e-12 * scale


def analyze_constraints(scene, *, program: str, check_rank: bool = True) -> ConstraintAnalysis:
    """Decide whether ``C`` has full row rank and spans the cycle space; raise
    :class:`ConstraintError` naming the dependent rows (and whether ``tau`` is consistent on them)
    when ``check_rank`` and ``C`` is rank-deficient."""
    C, tau = scene.C, scene.tau
    closing = scene.forest.nontree_edges
    q = C.shape[0]
    if scene.constraints_kind == "fundamental":
        return ConstraintAnalysis(True, True, True, closing, None, "fundamental")
    in_cs = _in_cycle_space(C, scene.B1) if q else True
    if in_cs and q == scene.cycle_space_dim:
        M = sp.csc_array(C[:, closing])
        try:
            lu = spla.splu(M)
            diag = np.abs(lu.U.diagonal())
            ok = diag.min(initial=np.inf) > 1e-12 * max(1.0, diag.max(initial=0.0))
        except RuntimeError:
            ok = False
        if ok:
            return ConstraintAnalysis(True, True, True, closing, lu, "cycle-basis")
    if q == 0:
        return ConstraintAnalysis(True, scene.cycle_space_dim == 0, True, closing, None, "empty")
    full = _dense_rank_check(C, tau, program=program, raise_on_fail=check_rank)
    return ConstraintAnalysis(full, False, in_cs, closing, None, "qr")


def _dense_rank_check(C, tau, *, program: str, raise_on_fail: bool) -> bool:
    q, m = C.shape
    if q * m > _DENSE_BUDGET:
        raise OverBudgetError(
            f"C: checking the rank of a {q}x{m} constraint matrix densely exceeds the budget of "
            f"{_DENSE_BUDGET} entries; use fundamental-cycle constraints or rows spanning the cycle space",
            field="C",
        )
    Ct = C.toarray().T
    # Unpivoted QR: |R_jj| is the part of row j not explained by rows 0..j-1, so the first
    # small one names the first row that depends on earlier rows.
    R = la.qr(Ct, mode="r")[0][:q, :q] if m >= q else la.qr(Ct, mode="r")[0]
    diag = np.abs(np.diag(R)) if R.shape[0] >= q else np.concatenate([np.abs(np.diag(R)), np.zeros(q - R.shape[0])])
    norms = np.linalg.norm(Ct, axis=0)
    tol = max(q, m) * np.finfo(float).eps * 100
    small = diag <= tol * np.maximum(norms, 1.0)
    rank = int(q - small.sum())
    if not small.any():
        return True
    if not raise_on_fail:
        return False
    dependent = int(np.flatnonzero(small)[0])
    piv = np.concatenate([np.flatnonzero(~small[:dependent]), [dependent]])
    rank_before = piv.size - 1
    independent = piv[:rank_before]
    coef, *_ = np.linalg.lstsq(Ct[:, independent], Ct[:, dependent], rcond=None)
    involved = [(int(independent[i]), float(c)) for i, c in enumerate(coef) if abs(c) > 1e-9]
    involved.sort()
    combo = " ".join(f"{c:+.6g}*row{r}" for r, c in involved) or "0"
    rows = sorted([dependent] + [r for r, _ in involved])
    implied = float(sum(c * tau[r] for r, c in involved))
    gap = abs(tau[dependent] - implied)
    consistent = gap <= 1e-9 * max(1.0, float(np.abs(tau).max(initial=0.0)))
    if consistent:
        raise ConstraintError(
            f"C: rows {rows} are linearly dependent (row{dependent} = {combo}); rank {rank} < "
            f"{q} rows. tau is consistent on them, so the constraint is redundant: remove row "
            f"{dependent}. {program} needs C with full row rank.",
            field="C", rows=rows, rank=rank, consistent=True,
        )
    raise ConstraintError(
        f"C, tau: rows {rows} conflict: row{dependent} = {combo}, so tau[{dependent}] must be "
        f"{implied:.6g}, but tau[{dependent}] = {tau[dependent]:.6g}; no x satisfies Cx = tau. "
        f"Fix tau, or use build_penalty (least-violation answer) instead of {program}.",
        field="tau", rows=rows, rank=rank, consistent=False,
    )
