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

from functools import cached_property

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
    CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS,
    choose_factorization,
    grounded_laplacian_lower,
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
            self.closing = analysis.closing_edges
            self.x0 = np.zeros(self.m)
            if self.closing.size:
                self.x0[self.closing] = self._M_solve(self.tau)

    @cached_property
    def B1r(self) -> sp.csc_array:
        """``B1r``: the incidence ``B1`` without the forest roots' columns (``(m, k)``, CSC), built
        on first use: the W-projection's products go through the edge list instead
        (:meth:`incidence_products`), so a CPL solve never forms it (0.35 ms of a 6 ms solve at
        1e4 edges); the consensus program's reduced Hessian and the prepared programs use it."""
        # columns selected on the CSC form (whole columns copied; on the CSR, a search of
        # every row for them cost as much as the conversion itself)
        return sp.csc_array(sp.csc_array(self.scene.B1)[:, self.keep])

    def incidence_products(self):
        """``(Zt, Z)``: ``Zt(v) = B1r' v`` (``(m,) -> (k,)``) and ``Z(phi) = B1r phi``
        (``(k,) -> (m,)``) from the edge list alone, without forming ``B1r``.

        Row ``e = (s, t)`` of ``B1`` is ``-1`` at ``s`` and ``+1`` at ``t`` (a self-loop's two
        entries cancel), so ``(B1 u)_e = u_t - u_s`` and ``(B1' v)_a`` sums ``v_e`` over the edges
        entering ``a`` minus those leaving it; the roots' entries of ``u`` are zero (grounded).
        """
        s, t = self.edges[:, 0], self.edges[:, 1]
        n, keep = self.scene.n_nodes, self.keep

        def Zt(v: np.ndarray) -> np.ndarray:
            return (np.bincount(t, weights=v, minlength=n)
                    - np.bincount(s, weights=v, minlength=n))[keep]

        def Z(phi: np.ndarray) -> np.ndarray:
            u = np.zeros(n)
            u[keep] = phi
            return u[t] - u[s]

        return Zt, Z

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

    def _laplacian_factor(self, w: np.ndarray, rtol: float | None = None, *, field: str = "weights",
                          cold: bool = False):
        """A :class:`LaplacianSolver` of the grounded Laplacian ``B1r' diag(w) B1r`` (``None``
        when it is empty); ``rtol`` lets it use CG on small-world graphs.

        The factorization is :func:`~onnverify._internal.program_factor.choose_factorization`'s,
        with its rule for one factor+solve when ``cold`` (the structured solve) and the graph is
        not small-world; CHOLMOD runs in its simplicial mode up to ``CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS``
        on a graph that is not small-world, cold or kept (a prepared program's factor),
        and the Laplacian is assembled as the triangle it reads: the lower one for CHOLMOD, the
        upper one for QDLDL (and SuperLU)."""
        k = self.keep.size
        if k == 0:
            return None
        cold = cold and not self.small_world
        method = choose_factorization(k, cold=cold)
        lower = method == "cholmod"
        assemble = grounded_laplacian_lower if lower else grounded_laplacian_upper
        T = assemble(self.edges, self.keep_index, np.asarray(w, dtype=float))
        # simplicial on graphs with small separators, cold or kept: CHOLMOD's automatic choice
        # goes supernodal on grids from 5e3 unknowns, where the reference BLAS makes both its
        # factor (1.7-1.9x) and its re-solves (1.6-3x) slower than the simplicial mode's
        # (benchmarks/bench_scale_core.py --cold-factorizations; --kept-factorizations)
        mode = "simplicial" if not self.small_world and k <= CHOLMOD_SIMPLICIAL_MAX_UNKNOWNS else None
        return LaplacianSolver(T, rtol=rtol, small_world=self.small_world, field=field,
                               lower=lower, method=method, cholmod_mode=mode)

    # ---------------------------------------------------------------- minimization
    def minimizer(self, P: sp.sparray | None, c: np.ndarray, *, rtol: float | None = None,
                  factors: tuple | None = None, diagonal: np.ndarray | None = None,
                  cold: bool = False):
        """Return ``solve``: ``solve(c) -> (x, y)`` minimizes ``1/2 x'Px + c'x`` over the set
        (``y``: multipliers of ``Cx = tau``, sign ``Px + c + C'y = 0``).

        ``rtol`` (relative residual of the reduced system) lets a small-world graph be solved
        by CG: the Laplacian of a diagonal ``P``, or, given ``factors = (Q, K)`` with
        ``P = Q + K K'``, the reduced Hessian as an operator. ``diagonal``: the diagonal of
        ``P`` when the caller knows ``P`` is that diagonal matrix (the CPL's ``W``), which
        spares reading it off ``P``. ``cold``: the caller solves once (the structured solve), so
        the grounded Laplacian's factorization is chosen for one factor+solve (see
        :meth:`_laplacian_factor`). ``solve.laplacian_solver`` is the :class:`SPDSolver` used
        on the Laplacian route (``None`` on the KKT route).
        """
        if self.laplacian:
            w = (np.asarray(diagonal, dtype=float) if diagonal is not None
                 else _diagonal_of(sp.csc_array(P)))
            # (a singular system raises SingularSystemError naming P from the solver itself)
            if w is not None:  # P = W diagonal: B1r' W B1r straight from the edge list
                fac = self._laplacian_factor(w, rtol, field="P", cold=cold)
                Zt, Zp = self.incidence_products()
                wx0 = w * self.x0

                def solve_diagonal(c_vec: np.ndarray):
                    phi = fac.solve(-Zt(wx0 + c_vec)) if fac is not None else np.zeros(0)
                    x = self.x0 + Zp(phi) if fac is not None else self.x0.copy()
                    y = self.multiplier(w * x + c_vec)
                    return x, y

                solve_diagonal.laplacian_solver = fac if isinstance(fac, SPDSolver) else None
                return solve_diagonal
            P = sp.csc_array(P)
            Z = self.B1r
            if Z.shape[1] == 0:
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
            Zt, Zp = self.incidence_products()
            factor = self._laplacian_factor(w)
            fac = factor.solve if factor is not None else None

            def project(v: np.ndarray):
                x = self.x0 + Zp(fac(Zt(w * (v - self.x0)))) if fac is not None else self.x0.copy()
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
