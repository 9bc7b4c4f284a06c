"""Every eigenvalue of a sparse symmetric matrix (a graph Laplacian, or the difference of two) in
``O(n^2 b)`` instead of dense ``eigvalsh``'s ``O(n^3)``, for the SP.weyl claims at scene scale.

The matrix splits into the connected components of its off-diagonal pattern (a block diagonal
matrix: its spectrum is the union of the blocks' spectra); a single node is the eigenvalue on its
diagonal (a zero row of ``L~ - L`` is a zero eigenvalue, so the change of one edge leaves a block of
a few rows: the principal-block trick). Each block of two or more nodes is symmetrically permuted
by reverse Cuthill-McKee (exact: eigenvalues are invariant under ``P M P'``, and permuting moves no
number), which gives a band of half-width ``b``; its eigenvalues come from LAPACK's banded driver
``dsbev_2stage`` (two-stage band reduction, Householder bulge chasing, LAPACK >= 3.7, found in the
LAPACK that scipy links) or, where that symbol is absent, scipy's ``eigvals_banded`` (``dsbevd``),
unless dense ``eigvalsh`` of the block is cheaper (a wide band).

Both banded drivers reduce the band to a tridiagonal ``T = Q' M Q`` by orthogonal transformations
and take ``T``'s eigenvalues by ``dsterf``, so the computed eigenvalues are exact for some
``M + E`` with ``||E||_2 <= p(n) u ||M||_2``, and ``|lambda^_i - lambda_i| <= p(n) u ||M||_2``: the
same form as dense ``dsyevd``'s (LAPACK Users' Guide, 3rd ed., section 4.7 "Error Bounds for the
Symmetric Eigenproblem" and 4.7.1 "Further Details", https://netlib.org/lapack/lug/node89.html and
node90.html, which lists xSBEV and xSBEVD among the drivers the bound covers; dsbev_2stage postdates
the Guide and replaces dsbtrd's Givens rotations by Householder reflectors, an orthogonal
reduction with the same backward-error analysis). Every result is also checked a posteriori
against two invariants that need no eigenvectors, ``sum lambda_i = tr M`` and
``sum lambda_i^2 = ||M||_F^2`` (:class:`SpectrumCheckError` when they fail), which catches a
driver that returns garbage.

Costs were measured on the geometric scenes of ``benchmarks/bench_certify_scale.py`` (one core,
OpenBLAS): dense ``eigvalsh`` 0.9-2.0e-10 s per ``n^3``; ``dsbev_2stage`` 0.84-1.4e-9 s per
``n^2 (b + 1)`` (``n`` = 981-9,780, ``b`` = 65-182, about ``2 sqrt(n)`` on those planar scenes),
``dsbevd`` 1.05-3.5e-9.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["BANDED_MIN_NODES", "DENSE_MAX_NODES", "FORCE_BANDED", "SPECTRA_MAX_S", "SpectrumCheckError", "SpectrumPlan",
           "banded_eigvalsh", "check_spectrum", "plan_spectrum", "spectrum"]

#: Below this many nodes the claims keep their dense route (every audit and canonical input).
BANDED_MIN_NODES = 500
#: No block larger than this is sent to dense ``eigvalsh`` (8 n^2 bytes per copy; ~10 s at 4,000).
DENSE_MAX_NODES = 4000
#: The most estimated seconds one claim may spend on its spectra; above, the SP.weyl claims are
#: INCONCLUSIVE naming the size, the band, the estimate and this limit.
SPECTRA_MAX_S = 150.0
#: Measured seconds per n^3 of dense eigvalsh and per n^2 (b + 1) of the banded drivers (upper ends).
DENSE_S_PER_N3 = 2.0e-10
BANDED_S_PER_N2B = {"dsbev_2stage": 1.5e-9, "dsbevd": 3.5e-9}
#: Blocks this small always go to dense eigvalsh (nothing to gain from a band).
_SMALL_BLOCK = 64
#: Tests set this to send every block of two or more nodes to the band (``plan_spectrum``'s default).
FORCE_BANDED = False


class SpectrumCheckError(ArithmeticError):
    """A computed spectrum fails ``sum lambda = tr M`` or ``sum lambda^2 = ||M||_F^2`` beyond the
    backward-error bound: the eigensolver's result is not trusted."""


