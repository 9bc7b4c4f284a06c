"""A cost model per claim: the memory and time a claim needs on a scene of a given size,
estimated *before* it runs, so that :func:`certificates.certify` can refuse a claim that cannot
fit the budget (an INCONCLUSIVE certificate naming the estimate and the budget) instead of
dying with a ``MemoryError`` minutes later, and can start the longest claims first.

Each model names the claim's dominant allocation, found by reading the claim's code, in the
sizes of the scene: ``n`` nodes, ``m`` edges, ``q`` fundamental cycles (rows of ``C``),
``d`` the state dimension and ``nnz(C)``. For example the consensus claims (T1.*) hold several
dense ``m x m`` matrices (``P``, ``H``, the projector ``Pi`` and the eigenvectors of
``eigh``) and pay ``O(m^3)`` for the eigen decompositions; the connection claims (T2.*) a dense
KKT matrix of side ``N = d n`` and its SVD up to 400 unknowns and a sparse route, linear in the
scene, above (T5.* likewise above 400 edges); NS.surgery an exact positive-definiteness test of a
dense ``n x n`` matrix in rationals up to 400 nodes and a certified sparse one above (the
scene claims' models, :data:`MEASURED`, are fitted to measured peaks).
Every claim also carries its serialized input in its
certificate (for :func:`certificates.replay`), about :data:`_ENCODED_BYTES` per number.

The dense-array counts come from reading each claim's code; the time of each claim on the
100-edge reference scene (:data:`REFERENCE_SIZE`) was measured, doubled, and is scaled by the
model's power of the matrix side. Both are meant as upper bounds of the order of magnitude, not
predictions: claims with an exact recheck under a size cap (T1.averaged, T6.*) grow far slower
than ``side^3`` once the cap is passed, which is why time estimates only order the claims
(longest first) and never refuse one; the time limit stops a claim that does run long.
``benchmarks/bench_certify_scale.py`` prints measured peaks and exponents beside the estimates.
A claim id without a model (a plug-in, a test's toy claim) gets
:data:`DEFAULT_MODEL`, linear in the input.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import Any

__all__ = ["DEFAULT_MODEL", "MODELS", "REFERENCE_SIZE", "ClaimCost", "CostModel", "InputSize", "applies", "estimate",
           "input_absent", "time_class"]

#: Bytes per number of a serialized input (measured: ~45 for the encoded lists of floats, 24 a
#: float object and 8 a pointer, less the shared small ints; plus ~8 for the pickle sent back).
_ENCODED_BYTES = 60.0
#: Bytes every claim process needs on top of what it inherits (interpreter pages it touches).
_BASE_BYTES = 64.0 * 2**20


@dataclass(frozen=True)
class InputSize:
    """The sizes of a user's scene (and design) that the cost models read.

    Attributes:
        nodes: ``n``, the scene's nodes (0 without a scene).
        edges: ``m``, its edges.
        cycles: ``q``, its fundamental cycles (rows of ``C``).
        state_dim: ``d``, the dimension of each node state.
        nnz_c: nonzeros of ``C``.
        design: whether a loop design was given.
        transforms: whether the scene has connection transforms (``d x d`` per edge).
        connected: whether the scene is connected (the hierarchy claims need it).
    """

    nodes: int = 0
    edges: int = 0
    cycles: int = 0
    state_dim: int = 1
    nnz_c: int = 0
    design: bool = False
    transforms: bool = False
    connected: bool = True

    @classmethod
    def of(cls, scene: Any = None, design: Any = None) -> InputSize:
        """The sizes of ``scene`` (an :class:`onnverify.Scene` or ``None``) and ``design``."""
        if scene is None:
            return cls(design=design is not None)
        C = getattr(scene, "C", None)
        return cls(
            nodes=int(getattr(scene, "n_nodes", 0)),
            edges=int(getattr(scene, "n_edges", 0)),
            cycles=int(getattr(scene, "n_constraints", 0)),
            state_dim=int(getattr(scene, "state_dim", 1)),
            nnz_c=int(getattr(C, "nnz", 0) or 0),
            design=design is not None,
            transforms=getattr(scene, "transforms", None) is not None,
            connected=bool(getattr(scene, "is_connected", True)),
        )

    def describe(self) -> str:
        """``"1,000 nodes, 2,968 edges, 1,969 cycles"`` (and the state dimension when it is not 1)."""
        parts = [f"{self.nodes:,} nodes", f"{self.edges:,} edges", f"{self.cycles:,} cycles"]
        if self.state_dim != 1:
            parts.append(f"state dimension {self.state_dim}")
        if self.design:
            parts.append("a loop design")
        return ", ".join(parts)

    @property
    def scene_numbers(self) -> float:
        """How many numbers a serialized copy of the scene holds."""
        n, m, d = self.nodes, self.edges, self.state_dim
        return n * d + m * (4 + d + (d * d if self.transforms else 0)) + 2 * self.nnz_c + self.cycles


@dataclass(frozen=True)
class ClaimCost:
    """The estimate for one claim on one input.

    Attributes:
        claim: the claim id.
        memory_bytes: estimated peak memory the claim allocates (beyond what its process
            inherits), in bytes.
        time_s: estimated wall time on one core, in seconds (order of magnitude).
        dominant: the allocation or computation the estimate is driven by, in words.
        modelled: ``False`` when the claim has no model of its own (:data:`DEFAULT_MODEL`).
    """

    claim: str
    memory_bytes: float
    time_s: float
    dominant: str
    modelled: bool = True

    @property
    def time_class(self) -> str:
        """:func:`time_class` of :attr:`time_s`."""
        return time_class(self.time_s)

    def to_dict(self) -> dict[str, Any]:
        """The JSON form kept in a certificate's ``cost.estimate``."""
        return {
            "memory_mb": round(self.memory_bytes / 2**20, 3),
            "time_s": float(f"{self.time_s:.3g}"),
            "time_class": self.time_class,
            "dominant": self.dominant,
            "modelled": self.modelled,
        }


