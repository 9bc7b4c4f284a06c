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

With the kept factor's ``L D L'`` at hand (QDLDL) and ``M`` the identity, the chain of sparse
steps (right-hand side, both triangular solves, ``x``) runs as one compiled CSR product over the
work buffer, its rows in order, and ``C'y``, ``Cx`` as a second one (:class:`_FusedFrame`); with
the residual vectors, dot products and norms around them a frame is sixteen compiled calls. At
1e3 edges the two products are about 11 us of a ~25 us frame (half its instructions); the rest
is the fixed cost of each numpy call (0.3-0.5 us) and the passes over the ~8e3 entries the
residuals read (``benchmarks/bench_per_frame.py``). Each row sums its terms in the order the
single product of the previous version did, so a frame's ``x``, ``y``, residuals and objective
are those it gave, bit for bit.

Where the optional compiled module is built (:mod:`onnverify._internal.compiled`), the fused
frame's sixteen calls are one (``_compiled.FusedFrame.run``): the same products, elementwise steps
and norms on the same buffer, so ``x``, ``y``, both residual vectors and the norms are the numpy
frame's bit for bit, the four dot products to rounding (summed in another order than BLAS's).
Each kernel checks its compiled frame once against the step-by-step frame, as it checks the fused
one, and runs the numpy calls when they differ.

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

from onnverify._internal import compiled as _compiled  # the optional C kernels

try:  # the compiled kernels behind ``csr_array @ vector`` and ``csr_array.T @ vector``;
    # checked below, ``@`` otherwise
    from scipy.sparse._sparsetools import csc_matvec as _csc_matvec
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover - a scipy that moved them
    _csr_matvec = _csc_matvec = None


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


def _transposed_kernel_works() -> bool:
    if _csc_matvec is None:
        return False
    A = sp.csr_array(np.array([[1.0, 2.0, 0.0], [0.0, 3.0, 4.0]]))  # A' v: the CSR read as CSC
    out = np.ones(3)
    try:
        _csc_matvec(3, 2, A.indptr, A.indices, A.data, np.array([1.0, -1.0]), out)
    except Exception:  # pragma: no cover - a changed signature
        return False
    return bool(out[0] == 2.0 and out[1] == 0.0 and out[2] == -3.0)


def _matvec_scipy(n_row: int, n_col: int, indptr, indices, data, v: np.ndarray,
                  out: np.ndarray) -> None:  # pragma: no cover - only without the kernel
    out += sp.csr_array((data, indices, indptr), shape=(n_row, n_col)) @ v


def _rmatvec_kernel(n_row: int, n_col: int, indptr, indices, data, v: np.ndarray,
                    out: np.ndarray) -> None:
    _csc_matvec(n_col, n_row, indptr, indices, data, v, out)


def _rmatvec_scipy(n_row: int, n_col: int, indptr, indices, data, v: np.ndarray,
                   out: np.ndarray) -> None:  # pragma: no cover - only without the kernel
    out += sp.csr_array((data, indices, indptr), shape=(n_row, n_col)).T @ v


#: ``matvec(n_row, n_col, indptr, indices, data, v, out)``: ``out += A v``
_matvec = _csr_matvec if _kernel_works() else _matvec_scipy
#: ``rmatvec(n_row, n_col, indptr, indices, data, v, out)``: ``out += A' v`` for the CSR ``A``
#: (``n_row x n_col``) given by its arrays: the kernel ``A.T @ v`` ends in, on the same arrays
_rmatvec = _rmatvec_kernel if _transposed_kernel_works() else _rmatvec_scipy


def _sequential_kernel_works() -> bool:
    """Whether the compiled CSR product, given one buffer as its input and (a view of it) as
    its output, evaluates its rows in order, each row reading the values earlier rows wrote:
    the loop ``for i: y[i] += sum_j A[i, j] x[j]`` with ``x`` and ``y`` the same memory, as
    scipy's ``csr_matvec`` is written (no copy of a contiguous float64 input, no reordering).
    Checked on a forward substitution with a dependency chain; :class:`FrameKernel` fuses its
    frame into such a product only when this holds."""
    if _csr_matvec is None:
        return False
    # buf = [b0, b1, b2 | z0, z1, z2]: z0 = b0, z1 = b1 - 2 z0, z2 = b2 + z0 - 3 z1
    rows = np.array([0, 1, 1, 2, 2, 2])
    cols = np.array([0, 1, 3, 2, 3, 4])
    vals = np.array([1.0, 1.0, -2.0, 1.0, 1.0, -3.0])
    A = sp.csr_array((vals, (rows, cols)), shape=(3, 6))
    buf = np.array([1.0, 5.0, 7.0, 0.0, 0.0, 0.0])
    try:
        _csr_matvec(3, 6, A.indptr, A.indices, A.data, buf, buf[3:])
    except Exception:  # pragma: no cover - a changed signature
        return False
    return bool(buf[3] == 1.0 and buf[4] == 3.0 and buf[5] == -1.0)


