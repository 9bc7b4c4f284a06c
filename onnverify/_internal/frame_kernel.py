"""One prepared CPL / consensus frame on the Laplacian route, with its residual check, in few calls.

At 1e3 edges a frame's arithmetic (one pair of triangular solves of size ~330, four sparse
products with ~1e4 nonzeros in all) takes about 20 us; written as plain numpy/scipy expressions
it took 110-300 us, almost all of it per-call overhead (scipy.sparse's ``@`` dispatch alone is
~10 us a product, the eight infinity norms ~3 us each, building the result objects ~20 us).
:class:`FrameKernel` keeps the arithmetic and removes the calls:

* the sparse operators are stacked at preparation so that each frame needs three products:
  ``rhs = [Z', -(Z'P)[:, closing]] [a; x0_closing]`` (the reduced right-hand side
  ``Z'(a - P x0)``, ``a = W x_hat``, ``Z = B1r``), ``x = x0 + Z phi``, and
  ``[C'y; Cx] = [[0, C'], [C, 0]] [x; y]`` (the two products the residual check needs);
* products go straight to scipy's compiled CSR kernel (``csr_matvec``, the routine ``@`` ends in),
  writing into slices of one work buffer;
* the residual vectors are laid out in that buffer so that all eight infinity norms of
  :func:`solvers.compute_residuals` are one ``abs`` and one ``maximum.reduceat``.

The residuals are the same numbers :func:`solvers.compute_residuals` computes for the frame's QP
``min 1/2 x'Px - (W x_hat)'x  s.t.  Cx = tau`` (stationarity ``||Px + c + C'y||``, primal
``||Cx - tau||``, duality gap ``|x'Px + c'x + tau'y|``, each relative to the largest of its
terms, infinity norms), recomputed from ``x``, ``y`` and the frame's ``x_hat`` and ``tau``: the
factor is never trusted.
"""

from __future__ import annotations

import math
import threading

import numpy as np
import scipy.sparse as sp

try:  # the compiled kernel behind ``csr_array @ vector``; checked below, ``@`` otherwise
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - a scipy that moved it
    _csr_matvec = None


def _kernel_works() -> bool:
    if _csr_matvec is None:
        return False
    A = sp.csr_array(np.array([[1.0, 2.0], [0.0, 3.0]]))
    out = np.ones(2)
    try:
        _csr_matvec(2, 2, A.indptr, A.indices, A.data, np.array([1.0, -1.0]), out)
    except Exception:  # pragma: no cover - a changed signature
        return False
    return bool(out[0] == 0.0 and out[1] == -2.0)


def _matvec_scipy(n_row: int, n_col: int, indptr, indices, data, v: np.ndarray,
                  out: np.ndarray) -> None:  # pragma: no cover - only without the kernel
    out += sp.csr_array((data, indices, indptr), shape=(n_row, n_col)) @ v


#: ``matvec(n_row, n_col, indptr, indices, data, v, out)``: ``out += A v``
_matvec = _csr_matvec if _kernel_works() else _matvec_scipy


class _Product:
    """``out += A v`` for a fixed CSR ``A`` (``v`` and ``out`` contiguous float64 of the right
    lengths, which the caller guarantees)."""

    __slots__ = ("A", "shape", "indptr", "indices", "data", "args")

    def __init__(self, A) -> None:
        A = sp.csr_array(A, dtype=float)
        A.sum_duplicates()
        self.A = A
        self.shape = A.shape
        self.indptr, self.indices, self.data = A.indptr, A.indices, A.data
        self.args = (A.shape[0], A.shape[1], A.indptr, A.indices, A.data)

    def add_to(self, v: np.ndarray, out: np.ndarray) -> None:
        _matvec(*self.args, v, out)


_F64 = np.dtype(float)

#: vectors up to this many entries (``m + q``) use BLAS for dot products
BLAS_MAX_ENTRIES = 8192


def _blas_dot(a: np.ndarray, b: np.ndarray) -> float:
    return float(a @ b)


