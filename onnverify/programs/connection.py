"""The connection-consistency layer (CCL, Theorem 2):
``min Phi(f) = 1/2 sum w_ij ||T_ij f_j - f_i - r_ij||^2  s.t.  A f = a``
(eq:connection_objective, eq:onn_gauge_anchoring), solved as the gauge-anchored KKT system
``[[L_conn, A'], [A, 0]] [f; lambda] = [b; a]`` (eq:augmented_system).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from onnverify._internal.program_connection import assemble, holonomy_kernel
from onnverify._internal.program_factor import symmetric_factor
from onnverify.errors import GaugeError
from onnverify.programs._base import QPProgramMixin, qp_result

__all__ = [
    "ConnectionDiagnostics",
    "ConnectionProgram",
    "apply_gauge",
    "build_connection",
    "connection_diagnostics",
]

_DENSE_MAX = 2000
#: connection_diagnostics takes lambda_min and the KKT condition densely (cubic) only up to this
#: many unknowns; above, shift-invert eigsh and a 1-norm estimate on the sparse factors.
_DIAG_DENSE_MAX = 400


@dataclass(frozen=True, eq=False)
class ConnectionDiagnostics:
    """What decides uniqueness of the CCL solution (thm:gauge_uniqueness).

    Attributes:
        kernel_dim: ``dim ker L_conn``, from the holonomy of each fundamental cycle (``d`` iff all
            holonomies are the identity; the paper's "= d" holds only then).
        kernel_basis: orthonormal ``(n d, kernel_dim)`` basis of ``ker L_conn``.
        holonomies: ``(q, d, d)``, ``H_e`` for each fundamental cycle, in ``closing_edges`` order.
        holonomy_defects: ``||H_e - I||_F`` per cycle.
        singular_values: of the stacked ``H_e - I`` (the rank decision), with ``rank_tolerance``.
        anchor_rank: ``rank(A)``; ``anchor_rows``: rows of ``A``.
        gauge_fixed: ``ker L_conn`` meets ``ker A`` only at 0 (then ``f`` is unique).
        left_direction: ``(n, d)`` unit direction in ``ker L_conn`` and ``ker A`` when not fixed.
        kkt_invertible: ``gauge_fixed`` and ``A`` has full row rank.
        lambda_min: smallest eigenvalue of ``L_conn + A'A`` (0 iff not gauge fixed).
        kkt_condition: 2-norm condition number of the KKT matrix (``"dense"``, up to 400
            unknowns) or a 1-norm estimate (``"estimate"``) above; ``inf`` when singular.
    """

    kernel_dim: int
    kernel_basis: np.ndarray
    holonomies: np.ndarray
    holonomy_defects: np.ndarray
    closing_edges: np.ndarray
    singular_values: np.ndarray
    rank_tolerance: float
    kernel_method: str
    anchor_rank: int
    anchor_rows: int
    gauge_fixed: bool
    left_direction: np.ndarray | None
    kkt_invertible: bool
    lambda_min: float
    lambda_min_method: str
    kkt_condition: float
    kkt_condition_method: str

    @property
    def unique(self) -> bool:
        """Whether the minimizer ``f`` is unique (``ker L_conn ∩ ker A = {0}``)."""
        return self.gauge_fixed


@dataclass(frozen=True, eq=False)
class ConnectionProgram(QPProgramMixin):
    """The CCL as a :class:`solvers.QP`: ``P = L_conn``, ``q = -b``, ``A f = a``.

    Attributes:
        scene: the scene (transforms ``T_ij``, offsets ``r_ij``, weights, anchors).
        qp: the QP in ``f`` (flattened node-major, ``f[i*d + k]``).
        D: ``(m d) x (n d)`` residual operator; ``r`` offsets; ``w`` row weights.
        L_conn: ``D' W D``; ``b``: ``D' W r``.
    """

    scene: Any
    qp: Any
    D: sp.csr_array
    r: np.ndarray
    w: np.ndarray
    L_conn: sp.csc_array
    b: np.ndarray
    kind: str = "connection"
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def objective(self, f: np.ndarray) -> float:
        """``Phi(f) = 1/2 sum w_ij ||T_ij f_j - f_i - r_ij||^2``; ``f`` is ``(n, d)`` or flat."""
        res = self.D @ np.asarray(f, dtype=float).reshape(-1) - self.r
        return float(0.5 * np.sum(self.w * res * res))

    def kkt_matrix(self) -> sp.csc_array:
        """``[[L_conn, A'], [A, 0]]`` (eq:augmented_system), assembled once per program."""
        K = self._cache.get("kkt")
        if K is None:
            A = sp.csc_array(self.scene.anchors[0])
            K = sp.bmat([[self.L_conn, A.T], [A, None]], format="csc")
            self._cache["kkt"] = K
        return K

    def diagnostics(self, *, rank_tolerance: float = 1e-9) -> ConnectionDiagnostics:
        """Compute :class:`ConnectionDiagnostics` (see :func:`connection_diagnostics`)."""
        return connection_diagnostics(self, rank_tolerance=rank_tolerance)

    def _structured(self, tolerance):
        """The gauge-anchored KKT factorization; on small-world scenes whose anchors pin a
        whole node, first CG on the free coordinates (to ``1e-3`` of the tier), kept only if
        the residuals recomputed from ``qp`` meet the tier (both inside the timing)."""
        import dataclasses

        from onnverify.programs._base import resolve_tolerance

        tol = resolve_tolerance(tolerance)
        t0 = time.perf_counter()
        cg = self._pinned_cg(tol)
        if cg is not None:
            f, y, iterations = cg
            res = qp_result(self, "structured", None, y, None, tol, solve_time_s=0.0,
                            objective=self.objective(f), f=f.reshape(self.scene.n_nodes, -1),
                            details={"route": "pcg", "cg_iterations": iterations})
            if res.accurate:
                return dataclasses.replace(res, solve_time_s=time.perf_counter() - t0)
        K = self.kkt_matrix()
        N = self.L_conn.shape[0]
        try:
            lu = symmetric_factor(K)
            sol = lu.solve(np.concatenate([self.b, self.scene.anchors[1]]))
            ok = bool(np.all(np.isfinite(sol)))
        except RuntimeError:
            ok = False
        if not ok:
            raise _gauge_error(self)
        elapsed = time.perf_counter() - t0
        f = sol[:N]
        y = sol[N:]
        details = {"route": "kkt"}
        if cg is not None:
            details["cg_iterations"] = cg[2]  # CG answered, but missed the tier
        res = qp_result(self, "structured", None, y, None, tol, solve_time_s=elapsed,
                        objective=self.objective(f), f=f.reshape(self.scene.n_nodes, -1),
                        details=details)
        if not res.accurate:
            # An inaccurate KKT solve is most often a nearly singular system: say why.
            diag = self.diagnostics()
            if not diag.kkt_invertible:
                raise _gauge_error(self, diag)
        return res

    def _pinned_cg(self, tol):
        """``(f, y, iterations)`` by CG when the scene is small-world and connected and the
        anchors pin a whole node (see :mod:`onnverify._internal.connection_cg`), else ``None``."""
        from onnverify._internal import connection_cg as cc
        from onnverify._internal.laplacian_solve import cg_target, is_small_world

        scene = self.scene
        if scene.forest.roots.size != 1 or not is_small_world(scene.forest.depth, scene.n_nodes):
            return None
        d = self.L_conn.shape[0] // max(scene.n_nodes, 1)
        pins = cc.pinned_coordinates(scene.anchors[0], scene.anchors[1], scene.n_nodes, d)
        if pins is None or not cc.transforms_invertible(scene.transforms, d):
            return None
        return cc.solve_pinned(self.L_conn, self.b, *pins, rtol=cg_target(tol))

    def _invert(self, solution, tolerance):
        from onnverify.programs._base import no_point_result

        if solution.x is None:
            return no_point_result(self, solution, tolerance)
        f = np.asarray(solution.x)
        return qp_result(self, solution.backend, None, solution.y, solution, tolerance,
                         solve_time_s=solution.setup_time_s + solution.solve_time_s,
                         objective=self.objective(f), f=f.reshape(self.scene.n_nodes, -1))


def _gauge_error(program: ConnectionProgram, diag: ConnectionDiagnostics | None = None) -> GaugeError:
    diag = diag or program.diagnostics()
    scene = program.scene
    if not diag.gauge_fixed and diag.left_direction is not None:
        v = diag.left_direction
        top = np.argsort(-np.abs(v).ravel())[:3]
        d = scene.state_dim
        where = ", ".join(f"f[{scene.node_ids[i // d]!r}][{i % d}]={v.ravel()[i]:+.3g}" for i in top)
        return GaugeError(
            f"anchors: A f = a leaves the gauge free: dim ker L_conn = {diag.kernel_dim} and the "
            f"direction ({where}, ...) lies in ker L_conn and ker A. Anchor more coordinates "
            "(e.g. pin one node's full state: anchors.nodes).",
            field="anchors", direction=v, kernel_dim=diag.kernel_dim,
        )
    return GaugeError(
        f"anchors: A has rank {diag.anchor_rank} < {diag.anchor_rows} rows, so the KKT matrix "
        "is singular; remove the redundant anchor rows.",
        field="anchors", anchor_rank=diag.anchor_rank,
    )


def build_connection(scene, *, check_anchors: bool = True) -> ConnectionProgram:
    """Build the CCL program of Theorem 2 from the scene's transforms (identities when the
    scene has none), offsets, edge weights and gauge anchors ``(A, a)``.

    Args:
        check_anchors: for explicit anchors on systems of at most 2000 unknowns, run the
            diagnostics and raise :class:`GaugeError` (naming the free direction) when the
            anchors leave the gauge free; pass ``False`` to inspect such a program anyway.

    Raises:
        ConnectivityError: the graph is disconnected (names the components).
        GaugeError: the anchors do not remove the gauge freedom.
    """
    from solvers import QP

    scene.require_connected(program="build_connection")
    D, r, w = assemble(scene)
    WD = sp.csr_array(D.multiply(w[:, None]))
    L = sp.csc_array(D.T @ WD)
    L = sp.csc_array((L + L.T) * 0.5)
    from onnverify.programs._base import edge_products

    m_, d_ = scene.n_edges, scene.state_dim
    wr = -edge_products(np.asarray(scene.edge_weights, dtype=float), np.asarray(r).reshape(m_, d_),
                        "offset", "weight*offset").ravel()
    with np.errstate(over="ignore", invalid="ignore"):
        b = D.T @ wr
    if not np.all(np.isfinite(b)):
        from onnverify.errors import InvalidValueError

        i = int(np.flatnonzero(~np.isfinite(b))[0])
        node = i // max(scene.state_dim, 1)
        raise InvalidValueError(
            f"nodes[{node}].state: the weighted offsets of the edges at this node sum past the float "
            "range; rescale the offsets or the weights",
            field=f"nodes[{node}].state",
        )
    A, a = scene.anchors
    qp = QP(P=L, q=-b, A=A, b=a)
    program = ConnectionProgram(scene=scene, qp=qp, D=D, r=r, w=w, L_conn=L, b=b)
    # The default anchor pins a whole node, which fixes every gauge of a connected graph;
    # explicit anchors are checked here when the check is cheap (else at solve time).
    if check_anchors and scene.anchors_kind != "default" and L.shape[0] <= _DENSE_MAX:
        diag = connection_diagnostics(program)
        if not diag.kkt_invertible:
            raise _gauge_error(program, diag)
    return program


def connection_diagnostics(program_or_scene, *, rank_tolerance: float = 1e-9) -> ConnectionDiagnostics:
    """Decide uniqueness of the CCL solution exactly for the given transforms.

    ``dim ker L_conn`` from the holonomy of every fundamental cycle (the paper's proof assumes
    it is ``d``); whether ``ker L_conn ∩ ker A = {0}`` (rank of ``A K`` for a kernel basis
    ``K``) and, if not, a direction left free; ``lambda_min(L_conn + A'A)``; the KKT condition
    number (2-norm, dense, up to 400 unknowns; a 1-norm estimate above).
    """
    program = (program_or_scene if isinstance(program_or_scene, ConnectionProgram)
               else build_connection(program_or_scene, check_anchors=False))
    scene = program.scene
    basis, H, s, method = holonomy_kernel(scene, rank_tolerance=rank_tolerance)
    k = basis.shape[1]
    A = sp.csr_array(scene.anchors[0])
    Ad = A.toarray() if A.shape[0] * A.shape[1] <= 4_000_000 else None
    if Ad is not None:
        sa = np.linalg.svd(Ad, compute_uv=False) if Ad.size else np.zeros(0)
        anchor_rank = int(np.sum(sa > 1e-10 * max(1.0, sa.max(initial=0.0))))
    else:
        anchor_rank = A.shape[0]
    left = None
    gauge_fixed = True
    if k:
        AK = A @ basis
        _, sk, Vt = np.linalg.svd(AK, full_matrices=True)
        rk = int(np.sum(sk > 1e-9 * max(1.0, sk.max(initial=0.0))))
        if rk < k:
            gauge_fixed = False
            v = basis @ Vt[rk]
            left = (v / np.linalg.norm(v)).reshape(scene.n_nodes, -1)
    M = sp.csc_array(program.L_conn + A.T @ A)
    N = M.shape[0]
    if N <= _DIAG_DENSE_MAX:
        lam = float(np.linalg.eigvalsh(M.toarray())[0])
        lam_method = "dense"
    else:
        try:
            shift = -1e-8 * max(1.0, float(spla.norm(M, 1)))
            lam = float(spla.eigsh(M, k=1, sigma=shift, which="LM", return_eigenvectors=False)[0])
            lam_method = "shift-invert"
        except (RuntimeError, spla.ArpackNoConvergence):
            lam, lam_method = 0.0, "shift-invert (failed: singular)"
    K = program.kkt_matrix()
    if K.shape[0] <= _DIAG_DENSE_MAX:
        cond = float(np.linalg.cond(K.toarray()))
        cond_method = "dense"
    else:
        try:
            lu = symmetric_factor(K)
            inv = spla.LinearOperator(K.shape, matvec=lu.solve,
                                      rmatvec=lambda v: lu.solve(v, trans="T"), dtype=float)
            cond = float(spla.norm(K, 1) * spla.onenormest(inv))
        except RuntimeError:
            cond = float("inf")
        cond_method = "estimate"
    if not np.isfinite(cond):
        cond = float("inf")
    defects = np.linalg.norm(H - np.eye(scene.state_dim), axis=(1, 2)) if H.size else np.zeros(0)
    return ConnectionDiagnostics(
        kernel_dim=k, kernel_basis=basis, holonomies=H, holonomy_defects=defects,
        closing_edges=scene.forest.nontree_edges, singular_values=s,
        rank_tolerance=rank_tolerance, kernel_method=method, anchor_rank=anchor_rank,
        anchor_rows=A.shape[0], gauge_fixed=gauge_fixed, left_direction=left,
        kkt_invertible=gauge_fixed and anchor_rank == A.shape[0], lambda_min=lam,
        lambda_min_method=lam_method, kkt_condition=cond, kkt_condition_method=cond_method,
    )


def apply_gauge(scene, g: np.ndarray, f: np.ndarray | None = None):
    """Apply the gauge ``g = (g_i)`` (``(n, d, d)`` invertible) of thm:gauge_invariance:
    ``T_ij -> g_i T_ij g_j^-1``, ``r_ij -> g_i r_ij``, ``f_i -> g_i f_i``, anchors
    ``A -> A g^-1`` (so ``A f = a`` is preserved). Returns ``(scene', f')`` (``f'`` is ``None``
    when ``f`` is). For orthogonal ``g``, ``Phi'(f') = Phi(f)``.
    """
    g = np.asarray(g, dtype=float)
    n, d = scene.n_nodes, scene.state_dim
    if g.shape != (n, d, d):
        from onnverify.errors import ShapeError

        raise ShapeError(f"g: expected shape ({n}, {d}, {d}), got {g.shape}", field="g")
    ginv = np.linalg.inv(g)
    T = scene.transforms_or_identity
    i, j = scene.edges[:, 0], scene.edges[:, 1]
    T2 = g[i] @ T @ ginv[j]
    r2 = np.einsum("eab,eb->ea", g[i], scene.offsets_or_zero)
    A, a = scene.anchors
    Ginv = sp.block_diag(list(ginv), format="csr")
    new = scene.with_(transforms=T2, offsets=r2, anchors=(sp.csr_array(A @ Ginv), a),
                      states=np.einsum("nab,nb->na", g, scene.states))
    f2 = None if f is None else np.einsum("nab,nb->na", g, np.asarray(f).reshape(n, d))
    return new, f2
