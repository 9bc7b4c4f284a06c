"""The scene: nodes with semantic states, oriented relation edges, an edge signal and its
cycle constraints (def:graph_cochain, def:contextual_topology, eq:semantic_tensor).

A :class:`Scene` is frozen: its arrays are read-only and every ``replace_*`` method returns a
new scene. Construction validates everything and raises :mod:`onnverify.errors` exceptions
that name the field (``transforms[3]: expected 3x3, got 3x2``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify import cochains
from onnverify._internal import scene_validate as V
from onnverify.errors import SceneError, ShapeError

__all__ = ["Scene"]

DEFAULT_LABEL = "object"
DEFAULT_RELATION = "related"


@dataclass(frozen=True, eq=False)
class Scene:
    """A scene graph with its 1-cochain data.

    Attributes:
        node_ids: unique node names, in node-index order (``n`` of them).
        edges: ``(m, 2)`` int array, ``edges[e] = (source, target)`` node indices; edge ``e`` is
            oriented source -> target (def:graph_cochain). Pass pairs of node ids or indices.
        states: ``(n, d)`` semantic states ``S_i`` (eq:semantic_tensor); default zeros, ``d``
            taken from ``transforms`` or 1.
        node_labels: class label of each node (default ``"object"``).
        node_weights: ``(n,)`` positive weights (default ones).
        relations: relation label of each edge (``"On"``, ``"Near"``; default ``"related"``).
        edge_weights: ``(m,)`` positive weights ``w_ij`` (default ones); ``W = diag(w)``.
        transforms: ``(m, d, d)`` connection transforms ``T_ij`` (eq:connection_objective) or
            ``None`` (read as identities by the connection program).
        offsets: ``(m, d)`` offsets ``r_ij`` of ``T_ij f_j - f_i - r_ij`` or ``None`` (zeros).
        x_hat: ``(m,)`` the observed edge signal (default zeros).
        C: ``(q, m)`` sparse cycle-constraint matrix; default the fundamental cycles of a BFS
            spanning forest (def:contextual_topology, ``constraints_kind == "fundamental"``).
        tau: ``(q,)`` right-hand side of ``C x = tau`` (eq:contextual_constraint), default zeros.
        anchors: ``(A, a)``, ``A`` sparse ``(r, d n)``, gauge anchors ``A f = a``
            (eq:onn_gauge_anchoring); default pins node 0: ``f_0 = S_0``.
        levels: names of hierarchy levels, in priority order (eq:onn_hierarchical).
        state_blocks: named blocks of the state ``((name, start, stop), ...)``, e.g. L, B, F, I.
        name: a non-empty label for reports (default ``"scene"``); an empty name raises
            :class:`onnverify.errors.SceneError`, as the JSON format requires one.
        constraints_kind: ``"fundamental"`` (``C`` built from the spanning forest) or
            ``"explicit"``; inferred when ``None``.
        anchors_kind: ``"default"`` (node 0 pinned) or ``"explicit"``; inferred when ``None``.
        metadata: free-form JSON-serializable data carried through files untouched.
    """

    node_ids: tuple[str, ...]
    edges: Any
    states: Any = None
    node_labels: tuple[str, ...] | None = None
    node_weights: Any = None
    relations: tuple[str, ...] | None = None
    edge_weights: Any = None
    transforms: Any = None
    offsets: Any = None
    x_hat: Any = None
    C: Any = None
    tau: Any = None
    anchors: Any = None
    levels: tuple[str, ...] = ()
    state_blocks: Any = None
    name: str = "scene"
    constraints_kind: str | None = None
    anchors_kind: str | None = None
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        ids = V.check_node_ids(self.node_ids)
        set_(self, "node_ids", ids)
        n = len(ids)
        edges = V.resolve_edges(self.edges, ids)
        set_(self, "edges", V.freeze(edges))
        m = edges.shape[0]
        if self.states is not None:
            V.reject_complex(self.states, "states")
            try:
                st = np.array(self.states, dtype=float)
            except (TypeError, ValueError):
                st = None  # ragged: as_float_array names the first bad entry
            if st is not None and st.ndim == 1 and st.size == n:
                st = st.reshape(n, 1)
            if st is not None and st.ndim == 2:
                d = st.shape[1]
            else:
                try:
                    d = len(self.states[0])
                except TypeError:
                    d = 1
            states = V.as_float_array(self.states if st is None else st, "states", (n, d))
        else:
            if self.transforms is not None:
                V.reject_complex(self.transforms, "transforms")
            if self.offsets is not None:
                V.reject_complex(self.offsets, "offsets")
            if self.transforms is not None and len(self.transforms):
                d = np.asarray(self.transforms[0], dtype=float).shape[-1]
            elif self.offsets is not None and len(self.offsets):
                d = np.asarray(self.offsets[0], dtype=float).size
            else:
                d = 1
            from onnverify._internal.budget import check_memory

            # d comes from one transform or offset: n zero states of that dimension may be far
            # larger than the arrays given (10^6 nodes, one 1000 x 1000 transform: 8 GB)
            check_memory(8.0 * n * d, field="states", what=f"{n} zero states of dimension {d}")
            states = np.zeros((n, d))
        set_(self, "states", V.freeze(states))
        labels = (DEFAULT_LABEL,) * len(ids) if self.node_labels is None else tuple(
            str(x) for x in self.node_labels
        )
        if len(labels) != n:
            raise ShapeError(
                f"node_labels: expected {n} labels, got {len(labels)}", field="node_labels"
            )
        set_(self, "node_labels", labels)
        nw = np.ones(n) if self.node_weights is None else V.as_float_array(
            self.node_weights, "node_weights", (n,)
        )
        V.check_positive(nw, "node_weights")
        set_(self, "node_weights", V.freeze(nw))
        rel = (DEFAULT_RELATION,) * m if self.relations is None else tuple(
            str(x) for x in self.relations
        )
        if len(rel) != m:
            raise ShapeError(f"relations: expected {m} labels, got {len(rel)}", field="relations")
        set_(self, "relations", rel)
        ew = np.ones(m) if self.edge_weights is None else V.as_float_array(
            self.edge_weights, "edge_weights", (m,)
        )
        V.check_positive(ew, "edge_weights")
        set_(self, "edge_weights", V.freeze(ew))
        T = None if self.transforms is None else V.as_float_array(
            self.transforms, "transforms", (m, d, d)
        )
        set_(self, "transforms", V.freeze(T))
        r = None if self.offsets is None else V.as_float_array(self.offsets, "offsets", (m, d))
        set_(self, "offsets", V.freeze(r))
        xh = np.zeros(m) if self.x_hat is None else V.as_float_array(self.x_hat, "x_hat", (m,))
        set_(self, "x_hat", V.freeze(xh))
        self._init_constraints(n, m)
        self._init_anchors(n, d)
        set_(self, "levels", tuple(str(x) for x in self.levels))
        set_(self, "state_blocks", V.check_blocks(self.state_blocks, d))
        name = str(self.name)
        if not name:
            # The JSON format requires a non-empty name; refusing it here keeps every scene
            # round-trippable through to_dict/from_dict instead of failing on reload.
            raise SceneError('name: expected a non-empty string (a label for reports), got ""', field="name")
        set_(self, "name", name)
        set_(self, "metadata", dict(self.metadata))

    def _init_constraints(self, n: int, m: int) -> None:
        set_ = object.__setattr__
        if self.C is None:
            C, _ = cochains.fundamental_cycles(self.edges, n, self.forest)
            kind = "fundamental"
        else:
            C = V.as_sparse(self.C, "C", (_rows(self.C), m))
            kind = self.constraints_kind if self.constraints_kind in ("fundamental", "explicit") else "explicit"
        q = C.shape[0]
        tau = np.zeros(q) if self.tau is None else V.as_float_array(self.tau, "tau", (q,))
        C.data.setflags(write=False)
        set_(self, "C", C)
        set_(self, "tau", V.freeze(tau))
        set_(self, "constraints_kind", kind)

    def _init_anchors(self, n: int, d: int) -> None:
        set_ = object.__setattr__
        if self.anchors is None:
            A = sp.csr_array(
                (np.ones(d), (np.arange(d), np.arange(d))), shape=(d, d * n)
            )
            a = self.states[0].copy()
            kind = "default"
        else:
            try:
                A_raw, a_raw = self.anchors
            except (TypeError, ValueError) as err:
                raise SceneError(
                    "anchors: expected a pair (A, a)", field="anchors"
                ) from err
            A = V.as_sparse(A_raw, "anchors.A", (_rows(A_raw), d * n))
            a = V.as_float_array(a_raw, "anchors.a", (A.shape[0],))
            kind = self.anchors_kind if self.anchors_kind in ("default", "explicit") else "explicit"
        set_(self, "anchors", (A, V.freeze(a)))
        set_(self, "anchors_kind", kind)

    # ---------------------------------------------------------------- sizes and lookups
    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    @property
    def n_edges(self) -> int:
        return int(self.edges.shape[0])

    @property
    def state_dim(self) -> int:
        """``d``, the dimension of each semantic state ``S_i``."""
        return int(self.states.shape[1])

    @property
    def n_constraints(self) -> int:
        """``q``, the number of rows of ``C``."""
        return int(self.C.shape[0])

    def node_index(self, node_id: str) -> int:
        try:
            return self.node_ids.index(str(node_id))
        except ValueError:
            raise SceneError(f"node id {node_id!r} is not in the scene", field="node_ids") from None

    def edge_index(self, source: str, target: str) -> int:
        """Return the index of the edge joining ``source`` and ``target`` (either orientation)."""
        s, t = self.node_index(source), self.node_index(target)
        hit = np.flatnonzero(
            ((self.edges[:, 0] == s) & (self.edges[:, 1] == t))
            | ((self.edges[:, 0] == t) & (self.edges[:, 1] == s))
        )
        if not hit.size:
            raise SceneError(f"no edge joins {source!r} and {target!r}", field="edges")
        return int(hit[0])

    def block(self, name: str) -> slice:
        """Return the slice of state coordinates of the named block (eq:semantic_tensor)."""
        for b, start, stop in self.state_blocks:
            if b == name:
                return slice(start, stop)
        raise SceneError(
            f"state_blocks: no block named {name!r}; blocks: {[b for b, *_ in self.state_blocks]}",
            field="state_blocks",
        )

    # ---------------------------------------------------------------- cochains
    @cached_property
    def forest(self) -> cochains.SpanningForest:
        """The BFS spanning forest whose fundamental cycles give the default ``C``."""
        return cochains.spanning_forest(self.edges, len(self.node_ids))

    @cached_property
    def B1(self) -> sp.csr_array:
        """Oriented incidence ``B1`` (``m x n``, def:graph_cochain)."""
        M = cochains.incidence(self.edges, self.n_nodes)
        M.data.setflags(write=False)
        return M

    @cached_property
    def L1(self) -> sp.csr_array:
        """Edge Laplacian ``L1 = B1 B1^T`` (eq:edge_laplacian), sparse."""
        return cochains.edge_laplacian(self.B1)

    @property
    def L1_operator(self):
        """``L1`` as a :class:`scipy.sparse.linalg.LinearOperator` (never formed)."""
        return cochains.edge_laplacian_operator(self.B1)

    @cached_property
    def component_labels(self) -> np.ndarray:
        return self.forest.labels

    @property
    def n_components(self) -> int:
        return self.forest.n_components

    @property
    def is_connected(self) -> bool:
        return self.n_components == 1

    @property
    def cycle_space_dim(self) -> int:
        """``m - n + c``: the dimension of the harmonic subspace ``ker L1``."""
        return cochains.cycle_space_dim(self.n_edges, self.n_nodes, self.n_components)

    @cached_property
    def norm_L1(self) -> cochains.NormEstimate:
        """``||L1||_2``, computed (dense for small graphs, Lanczos otherwise)."""
        return cochains.norm_L1(self.B1)

    def hodge_split(self, x: np.ndarray | None = None) -> cochains.HodgeSplit:
        """Split ``x`` (default ``x_hat``) into its ``Im(B1)`` and harmonic parts."""
        return cochains.hodge_split(self.x_hat if x is None else x, self.B1, roots=self.forest.roots)

    def require_connected(self, *, program: str) -> None:
        """Raise :class:`ConnectivityError` naming the components if the graph is disconnected."""
        cochains.require_connected(self.component_labels, self.node_ids, program=program)

    @property
    def transforms_or_identity(self) -> np.ndarray:
        """``transforms``, or ``m`` identity matrices when the scene has none."""
        if self.transforms is not None:
            return self.transforms
        return np.broadcast_to(np.eye(self.state_dim), (self.n_edges, self.state_dim, self.state_dim))

    @property
    def offsets_or_zero(self) -> np.ndarray:
        if self.offsets is not None:
            return self.offsets
        return np.zeros((self.n_edges, self.state_dim))

    # ---------------------------------------------------------------- functional updates
    def with_(self, **changes: Any) -> Scene:
        """Return a new scene with ``changes`` applied (any constructor field).

        Changing ``edges`` drops fundamental constraints and default anchors, which are then
        rebuilt for the new graph (pass ``C``/``tau``/``anchors`` to keep your own).
        """
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise TypeError(f"with_() got unknown fields {sorted(unknown)}")
        current = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        if "edges" in changes or "node_ids" in changes:
            if self.constraints_kind == "fundamental" and "C" not in changes:
                current["C"] = None
                current["constraints_kind"] = None
                if "tau" not in changes:
                    current["tau"] = None
            for key in ("relations", "edge_weights", "transforms", "offsets", "x_hat"):
                if key not in changes and "edges" in changes:
                    current[key] = None
        if self.anchors_kind == "default" and "anchors" not in changes and (
            "states" in changes or "node_ids" in changes
        ):
            current["anchors"] = None
            current["anchors_kind"] = None
        if "C" in changes and "constraints_kind" not in changes:
            current["constraints_kind"] = None if changes["C"] is None else "explicit"
        if "anchors" in changes and "anchors_kind" not in changes:
            current["anchors_kind"] = None
        current.update(changes)
        return Scene(**current)

    def replace_signal(self, x_hat: np.ndarray) -> Scene:
        """Return the scene with edge signal ``x_hat``."""
        return self.with_(x_hat=x_hat)

    def replace_constraints(self, C: Any, tau: Any) -> Scene:
        """Return the scene with constraints ``C x = tau`` (``C=None``: fundamental cycles)."""
        return self.with_(C=C, tau=tau)

    def replace_tau(self, tau: Any) -> Scene:
        return self.with_(tau=tau)

    def replace_states(self, states: Any) -> Scene:
        return self.with_(states=states)

    def replace_transforms(self, transforms: Any, offsets: Any = None) -> Scene:
        return self.with_(transforms=transforms, offsets=offsets)

    def replace_anchors(self, A: Any, a: Any) -> Scene:
        return self.with_(anchors=(A, a))

    # ---------------------------------------------------------------- conversions
    @classmethod
    def from_networkx(
        cls,
        G: Any,
        *,
        state: str = "state",
        label: str = "label",
        node_weight: str = "weight",
        relation: str = "relation",
        weight: str = "weight",
        signal: str = "signal",
        transform: str = "transform",
        offset: str = "offset",
        **kwargs: Any,
    ) -> Scene:
        """Build a scene from a networkx graph; attribute names are configurable.

        For a ``DiGraph`` edge orientation is kept; for an undirected graph the orientation is
        networkx's edge order ``(u, v)``. Node ids are ``str(node)``. A transform or offset,
        when present, must be present on every edge. ``kwargs`` go to the constructor
        (``tau``, ``C``, ``anchors``, ``name``, ...).
        """
        nodes = list(G.nodes)
        ids = [str(v) for v in nodes]
        ndata = [G.nodes[v] for v in nodes]
        states = None
        if any(state in a for a in ndata):
            missing = [ids[i] for i, a in enumerate(ndata) if state not in a]
            if missing:
                raise SceneError(
                    f"nodes[{missing[0]!r}].{state}: missing while other nodes have one",
                    field=f"nodes.{state}",
                )
            states = [np.ravel(np.asarray(a[state], dtype=float)) for a in ndata]
        labels = [str(a.get(label, DEFAULT_LABEL)) for a in ndata]
        nweights = [a.get(node_weight, 1.0) for a in ndata]
        elist = list(G.edges(data=True))
        edges = [(str(u), str(v)) for u, v, _ in elist]
        edata = [a for *_, a in elist]

        def all_or_none(key: str):
            have = [key in a for a in edata]
            if any(have) and not all(have):
                k = have.index(False)
                raise SceneError(
                    f"edges[{k}].{key}: missing while other edges have one", field=f"edges[{k}].{key}"
                )
            return [a[key] for a in edata] if edata and all(have) else None

        transforms = all_or_none(transform)
        offsets = all_or_none(offset)
        return cls(
            node_ids=tuple(ids),
            edges=edges,
            states=states,
            node_labels=tuple(labels),
            node_weights=nweights,
            relations=tuple(str(a.get(relation, DEFAULT_RELATION)) for a in edata),
            edge_weights=[a.get(weight, 1.0) for a in edata],
            transforms=transforms,
            offsets=offsets,
            x_hat=[a.get(signal, 0.0) for a in edata],
            **kwargs,
        )

    def to_networkx(self):
        """Return a ``networkx.DiGraph`` with the scene's attributes on nodes and edges."""
        import networkx as nx

        G = nx.DiGraph(name=self.name)
        for i, nid in enumerate(self.node_ids):
            G.add_node(
                nid, state=self.states[i].copy(), label=self.node_labels[i],
                weight=float(self.node_weights[i]),
            )
        for e, (s, t) in enumerate(self.edges):
            attrs: dict[str, Any] = {
                "relation": self.relations[e],
                "weight": float(self.edge_weights[e]),
                "signal": float(self.x_hat[e]),
            }
            if self.transforms is not None:
                attrs["transform"] = self.transforms[e].copy()
            if self.offsets is not None:
                attrs["offset"] = self.offsets[e].copy()
            G.add_edge(self.node_ids[s], self.node_ids[t], **attrs)
        return G

    def to_dict(self) -> dict[str, Any]:
        """Return the JSON-serializable scene document (schema in the README, "JSON scene schema")."""
        from onnverify import scene_io

        return scene_io.scene_to_dict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str | None = None) -> Scene:
        """Build a scene from a scene document, validating it with JSON-path messages."""
        from onnverify import scene_io

        return scene_io.scene_from_dict(data, source=source)

    @classmethod
    def from_file(cls, path: str | Path) -> Scene:
        """Read a JSON scene file (schema in the README, "JSON scene schema")."""
        from onnverify import scene_io

        return scene_io.read_scene(path)

    def to_file(self, path: str | Path) -> Path:
        """Write the scene as a JSON scene file; returns the path."""
        from onnverify import scene_io

        return scene_io.write_scene(self, path)

    def __repr__(self) -> str:
        return (
            f"Scene(name={self.name!r}, n_nodes={self.n_nodes}, n_edges={self.n_edges}, "
            f"state_dim={self.state_dim}, n_constraints={self.n_constraints}, "
            f"transforms={'yes' if self.transforms is not None else 'no'})"
        )


def _rows(value: Any) -> int:
    if sp.issparse(value):
        return int(value.shape[0])
    arr = np.asarray(value, dtype=object)
    if arr.ndim == 0:
        raise ShapeError("expected a matrix", field="C")
    return int(len(value))