def _chunked_dot(a: np.ndarray, b: np.ndarray) -> float:
    """``a'b`` by BLAS on chunks of ``BLAS_MAX_ENTRIES`` entries, each below OpenBLAS's threading
    threshold (numpy's einsum, which never threads, was 3-4x slower than single-threaded BLAS)."""
    n = BLAS_MAX_ENTRIES
    if a.size <= n:
        return float(a @ b)
    return math.fsum(float(a[i:i + n] @ b[i:i + n]) for i in range(0, a.size, n))


def _rel(value: float, scale: float) -> float:
    """``value / scale`` (``scale = max(1, largest term)``, NaN when a term is) as
    :func:`solvers.compute_residuals` divides: NaN for a NaN value or a non-finite scale, inf
    for an infinite value."""
    if value - value != 0.0:  # not finite
        return math.nan if value != value else math.inf
    return value / scale if scale - scale == 0.0 else math.nan


class _Workspace:
    """One thread's work buffer and its named views (made once, so that a frame slices
    nothing). Segments, in order (``0_k``: zeros, written once)::

        0_m tau | a 0_q | Px 0_q | h 0_q | prim | C'y Cx | x y | r 0_q | rhs

    so that ``[tau; a]`` is the input of the right-hand-side product, ``[x; y]`` that of the
    check product, which writes ``[C'y; Cx]``; the four rows ``[0 tau], [a 0], [Px 0], [h 0]``
    times the two columns ``[x; y], [r; 0]`` give ``tau'y, a'x, x'Px, h'r`` in one product;
    everything from ``C'y`` on is zeroed by one fill (the products accumulate); the infinity
    norms of the segments up to ``y`` come from one ``abs`` and one ``maximum.reduceat``."""

    def __init__(self, m: int, q: int, k: int) -> None:
        sizes = [m, q, m, q, m, q, m, q, q, m, q, m, q, m, q, k]
        o = [int(v) for v in np.cumsum([0] + sizes)]
        self.buf = buf = np.zeros(o[-1])
        seg = [buf[o[i]:o[i + 1]] for i in range(len(sizes))]
        self.tau, self.a, self.px, self.h, self.prim = seg[1], seg[2], seg[4], seg[6], seg[8]
        self.cty, self.cx, self.x, self.y, self.r, self.rhs = seg[9], seg[10], seg[11], seg[12], seg[13], seg[15]
        self.tau_a = buf[o[1]:o[3]]
        self.rows = buf[o[0]:o[8]].reshape(4, m + q)
        self.cols = buf[o[11]:o[15]].reshape(2, m + q).T
        self.check_out = buf[o[9]:o[11]]
        self.xy = buf[o[11]:o[13]]
        self.zeroed = buf[o[9]:]
        self.judged = buf[: o[13]]
        self.norms = np.empty(o[13])
        self.offsets = np.array(o[:13], dtype=np.intp)


