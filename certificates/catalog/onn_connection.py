"""Theorem 2 (thm:gauge_uniqueness, eq:augmented_system, eq:perf_consistency) and the gauge
invariance of the connection energy (thm:gauge_invariance).

The connection program of a scene (onnverify.build_connection) has residual operator ``D``
(``(m d) x (n d)``: block row ``e = (i, j)`` is ``T_ij`` at node ``j`` and ``-I`` at node ``i``),
``L_conn = D' W D``, ``b = D' W r``, anchors ``A f = a``, and the KKT matrix
``K = [[L_conn, A'], [A, 0]]`` of eq:augmented_system. ``ker L_conn = ker D``, so
``dim ker L_conn = n d - rank D``; the layer computes it from the cycle holonomies and this
module re-checks it from the singular values of ``D`` (and exactly, for a refutation).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

import certificates
from certificates.registry import Claim, Evidence, band_for, tolerance_value
from certificates.core import (
    Assumption,
    Decision,
    FreeConstant,
    LiteralAssumption,
    Quantity,
    Rigor,
    SolveRecord,
    Verdict,
    decide,
)
from certificates.errors import ClaimInputError
from certificates.catalog import _onn_common as common

__all__ = [
    "ConnectionInput",
    "canonical_connection_scene",
    "canonical_sensitivity_scene",
    "canonical_unique_scene",
]


@dataclass(frozen=True, eq=False)
class ConnectionInput:
    """Theorem 2's input: a scene with transforms ``T_ij`` (identities when absent) and anchors,
    and optionally a gauge ``g`` (``(n, d, d)``), node variables ``f`` (``(n, d)``) and a
    perturbation ``delta_b`` (``(n d,)``) of the right-hand side ``b``."""

    scene: Any
    gauge: Any = None
    f: Any = None
    delta_b: Any = None

    def __post_init__(self) -> None:
        scene = common.check_scene(self.scene)
        n, d = scene.n_nodes, scene.state_dim
        if self.gauge is not None:
            g = np.array(self.gauge, dtype=float)
            if g.shape != (n, d, d) or not np.all(np.isfinite(g)):
                raise ClaimInputError(f"gauge: expected finite shape ({n}, {d}, {d}), got {g.shape}", field="gauge")
            object.__setattr__(self, "gauge", g)
        if self.f is not None:
            f = np.array(self.f, dtype=float)
            if f.size != n * d or not np.all(np.isfinite(f)):
                raise ClaimInputError(f"f: expected {n * d} finite numbers, got shape {f.shape}", field="f")
            object.__setattr__(self, "f", f.reshape(n, d))
        if self.delta_b is not None:
            object.__setattr__(self, "delta_b", common.as_vector(self.delta_b, "delta_b", n * d))


#: Inputs with more than this many KKT unknowns ``n d + r`` take the sparse route in T2.unique and
#: T2.sensitivity(.corrected) (exact kernel bounds, sparse factorizations and Lanczos instead of
#: dense SVDs and inverses); at or below it the dense route runs unchanged (the audit's inputs).
#: 400, where the layer's connection diagnostics go sparse too: the dense route is numerical above
#: 120 unknowns (the sparse one exact up to 30,000) and took over 120 s (T2.sensitivity) at 1,452.
SPARSE_ABOVE = 400
#: Eigenvalues of ``K`` nearest 0 computed (shift-invert) on the sparse route: they give
#: ``sigma_min(K)`` and enclose ``||K^-1||_F`` (the others are at least the largest of them).
SPARSE_SMALL_EIGS = 20


class _Analysis:
    def __init__(self, inp: ConnectionInput, *, dense: bool = True) -> None:
        """``dense=False`` (the claims with sparse and exact routes at scale) skips the dense size
        limit; the dense matrices below then check it when first used. ``sparse`` is True above
        :data:`SPARSE_ABOVE` unknowns, where ``A`` is kept sparse."""
        self.inp = inp
        scene = inp.scene
        self.n, self.d = scene.n_nodes, scene.state_dim
        self.N = self.n * self.d
        self._size_label = "scene (n d + anchor rows)"
        self._size = self.N + scene.anchors[0].shape[0]
        if dense:
            common.check_size(self._size, self._size_label)
        self.sparse = self._size > SPARSE_ABOVE
        self.connected = bool(scene.is_connected)
        if self.sparse:
            import scipy.sparse as sp

            self.A = sp.csr_array(scene.anchors[0], dtype=float)
        else:
            self.A = common.dense(scene.anchors[0]).reshape(-1, self.N)
        self.a = np.asarray(scene.anchors[1], dtype=float)

    @cached_property
    def program(self) -> Any:
        from onnverify.programs.connection import build_connection

        return build_connection(self.inp.scene, check_anchors=False)

    @cached_property
    def diagnostics(self) -> Any:
        return self.program.diagnostics()

    @cached_property
    def holonomy(self) -> tuple[int | None, np.ndarray]:
        """``(dim ker L_conn, holonomies (q, d, d))`` from the tree transport and the singular values
        of the stacked ``H_c - I`` (the layer's rule, rank tolerance 1e-9; ``compute_uv=False`` so
        the cost is linear in the cycles). Without a transport (a singular tree ``T_ij``) the
        layer's dense null space where it allows, else ``(None, empty)``."""
        from onnverify._internal.program_connection import holonomy_kernel, tree_transport
        from onnverify.errors import OverBudgetError

        scene, d = self.inp.scene, self.d
        if scene.forest.nontree_edges.size * d <= _LAYER_HOLONOMY_MAX:
            diag = self.diagnostics  # the layer's own count where its (full_matrices) SVD is small
            return int(diag.kernel_dim), diag.holonomies
        G = tree_transport(scene)
        if G is None:
            try:
                basis, H, _, _ = holonomy_kernel(scene, rank_tolerance=1e-9)
            except OverBudgetError:
                return None, np.zeros((0, d, d))
            return int(basis.shape[1]), H
        T, edges = _scene_arrays(scene)
        closing = np.asarray(scene.forest.nontree_edges, dtype=int)
        if closing.size == 0:
            return d, np.zeros((0, d, d))
        H = np.linalg.solve(G[edges[closing, 0]], T[closing] @ G[edges[closing, 1]])
        s = np.linalg.svd((H - np.eye(d)).reshape(-1, d), compute_uv=False)
        return d - int(np.sum(s > 1e-9 * max(1.0, s.max(initial=0.0)))), H

    @cached_property
    def D(self) -> np.ndarray:
        common.check_size(self._size, self._size_label)
        return common.dense(self.program.D)

    @cached_property
    def L_conn(self) -> np.ndarray:
        common.check_size(self._size, self._size_label)
        return common.dense(self.program.L_conn)

    @cached_property
    def K(self) -> np.ndarray:
        common.check_size(self._size, self._size_label)
        K = common.dense(self.program.kkt_matrix())
        return np.triu(K) + np.triu(K, 1).T  # exactly symmetric

    @cached_property
    def D_rank(self) -> dict[str, Any]:
        return common.numerical_rank(self.D)

    @cached_property
    def K_rank(self) -> dict[str, Any]:
        return common.numerical_rank(self.K)

    @cached_property
    def A_rank(self) -> dict[str, Any]:
        return common.numerical_rank(self.A)

    @cached_property
    def anchor_rank(self) -> tuple[int | None, str]:
        """rank(A): exact (FLINT) where affordable, else numerical with a clear gap (``None`` without one);
        on the sparse route exact from its structure (:func:`onn_penalty.structural_rank`)."""
        if self.sparse:
            from certificates.catalog.onn_penalty import structural_rank

            info = structural_rank(self.A)
            return info["rank"], f"exact: {info['method']}"
        if common.exact_allowed(max(self.A.shape)):
            from certificates.exact import rank

            return rank(self.A), "exact"
        info = self.A_rank
        return (info["rank"] if info["clear"] else None), "singular values"

    @cached_property
    def kkt_sparse(self) -> Any:
        """The layer's sparse K made exactly symmetric (its upper triangle mirrored)."""
        import scipy.sparse as sp

        K = sp.csc_array(self.program.kkt_matrix(), dtype=float)
        return sp.csc_array(sp.triu(K) + sp.triu(K, 1).T)

    @cached_property
    def kkt_spectrum(self) -> dict[str, Any]:
        """:func:`sparse_kkt_spectrum` of :attr:`kkt_sparse`."""
        return sparse_kkt_spectrum(self.kkt_sparse, self.N)

    @cached_property
    def kkt_nullity(self) -> dict[str, Any]:
        """:func:`exact_kkt_nullity` of the scene (the sparse route's exact count)."""
        return exact_kkt_nullity(self.inp.scene)

    def kernel_quantities(self) -> list[Quantity]:
        """The float readings of ``dim ker L_conn``: the holonomy count, and the singular values of
        the dense ``D`` only up to :data:`SVD_CROSSCHECK_MAX` unknowns (a cross-check, cubic)."""
        k_hol, H = self.holonomy
        defects = np.linalg.norm(H - np.eye(self.d), axis=(1, 2)) if H.size else np.zeros(0)
        out = [Quantity("d", float(self.d), "1", "state dimension"),
               Quantity("kernel_dim_holonomy", None if k_hol is None else float(k_hol), "1",
                        "dim ker L_conn from the cycle holonomies (the layer's rule)")]
        if self.N <= SVD_CROSSCHECK_MAX:
            out.append(Quantity("kernel_dim_svd", float(self.N - self.D_rank["rank"]), "1",
                                "n d - rank(D), singular values"))
        return out + [
            Quantity("max_holonomy_defect", float(np.max(defects)) if defects.size else 0.0, "1",
                     "max over fundamental cycles of ||H_c - I||_F"),
            Quantity("n_cycles", float(H.shape[0]), "1", "fundamental cycles"),
        ]


def _exact_scale_gate(an: _Analysis) -> str:
    """Why the exact kernel route of T2.kernel_dim cannot run on this input ("" when it can)."""
    depth_sum = int(np.sum(an.inp.scene.forest.depth))
    if an.N > EXACT_SCALE_MAX:
        return f"{an.N} unknowns (n d) over the exact budget of {EXACT_SCALE_MAX}"
    if depth_sum > EXACT_DEPTH_SUM_MAX:
        return f"tree-depth sum {depth_sum} over the exact budget of {EXACT_DEPTH_SUM_MAX}"
    if not common.exact_allowed(an.d):
        return f"state dimension {an.d} over the exact budget of {common.EXACT_MAX}"
    return ""