#: The reference input of the time models: the random geometric scene of 100 edges
#: (``benchmarks/bench_certify_scale.py``), on which each claim's ``ref_s`` was measured.
REFERENCE_SIZE = InputSize(nodes=33, edges=100, cycles=68, state_dim=3, nnz_c=340, transforms=True)


def time_class(time_s: float) -> str:
    """``"seconds"`` (< 10 s), ``"minutes"`` (< 10 min), ``"hours"`` (< 10 h) or ``"days"``."""
    if time_s < 10.0:
        return "seconds"
    if time_s < 600.0:
        return "minutes"
    if time_s < 36000.0:
        return "hours"
    return "days"


@dataclass(frozen=True)
class CostModel:
    """How one claim's memory and time grow with the input.

    Attributes:
        dominant: the dominant allocation in words, with ``{side}`` for the side of its
            dense matrix (filled in from the input).
        side: the side of the dense matrix, from the input sizes (``lambda s: s.edges``).
        dense_copies: how many dense ``side x side`` float64 arrays are alive at the peak.
        entry_bytes: bytes per dense entry (8 for float64; ~150 for a Python Fraction).
        flops_power: the time grows like ``side ** flops_power`` (3 for dense LAPACK and for
            exact elimination, 3.7 measured for NS.surgery's rational test) ...
        ref_s: ... from ``ref_s`` seconds on :data:`REFERENCE_SIZE` (measured there, doubled).
        copies_of_input: serialized copies of the scene the claim makes (its input, the
            perturbed or second scene of a pair or sequence).
        linear_s: seconds per scene number for the claims linear in the input (sampling,
            persistence), on top of the dense part.
        alloc: bytes the claim allocates beyond the dense ``side x side`` copies, as a formula
            in the sizes (sparse matrices, a dense ``q x m`` block, the dense part of a route
            capped at a size limit); ``None``: nothing beyond them.
        time_side: the side the time law ``ref_s (side / ref side) ** flops_power`` reads
            (``None``: :attr:`side`), for a claim whose memory side is capped while its time
            keeps growing.
        applies: whether the claim applies to an input of this size, by the same test as its
            ``from_user`` (read only for a claim refused up front, which is not built).
        reads: what the claim's ``from_user`` reads: ``"scene"``, ``"design"`` or ``"any"``;
            a claim whose input is absent is not applicable without being run (so a design
            claim is never sent a large scene).
    """

    dominant: str
    side: Callable[[InputSize], float]
    dense_copies: float = 0.0
    entry_bytes: float = 8.0
    flops_power: float = 3.0
    ref_s: float = 0.0
    copies_of_input: float = 1.0
    linear_s: float = 2.0e-6
    applies: Callable[[InputSize], bool] = lambda s: s.edges > 0
    reads: str = "scene"
    alloc: Callable[[InputSize], float] | None = None
    time_side: Callable[[InputSize], float] | None = None

    def estimate(self, claim_id: str, size: InputSize, *, modelled: bool = True) -> ClaimCost:
        """:class:`ClaimCost` of claim ``claim_id`` on an input of ``size``."""
        side = float(self.side(size))
        dense = self.dense_copies * side * side * self.entry_bytes
        encoded = self.copies_of_input * size.scene_numbers * _ENCODED_BYTES
        extra = 0.0 if self.alloc is None else float(self.alloc(size))
        memory = _BASE_BYTES + dense + encoded + extra
        t_side = self.side if self.time_side is None else self.time_side
        ref_side = max(float(t_side(REFERENCE_SIZE)), 1.0)
        time_s = (0.05 + self.ref_s * (max(float(t_side(size)), 1.0) / ref_side) ** self.flops_power
                  + self.linear_s * size.scene_numbers)
        dominant = self.dominant.format(side=f"{int(side):,}")
        return ClaimCost(claim_id, memory, time_s, dominant, modelled)


