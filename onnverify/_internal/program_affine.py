"""Projection onto ``{x : C x = tau}`` and minimization of quadratics over it.

Laplacian route (``C`` spans the cycle space): the feasible set is ``x0 + Im(B1)`` with
``x0`` supported on the closing edges, ``x0[closing] = M^{-1} tau``. Writing
``x = x0 + B1r phi`` (``B1r``: ``B1`` without the forest roots' columns, full column rank), a
quadratic ``1/2 x'Px + c'x`` reduces to ``(B1r' P B1r) phi = -B1r'(P x0 + c)``; for the
W-projection ``P = W`` this is one grounded weighted graph Laplacian solve. The multiplier of
``Cx = tau`` follows from ``(C^T y)[closing] = M^T y = -(P x + c)[closing]``.

Schur route (any full-row-rank ``C``): ``x = v - W^{-1} C^T y``, ``(C W^{-1} C^T) y = C v - tau``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from onnverify._internal.laplacian_solve import (
    LaplacianSolver,
    SPDSolver,
    is_small_world,
    reduced_hessian_solver,
)
from onnverify._internal.program_factor import (
    grounded_laplacian_upper,
    spd_factor,
    symmetric_factor,
)
from onnverify.errors import SingularSystemError


class AffineSet:
    """``{x : C x = tau}`` with the data needed to project onto it and to minimize over it."""

    def __init__(self, scene, analysis) -> None:
        self.scene = scene
        self.analysis = analysis
        self.C = sp.csr_array(scene.C)
        self.tau = np.asarray(scene.tau, dtype=float)
        self.m = scene.n_edges
        self.laplacian = bool(analysis.spans_cycle_space)
        if self.laplacian:
            roots = scene.forest.roots
            # a boolean mask, not np.setdiff1d (a hash-based unique of all n nodes: 0.13 s of
            # a 2.6 s CPL at 1e6 edges); both give the kept nodes in ascending order
            kept = np.ones(scene.n_nodes, dtype=bool)
            kept[roots] = False
            self.keep = np.flatnonzero(kept)
            self.keep_index = np.full(scene.n_nodes, -1, dtype=np.int64)
            self.keep_index[self.keep] = np.arange(self.keep.size)
            self.edges = np.asarray(scene.edges, dtype=np.int64)
            self.small_world = is_small_world(scene.forest.depth, scene.n_nodes)
            # columns selected on the CSC form (whole columns copied; on the CSR, a search of
            # every row for them cost as much as the conversion itself)
            self.B1r = sp.csc_array(sp.csc_array(scene.B1)[:, self.keep])
            self.closing = analysis.closing_edges
            self.x0 = np.zeros(self.m)
            if self.closing.size:
                self.x0[self.closing] = self._M_solve(self.tau)

    # ---------------------------------------------------------------- closing-edge block M
    def _M_solve(self, rhs: np.ndarray, *, trans: bool = False) -> np.ndarray:
        lu = self.analysis.lu_M
        if lu is None:
            return np.array(rhs, dtype=float)
        return lu.solve(np.asarray(rhs, dtype=float), trans="T" if trans else "N")

    def multiplier(self, g: np.ndarray) -> np.ndarray:
        """Return ``y`` with ``C^T y = -g`` for a ``g`` in the row space of ``C``."""
        if self.laplacian:
            return -self._M_solve(g[self.closing], trans=True)
        y, *_ = spla.lsqr(self.C.T, -g, atol=1e-14, btol=1e-14, iter_lim=10 * self.m)[:1]
        return y

    def _laplacian_factor(self, w: np.ndarray, rtol: float | None = None, *, field: str = "weights"):
        """A :class:`LaplacianSolver` of the grounded Laplacian ``B1r' diag(w) B1r`` (``None``
        when it is empty); ``rtol`` lets it use CG on small-world graphs."""
        if self.keep.size == 0:
            return None
        U = grounded_laplacian_upper(self.edges, self.keep_index, np.asarray(w, dtype=float))
        return LaplacianSolver(U, rtol=rtol, small_world=self.small_world, field=field)

    # ---------------------------------------------------------------- minimization
    def minimizer(self, P: sp.sparray, c: np.ndarray, *, rtol: float | None = None,
                  factors: tuple | None = None):
        """Return ``solve``: ``solve(c) -> (x, y)`` minimizes ``1/2 x'Px + c'x`` over the set
        (``y``: multipliers of ``Cx = tau``, sign ``Px + c + C'y = 0``).

        ``rtol`` (relative residual of the reduced system) lets a small-world graph be solved
        by CG: the Laplacian of a diagonal ``P``, or, given ``factors = (Q, K)`` with
        ``P = Q + K K'``, the reduced Hessian as an operator. ``solve.laplacian_solver`` is the
        :class:`SPDSolver` used on the Laplacian route (``None`` on the KKT route).
        """
        P = sp.csc_array(P)
        if self.laplacian:
            Z = self.B1r
            w = _diagonal_of(P)
            # (a singular system raises SingularSystemError naming P from the solver itself)
            if w is not None:  # P = W diagonal: B1r' W B1r straight from the edge list
                fac = self._laplacian_factor(w, rtol, field="P")
            elif Z.shape[1] == 0:
                fac = None
            else:
                fac = reduced_hessian_solver(Z, P, factors, rtol=rtol, small_world=self.small_world)
            Px0 = P @ self.x0

            def solve(c_vec: np.ndarray):
                rhs = -(Z.T @ (Px0 + c_vec))
                phi = fac.solve(rhs) if fac is not None else np.zeros(0)
                x = self.x0 + Z @ phi
                y = self.multiplier(P @ x + c_vec)
                return x, y

            solve.laplacian_solver = fac if isinstance(fac, SPDSolver) else None
            return solve
        q = self.C.shape[0]
        K = sp.bmat([[P, self.C.T], [self.C, None]], format="csc")
        try:
            fac = symmetric_factor(K)
        except RuntimeError as err:
            raise SingularSystemError(
                "the KKT matrix [[P, C'], [C, 0]] is singular", field="P"
            ) from err

        def solve_kkt(c_vec: np.ndarray):
            sol = fac.solve(np.concatenate([-c_vec, self.tau]))
            return sol[: self.m], sol[self.m: self.m + q]

        solve_kkt.laplacian_solver = None
        return solve_kkt

    def projector(self, weights: np.ndarray | None = None):
        """Return ``project(v) -> (x, y)``: the ``W``-orthogonal projection onto the set
        (``W = diag(weights)``, identity when ``None``) and its multiplier."""
        w = np.ones(self.m) if weights is None else np.asarray(weights, dtype=float)
        if self.laplacian:
            Z = self.B1r
            factor = self._laplacian_factor(w)
            fac = factor.solve if factor is not None else None

            def project(v: np.ndarray):
                rhs = Z.T @ (w * (v - self.x0))
                phi = fac(rhs) if fac is not None else np.zeros(0)
                x = self.x0 + Z @ phi
                y = self.multiplier(w * (x - v))
                return x, y

            return project
        winv = 1.0 / w
        S = sp.csc_array(self.C @ (sp.diags_array(winv) @ self.C.T))
        try:
            fac = spd_factor(S)
        except RuntimeError as err:
            raise SingularSystemError("C W^-1 C' is singular (C is rank-deficient)", field="C") from err

        def project_schur(v: np.ndarray):
            y = fac.solve(self.C @ v - self.tau)
            x = v - winv * (self.C.T @ y)
            return x, y

        return project_schur


def _diagonal_of(P: sp.csc_array) -> np.ndarray | None:
    """The diagonal of ``P`` when ``P`` is a diagonal matrix (one stored entry per column, on the
    diagonal), else ``None``."""
    n = P.shape[0]
    if P.nnz != n or not np.array_equal(P.indptr, np.arange(n + 1)):
        return None
    if not np.array_equal(P.indices, np.arange(n)):
        return None
    return np.asarray(P.data, dtype=float)
