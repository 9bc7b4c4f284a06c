"""Sparse assembly of the connection Laplacian and the holonomy analysis of its kernel.

Residual of edge ``e = (i, j)``: ``T_e f_j - f_i - r_e`` (eq:connection_objective with the
offsets of the CCL), stacked as ``D f - r`` with ``D`` of size ``(m d) x (n d)``;
``L_conn = D' W D``, ``b = D' W r`` and ``Phi(f) = 1/2 ||D f - r||_W^2``.

Kernel (thm:gauge_uniqueness): ``ker L_conn = {f : T_e f_j = f_i for all e}``. On a connected
graph with invertible transforms, a kernel element is fixed by its value at the root: along
the BFS tree ``f_v = G_v f_root``, and each closing edge ``e = (i, j)`` adds the condition
``(T_e G_j - G_i) f_root = 0``, i.e. ``f_root`` is fixed by the holonomy
``H_e = G_i^{-1} T_e G_j`` of the fundamental cycle. So ``dim ker L_conn = d - rank`` of the
stacked conditions: ``d`` exactly when every holonomy is the identity, less otherwise.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def check_size(scene) -> None:
    """Refuse, before allocating, a scene whose dense ``d x d`` edge transforms (identities
    included) and per-node transports exceed the memory budget (OverBudgetError naming state_dim)."""
    from onnverify._internal.budget import check_memory

    m, n, d = scene.n_edges, scene.n_nodes, scene.state_dim
    # per edge block: d*d values + two int64 index arrays (COO) and the CSR copy; per node: G_v
    check_memory(8.0 * d * d * (4 * max(m, 1) + n), field="state_dim",
                 what=f"the connection operator of {m} edge(s) and {n} node(s) with {d}x{d} transforms")


def assemble(scene) -> tuple[sp.csr_array, np.ndarray, np.ndarray]:
    """Return ``(D, r, w)``: the stacked residual operator, offsets and per-row weights."""
    check_size(scene)
    m, n, d = scene.n_edges, scene.n_nodes, scene.state_dim
    T = scene.transforms_or_identity
    src, tgt = scene.edges[:, 0], scene.edges[:, 1]
    k = np.arange(d)
    rows_i = (np.arange(m)[:, None] * d + k[None, :]).ravel()
    cols_i = (src[:, None] * d + k[None, :]).ravel()
    rows_t = np.broadcast_to((np.arange(m)[:, None, None] * d + k[None, :, None]), (m, d, d)).ravel()
    cols_t = np.broadcast_to((tgt[:, None, None] * d + k[None, None, :]), (m, d, d)).ravel()
    data = np.concatenate([-np.ones(m * d), np.asarray(T, dtype=float).ravel()])
    D = sp.csr_array(
        (data, (np.concatenate([rows_i, rows_t]), np.concatenate([cols_i, cols_t]))),
        shape=(m * d, n * d),
    )
    r = np.asarray(scene.offsets_or_zero, dtype=float).ravel()
    w = np.repeat(np.asarray(scene.edge_weights, dtype=float), d)
    return D, r, w


def tree_transport(scene, *, cond_limit: float = 1e12):
    """Return ``G`` (``(n, d, d)``): ``f_v = G_v f_root`` on the BFS tree, or ``None`` if a tree
    edge walked against its orientation has a transform too ill-conditioned to invert."""
    check_size(scene)
    n, d = scene.n_nodes, scene.state_dim
    T = np.asarray(scene.transforms_or_identity, dtype=float)
    forest = scene.forest
    G = np.zeros((n, d, d))
    G[forest.roots] = np.eye(d)
    depth = forest.depth
    for level in range(1, int(depth.max(initial=0)) + 1):
        vs = np.flatnonzero(depth == level)
        p = forest.parent[vs]
        e = forest.parent_edge[vs]
        forward = scene.edges[e, 0] == vs  # edge (v, p): f_v = T_e f_p
        Te = T[e]
        step = Te.copy()
        back = ~forward
        if back.any():
            if np.any(np.linalg.cond(Te[back]) > cond_limit):
                return None
            step[back] = np.linalg.inv(Te[back])
        G[vs] = step @ G[p]
    return G


def holonomy_kernel(scene, *, rank_tolerance: float):
    """Return ``(kernel_basis (n d, k), holonomies (q, d, d), singular_values, method)``.

    ``method`` is ``"holonomy"`` when the tree transport exists, else ``"dense-nullspace"``
    (SVD of ``D``, for non-invertible transforms).
    """
    n, d = scene.n_nodes, scene.state_dim
    T = np.asarray(scene.transforms_or_identity, dtype=float)
    G = tree_transport(scene)
    closing = scene.forest.nontree_edges
    if G is None:
        D, _, _ = assemble(scene)
        if D.shape[1] > 3000:
            from onnverify.errors import OverBudgetError

            raise OverBudgetError(
                "transforms: a tree transform is singular, so the kernel needs a dense SVD of "
                f"a {D.shape[0]}x{D.shape[1]} matrix, over budget", field="transforms",
            )
        U, s, Vt = np.linalg.svd(D.toarray(), full_matrices=True)
        smax = s.max(initial=0.0)
        rank = int(np.sum(s > rank_tolerance * max(1.0, smax)))
        return Vt[rank:].T, np.zeros((0, d, d)), s, "dense-nullspace"
    i, j = scene.edges[closing, 0], scene.edges[closing, 1]
    Gi, Gj = G[i], G[j]
    TGj = T[closing] @ Gj
    H = np.linalg.solve(Gi, TGj) if closing.size else np.zeros((0, d, d))
    stack = (H - np.eye(d)).reshape(-1, d)
    if stack.shape[0]:
        # (q d) x d with q d >= d: the reduced SVD already has the full d x d Vt; the full one
        # built a (q d)^2 U (3 GB at 10^4 edges) that nothing reads
        _, s, Vt = np.linalg.svd(stack, full_matrices=False)
    else:
        s, Vt = np.zeros(0), np.eye(d)
    rank = int(np.sum(s > rank_tolerance * max(1.0, s.max(initial=0.0))))
    V = Vt[rank:].T  # (d, k): f_root directions that every holonomy fixes
    basis = (G @ V).reshape(n * d, -1)
    if basis.shape[1]:
        basis, _ = np.linalg.qr(basis)
    return basis, H, s, "holonomy"