@dataclass(frozen=True)
class _Block:
    nodes: np.ndarray  # indices into the matrix, in the RCM order
    matrix: Any  # the permuted block (scipy.sparse csr_array)
    bandwidth: int
    route: str  # "dense" or a banded driver's name


@dataclass(frozen=True)
class SpectrumPlan:
    """How :func:`spectrum` computes every eigenvalue of one sparse symmetric matrix.

    Attributes:
        n: the matrix side.
        singles: the diagonal values of the nodes with no off-diagonal entry (eigenvalues as they are).
        blocks: the connected components of two or more nodes, RCM-permuted, each with its route.
        estimate_s: the estimated seconds (measured constants of this module's docstring).
        memory_bytes: the estimated peak bytes of the dense or banded copies.
    """

    n: int
    singles: np.ndarray
    blocks: tuple[_Block, ...] = field(default=())
    estimate_s: float = 0.0
    memory_bytes: float = 0.0

    @property
    def bandwidth(self) -> int:
        """The largest half-bandwidth ``b`` of a banded block (0 when none is banded)."""
        return max((blk.bandwidth for blk in self.blocks if blk.route != "dense"), default=0)

    def describe(self) -> str:
        """The route in words, e.g. ``"banded (RCM order, LAPACK dsbev_2stage): b = 107, 3,249 of 3,249 nodes
        in 1 block"`` or ``"dense eigvalsh of 1 principal block of 2 of 3,249 rows (largest 2); 3,247 of
        3,249 rows zero (eigenvalue 0)"``."""
        banded = [blk for blk in self.blocks if blk.route != "dense"]
        dense = [blk for blk in self.blocks if blk.route == "dense"]
        parts = []
        if banded:
            drivers = "/".join(sorted({blk.route for blk in banded}))
            k = sum(len(blk.nodes) for blk in banded)
            parts.append(f"banded (RCM order, LAPACK {drivers}): b = {self.bandwidth}, {k:,} of {self.n:,} nodes in "
                         f"{len(banded)} block{'s' * (len(banded) != 1)}")
        if dense:
            k = sum(len(blk.nodes) for blk in dense)
            parts.append(f"dense eigvalsh of {len(dense)} principal block{'s' * (len(dense) != 1)} of {k:,} of "
                         f"{self.n:,} rows (largest {max(len(blk.nodes) for blk in dense):,})")
        zero = int(np.count_nonzero(self.singles == 0))
        if zero:
            parts.append(f"{zero:,} of {self.n:,} rows zero (eigenvalue 0)")
        if len(self.singles) - zero:
            parts.append(f"{len(self.singles) - zero:,} rows with only a diagonal entry (that eigenvalue)")
        return "; ".join(parts) or f"empty ({self.n} x {self.n})"


# ------------------------------------------------------------------ the 2-stage banded driver

_DRIVER: list[Any] = []  # [None] or [callable]: looked up once


def _lapacke_dsbev_2stage() -> Any | None:
    """LAPACKE's ``dsbev_2stage`` from the LAPACK scipy links (scipy-openblas wheels export it as
    ``scipy_LAPACKE_dsbev_2stage``, LP64), checked on a matrix with known eigenvalues; ``None``
    where it is absent or wrong (scipy's ``dsbevd`` is used then)."""
    if _DRIVER:
        return _DRIVER[0]
    fn = None
    try:
        import scipy.linalg.cython_lapack as cl

        lib = ctypes.CDLL(cl.__file__)
        # only scipy-openblas's LP64 name: a bare LAPACKE_* may be an ILP64 build (64-bit lapack_int)
        fn = getattr(lib, "scipy_LAPACKE_dsbev_2stage", None)
        if fn is not None:
            dp = ctypes.POINTER(ctypes.c_double)
            fn.restype = ctypes.c_int
            fn.argtypes = [ctypes.c_int, ctypes.c_char, ctypes.c_char, ctypes.c_int, ctypes.c_int, dp, ctypes.c_int,
                           dp, dp, ctypes.c_int]
            # the path graph's Laplacian on 5 nodes: eigenvalues 2 - 2 cos(k pi / 5)
            n = 5
            ab = np.zeros((2, n), order="F")
            ab[1] = [1, 2, 2, 2, 1]
            ab[0, 1:] = -1
            got = _call_2stage(fn, ab)
            want = 2 - 2 * np.cos(np.arange(n) * np.pi / n)
            if got is None or not np.allclose(got, want, rtol=0, atol=1e-13):
                fn = None
    except (OSError, ImportError, AttributeError, TypeError, ValueError):
        fn = None
    _DRIVER.append(fn)
    return fn