def _m(s: InputSize) -> float:
    return s.edges


def _n(s: InputSize) -> float:
    return s.nodes


def _dn(s: InputSize) -> float:
    return s.state_dim * s.nodes + s.state_dim


def _2m(s: InputSize) -> float:
    return 2.0 * s.edges


def _mq(s: InputSize) -> float:
    return s.edges + s.cycles


def _zero(s: InputSize) -> float:
    return 0.0


def _capped(limit: float, of: Callable[[InputSize], float]) -> Callable[[InputSize], float]:
    """The side ``of(s)`` while it is at most ``limit`` (a claim's dense route), 0 above (its
    sparse route, whose memory the model's ``alloc`` gives)."""
    return lambda s: float(of(s)) if of(s) <= limit else 0.0


def _continued(limit: float, of: Callable[[InputSize], float], power: float) -> Callable[[InputSize], float]:
    """A time side equal to ``of(s)`` up to ``limit`` and continued above so that ``side ** power``
    grows linearly in ``of(s)`` (the sparse route's time, from the dense route's at the limit)."""
    return lambda s: float(of(s)) if of(s) <= limit else limit * (float(of(s)) / limit) ** (1.0 / power)


#: Where the claims of this block change from a dense to a sparse route (edges, or nodes for
#: NS.surgery's exact recheck): ``_onn_common.DENSE_MAX`` (T3.tracking, T7.adaptation, PH.rate,
#: T6.*), ``topology.HEAT_DENSE_MAX``, ``context.COMPOSITE_DENSE_MAX``,
#: ``_topology_graph.EXACT_LAMBDA_MAX`` and onnverify's ``algebraic_connectivity`` (dense
#: ``eigvalsh`` up to 2,000 nodes). Not imported: this module stays light.
_DENSE_EDGES = 1500
_EXACT_LAMBDA_NODES = 400
_EIGVALSH_NODES = 2000

#: ``banded_spectra.BANDED_MIN_NODES``: from this many nodes the SP.weyl claims take their banded route.
_BANDED_MIN_NODES = 500


def _band_guess(s: InputSize) -> float:
    """The RCM half-bandwidth the SP.weyl model assumes: 2.5 sqrt(n) (measured 1.8-2.1 sqrt(n) on the
    geometric scenes at n = 300-9,780)."""
    return 2.5 * math.sqrt(max(s.nodes, 0))


def _spectra_us(s: InputSize) -> float:
    """SP.weyl's eigenvalue work in microseconds: six dense spectra at 2e-10 s per n^3 below 500 nodes,
    four banded ones at 1.5e-9 s per n^2 (b + 1) from 500 (the measured upper ends, banded_spectra)."""
    n = float(max(s.nodes, 0))
    if n < _BANDED_MIN_NODES:
        return 1e6 * 6 * 2.0e-10 * n**3
    return 1e6 * 4 * 1.5e-9 * n * n * (_band_guess(s) + 1.0)


