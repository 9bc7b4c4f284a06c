"""Topology claims of the paper: bottleneck stability (Patch-A step 1), its multi-scale form
(thm:multiscale_stability), the loss bound eq:ph_bound, probabilistic stability
(thm:probabilistic_ph_stability) and its confidence constants, the unit-weight Forman-Ricci
identity (eq:forman_ricci), neck surgery (thm:neck_surgery) and spectral stability
(thm:spectral_stability).

Diagrams are those of :mod:`onnverify.topology` (bare graph ``H0``, ``H1``, vertex convention
``"zero"`` unless the input says otherwise); ``d_PH = max_k d_B(D_k, D'_k)``. Rechecks of an
apparent violation recompute the comparison in rational arithmetic (the exact bottleneck
matcher on the exact values of the float filtrations) or in ball arithmetic (python-flint) for
curvatures, norms, eigenvalues and logarithms; the inputs live in ``_topology_common``.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.registry import Evidence, band_for
from onnverify.errors import InvalidValueError
from certificates.catalog import _topology_common as tc
from certificates.catalog._topology_inputs import (
    ConfidenceInput,
    FiltrationPairInput,
    GraphInput,
    LossBoundInput,
    MultiscaleInput,
    NoiseInput,
    PerturbationInput,
    SurgeryInput,
    perturbed_states,
)
from certificates.core import (
    Decision,
    FreeConstant,
    LiteralAssumption,
    Quantity,
    RecheckResult,
    Rigor,
    Verdict,
    decide,
    recheck_outcome,
)

__all__ = [
    "ConfidenceInput",
    "FiltrationPairInput",
    "GraphInput",
    "LossBoundInput",
    "MultiscaleInput",
    "NoiseInput",
    "PerturbationInput",
    "SurgeryInput",
    "canonical_graph",
]

canonical_graph = tc.canonical_graph


def _attained(reading: str, measured: float, bound: float, band: float) -> str | None:
    if abs(bound - measured) > band:
        return None
    return (reading + " On this input the bound is attained (d_B = ||f - g||_inf within the band): the bar of the "
            "edge that changes most moves by exactly that much, which is the generic case for a small perturbation "
            "of a bare graph; the exact rational recheck then decides the verdict.")


# ------------------------------------------------------------------ PH.bottleneck

BOTTLENECK_LITERALS = (
    LiteralAssumption("same_complex", "f and g are defined on the same simplicial complex K",
                      "Patch-A step 1 (line 1926)"),
    LiteralAssumption("filtration_functions", "f and g are filtration functions: every simplex's value is at least "
                      "that of each of its faces", "Patch-A step 1 (line 1926)"),
)


def _proof_grade(decision: Decision, recheck: Any, *, rounded: bool = False) -> Decision:
    """A float HOLDS made exact where the rational matcher applies (small diagrams): a HOLDS of a claim
    about all inputs then rests on a proof-grade computation on this input. ``rounded``: the compared
    values were themselves computed in floating point (a smoothing), so the result is exact for them
    and verified-float for the operator (their rounding is ulps, far inside the slack)."""
    if decision.verdict is not Verdict.HOLDS or decision.rigor is Rigor.EXACT:
        return decision
    violated, rigor, _ = recheck_outcome(recheck())
    if violated is False:
        if rounded:
            return Decision(Verdict.HOLDS, Rigor.VERIFIED_FLOAT, decision.slack, f"{decision.reason}; holds in exact "
                            "rational arithmetic on the float smoothed values")
        return Decision(Verdict.HOLDS, rigor, decision.slack, f"{decision.reason}; holds in exact rational arithmetic")
    if violated is True:
        return Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, decision.slack,
                        f"{decision.reason}, but the exact recheck finds a violation")
    return decision


def _not_filtrations(err: Exception, extra: list[Any] | None = None) -> Evidence:
    la_same, la_filt = BOTTLENECK_LITERALS
    assumptions = [tc.checked(la_same, True, "one edge list for both"), tc.checked(la_filt, False, str(err))]
    assumptions += extra or []
    decision = decide(measured=None, bound=None, band=0.0, rigor=Rigor.EXACT, assumptions=assumptions)
    return Evidence(decision, None, None, (), tuple(assumptions))


def _filtration_assumptions(inp: FiltrationPairInput, ff: Any, gg: Any) -> list[Any]:
    la_same, la_filt = BOTTLENECK_LITERALS
    bad = 0
    for filt in (ff, gg):
        v = np.asarray(filt.vertex_values)
        ends = np.maximum(v[inp.edges[:, 0]], v[inp.edges[:, 1]]) if len(inp.edges) else np.zeros(0)
        bad += int(np.sum(np.asarray(filt.values) < ends))
    # a clique simplex takes the max of its edges: monotone by construction
    return [tc.checked(la_same, True, f"one edge list ({inp.edges.shape[0]} edges), convention {inp.convention!r}, "
                       f"complex {inp.complex!r} for both"),
            tc.checked(la_filt, bad == 0, "every edge value >= the values of its two vertices" if bad == 0 else
                       f"{bad} edge values below a vertex value")]



@certificates.register
class PHBottleneck(tc.TopologyClaim):
    id = "PH.bottleneck"
    source = "Patch-A step 1, thm:multiscale_stability"
    statement = ("for any two filtration functions f, g on the same simplicial complex K: "
                 "d_B(D_k(f), D_k(g)) <= ||f - g||_inf for every dimension k")
    reading = ("K is the graph (H0, H1) or its clique complex (H0..H_max_dim) with the vertex convention of "
               "the input; ||f - g||_inf is the sup over all simplices (edges and vertices; a clique simplex "
               "takes the max of its edges, which is 1-Lipschitz). Checked: max_k d_B(D_k(f), D_k(g)) <= "
               "||f - g||_inf, d_B exact (gudhi.hera, delta=0), infinite bars matched to infinite bars.")
    input_kind = "filtrations"
    units = "filtration units"
    for_all = True
    literal_assumptions = BOTTLENECK_LITERALS
    search_space = "pairs of filtrations of connected graphs of 1-8 nodes (onnverify.strategies.filtration_pairs)"

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.topology import bottleneck_by_dim, diagrams

        inp = tc.expect_input(input, FiltrationPairInput)
        try:
            ff, gg = tc.filtrations(inp.edges, inp.f, inp.g, inp.n_nodes, inp.convention)
        except InvalidValueError as err:  # an edge before its vertices: not a filtration of the complex
            return _not_filtrations(err)
        da = diagrams(ff, max_dim=inp.max_dim, complex=inp.complex)
        db = diagrams(gg, max_dim=inp.max_dim, complex=inp.complex)
        per_dim = bottleneck_by_dim(da, db)
        measured = float(per_dim.max())
        bound = ff.sup_distance(gg)
        band = tc.db_band(inp.f, inp.g)
        quantities = [Quantity(f"d_B(D_{k})", float(v), self.units, f"bottleneck distance in dimension {k}")
                      for k, v in enumerate(per_dim)]
        quantities += [
            Quantity("max_k d_B", measured, self.units, "the left side"),
            Quantity("||f - g||_inf", bound, self.units, "sup over edges and vertices"),
            Quantity("worst_case_ratio", 1.0, "1", "sup over all pairs of d_B / ||f - g||_inf (closed form: "
                     "attained by a constant shift of the edge values)"),
        ]

        def recheck() -> RecheckResult:
            exact = tc.exact_db(da, db)
            if exact is None:
                return None, Rigor.EXACT, tc.exact_db_too_large((da, db))
            return bool(exact > tc.exact_sup(ff, gg)), Rigor.EXACT

        assumptions = _filtration_assumptions(inp, ff, gg)
        decision = _proof_grade(decide(measured=measured, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                                       assumptions=assumptions, recheck=recheck, decisive_recheck=True), recheck)
        plot = tc.diagram_plot("persistence diagrams of f and g", [("D(f)", da), ("D(g)", db)])
        return Evidence(decision, bound, measured, tuple(quantities), tuple(assumptions), artifacts={"plots": [plot]},
                        reading=_attained(self.reading, measured, bound, band))

    def strategy(self) -> Any:
        return tc.pair_strategy()

    def canonical_input(self) -> FiltrationPairInput:
        from onnverify.topology import edge_filtration

        # f_t of the canonical scene; g: relations 2-3 and 5-3 weakened (values + 0.1). On the
        # bare graph under the "zero" convention a small perturbation moves some bar by exactly
        # ||f - g||_inf (the bound is tight, hence INCONCLUSIVE); on the clique complex a
        # triangle absorbs part of it.
        edges, states = tc.canonical_graph()
        f = edge_filtration(edges, states, alpha=1.0, beta=0.25)
        g = f.values.copy()
        g[[2, 7]] += 0.1
        return FiltrationPairInput(edges, 6, f.values, g, complex="clique")

    def from_user(self, scene: Any = None, design: Any = None) -> FiltrationPairInput | None:
        """The scene's filtration f_t (eq:filtration_function, alpha = beta = 1) and the same with the
        states perturbed by 1% of their spread (``_topology_common.perturbed_states``, seed 0)."""
        return tc.pair_from_scene(scene)


# ------------------------------------------------------------------ PH.multiscale


def _dilate(values: np.ndarray, sigma: float) -> np.ndarray:
    return (1.0 + sigma) * values


POINTWISE = ("shrink", "soft_threshold", "dilate")
_LIPSCHITZ = {"shrink": lambda s: 1.0 / (1.0 + s), "soft_threshold": lambda s: 1.0, "dilate": lambda s: 1.0 + s,
              "heat": lambda s: 1.0}
_FRAMEWORK = "Multi-Scale Filtration Framework"
MULTISCALE_LITERALS = (
    LiteralAssumption("pointwise", "f^(sigma)(e_ij) = Phi_sigma(f(e_ij)) with Phi_sigma: R -> R (edge by edge)",
                      f"{_FRAMEWORK}, Definition (Scale-Space Filtration), lines 2962-2964"),
    LiteralAssumption("identity_at_zero", "Phi_0 = Id", f"{_FRAMEWORK}, Properties of Smoothing Operators 1 (line 2994)"),
    LiteralAssumption("order_preserving", "f_1 <= f_2 => Phi_sigma(f_1) <= Phi_sigma(f_2)",
                      f"{_FRAMEWORK}, Properties 2 (line 2995)"),
    LiteralAssumption("lipschitz", "|Phi_sigma(x) - Phi_sigma(y)| <= |x - y|", f"{_FRAMEWORK}, Properties 3 (line 2996)"),
    LiteralAssumption("scale_monotone", "sigma_1 < sigma_2 => more smoothing at sigma_2",
                      f"{_FRAMEWORK}, Properties 4 (line 2997)"),
)


#: Up to this many edges PH.multiscale.heat checks order preservation on the dense kernels
#: exp(-sigma L_line) (``m x m``, ``O(m^3)`` each); above, exactly from the sign pattern of L_line.
HEAT_DENSE_MAX = 1500


def _phi(kind: str, values: np.ndarray, sigma: float, edges: np.ndarray) -> np.ndarray:
    from onnverify.topology import smooth

    return _dilate(values, sigma) if kind == "dilate" else smooth(values, sigma, kind=kind, edges=edges)


def _multiscale_assumptions(inp: MultiscaleInput) -> list[Any]:
    """The framework's properties, checked on the operator and on the input's own values and scales."""
    p = inp.pair
    la_pw, la_id, la_ord, la_lip, la_mono = MULTISCALE_LITERALS
    pointwise = inp.kind in POINTWISE
    x = np.sort(np.concatenate([p.f, p.g]))
    identity = bool(np.array_equal(_phi(inp.kind, p.f, 0.0, p.edges), p.f))
    scales = sorted(set(inp.scales))
    if pointwise:
        order = all(np.all(np.diff(_phi(inp.kind, x, s, p.edges)) >= 0) for s in scales)
        order_w = "Phi_sigma is non-decreasing on the input's sorted values at every scale"
        images = [np.abs(_phi(inp.kind, x, s, p.edges)) for s in scales]
        mono_w = "|Phi_sigma(x)| does not grow with sigma on the input's values (read: more smoothing = smaller values)"
    else:
        from onnverify.topology.multiscale import line_graph_laplacian

        lap = line_graph_laplacian(p.edges)
        if lap.shape[0] <= HEAT_DENSE_MAX:
            from scipy.linalg import expm

            dense = lap.toarray() if hasattr(lap, "toarray") else np.asarray(lap)
            order = all(np.all(expm(-s * dense) >= -1e-15) for s in scales)
            order_w = "the heat kernel exp(-sigma L_line) has entries >= 0 (order preserving as an operator)"
        else:
            # -L_line is a Metzler matrix (off-diagonal entries >= 0), so exp(-sigma L_line) >= 0 entrywise for
            # every sigma >= 0 (exp(-sigma L) = e^{-sigma c} exp(sigma (c I - L)), c I - L >= 0): decided exactly
            # on the sparse matrix's entries instead of forming m x m kernels
            off = lap.tocoo()
            metzler = bool(np.all(off.data[off.row != off.col] <= 0))
            order = metzler and all(s >= 0 for s in scales)
            order_w = ("the heat kernel exp(-sigma L_line) has entries >= 0 (order preserving as an operator): "
                       "L_line's off-diagonal entries are <= 0 and every sigma >= 0 (Metzler exponential, exact)")
        images = [np.array([np.ptp(_phi(inp.kind, p.f, s, p.edges))]) for s in scales]
        mono_w = "the spread max - min of Phi_sigma(f) does not grow with sigma"
    mono = all(np.all(b <= a + 1e-12 * max(1.0, float(np.abs(a).max(initial=0.0)))) for a, b in zip(images, images[1:]))
    lip = max((_LIPSCHITZ[inp.kind](s) for s in inp.scales), default=1.0)
    return [
        tc.checked(la_pw, pointwise, f"{inp.kind}: " + ("acts on each value alone" if pointwise else
                   "mixes neighbouring edges (line-graph heat kernel): the reading PH.multiscale.heat")),
        tc.checked(la_id, identity, f"Phi_0(f) {'=' if identity else '!='} f exactly"),
        tc.checked(la_ord, bool(order), order_w),
        tc.checked(la_lip, lip <= 1.0, f"{inp.kind}: Lipschitz constant max over the scales = {lip:g}", 1.0 - lip),
        tc.checked(la_mono, bool(mono), mono_w),
    ]


@certificates.register
class PHMultiscale(tc.TopologyClaim):
    id = "PH.multiscale"
    source = "thm:multiscale_stability, alg:multiscale_topology"
    statement = "sup_{sigma in Sigma} d_B(D(f_t^(sigma)), D(f_{t+delta}^(sigma))) <= ||f_t - f_{t+delta}||_inf"
    reading = ("f^(sigma)(e) = Phi_sigma(f(e)), the paper's pointwise smoothing: the input's 'shrink' x/(1 + sigma) or "
               "'soft_threshold' sign(x) max(|x| - sigma, 0) (onnverify.topology.smooth), or 'dilate' (1 + sigma) x, "
               "which is not 1-Lipschitz; the framework's four properties are checked on the operator and the "
               "input's values. D = the diagrams of the pair's complex (graph or clique complex); checked: max over "
               "the input's scales and dimensions of d_B <= the unsmoothed ||f - g||_inf, decided exactly (rational "
               "bottleneck matcher) where the float margin is inside the band. A smoothing that mixes edges (the "
               "line-graph heat kernel) is not the paper's Phi_sigma: it is the reading PH.multiscale.heat.")
    input_kind = "multiscale_filtrations"
    units = "filtration units"
    for_all = True
    input_cls = MultiscaleInput
    literal_assumptions = MULTISCALE_LITERALS
    search_space = ("filtration pairs of connected graphs of 1-8 nodes, 1-4 scales in [0, 3], pointwise 'shrink' or "
                    "'soft_threshold'")
    kinds: tuple[str, ...] = ("shrink", "soft_threshold")
    gate_pointwise = True

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.topology import bottleneck_by_dim, diagrams, from_values

        inp = tc.expect_input(input, MultiscaleInput)
        p = inp.pair
        try:
            ff, gg = tc.filtrations(p.edges, p.f, p.g, p.n_nodes, p.convention)
        except InvalidValueError as err:
            return _not_filtrations(err, extra=_multiscale_assumptions(inp))
        bound = ff.sup_distance(gg)
        literal = _multiscale_assumptions(inp)
        gate = literal if self.gate_pointwise else literal[1:]
        rows, smoothed, panels = [], [], []
        for s in inp.scales:
            fs, gs = _phi(inp.kind, p.f, s, p.edges), _phi(inp.kind, p.g, s, p.edges)
            a = diagrams(from_values(p.edges, fs, p.n_nodes, convention=p.convention), max_dim=p.max_dim,
                         complex=p.complex)
            b = diagrams(from_values(p.edges, gs, p.n_nodes, convention=p.convention), max_dim=p.max_dim,
                         complex=p.complex)
            rows.append((s, float(bottleneck_by_dim(a, b).max()), float(np.abs(fs - gs).max(initial=0.0))))
            smoothed.append((a, b))
            if len(panels) < 4:
                panels.append((f"D(f^({s:g}))", a))
        measured = max(r[1] for r in rows)
        lip = max((r[2] for r in rows), default=0.0)
        quantities = [Quantity(f"d_B at sigma={s:g}", d, self.units, "max over the dimensions") for s, d, _ in rows]
        quantities += [Quantity("sup_sigma d_B", measured, self.units, "the left side"),
                       Quantity("||f - g||_inf", bound, self.units, "unsmoothed"),
                       Quantity("sup_sigma ||Phi f - Phi g||_inf", lip, self.units, "smoothed"),
                       Quantity("worst_case_ratio", 1.0, "1", "sup over all pairs and 1-Lipschitz Phi of sup_sigma d_B / "
                                "||f - g||_inf (closed form: Phi_0 = Id and a constant shift attain it)")]

        def recheck() -> RecheckResult:
            exact = [tc.exact_db(a, b) for a, b in smoothed]
            if any(e is None for e in exact):
                return None, Rigor.EXACT, tc.exact_db_too_large(*smoothed)
            return bool(max(exact) > tc.exact_sup(ff, gg)), Rigor.EXACT

        band = tc.db_band(p.f, p.g) * 4
        decision = _proof_grade(decide(measured=measured, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                                       assumptions=gate, recheck=recheck, decisive_recheck=True), recheck,
                                rounded=any(s != 0 for s in inp.scales))
        if decision.verdict is Verdict.ASSUMPTIONS_UNMET and literal[0].holds is False and self.gate_pointwise:
            decision = Decision(decision.verdict, decision.rigor, None, decision.reason + " (checked as the reading "
                                "PH.multiscale.heat)")
        plot = tc.diagram_plot(f"diagrams of Phi_sigma(f), {inp.kind}", panels)
        series = {"type": "series", "title": "bottleneck distance per scale", "x": [r[0] for r in rows],
                  "ys": {"d_B": [r[1] for r in rows], "||f - g||_inf": [bound] * len(rows)},
                  "xlabel": "sigma", "ylabel": "d_B"}
        return Evidence(decision, bound, measured, tuple(quantities), tuple(literal),
                        artifacts={"plots": [plot, series]}, reading=_attained(self.reading, measured, bound, band))

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        return st.builds(MultiscaleInput, tc.pair_strategy(),
                         st.lists(st.floats(0, 3, allow_nan=False), min_size=1, max_size=4),
                         st.sampled_from(list(self.kinds)))

    def canonical_input(self) -> MultiscaleInput:
        """PH.bottleneck's pair, soft-thresholded (the paper's pointwise Phi_sigma) at sigma in (0, 0.25, 0.5, 1)."""
        return MultiscaleInput(PHBottleneck().canonical_input(), (0.0, 0.25, 0.5, 1.0), "soft_threshold")

    def from_user(self, scene: Any = None, design: Any = None) -> MultiscaleInput | None:
        """As PH.bottleneck's, soft-thresholded at sigma in (0, 0.25, 0.5, 1) times the spread of f."""
        pair = tc.pair_from_scene(scene)
        if pair is None:
            return None
        spread = float(np.ptp(pair.f)) if pair.f.size else 0.0
        return MultiscaleInput(pair, tuple(c * (spread or 1.0) for c in (0.0, 0.25, 0.5, 1.0)), "soft_threshold")