def _call_2stage(fn: Any, ab: np.ndarray) -> np.ndarray | None:
    """Eigenvalues of the upper band ``ab`` (LAPACK layout: ``ab[b + i - j, j] = M[i, j]``) by ``fn``."""
    kd, n = ab.shape[0] - 1, ab.shape[1]
    a = np.array(ab, dtype=np.float64, order="F", copy=True)
    w = np.empty(n)
    z = np.empty(1)
    dp = ctypes.POINTER(ctypes.c_double)
    info = fn(102, b"N", b"U", n, kd, a.ctypes.data_as(dp), kd + 1, w.ctypes.data_as(dp), z.ctypes.data_as(dp), 1)
    return w if info == 0 else None


def _driver_name() -> str:
    return "dsbev_2stage" if _lapacke_dsbev_2stage() is not None else "dsbevd"


def banded_eigvalsh(ab: np.ndarray, *, driver: str | None = None) -> np.ndarray:
    """Every eigenvalue, ascending, of the symmetric band matrix whose upper band is ``ab``
    (``ab[b + i - j, j] = M[i, j]`` for ``i <= j <= i + b``, LAPACK's layout), by ``driver``
    (``"dsbev_2stage"``, ``"dsbevd"``; default the fastest available)."""
    import scipy.linalg

    driver = driver or _driver_name()
    if driver == "dsbev_2stage":
        fn = _lapacke_dsbev_2stage()
        if fn is None:
            raise ValueError("driver='dsbev_2stage': not found in the LAPACK scipy links; use driver='dsbevd'")
        w = _call_2stage(fn, ab)
        if w is None:
            raise np.linalg.LinAlgError("dsbev_2stage did not converge")
        return w
    if driver != "dsbevd":
        raise ValueError(f"driver={driver!r}: expected 'dsbev_2stage' or 'dsbevd'")
    return scipy.linalg.eigvals_banded(ab, lower=False)


# ------------------------------------------------------------------ plan and compute


def _band(sub: Any, b: int) -> np.ndarray:
    coo = sub.tocoo()
    keep = coo.row <= coo.col
    ab = np.zeros((b + 1, sub.shape[0]), order="F")
    ab[b + coo.row[keep] - coo.col[keep], coo.col[keep]] = coo.data[keep]
    return ab