def _surgery_us(s: InputSize, *, reweight: bool) -> float:
    """NS.surgery's CPU microseconds (NS.surgery.cut_only without ``reweight``), fitted to certify
    --workers 1 on the geometric scenes: 0.63 / 2.4 / 1.35 / 3.35 / 15.8 s at n = 100 / 393 / 981 / 3,249 /
    9,780 (cut_only 0.14 / 1.7 / 0.47 / 1.23 / 3.77 s, 10.9 s at n = 32,875). The exact recheck up to 400
    nodes (~n^2), the surgery and rechecks ~m, and the weight update's forward differences (m
    evaluations of O(m) each per gradient: ~m^2)."""
    n, m = float(max(s.nodes, 0)), float(max(s.edges, 0))
    if reweight:
        return 1e6 * (0.5 + (1.0e-5 * n * n if n <= _EXACT_LAMBDA_NODES else 0.0) + 2.3e-4 * m + 1.1e-8 * m * m)
    return 1e6 * (0.1 + (9.5e-6 * n * n if n <= _EXACT_LAMBDA_NODES else 0.0) + 1.1e-4 * m)


#: The scene claims other than T1.*, T2.*, T5.*: what each allocates, read from its code and
#: fitted to its peak private memory and CPU time measured by ``certify --workers 1`` on the
#: geometric scenes of ``benchmarks/bench_certify_scale.py`` (d = 3) at 303 / 1,006 / 2,953 /
#: 10,025 edges (n = 100 / 300 / 981 / 3,249), each claim alone (``claims=[id]``) on a loaded
#: 2-core machine; every model stays above the measured peak (``tests/unit/test_cost_models.py``)
#: by 2-3x where the dense part dominates. ``ref_s`` is set from the measured CPU seconds and
#: exponent, doubled, at :data:`REFERENCE_SIZE`.
MEASURED: Mapping[str, CostModel] = {
    # dense route below 500 nodes: 8.5 / 10.0-10.7 MB at n = 100 / 300 (3.6 float64 n x n copies at the peak);
    # banded route (RCM + dsbev_2stage, L~ - L by its principal block) from 500 nodes: 13.9-35.8 / 26.7-29.0 MB
    # at n = 981 / 3,249 (b = 65 / 107), CPU 0.23-0.29 / 2.1-3.9 s (the dense route there: 62 / 334-336 MB,
    # 0.34-0.57 / 14.7-34.8 s). One model for the three claims: SP.weyl's four large spectra.
    "SP.weyl": CostModel("below 500 nodes dense n x n Laplacians L, L~, L~ - L and their eigvalsh (dense side "
                         "{side}), the exact characteristic-polynomial recheck only inside the tolerance band; from "
                         "500 nodes banded spectra of sparse L, L~ (RCM order, LAPACK dsbev_2stage, ~48 n b bytes, "
                         "b ~ 2.5 sqrt(n) as on planar scenes; a wider band costs more, below 1 GB: the claims refuse "
                         "over 150 estimated seconds) and the principal block of L~ - L", _capped(_BANDED_MIN_NODES - 1, _n),
                         dense_copies=6, alloc=lambda s: (8.0 * s.nodes * (6.0 * _band_guess(s) + 11.0) + 2.0e3 * s.edges
                                                          if s.nodes >= _BANDED_MIN_NODES else 0.0),
                         flops_power=1.0, time_side=lambda s: _spectra_us(s), ref_s=2.0e-6 * _spectra_us(REFERENCE_SIZE)),
    # measured 9.9 / 10.5 / 11.5 MB at 303 / 1,006 / 2,953 edges: linear
    "PH.multiscale": CostModel("the edge filtrations of the pair and their diagrams at 4 pointwise-smoothed scales "
                               "(linear in m = {side})", _m, alloc=lambda s: 2.0e3 * s.edges, flops_power=1.0,
                               ref_s=0.02),
    # dense: 18.6 / 89.6 MB at 303 / 1,006 edges (10 m x m copies: expm of the line-graph Laplacian per
    # scale); sparse above 1,500 edges: 16.6 / 65.7 MB at 2,953 / 10,025 edges (expm_multiply), CPU 0.49 ->
    # 5.0 s (exponent 1.9)
    "PH.multiscale.heat": CostModel(
        "dense m x m heat kernels exp(-sigma L_line) of the line graph up to 1,500 edges (m = {side}; 0 above: "
        "order preservation decided from L_line's sign pattern, the smoothing by expm_multiply, ~10 kB per edge)",
        _capped(_DENSE_EDGES, _m), dense_copies=12, alloc=lambda s: 1.0e4 * s.edges, flops_power=2.0,
        time_side=_m, ref_s=2.0 * 5.0 * (100 / 10025) ** 2),
    # dense up to 1,500 edges: 15.1 / 49.3 MB at 303 / 1,006 edges (H = W + L1 + 2 C'C, L1 and the two dense
    # q x m blocks of context_distance: ~5 m x m copies); sparse above: 23.6 / 91.3 MB at 2,953 / 10,025
    # edges (sparse C, one sparse LU of H: ~8 kB per edge); CPU 0.30 / 0.41 s (dense), 0.13 / 0.78 s (sparse)
    "T7.context": CostModel(
        "two scenes; up to 1,500 edges the dense m x m matrices H = W + L1 + 2 C'C, L1 and the q x m blocks of "
        "context_distance (m = {side}; 0 above: sparse C, one sparse LU solve of H, ~16 kB per edge)",
        _capped(_DENSE_EDGES, _m), dense_copies=8, copies_of_input=2,
        alloc=lambda s: 1.6e4 * s.edges if s.edges > _DENSE_EDGES else 0.0, flops_power=1.5,
        time_side=_continued(_DENSE_EDGES, _m, 1.5), ref_s=0.2),
    # the input densifies C (LossBoundInput) and serializes it: 15.3 / 67.9 MB at q m = 62k / 711k entries
    # (~81 B per entry of the dense q x m block)
    "PH.loss_bound": CostModel(
        "the dense q x m constraint block of its input and its serialized copy (~120 B per entry, q m = {side} "
        "entries), two filtrations and their diagrams", lambda s: float(s.cycles) * s.edges,
        alloc=lambda s: 120.0 * s.cycles * s.edges, flops_power=1.0, ref_s=0.1),
    # up to 1,500 edges: 15.4 / >53 MB at 303 / 1,006 edges (dense transitions, ||phi_k||_2, the ball
    # recheck of the transition entries); CPU 2.6 s at 303 edges, over 30 s at 1,006 (exponent >= 2.1);
    # above 1,500 edges the input is refused (OverBudgetError naming the size): 6.4 MB
    "T3.tracking": CostModel(
        "a 3-scene sequence whose transition maps are densified to m x m with their 2-norms, up to 1,500 edges "
        "(m = {side}; 0 above: the claim refuses the input, naming its size)", _capped(_DENSE_EDGES, _m),
        dense_copies=8, copies_of_input=3, flops_power=3.0, time_side=_capped(_DENSE_EDGES, _m),
        ref_s=2.0 * 2.6 * (100 / 303) ** 3),
    # up to 1,500 edges (check_size): 21 / 46 MB at 303 / 1,006 edges, CPU 1.95 -> 20 s (exponent 1.9);
    # 13 MB above (refused)
    "PH.rate": CostModel(
        "the consensus program's dense m x m iteration matrix and its exact contraction rate, up to 1,500 edges "
        "(m = {side}; 0 above: OverBudgetError naming the size)", _capped(_DENSE_EDGES, _m), dense_copies=6,
        flops_power=2.0, time_side=_capped(_DENSE_EDGES, _m), ref_s=2.0 * 1.95 * (100 / 303) ** 2),
    # the paper hierarchy is built (dense level matrices over 2m unknowns and their zero perturbations,
    # serialized) before the size check: 205-261 MB at 303 edges, over 1 GiB at 1,006
    "T6.hierarchy": CostModel(
        "the paper's hierarchy built with dense level matrices over the 2m unknowns, their perturbations and "
        "serialized copies, then SVDs and nullspaces (dense up to 1,500 unknowns, 2m = {side})", _2m,
        dense_copies=90, flops_power=3.0, ref_s=2.0 * 42.7 * (200 / 606) ** 3,
        applies=lambda s: s.edges > 0 and s.connected),
    # linear: 9.0-9.4 MB at 303 edges
    "FR.loss_formula": CostModel("Forman curvature edge by edge (linear in m = {side})", _m,
                                 alloc=lambda s: 2.0e3 * s.edges, flops_power=1.1, ref_s=0.3),
    "PH.bottleneck": CostModel("the edge filtration and its persistence diagram (linear in m = {side})", _m,
                               alloc=lambda s: 2.0e3 * s.edges, flops_power=1.1, ref_s=0.26),
    "PH.probabilistic": CostModel("persistence of 500-4,000 sampled noisy filtrations (linear in m = {side}, times "
                                  "the samples)", _m, alloc=lambda s: 2.0e3 * s.edges, flops_power=1.1, ref_s=8.8),
    # dense rational recheck of lambda_2 up to 400 nodes: 16.7 / 95 MB at n = 100 / 300 (~1 kB per entry of
    # the n x n rational matrices: Fractions, fmpq_mat, arb_mat); above, the sparse certified pencil test.
    # Peak private memory with neck_surgery's CSR BFS and patched objective (claims alone): 56 / 59 / 106 MB
    # at 2,953 / 10,025 / 29,158 edges, cut_only 208 MB at 98,682 (1.5-2.4 kB per edge); time: _surgery_us
    "NS.surgery": CostModel(
        "the clique complex and its diagrams before and after surgery; up to 400 nodes the exact lambda_2 "
        "recheck on dense n x n rational and ball matrices (n = {side}; 0 above: a certified sparse LDL' of a "
        "tree-projected pencil), algebraic_connectivity's dense n x n eigvalsh up to 2,000 nodes",
        _capped(_EXACT_LAMBDA_NODES, _n), dense_copies=1, entry_bytes=1500.0,
        alloc=lambda s: 4 * 8.0 * min(s.nodes, _EIGVALSH_NODES) ** 2 + 4.0e3 * s.edges, flops_power=1.0,
        time_side=lambda s: _surgery_us(s, reweight=True), ref_s=2.0e-6 * _surgery_us(REFERENCE_SIZE, reweight=True)),
}
MEASURED = {**MEASURED, "NS.surgery.cut_only": replace(
    MEASURED["NS.surgery"], time_side=lambda s: _surgery_us(s, reweight=False),
    ref_s=2.0e-6 * _surgery_us(REFERENCE_SIZE, reweight=False))}



