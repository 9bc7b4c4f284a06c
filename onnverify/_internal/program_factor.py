"""Sparse LU factorizations with the options that suit each matrix class.

SuperLU's defaults (partial pivoting with threshold 1, no symmetric mode) let pivoting undo the
fill-reducing ordering of a symmetric matrix: on a grounded graph Laplacian with 2e4 nodes that
costs 30x (7.3 s against 0.23 s for the same ordering with ``SymmetricMode``), measured by
``benchmarks/bench_programs.py``. Symmetric matrices are therefore factorized with the minimum
degree ordering of ``A' + A`` and ``SymmetricMode``, diagonal pivots preferred.

Symmetric positive definite matrices (grounded graph Laplacians, reduced Hessians, ``C W^-1 C'``)
go to :func:`spd_factor`: CHOLMOD (scikit-sparse, the optional ``cholmod`` extra, on the system
SuiteSparse) from ``CHOLMOD_MIN_UNKNOWNS`` unknowns on when it is installed, QDLDL otherwise (the
LDL' factorization with AMD ordering that OSQP uses, already a dependency through
``solvers.direct``; on grounded Laplacians of random geometric graphs it is 1.4-1.75x faster than
SuperLU in symmetric mode). SuperLU remains the fallback on a zero (QDLDL) or non-positive
(CHOLMOD) pivot. ``$ONNVERIFY_FACTORIZATION`` (``auto``, ``cholmod``, ``qdldl``, ``superlu``)
forces the first choice.

The rule is measured by ``benchmarks/bench_factorization.py`` (grounded weighted Laplacians,
``spd_factor(U, upper=True, method=...)`` + one solve; medians of process CPU time, alternating
rounds, single-threaded BLAS, 2 shared cores; CHOLMOD in its ``auto`` mode with its default
ordering, AMD then METIS when AMD fills in badly), as the ratio CHOLMOD / QDLDL, with Debian 12's
SuiteSparse 5.12 on the reference (netlib) BLAS, and [with OpenBLAS 0.3.21 as the BLAS]:

=========== ======= ========= ========= ============== =========== ===========
graph        edges  unknowns   nnz(L)  QDLDL f+s ms    f+s ratio   re-solve
=========== ======= ========= ========= ============== =========== ===========
geometric     910       201     1.5e3        0.27          1.41        1.11
geometric    3001       628     6.9e3        1.02          1.22        0.80
geometric    5010      1051     1.3e4        1.74          1.18        0.75
geometric   10334      2104     2.8e4        3.50      1.18 [1.11]  0.73 [0.66]
geometric   20928      4209     6.3e4        8.93          0.91        0.69
geometric   31349      6313     9.7e4        16.3      0.86 [0.95]  0.82 [0.83]
geometric  104260     21047     3.8e5        79.3      0.82 [0.83]  1.24 [0.91]
geometric  314805     63147     1.8e6         366          1.10        2.14
geometric 1047849    210492     6.7e6        2210      0.87 [0.84]  1.26 [1.54]
scale-free    975       199     4.2e3        0.86          0.99        0.91
scale-free   2975       599     4.5e4        3.54          1.89        2.26
scale-free   4975       999     1.0e5        9.54          1.64        2.32
scale-free   9975      1999     3.4e5        65.6      1.26 [0.42]  2.06 [0.61]
scale-free  19975      3999     1.2e6        1001          0.64        1.52
scale-free  29975      5999     2.5e6        4471      0.65 [0.09]  1.02 [0.64]
=========== ======= ========= ========= ============== =========== ===========

(f+s: factor + one solve; re-solve: one more solve with the factor; each ratio from one run, the
2e4-edge rows and the bracketed OpenBLAS ones from a second and a third; 16 right-hand sides at once
cost CHOLMOD 0.3-0.8x QDLDL's column-by-column solves at every size. Scale-free graphs above
3e4 edges were not run: QDLDL needs 166 s at 1e5 edges, CHOLMOD extrapolated past the 20 s
budget.) CHOLMOD loses up to about 2e3 unknowns (its setup and, on the reference BLAS, its
supernodal kernels) and wins from about 4e3 on both families (0.91 and 0.64 at 4.2e3 and 4.0e3
unknowns): hence ``CHOLMOD_MIN_UNKNOWNS = 4000``; single ratios scatter by about 0.15 on the
shared machine (1.10 at 6.3e4 unknowns). CHOLMOD's supernodal factorization
calls the BLAS: with OpenBLAS it is 11x faster than QDLDL on the scale-free graph at 3e4 edges,
against 1.5x on the reference BLAS. Its single-right-hand-side re-solve is slower than QDLDL's
from 1e5 edges on (1.2-2.1x): a prepared program re-solving one frame at a time at that size
may prefer ``ONNVERIFY_FACTORIZATION=qdldl``. METIS alone was 1.8-3.4x slower than the default
ordering and the supernodal mode alone 0.9-1.8x, so neither is forced.

The table above hands CHOLMOD the upper triangle, which it must first transpose (and, as a
``csc_array``, scikit-sparse converts it again, with a warning): 0.3 ms of a 3 ms factor+solve at
2e3 unknowns. The structured CPL's one factor+solve assembles instead the triangle its
factorization reads (:func:`grounded_laplacian_lower` for CHOLMOD), and on graphs with small
separators (not small-world) takes CHOLMOD from ``CHOLMOD_MIN_UNKNOWNS_COLD`` unknowns on, in
its simplicial mode up to ``CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS``; measured by
``benchmarks/bench_scale_core.py --cold-factorizations`` (assembly + factor + solve, CPU medians,
alternating rounds, the reference BLAS, 2 shared cores: single ratios scatter by about 0.07; on
geometric scenes CHOLMOD's automatic mode is the simplicial one up to 1e5 edges, so there the two
columns differ by that noise alone):

=========== ======= ========= ============== ====================== =================
graph        edges  unknowns  QDLDL a+f+s ms CHOLMOD simplicial      CHOLMOD auto
=========== ======= ========= ============== ====================== =================
geometric     926       209        0.37           1.05                   0.99
geometric    1964       418        0.68           0.95                   0.94
geometric    5003      1049        1.81           1.03                   0.96
geometric   10267      2103        3.38           0.90                   0.84
geometric   20656      4207        7.09           0.82                   0.81
geometric  104543     21048        59.4           0.74                   0.67
geometric  313697     63140         280           0.71                   0.80
grid         1012       528        0.78           1.04                   0.87
grid         1984      1023        1.23           0.89                   0.80
grid         5100      2600        2.92           0.86                   0.89
grid         9940      5040        5.27           0.89                   2.05
grid        40044     20163          31           0.94                   1.63
grid        99904     50175         118           0.97                   1.41
grid       300312    150543         778           1.12                   1.10
=========== ======= ========= ============== ====================== =================

(CHOLMOD's automatic mode turns supernodal once flops / nnz(L) >= 40, where the reference BLAS
makes it up to 2x slower than QDLDL: grids from 5e3 unknowns. At 1e6 edges, one run: geometric
simplicial 1.28 s, automatic 1.38 s; grid simplicial 7.3 s, automatic (supernodal) 4.7 s, hence
the automatic mode above ``CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS``.)

A factor kept across frames (a prepared program's, from ``CHOLMOD_MIN_UNKNOWNS`` unknowns) is
also CHOLMOD's simplicial mode on such graphs: measured by ``benchmarks/bench_scale_core.py
--kept-factorizations`` (factor once, then the median of 21 single-right-hand-side re-solves,
ratios to QDLDL, CPU medians of 3-5 alternating rounds, one run):

=========== ======= ========= ==================== ==================== ====================
graph        edges  unknowns  QDLDL factor/solve   simplicial f; solve  auto f; solve
=========== ======= ========= ==================== ==================== ====================
geometric    41411      8418    15.3 / 0.317 ms        0.80; 0.88           0.80; 0.89
geometric   208534     42094     125 / 2.63 ms         0.56; 0.72           0.88; 2.52
grid          9940      5040     4.2 / 0.133 ms        0.92; 0.64           2.28; 1.96
grid         40044     20163    31.4 / 0.956 ms        1.08; 0.70           1.91; 2.90
grid        200344    100488     344 / 14 ms           1.20; 0.85           1.60; 1.66
=========== ======= ========= ==================== ==================== ====================
"""