@certificates.register
class PHMultiscaleHeat(PHMultiscale):
    id = "PH.multiscale.heat"
    source = "thm:multiscale_stability (with a smoothing that mixes edges)"
    statement = ("sup_sigma d_B(D(H_sigma f_t), D(H_sigma f_{t+delta})) <= ||f_t - f_{t+delta}||_inf for the line-graph "
                 "heat kernel H_sigma = exp(-sigma L_line)")
    reading = ("the line-graph heat kernel in place of the paper's pointwise Phi_sigma: H_sigma is row-stochastic with "
               "entries >= 0, so it is 1-Lipschitz in the sup norm and order preserving (checked), and bottleneck "
               "stability applies at each scale; otherwise as PH.multiscale.")
    reading_of = "PH.multiscale"
    relaxes = ("pointwise",)
    relaxation = ("Phi_sigma acts on each edge's value alone (lines 2962-2964); the heat kernel averages neighbouring edges, "
                  "which keeps the 1-Lipschitz property the proof uses but is not the paper's operator")
    search_space = "filtration pairs of connected graphs of 1-8 nodes, 1-4 scales in [0, 3], the line-graph heat kernel"
    kinds = ("heat",)
    gate_pointwise = False

    def canonical_input(self) -> MultiscaleInput:
        return MultiscaleInput(PHBottleneck().canonical_input(), (0.0, 0.5, 1.0, 2.0), "heat")

    def from_user(self, scene: Any = None, design: Any = None) -> MultiscaleInput | None:
        """As PH.bottleneck's, smoothed by the line-graph heat kernel at sigma in (0, 0.5, 1, 2)."""
        pair = tc.pair_from_scene(scene)
        return None if pair is None else MultiscaleInput(pair, (0.0, 0.5, 1.0, 2.0), "heat")