def _analysis(inp: Any, *, dense: bool = True) -> _Analysis:
    if not isinstance(inp, ConnectionInput):
        raise ClaimInputError(f"input: expected a ConnectionInput, got {type(inp).__name__}", field="input")
    return _Analysis(inp, dense=dense)


def canonical_connection_scene(*, angle_deg: float = 90.0) -> Any:
    """Three sensors in a triangle with planar rotations (d = 2): edges a->b and b->c rotate by
    0, edge a->c by ``angle_deg``, so the cycle's holonomy is a rotation by ``angle_deg``
    (trivial only for multiples of 360). Node a is anchored; offsets make Phi > 0."""
    from onnverify.scene import Scene

    t = math.radians(angle_deg)
    rot = [[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]]
    eye = [[1.0, 0.0], [0.0, 1.0]]
    return Scene(
        node_ids=("s1", "s2", "s3"),
        edges=[("s1", "s2"), ("s2", "s3"), ("s1", "s3")],
        states=[[0.0, 0.0], [1.0, 0.5], [0.5, 1.0]],
        transforms=[eye, eye, rot],
        offsets=[[1.0, 0.0], [0.0, 1.0], [0.5, -0.5]],
        name="T2 canonical triangle",
    )


def sp_csr(A: np.ndarray) -> Any:
    import scipy.sparse as sp

    return sp.csr_array(A)


def _rotation(angle_deg: float) -> list[list[float]]:
    # Rounded so that multiples of 90 degrees are exact (a trivial holonomy is then exactly I).
    c, s = round(math.cos(math.radians(angle_deg)), 12), round(math.sin(math.radians(angle_deg)), 12)
    return [[c + 0.0, -s + 0.0], [s + 0.0, c + 0.0]]


def connection_inputs() -> Any:
    """Hypothesis strategy: small connected scenes with d = 2 rotation transforms, random offsets,
    weights 1, 0.05 or 0.01, a random gauge and f. Half the draws have trivial holonomy by construction
    (T_ij = R_i R_j^-1 for node rotations R_i by multiples of 90 degrees, exact in binary64, so
    ker L_conn = {(R_i c)_i} has dimension d); the others draw each edge's rotation. Anchors
    (scaled like the weights, always full row rank r = d): pin node 0; tie f_0 = f_1; or tie
    R_0' f_0 = R_1' f_1, which vanishes on ker L_conn whenever the holonomy is trivial."""
    from hypothesis import strategies as st

    @st.composite
    def build(draw: Any) -> ConnectionInput:
        from onnverify.scene import Scene

        n = draw(st.integers(3, 5))
        ids = [f"v{i}" for i in range(n)]
        edges = [(i, i + 1) for i in range(n - 1)]
        pairs = [(i, j) for i in range(n) for j in range(i + 2, n)]
        edges += draw(st.lists(st.sampled_from(pairs), unique=True, max_size=2)) if pairs else []
        m = len(edges)
        trivial = draw(st.booleans())
        if trivial:
            node_angles = draw(st.lists(st.sampled_from([0.0, 90.0, 180.0, 270.0]), min_size=n, max_size=n))
            T = [_rotation(node_angles[i] - node_angles[j]) for i, j in edges]
        else:
            node_angles = [0.0] * n
            angles = draw(st.lists(st.sampled_from([0.0, 0.0, 30.0, 90.0, 180.0]), min_size=m, max_size=m))
            T = [_rotation(a) for a in angles]
        num = st.floats(-2, 2, allow_nan=False, width=32)
        offsets = draw(st.lists(st.lists(num, min_size=2, max_size=2), min_size=m, max_size=m))
        weight = draw(st.sampled_from([1.0, 0.05, 0.01]))
        kind = draw(st.sampled_from(["tie_frame", "tie", "pin"]))
        A = np.zeros((2, 2 * n))
        if kind == "pin":
            A[:, :2] = weight * np.eye(2)
        elif kind == "tie":
            A[:, :2], A[:, 2:4] = weight * np.eye(2), -weight * np.eye(2)
        else:
            A[:, :2] = weight * np.array(_rotation(node_angles[0])).T
            A[:, 2:4] = -weight * np.array(_rotation(node_angles[1])).T
        scene = Scene(node_ids=ids, edges=[(ids[i], ids[j]) for i, j in edges], transforms=T, offsets=offsets,
                      edge_weights=[weight] * m, anchors=(sp_csr(A), np.zeros(2)))
        g = draw(st.lists(st.lists(st.lists(st.floats(-2, 2, width=32), min_size=2, max_size=2),
                                   min_size=2, max_size=2), min_size=n, max_size=n))
        g = [np.array(gi) + 3 * np.eye(2) for gi in g]  # diagonally dominant: invertible
        f = draw(st.lists(st.lists(num, min_size=2, max_size=2), min_size=n, max_size=n))
        return ConnectionInput(scene, gauge=np.array(g), f=np.array(f))

    return build()


# ---------------------------------------------------------------------------- literal assumptions


LIT_CONNECTED = LiteralAssumption("graph_connected", "Graph G is connected", "thm:gauge_uniqueness")
LIT_FULL_ROW_RANK = LiteralAssumption(
    "anchors_full_row_rank", "gauge anchoring constraints A f = a with A in R^{r x dn} of full row rank r",
    "thm:gauge_uniqueness")
LIT_R_GE_D = LiteralAssumption("anchors_r_ge_d", "rank(A) = r >= d",
                               "thm:gauge_uniqueness (proof: 'with rank(A) = r >= d')")
LIT_WEIGHTS = LiteralAssumption("weights_positive", "edge weights w_ij > 0", "def:connection_laplacian")
LIT_KERNEL_CONNECTED = LiteralAssumption("graph_connected", "for connected graphs",
                                         "thm:gauge_uniqueness (proof: 'For connected graphs, dim ker L_conn = d')")
LIT_GAUGE = LiteralAssumption("gauge_in_GL_d", "g: V -> GL(d, R): every g_i is invertible", "def:gauge_group")


def _checked(lit: LiteralAssumption, holds: bool | None, witness: str, margin: float | None = None) -> Assumption:
    return Assumption(lit.name, lit.statement, holds, witness, margin, source=lit.source)


def _literal_checks(an: _Analysis, lits: tuple[LiteralAssumption, ...]) -> list[Assumption]:
    """Every literal assumption of ``lits`` checked on the input (exact ranks where affordable)."""
    out = []
    for lit in lits:
        if lit.name == "graph_connected":
            out.append(_checked(lit, an.connected, f"{an.inp.scene.n_components} component(s)"))
        elif lit.name == "weights_positive":
            w = np.asarray(an.inp.scene.edge_weights, dtype=float)
            w_min = float(w.min()) if w.size else math.inf
            out.append(_checked(lit, bool(w_min > 0), f"min w_ij = {w_min:.6g}", w_min))
        elif lit.name == "anchors_full_row_rank":
            r = an.A.shape[0]
            rank, how = an.anchor_rank
            out.append(_checked(lit, None if rank is None else rank == r, f"rank(A) = {rank} ({how}), r = {r}",
                                None if rank is None else float(rank - r)))
        elif lit.name == "anchors_r_ge_d":
            r = an.A.shape[0]
            out.append(_checked(lit, r >= an.d, f"r = {r}, d = {an.d}", float(r - an.d)))
        else:  # pragma: no cover - a literal assumption without a check is a bug of this module
            raise AssertionError(f"no check for literal assumption {lit.name!r}")
    return out


def _exact_D(scene: Any) -> np.ndarray:
    """D of the connection program recomputed in rationals from the scene's own T_ij (block row
    e = (i, j): T_ij at node j, -I at node i), independent of the layer's assembly."""
    from fractions import Fraction

    from certificates.exact import to_fractions

    n, d = scene.n_nodes, scene.state_dim
    T = to_fractions(scene.transforms_or_identity)
    edges = np.asarray(scene.edges, dtype=int).reshape(-1, 2)
    D = np.empty((edges.shape[0] * d, n * d), dtype=object)
    D[:] = Fraction(0)
    for e, (i, j) in enumerate(edges):
        D[e * d:(e + 1) * d, j * d:(j + 1) * d] = T[e]
        for k in range(d):
            D[e * d + k, i * d + k] -= 1
    return D


def _exact_K(scene: Any) -> np.ndarray:
    """K = [[L_conn, A'], [A, 0]] in rationals, L_conn = D' W D from :func:`_exact_D`."""
    from fractions import Fraction

    from certificates.exact import to_fractions

    d = scene.state_dim
    D = _exact_D(scene)
    w = np.repeat(to_fractions(scene.edge_weights), d)
    L = common.fmat_mul(D.T, D * w[:, None]) if D.shape[0] else np.full((D.shape[1],) * 2, Fraction(0), dtype=object)
    A = to_fractions(common.dense(scene.anchors[0]).reshape(-1, D.shape[1]))
    r = A.shape[0]
    K = np.empty((D.shape[1] + r,) * 2, dtype=object)
    K[:] = Fraction(0)
    K[: D.shape[1], : D.shape[1]] = L
    K[: D.shape[1], D.shape[1]:] = A.T
    K[D.shape[1]:, : D.shape[1]] = A
    return K


# ------------------------------------------------ T2.kernel_dim at scale: exact bounds that meet

#: The layer's diagnostics give the holonomy count up to this many stacked rows ``q d`` (its SVD
#: of the stack computes the full ``(q d)^2`` factor ``U``); beyond, the same rule is computed here.
_LAYER_HOLONOMY_MAX = 1500
#: The dense SVD cross-check of ``D`` (``kernel_dim_svd``) only up to this many unknowns ``n d``.
SVD_CROSSCHECK_MAX = 600
#: The exact route at scale (rational tree transport + rank of ``D`` over a prime field) up to
#: this many unknowns ``n d``; the rational transports grow by about 53 bits per tree level.
EXACT_SCALE_MAX = 30_000
#: ... and while the sum over nodes of their tree depth stays below this: the rational transport
#: ``G_v`` has about 53 bits per level of depth, so the exact work grows like that sum (a ring of
#: 1,000 nodes with random rotations, sum 250,000, takes about 8 s on one core).
EXACT_DEPTH_SUM_MAX = 300_000
#: ``D`` is reduced mod p as a dense ``nmod_mat`` up to this many entries, else by eliminating
#: its spanning-tree rows (the same rank, by the lemma in :func:`_rank_mod_p`).
MODULAR_DENSE_MAX = 4_000_000
#: The numerical fallback (shift-invert eigsh on the sparse ``L_conn``) up to this many unknowns.
SPARSE_KERNEL_MAX = 2_000_000
#: Odd primes tried, in order, for the upper bound (an unlucky prime only makes the bound loose).
KERNEL_PRIMES = (2_147_483_647, 2_305_843_009_213_693_951, 4_294_967_291)