from __future__ import annotations

import os

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from onnverify._internal import compiled as _compiled


FACTORIZATION_ENV = "ONNVERIFY_FACTORIZATION"
"""The environment variable that forces the factorization of :func:`spd_factor` (``auto``,
``cholmod``, ``qdldl`` or ``superlu``); unset or empty means ``auto``."""

FACTORIZATIONS = ("auto", "cholmod", "qdldl", "superlu")

# From this many unknowns on, CHOLMOD (when installed) factors faster than QDLDL: see the table
# in the module docstring (benchmarks/bench_factorization.py).
CHOLMOD_MIN_UNKNOWNS = 4000

# ... and from this many on for a cold factor+solve (``choose_factorization(..., cold=True)``) of
# a grounded Laplacian with small separators (a graph that is not small-world: geometric scenes,
# grids), assembled as the triangle the chosen factorization reads (the lower one for CHOLMOD: no
# transposed copy, no conversion by scikit-sparse), CHOLMOD in its simplicial mode up to
# ``CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS`` (see the second table of the module docstring). A factor
# kept across frames stays on ``CHOLMOD_MIN_UNKNOWNS`` (in the simplicial mode too on these
# graphs: the third table): there QDLDL's factor also runs the
# prepared program's fused frame; small-world graphs too (their factors fill in: CHOLMOD's
# supernodal mode wins only from about 4e3 unknowns, the first table's scale-free rows).
CHOLMOD_MIN_UNKNOWNS_COLD = 1000