#: whether one compiled product can run a frame's chain of sparse steps (see above)
SEQUENTIAL_KERNEL = _sequential_kernel_works()

#: the compiled frame where the optional module is built (:mod:`onnverify._internal.compiled`;
#: ``ONNVERIFY_KERNELS=numpy`` runs the numpy calls instead)
_CompiledFrame = _compiled.module.FusedFrame if _compiled.module is not None else None


def _compiled_wanted() -> bool:
    return _compiled.wanted() and _CompiledFrame is not None

# the ufuncs of a fused frame, called with a positional output (a module global and no
# keyword to parse: 0.1 us of the 0.5 us a call of a 1e3-entry vector costs)
_multiply, _subtract, _absolute, _empty = np.multiply, np.subtract, np.absolute, np.empty
_maximum_reduceat = np.maximum.reduceat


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

#: frames of at most this many entries (``m + q``) are fused (:class:`_FusedFrame`): there the
#: calls it saves are a third of a frame (1e3 edges); above, a frame is its arithmetic, and
#: the fused product's own copy of ``C`` and ``L`` (12 bytes an entry: 30 MB at 1e5 edges)
#: would buy nothing
FUSED_MAX_ENTRIES = 50_000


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
        ldl: ``(L, D, perm)`` of the factor ``solve`` answers with, ``(Z'PZ)[perm][:, perm] =
            (I + L) D (I + L)'`` (QDLDL's ``factors()``), or ``None``: with it, ``M`` the
            identity and ``P = W``, a frame runs as one fused product (:class:`_FusedFrame`).
    """

    def __init__(self, Z, C, closing: np.ndarray, lu_M, weights: np.ndarray, P, solve,
                 energy=None, ldl=None) -> None:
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
        self._fused = None
        self._fused_solve = None
        # fused for the CPL (P = W) only: the consensus Hessian's rows at the closing edges
        # (W + L1, about twenty entries each) would be multiplied twice, in the product for y
        # and for Px, and its fused frame measured 1.2-1.35x slower at 1e4 edges
        compiled = _compiled_wanted()  # (a malformed switch is named here, not swallowed below)
        if (ldl is not None and lu_M is None and P is None and SEQUENTIAL_KERNEL
                and m + q <= FUSED_MAX_ENTRIES):
            try:
                self._fused = _FusedFrame(self, ldl, self.rhs_op.A, self.check_op.A, Z, compiled)
            except ValueError:  # pragma: no cover - factors not of this system
                self._fused = None
            else:
                self._fused_solve = solve
                # the compiled frame, then the fused numpy calls, each checked on a frame
                if self._fused.compiled is not None and not self._fused_agrees():
                    self._fused.compiled = None  # pragma: no cover - a miscompiled module
                if self._fused.compiled is None and not self._fused_agrees():
                    self._fused = self._fused_solve = None

    def _fused_agrees(self) -> bool:
        """Whether the fused products, at this kernel's own size, give the step-by-step frame's
        ``x`` and ``y``, and their ``C'y`` and ``Cx`` (the residual check's inputs) equal separate
        products of the ``x`` and ``y`` they wrote: the in-order evaluation :data:`SEQUENTIAL_KERNEL`
        checks on three rows, checked again where it matters, once, on a seeded random frame
        (a product that split its rows, e.g. over threads above some size, would read values not
        yet written and fail here, and the kernel then runs step by step)."""
        rng = np.random.default_rng(0)
        x_hat, tau = rng.standard_normal(self.m), rng.standard_normal(self.q)
        got = self._frame_fused(x_hat, tau)
        ws = self._local.fws
        cty_cx = self.check_op.A @ np.concatenate([ws.x, ws.h[self.closing]])
        fused_cty_cx = np.concatenate([ws.cty, ws.cx])
        fused, self._fused = self._fused, None
        try:
            want = self.frame(x_hat, tau)
        finally:
            self._fused = fused
        if got is None or want is None:
            return False

        def close(a: np.ndarray, b: np.ndarray) -> bool:
            scale = max(float(np.abs(a).max(initial=0.0)), float(np.abs(b).max(initial=0.0)), 1.0)
            return bool(np.all(np.abs(a - b) <= 1e-8 * scale))

        return close(got[0], want[0]) and close(got[1], want[1]) and close(fused_cty_cx, cty_cx)

    @property
    def fused(self) -> bool:
        """Whether a frame runs as one fused product (the factor's entries inside it, and
        :attr:`solve` still the factor's solve they were copied from)."""
        return self._fused is not None and self.solve is self._fused_solve

    @property
    def implementation(self) -> str:
        """How a frame runs: ``"compiled"`` (the fused frame in one call of the optional C
        module), ``"fused"`` (the fused products in numpy calls) or ``"stepwise"``."""
        if not self.fused:
            return "stepwise"
        return "compiled" if self._fused.compiled is not None else "fused"

    def __getstate__(self) -> dict:
        state = {k: getattr(self, k) for k in ("m", "k", "q", "closing", "lu_M", "w", "solve",
                                               "P", "rhs_op", "Z", "energy", "check_op",
                                               "_blas", "_dot", "_phi_shape", "_fused",
                                               "_fused_solve")}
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
        if self._fused is not None and self.solve is self._fused_solve:
            return self._frame_fused(x_hat, tau)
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

    def _frame_fused(self, x_hat: np.ndarray, tau: np.ndarray):
        """:meth:`frame` by the fused products (:class:`_FusedFrame`), in sixteen compiled calls:
        the step-by-step frame's steps (its numbers to rounding: the triangular solves sum in
        another order) and its residual formulas."""
        try:
            ws = self._local.fws
        except AttributeError:
            ws = self._local.fws = _FusedWorkspace(self.m, self.q, self.k)
        compiled = self._fused.compiled
        if compiled is not None:  # the same steps in one compiled call
            x, y = _empty(self.m), _empty(self.q)
            got = compiled.run(ws.buf, self.w, x_hat, tau, x, y)
            if got is not NotImplemented:  # (a strided x_hat or tau: the numpy calls below)
                if got is None:
                    return None  # a NaN or infinity in tau or W x_hat: the caller names it
                return x, y, _scaled(*got[:11]), -0.5 * got[11]
        (buf, out, out_solve, out_check, x, a, px, tau_b, h, r, a_px, tau_h, prim_stat, judged,
         norms, offsets) = ws.views
        fused, w = self._fused, self.w
        _multiply(w, x_hat, a)
        tau_b[...] = tau
        out.fill(0.0)
        _csr_matvec(*fused.args, buf, out_solve)  # z, u, x
        _multiply(w, x, px)  # P = W
        _subtract(a, px, h)  # h = -(Px + c), c = -a; y = h[closing] (M = I)
        _csr_matvec(*fused.check_args, buf, out_check)  # Cx, C'y (y read in h)
        _subtract(x, x_hat, r)
        _subtract(out_check, tau_h, prim_stat)  # Cx - tau, C'y - h = Px + c + C'y
        y = h.take(self.closing)
        if self._blas:
            ax, xpx = a_px.dot(x).tolist()
            hr, ty = float(h.dot(r)), float(tau_b.dot(y))
        else:
            dot = _chunked_dot
            ty, ax, xpx, hr = dot(tau_b, y), dot(a, x), dot(px, x), dot(h, r)
        _absolute(judged, norms)
        (n_x, n_cx, n_cty, prim_abs, stat_abs, n_c, n_px,
         n_tau) = _maximum_reduceat(norms, offsets).tolist()
        if n_tau - n_tau != 0.0 or n_c - n_c != 0.0:
            return None  # a NaN or infinity in tau or W x_hat: the caller names it
        values = _scaled(prim_abs, stat_abs, xpx, ax, ty, n_x, n_cx, n_tau, n_px, n_c, n_cty)
        return x.copy(), y, values, -0.5 * hr  # W r = -h (P = W, no energy term)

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
        return _scaled(prim_abs, stat_abs, xpx, ax, ty, n_x, n_cx, n_tau, n_px, n_c,
                       n_cty), objective


def _scaled(prim_abs: float, stat_abs: float, xpx: float, ax: float, ty: float, n_x: float,
            n_cx: float, n_tau: float, n_px: float, n_c: float, n_cty: float) -> dict:
    """The ten residuals of :func:`solvers.compute_residuals` from a frame's norms and dot
    products (``x'Px``, ``a'x = -c'x``, ``tau'y``).

    compute_residuals' scaling: ``|value| / max(1, largest term)`` with NaN-propagating maxima
    (NaN when a term is NaN), and :func:`_rel`'s division; written out (no ``max``, no calls:
    a fifth of a microsecond a frame). The norms are ``>= 0``, so a sum of them is NaN exactly
    when one of them is; the comparisons below see no NaN."""
    gap_abs = abs(xpx - ax + ty)
    t_px, t_ax, t_ty = abs(xpx), abs(ax), abs(ty)
    nan = math.nan
    p = n_x + n_cx + n_tau
    if p == p:
        p = n_x if n_x >= n_cx else n_cx
        if n_tau > p:
            p = n_tau
        if p < 1.0:
            p = 1.0
    s = n_px + n_c + n_cty
    if s == s:
        s = n_px if n_px >= n_c else n_c
        if n_cty > s:
            s = n_cty
        if s < 1.0:
            s = 1.0
    g = t_px + t_ax + t_ty
    if g == g:
        g = t_px if t_px >= t_ax else t_ax
        if t_ty > g:
            g = t_ty
        if g < 1.0:
            g = 1.0
    # _rel: NaN for a NaN value or a non-finite scale, inf for an infinite value
    if prim_abs - prim_abs == 0.0:
        p_rel = prim_abs / p if p - p == 0.0 else nan
    else:
        p_rel = nan if prim_abs != prim_abs else math.inf
    if stat_abs - stat_abs == 0.0:
        s_rel = stat_abs / s if s - s == 0.0 else nan
    else:
        s_rel = nan if stat_abs != stat_abs else math.inf
    if gap_abs - gap_abs == 0.0:
        g_rel = gap_abs / g if g - g == 0.0 else nan
    else:
        g_rel = nan if gap_abs != gap_abs else math.inf
    return {
        "primal_abs": prim_abs, "primal_rel": p_rel,
        "stationarity_abs": stat_abs, "stationarity_rel": s_rel,
        "dual_sign_abs": 0.0, "dual_sign_rel": 0.0,
        "complementarity_abs": 0.0, "complementarity_rel": 0.0,
        "gap_abs": gap_abs, "gap_rel": g_rel,
    }


def _fused_layout(m: int, q: int, k: int) -> list[int]:
    """Segment offsets of :class:`_FusedWorkspace` (the last is the buffer's length)."""
    return [int(v) for v in np.cumsum([0, k, k, m, q, m, q, m, m, m, q, m, m])]


class _FusedWorkspace:
    """One thread's buffer for :class:`_FusedFrame`. Segments, in order::

        z u x | Cx C'y | prim stat | a Px | tau | h | r

    The solve product reads ``a = W x_hat`` and ``tau`` and writes ``z, u`` (the two triangular
    solves) and ``x``, rows in that order; the check product reads ``x`` and ``y = h[closing]``
    (``h = a - Px``, read where it lies) and writes ``Cx, C'y``; both ranges are zeroed first
    (the products accumulate). ``[prim; stat] = [Cx; C'y] - [tau; h]`` is one subtraction, and
    the infinity norms of ``x, Cx, C'y``, both residual vectors, ``a, Px`` and ``tau`` (every
    norm the residuals need, nothing else) one ``abs`` and one ``maximum.reduceat`` over the
    contiguous range from ``x`` to ``tau``."""

    def __init__(self, m: int, q: int, k: int) -> None:
        o = _fused_layout(m, q, k)
        self.buf = buf = np.zeros(o[-1])
        seg = [buf[o[i]:o[i + 1]] for i in range(len(o) - 1)]
        self.z, self.u, self.x, self.cx, self.cty, self.prim, self.stat = seg[:7]
        self.a, self.px, self.tau, self.h, self.r = seg[7:]
        self.out = buf[o[0]:o[5]]  # both products' rows: z ... C'y
        self.out_solve = buf[o[0]:o[3]]  # z, u, x
        self.out_check = self.check_out = buf[o[3]:o[5]]  # Cx, C'y
        self.prim_stat = buf[o[5]:o[7]]
        self.tau_h = buf[o[9]:o[11]]
        self.a_px = buf[o[7]:o[9]].reshape(2, m)  # [a; Px] x gives a'x and x'Px in one call
        self.judged = buf[o[2]:o[10]]  # x ... tau
        self.norms = np.empty(o[10] - o[2])
        self.offsets = np.array(o[2:10], dtype=np.intp) - o[2]
        #: what a frame reads, in one tuple (one attribute lookup instead of sixteen)
        self.views = (buf, self.out, self.out_solve, self.out_check, self.x, self.a, self.px,
                      self.tau, self.h, self.r, self.a_px, self.tau_h, self.prim_stat,
                      self.judged, self.norms, self.offsets)


class _FusedFrame:
    """A frame's chain of sparse steps as two compiled products over the work buffer
    (:data:`SEQUENTIAL_KERNEL`). The rows of the first, in order, compute

    * ``z = L^-1 (Pi rhs)``, ``rhs = [-(Z'P)[:, closing], Z'] [tau; a]`` (forward substitution
      with the kept ``L D L'`` factor of ``Z'PZ`` under its permutation ``Pi``, the
      right-hand side's operator folded into the rows),
    * ``u = L'^-1 D^-1 z`` (backward substitution, rows in reverse order), ``phi = Pi' u``,
    * ``x = Z phi + x0`` (``x0[closing] = tau``: ``M`` is the identity),

    each row reading what earlier rows wrote; then ``h = a - W x`` (which the residuals need
    anyway; ``y = h[closing]``, the CPL's ``y = -(Px + c)[closing]`` with ``P = W``), and the
    second product gives ``Cx`` and ``C'y`` (the residual check's), reading ``y`` inside ``h``.
    About 2e4 multiply-adds at 1e3 edges, as the separate products and the factor's own solve,
    in two calls instead of six. Each row sums its terms in the order the single fused product
    of earlier versions did (right-hand side, then ``z``, ``u``, ``x``, ``y``), so that a frame's
    numbers are those it gave. The factor's entries are copied into the product: :attr:`solve`
    is the factor object's solve they came from, and a kernel whose ``solve`` was replaced
    answers by that instead."""

    def __init__(self, kernel: FrameKernel, ldl, rhs_op, check_op, Z, compiled: bool) -> None:
        L, D, perm = ldl
        m, q, k = kernel.m, kernel.q, kernel.k
        L = sp.coo_array(sp.csc_array(L, dtype=float))
        D = np.asarray(D, dtype=float)
        perm = np.asarray(perm, dtype=np.int64)
        if L.shape != (k, k) or D.shape != (k,) or perm.shape != (k,) or not np.all(L.row > L.col):
            raise ValueError("not a strictly lower L, D, permutation of the kernel's size")
        o = _fused_layout(m, q, k)
        closing = kernel.closing
        self.m, self.q, self.k = m, q, k
        # where each segment starts; "y" is h at the closing edges
        at = {"z": o[0], "u": o[1], "x": o[2], "cx": o[3], "cty": o[4], "a": o[7], "tau": o[9],
              "h": o[10]}
        # the order of the terms within a row (the order of their sums)
        rank = {"a": 0, "tau": 1, "z": 2, "u": 3, "x": 4, "h": 5}
        inv = np.empty(k, dtype=np.int64)
        inv[perm] = np.arange(k)
        rows, cols, keys, vals, factor = [], [], [], [], []

        def add(out: str, r, seg: str, c, v, of_factor: bool = False) -> None:
            c = np.asarray(c, dtype=np.int64)
            rows.append(at[out] + np.asarray(r, dtype=np.int64))
            cols.append((at[seg] + closing[c]) if seg == "h" else (at[seg] + c))
            keys.append(rank[seg] * (m + q + k) + c)
            vals.append(np.broadcast_to(np.asarray(v, dtype=float), np.shape(r)))
            factor.append(np.full(np.shape(r), of_factor))

        R = sp.csr_array(rhs_op)[perm].tocoo()  # its input: [tau; a]
        low = R.col < q
        add("z", R.row[low], "tau", R.col[low], R.data[low])
        add("z", R.row[~low], "a", R.col[~low] - q, R.data[~low])
        add("z", L.row, "z", L.col, -L.data, True)
        add("u", k - 1 - np.arange(k), "z", np.arange(k), 1.0 / D, True)
        add("u", k - 1 - L.col, "u", k - 1 - L.row, -L.data, True)
        Zc = sp.coo_array(Z)
        add("x", Zc.row, "u", k - 1 - inv[Zc.col], Zc.data)
        add("x", closing, "tau", np.arange(q), 1.0)
        row, col = np.concatenate(rows), np.concatenate(cols)
        # every row reads only the inputs (a, tau) or what an earlier row wrote
        o_a, o_tau = at["a"], at["tau"]
        inputs = ((col >= o_a) & (col < o_a + m)) | ((col >= o_tau) & (col < o_tau + q))
        if not bool(np.all(inputs | (col < row))):  # pragma: no cover
            raise ValueError("the fused frame reads a value before it is written")
        A, order = _csr_of(row, col, np.concatenate(keys), np.concatenate(vals), (o[3], o[-1]))
        self.A = A
        self.args = (A.shape[0], A.shape[1], A.indptr, A.indices, A.data)
        #: positions in ``A.data`` of the factor's entries (``-L``, ``1/D``): the tests corrupt them
        self.factor_slots = np.flatnonzero(np.concatenate(factor)[order])
        rows.clear(), cols.clear(), keys.clear(), vals.clear()
        K = sp.coo_array(check_op)  # rows [C'y; Cx] of its input [x; y]
        top, left = K.row < m, K.col < m
        add("cty", K.row[top], "h", K.col[top] - m, K.data[top])  # C'y
        add("cx", K.row[~top] - m, "x", K.col[~top], K.data[~top])  # Cx
        if not bool(np.all(~top | ~left) and np.all(top | left)):  # pragma: no cover
            raise ValueError("the check product is not [[0, C'], [C, 0]]")
        self.check, _ = _csr_of(np.concatenate(rows) - o[3], np.concatenate(cols),
                                np.concatenate(keys), np.concatenate(vals), (m + q, o[-1]))
        self.check_args = (m + q, o[-1], self.check.indptr, self.check.indices, self.check.data)
        self._closing = np.ascontiguousarray(closing, dtype=np.int64)
        self._offsets = np.array(o, dtype=np.int64)
        #: the compiled frame over these products (``compiled``: whether it is wanted), or None
        self.compiled = self._compile() if compiled else None

    def _compile(self):
        """The compiled frame (``onnverify._internal._compiled.FusedFrame``) over these products'
        arrays (it copies and checks their indices and reads their values where they lie), or
        ``None`` when it refuses them (indices wider than 32 bits, a layout it does not know)."""
        try:
            return _CompiledFrame(self.m, self.q, self.k, self._offsets, self.A.indptr,
                                  self.A.indices, self.A.data, self.check.indptr,
                                  self.check.indices, self.check.data, self._closing)
        except (ValueError, TypeError, BufferError):
            return None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["compiled"] = state["compiled"] is not None  # rebuilt where it is unpickled
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self.compiled = self._compile() if state["compiled"] and _compiled_wanted() else None


def _csr_of(row: np.ndarray, col: np.ndarray, key: np.ndarray, val: np.ndarray,
            shape: tuple[int, int]):
    """``(A, order)``: the CSR of the distinct entries ``(row, col, val)``, each row's terms in
    the order of ``key`` (the order the compiled product sums them in), and where each entry
    landed (``A.data = val[order]``); a repeated ``(row, col)`` (which a CSR would sum) is an
    error."""
    by_col = np.lexsort((col, row))
    if bool(np.any((np.diff(row[by_col]) == 0) & (np.diff(col[by_col]) == 0))):  # pragma: no cover
        raise ValueError("the fused frame's entries are not distinct")
    order = np.lexsort((key, row))
    # 32-bit indices where they fit (a fused frame's: FUSED_MAX_ENTRIES): a quarter less memory
    # for the product to stream, the same sums
    index = np.int32 if max(shape[1], row.size) < 2**31 - 1 else np.int64
    indptr = np.zeros(shape[0] + 1, dtype=index)
    np.cumsum(np.bincount(row, minlength=shape[0]), out=indptr[1:])
    A = sp.csr_array((val[order], col[order].astype(index), indptr), shape=shape)
    if A.indptr.dtype != A.indices.dtype:  # pragma: no cover - scipy chose otherwise
        A.indptr = A.indptr.astype(A.indices.dtype)
    return A, order


def _inf(v: np.ndarray) -> float:
    """``||v||_inf`` as :func:`solvers.compute_residuals` takes it (NaN propagates)."""
    return float(np.maximum(v.max(), -v.min())) + 0.0


def equality_residuals(weights: np.ndarray, q: np.ndarray, C, tau: np.ndarray,
                       x: np.ndarray, y: np.ndarray) -> dict[str, float]:
    """The ten residuals of :func:`solvers.compute_residuals` for the CPL's QP
    ``P = diag(weights)``, ``q``, ``A = C``, ``b = tau`` at ``(x, y)``, recomputed from those
    data: bit for bit the numbers ``compute_residuals`` gives on that QP (the same products by
    the same compiled kernels, the same sums), without building the :class:`solvers.QP` and
    its transposed view of ``C``. Where the optional compiled module is built
    (:mod:`onnverify._internal.compiled`), its ``equality_check`` makes the products and norms in
    one pass over ``C``, with the same sums in the same order; the dot products stay numpy's.

    (One work buffer for all eight norms, as :class:`FrameKernel` keeps, is slower here: a
    fresh buffer of ``5m + 3k`` doubles is above the allocator's threshold for new pages, and
    touching them cost 0.3 ms at 1e4 edges, more than the norms themselves.)

    Args:
        weights: ``(m,)`` the diagonal of ``W``.
        q: ``(m,)`` the linear term ``-W x_hat``.
        C: ``(k, m)`` the constraint matrix, CSR (``k >= 1``).
        tau: ``(k,)`` its right-hand side.
        x: ``(m,)`` and ``y``: ``(k,)`` the candidate point and multipliers (float64, as the
            structured solver makes them; not checked).
    """
    def dot(a: np.ndarray, b: np.ndarray) -> float:  # compute_residuals' (pairwise, no BLAS)
        return float(np.multiply(a, b).sum())

    with np.errstate(invalid="ignore", over="ignore"):
        if _compiled.wanted() and C.indptr.dtype == C.indices.dtype:
            # the same products and norms in one compiled pass over C (bit for bit)
            m, k = x.shape[0], tau.shape[0]
            px, cty, cx = _empty(m), _empty(m), _empty(k)
            (n_px, n_q, n_cty, stat_abs, n_x, n_cx, n_tau,
             prim_abs) = _compiled.module.equality_check(
                np.ascontiguousarray(weights, dtype=float), np.ascontiguousarray(q, dtype=float),
                C.indptr, C.indices, np.ascontiguousarray(C.data, dtype=float),
                np.ascontiguousarray(tau, dtype=float), np.ascontiguousarray(x, dtype=float),
                np.ascontiguousarray(y, dtype=float), px, cty, cx)
        else:
            px = weights * x  # P x (a diagonal P: 0 + w x, the same products)
            s = px + q
            cty = np.zeros(x.shape[0])
            cx = np.zeros(tau.shape[0])
            args = (C.shape[0], C.shape[1], C.indptr, C.indices, C.data)
            _rmatvec(*args, y, cty)
            _matvec(*args, x, cx)
            s += cty
            n_px, n_q, n_cty, stat_abs = _inf(px), _inf(q), _inf(cty), _inf(s)
            n_x, n_cx, n_tau = _inf(x), _inf(cx), _inf(tau)
            cx -= tau
            prim_abs = _inf(cx)
        terms = (dot(x, px), dot(q, x), dot(tau, y))  # x'Px, q'x, b'y
    gap_abs = abs(terms[0] + terms[1] + terms[2])
    # compute_residuals' np.max of the terms (NaN-propagating; every norm is >= 0 or NaN)
    primal_scale = float(np.max(np.array([n_x, n_cx, n_tau])))
    stat_scale = float(np.max(np.array([n_px, n_q, 0.0, n_cty])))
    gap_scale = float(np.max(np.abs(np.array(terms))))

    def rel(value: float, scale: float) -> float:
        if not math.isfinite(value):
            return math.nan if math.isnan(value) else math.inf
        return float(value / max(1.0, scale)) if math.isfinite(scale) else math.nan

    prim_abs = float(np.max(np.array([0.0, prim_abs])))
    return {
        "primal_abs": prim_abs, "primal_rel": rel(prim_abs, primal_scale),
        "stationarity_abs": stat_abs, "stationarity_rel": rel(stat_abs, stat_scale),
        "dual_sign_abs": 0.0, "dual_sign_rel": 0.0,
        "complementarity_abs": 0.0, "complementarity_rel": rel(0.0, gap_scale),
        "gap_abs": gap_abs, "gap_rel": rel(gap_abs, gap_scale),
    }