def plan_spectrum(M: Any, *, driver: str | None = None, force_banded: bool | None = None) -> SpectrumPlan:
    """Split the sparse symmetric ``M`` into the components of its off-diagonal pattern, order each
    by reverse Cuthill-McKee and choose, per block, dense ``eigvalsh`` or a banded driver by the
    measured cost ``DENSE_S_PER_N3 k^3`` against ``BANDED_S_PER_N2B k^2 (b + 1)`` (dense never above
    :data:`DENSE_MAX_NODES`); ``force_banded`` (default :data:`FORCE_BANDED`) sends every block of
    two or more nodes to the band (tests). ``M`` is read, never modified."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components, reverse_cuthill_mckee

    A = sp.csr_array(M, dtype=np.float64, copy=True)
    A.sum_duplicates()
    A.eliminate_zeros()
    n = A.shape[0]
    coo = A.tocoo()
    off = coo.row != coo.col
    pattern = sp.csr_array((np.ones(int(off.sum())), (coo.row[off], coo.col[off])), shape=(n, n))
    _, labels = connected_components(pattern, directed=False)
    counts = np.bincount(labels, minlength=1) if n else np.zeros(0, int)
    diag = A.diagonal()
    single = counts[labels] == 1 if n else np.zeros(0, bool)
    driver = driver or _driver_name()
    per = BANDED_S_PER_N2B[driver]
    force_banded = FORCE_BANDED if force_banded is None else force_banded
    order = np.argsort(labels, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)])
    blocks, est, mem = [], 0.0, 0.0
    for comp in np.flatnonzero(counts >= 2):
        idx = order[starts[comp]:starts[comp + 1]]
        sub = A[idx][:, idx]
        perm = reverse_cuthill_mckee(sp.csr_matrix(sub), symmetric_mode=True)
        sub = sub[perm][:, perm].tocsr()
        sc = sub.tocoo()
        b = int(np.abs(sc.row - sc.col).max(initial=0))
        k = len(idx)
        dense_s, band_s = DENSE_S_PER_N3 * k**3, per * k * k * (b + 1)
        if not force_banded and (k <= _SMALL_BLOCK or (dense_s <= band_s and k <= DENSE_MAX_NODES)):
            route, est, mem = "dense", est + dense_s, max(mem, 3.0 * 8.0 * k * k)
        else:
            route, est, mem = driver, est + band_s, max(mem, 3.0 * 8.0 * k * (b + 1) + 8.0 * k * (3 * b + 8))
        blocks.append(_Block(idx[perm], sub, b, route))
    return SpectrumPlan(n, diag[single], tuple(blocks), est, mem)


def spectrum(plan: SpectrumPlan) -> np.ndarray:
    """Every eigenvalue, ascending, of the matrix ``plan`` was made from (its peak memory is
    ``plan.memory_bytes``; under ``certify`` the claim's process limit stops it by name)."""
    from threadpoolctl import threadpool_limits

    parts = [np.asarray(plan.singles, dtype=float)]
    for blk in plan.blocks:
        if blk.route == "dense":
            parts.append(np.linalg.eigvalsh(blk.matrix.toarray()))
        else:
            # the band reduction calls BLAS on vectors of length ~b: OpenBLAS's threads only spin there
            # (measured 48.9 against 3.9 CPU s for SP.weyl at 10^4 edges on a loaded 2-core machine)
            with threadpool_limits(limits=1, user_api="blas"):
                parts.append(banded_eigvalsh(_band(blk.matrix, blk.bandwidth), driver=blk.route))
    return np.sort(np.concatenate(parts)) if parts else np.zeros(0)


def check_spectrum(M: Any, ev: np.ndarray, tol: float, *, field: str = "matrix") -> None:
    """Raise :class:`SpectrumCheckError` unless ``|sum ev - tr M| <= n tol`` and
    ``|sum ev^2 - ||M||_F^2| <= 2 tol sqrt(n) ||M||_F + n tol^2``: what every eigenvalue within
    ``tol`` of the exact one implies (``tol`` the backward-error bound ``p(n) u ||M||_2``)."""
    import scipy.sparse as sp

    A = sp.csr_array(M, dtype=np.float64)
    n = A.shape[0]
    tr = float(A.diagonal().sum())
    fro2 = float(np.sum(A.data * A.data))
    # the float sums themselves carry ~n u of rounding on top of the eigenvalues' own errors
    slack = 4.0 * max(n, 1) * float(np.finfo(float).eps) * (float(np.abs(ev).sum()) + fro2 + abs(tr))
    d1, d2 = abs(float(ev.sum()) - tr), abs(float(ev @ ev) - fro2)
    if d1 > n * tol + slack or d2 > 2 * tol * math.sqrt(n) * math.sqrt(fro2) + n * tol * tol + slack:
        raise SpectrumCheckError(f"{field}: the computed spectrum misses sum lambda = tr M by {d1:.3g} or sum "
                                 f"lambda^2 = ||M||_F^2 by {d2:.3g} (allowed {n * tol:.3g}, backward-error bound "
                                 f"{tol:.3g} per eigenvalue)")