# Up to this many unknowns the cold factor+solve above takes CHOLMOD's simplicial mode: with the
# reference BLAS its automatic choice (supernodal once flops / nnz(L) >= 40) was 1.1-2.2x slower
# on grids from 5e3 unknowns and on geometric scenes at 6e4; above, the automatic choice.
CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS = 200_000

# CHOLMOD's own choice between simplicial and supernodal (supernodal, with BLAS, once the factor
# is dense enough), and its default ordering: AMD, then METIS when AMD fills in badly.
_CHOLMOD_MODE = "auto"
_CHOLMOD_ORDERING = "default"

_INSTALL_HINT = ("apt-get install libsuitesparse-dev && pip install 'onnverify[cholmod]' "
                 "(scikit-sparse 0.4, for SuiteSparse 5)")


class _LDLFactor:
    """``M = L D L'`` by QDLDL, with the ``solve(b)`` of a SuperLU object (1-D or 2-D ``b``)."""

    method = "qdldl"

    def __init__(self, solver) -> None:
        self._solver = solver

    def solve(self, b: np.ndarray, trans: str = "N") -> np.ndarray:
        # M is symmetric, so the transposed solve is the same solve.
        b = np.asarray(b, dtype=float)
        if b.ndim == 1:
            return self._solver.solve(b)
        return np.column_stack([self._solver.solve(b[:, j]) for j in range(b.shape[1])])


class _CholmodFactor:
    """``P M P' = L L'`` (or ``L D L'``) by CHOLMOD; ``solve(b)`` takes 1-D or 2-D ``b`` (all
    columns in one call)."""

    method = "cholmod"

    def __init__(self, factor) -> None:
        self._factor = factor

    def solve(self, b: np.ndarray, trans: str = "N") -> np.ndarray:
        return self._factor.solve_A(np.asarray(b, dtype=float))