class FrameKernel:
    """The Laplacian-route frame ``x = x0 + Z phi``, ``(Z'PZ) phi = Z'(W x_hat - P x0)``,
    ``x0[closing] = M^-1 tau``, ``y = -M^-T (Px - W x_hat)[closing]`` and its residuals.

    Each thread gets its own work buffer (frames may be solved from several threads); the
    returned ``x`` and ``y`` are fresh arrays.

    Args:
        Z: ``(m, k)`` the reduced incidence ``B1r`` (full column rank, ``k >= 1``).
        C: ``(q, m)`` the constraint matrix (``q >= 1``); ``M = C[:, closing]``.
        closing: ``(q,)`` the closing edges.
        lu_M: SuperLU of ``M``, or ``None`` when ``M`` is the identity.
        weights: ``(m,)`` the diagonal of ``W``.
        P: the Hessian ``P`` when it is not ``W`` (consensus: ``W + L1``), else ``None``.
        solve: ``phi = solve(rhs)`` for 1-D ``rhs``, by the kept factorization of ``Z'PZ``.
        energy: ``E`` when the objective has a term ``1/2 ||E x||^2`` beyond the fidelity
            (consensus: ``E = B1'``, ``1/2 <x, L1 x>``), else ``None``.
    """

    def __init__(self, Z, C, closing: np.ndarray, lu_M, weights: np.ndarray, P, solve,
                 energy=None) -> None:
        Z = sp.csr_array(Z, dtype=float)
        C = sp.csr_array(C, dtype=float)
        m, k = Z.shape
        q = C.shape[0]
        self.m, self.k, self.q = m, k, q
        self.closing = np.ascontiguousarray(closing, dtype=np.intp)
        self.lu_M = lu_M
        self.w = np.ascontiguousarray(weights, dtype=float)
        self.solve = solve
        ZT = sp.csr_array(Z.T)
        if P is None:
            ZPc = ZT[:, self.closing] @ sp.diags_array(self.w[self.closing])
            self.P = None
        else:
            P = sp.csr_array(P, dtype=float)
            ZPc = ZT @ sp.csc_array(P)[:, self.closing]
            self.P = _Product(P)
        # rhs = Z'a - (Z'P)[:, closing] x0c on the input [x0c; a]
        self.rhs_op = _Product(sp.hstack([-sp.csr_array(ZPc), ZT], format="csr"))
        self.Z = _Product(Z)
        self.energy = None if energy is None else _Product(energy)
        self.check_op = _Product(sp.bmat([[None, sp.csr_array(C.T)], [C, None]], format="csr"))
        # BLAS dot products on at most BLAS_MAX_ENTRIES entries at a time (below OpenBLAS's
        # threading threshold): a threaded dot of 1.6e5 entries took 29 ms on the loaded
        # 2-core machine, 28 us single-threaded
        self._blas = m + q <= BLAS_MAX_ENTRIES
        self._dot = _blas_dot if self._blas else _chunked_dot
        self._phi_shape = (k,)
        self._local = threading.local()

    def __getstate__(self) -> dict:
        state = {k: getattr(self, k) for k in ("m", "k", "q", "closing", "lu_M", "w", "solve",
                                               "P", "rhs_op", "Z", "energy", "check_op",
                                               "_blas", "_dot", "_phi_shape")}
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._local = threading.local()

    def frame(self, x_hat: np.ndarray, tau: np.ndarray):
        """``(x, y, values, objective)`` for one frame, or ``None`` when ``x_hat`` or ``tau``
        is not finite (or so large that ``||(tau, W x_hat)||_2^2`` overflows), which the caller
        then validates and names.

        ``values`` are the ten residuals of :func:`solvers.compute_residuals` (``dual_sign`` and
        ``complementarity`` are 0: no inequalities); ``objective`` is ``1/2 ||x - x_hat||_W^2``
        (``+ 1/2 ||E x||^2`` with an ``energy``). ``x_hat`` (``(m,)``) and ``tau`` (``(q,)``)
        must be float64 vectors of those lengths (the caller checks).
        """
        try:
            ws = self._local.ws
        except AttributeError:
            ws = self.workspace()
        a, tau_b, px, h, x, y = ws.a, ws.tau, ws.px, ws.h, ws.x, ws.y
        np.multiply(self.w, x_hat, out=a)
        tau_b[...] = tau
        data = ws.tau_a
        if not math.isfinite(self._dot(data, data)):
            return None
        ws.zeroed[...] = 0.0
        rhs = ws.rhs
        if self.lu_M is None:
            x0c = tau_b
            _matvec(*self.rhs_op.args, data, rhs)
        else:
            x0c = self.lu_M.solve(tau_b)
            self.rhs_op.add_to(np.concatenate((x0c, a)), rhs)
        phi = self.solve(rhs)
        if phi.shape != self._phi_shape or phi.dtype != _F64:
            phi = self._checked(phi)  # the compiled product below reads exactly k doubles
        x[self.closing] = x0c
        _matvec(*self.Z.args, phi, x)
        if self.P is None:
            np.multiply(self.w, x, out=px)
        else:
            px[...] = 0.0
            self.P.add_to(x, px)
        np.subtract(a, px, out=h)  # h = -(Px + c), c = -a
        if self.lu_M is None:
            h.take(self.closing, out=y)
        else:
            y[...] = self.lu_M.solve(h[self.closing], trans="T")
        values, objective = self._judge(ws, x_hat)
        xy = ws.xy.copy()
        return xy[: self.m], xy[self.m:], values, objective

    def _checked(self, phi) -> np.ndarray:
        """``phi`` as a contiguous float64 vector of length ``k``, or a named error."""
        from onnverify.errors import ShapeError

        phi = np.ascontiguousarray(phi, dtype=float).reshape(-1)
        if phi.shape != self._phi_shape:
            raise ShapeError(f"factor: the kept factorization answered {phi.size} values for a "
                             f"system of {self.k} unknowns", field="factor")
        return phi

    def workspace(self) -> _Workspace:
        """This thread's :class:`_Workspace`."""
        try:
            return self._local.ws
        except AttributeError:
            ws = self._local.ws = _Workspace(self.m, self.q, self.k)
            return ws

    def judge(self, x: np.ndarray, y: np.ndarray, x_hat: np.ndarray, tau: np.ndarray) -> dict:
        """The ten residuals of :func:`solvers.compute_residuals` for any candidate ``(x, y)``
        of the frame ``(x_hat, tau)`` (a competitor's answer), by the same computation as
        :meth:`frame` (vectors of lengths ``m, q, m, q``, not checked)."""
        ws = self.workspace()
        np.multiply(self.w, x_hat, out=ws.a)
        ws.tau[...] = tau
        ws.zeroed[...] = 0.0
        ws.x[...] = x
        ws.y[...] = y
        if self.P is None:
            np.multiply(self.w, ws.x, out=ws.px)
        else:
            ws.px[...] = 0.0
            self.P.add_to(ws.x, ws.px)
        np.subtract(ws.a, ws.px, out=ws.h)
        return self._judge(ws, x_hat)[0]

    def _judge(self, ws: _Workspace, x_hat: np.ndarray) -> tuple[dict, float]:
        """``(residuals, objective)`` from the workspace's ``tau, a, Px, h = a - Px, x, y``
        (``C'y``, ``Cx`` zeroed)."""
        x, h, tau_b = ws.x, ws.h, ws.tau
        out = ws.check_out
        _matvec(*self.check_op.args, ws.xy, out)
        np.subtract(x, x_hat, out=ws.r)
        if self._blas:
            (ty, _), (ax, _), (xpx, _), (_, hr) = (ws.rows @ ws.cols).tolist()
        else:
            dot = _chunked_dot
            ty, ax, xpx, hr = dot(tau_b, ws.y), dot(ws.a, x), dot(ws.px, x), dot(h, ws.r)
        np.subtract(ws.cty, h, out=h)  # stationarity Px + c + C'y (-h = Px + c exactly)
        np.subtract(ws.cx, tau_b, out=ws.prim)
        np.abs(ws.judged, out=ws.norms)
        (_, n_tau, n_c, _, n_px, _, stat_abs, _, prim_abs, n_cty, n_cx, n_x,
         _) = np.maximum.reduceat(ws.norms, ws.offsets).tolist()
        if self.P is None:
            objective = -0.5 * hr  # W r = -h here
        else:
            r = ws.r
            objective = 0.5 * self._dot(r, self.w * r)
        if self.energy is not None:
            ex = np.zeros(self.energy.shape[0])
            self.energy.add_to(x, ex)
            objective += 0.5 * self._dot(ex, ex)
        # compute_residuals' scaling: |value| / max(1, largest term); NaN-propagating maxima
        # (the norms are >= 0, so a sum is NaN exactly when one of them is)
        gap_abs = abs(xpx - ax + ty)
        p_scale, s_scale, g_scale = n_x + n_cx + n_tau, n_px + n_c + n_cty, abs(xpx) + abs(ax) + abs(ty)
        p_scale = p_scale if p_scale != p_scale else max(n_x, n_cx, n_tau, 1.0)
        s_scale = s_scale if s_scale != s_scale else max(n_px, n_c, n_cty, 1.0)
        g_scale = g_scale if g_scale != g_scale else max(abs(xpx), abs(ax), abs(ty), 1.0)
        values = {
            "primal_abs": prim_abs, "primal_rel": _rel(prim_abs, p_scale),
            "stationarity_abs": stat_abs, "stationarity_rel": _rel(stat_abs, s_scale),
            "dual_sign_abs": 0.0, "dual_sign_rel": 0.0,
            "complementarity_abs": 0.0, "complementarity_rel": 0.0,
            "gap_abs": gap_abs, "gap_rel": _rel(gap_abs, g_scale),
        }
        return values, objective