def _mod_p(x: float, p: int) -> int:
    """The image of the binary64 value ``x = num / 2^s`` under ``Z[1/2] -> F_p`` (p odd)."""
    num, den = float(x).as_integer_ratio()
    return num * pow(den, -1, p) % p


def _scene_arrays(scene: Any) -> tuple[np.ndarray, np.ndarray]:
    T = np.asarray(scene.transforms_or_identity, dtype=float).reshape(-1, scene.state_dim, scene.state_dim)
    return T, np.asarray(scene.edges, dtype=int).reshape(-1, 2)


def _tree_order(scene: Any) -> tuple[int, np.ndarray]:
    """``(root, non-root nodes in BFS order)`` of the scene's (connected) spanning forest."""
    forest = scene.forest
    order = np.argsort(forest.depth, kind="stable")
    root = int(forest.roots[0])
    return root, order[order != root]


def _rank_mod_p(scene: Any, p: int, *, dense_max: int | None = None) -> int | None:
    """``rank(D)`` over ``F_p``, ``D`` read from the scene's ``T_ij`` (block row ``e = (i, j)``:
    ``T_ij`` at node ``j``, ``-I`` at node ``i``), or ``None`` when a tree pivot is singular mod p.

    Small ``D``: a dense ``nmod_mat``. Otherwise, by eliminating the spanning-tree rows (connected
    graph, root ``o``). Lemma (over any field): order the tree rows by the BFS order of their child
    ``v``; restricted to the non-root columns they are block lower triangular with diagonal block
    ``-I`` (edge ``(v, parent)``) or ``T_e`` (edge ``(parent, v)``), so when every such ``T_e`` is
    invertible they have full row rank ``(n - 1) d`` and their kernel is ``{f = G c}``, ``G_v`` the
    transport along the tree (``G_o = I``, ``G_v = T_e G_parent`` or ``T_e^-1 G_parent``). Then
    ``ker D = {G c : (T_e G_j - G_i) c = 0 for every closing edge}``, so
    ``rank D = n d - dim ker D = (n - 1) d + rank C`` with ``C`` the stacked ``T_e G_j - G_i``.
    """
    from flint import nmod_mat

    n, d = scene.n_nodes, scene.state_dim
    T, edges = _scene_arrays(scene)
    m = edges.shape[0]
    if m * d * n * d <= (MODULAR_DENSE_MAX if dense_max is None else dense_max):
        entries = [0] * (m * d * n * d)
        cols = n * d
        for e, (i, j) in enumerate(edges):
            for a in range(d):
                row = (e * d + a) * cols
                for b in range(d):
                    entries[row + j * d + b] = (entries[row + j * d + b] + _mod_p(T[e, a, b], p)) % p
                entries[row + i * d + a] = (entries[row + i * d + a] - 1) % p
        return int(nmod_mat(m * d, n * d, entries, p).rank()) if m else 0
    forest = scene.forest
    root, order = _tree_order(scene)
    eye = nmod_mat(d, d, [int(a == b) for a in range(d) for b in range(d)], p)
    mats = [nmod_mat(d, d, [_mod_p(x, p) for x in Te.ravel()], p) for Te in T]
    G: list[Any] = [None] * n
    G[root] = eye
    for v in order:
        e, parent = int(forest.parent_edge[v]), int(forest.parent[v])
        if edges[e, 0] == v:  # edge (v, parent): T_e f_parent - f_v = 0
            G[v] = mats[e] * G[parent]
        else:  # edge (parent, v): T_e f_v - f_parent = 0
            if int(mats[e].det()) == 0:
                return None
            G[v] = mats[e].inv() * G[parent]
    closing = np.asarray(forest.nontree_edges, dtype=int)
    if closing.size == 0:
        return (n - 1) * d
    entries = []
    for e in closing:
        i, j = edges[e]
        entries += (mats[e] * G[j] - G[i]).entries()
    return (n - 1) * d + int(nmod_mat(closing.size * d, d, [int(x) for x in entries], p).rank())


def _fmpq(x: float) -> Any:
    from flint import fmpq

    num, den = float(x).as_integer_ratio()
    return fmpq(num, den)


def _rational_nullspace(M: Any) -> Any:
    """A basis (columns, ``fmpq_mat``) of the null space of the ``fmpq_mat`` ``M``, from its RREF."""
    from flint import fmpq_mat

    R, rank = M.rref()
    cols = M.ncols()
    pivots, row = [], 0
    for c in range(cols):
        if row < rank and R[row, c] != 0:
            pivots.append(c)
            row += 1
    free = [c for c in range(cols) if c not in pivots]
    N = fmpq_mat(cols, len(free))
    for k, f in enumerate(free):
        N[f, k] = 1
        for r, c in enumerate(pivots):
            N[c, k] = -R[r, f]
    return N


def _exact_kernel_vectors(scene: Any) -> tuple[int, str]:
    """A certified lower bound of ``dim ker D`` over Q (:func:`_exact_kernel_basis`)."""
    k, witness, _, _ = _exact_kernel_basis(scene)
    return k, witness


def _exact_kernel_basis(scene: Any) -> tuple[int, str, list[Any], Any]:
    """A certified lower bound of ``dim ker D`` over Q: ``k`` explicit kernel vectors.

    ``f_root = c`` is carried along the spanning tree in rationals (``f_v = G_v c``, exact; the
    scene's binary64 ``T_ij`` are dyadic rationals), ``c`` restricted to the null space ``V`` of
    every closing condition ``(T_e G_j - G_i) c = 0``; then ``D v = 0`` is verified edge by edge
    (``T_ij F_j - F_i = 0`` for ``F_v = G_v V``, a sparse rational mat-vec independent of how ``V``
    was found) and the vectors are independent because their root blocks ``V`` have rank ``k``.
    Returns ``(k, witness, G, V)``: the kernel vectors are ``f_v = G_v V`` (FLINT ``fmpq_mat``;
    ``G`` is ``None`` and ``k = 0`` when a tree transform is singular: no transport, the trivial bound).
    """
    from flint import fmpq_mat

    n, d = scene.n_nodes, scene.state_dim
    T, edges = _scene_arrays(scene)
    forest = scene.forest
    root, order = _tree_order(scene)
    mats = [fmpq_mat(d, d, [_fmpq(x) for x in Te.ravel()]) for Te in T]
    G: list[Any] = [None] * n
    G[root] = fmpq_mat(d, d, [int(a == b) for a in range(d) for b in range(d)])
    for v in order:
        e, parent = int(forest.parent_edge[v]), int(forest.parent[v])
        if edges[e, 0] == v:
            G[v] = mats[e] * G[parent]
        else:
            if mats[e].det() == 0:
                return 0, f"tree transform of edge {e} is singular: no transport, trivial lower bound 0", None, None
            G[v] = mats[e].inv() * G[parent]
    V = G[root]  # columns: a basis of the candidate f_root
    for e in np.asarray(forest.nontree_edges, dtype=int):
        if V.ncols() == 0:
            break
        i, j = edges[e]
        R = (mats[e] * G[j] - G[i]) * V
        if any(x != 0 for x in R.entries()):
            V = V * _rational_nullspace(R)
    k = V.ncols()
    if k == 0:
        return 0, "no nonzero kernel vector (the closing conditions fix f_root = 0)", G, V
    F = [g * V for g in G]
    for e, (i, j) in enumerate(edges):  # D v = 0, block row by block row
        if any(x != 0 for x in (mats[e] * F[j] - F[i]).entries()):  # pragma: no cover - would be a bug
            raise AssertionError(f"kernel vector fails block row of edge {e}")
    if V.rank() != k:  # pragma: no cover - a null-space basis is independent
        raise AssertionError("kernel vectors are dependent")
    return k, f"{k} kernel vector(s) verified exactly (D v = 0 in rationals)", G, V