class _LUFactor:
    """SuperLU's ``P_r M P_c = L U`` with diagonal pivots preferred (the fallback)."""

    method = "superlu"

    def __init__(self, lu) -> None:
        self._lu = lu

    def solve(self, b: np.ndarray, trans: str = "N") -> np.ndarray:
        return self._lu.solve(np.asarray(b, dtype=float), trans=trans)


def _cholmod_module():
    """``sksparse.cholmod``, or ``None`` when scikit-sparse is not installed (imported on each
    call, so that a test can hide it; only matrices of ``CHOLMOD_MIN_UNKNOWNS`` unknowns ask)."""
    try:
        from sksparse import cholmod
    except ImportError:
        return None
    return cholmod


def requested_factorization(method: str | None = None) -> str:
    """The factorization asked for: ``method`` when given, else ``$ONNVERIFY_FACTORIZATION``,
    else ``"auto"``.

    Raises:
        onnverify.errors.InvalidValueError: the value is not one of :data:`FACTORIZATIONS`.
    """
    from onnverify.errors import InvalidValueError

    if method is None:
        value = os.environ.get(FACTORIZATION_ENV, "").strip().lower() or "auto"
        field = FACTORIZATION_ENV
    else:
        value, field = method, "method"
    if value not in FACTORIZATIONS:
        raise InvalidValueError(
            f"{field}={value!r}: expected one of {', '.join(FACTORIZATIONS)}", field=field)
    return value


def choose_factorization(n_unknowns: int, method: str | None = None, *, cold: bool = False) -> str:
    """The factorization :func:`spd_factor` uses first for an ``n_unknowns``-square SPD matrix:
    ``"cholmod"`` when asked for, or (``auto``) when scikit-sparse imports and
    ``n_unknowns >= CHOLMOD_MIN_UNKNOWNS`` (``CHOLMOD_MIN_UNKNOWNS_COLD`` when ``cold``: one
    factor+solve of a matrix the caller assembles as the triangle the choice reads, see
    :func:`grounded_laplacian_lower`); ``"qdldl"`` or ``"superlu"`` when asked for;
    ``"qdldl"`` otherwise.

    Raises:
        onnverify.errors.InvalidValueError: an unknown ``method`` or ``$ONNVERIFY_FACTORIZATION``,
            or ``cholmod`` asked for where scikit-sparse is not installed.
    """
    choice = requested_factorization(method)
    if choice == "cholmod":
        if _cholmod_module() is None:
            from onnverify.errors import InvalidValueError

            field = FACTORIZATION_ENV if method is None else "method"
            raise InvalidValueError(
                f"{field}='cholmod': scikit-sparse (sksparse.cholmod) is not installed; install "
                f"it with {_INSTALL_HINT}, or unset {FACTORIZATION_ENV}", field=field)
        return "cholmod"
    if choice == "auto":
        least = CHOLMOD_MIN_UNKNOWNS_COLD if cold else CHOLMOD_MIN_UNKNOWNS
        if n_unknowns >= least and _cholmod_module() is not None:
            return "cholmod"
        return "qdldl"
    return choice


