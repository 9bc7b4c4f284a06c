"""One factorization of ``K = [[P, C'], [C, 0]]``, many right-hand sides.

``solve(a, b)`` returns ``(u, v)`` with ``P u + C'v = a`` and ``C u = b`` for a batch of
right-hand sides (rows of ``a`` and ``b``). The forward solve of a layer, its JVP (``a, b`` the
differentiated optimality conditions) and its VJP (``K`` is symmetric: ``a = g``, ``b = 0``) all
go through the same object, so a backward pass costs one more solve with the forward factor.

Routes, as the structured solver of :mod:`onnverify._internal.program_affine`:

* Laplacian (``C`` spans the cycle space): ``{C u = b} = u0(b) + Im(B1r)`` with ``u0`` on the
  closing edges, ``u0[closing] = M^-1 b``; then ``(B1r' P B1r) phi = B1r'(a - P u0)`` (a grounded
  weighted graph Laplacian when ``P = W``) and ``v = M^-T (a - P u)[closing]``.
* Schur (diagonal ``P``, any full-row-rank ``C``): ``(C P^-1 C') v = C P^-1 a - b``,
  ``u = P^-1 (a - C'v)``.
* KKT: a symmetric LU of ``K`` itself.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from onnverify._internal.laplacian_solve import reduced_hessian_solver
from onnverify._internal.program_factor import spd_factor, symmetric_factor
from onnverify.errors import SingularSystemError


class EqualityKKT:
    """Factor ``[[P, C'], [C, 0]]`` once.

    Args:
        C: ``(q, m)`` constraint matrix (full row rank).
        p_diag: the diagonal of ``P`` when ``P`` is diagonal (then ``P`` is ignored).
        P: ``P`` as a sparse matrix otherwise.
        affine: an :class:`~onnverify._internal.program_affine.AffineSet` of ``C`` (its
            Laplacian data are reused when ``C`` spans the cycle space), or ``None``.
    """

    def __init__(self, C, *, p_diag: np.ndarray | None = None, P=None, affine=None) -> None:
        self.C = sp.csr_array(C)
        self.CT = sp.csr_array(self.C.T)
        self.q, self.m = self.C.shape
        self.p_diag = None if p_diag is None else np.asarray(p_diag, dtype=float)
        self.P = sp.diags_array(self.p_diag).tocsr() if self.p_diag is not None else sp.csr_array(P)
        self.affine = affine
        if affine is not None and affine.laplacian:
            self.route = "laplacian"
            self.Z = affine.B1r
            self.ZT = sp.csr_array(self.Z.T)
            if self.p_diag is not None:
                self._fac = affine._laplacian_factor(self.p_diag)
            elif self.Z.shape[1] == 0:
                self._fac = None
            else:
                self._fac = reduced_hessian_solver(self.Z, self.P, None, rtol=None, small_world=False)
        elif self.p_diag is not None:
            self.route = "schur"
            if self.q:
                S = sp.csc_array(self.C @ (sp.diags_array(1.0 / self.p_diag) @ self.CT))
                try:
                    self._fac = spd_factor(S)
                except RuntimeError as err:
                    raise SingularSystemError("C P^-1 C' is singular (C is rank-deficient)",
                                              field="C") from err
            else:
                self._fac = None
        else:
            self.route = "kkt"
            K = sp.bmat([[self.P, self.CT], [self.C, None]], format="csc") if self.q else sp.csc_array(self.P)
            try:
                self._fac = symmetric_factor(K)
            except RuntimeError as err:
                raise SingularSystemError("the KKT matrix [[P, C'], [C, 0]] is singular", field="P") from err

    def solve(self, a: np.ndarray, b: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``(u, v)`` for rows ``a`` (``(B, m)`` or ``(m,)``) and ``b`` (``(B, q)``, ``(q,)``, or
        ``None`` for zero)."""
        a = np.asarray(a, dtype=float)
        single = a.ndim == 1
        A = np.atleast_2d(a)
        nb = A.shape[0]
        Bm = np.zeros((nb, self.q)) if b is None else np.atleast_2d(np.asarray(b, dtype=float))
        if self.route == "laplacian":
            U0 = np.zeros((nb, self.m))
            if self.q and np.any(Bm):
                closing = self.affine.closing
                U0[:, closing] = self.affine._M_solve(Bm.T).T.reshape(nb, -1)
            rhs = self.ZT @ (A - (self.P @ U0.T).T).T  # (nk, B)
            if self._fac is None:
                U = U0
            else:
                phi = self._fac.solve(rhs if nb > 1 else rhs[:, 0])
                U = U0 + (self.Z @ np.reshape(phi, (rhs.shape[0], nb))).T
            R = A - (self.P @ U.T).T
            if self.q:
                V = self.affine._M_solve(R[:, self.affine.closing].T, trans=True)
                V = np.reshape(V, (self.q, nb)).T
            else:
                V = np.zeros((nb, 0))
        elif self.route == "schur":
            pinv = 1.0 / self.p_diag
            if self.q:
                rhs = (self.C @ (A * pinv).T) - Bm.T
                V = np.reshape(self._fac.solve(rhs if nb > 1 else rhs[:, 0]), (self.q, nb)).T
                U = (A - (self.CT @ V.T).T) * pinv
            else:
                V, U = np.zeros((nb, 0)), A * pinv
        else:
            rhs = np.vstack([A.T, Bm.T])
            sol = np.reshape(self._fac.solve(rhs if nb > 1 else rhs[:, 0]), (self.m + self.q, nb))
            U, V = sol[: self.m].T, sol[self.m:].T
        if single:
            return U[0], V[0]
        return U, V

    def residual(self, u: np.ndarray, v: np.ndarray, a: np.ndarray, b: np.ndarray | None) -> dict:
        """Relative residuals ``||P u + C'v - a||_inf`` and ``||C u - b||_inf`` of a solve,
        recomputed from the matrices (never trusted from the factorization)."""
        u, v, a = (np.atleast_2d(t) for t in (u, v, a))
        b = np.zeros((u.shape[0], self.q)) if b is None else np.atleast_2d(b)
        Pu = (self.P @ u.T).T
        Ctv = (self.CT @ v.T).T
        stat = np.abs(Pu + Ctv - a).max(initial=0.0)
        Cu = (self.C @ u.T).T
        prim = np.abs(Cu - b).max(initial=0.0)
        s_scale = 1.0 + max(np.abs(Pu).max(initial=0.0), np.abs(Ctv).max(initial=0.0), np.abs(a).max(initial=0.0))
        p_scale = 1.0 + max(np.abs(Cu).max(initial=0.0), np.abs(b).max(initial=0.0))
        return {"stationarity_rel": float(stat / s_scale), "primal_rel": float(prim / p_scale)}