def exact_kkt_nullity(scene: Any) -> dict[str, Any]:
    """Certified bounds of ``nullity(K)``, ``K = [[L_conn, A'], [A, 0]]``, without forming ``K``.

    ``K (f, lambda) = 0`` gives ``f' L_conn f = 0`` (``L_conn`` PSD, ``A f = 0``), so ``f in ker
    L_conn = ker D`` (``W > 0``) and ``A' lambda = 0``: ``nullity K = dim(ker D ∩ ker A) + r -
    rank A``. With the ``k`` exact kernel vectors ``F`` of :func:`_exact_kernel_basis` (``f_v =
    G_v V``), ``k - rank(A F)`` is a lower bound of ``dim(ker D ∩ ker A)``, exact when ``k`` meets
    the upper bound of :func:`exact_kernel_dim_bounds`; ``rank A`` and ``rank(A F)`` (``r x k``)
    are exact (FLINT). Only the anchored nodes' blocks of ``F`` are formed.

    Returns:
        ``{"lower", "upper", "exact", "shared_lower", "shared_upper", "rank_A", "r", "kernel",
        "witness"}``: ``lower <= nullity(K) <= upper``.
    """
    import scipy.sparse as sp
    from flint import fmpq_mat

    from certificates.catalog.onn_penalty import structural_rank

    n, d = scene.n_nodes, scene.state_dim
    A = sp.csr_array(scene.anchors[0], dtype=float)
    r = A.shape[0]
    rank_info = structural_rank(A) if r else {"rank": 0, "clear": True, "method": "no anchors"}
    if rank_info["rank"] is None:
        return {"lower": 0, "upper": None, "exact": False, "witness": f"rank(A) undecided: {rank_info['method']}"}
    rank_A = int(rank_info["rank"])
    bounds = exact_kernel_dim_bounds(scene)
    k, witness, (G, V) = bounds["lower"], bounds["witness"], bounds["basis"]
    AF = fmpq_mat(r, k)
    if k and r:
        Ac = sp.csc_array(A)
        for v in np.unique(np.flatnonzero(np.diff(Ac.indptr) > 0) // d):
            block = Ac[:, v * d:(v + 1) * d].toarray()
            rows = np.flatnonzero(np.any(block != 0, axis=1))
            Fv = G[v] * V
            for i in rows:
                row = fmpq_mat(1, d, [_fmpq(x) for x in block[i]]) * Fv
                for j in range(k):
                    AF[int(i), j] += row[0, j]
    rank_AF = int(AF.rank()) if k and r else 0
    shared_lower = k - rank_AF
    shared_upper = shared_lower if bounds["exact"] else bounds["upper"]
    lower, upper = shared_lower + r - rank_A, shared_upper + r - rank_A
    return {"lower": lower, "upper": upper, "exact": lower == upper, "shared_lower": shared_lower,
            "shared_upper": shared_upper, "rank_A": rank_A, "r": r, "kernel": bounds,
            "witness": (f"{witness}; rank(A F) = {rank_AF} over them (exact); rank(A) = {rank_A} "
                        f"({rank_info['method']}); dim ker L_conn in [{bounds['lower']}, {bounds['upper']}]")}


def exact_kernel_dim_bounds(scene: Any, *, primes: tuple[int, ...] = KERNEL_PRIMES,
                            dense_max: int | None = None) -> dict[str, Any]:
    """Certified bounds ``lower <= dim ker D <= upper`` over Q for a connected scene.

    Upper: ``n d - rank_p(D)`` for the primes tried (smallest kept). Over Q, ``rank D = rank D_Z``
    for ``D_Z = diag(2^{s_r}) D`` integer (each row's denominators cleared: binary64 entries are
    dyadic); every nonzero minor of ``D_Z mod p`` is the reduction of a nonzero integer minor, so
    ``rank_p(D_Z) <= rank_Q(D_Z)``, and ``D`` mapped through ``Z[1/2] -> F_p`` is
    ``diag(2^{-s_r}) (D_Z mod p)``, of the same rank (p odd). Hence ``dim_Q ker D = n d - rank_Q D
    <= n d - rank_p D``. Lower: :func:`_exact_kernel_vectors`. Equal bounds are the exact value.

    Args:
        scene: a connected scene (its ``T_ij``, identities when absent).
        primes: the odd primes to try for the upper bound, until it meets the lower one.
        dense_max: reduce ``D`` mod p densely up to this many entries (default
            :data:`MODULAR_DENSE_MAX`), else by the tree elimination of :func:`_rank_mod_p`.

    Returns:
        ``{"lower", "upper", "exact", "primes" (those used), "witness", "basis"}`` (``basis``:
        ``(G, V)`` of :func:`_exact_kernel_basis`, the lower bound's vectors ``f_v = G_v V``).
    """
    N = scene.n_nodes * scene.state_dim
    lower, witness, G, V = _exact_kernel_basis(scene)
    upper, used = N, []
    for p in primes:
        r = _rank_mod_p(scene, p, dense_max=dense_max)
        used.append(p)
        if r is not None:
            upper = min(upper, N - r)
        if upper == lower:
            break
    return {"lower": lower, "upper": upper, "exact": upper == lower, "primes": used, "witness": witness,
            "basis": (G, V)}


def sparse_kernel_dim(L: Any, d: int, *, gap: float = 1e3) -> dict[str, Any]:
    """``dim ker L_conn`` from the ``d + 1`` eigenvalues of the sparse PSD ``L_conn`` nearest a
    small negative shift (ARPACK shift-invert): those below ``tol = 1e-9 ||L||_1`` are counted;
    the decision is *clear* when the largest counted is below ``tol / gap`` and the next above
    ``gap tol`` (a connected graph with invertible ``T_ij`` has ``dim ker <= d``, so ``d + 1``
    eigenvalues always include one that is kept)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    L = sp.csc_array(L)
    N = L.shape[0]
    norm = float(spla.norm(L, 1)) if L.nnz else 0.0
    tol = 1e-9 * max(1.0, norm)
    k = min(d + 1, N - 1)
    try:
        lam = np.sort(spla.eigsh(L, k=k, sigma=-1e-8 * max(1.0, norm), which="LM", return_eigenvectors=False))
    except (RuntimeError, spla.ArpackNoConvergence) as err:
        return {"kernel_dim": None, "clear": False, "tol": tol, "why": f"eigsh failed: {err}"}
    dim = int(np.sum(lam <= tol))
    below = float(lam[dim - 1]) if dim else -math.inf
    above = float(lam[dim]) if dim < lam.size else math.inf
    clear = dim < lam.size and below < tol / gap and above > gap * tol
    return {"kernel_dim": dim, "clear": bool(clear), "tol": tol, "eig_below": below, "eig_above": above,
            "why": "" if clear else f"no clear gap at tol {tol:.3g} (eigenvalues {np.array2string(lam, precision=3)})"}


def sparse_kkt_spectrum(K: Any, N: int, *, n_small: int = SPARSE_SMALL_EIGS) -> dict[str, Any]:
    """What T2.sensitivity needs of the sparse symmetric KKT matrix ``K`` (side ``N + r``), from one
    sparse LU (SuperLU, symmetric mode) and Lanczos (ARPACK):

    * ``sigma_max``, ``sigma_min``: the largest and smallest ``|eigenvalue|`` (``K`` symmetric), each
      with its Ritz residual ``||K u - theta u||`` (an eigenvalue lies within it of ``theta``), so
      ``sigma_max >= |theta_max|`` and ``sigma_min <= |theta_min| + res`` (``kappa2_lower``);
    * ``inv_norm1``: ``||K^-1||_1`` by Higham's block 1-norm estimator (``onenormest``: a lower bound,
      exact in practice);
    * ``inv_fro_lo``, ``inv_fro_hi``: ``||K^-1||_F`` enclosed from the ``n_small`` eigenvalues nearest 0
      (``sum 1/lambda_i^2`` over them, plus at most ``(N + r - n_small) / lambda_k^2`` for the rest);
    * ``gain``, ``direction``: ``||(K^-1)_ff||_2`` (symmetric block) and its top eigenvector.

    Returns ``{"singular": True, ...}`` when the LU meets an exactly zero pivot.
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    K = sp.csc_array(K, dtype=float)
    side = K.shape[0]
    try:
        # SuperLU in symmetric mode, threshold pivoting 0.1 (the layer's settings for KKT matrices)
        F = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.1, options={"SymmetricMode": True})
    except RuntimeError as err:
        return {"singular": True, "why": f"sparse LU of K: {err}"}
    inv = spla.LinearOperator((side, side), matvec=F.solve, rmatvec=F.solve, dtype=float)
    v0 = np.ones(side) / math.sqrt(side)

    def ritz(lam: float, u: np.ndarray) -> float:
        u = u / np.linalg.norm(u)
        return float(np.linalg.norm(K @ u - lam * u))

    lam_big, u_big = spla.eigsh(K, k=1, which="LM", v0=v0, tol=1e-12)
    k_small = max(1, min(n_small, side - 2))
    lam_small, u_small = spla.eigsh(K, k=k_small, sigma=0.0, which="LM", OPinv=inv, v0=v0, tol=1e-12)
    order = np.argsort(np.abs(lam_small))
    lam_small, u_small = lam_small[order], u_small[:, order]
    res_min = ritz(float(lam_small[0]), u_small[:, 0])
    inv_sq = float(np.sum(1.0 / lam_small**2))
    rest = max(side - k_small, 0) / float(lam_small[-1]) ** 2
    ff = spla.LinearOperator((N, N), matvec=lambda v: F.solve(np.concatenate([v, np.zeros(side - N)]))[:N],
                             dtype=float)
    g_val, g_vec = spla.eigsh(ff, k=1, which="LM", v0=v0[:N] * math.sqrt(side / N), tol=1e-12)
    return {
        "singular": False,
        "sigma_max": float(abs(lam_big[0])), "res_max": ritz(float(lam_big[0]), u_big[:, 0]),
        "sigma_min": float(abs(lam_small[0])), "res_min": res_min,
        "kappa2_lower": float(abs(lam_big[0])) / (float(abs(lam_small[0])) + res_min),
        "inv_norm1": float(spla.onenormest(inv)),
        "inv_fro_lo": math.sqrt(inv_sq), "inv_fro_hi": math.sqrt(inv_sq + rest),
        "gain": float(abs(g_val[0])), "direction": np.asarray(g_vec[:, 0], dtype=float),
        "n_small": k_small,
    }


class _T2Base(Claim):
    input_kind = "connection"
    units = "1"
    source = "thm:gauge_uniqueness"
    for_all = True
    search_space = ("connected graphs of 3-5 nodes (a path plus up to 2 chords), d = 2; half with trivial holonomy "
                    "(T_ij = R_i R_j^-1, node rotations by multiples of 90 degrees), half with edge rotations of 0, "
                    "30, 90 or 180 degrees; offsets in [-2, 2]; all weights 1, 0.05 or 0.01; anchors of full row rank "
                    "r = d pinning node 0, tying f_0 = f_1 or tying R_0' f_0 = R_1' f_1 (scaled like the weights); "
                    "a gauge 3I + [-2, 2]^{2x2} per node and f in [-2, 2]^{n x 2}")

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, ConnectionInput):
            raise TypeError(f"expected a ConnectionInput, got {type(input).__name__}")
        as_list = lambda v: None if v is None else np.asarray(v, dtype=float).tolist()  # noqa: E731
        return {"scene": common.encode_scene(input.scene), "gauge": as_list(input.gauge), "f": as_list(input.f),
                "delta_b": as_list(input.delta_b)}

    def decode(self, data: Mapping[str, Any]) -> ConnectionInput:
        return ConnectionInput(common.decode_scene(data["scene"]), gauge=data.get("gauge"), f=data.get("f"),
                               delta_b=data.get("delta_b"))

    def from_user(self, scene: Any = None, design: Any = None) -> ConnectionInput | None:
        if scene is None or getattr(scene, "n_edges", 0) == 0:
            return None
        return ConnectionInput(scene)

    def canonical_input(self) -> ConnectionInput:
        return ConnectionInput(canonical_connection_scene())

    def strategy(self) -> Any:
        return connection_inputs()

    def _unmet(self, an: _Analysis, assumptions: list[Assumption], bound: float | None) -> Evidence:
        """The early return of a disconnected graph (the program cannot be built): the literal
        assumptions are all reported, the verdict is ASSUMPTIONS_UNMET."""
        d = decide(measured=None, bound=bound, sense="==", band=0.5, rigor=Rigor.NUMERICAL, assumptions=assumptions)
        return Evidence(d, bound, None, (), tuple(assumptions))


# ---------------------------------------------------------------------------- T2.kernel_dim