def spd_factor(M: sp.sparray, *, upper: bool = False, lower: bool = False,
               method: str | None = None, cholmod_mode: str | None = None):
    """Factor a symmetric positive definite matrix: CHOLMOD or QDLDL, else SuperLU.

    The first factorization is :func:`choose_factorization`'s (CHOLMOD from
    ``CHOLMOD_MIN_UNKNOWNS`` unknowns on when scikit-sparse is installed, QDLDL otherwise, or
    what ``method`` / ``$ONNVERIFY_FACTORIZATION`` forces); a zero pivot (QDLDL) or a pivot that
    is not positive (CHOLMOD) hands the matrix to SuperLU with diagonal pivots, which decides.

    Args:
        M: the matrix, or (``upper=True``) only its upper triangle in CSC form with summed
            duplicates (what :func:`grounded_laplacian_upper` builds); QDLDL then skips its
            own ``triu`` copy (0.5 ms of a 2.8 ms factorization at 3e3 nodes); or
            (``lower=True``) only its lower triangle, canonical CSC (what
            :func:`grounded_laplacian_lower` builds), which CHOLMOD reads as it is.
        upper: whether ``M`` holds just the upper triangle.
        lower: whether ``M`` holds just the lower triangle (not with ``upper``).
        cholmod_mode: CHOLMOD's ``mode`` (``"auto"``, ``"simplicial"``, ``"supernodal"``) when
            CHOLMOD factors; ``None``: ``"auto"``.
        method: ``"auto"``, ``"cholmod"``, ``"qdldl"`` or ``"superlu"``; ``None`` (default)
            reads ``$ONNVERIFY_FACTORIZATION``.

    Returns:
        An object with ``solve(b)`` (``b`` 1-D or 2-D, one column per right-hand side) and
        ``method``: ``"cholmod"``, ``"qdldl"`` or ``"superlu"``, the factorization that answered.

    Raises:
        RuntimeError: the matrix is singular to every factorization tried (callers turn it into
            a :class:`onnverify.errors.SingularSystemError` naming the matrix).
        onnverify.errors.InvalidValueError: see :func:`choose_factorization`.
        onnverify.errors.OverBudgetError: CHOLMOD ran out of memory or integer range.
    """
    if upper and lower:
        raise ValueError("spd_factor: upper and lower are exclusive")  # a caller's bug
    if type(M) is not sp.csc_array:  # (a csc_array is used as it is: no second wrapper)
        M = sp.csc_array(M)
    choice = choose_factorization(M.shape[0], method)
    if choice == "cholmod":
        cholmod = _cholmod_module()
        # CHOLMOD reads the lower triangle (CSC): as it is, or the upper one's transpose, an
        # O(nnz) copy (1 ms of a 110 ms factorization at 1e5 edges)
        tri = M if not upper else sp.csc_array(M.T)
        try:
            return _CholmodFactor(cholmod.cholesky(_csc_matrix(tri),
                                                   mode=cholmod_mode or _CHOLMOD_MODE,
                                                   ordering_method=_CHOLMOD_ORDERING))
        except cholmod.CholmodNotPositiveDefiniteError:
            pass  # as QDLDL's zero pivot: SuperLU decides
        except (cholmod.CholmodOutOfMemoryError, cholmod.CholmodTooLargeError) as err:
            from onnverify.errors import OverBudgetError

            raise OverBudgetError(
                f"CHOLMOD cannot factor the {M.shape[0]}-square matrix with {M.nnz} entries: "
                f"{err}; set {FACTORIZATION_ENV}=qdldl to try QDLDL", field="M") from err
    elif choice == "qdldl":
        import qdldl

        # the upper triangle by a mask on the CSC arrays: qdldl's own scipy triu costs a
        # fixed 0.3 ms (as much as the factorization below 1e3 unknowns)
        tri = M if upper else sp.csc_array(M.T) if lower else _upper_triangle(M)
        try:
            return _LDLFactor(qdldl.Solver(tri, upper=True))
        except RuntimeError:  # a zero pivot: let SuperLU decide (and raise if it is singular too)
            pass
    if upper:
        M = sp.csc_array(M + sp.triu(M, k=1).T)
    elif lower:
        M = sp.csc_array(M + sp.tril(M, k=-1).T)
    return _LUFactor(spla.splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                               options={"SymmetricMode": True}))