def _m_consensus_dense(s: InputSize) -> float:
    """``m``, saturated at 1,500 edges, where T1.* leave the dense route (``SPARSE_ABOVE`` of
    certificates.catalog._onn_consensus_common) for the sparse one."""
    return min(_m(s), float(_ONN_DENSE_MAX))


# T1.* sparse route (certified Lanczos + Cholesky enclosures, LOBPCG witness for alpha_tight), measured
# with certify --workers 1 on bench_certify_scale.py's geometric scenes (OPENBLAS_NUM_THREADS=1, loaded
# 2-core machine; benchmarks/bench_t1_sparse.py, two runs): peak private memory 27-61 / 58-108 MB (peak
# RSS 121-150 / 172-217 MB), wall 3-10 / 8-22 s, CPU 0.5-1.5 / 1.6-3.4 s per claim at 2,953 / 10,025 edges.
# Time: flops_power 1.5 from the 100-edge reference (whose T1.averaged time is its exact recheck, run
# only up to 120 edges; dense T1.rate 0.43 s -> ~2 s at 600 edges), saturating with the side.
_CONSENSUS = CostModel("dense m x m matrices P, H, Pi and eigh of the consensus operator, up to 1,500 edges (m = "
                       "{side}; above, a sparse route linear in the scene: certified Lanczos + Cholesky bounds, the "
                       "layer's iteration; the dense side saturates there)", _m_consensus_dense, dense_copies=10,
                       flops_power=1.5, linear_s=2.0e-5)