@certificates.register
class KernelDim(_T2Base):
    id = "T2.kernel_dim"
    statement = "For a connected graph, dim ker L_conn = d (each component contributes d gauge degrees of freedom)."
    reading = ("dim ker L_conn = n d - rank(D) == d for the given transforms (ker L_conn = ker D since W > 0), D "
               "recomputed in rationals from the scene's T_ij and its rank taken exactly (FLINT) on small inputs; up "
               "to 30,000 unknowns (and a tree-depth sum of 300,000) from exact bounds that meet (lower: kernel "
               "vectors carried along the spanning tree in rationals and verified D v = 0 exactly; upper: n d - "
               "rank(D) over a prime field, since rank_p <= rank_Q), so the verdict is exact, HOLDS or REFUTED; "
               "beyond, or if the bounds do not meet, numerical (sparse shift-invert eigenvalues of L_conn against the"
               " holonomy count), INCONCLUSIVE above 2,000,000 unknowns. The layer's holonomy count, and the singular "
               "values of the float D up to 600 unknowns, are reported beside it. On a connected graph with invertible"
               " T_ij, ker L_conn = {f_root in the common fixed space of every holonomy H_c}, so the dimension is d "
               "exactly when every holonomy is the identity: any nontrivial holonomy refutes the statement.")
    assumption_statements = ("G is connected", "w_ij > 0")
    literal_assumptions = (LIT_KERNEL_CONNECTED, LIT_WEIGHTS)

    def canonical_input(self) -> ConnectionInput:
        # The cycle's holonomy is a rotation by 90 degrees: ker L_conn = {0}, d = 2.
        return ConnectionInput(canonical_connection_scene())

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = _analysis(input, dense=False)
        assumptions = _literal_checks(an, self.literal_assumptions)
        if not an.connected:
            return self._unmet(an, assumptions, float(an.d))
        quantities = an.kernel_quantities()

        def exact(k_exact: int, how: str) -> Evidence:
            quantities.append(Quantity("kernel_dim_exact", float(k_exact), "1", how))
            decision = decide(measured=float(k_exact), bound=float(an.d), sense="==", band=0.5, rigor=Rigor.EXACT,
                              assumptions=assumptions, recheck=lambda: (k_exact != an.d, Rigor.EXACT))
            return Evidence(decision, float(an.d), float(k_exact), tuple(quantities), tuple(assumptions))

        if common.exact_allowed(an.N):
            from certificates.exact import rank

            return exact(an.N - rank(_exact_D(input.scene)),
                         "n d - rank(D), D in rationals from the scene, exact rank (FLINT)")
        # The exact arithmetic of this route is on d x d transports (and a q d x d rank), hence the gate at d.
        depth_sum = int(np.sum(input.scene.forest.depth))
        if an.N <= EXACT_SCALE_MAX and depth_sum <= EXACT_DEPTH_SUM_MAX and common.exact_allowed(an.d):
            bounds = exact_kernel_dim_bounds(input.scene)
            quantities += [
                Quantity("kernel_dim_lower", float(bounds["lower"]), "1",
                         f"exact lower bound: {bounds['witness']} (tree transport in rationals)"),
                Quantity("kernel_dim_upper", float(bounds["upper"]), "1",
                         "exact upper bound: n d - rank(D) over F_p, p in "
                         + ", ".join(str(p) for p in bounds["primes"]) + " (rank_p <= rank_Q)"),
            ]
            if bounds["exact"]:
                return exact(bounds["lower"], "lower = upper: explicit rational kernel vectors and n d - rank_p(D)")
        k_hol = an.holonomy[0]
        if an.N <= SVD_CROSSCHECK_MAX:
            k_num = an.N - an.D_rank["rank"]
            record = common.rank_record("rank of D (dim ker L_conn = n d - rank D)", an.D_rank)
        elif an.N <= SPARSE_KERNEL_MAX:
            info = sparse_kernel_dim(an.program.L_conn, an.d)
            k_num = info["kernel_dim"]
            record = common.own_record(
                "dim ker L_conn: eigenvalues below 1e-9 ||L_conn||_1 (shift-invert near 0)",
                "scipy.sparse.linalg.eigsh", accurate=info["clear"],
                status=None if info["clear"] else "AMBIGUOUS_RANK",
                residuals={"rank_tol": info["tol"], **({"eig_last_counted": info["eig_below"],
                                                         "eig_first_kept": info["eig_above"]}
                                                        if k_num is not None else {})})
            quantities.append(Quantity("kernel_dim_sparse", None if k_num is None else float(k_num), "1",
                                       "eigenvalues of the sparse L_conn below 1e-9 ||L_conn||_1 (eigsh)"))
        else:
            record = common.own_record(
                f"dim ker L_conn: {an.N} unknowns (n d) over the budget of {SPARSE_KERNEL_MAX} for the sparse "
                f"eigenvalue route and {EXACT_SCALE_MAX} for the exact bounds", "not run", accurate=False,
                status="OVER_BUDGET", residuals={"unknowns": float(an.N), "budget": float(SPARSE_KERNEL_MAX)})
            decision = decide(measured=None, bound=float(an.d), sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                              assumptions=assumptions, solutions=[record])
            return Evidence(decision, float(an.d), None, tuple(quantities), tuple(assumptions), (record,))
        agree = k_num is not None and k_hol in (None, k_num)  # no holonomy count: the numerical one alone
        check = common.own_record("holonomy kernel vs the kernel of D", "onnverify connection diagnostics",
                                  accurate=agree, residuals={name: float(v) for name, v in (("holonomy", k_hol),
                                                                                      ("numerical", k_num))
                                                             if v is not None})
        measured = float(k_hol) if k_hol is not None else (None if k_num is None else float(k_num))
        decision = decide(measured=measured, bound=float(an.d), sense="==", band=0.5,
                          rigor=Rigor.NUMERICAL, assumptions=assumptions, solutions=[record, check])
        return Evidence(decision, float(an.d), measured, tuple(quantities), tuple(assumptions), (record, check))


# ---------------------------------------------------------------------------- T2.unique


def canonical_unique_scene() -> Any:
    """The T2 triangle with trivial holonomy (every T_ij = I, d = 2) and the anchor f_s1 - f_s2 = 0:
    A = [I, -I, 0] has full row rank r = 2 = d, yet it vanishes on ker L_conn = {f_1 = f_2 = f_3}, so
    the KKT matrix of eq:augmented_system is singular (nullity 2)."""
    import scipy.sparse as sp

    from onnverify.scene import Scene

    eye = [[1.0, 0.0], [0.0, 1.0]]
    A = np.zeros((2, 6))
    A[:, 0:2], A[:, 2:4] = np.eye(2), -np.eye(2)
    return Scene(node_ids=("s1", "s2", "s3"), edges=[("s1", "s2"), ("s2", "s3"), ("s1", "s3")],
                 states=[[0.0, 0.0], [1.0, 0.5], [0.5, 1.0]], transforms=[eye, eye, eye],
                 offsets=[[1.0, 0.0], [0.0, 1.0], [0.5, -0.5]], anchors=(sp.csr_array(A), np.zeros(2)),
                 name="T2.unique canonical: trivial holonomy, anchor f_s1 = f_s2")


@certificates.register
class Unique(_T2Base):
    id = "T2.unique"
    source = "thm:gauge_uniqueness, eq:augmented_system"
    statement = ("If G is connected and A (r x dn) has full row rank r (the proof adds r >= d), the KKT matrix "
                 "[[L_conn, A'], [A, 0]] of eq:augmented_system is invertible (unique f* for every b).")
    reading = ("Under the stated assumptions, nullity(K) == 0 for K = [[L_conn, A'], [A, 0]]; K is recomputed in "
               "rationals from the scene (T_ij, w_ij, A) and its rank taken exactly (FLINT) wherever the size "
               "allows, so HOLDS and REFUTED are exact; above that size the numerical rank (singular values with a "
               "clear gap) decides, and above 400 unknowns (n d + r) exact bounds without K: nullity(K) = dim(ker D "
               "∩ ker A) + r - rank(A), from the rational kernel vectors F of T2.kernel_dim (k - rank(A F), exact "
               "when k meets n d - rank_p(D)) and the exact rank of A. With A of full row rank, nullity(K) = dim(ker L_conn ∩ ker A), reported from "
               "the exact rank of [D; A]. Full row rank with r >= d does not imply ker L_conn ∩ ker A = {0}: an "
               "anchor f_1 - f_2 = 0 on a graph with trivial holonomy (ker L_conn = the constants) leaves the whole "
               "gauge free.")
    assumption_statements = ("G is connected", "A has full row rank r", "r >= d (proof)", "w_ij > 0")
    literal_assumptions = (LIT_CONNECTED, LIT_FULL_ROW_RANK, LIT_R_GE_D, LIT_WEIGHTS)

    def canonical_input(self) -> ConnectionInput:
        return ConnectionInput(canonical_unique_scene())

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = _analysis(input, dense=False)
        assumptions = _literal_checks(an, self.literal_assumptions)
        if not an.connected:
            return self._unmet(an, assumptions, 0.0)
        if an.sparse:
            return self._evaluate_sparse(an, assumptions)
        diag = an.diagnostics
        info = an.K_rank
        nullity_float = float(an.K.shape[0] - info["rank"])
        s = info["sigma"]
        quantities = an.kernel_quantities() + [
            Quantity("kkt_nullity_svd", nullity_float, "1", "dim ker K from the singular values of the float K"),
            Quantity("kkt_sigma_min", float(s[-1]) if s.size else None, "1", "smallest singular value of K"),
            Quantity("kkt_condition", float(s[0] / s[-1]) if s.size and s[-1] > 0 else math.inf, "1",
                     "sigma_max(K)/sigma_min(K)"),
            Quantity("gauge_fixed_layer", 1.0 if diag.gauge_fixed else 0.0, "1",
                     "1 iff ker L_conn ∩ ker A = {0} (layer diagnostics)"),
            Quantity("lambda_min_Lconn_plus_AtA", float(diag.lambda_min), "1", "lambda_min(L_conn + A'A)"),
            Quantity("anchor_rank", float(an.A_rank["rank"]), "1", "rank(A), singular values"),
        ]
        if common.exact_allowed(an.K.shape[0]):
            from certificates.exact import rank

            K = _exact_K(input.scene)
            nullity = K.shape[0] - rank(K)
            D = _exact_D(input.scene)
            stacked = np.vstack([D, K[an.N:, : an.N]]) if an.A.shape[0] else D
            shared = an.N - rank(stacked)
            quantities += [
                Quantity("kkt_nullity", float(nullity), "1", "dim ker K, K in rationals from the scene, exact rank"),
                Quantity("dim_ker_Lconn_cap_ker_A", float(shared), "1", "n d - rank([D; A]), exact"),
            ]
            decision = decide(measured=float(nullity), bound=0.0, sense="==", band=0.5, rigor=Rigor.EXACT,
                              assumptions=assumptions, recheck=lambda: (nullity != 0, Rigor.EXACT))
            return Evidence(decision, 0.0, float(nullity), tuple(quantities), tuple(assumptions))
        record = common.rank_record("rank of the KKT matrix", info)
        decision = decide(measured=nullity_float, bound=0.0, sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=[record])
        return Evidence(decision, 0.0, nullity_float, tuple(quantities), tuple(assumptions), (record,))

    def _evaluate_sparse(self, an: _Analysis, assumptions: list[Assumption]) -> Evidence:
        """Above :data:`SPARSE_ABOVE` unknowns: nullity(K) from :func:`exact_kkt_nullity` (exact
        bounds, K never formed densely); the smallest |eigenvalue| of the sparse K is reported."""
        diag = an.diagnostics
        quantities = an.kernel_quantities() + [
            Quantity("gauge_fixed_layer", 1.0 if diag.gauge_fixed else 0.0, "1",
                     "1 iff ker L_conn ∩ ker A = {0} (layer diagnostics)"),
            Quantity("lambda_min_Lconn_plus_AtA", float(diag.lambda_min), "1", "lambda_min(L_conn + A'A)"),
        ]
        gate = _exact_scale_gate(an)
        if gate:
            record = common.own_record(f"nullity of the KKT matrix: {gate}", "not run", accurate=False,
                                       status="OVER_BUDGET", residuals={"unknowns": float(an.N)})
            decision = decide(measured=None, bound=0.0, sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                              assumptions=assumptions, solutions=[record])
            return Evidence(decision, 0.0, None, tuple(quantities), tuple(assumptions), (record,))
        nb = an.kkt_nullity
        if nb.get("upper") is not None:
            quantities += [
                Quantity("anchor_rank", float(nb["rank_A"]), "1", "rank(A), exact (structural / rational)"),
                Quantity("kkt_nullity_lower", float(nb["lower"]), "1", f"exact lower bound: {nb['witness']}"),
                Quantity("kkt_nullity_upper", float(nb["upper"]), "1",
                         "exact upper bound: dim ker L_conn upper bound (n d - rank_p D) + r - rank(A)"),
            ]
        if nb["exact"]:
            quantities += [
                Quantity("kkt_nullity", float(nb["lower"]), "1",
                         "dim ker K = dim(ker D ∩ ker A) + r - rank(A), exact (kernel vectors in rationals)"),
                Quantity("dim_ker_Lconn_cap_ker_A", float(nb["shared_lower"]), "1",
                         "k - rank(A F), F the exact kernel vectors of D, exact"),
            ]
            nullity = float(nb["lower"])
            decision = decide(measured=nullity, bound=0.0, sense="==", band=0.5, rigor=Rigor.EXACT,
                              assumptions=assumptions, recheck=lambda: (nullity != 0, Rigor.EXACT))
            return Evidence(decision, 0.0, nullity, tuple(quantities), tuple(assumptions))
        if nb["lower"] > 0:  # a certified nonzero kernel vector of K refutes invertibility exactly
            lower = float(nb["lower"])
            decision = decide(measured=lower, bound=0.0, sense="==", band=0.5, rigor=Rigor.EXACT,
                              assumptions=assumptions, recheck=lambda: (True, Rigor.EXACT))
            return Evidence(decision, 0.0, lower, tuple(quantities), tuple(assumptions))
        decision = decide(measured=None, bound=0.0, sense="==", band=0.5, rigor=Rigor.EXACT, assumptions=assumptions)
        if decision.verdict is Verdict.INCONCLUSIVE:
            decision = dataclasses.replace(decision, reason=(
                f"nullity(K) not certified: exact bounds [{nb['lower']}, {nb.get('upper')}] do not meet ({nb['witness']})"))
        return Evidence(decision, 0.0, None, tuple(quantities), tuple(assumptions))