def _csc_matrix(M: sp.csc_array) -> sp.csc_matrix:
    """``M`` as a ``csc_matrix`` over the same arrays: scikit-sparse converts anything else
    (``tocsc`` and a ``CholmodTypeConversionWarning`` on every call)."""
    out = sp.csc_matrix((M.data, M.indices, M.indptr), shape=M.shape, copy=False)
    if M.has_canonical_format:
        out.has_canonical_format = True
    return out


def _upper_triangle(M: sp.csc_array) -> sp.csc_array:
    """The entries ``(i, j)`` with ``i <= j`` of a CSC matrix, CSC with summed duplicates."""
    if not M.has_canonical_format:  # QDLDL needs sorted, summed entries
        M = M.copy()
        M.sum_duplicates()
    cols = np.repeat(np.arange(M.shape[1]), np.diff(M.indptr))
    keep = M.indices <= cols
    indptr = np.concatenate([[0], np.cumsum(np.bincount(cols[keep], minlength=M.shape[1]))])
    return sp.csc_array((M.data[keep], M.indices[keep], indptr), shape=M.shape)


def grounded_laplacian_upper(edges: np.ndarray, keep_index: np.ndarray,
                             weights: np.ndarray) -> sp.csc_array:
    """Return the upper triangle (CSC) of the grounded weighted Laplacian ``B1r' W B1r``.

    ``B1r`` is the oriented incidence without the grounded nodes' columns, ``W = diag(weights)``,
    so entry ``(a, b)`` is ``-sum of w_e`` over the edges joining kept nodes ``a != b`` and the
    diagonal holds each kept node's weighted degree. Built from the edge list in ``O(m)``
    (no sparse matrix product, no ``triu``): 0.5 ms against 1.4 ms for ``triu(B1r' W B1r)`` at
    1e4 edges.

    Args:
        edges: ``(m, 2)`` node indices ``(s, t)`` of each edge (a self-loop contributes nothing).
        keep_index: ``(n,)`` position of each node among the kept ones, ``-1`` where the
            node is grounded (a forest root).
        weights: ``(m,)`` the diagonal of ``W``.
    """
    return _grounded_triangle(edges, keep_index, weights, lower=False)


def grounded_laplacian_lower(edges: np.ndarray, keep_index: np.ndarray,
                             weights: np.ndarray) -> sp.csc_array:
    """Return the lower triangle (CSC, canonical) of the grounded weighted Laplacian
    ``B1r' W B1r``: the transpose of :func:`grounded_laplacian_upper`'s, assembled as such from
    the edge list (what CHOLMOD reads, without the transposed copy; arguments as there)."""
    return _grounded_triangle(edges, keep_index, weights, lower=True)


def _grounded_triangle(edges: np.ndarray, keep_index: np.ndarray, weights: np.ndarray, *,
                       lower: bool) -> sp.csc_array:
    nk = int(keep_index.max()) + 1 if keep_index.size else 0
    if nk and edges.shape[0] + nk < _INT32_MAX and _compiled.wanted():
        return _compiled_triangle(edges, keep_index, weights, nk, lower)
    return _numpy_triangle(edges, keep_index, weights, nk, lower)


_INT32_MAX = int(np.iinfo(np.int32).max)


def _compiled_triangle(edges: np.ndarray, keep_index: np.ndarray, weights: np.ndarray, nk: int,
                       lower: bool) -> sp.csc_array:
    """:func:`_numpy_triangle`'s matrix by the compiled kernel (one pass over the edges to count,
    one to place, the same two stable counting sorts and left-to-right sums of parallel edges:
    the same CSC, bit for bit; ``onnverify._internal._compiled.grounded_triangle``)."""
    m = edges.shape[0]
    indptr = np.empty(nk + 1, dtype=np.int32)
    indices = np.empty(m + nk, dtype=np.int32)
    data = np.empty(m + nk)
    nnz = _compiled.module.grounded_triangle(
        np.ascontiguousarray(edges, dtype=np.int64), np.ascontiguousarray(keep_index, dtype=np.int64),
        np.ascontiguousarray(weights, dtype=float), nk, lower, indptr, indices, data)
    T = sp.csc_array((data[:nnz], indices[:nnz], indptr), shape=(nk, nk))
    T.has_canonical_format = True
    return T