_CONSENSUS_RUN = MEASURED["PH.rate"]
#: ``_onn_common.DENSE_MAX``, the ONN certificates' dense size limit (not imported: this module stays light).
_ONN_DENSE_MAX = 1500
#: Where the dense route of T5.* and T2.* ends (``SPARSE_ABOVE`` of certificates.catalog.onn_penalty,
#: edges, and of onn_connection, KKT unknowns ``d n + r``): above it they run sparse, in memory
#: linear in the scene.
_T2_T5_DENSE_MAX = 400


def _dn_dense(s: InputSize) -> float:
    """``d n + d``, saturated where the dense route ends (estimates stay monotone upper bounds)."""
    return min(_dn(s), float(_T2_T5_DENSE_MAX))


def _mq_dense(s: InputSize) -> float:
    """``m + q``, saturated at ``2 x 400`` (``q < m <= 400`` on the dense route)."""
    return min(_mq(s), 2.0 * _T2_T5_DENSE_MAX)


# Sparse route measured (certify --workers 1, geometric scenes of bench_certify_scale.py, d = 3): peak
# private memory 24 / 76 MB (T2.sensitivity, the largest T2) and 25 / 92 MB (T5.exact_penalty, the
# largest T5) at 2,953 / 10,025 edges, i.e. 2-3 serialized copies of the input on top of the base;
# wall 2-10 s at 1e4 edges on a loaded 2-core machine (linear_s). Dense route: CPU time grows like side^1.8
# (T5.exact_penalty, 0.1 s at m + q = 168, 12 s at 2,419) and side^0.8 (T2.unique), so flops_power 2.
_CONNECTION = CostModel("the dense connection KKT matrix of side d n = {side} and its SVD, up to 400 unknowns "
                        "(above, a sparse route linear in the scene: exact kernel vectors, one sparse LU of K, "
                        "Lanczos; the dense side saturates there)", _dn_dense, dense_copies=8, copies_of_input=2.0,
                        flops_power=2.0, linear_s=2.5e-5)