# ---------------------------------------------------------------------------- T2.sensitivity


#: The condition numbers "kappa(A) ... of the augmented system" (eq:perf_consistency) can mean.
KAPPA_READINGS = ("kappa_2(K)", "kappa_1(K)", "kappa_inf(K)", "kappa_F(K)", "kappa_2(A_anchor)")


def _kappa_readings(K: np.ndarray, A: np.ndarray) -> dict[str, float]:
    """Each reading of kappa in floating point (K the augmented matrix, A the anchor matrix)."""
    Kinv = np.linalg.inv(K)
    sA = np.linalg.svd(A, compute_uv=False) if A.size else np.array([1.0])
    sK = np.linalg.svd(K, compute_uv=False)
    return {
        "kappa_2(K)": float(sK[0] / sK[-1]),
        "kappa_1(K)": float(np.linalg.norm(K, 1) * np.linalg.norm(Kinv, 1)),
        "kappa_inf(K)": float(np.linalg.norm(K, np.inf) * np.linalg.norm(Kinv, np.inf)),
        "kappa_F(K)": float(np.linalg.norm(K, "fro") * np.linalg.norm(Kinv, "fro")),
        "kappa_2(A_anchor)": float(sA[0] / sA[-1]) if sA[-1] > 0 else math.inf,
    }


def _exact_kappa_sq_upper(K: np.ndarray, A: np.ndarray) -> dict[str, Any]:
    """Rational upper bounds of kappa^2 for every reading, from the exact K and A: exact for the
    1, inf and Frobenius readings (exact inverse), certified eigenvalue bounds for the 2-norm ones."""
    from fractions import Fraction

    from certificates.errors import ExactArithmeticError
    from certificates.exact import inverse

    Kinv = inverse(K)

    def norm1(M: np.ndarray) -> Fraction:
        return max(sum((abs(v) for v in M[:, j]), Fraction(0)) for j in range(M.shape[1]))

    def fro_sq(M: np.ndarray) -> Fraction:
        return sum((v * v for v in M.ravel()), Fraction(0))

    def cond2_sq(S: np.ndarray) -> Fraction:
        (lo_min, _), (_, hi_max) = common.exact_extreme_eigs(S)
        if lo_min <= 0:
            raise ExactArithmeticError("smallest singular value not certified > 0", field="K")
        return hi_max / lo_min

    return {
        "kappa_2(K)": cond2_sq(common.fmat_mul(K.T, K)),
        "kappa_1(K)": (norm1(K) * norm1(Kinv)) ** 2,
        "kappa_inf(K)": (norm1(K.T) * norm1(Kinv.T)) ** 2,
        "kappa_F(K)": fro_sq(K) * fro_sq(Kinv),
        "kappa_2(A_anchor)": cond2_sq(common.fmat_mul(A, A.T)),
    }


def canonical_sensitivity_scene(scale: float = 0.02) -> Any:
    """The T2 triangle (holonomy a rotation by 90 degrees, so K is invertible) with every weight and
    the anchor of node s1 scaled by ``scale``: K(s) = s K(1), so every condition number is that of
    s = 1 while the worst gain ||(K^-1)_ff|| is 1/s times larger."""
    import scipy.sparse as sp

    base = canonical_connection_scene()
    A = np.zeros((2, 6))
    A[:, 0:2] = scale * np.eye(2)
    return base.with_(edge_weights=[scale] * base.n_edges, anchors=(sp.csr_array(A), np.zeros(2)),
                      name=f"T2 triangle, weights and anchor scaled by {scale:g}")


