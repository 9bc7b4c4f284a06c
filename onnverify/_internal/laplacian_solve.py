"""Solving the grounded weighted graph Laplacian ``L0 phi = r`` (``L0 = B1r' W B1r``).

Two methods, chosen by the graph:

* **a sparse factorization** (QDLDL's LDL' or CHOLMOD's, both with AMD ordering, chosen by
  :func:`~onnverify._internal.program_factor.choose_factorization`): exact, and cheap where
  elimination fills in little, i.e. on graphs with small separators, the spatial scene graphs
  (random geometric graphs, grids). At 1e4 edges a geometric scene's factor has 26-28k entries
  and one factor+solve costs 2-3 ms, about half of it the AMD ordering.
* **Jacobi-preconditioned conjugate gradients** (``scipy.sparse.linalg.cg``): on graphs with
  hubs and a small diameter (Barabasi-Albert "scale-free" scenes) elimination fills in badly
  (230k factor entries and 63 ms at 1e4 edges) while ``D^-1/2 L0 D^-1/2`` is well conditioned:
  42 iterations, 3.0 ms, to a relative residual of 1e-12 on the same graph.

The graph is taken for a small-world one when its BFS spanning forest is shallow (depth at most
``log2 n``; geometric scenes at 1e4 edges have depth 70, grids 140, scale-free scenes 4), and
the plain Laplacian route also needs ``LAPLACIAN_CG_MIN_NODES`` nodes (below that the
factorization is cheaper still); the reduced Hessian of the consensus program and the CCL fill
in more and take CG from 64 nodes on. That choice only decides speed: CG runs only when the caller gives a target accuracy, and when it
does not reach it within its iteration budget the factorization answers instead.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from onnverify._internal.program_factor import spd_factor

__all__ = [
    "LAPLACIAN_CG_MIN_NODES",
    "LaplacianSolver",
    "SPDSolver",
    "cg_target",
    "is_small_world",
    "pcg",
    "reduced_hessian_solver",
]

# CG iterations allowed before the factorization takes over (an expander needs 40-60).
_CG_MAX_ITER = 300


# Below this many nodes a scale-free Laplacian still factorizes faster than CG reaches 1e-12
# (336 nodes: 0.87 ms against 1.5 ms; 670: 1.7 against 1.6; 1003: 2.9 against 1.9 ms).
LAPLACIAN_CG_MIN_NODES = 640


def cg_target(tolerance) -> float:
    """CG's relative-residual target for a :class:`solvers.Tolerance`: ``1e-3`` of its tightest
    bound (the recomputed residuals must then still meet the tier), at least ``1e-14``."""
    return max(1e-3 * tolerance.tightest, 1e-14)


def pcg(H, rhs: np.ndarray, diagonal: np.ndarray, rtol: float,
        max_iter: int | None = None) -> tuple[np.ndarray | None, int]:
    """Jacobi-preconditioned CG on ``H x = rhs`` (``scipy.sparse.linalg.cg``): ``(x, iterations)``
    when ``||H x - rhs||_2 <= 10 rtol ||rhs||_2`` holds for the true residual, else
    ``(None, iterations)``."""
    rhs = np.asarray(rhs, dtype=float)
    norm = float(np.linalg.norm(rhs))
    if norm == 0.0:
        return np.zeros_like(rhs), 0
    dinv = 1.0 / np.asarray(diagonal, dtype=float)
    M = spla.LinearOperator(H.shape, matvec=lambda v: dinv * v, dtype=float)
    count = [0]

    def tick(_xk) -> None:
        count[0] += 1

    x, info = spla.cg(H, rhs, rtol=rtol, atol=0.0, maxiter=max_iter or _CG_MAX_ITER, M=M,
                      callback=tick)
    if info == 0 and np.linalg.norm(H @ x - rhs) <= 10.0 * rtol * norm:
        return x, count[0]
    return None, count[0]


def is_small_world(depth: np.ndarray, n_nodes: int, *, min_nodes: int = 64) -> bool:
    """Whether a BFS spanning forest of ``depth`` (per node) is at most ``log2 n`` deep, on at
    least ``min_nodes`` nodes (smaller systems factorize in microseconds)."""
    if n_nodes < min_nodes or depth.size == 0:
        return False
    return bool(int(np.max(depth)) <= math.log2(n_nodes))


class SPDSolver:
    """``solve(r) -> phi`` with ``H phi = r`` for a symmetric positive definite ``H``: by
    Jacobi-preconditioned CG when an operator and a target are given, else (and whenever CG
    misses its target) by the factorization ``exact()`` builds, once, on first need.

    Args:
        exact: builds the factorization (an object with ``solve``); a ``RuntimeError`` from it
            (a singular matrix) is raised as :class:`onnverify.errors.SingularSystemError`
            with ``singular_message``.
        operator: ``H`` as a matrix or :class:`scipy.sparse.linalg.LinearOperator`, for CG.
        diagonal: the diagonal of ``H`` (the Jacobi preconditioner).
        rtol: relative residual ``||H phi - r||_2 <= rtol ||r||_2`` CG must reach.
        singular_message, field: what the error says and names.

    Attributes:
        method: the factorization that answers (``"cholmod"``, ``"qdldl"`` or ``"superlu"``,
            see :func:`~onnverify._internal.program_factor.spd_factor`), ``"pcg"``, or
            ``"pcg, then <factorization>"`` once CG missed its target.
        factorization: the factorization alone, ``"none"`` while CG has answered every solve.
        iterations: CG iterations spent (0 when only the factorization ran).
    """

    def __init__(self, exact, *, operator=None, diagonal: np.ndarray | None = None,
                 rtol: float | None = None, singular_message: str = "the system is singular",
                 field: str | None = None) -> None:
        self._make_exact = exact
        self._factor = None
        self.rtol = rtol
        self.iterations = 0
        self._message = singular_message
        self._field = field
        self.iterative = operator is not None and diagonal is not None and rtol is not None
        if self.iterative and np.all(diagonal > 0) and np.all(np.isfinite(diagonal)):
            self.method = "pcg"
            self._H = operator
            self._diagonal = np.asarray(diagonal, dtype=float)
        else:
            self.iterative = False
            self.method = self._exact().method

    def _exact(self):
        if self._factor is None:
            from onnverify.errors import SingularSystemError

            try:
                self._factor = self._make_exact()
            except RuntimeError as err:
                raise SingularSystemError(self._message, field=self._field) from err
        return self._factor

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """Return ``phi`` with ``H phi = rhs``."""
        rhs = np.asarray(rhs, dtype=float)
        if self.method != "pcg":
            return self._exact().solve(rhs)
        phi, iterations = pcg(self._H, rhs, self._diagonal, self.rtol)
        self.iterations += iterations
        if phi is not None:
            return phi
        factor = self._exact()
        self.method = f"pcg, then {factor.method}"
        return factor.solve(rhs)

    def fall_back(self) -> None:
        """Answer every later ``solve`` by the factorization (the caller found CG inaccurate)."""
        if self.method == "pcg":
            self.method = f"pcg, then {self._exact().method}"

    @property
    def factorization(self) -> str:
        """The factorization built (``"cholmod"``, ``"qdldl"``, ``"superlu"``), or ``"none"``."""
        return "none" if self._factor is None else str(self._factor.method)


class LaplacianSolver(SPDSolver):
    """:class:`SPDSolver` of the grounded Laplacian from one triangle of it.

    Args:
        U: upper triangle of the grounded Laplacian (CSC, summed duplicates), or with
            ``lower=True`` its lower triangle (canonical CSC).
        rtol: CG's target; ``None`` (default) always factorizes.
        small_world: whether the graph is a small-world one (see :func:`is_small_world`); CG is
            tried first only then, and from ``LAPLACIAN_CG_MIN_NODES`` unknowns on.
        field: the input a singular Laplacian is blamed on (its weights).
        lower: whether ``U`` is the lower triangle.
        method: the factorization (see :func:`~onnverify._internal.program_factor.spd_factor`;
            ``None``: its automatic choice); ``cholmod_mode``: CHOLMOD's mode there.
    """

    def __init__(self, U: sp.csc_array, *, rtol: float | None = None, small_world: bool = False,
                 field: str = "weights", lower: bool = False, method: str | None = None,
                 cholmod_mode: str | None = None) -> None:
        operator = diagonal = None
        if rtol is not None and small_world and U.shape[0] + 1 >= LAPLACIAN_CG_MIN_NODES:
            operator = sp.csr_array(U + (sp.tril(U, k=-1) if lower else sp.triu(U, k=1)).T)
            diagonal = operator.diagonal()
        super().__init__(lambda: spd_factor(U, upper=not lower, lower=lower, method=method,
                                            cholmod_mode=cholmod_mode),
                         operator=operator, diagonal=diagonal, rtol=rtol, field=field,
                         singular_message=f"{field}: the grounded Laplacian B1r' W B1r is singular "
                                          "(a weight that is not positive?)")


def reduced_hessian_solver(Z: sp.sparray, P: sp.sparray, factors, *, rtol: float | None,
                           small_world: bool) -> SPDSolver:
    """:class:`SPDSolver` of ``H = Z' P Z``. With ``factors = (Q, K)``, ``P = Q + K K'``, a target
    and a small-world graph, CG runs on ``v -> Z'(Q Z v + K (K' Z v))`` without forming ``H``
    (on a scale-free scene ``H = B1r'(W + B1 B1')B1r`` couples nodes two hops apart around the
    hubs: 2.3 s to factorize at 1e4 edges, 28 ms by 134 CG iterations)."""
    Z = sp.csc_array(Z)

    def exact():
        H = sp.csc_array(Z.T @ (P @ Z))
        return spd_factor(H)

    operator = diagonal = None
    if factors is not None and rtol is not None and small_world:
        Q, K = (sp.csr_array(F) for F in factors)
        ZT = sp.csr_array(Z.T)
        KT = sp.csr_array(K.T)

        def matvec(v: np.ndarray) -> np.ndarray:
            zv = Z @ v
            return ZT @ (Q @ zv + K @ (KT @ zv))

        KtZ = sp.csc_array(KT @ Z)
        diagonal = (np.asarray(Z.multiply(Q @ Z).sum(axis=0)).ravel()
                    + np.asarray(KtZ.multiply(KtZ).sum(axis=0)).ravel())
        operator = spla.LinearOperator((Z.shape[1], Z.shape[1]), matvec=matvec, dtype=float)
    return SPDSolver(exact, operator=operator, diagonal=diagonal, rtol=rtol, field="P",
                     singular_message="P: the reduced Hessian B1r' P B1r is singular; the energy "
                                      "is not strictly convex on the feasible set")