_HIERARCHY = MEASURED["T6.hierarchy"]
_PENALTY = CostModel("the dense KKT matrix [[P, C^T], [C, 0]] of side m + q = {side} and eigh of its Schur complement, "
                     "up to 400 edges (above, a sparse route linear in the scene: exact structural rank of C, "
                     "a sparse symmetric LU of C W^-1 C' + nu I; the dense side saturates there)", _mq_dense,
                     dense_copies=6, copies_of_input=3.0, flops_power=2.0,
                     linear_s=1e-5, applies=lambda s: s.cycles > 0)
_SPECTRAL = MEASURED["SP.weyl"]
_HEAT = MEASURED["PH.multiscale.heat"]
_PERSISTENCE = MEASURED["PH.bottleneck"]
_SAMPLED = MEASURED["PH.probabilistic"]
_SURGERY = MEASURED["NS.surgery"]
_CUT = MEASURED["NS.surgery.cut_only"]
_GRAPH = MEASURED["FR.loss_formula"]
_PAIR = MEASURED["T7.context"]
_SEQUENCE = MEASURED["T3.tracking"]
_DESIGN = CostModel("a loop design: frequency grids independent of the scene", _zero, copies_of_input=0,
                    applies=lambda s: s.design, reads="design")

#: Wall seconds of each claim on :data:`REFERENCE_SIZE`, measured with ``certify --workers 1``
#: (``benchmarks/bench_certify_scale.py --sizes 100``) and doubled: the claims of one input
#: kind share a model but not a time (T1.averaged's exact recheck costs 80 times T1.fixed_point).
_REF_S = {
    "T1.averaged": 16.5, "T1.averaged.corrected": 13.8, "T1.fixed_point": 0.2, "T1.rate": 0.43,
    "T1.rate.corrected": 0.54, "T1.step_range": 0.76, "PH.rate": 0.53, "PH.rate.corrected": 1.03,
    "T2.gauge_invariance": 0.2, "T2.kernel_dim": 0.55, "T2.sensitivity": 0.3, "T2.sensitivity.corrected": 0.18,
    "T2.unique": 1.07, "T6.continuity": 0.54, "T6.continuity.rank_change": 9.8, "T6.hierarchy": 0.23,
    "T6.hierarchy.attained": 2.1, "T5.exact_penalty": 0.1, "T5.infeasible": 0.01, "T5.infeasible.least_violation": 0.01,
    "SP.weyl": 0.01, "SP.weyl.absolute": 0.01, "SP.weyl.corrected": 0.01, "PH.multiscale": 0.33,
    "PH.multiscale.heat": 0.87, "PH.bottleneck": 0.13, "PH.probabilistic": 4.4, "PH.probabilistic.corrected": 0.1,
    "PH.probabilistic.labelled": 0.1, "NS.surgery": 0.29, "NS.surgery.cut_only": 0.03, "FR.loss_formula": 0.15,
    "FR.unit_weights": 0.01, "PH.loss_bound": 0.01, "T7.context": 0.06, "T3.tracking": 0.09, "T7.adaptation": 0.57,
}

