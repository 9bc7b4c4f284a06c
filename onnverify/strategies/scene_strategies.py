"""Hypothesis strategies for scenes: connected graphs, cycle constraints (consistent or not),
connections with trivial or non-trivial holonomy, and scene sequences.

Example::

    from hypothesis import given
    from onnverify import strategies as ost, build_projection, solve

    @given(ost.scenes(min_nodes=4, max_nodes=10))
    def test_projection_is_feasible(scene):
        x = solve(build_projection(scene), backend="structured").x
        assert abs(scene.C @ x - scene.tau).max() < 1e-8
"""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

__all__ = [
    "connected_graphs",
    "consistent_connections",
    "inconsistent_connections",
    "rotations",
    "scene_sequences",
    "scenes",
    "scenes_with_cycle_constraints",
]

_values = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False, width=64)
_weights = st.floats(0.5, 2.0, allow_nan=False, allow_infinity=False)


@st.composite
def connected_graphs(draw, min_nodes: int = 3, max_nodes: int = 10, *, min_cycles: int = 0,
                     max_cycles: int | None = None):
    """Draw ``(n, edges)``: a connected simple graph as a node count and an ``(m, 2)`` int64 array.

    Built as a random tree (vertex ``i >= 1`` attached to one of ``0 .. i-1``) plus ``k`` extra
    edges, then every edge randomly reversed and the rows shuffled. Each extra edge closes one
    independent cycle, so the cycle-space dimension is ``q = m - n + 1 = k`` (the number of rows
    of the default ``C``, def:contextual_topology).

    Args:
        min_nodes: fewest vertices ``n`` (default 3).
        max_nodes: most vertices ``n`` (default 10).
        min_cycles: fewest extra edges ``k`` (default 0: trees allowed); lowered to what the
            complete graph allows.
        max_cycles: most extra edges ``k``; ``None`` (default): up to the complete graph.
    """
    n = draw(st.integers(min_nodes, max_nodes))
    parents = [draw(st.integers(0, i - 1)) for i in range(1, n)]
    edges = [(p, i) for i, p in zip(range(1, n), parents)]
    present = {frozenset(e) for e in edges}
    missing = [(i, j) for i in range(n) for j in range(i + 1, n) if frozenset((i, j)) not in present]
    hi = len(missing) if max_cycles is None else min(max_cycles, len(missing))
    lo = min(min_cycles, hi)
    k = draw(st.integers(lo, hi))
    if k:
        extra = draw(st.lists(st.sampled_from(missing), min_size=k, max_size=k, unique=True))
        edges += extra
    flips = draw(st.lists(st.booleans(), min_size=len(edges), max_size=len(edges)))
    edges = [(b, a) if f else (a, b) for (a, b), f in zip(edges, flips)]
    order = draw(st.permutations(range(len(edges))))
    return n, np.array([edges[i] for i in order], dtype=np.int64).reshape(-1, 2)


@st.composite
def rotations(draw, d: int):
    """Draw a ``d x d`` rotation (orthogonal, determinant +1) from the QR of a random matrix.

    Args:
        d: the dimension (the state dimension ``d`` of the connection transforms ``T_ij``).
    """
    M = np.array(draw(st.lists(st.floats(-1, 1, allow_nan=False), min_size=d * d, max_size=d * d))).reshape(d, d)
    M = M + 3.0 * np.eye(d)  # keeps the QR well conditioned
    Q, R = np.linalg.qr(M)
    Q = Q * np.sign(np.diag(R))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