def _numpy_triangle(edges: np.ndarray, keep_index: np.ndarray, weights: np.ndarray, nk: int,
                    lower: bool) -> sp.csc_array:
    grounded = np.flatnonzero(keep_index < 0)
    if edges.shape[0] and grounded.size and not np.any(edges[:, 0] == edges[:, 1]):
        return _grounded_no_loops(edges, keep_index, weights, nk, grounded, lower)
    s = keep_index[edges[:, 0]]
    t = keep_index[edges[:, 1]]
    proper = edges[:, 0] != edges[:, 1]
    off = proper & (s >= 0) & (t >= 0)
    ds = proper & (s >= 0)
    dt = proper & (t >= 0)
    diag = (np.bincount(s[ds], weights=weights[ds], minlength=nk)
            + np.bincount(t[dt], weights=weights[dt], minlength=nk))
    so, to = s[off], t[off]
    lo, hi = np.minimum(so, to), np.maximum(so, to)
    diag_idx = np.arange(nk)
    rows = np.concatenate([hi if lower else lo, diag_idx])
    cols = np.concatenate([lo if lower else hi, diag_idx])
    data = np.concatenate([-weights[off], diag])
    # the COO -> CSC conversion sums the entries of parallel edges (QDLDL needs them summed)
    return canonical_csc(rows, cols, data, nk)


def _grounded_no_loops(edges: np.ndarray, keep_index: np.ndarray, weights: np.ndarray,
                       nk: int, grounded: np.ndarray, lower: bool) -> sp.csc_array:
    """:func:`_grounded_triangle` without self-loops, without a mask per edge: the whole
    Laplacian's triangle is assembled with the grounded nodes numbered so that every entry of
    their rows and columns lies in columns that are then cut off, and what remains is exactly
    the grounded Laplacian's. Upper triangle (an entry ``(i, j)`` has ``i <= j``): the grounded
    nodes numbered last (``nk, nk + 1, ...``), the last columns cut. Lower (``i >= j``): numbered
    first (``0 .. g - 1``), the first ``g`` columns cut and the rows shifted by ``g``."""
    g = grounded.size
    n_all = nk + g
    # 32-bit node numbers where they fit (the CSC's own index type then: no 64-bit copies)
    itype = np.int32 if n_all + edges.shape[0] < np.iinfo(np.int32).max else np.int64
    if lower:
        index = (keep_index + g).astype(itype)
        index[grounded] = np.arange(g)
    else:
        index = keep_index.astype(itype)
        index[grounded] = np.arange(nk, n_all)
    s = index[edges[:, 0]]
    t = index[edges[:, 1]]
    diag = np.bincount(s, weights=weights, minlength=n_all) + np.bincount(t, weights=weights,
                                                                          minlength=n_all)
    nodes = np.arange(n_all, dtype=itype)
    lo, hi = np.minimum(s, t), np.maximum(s, t)
    rows = np.concatenate([hi if lower else lo, nodes])
    cols = np.concatenate([lo if lower else hi, nodes])
    full = canonical_csc(rows, cols, np.concatenate([-weights, diag]), n_all)
    if lower:
        begin = int(full.indptr[g])
        T = sp.csc_array((full.data[begin:], full.indices[begin:] - g, full.indptr[g:] - begin),
                         shape=(nk, nk))
    else:
        end = int(full.indptr[nk])
        T = sp.csc_array((full.data[:end], full.indices[:end], full.indptr[: nk + 1]),
                         shape=(nk, nk))
    T.has_canonical_format = True  # a block of a canonical CSC
    return T