# ------------------------------------------------------------------ PH.loss_bound


def _arb_nonneg_sqrt_upper(x: Any) -> Any:
    import flint

    up = x.upper()
    return flint.arb(0) if not (up > 0) else up.sqrt()


LOSS_LITERALS = (
    LiteralAssumption("typical_graph", "a typical graph of 10-50 nodes (the range the constants are stated for)",
                      "eq:ph_bound (line 1699)"),
    LiteralAssumption("positive_weights", "w(v_i) and w(e_ij) are positive weights", "eq:forman_ricci (line 193)"),
    LiteralAssumption("same_graph", "G_C(t) and G_C(t+delta) share their vertices and edges; f_t, f_t+delta from "
                      "eq:filtration_function", "Patch-A, Theorem (line 1916)"),
)


@certificates.register
class PHLossBound(tc.TopologyClaim):
    id = "PH.loss_bound"
    source = "Patch-A conclusion, eq:ph_bound"
    statement = ("d_PH(G_C(t), G_C(t+delta)) <= C1 sqrt(L_ricci-internal) + C2 L_context, with C1, C2 in [0.5, 2] "
                 "for typical graphs of 10-50 nodes")
    reading = ("d_PH = max_k d_B(D_k(f_t), D_k(f_{t+delta})) on the graph (H0, H1, vertex convention 'zero'), f from "
               "eq:filtration_function with the states at t and t+delta; L_ricci-internal = sum_e (Ric_F(e) - mean)^2 "
               "and L_context = ||C x - tau||^2 (Patch-A step 6) of the scene at t. eq:context_loss defines "
               "L_context through itself, so the Patch-A form is used. C1, C2: as given by the input, else "
               "quantified over the paper's range [0.5, 2]: REFUTED only when the bound fails for every admissible "
               "pair, i.e. at the largest right side C1 = C2 = 2; HOLDS only when it holds for every pair, i.e. at "
               "C1 = C2 = 0.5; otherwise INCONCLUSIVE with the tightest constants. Dimensionally inconsistent: the "
               "right side adds curvature units to squared constraint units, the left side is in filtration units, "
               "and neither term sees the state change S(t) -> S(t+delta), which drives d_PH.")
    input_kind = "scene_pair"
    units = "filtration units"
    input_cls = LossBoundInput
    for_all = True
    literal_assumptions = LOSS_LITERALS
    search_space = ("rings of 10-14 nodes at unit weights and connected graphs of 10-14 nodes (unit or random "
                    "weights), states moved by up to 2 along one axis, one cycle-sum constraint with tau = C x or 0")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import flint

        from onnverify.topology import diagrams, edge_filtration, ph_distance, ricci_internal_loss

        inp = tc.expect_input(input, LossBoundInput)
        kw = dict(alpha=inp.alpha, beta=inp.beta, edge_weight=inp.edge_weight, node_weight=inp.node_weight,
                  n_nodes=inp.n_nodes)
        ft, ft2 = edge_filtration(inp.edges, inp.states_t, **kw), edge_filtration(inp.edges, inp.states_t2, **kw)
        da, db = diagrams(ft), diagrams(ft2)
        d_ph = ph_distance(da, db)
        l_ri = ricci_internal_loss(ft.curvature)
        resid = inp.C @ inp.x - inp.tau
        l_ctx = float(resid @ resid)
        a, b = math.sqrt(l_ri), l_ctx
        given = inp.C1 is not None and inp.C2 is not None
        c1, c2 = (inp.C1, inp.C2) if given else (2.0, 2.0)
        bound = c1 * a + c2 * b
        la_typ, la_pos, la_same = LOSS_LITERALS
        we = np.ones(len(inp.edges)) if inp.edge_weight is None else inp.edge_weight
        wv = np.ones(inp.n_nodes) if inp.node_weight is None else inp.node_weight
        positive = bool(np.all(we > 0) and np.all(wv > 0))
        assumptions = [tc.checked(la_typ, 10 <= inp.n_nodes <= 50, f"{inp.n_nodes} nodes"),
                       tc.checked(la_pos, positive, "every weight > 0" if positive else "a weight <= 0"),
                       tc.checked(la_same, True, f"one edge list ({len(inp.edges)} edges), states at t and t+delta "
                                  f"on the same {inp.n_nodes} vertices")]
        inf = float("inf")
        quantities = [
            Quantity("d_PH", d_ph, self.units, "max_k d_B between the diagrams at t and t+delta"),
            Quantity("L_ricci-internal", l_ri, "curvature^2", "at t"),
            Quantity("sqrt(L_ricci-internal)", a, "curvature", "at t"),
            Quantity("L_context", l_ctx, "constraint^2", "||C x - tau||^2 at t"),
            Quantity("C1", c1, "1", "as given" if given else "largest in the stated range"),
            Quantity("C2", c2, "1", "as given" if given else "largest in the stated range"),
            Quantity("right side", bound, self.units, "C1 sqrt(L_ricci-internal) + C2 L_context"),
            Quantity("right side at C1 = C2 = 0.5", 0.5 * (a + b), self.units, "smallest in the stated range"),
            Quantity("tightest common C (C1 = C2)", d_ph / (a + b) if a + b > 0 else (0.0 if d_ph == 0 else inf), "1",
                     "d_PH / (sqrt(L_ri) + L_context)"),
            Quantity("tightest C1 with C2 = 2", max(0.0, (d_ph - 2 * b) / a) if a > 0 else
                     (0.0 if d_ph <= 2 * b else inf), "1", ""),
            Quantity("tightest C2 with C1 = 2", max(0.0, (d_ph - 2 * a) / b) if b > 0 else
                     (0.0 if d_ph <= 2 * a else inf), "1", ""),
            Quantity("||f_t - f_t+delta||_inf", ft.sup_distance(ft2), self.units,
                     "the bound of the stability theorem, which does hold"),
        ]

        def recheck() -> tuple[bool | None, Rigor]:
            exact = tc.exact_db(da, db)
            if exact is None:
                return None, Rigor.VERIFIED_FLOAT  # a diagram over the rational matcher's budget: no recheck here
            we = np.ones(len(inp.edges)) if inp.edge_weight is None else inp.edge_weight
            wv = np.ones(inp.n_nodes) if inp.node_weight is None else inp.node_weight
            with flint.ctx.workprec(128):
                ric = tc.arb_forman(inp.edges, we, wv, inp.n_nodes)
                mean = sum(ric, tc.arb_of(0.0)) / len(ric) if ric else tc.arb_of(0.0)
                l_ri_ball = sum(((r - mean) ** 2 for r in ric), tc.arb_of(0.0))
                res = [sum((Fraction(c) * Fraction(x) for c, x in zip(row, inp.x.tolist())), Fraction(0)) - Fraction(t)
                       for row, t in zip(inp.C.tolist(), inp.tau.tolist())]
                l_ctx_exact = tc.arb_of(sum((r * r for r in res), Fraction(0)))
                rhs_up = tc.arb_of(c1) * _arb_nonneg_sqrt_upper(l_ri_ball) + tc.arb_of(c2) * l_ctx_exact
                err = (tc.max_error(ft.values, tc.arb_filtration(inp.edges, inp.states_t, ric, inp.alpha, inp.beta))
                       + tc.max_error(ft2.values, tc.arb_filtration(inp.edges, inp.states_t2, ric_t2(), inp.alpha,
                                                                     inp.beta)))
                # d_B is 1-Lipschitz in the filtration (stability), so the true d_PH >= exact d_B of the
                # float filtrations minus their enclosure errors.
                lower = tc.arb_of(exact) - err
                return bool(lower > rhs_up), Rigor.VERIFIED_FLOAT

        def ric_t2() -> list[Any]:
            we = np.ones(len(inp.edges)) if inp.edge_weight is None else inp.edge_weight
            wv = np.ones(inp.n_nodes) if inp.node_weight is None else inp.node_weight
            return tc.arb_forman(inp.edges, we, wv, inp.n_nodes)

        band = band_for(tolerance, d_ph, bound)
        points = max((len(x) for x in (*da, *db)), default=0)
        decision = decide(measured=d_ph, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck,
                          no_recheck=f"no exact recheck: a diagram has {points} points, over the rational matcher's "
                                     f"budget of {tc.EXACT_MAX_POINTS}")
        tight = d_ph / (a + b) if a + b > 0 else (0.0 if d_ph == 0 else inf)
        if given:
            constants = (FreeConstant("C1", "user", c1, "1", "C1 > 0"), FreeConstant("C2", "user", c2, "1", "C2 > 0"))
        else:
            text = (f"REFUTED for C1 = C2 < {tight:.6g}, HOLDS above" if 0.5 < tight <= 2 else
                    "REFUTED for every C1, C2 in [0.5, 2]" if tight > 2 else "HOLDS for every C1, C2 in [0.5, 2]")
            constants = tuple(FreeConstant(c, "quantified", 2.0, "1", "[0.5, 2] (eq:ph_bound: 'empirically in the "
                                           "range [0.5, 2]')", verdict_as_function=text, threshold=tight)
                              for c in ("C1", "C2"))
            if decision.verdict is Verdict.HOLDS:
                low = decide(measured=d_ph, bound=0.5 * (a + b), sense="<=", band=band, rigor=Rigor.NUMERICAL,
                             assumptions=assumptions)
                if low.verdict is not Verdict.HOLDS:
                    decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, decision.slack,
                                        f"holds at C1 = C2 = 2 but not at C1 = C2 = 0.5: {text}; the paper fixes "
                                        "no value in [0.5, 2]")
            elif decision.verdict is Verdict.REFUTED:
                decision = Decision(decision.verdict, decision.rigor, decision.slack,
                                    f"{decision.reason}, at C1 = C2 = 2, the largest right side in [0.5, 2]: fails for "
                                    "every admissible pair")
        plot = tc.diagram_plot("diagrams at t and t+delta", [("D(f_t)", da), ("D(f_t+delta)", db)])
        return Evidence(decision, bound, d_ph, tuple(quantities), tuple(assumptions), artifacts={"plots": [plot]},
                        constants=constants)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        @st.composite
        def build(draw: Any) -> LossBoundInput:
            # unit weights (Ric_F from degrees: often nearly uniform) and tau = C x (L_context = 0) give the
            # right side little to work with; the states move by up to 2
            shift = draw(st.floats(-2.0, 2.0, allow_nan=False))
            if draw(st.booleans()):
                # a ring at unit weights: Ric_F = 0 on every edge, so L_ricci-internal = 0 (a regular scene graph)
                n = draw(st.integers(10, 14))
                edges = np.array([[k, (k + 1) % n] for k in range(n)])
                angle = 2 * np.pi * np.arange(n) / n
                states = np.column_stack([np.cos(angle), np.sin(angle)])
                we = wv = None
            else:
                g = draw(ost.connected_weighted_graphs(min_nodes=10, max_nodes=14, weighted=draw(st.booleans())))
                n, edges, states, we, wv = g.n_nodes, g.edges, g.states, g.edge_weights, g.node_weights
            m = len(edges)
            x = np.array(draw(st.lists(st.floats(-1, 1, allow_nan=False), min_size=m, max_size=m)))
            c = np.ones((1, m))
            tau = c @ x if draw(st.booleans()) else np.zeros(1)
            return LossBoundInput(edges, n, states, states + shift * np.eye(n, states.shape[1]), c, tau, x, we, wv)

        return build()

    def canonical_input(self) -> LossBoundInput:
        """A ring of 10 objects (unit weights: Ric_F = 0 on every edge, so L_ricci-internal = 0), the cycle
        constraint satisfied (x = 0, tau = 0: L_context = 0), and one object moved by 0.05 between t and
        t + delta: the right side is 0 for every C1, C2 while d_PH > 0."""
        n = 10
        edges = np.array([[k, (k + 1) % n] for k in range(n)])
        angle = 2 * np.pi * np.arange(n) / n
        s_t = np.column_stack([np.cos(angle), np.sin(angle)])
        s_t2 = s_t.copy()
        s_t2[0] *= 1.05
        return LossBoundInput(edges, n, s_t, s_t2, np.ones((1, n)), [0.0], np.zeros(n))

    def from_user(self, scene: Any = None, design: Any = None) -> LossBoundInput | None:
        """The scene at t, and at t + delta the same scene with its states perturbed by 1% of their
        spread (``perturbed_states``, seed 0); C, tau, x_hat of the scene."""
        if scene is None or getattr(scene, "C", None) is None or getattr(scene, "x_hat", None) is None:
            return None
        s = np.asarray(scene.states, dtype=float)
        return LossBoundInput(np.asarray(scene.edges), int(scene.n_nodes), s, perturbed_states(s), scene.C,
                              np.asarray(scene.tau, dtype=float), np.asarray(scene.x_hat, dtype=float),
                              getattr(scene, "edge_weights", None), getattr(scene, "node_weights", None))



# The other topology claims live in private modules of this package (one concept each); importing
# them here registers them whenever this module is loaded by the registry.
from certificates.catalog import _topology_graph, _topology_probability  # noqa: E402,F401