@st.composite
def scenes(draw, min_nodes: int = 3, max_nodes: int = 10, *, min_cycles: int = 1,
           max_cycles: int | None = 6, state_dim: int | None = None, transforms: str | None = None,
           offsets: bool = False, weighted: bool = True):
    """Draw a connected :class:`~onnverify.Scene` with a random edge signal ``x_hat`` and
    fundamental-cycle constraints ``C x = tau`` (eq:contextual_constraint) with random ``tau``.

    Node ids are ``"n0" .. "n{n-1}"`` and the name is ``"hypothesis"``. ``x_hat``, the states
    ``S_i`` and ``tau`` have entries in ``[-3, 3]``; ``C`` is the default fundamental-cycle
    matrix of the scene's BFS forest (``q = m - n + 1`` rows).

    Args:
        min_nodes, max_nodes, min_cycles, max_cycles: graph size, as in :func:`connected_graphs`
            (defaults 3, 10, 1, 6: at least one cycle, so at least one constraint).
        state_dim: ``d``; ``None`` (default) draws it from 1..3. Raised to 2 for
            ``transforms="inconsistent"`` (a non-trivial rotation needs ``d >= 2``).
        transforms: ``None`` (default: no transforms, read as identities), ``"consistent"``
            (``T_ij = R_i R_j^T`` with random rotations ``R_i``: every holonomy is trivial,
            ``dim ker L_conn = d``) or ``"inconsistent"`` (additionally one non-tree edge's
            transform is multiplied by a rotation of angle in ``[0.3, 2.8]`` rad: the holonomy of
            its cycle is non-trivial, ``dim ker L_conn < d``; needs at least one cycle).
        offsets: draw offsets ``r_ij`` with entries in ``[-0.9, 0.9]`` (default False: none).
        weighted: draw edge weights ``w_ij`` in ``[0.5, 2]`` (default True; else all ones).
    """
    from onnverify.scene import Scene

    n, edges = draw(connected_graphs(min_nodes, max_nodes, min_cycles=min_cycles, max_cycles=max_cycles))
    m = edges.shape[0]
    d = state_dim if state_dim is not None else draw(st.integers(1, 3))
    if transforms == "inconsistent" and d < 2:
        d = 2
    x_hat = np.array(draw(st.lists(_values, min_size=m, max_size=m)))
    states = np.array(draw(st.lists(_values, min_size=n * d, max_size=n * d))).reshape(n, d)
    w = np.array(draw(st.lists(_weights, min_size=m, max_size=m))) if weighted else None
    T = None
    if transforms is not None:
        R = [draw(rotations(d)) for _ in range(n)]
        T = np.array([R[i] @ R[j].T for i, j in edges])
    r = np.array(draw(st.lists(_values, min_size=m * d, max_size=m * d))).reshape(m, d) * 0.3 if offsets else None
    scene = Scene(node_ids=tuple(f"n{i}" for i in range(n)), edges=edges, states=states,
                  edge_weights=w, transforms=T, offsets=r, x_hat=x_hat, name="hypothesis")
    if transforms == "inconsistent" and scene.n_constraints:
        e = int(scene.forest.nontree_edges[draw(st.integers(0, scene.n_constraints - 1))])
        angle = draw(st.floats(0.3, 2.8))
        twist = np.eye(d)
        twist[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
        T2 = T.copy()
        T2[e] = twist @ T2[e]
        scene = scene.replace_transforms(T2, r)
    q = scene.n_constraints
    tau = np.array(draw(st.lists(_values, min_size=q, max_size=q)))
    return scene.replace_tau(tau)


def consistent_connections(min_nodes: int = 3, max_nodes: int = 8, *, state_dim: int = 3, offsets: bool = True):
    """Scenes whose connection transforms have trivial holonomy on every cycle
    (``dim ker L_conn = d``, def:connection_laplacian): :func:`scenes` with
    ``transforms="consistent"``.

    Args:
        min_nodes: fewest nodes (default 3).
        max_nodes: most nodes (default 8).
        state_dim: the state dimension ``d`` of ``S_i`` and ``T_ij`` (default 3).
        offsets: also draw offsets ``r_ij`` (default True), so the connection objective
            (eq:connection_objective) has a non-zero right-hand side.
    """
    return scenes(min_nodes, max_nodes, state_dim=state_dim, transforms="consistent", offsets=offsets)


def inconsistent_connections(min_nodes: int = 3, max_nodes: int = 8, *, state_dim: int = 3, offsets: bool = True):
    """Scenes where at least one fundamental cycle has non-trivial holonomy
    (``dim ker L_conn < d``, def:connection_laplacian): :func:`scenes` with
    ``transforms="inconsistent"`` and at least one cycle.

    Args:
        min_nodes: fewest nodes (default 3).
        max_nodes: most nodes (default 8).
        state_dim: the state dimension ``d`` (default 3; raised to 2 if smaller).
        offsets: also draw offsets ``r_ij`` (default True).
    """
    return scenes(min_nodes, max_nodes, min_cycles=1, state_dim=state_dim, transforms="inconsistent", offsets=offsets)


@st.composite
def scenes_with_cycle_constraints(draw, consistent: bool = True, min_nodes: int = 4, max_nodes: int = 9):
    """Scenes with explicit constraint rows ``C = M C_f``: random integer combinations of the
    fundamental cycles ``C_f`` (def:contextual_topology, eq:contextual_constraint).

    The base scene has 2..5 cycles; ``M`` has ``k`` rows (``1 <= k <= q``) and is diagonally
    dominant in its first ``k`` columns, so ``C`` has full row rank and ``C x = tau`` is
    solvable for the drawn ``tau`` (entries in ``[-3, 3]``).

    Args:
        consistent: True (default) for a full-row-rank, solvable system. False appends a row
            ``c^T C`` (a combination of the others) with right-hand side ``c^T tau + bump``,
            ``|bump|`` in ``[0.5, 3]``: ``C`` is then rank-deficient and ``tau`` is not in
            ``range(C)``, so every program with ``C x = tau`` as a hard constraint is infeasible.
        min_nodes: fewest nodes (default 4).
        max_nodes: most nodes (default 9).
    """
    base = draw(scenes(min_nodes, max_nodes, min_cycles=2, max_cycles=5))
    Cf = base.C.toarray()
    q = Cf.shape[0]
    k = draw(st.integers(1, q))
    M = np.array(draw(st.lists(st.integers(-2, 2), min_size=k * q, max_size=k * q)), dtype=float).reshape(k, q)
    M[np.arange(k), np.arange(k)] += 5.0  # full row rank: diagonally dominant in the first k columns
    C = M @ Cf
    tau = np.array(draw(st.lists(_values, min_size=k, max_size=k)))
    if not consistent:
        coef = np.array(draw(st.lists(st.integers(-2, 2), min_size=k, max_size=k)), dtype=float)
        coef[0] = coef[0] if coef[0] else 1.0
        C = np.vstack([C, coef @ C])
        bump = draw(st.floats(0.5, 3.0)) * draw(st.sampled_from([-1.0, 1.0]))
        tau = np.concatenate([tau, [coef @ tau + bump]])
    return base.replace_constraints(C, tau)


@st.composite
def scene_sequences(draw, min_scenes: int = 2, max_scenes: int = 4, min_nodes: int = 4, max_nodes: int = 8):
    """Draw a :class:`~onnverify.SceneSequence`: scenes on shared node ids whose edge sets change.

    The first graph is :func:`connected_graphs` with 1..5 cycles. From one scene to the next
    (def:piecewise_static), each of these happens or not at random: one missing edge is added;
    one edge is removed when the graph has more than ``n`` edges and stays connected without
    it; one edge's orientation is reversed (carried by the transition map with sign -1). Each
    scene has its own ``x_hat`` (entries in ``[-3, 3]``) and default constraints. Times start
    at 0 s with steps in ``[0.05, 1.0]`` s.

    Args:
        min_scenes: fewest scenes (default 2, so there is at least one transition).
        max_scenes: most scenes (default 4).
        min_nodes: fewest nodes, shared by every scene (default 4).
        max_nodes: most nodes (default 8).
    """
    from onnverify.scene import Scene
    from onnverify.sequence import SceneSequence

    n, edges = draw(connected_graphs(min_nodes, max_nodes, min_cycles=1, max_cycles=5))
    ids = tuple(f"n{i}" for i in range(n))
    k = draw(st.integers(min_scenes, max_scenes))
    out = []
    cur = [tuple(e) for e in edges]
    for _ in range(k):
        m = len(cur)
        x_hat = draw(st.lists(_values, min_size=m, max_size=m))
        out.append(Scene(node_ids=ids, edges=np.array(cur), x_hat=x_hat))
        # next scene: drop a non-bridge-ish edge sometimes, add a missing one sometimes
        present = {frozenset(e) for e in cur}
        missing = [(i, j) for i in range(n) for j in range(i + 1, n) if frozenset((i, j)) not in present]
        nxt = list(cur)
        if missing and draw(st.booleans()):
            nxt.append(draw(st.sampled_from(missing)))
        if len(nxt) > n and draw(st.booleans()):
            import networkx as nx

            drop = draw(st.integers(0, len(nxt) - 1))
            G = nx.Graph([e for i, e in enumerate(nxt) if i != drop])
            G.add_nodes_from(range(n))
            if nx.is_connected(G):
                nxt.pop(drop)
        if draw(st.booleans()) and nxt:
            j = draw(st.integers(0, len(nxt) - 1))
            nxt[j] = (nxt[j][1], nxt[j][0])  # reversed orientation: carried with sign -1
        cur = nxt
    times = np.cumsum([0.0] + draw(st.lists(st.floats(0.05, 1.0), min_size=k - 1, max_size=k - 1)))
    return SceneSequence(scenes=tuple(out), times_s=tuple(float(t) for t in times))