def _counting_csc(rows: np.ndarray, cols: np.ndarray, data: np.ndarray, n: int):
    """:func:`canonical_csc` by scipy's compiled kernels: a stable counting pass by row
    (COO -> CSR, entries of a row in input order), a second one by column (CSR -> CSC, entries
    of a column in row order: sorted), then the sums of repeated entries (adjacent now)."""
    nnz = rows.size
    itype = np.int32 if max(n, nnz) < np.iinfo(np.int32).max else np.int64
    rows = rows.astype(itype, copy=False)
    cols = cols.astype(itype, copy=False)
    data = np.ascontiguousarray(data, dtype=float)
    rp, ri, rx = np.empty(n + 1, itype), np.empty(nnz, itype), np.empty(nnz)
    _coo_tocsr(n, n, nnz, rows, cols, data, rp, ri, rx)
    cp, ci, cx = np.empty(n + 1, itype), np.empty(nnz, itype), np.empty(nnz)
    _csr_tocsc(n, n, rp, ri, rx, cp, ci, cx)
    _csr_sum_duplicates(n, n, cp, ci, cx)  # (on the CSC arrays: columns for rows)
    end = int(cp[-1])
    M = sp.csc_array((cx[:end], ci[:end], cp), shape=(n, n))
    M.has_canonical_format = True
    return M


def _counting_works() -> bool:
    """Whether :func:`_counting_csc` gives scipy's own canonical CSC on a small case with
    repeated and unsorted entries (a scipy that renamed or changed its kernels: the public
    conversion serves)."""
    if _coo_tocsr is None:
        return False
    rows = np.array([2, 0, 1, 2, 0, 2, 1])
    cols = np.array([0, 0, 1, 0, 2, 2, 1])
    data = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0])
    try:
        got = _counting_csc(rows, cols, data, 3)
    except Exception:  # pragma: no cover - a changed signature
        return False
    want = sp.csc_array((data, (rows, cols)), shape=(3, 3))
    want.sum_duplicates()
    return bool(np.array_equal(got.indptr, want.indptr) and np.array_equal(got.indices, want.indices)
                and np.array_equal(got.data, want.data))


def canonical_csc(rows: np.ndarray, cols: np.ndarray, data: np.ndarray, n: int) -> sp.csc_array:
    """The ``n x n`` CSC of the COO entries ``(rows, cols, data)``, canonical (rows sorted within
    each column, repeated entries summed): ``csc_array((data, (rows, cols)))``'s matrix, built by
    two counting passes (:func:`_counting_csc`) instead of scipy's sort of every column (0.1 ms
    of a 0.3 ms Laplacian assembly at 1e4 edges), or by scipy where its kernels are not as
    checked at import.

    Args:
        rows, cols: ``(nnz,)`` integer indices in ``[0, n)``.
        data: ``(nnz,)`` the values.
        n: the order of the matrix.
    """
    if _COUNTING:
        return _counting_csc(rows, cols, data, n)
    M = sp.csc_array((data, (rows, cols)), shape=(n, n))
    M.sum_duplicates()
    return M


try:  # the compiled kernels behind scipy's COO -> CSR -> CSC conversions; checked below
    from scipy.sparse._sparsetools import coo_tocsr as _coo_tocsr
    from scipy.sparse._sparsetools import csr_sum_duplicates as _csr_sum_duplicates
    from scipy.sparse._sparsetools import csr_tocsc as _csr_tocsc
except ImportError:  # pragma: no cover - a scipy that moved them
    _coo_tocsr = _csr_tocsc = _csr_sum_duplicates = None

#: whether :func:`canonical_csc` takes the two counting passes (checked once, at import)
_COUNTING = _counting_works()


def symmetric_factor(M: sp.sparray):
    """LU of a symmetric indefinite matrix (a KKT matrix): threshold pivoting kept at 0.1."""
    return spla.splu(sp.csc_array(M), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1,
                     options={"SymmetricMode": True})