@certificates.register
class Sensitivity(_T2Base):
    id = "T2.sensitivity"
    source = "eq:perf_consistency, eq:augmented_system, thm:system_performance"
    statement = "||f - f*|| <= kappa(A) ||b - b*||, where kappa(A) is the condition number of the augmented system."
    reading = ("With the anchors a fixed and f(b) the CCL solution for right-hand side b, the ratio ||f(b* + db) - "
               "f(b*)||_2 / ||db||_2 (at most ||(K^-1)_ff||_2, the top-left block of K^-1) from two solves through "
               "solvers with the chosen backend, b* the scene's b = D'Wr and db along the worst direction (top "
               "singular vector of (K^-1)_ff, size 1e-3 max(1, ||b*||)) unless the input gives one. The paper does "
               "not say which condition number kappa(A) is (the symbol names the anchor matrix A, the text 'the "
               "augmented system', no norm): kappa is quantified over its readings kappa_2, kappa_1, kappa_inf, "
               "kappa_F of K and kappa_2 of the anchor matrix; REFUTED only when the ratio exceeds every reading "
               "(recomputed exactly from the scene: the ratio by an exact solve, each kappa^2 exactly or by a "
               "certified upper bound), HOLDS only when it is below every reading, else INCONCLUSIVE naming them. "
               "Every reading is scale invariant while the ratio is not: scaling weights and anchors by s leaves "
               "kappa unchanged and multiplies the ratio by 1/s, so the bound fails for every reading once s is "
               "small. The statement is dimensionally inconsistent unless the weights are unitless: b = D'W r "
               "carries the unit of w times that of f, so ||df||/||db|| has the inverse unit of w while kappa is a "
               "pure number (the scale dependence is that inconsistency). Of 'the assumptions of Theorems 1-7' "
               "(thm:system_performance), Theorem 2's are the ones on "
               "L_conn, A and b; the others constrain objects (energy, loop, sequences) that do not enter item 2. "
               "Above 400 unknowns (n d + r): K invertible from T2.unique's exact nullity bounds; sigma_max, sigma_min "
               "and ||(K^-1)_ff|| by Lanczos on one sparse LU of K, ||K^-1||_1 by Higham's estimator, kappa_F enclosed "
               "from the 20 eigenvalues nearest 0 (a ratio inside the enclosure is INCONCLUSIVE, naming it).")
    assumption_statements = ("G is connected", "A has full row rank r", "r >= d (proof)", "w_ij > 0",
                             "K invertible (else kappa is infinite and the bound empty)")
    literal_assumptions = (LIT_CONNECTED, LIT_FULL_ROW_RANK, LIT_R_GE_D, LIT_WEIGHTS)

    def canonical_input(self) -> ConnectionInput:
        return ConnectionInput(canonical_sensitivity_scene())

    def _invertible(self, an: _Analysis) -> Assumption:
        info = an.K_rank
        invertible = info["clear"] and info["rank"] == an.K.shape[0]
        # A singular K meets Theorem 2's assumptions (T2.unique fails there): f* is not unique and kappa is
        # infinite, so the bound is undefined on this input, neither met nor refuted: INCONCLUSIVE, not UNMET.
        return Assumption("kkt_invertible", "K = [[L_conn, A'], [A, 0]] is invertible (f* unique, kappa finite)",
                          True if invertible else None,
                          f"rank(K) = {info['rank']} of {an.K.shape[0]}" + (
                              "" if invertible else "; K singular or of unclear rank: f* is not unique (T2.unique "
                              "fails on this input) and kappa = inf, so the bound is undefined here"))

    def _invertible_sparse(self, an: _Analysis) -> tuple[Assumption, SolveRecord]:
        """``kkt_invertible`` from the exact nullity bounds (:func:`exact_kkt_nullity`)."""
        gate = _exact_scale_gate(an)
        nb = {"lower": 0, "upper": None, "exact": False, "witness": gate} if gate else an.kkt_nullity
        invertible = bool(nb["exact"] and nb["lower"] == 0)
        record = common.own_record("nullity of the KKT matrix (exact bounds)",
                                   "exact kernel vectors of D + rank mod p (certificates)", accurate=not gate,
                                   status="OVER_BUDGET" if gate else None,
                                   residuals={"nullity_lower": float(nb["lower"]),
                                              **({"nullity_upper": float(nb["upper"])} if nb["upper"] is not None
                                                 else {})})
        side = an._size
        return Assumption("kkt_invertible", "K = [[L_conn, A'], [A, 0]] is invertible (f* unique, kappa finite)",
                          True if invertible else None,
                          f"nullity(K) in [{nb['lower']}, {nb['upper']}] of side {side} (exact: {nb['witness']})" + (
                              "" if invertible else "; K singular or of undecided nullity: f* is not unique (T2.unique "
                              "fails on this input) or not certified, and kappa = inf, so the bound is undefined here"
                          )), record

    @staticmethod
    def _sparse_readings(an: _Analysis, spec: Mapping[str, Any]) -> tuple[dict[str, float], dict[str, float]]:
        """Each reading of kappa on the sparse route as ``(lower, upper)`` dicts: ``||K||_1``,
        ``||K||_F`` exactly from the entries, the inverse's norms from :func:`sparse_kkt_spectrum`
        (``kappa_F`` enclosed, the others estimates with lower = upper), ``kappa_2(A)`` from the
        singular values of the anchor rows on their nonzero columns."""
        import scipy.sparse as sp

        K = an.kkt_sparse
        A = sp.csc_array(an.A)
        cols = np.flatnonzero(np.diff(A.indptr) > 0)
        sA = np.linalg.svd(A[:, cols].toarray(), compute_uv=False) if A.shape[0] and cols.size else np.array([1.0])
        norm1 = float(abs(K).sum(axis=0).max())
        fro = float(sp.linalg.norm(K, "fro"))
        kappa2 = spec["sigma_max"] / spec["sigma_min"]
        k1 = norm1 * spec["inv_norm1"]
        kA = float(sA[0] / sA[-1]) if sA[-1] > 0 else math.inf
        lower = {"kappa_2(K)": kappa2, "kappa_1(K)": k1, "kappa_inf(K)": k1, "kappa_F(K)": fro * spec["inv_fro_lo"],
                 "kappa_2(A_anchor)": kA}
        upper = dict(lower, **{"kappa_F(K)": fro * spec["inv_fro_hi"]})
        return lower, upper

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import solvers

        an = _analysis(input, dense=False)
        assumptions = _literal_checks(an, self.literal_assumptions)
        if not an.connected:
            return self._unmet(an, assumptions, None)
        if an.sparse:
            inv_assumption, record_rank = self._invertible_sparse(an)
            assumptions.append(inv_assumption)
        else:
            assumptions.append(self._invertible(an))
            info = an.K_rank
            record_rank = common.rank_record("rank of the KKT matrix", info)
        if assumptions[-1].holds is not True or any(a.holds is False for a in assumptions):
            decision = decide(measured=None, bound=None, sense="<=", band=0.0, rigor=Rigor.NUMERICAL,
                              assumptions=assumptions, solutions=[record_rank])
            if decision.verdict is Verdict.INCONCLUSIVE and assumptions[-1].holds is None:
                decision = dataclasses.replace(decision, reason=f"{decision.reason}: {assumptions[-1].witness}")
            return Evidence(decision, None, None, (), tuple(assumptions), (record_rank,))
        if an.sparse:
            spec = an.kkt_spectrum
            if spec["singular"]:  # pragma: no cover - K was proved invertible exactly
                record = common.own_record("sparse LU of K", "scipy SuperLU", accurate=False, residuals={})
                decision = decide(measured=None, bound=None, sense="<=", band=0.0, rigor=Rigor.NUMERICAL,
                                  assumptions=assumptions, solutions=[record_rank, record])
                return Evidence(decision, None, None, (), tuple(assumptions), (record_rank, record))
            readings, readings_upper = self._sparse_readings(an, spec)
            sigma_max, sigma_min = spec["sigma_max"], spec["sigma_min"]
            gain, direction = spec["gain"], spec["direction"]
            k_max, k_min = max(readings_upper.values()), min(readings.values())
        else:
            readings = _kappa_readings(an.K, an.A)
            readings_upper = readings
            k_max, k_min = max(readings.values()), min(readings.values())
            sigma_max, sigma_min = float(info["sigma"][0]), float(info["sigma"][-1])
            Kinv = np.linalg.inv(an.K)
            U, sv, Vt = np.linalg.svd(Kinv[: an.N, : an.N])
            gain, direction = float(sv[0]), Vt[0]
        kappa2 = readings["kappa_2(K)"]
        b0 = np.asarray(an.program.b, dtype=float)
        db = (np.asarray(input.delta_b, dtype=float) if input.delta_b is not None
              else 1e-3 * max(1.0, float(np.linalg.norm(b0))) * direction)
        qp0 = an.program.qp
        stol = common.solver_tolerance(tolerance)
        sol0 = solvers.solve(qp0, backend=backend, tolerance=stol)
        sol1 = solvers.solve(qp0.with_vectors(q=-(b0 + db)), backend=backend, tolerance=stol)
        records = [record_rank, SolveRecord.from_solution("CCL at b*", sol0, tolerance=stol),
                   SolveRecord.from_solution("CCL at b* + db", sol1, tolerance=stol)]
        measured = None
        if sol0.x is not None and sol1.x is not None and np.linalg.norm(db) > 0:
            measured = float(np.linalg.norm(np.asarray(sol1.x) - np.asarray(sol0.x)) / np.linalg.norm(db))
        f0 = None if sol0.x is None else np.asarray(sol0.x)
        quantities = [Quantity(name, value, "1", f"reading of kappa: {name}") for name, value in readings.items()]
        if an.sparse:
            quantities = [Quantity(name, value, "1", f"reading of kappa: {name} (sparse: " + (
                f"lower end of the enclosure from the {spec['n_small']} eigenvalues of K nearest 0" if name == "kappa_F(K)"
                else "||K^-1||_1 by Higham's estimator" if name in ("kappa_1(K)", "kappa_inf(K)")
                else "Lanczos extreme |eigenvalues| of K" if name == "kappa_2(K)" else "SVD of the anchor rows") + ")")
                for name, value in readings.items()]
            quantities += [
                Quantity("kappa_F(K)_upper", readings_upper["kappa_F(K)"], "1", "upper end of the kappa_F enclosure"),
                Quantity("kappa_2(K)_lower", spec["kappa2_lower"], "1",
                         "sigma_max / (sigma_min + its Ritz residual): a lower bound of kappa_2(K)"),
            ]
        quantities += [
            Quantity("kappa_max", k_max, "1", "the largest reading (the weakest bound)"),
            Quantity("kappa_min", k_min, "1", "the smallest reading (the strongest bound)"),
            Quantity("sigma_max_K", sigma_max, "1", ""),
            Quantity("sigma_min_K", sigma_min, "1", ""),
            Quantity("worst_gain", gain, "1", "||(K^-1)_ff||_2 = sup ||df||/||db||"),
            Quantity("measured_gain", measured, "1", "||f(b*+db) - f(b*)|| / ||db|| from the two solves"),
            Quantity("norm_db", float(np.linalg.norm(db)), "1", "||db||"),
        ]
        z0 = None if sol0.x is None or sol0.y is None else np.concatenate([np.asarray(sol0.x), np.asarray(sol0.y)])
        z1 = None if sol1.x is None or sol1.y is None else np.concatenate([np.asarray(sol1.x), np.asarray(sol1.y)])
        rel_lhs = None if z0 is None or z1 is None or not np.linalg.norm(z0) else float(
            np.linalg.norm(z1 - z0) / np.linalg.norm(z0))
        rel_rhs = kappa2 * float(np.linalg.norm(db)) / max(float(np.linalg.norm(np.concatenate([b0, an.a]))), 1e-300)
        quantities += [
            Quantity("relative_change", rel_lhs, "1", "||dz|| / ||z*||, z = (f, lambda) (the scale-free form)"),
            Quantity("relative_bound", rel_rhs, "1", "kappa_2(K) ||db|| / ||(b*, a)||"),
        ]
        # Each solve's f is accurate to about tol * kappa * max(1, ||f*||); the measured gain divides the
        # difference of two such solves by ||db||.
        norm_db = max(float(np.linalg.norm(db)), 1e-300)
        solve_error = 2 * tolerance_value(tolerance) * kappa2 * max(1.0, 0.0 if f0 is None else float(np.linalg.norm(f0)))
        band = band_for(tolerance, k_max, gain) * 10 + 10 * solve_error / norm_db
        scene = input.scene

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, solve, to_fractions

            if not common.exact_allowed(an._size):
                return None, Rigor.EXACT  # K is over the exact budget: no recheck exists at this size

            def compute() -> tuple[Any, Any]:
                K = _exact_K(scene)  # every quantity recomputed from the scene, not from the float K
                A = K[an.N:, : an.N]
                rhs = np.concatenate([to_fractions(db), to_fractions(np.zeros(K.shape[0] - an.N))])
                dx = solve(K, rhs)[: an.N]
                dbf = common.frac_vec(db)
                ratio_sq = common.frac_dot(dx, dx) / common.frac_dot(dbf, dbf)
                return ratio_sq, max(_exact_kappa_sq_upper(K, A).values())

            # carried out: K exactly singular or sigma_min not certified > 0 does not confirm (False)
            return common.carried_out(recheck_violation(compute, sense="<=")())

        decision = decide(measured=measured, bound=k_max, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=records, recheck=recheck,
                          no_recheck=f"no exact recheck: K has {an._size} rows, over the exact budget of "
                                     f"{common.EXACT_MAX}")
        # a reading is failed when the ratio exceeds its upper end (sparse: kappa_F is an enclosure)
        failing = [name for name, value in readings_upper.items() if measured is not None and measured > value]
        if decision.verdict is Verdict.HOLDS and measured is not None:
            strongest = decide(measured=measured, bound=k_min, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                               assumptions=assumptions, solutions=records)
            if strongest.verdict is Verdict.HOLDS:
                decision = Decision(Verdict.HOLDS, strongest.rigor, strongest.slack,
                                    f"holds for every reading of kappa ({strongest.reason})")
            else:
                decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, strongest.slack,
                                    f"the ratio {measured:.6g} exceeds kappa under {', '.join(failing) or 'none'} and "
                                    f"not under the others: the paper does not say which condition number kappa(A) is")
                straddling = [f"{name} in [{readings[name]:.6g}, {readings_upper[name]:.6g}]" for name in readings
                              if readings[name] < readings_upper[name] and readings[name] - band <= measured
                              <= readings_upper[name] + band]
                if straddling:
                    decision = dataclasses.replace(decision, reason=(
                        f"{decision.reason}; undecided for {', '.join(straddling)} (the sparse route encloses it; "
                        f"the ratio {measured:.6g} lies inside)"))
        elif decision.verdict is Verdict.REFUTED:
            decision = dataclasses.replace(decision, reason=f"exceeds every reading of kappa ({', '.join(KAPPA_READINGS)}): "
                                                            f"{decision.reason}")
        function = ("no reading evaluated" if measured is None else
                    f"REFUTED for kappa < {measured:.6g} (readings {', '.join(failing) or 'none'}); HOLDS for kappa >= "
                    f"{measured:.6g} (readings {', '.join(n for n in readings if n not in failing) or 'none'})")
        constants = (FreeConstant("kappa", "quantified", k_max, "1",
                                  "one of " + ", ".join(f"{n} = {v:.6g}" for n, v in readings.items()) +
                                  " (the paper names kappa(A), 'the condition number of the augmented system', no norm)",
                                  function, measured),)
        return Evidence(decision, k_max, measured, tuple(quantities), tuple(assumptions), tuple(records),
                        constants=constants)