_KINDS: Mapping[str, CostModel] = {
    **{cid: _CONSENSUS for cid in ("T1.averaged", "T1.averaged.corrected", "T1.fixed_point", "T1.rate",
                                   "T1.rate.corrected", "T1.step_range")},
    **{cid: _CONSENSUS_RUN for cid in ("PH.rate", "PH.rate.corrected")},
    **{cid: _CONNECTION for cid in ("T2.gauge_invariance", "T2.kernel_dim", "T2.sensitivity",
                                    "T2.sensitivity.corrected", "T2.unique")},
    **{cid: _HIERARCHY for cid in ("T6.continuity", "T6.continuity.rank_change", "T6.hierarchy",
                                   "T6.hierarchy.attained")},
    **{cid: _PENALTY for cid in ("T5.exact_penalty", "T5.infeasible", "T5.infeasible.least_violation")},
    **{cid: _SPECTRAL for cid in ("SP.weyl", "SP.weyl.absolute", "SP.weyl.corrected")},
    "PH.multiscale": MEASURED["PH.multiscale"],
    "PH.multiscale.heat": _HEAT,
    "PH.bottleneck": _PERSISTENCE,
    **{cid: _SAMPLED for cid in ("PH.probabilistic", "PH.probabilistic.corrected", "PH.probabilistic.labelled")},
    "NS.surgery": _SURGERY,
    "NS.surgery.cut_only": _CUT,
    "FR.loss_formula": _GRAPH,
    "FR.unit_weights": _GRAPH,
    "PH.loss_bound": MEASURED["PH.loss_bound"],
    "T7.context": _PAIR,
    "T3.tracking": _SEQUENCE,
    "T7.adaptation": _SEQUENCE,
    **{cid: _DESIGN for cid in ("ORTSF.causal", "ORTSF.continuity", "ORTSF.prediction_error",
                                "ORTSF.prediction_error.corrected", "ORTSF.predictor_lipschitz", "P.delay_example",
                                "PH.confidence_constants", "PH.confidence_constants.corrected", "PM.compensated",
                                "PM.delay", "PM.lead_sign", "PM.lead_sign.corrected", "T4.delay_bound",
                                "T4.robustness_radius")},
}

#: The model of every registered claim, by claim id.
MODELS: Mapping[str, CostModel] = {cid: model if any(model is v for v in MEASURED.values()) else
                                   replace(model, ref_s=2.0 * _REF_S.get(cid, 0.0)) for cid, model in _KINDS.items()}


#: The model of a claim id not in :data:`MODELS`: its serialized input, twice.
DEFAULT_MODEL = CostModel("its serialized input (no cost model of its own)", _zero, copies_of_input=2,
                          applies=lambda s: True, reads="any")


def estimate(claim_id: str, size: InputSize) -> ClaimCost:
    """The estimated memory and time of claim ``claim_id`` on an input of ``size``
    (:data:`DEFAULT_MODEL` for an id without a model)."""
    model = MODELS.get(claim_id)
    if model is None:
        return DEFAULT_MODEL.estimate(claim_id, size, modelled=False)
    cost = model.estimate(claim_id, size)
    if not math.isfinite(cost.memory_bytes) or not math.isfinite(cost.time_s):  # pragma: no cover - sizes are ints
        return ClaimCost(claim_id, math.inf, math.inf, cost.dominant)
    return cost


def applies(claim_id: str, size: InputSize) -> bool:
    """Whether claim ``claim_id`` applies to an input of ``size`` by its model's test (used only
    for a claim refused up front: a claim that runs is asked by its own ``from_user``)."""
    return bool(MODELS.get(claim_id, DEFAULT_MODEL).applies(size))


def input_absent(claim_id: str, *, has_scene: bool, has_design: bool) -> bool:
    """Whether the input claim ``claim_id`` reads (its model's ``reads``) was not given, so that
    its ``from_user`` must return ``None`` and it need not run."""
    reads = MODELS.get(claim_id, DEFAULT_MODEL).reads
    return (reads == "scene" and not has_scene) or (reads == "design" and not has_design)