# ---------------------------------------------------------------------------- T2.gauge_invariance


def _default_f(n: int, d: int) -> np.ndarray:
    return np.random.default_rng(0).standard_normal((n, d))


def _default_gauge(n: int, d: int) -> np.ndarray:
    """A fixed general invertible gauge: g_i = I + 0.5 (upper-triangular ones), scaled by 1 + i/4."""
    base = np.eye(d) + 0.5 * np.triu(np.ones((d, d)), 1)
    return np.array([(1.0 + 0.25 * i) * base for i in range(n)])


def _phi(scene: Any, T: np.ndarray, f: np.ndarray) -> float:
    """Phi(f) = 1/2 sum w_ij ||T_ij f_j - f_i||^2 of thm:gauge_invariance (no offsets r_ij)."""
    edges = np.asarray(scene.edges, dtype=int).reshape(-1, 2)
    w = np.asarray(scene.edge_weights, dtype=float)
    res = np.einsum("eab,eb->ea", T, f[edges[:, 1]]) - f[edges[:, 0]]
    return 0.5 * float(np.sum(w * np.sum(res * res, axis=1)))


@certificates.register
class GaugeInvariance(_T2Base):
    id = "T2.gauge_invariance"
    source = "thm:gauge_invariance, def:gauge_group"
    statement = "Phi(g.f) = Phi(f) for every gauge g: V -> GL(d), acting by f_i -> g_i f_i, T_ij -> g_i T_ij g_j^-1."
    reading = ("measured |Phi^(g)(g.f) - Phi(f)| / max(1, Phi(f)) == 0, with Phi(f) = 1/2 sum w_ij ||T_ij f_j - "
               "f_i||^2 exactly as thm:gauge_invariance writes it (the scene's offsets r_ij are not part of it) and "
               "Phi^(g) the same energy with T_ij^(g) = g_i T_ij g_j^-1 (the proof's first line). Phi^(g)(g.f) = 1/2 "
               "sum w_ij ||g_i (T_ij f_j - f_i)||^2, so equality holds for orthogonal g_i (the proof's ||g_i|| = 1) "
               "and fails in general for g in GL(d), which the statement quantifies over; then sigma_min(g)^2 Phi <= "
               "Phi^(g) <= sigma_max(g)^2 Phi. Default g: a fixed non-orthogonal gauge; default f: a fixed "
               "pseudo-random f (seed 0); the canonical input carries both. A refutation is recomputed in exact "
               "rational arithmetic (g_j^-1 exactly).")
    assumption_statements = ("every g_i is invertible",)
    literal_assumptions = (LIT_GAUGE,)

    def canonical_input(self) -> ConnectionInput:
        scene = canonical_connection_scene()
        n, d = scene.n_nodes, scene.state_dim
        return ConnectionInput(scene, gauge=_default_gauge(n, d), f=_default_f(n, d))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = _analysis(input, dense=False)  # O(m d^3): edge by edge, no matrix of the graph
        n, d = an.n, an.d
        scene = input.scene
        g = input.gauge if input.gauge is not None else _default_gauge(n, d)
        f = input.f if input.f is not None else _default_f(n, d)
        sig = np.array([np.linalg.svd(gi, compute_uv=False) for gi in g])
        invertible = bool(np.all(sig[:, -1] > 1e-12 * np.maximum(1.0, sig[:, 0])))
        assumptions = [_checked(LIT_GAUGE, invertible, f"min_i sigma_min(g_i) = {float(sig[:, -1].min()):.3g}",
                                float(sig[:, -1].min()))]
        if not invertible:
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), 0.0, None, (), tuple(assumptions))
        T = np.asarray(scene.transforms_or_identity, dtype=float)
        edges = np.asarray(scene.edges, dtype=int).reshape(-1, 2)
        ginv = np.array([np.linalg.inv(gi) for gi in g])
        Tg = np.einsum("eab,ebc,ecd->ead", g[edges[:, 0]], T, ginv[edges[:, 1]])
        gf = np.einsum("nab,nb->na", g, f)
        phi = _phi(scene, T, f)
        phi_g = _phi(scene, Tg, gf)
        scale = max(1.0, abs(phi))
        measured = abs(phi_g - phi) / scale
        defect = float(max(np.linalg.norm(gi.T @ gi - np.eye(d)) for gi in g))
        quantities = [
            Quantity("Phi_f", phi, "1", "Phi(f) = 1/2 sum w ||T f_j - f_i||^2"),
            Quantity("Phi_g_gf", phi_g, "1", "Phi^(g)(g.f) with T^(g) = g_i T g_j^-1"),
            Quantity("orthogonality_defect", defect, "1", "max_i ||g_i'g_i - I||_F"),
            Quantity("lower_bound", float(sig[:, -1].min() ** 2 * phi), "1", "min_i sigma_min(g_i)^2 Phi(f)"),
            Quantity("upper_bound", float(sig[:, 0].max() ** 2 * phi), "1", "max_i sigma_max(g_i)^2 Phi(f)"),
        ]
        band = band_for(tolerance, 1.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from fractions import Fraction

            from flint import fmpq, fmpq_mat

            from certificates.errors import ExactArithmeticError
            from certificates.exact import recheck_violation, to_fraction

            def compute() -> tuple[Any, Any]:
                # FLINT rationals (the binary64 inputs exactly), edge by edge: linear in m
                # (Python Fractions took 43 s at 1e4 edges, d = 3)
                def mat(M: np.ndarray) -> Any:
                    M = np.asarray(M, dtype=float).reshape(d, -1)
                    return fmpq_mat(M.shape[0], M.shape[1], [_fmpq(x) for x in M.ravel()])

                gx = [mat(gi) for gi in g]
                try:
                    gxinv = [gi.inv() for gi in gx]
                except ZeroDivisionError as err:
                    raise ExactArithmeticError(f"gauge: a g_i is exactly singular ({err})", field="gauge") from err
                fx = [mat(fi) for fi in f]
                gfx = [gi * fi for gi, fi in zip(gx, fx)]
                w = [_fmpq(x) for x in np.asarray(scene.edge_weights, dtype=float)]
                total, total_g = fmpq(0), fmpq(0)
                for e, (i, j) in enumerate(edges):
                    Te = mat(T[e])
                    res = (Te * fx[j] - fx[i]).entries()
                    total += w[e] * sum((x * x for x in res), fmpq(0))
                    res_g = ((gx[i] * Te * gxinv[j]) * gfx[j] - gfx[i]).entries()
                    total_g += w[e] * sum((x * x for x in res_g), fmpq(0))
                phi_e = Fraction(int(total.p), int(total.q)) / 2
                phi_ge = Fraction(int(total_g.p), int(total_g.q)) / 2
                return abs(phi_ge - phi_e), to_fraction(band) * max(Fraction(1), abs(phi_e))

            # no size budget (linear in m): an exactly singular g_i ran and does not confirm (False)
            return common.carried_out(recheck_violation(compute, sense="<=")())

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck)
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions))


@certificates.register
class SensitivityCorrected(Sensitivity):
    id = "T2.sensitivity.corrected"
    reading_of = "T2.sensitivity"
    relaxes = ()
    relaxation = ("keeps Theorem 2's assumptions and replaces the conclusion: the absolute bound ||df|| <= kappa "
                  "||db|| is not scale invariant (K(s) = s K leaves every condition number unchanged and multiplies "
                  "the gain by 1/s), so it is replaced by the standard relative perturbation bound, with kappa fixed "
                  "as kappa_2(K), the condition number that bound is a theorem for")
    statement = ("Corrected T2.sensitivity (scale-free): ||z - z*|| / ||z*|| <= kappa_2(K) ||b - b*|| / ||(b*, a)||, "
                 "z = (f, lambda) the KKT solution of eq:augmented_system.")
    reading = ("The standard relative perturbation bound for K z = (b, a) with only b perturbed, measured from the "
               "same two solves as T2.sensitivity (db along the worst direction of (K^-1)_ff).")

    def canonical_input(self) -> ConnectionInput:
        return ConnectionInput(canonical_sensitivity_scene())

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        values = {q.name: q.value for q in evidence.quantities}
        measured, bound = values.get("relative_change"), values.get("relative_bound")
        band = band_for(tolerance, bound if bound is not None and math.isfinite(bound) else 1.0) * 10
        decision = decide(measured=measured, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=evidence.assumptions, solutions=evidence.solutions)
        kappa2 = values.get("kappa_2(K)")
        constants = (FreeConstant("kappa", "tightest", kappa2, "1",
                                  "kappa_2(K): the smallest of the readings for symmetric K (kappa_1 = kappa_inf >= "
                                  "kappa_2, kappa_F >= kappa_2), and the one the relative bound is a theorem for; a "
                                  "larger kappa only weakens it"),)
        return dataclasses.replace(evidence, decision=decision, bound=bound, measured=measured, constants=constants)
