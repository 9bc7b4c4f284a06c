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
from collections.abc import Mapping
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.claim import Claim, Evidence, band_for, tolerance_value
from certificates.claims import _topology_common as tc
from certificates.claims._topology_common import (
    ConfidenceInput,
    FiltrationPairInput,
    GraphInput,
    LossBoundInput,
    MultiscaleInput,
    NoiseInput,
    PerturbationInput,
    SurgeryInput,
)
from certificates.core import Assumption, Decision, Quantity, Rigor, Verdict, decide
from certificates.errors import ClaimInputError

__all__ = [
    "ConfidenceInput",
    "FiltrationPairInput",
    "GraphInput",
    "LossBoundInput",
    "MultiscaleInput",
    "NoiseInput",
    "PerturbationInput",
    "SurgeryInput",
]

_EPS = float(np.finfo(float).eps)
_EXACT_MAX_POINTS = 80  # the rational matcher is O(k^2) candidates x Hopcroft-Karp


def _expect(inp: Any, cls: type) -> Any:
    if not isinstance(inp, cls):
        raise ClaimInputError(f"input: expected a {cls.__name__}, got {type(inp).__name__}", field="input")
    return inp


class _TopologyClaim(Claim):
    input_cls: type = FiltrationPairInput

    def encode(self, input: Any) -> dict[str, Any]:
        return tc.encode(_expect(input, self.input_cls))

    def decode(self, data: Mapping[str, Any]) -> Any:
        return tc.decode(data)


# ------------------------------------------------------------------ diagrams and exact rechecks


def _filtrations(edges: np.ndarray, f: np.ndarray, g: np.ndarray, n: int, convention: str) -> tuple[Any, Any]:
    from onnverify.topology import from_values

    return (from_values(edges, f, n, convention=convention), from_values(edges, g, n, convention=convention))


def _exact_sup(ff: Any, gg: Any) -> Fraction:
    """``||f - g||_inf`` over edges and vertices, exactly (float values are dyadic rationals)."""
    pairs = list(zip(ff.values.tolist(), gg.values.tolist())) + list(zip(ff.vertex_values.tolist(),
                                                                         gg.vertex_values.tolist()))
    return max((abs(Fraction(a) - Fraction(b)) for a, b in pairs), default=Fraction(0))


def _exact_db(da: Any, db: Any) -> Fraction | float | None:
    """``max_k d_B`` in rational arithmetic, or None when a diagram is too large to match exactly."""
    from onnverify.topology import bottleneck_exact

    if any(len(x) > _EXACT_MAX_POINTS for x in (*da, *db)):
        return None
    return max((bottleneck_exact(a, b) for a, b in zip(da, db)), default=Fraction(0))


def _db_band(*values: np.ndarray) -> float:
    # Diagram coordinates are copies of input values; hera's matching adds a few ulps of the
    # values' magnitude (measured: within 1 ulp of the rational matcher). 64 ulps of the scale.
    scale = max([1.0, *(float(np.abs(v).max()) for v in values if np.size(v))])
    return 64 * _EPS * scale


def _diagram_plot(title: str, panels: list[tuple[str, Any]]) -> dict[str, Any]:
    return {"type": "diagrams", "title": title, "panels": [tc.diagram_panel(t, d) for t, d in panels]}


def _pair_strategy(max_nodes: int = 8) -> Any:
    from onnverify import strategies as ost

    return ost.filtration_pairs(ost.connected_weighted_graphs(max_nodes=max_nodes, weighted=False)).map(
        lambda p: FiltrationPairInput(p[0].edges, p[0].n_nodes, p[0].values, p[1].values))


def _canonical_graph() -> tuple[np.ndarray, np.ndarray]:
    """A small scene graph: a table (0) with five objects, two cycles, one square with a late diagonal."""
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2], [3, 4], [4, 5], [5, 3], [1, 5]])
    states = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 2.0], [0.6, 2.0]])
    return edges, states


def _pair_from_scene(scene: Any) -> FiltrationPairInput | None:
    from onnverify.topology import edge_filtration

    if scene is None or getattr(scene, "states", None) is None:
        return None
    f = edge_filtration(scene)
    s2 = tc.perturbed_states(np.asarray(scene.states, dtype=float))
    g = edge_filtration(scene, s2)
    return FiltrationPairInput(f.edges, f.n_nodes, f.values, g.values)


# ------------------------------------------------------------------ PH.bottleneck


@certificates.register
class PHBottleneck(_TopologyClaim):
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
    assumption_statements = ("f and g are filtrations of the same complex (same edges, same vertex convention)",)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.topology import bottleneck_by_dim, diagrams

        inp = _expect(input, FiltrationPairInput)
        ff, gg = _filtrations(inp.edges, inp.f, inp.g, inp.n_nodes, inp.convention)
        da = diagrams(ff, max_dim=inp.max_dim, complex=inp.complex)
        db = diagrams(gg, max_dim=inp.max_dim, complex=inp.complex)
        per_dim = bottleneck_by_dim(da, db)
        measured = float(per_dim.max())
        bound = ff.sup_distance(gg)
        band = _db_band(inp.f, inp.g)
        quantities = [Quantity(f"d_B(D_{k})", float(v), self.units, f"bottleneck distance in dimension {k}")
                      for k, v in enumerate(per_dim)]
        quantities += [
            Quantity("max_k d_B", measured, self.units, "the left side"),
            Quantity("||f - g||_inf", bound, self.units, "sup over edges and vertices"),
            Quantity("worst_case_ratio", 1.0, "1", "sup over all pairs of d_B / ||f - g||_inf (closed form: "
                     "attained by a constant shift of the edge values)"),
        ]

        def recheck() -> tuple[bool | None, Rigor]:
            exact = _exact_db(da, db)
            if exact is None:
                return None, Rigor.EXACT
            return bool(exact > _exact_sup(ff, gg)), Rigor.EXACT

        same = Assumption("same_complex", self.assumption_statements[0], True,
                          f"{inp.edges.shape[0]} edges, convention {inp.convention!r}, complex {inp.complex!r}")
        decision = decide(measured=measured, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=[same], recheck=recheck)
        plot = _diagram_plot("persistence diagrams of f and g", [("D(f)", da), ("D(g)", db)])
        return Evidence(decision, bound, measured, tuple(quantities), (same,), artifacts={"plots": [plot]})

    def strategy(self) -> Any:
        return _pair_strategy()

    def canonical_input(self) -> FiltrationPairInput:
        from onnverify.topology import edge_filtration

        # f_t of the canonical scene; g: relations 2-3 and 5-3 weakened (values + 0.1). On the
        # bare graph under the "zero" convention a small perturbation moves some bar by exactly
        # ||f - g||_inf (the bound is tight, hence INCONCLUSIVE); on the clique complex a
        # triangle absorbs part of it.
        edges, states = _canonical_graph()
        f = edge_filtration(edges, states, alpha=1.0, beta=0.25)
        g = f.values.copy()
        g[[2, 7]] += 0.1
        return FiltrationPairInput(edges, 6, f.values, g, complex="clique")

    def from_user(self, scene: Any = None, design: Any = None) -> FiltrationPairInput | None:
        """The scene's filtration f_t (eq:filtration_function, alpha = beta = 1) and the same with the
        states perturbed by 1% of their spread (``_topology_common.perturbed_states``, seed 0)."""
        return _pair_from_scene(scene)


# ------------------------------------------------------------------ PH.multiscale


def _dilate(values: np.ndarray, sigma: float) -> np.ndarray:
    return (1.0 + sigma) * values


@certificates.register
class PHMultiscale(_TopologyClaim):
    id = "PH.multiscale"
    source = "thm:multiscale_stability, alg:multiscale_topology"
    statement = "sup_{sigma in Sigma} d_B(D(f_t^(sigma)), D(f_{t+delta}^(sigma))) <= ||f_t - f_{t+delta}||_inf"
    reading = ("f^(sigma) = Phi_sigma(f) for the input's smoothing operator ('shrink', 'soft_threshold', 'heat' "
               "of onnverify.topology.smooth, or 'dilate' Phi_sigma(x) = (1 + sigma) x, which is not 1-Lipschitz); "
               "D = the diagrams of the pair's complex (graph or clique complex); checked: max over the input's scales and dimensions of d_B <= the "
               "unsmoothed ||f - g||_inf.")
    input_kind = "multiscale_filtrations"
    units = "filtration units"
    for_all = True
    input_cls = MultiscaleInput
    assumption_statements = ("every Phi_sigma is 1-Lipschitz in the sup norm",)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.topology import bottleneck_by_dim, diagrams, from_values, smooth

        inp = _expect(input, MultiscaleInput)
        p = inp.pair
        ff, gg = _filtrations(p.edges, p.f, p.g, p.n_nodes, p.convention)
        bound = ff.sup_distance(gg)
        rows, smoothed, panels = [], [], []
        for s in inp.scales:
            if inp.kind == "dilate":
                fs, gs = _dilate(p.f, s), _dilate(p.g, s)
            else:
                fs, gs = smooth(p.f, s, kind=inp.kind, edges=p.edges), smooth(p.g, s, kind=inp.kind, edges=p.edges)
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
        if inp.kind == "dilate":
            lip_ok = all(s == 0 for s in inp.scales) or bound == 0
            witness = f"dilate: Lipschitz constant 1 + max sigma = {1 + max(inp.scales):g}"
        else:
            lip_ok = lip <= bound + _db_band(p.f, p.g)
            witness = f"{inp.kind}: 1-Lipschitz by construction; measured max ||Phi f - Phi g|| = {lip:.6g} <= {bound:.6g}"
        lipschitz = Assumption("lipschitz", self.assumption_statements[0], bool(lip_ok), witness)
        quantities = [Quantity(f"d_B at sigma={s:g}", d, self.units, "max over H0, H1") for s, d, _ in rows]
        quantities += [Quantity("sup_sigma d_B", measured, self.units, "the left side"),
                       Quantity("||f - g||_inf", bound, self.units, "unsmoothed"),
                       Quantity("sup_sigma ||Phi f - Phi g||_inf", lip, self.units, "smoothed")]

        def recheck() -> tuple[bool | None, Rigor]:
            exact = [_exact_db(a, b) for a, b in smoothed]
            if any(e is None for e in exact):
                return None, Rigor.EXACT
            return bool(max(exact) > _exact_sup(ff, gg)), Rigor.EXACT

        decision = decide(measured=measured, bound=bound, sense="<=", band=_db_band(p.f, p.g) * 4,
                          rigor=Rigor.NUMERICAL, assumptions=[lipschitz], recheck=recheck)
        plot = _diagram_plot(f"diagrams of Phi_sigma(f), {inp.kind}", panels)
        series = {"type": "series", "title": "bottleneck distance per scale", "x": [r[0] for r in rows],
                  "ys": {"d_B": [r[1] for r in rows], "||f - g||_inf": [bound] * len(rows)},
                  "xlabel": "sigma", "ylabel": "d_B"}
        return Evidence(decision, bound, measured, tuple(quantities), (lipschitz,),
                        artifacts={"plots": [plot, series]})

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        return st.builds(MultiscaleInput, _pair_strategy(),
                         st.lists(st.floats(0, 3, allow_nan=False), min_size=1, max_size=4),
                         st.sampled_from(["shrink", "soft_threshold", "heat"]))

    def canonical_input(self) -> MultiscaleInput:
        return MultiscaleInput(PHBottleneck().canonical_input(), (0.0, 0.5, 1.0, 2.0), "heat")

    def from_user(self, scene: Any = None, design: Any = None) -> MultiscaleInput | None:
        """As PH.bottleneck's, smoothed by the line-graph heat kernel at sigma in (0, 0.5, 1, 2)."""
        pair = _pair_from_scene(scene)
        return None if pair is None else MultiscaleInput(pair, (0.0, 0.5, 1.0, 2.0), "heat")


# ------------------------------------------------------------------ FR.unit_weights


def _exact_forman_unit(edges: np.ndarray, we: np.ndarray, wv: np.ndarray) -> list[Fraction]:
    """eq:forman_ricci as written, in rationals, for weights whose products are perfect squares
    (here: all 1, so every sqrt(w_e w_k) is 1 exactly)."""
    incident: dict[int, list[int]] = {}
    for k, (i, j) in enumerate(edges.tolist()):
        incident.setdefault(i, []).append(k)
        incident.setdefault(j, []).append(k)
    w = [Fraction(x) for x in we]
    v = [Fraction(x) for x in wv]
    out = []
    for k, (i, j) in enumerate(edges.tolist()):
        total = (v[i] + v[j]) / w[k]
        for end in (i, j):
            for l in incident[end]:
                if l != k:
                    prod = w[k] * w[l]
                    root = Fraction(math.isqrt(prod.numerator), math.isqrt(prod.denominator))
                    if root * root != prod:
                        raise ArithmeticError("sqrt(w_e w_k) is irrational: no exact rational evaluation")
                    total -= v[end] / root
        out.append(w[k] * total)
    return out


@certificates.register
class FRUnitWeights(_TopologyClaim):
    id = "FR.unit_weights"
    source = "eq:forman_ricci"
    statement = "with all weights 1, Ric_F(e_ij) = 4 - deg(i) - deg(j)"
    reading = ("eq:forman_ricci evaluated edge by edge, as written, in exact rational arithmetic (at unit weights "
               "every sqrt(w(e) w(e_k)) is 1), compared with 4 - deg(i) - deg(j); the vectorized float "
               "implementation (onnverify.topology.forman_ricci) is compared too. Algebraically "
               "Ric_F = 2 - (deg(i) - 1) - (deg(j) - 1), so the identity holds on every simple graph.")
    input_kind = "graph"
    units = "1"
    for_all = True
    input_cls = GraphInput
    assumption_statements = ("all edge and vertex weights are 1",)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.topology import forman_ricci

        inp = _expect(input, GraphInput)
        m, n = inp.edges.shape[0], inp.n_nodes
        we = np.ones(m) if inp.edge_weight is None else inp.edge_weight
        wv = np.ones(n) if inp.node_weight is None else inp.node_weight
        unit = bool(np.all(we == 1.0) and np.all(wv == 1.0))
        bad = int(np.sum(we != 1.0) + np.sum(wv != 1.0))
        assumption = Assumption("unit_weights", self.assumption_statements[0], unit,
                                "all weights are 1" if unit else f"{bad} weights differ from 1")
        deg = np.bincount(inp.edges.ravel(), minlength=n)
        rhs = 4 - deg[inp.edges[:, 0]] - deg[inp.edges[:, 1]]
        ric_float = forman_ricci(inp.edges, we, wv, n_nodes=n)
        float_gap = float(np.abs(ric_float - rhs).max(initial=0.0))
        quantities = [Quantity("max |Ric_F(float) - (4 - deg_i - deg_j)|", float_gap, "1", "vectorized float code"),
                      Quantity("closed_form_residual", 0.0, "1",
                               "Ric_F - (4 - deg_i - deg_j) = 0 identically at unit weights (algebra)")]
        if not unit:
            decision = decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.EXACT,
                              assumptions=[assumption])
            return Evidence(decision, 0.0, None, tuple(quantities), (assumption,))
        exact = _exact_forman_unit(inp.edges, we, wv)
        gap = max((abs(r - int(d)) for r, d in zip(exact, rhs)), default=Fraction(0))
        quantities.insert(0, Quantity("max |Ric_F(exact) - (4 - deg_i - deg_j)|", float(gap), "1",
                                      "eq:forman_ricci in rationals"))
        # The measured gap is exact, so no band and no float rigor: exact on this input.
        decision = decide(measured=float(gap), bound=0.0, sense="==", band=0.0, rigor=Rigor.EXACT,
                          assumptions=[assumption], recheck=lambda: (gap != 0, Rigor.EXACT))
        return Evidence(decision, 0.0, float(gap), tuple(quantities), (assumption,))

    def strategy(self) -> Any:
        from onnverify import strategies as ost

        return ost.connected_weighted_graphs(max_nodes=12, weighted=False).map(
            lambda g: GraphInput(g.edges, g.n_nodes))

    def canonical_input(self) -> GraphInput:
        return GraphInput(_canonical_graph()[0], 6)

    def from_user(self, scene: Any = None, design: Any = None) -> GraphInput | None:
        """The scene's graph at unit weights (the identity is a statement about unit weights)."""
        if scene is None or not hasattr(scene, "edges"):
            return None
        return GraphInput(np.asarray(scene.edges), int(scene.n_nodes))


# ------------------------------------------------------------------ PH.confidence_constants


def _confidence_evidence(inp: ConfidenceInput, arguments: list[Fraction], label: str) -> Evidence:
    import flint

    half_unit = Fraction(1, 2 * 10 ** inp.decimals)
    quantities, gaps = [], []
    for lvl, arg, stated in zip(inp.levels, arguments, inp.stated):
        value = math.sqrt(2 * math.log(float(arg)))
        alpha = 1 - lvl
        quantities += [
            Quantity(f"sqrt(2 ln {float(arg):g})", value, "L_c sigma", f"{label} at confidence {lvl:g}"),
            Quantity(f"stated at {lvl:g}", float(Fraction(stated)), "L_c sigma", "the paper's decimal"),
            Quantity(f"sqrt(2 ln(2/alpha)) at {lvl:g}", math.sqrt(2 * math.log(2 / alpha)), "L_c sigma",
                     "two-sided: 2 exp(-x^2/2) = alpha, the theorem's factor 2"),
            Quantity(f"sqrt(2 ln(1/alpha)) at {lvl:g}", math.sqrt(2 * math.log(1 / alpha)), "L_c sigma",
                     "one-sided: exp(-x^2/2) = alpha, without the factor 2"),
        ]
        gaps.append(abs(value - float(Fraction(stated))))
    measured = max(gaps)
    bound = float(half_unit)

    def recheck() -> tuple[bool | None, Rigor]:
        confirmed = False
        for arg, stated in zip(arguments, inp.stated):
            with flint.ctx.workprec(200):
                v = (2 * tc.arb_of(arg).log()).sqrt()
                gap = abs(v - tc.arb_of(stated))
                if gap > tc.arb_of(half_unit):
                    confirmed = True
                elif not (gap <= tc.arb_of(half_unit)):
                    return None, Rigor.EXACT
        return confirmed, Rigor.EXACT

    # Only rounding of two or three floats stands between ``measured`` and the truth.
    decision = decide(measured=measured, bound=bound, sense="<=", band=64 * _EPS * 4, rigor=Rigor.VERIFIED_FLOAT,
                      recheck=recheck)
    return Evidence(decision, bound, measured, tuple(quantities),
                    units="L_c sigma (|computed - stated|, bound: half a unit of the last stated decimal)")


@certificates.register
class PHConfidenceConstants(_TopologyClaim):
    id = "PH.confidence_constants"
    source = "Probabilistic PH Stability, step 5"
    statement = "eps_0.95 = L_c sigma sqrt(2 ln 40) ~= 2.45 L_c sigma; eps_0.99 = L_c sigma sqrt(2 ln 200) ~= 3.03 L_c sigma"
    reading = ("the arithmetic: |sqrt(2 ln a) - stated| <= half a unit of the stated last decimal (0.005), for each "
               "(a, stated) as written; evaluated in ball arithmetic. The arguments 40 = 2/0.05 and 200 = 2/0.01 "
               "are those of the two-sided bound 2 exp(-eps^2/(2 L_c^2 sigma^2)); the stated decimals 2.45 and 3.03 "
               "are sqrt(2 ln 20) and sqrt(2 ln 100), the one-sided values without the factor 2.")
    input_kind = "confidence_constants"
    units = "L_c sigma"
    input_cls = ConfidenceInput

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = _expect(input, ConfidenceInput)
        return _confidence_evidence(inp, [Fraction(a) for a in inp.log_arguments], "as written")

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        return st.builds(lambda a, s: ConfidenceInput((0.95,), (str(a),), (f"{s:.2f}",)),
                         st.integers(2, 1000), st.floats(0.5, 4.0))

    def canonical_input(self) -> ConfidenceInput:
        return ConfidenceInput()


@certificates.register
class PHConfidenceConstantsCorrected(PHConfidenceConstants):
    id = "PH.confidence_constants.corrected"
    statement = "eps_{1-alpha} = L_c sigma sqrt(2 ln(2/alpha)): 2.72 L_c sigma at 95%, 3.26 L_c sigma at 99%"
    reading = ("the corrected decimals of the two-sided bound: |sqrt(2 ln(2/alpha)) - stated| <= 0.005 with "
               "alpha = 1 - level (the log arguments of the input are ignored: they are 2/alpha)")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = _expect(input, ConfidenceInput)
        args = [Fraction(2) / (1 - Fraction(str(lv))) for lv in inp.levels]
        return _confidence_evidence(inp, args, "2/alpha")

    def canonical_input(self) -> ConfidenceInput:
        return ConfidenceInput(stated=("2.72", "3.26"))


# ------------------------------------------------------------------ PH.loss_bound


def _arb_nonneg_sqrt_upper(x: Any) -> Any:
    import flint

    up = x.upper()
    return flint.arb(0) if not (up > 0) else up.sqrt()


@certificates.register
class PHLossBound(_TopologyClaim):
    id = "PH.loss_bound"
    source = "Patch-A conclusion, eq:ph_bound"
    statement = ("d_PH(G_C(t), G_C(t+delta)) <= C1 sqrt(L_ricci-internal) + C2 L_context, with C1, C2 in [0.5, 2] "
                 "for typical graphs of 10-50 nodes")
    reading = ("d_PH = max_k d_B(D_k(f_t), D_k(f_{t+delta})) on the graph (H0, H1, vertex convention 'zero'), f from "
               "eq:filtration_function with the states at t and t+delta; L_ricci-internal = sum_e (Ric_F(e) - mean)^2 "
               "and L_context = ||C x - tau||^2 (Patch-A step 6) of the scene at t. eq:context_loss defines "
               "L_context through itself, so the Patch-A form is used. With C1, C2 in the input they are checked "
               "as given; without, the existential reading 'some C1, C2 in [0.5, 2]' is checked, i.e. with the "
               "largest right side C1 = C2 = 2; the tightest constants are reported. Dimensionally the right side "
               "adds curvature units to squared constraint units and neither term sees the state change S(t) -> "
               "S(t+delta), which drives d_PH.")
    input_kind = "scene_pair"
    units = "filtration units"
    input_cls = LossBoundInput

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import flint

        from onnverify.topology import diagrams, edge_filtration, ph_distance, ricci_internal_loss

        inp = _expect(input, LossBoundInput)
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
            exact = _exact_db(da, db)
            if exact is None:
                return None, Rigor.VERIFIED_FLOAT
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
                if lower > rhs_up:
                    return True, Rigor.VERIFIED_FLOAT
            return None, Rigor.VERIFIED_FLOAT

        def ric_t2() -> list[Any]:
            we = np.ones(len(inp.edges)) if inp.edge_weight is None else inp.edge_weight
            wv = np.ones(inp.n_nodes) if inp.node_weight is None else inp.node_weight
            return tc.arb_forman(inp.edges, we, wv, inp.n_nodes)

        band = band_for(tolerance, d_ph, bound)
        decision = decide(measured=d_ph, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL, recheck=recheck)
        plot = _diagram_plot("diagrams at t and t+delta", [("D(f_t)", da), ("D(f_t+delta)", db)])
        return Evidence(decision, bound, d_ph, tuple(quantities), artifacts={"plots": [plot]})

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        @st.composite
        def build(draw: Any) -> LossBoundInput:
            g = draw(ost.connected_weighted_graphs(min_nodes=3, max_nodes=9))
            shift = draw(st.floats(-0.2, 0.2, allow_nan=False))
            x = np.array(draw(st.lists(st.floats(-1, 1, allow_nan=False), min_size=g.n_edges, max_size=g.n_edges)))
            return LossBoundInput(g.edges, g.n_nodes, g.states, g.states + shift * np.eye(g.n_nodes, g.states.shape[1]),
                                  np.ones((1, g.n_edges)), [0.0], x, g.edge_weights, g.node_weights)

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
        return LossBoundInput(np.asarray(scene.edges), int(scene.n_nodes), s, tc.perturbed_states(s), scene.C,
                              np.asarray(scene.tau, dtype=float), np.asarray(scene.x_hat, dtype=float),
                              getattr(scene, "edge_weights", None), getattr(scene, "node_weights", None))


# ------------------------------------------------------------------ PH.probabilistic


@certificates.register
class PHProbabilistic(_TopologyClaim):
    id = "PH.probabilistic"
    source = "thm:probabilistic_ph_stability, Probabilistic PH Stability"
    statement = "P(d_PH(G_C(t), G_C(t+delta)) > eps) <= 2 exp(-eps^2 / (2 L_c^2 sigma^2)) under sub-Gaussian filtration perturbations"
    reading = ("g = max(f + xi, 0) with xi i.i.d. N(0, sigma^2) per edge (so xi_t = ||f - g||_inf is sub-Gaussian "
               "with parameter sigma^2 about its mean, by Gaussian concentration of a 1-Lipschitz function); "
               "d_PH = max_k d_B on the graph's H0, H1 (convention 'zero'); P estimated by Monte Carlo "
               "(n_samples, seed) and compared with the bound of the 'Complete Proof' (which drops E[xi_t], "
               "'typically ~ 0'). The band is the Hoeffding half-width at confidence 1 - 1e-3; a violation is "
               "confirmed when the Clopper-Pearson lower bound at confidence 1 - 1e-6 exceeds the bound. "
               "The theorem's form with E[xi_t] is reported as a quantity (and checked as PH.probabilistic.corrected). "
               "L_c defaults to 1, the tightest constant valid for every perturbation (bottleneck stability, "
               "attained by a shift).")
    input_kind = "noise_model"
    units = "probability"
    input_cls = NoiseInput
    assumption_statements = ("xi_t = ||f_t - f_t+delta||_inf is sub-Gaussian with parameter sigma^2",
                             "d_PH <= L_c xi_t (bottleneck stability with constant L_c)")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from scipy.stats import beta as beta_dist

        from onnverify.topology import diagrams, from_values, ph_distance

        inp = _expect(input, NoiseInput)
        for name in ("sigma", "eps", "L_c"):
            if not (math.isfinite(getattr(inp, name)) and getattr(inp, name) > 0):
                raise ClaimInputError(f"{name}={getattr(inp, name)!r}: expected a finite number > 0", field=name)
        if inp.n_samples < 10:
            raise ClaimInputError(f"n_samples={inp.n_samples}: expected at least 10", field="n_samples")
        f = from_values(inp.edges, inp.f, inp.n_nodes)
        df = diagrams(f)
        rng = np.random.default_rng(inp.seed)
        m, n_s = inp.edges.shape[0], inp.n_samples
        d = np.empty(n_s)
        xi = np.empty(n_s)
        for k in range(n_s):
            g = np.maximum(inp.f + rng.normal(0.0, inp.sigma, m), 0.0)
            d[k] = ph_distance(df, diagrams(from_values(inp.edges, g, inp.n_nodes)))
            xi[k] = float(np.abs(g - inp.f).max(initial=0.0))
        hits = int(np.sum(d > inp.eps))
        p_hat = hits / n_s
        mean_xi = float(xi.mean())
        bound, bound_text = self._bound(inp, mean_xi, n_s)
        band = math.sqrt(math.log(2 / 1e-3) / (2 * n_s))
        lo = float(beta_dist.ppf(5e-4, hits, n_s - hits + 1)) if hits else 0.0
        hi = float(beta_dist.ppf(1 - 5e-4, hits + 1, n_s - hits)) if hits < n_s else 1.0
        shifted = inp.eps - inp.L_c * mean_xi
        thm_bound = 2.0 * math.exp(-shifted ** 2 / (2 * inp.L_c ** 2 * inp.sigma ** 2)) if shifted > 0 else 2.0
        ratio = float(np.max(np.where(xi > 0, d / np.where(xi > 0, xi, 1.0), 0.0)))
        quantities = [
            Quantity("P_hat(d_PH > eps)", p_hat, "probability", f"{hits} of {n_s} samples"),
            Quantity("Clopper-Pearson 99.9% lower", lo, "probability", ""),
            Quantity("Clopper-Pearson 99.9% upper", hi, "probability", ""),
            Quantity("claimed bound", bound, "probability", bound_text),
            Quantity("E[xi_t] (sample mean)", mean_xi, "filtration units", "the proof sets it to ~0"),
            Quantity("theorem bound with E[xi_t]", thm_bound, "probability",
                     "2 exp(-(eps - L_c E[xi])^2 / (2 L_c^2 sigma^2)) (2 when eps <= L_c E[xi])"),
            Quantity("max d_PH / xi_t", ratio, "1", "measured stability constant (<= 1 by the stability theorem)"),
            Quantity("mean d_PH", float(d.mean()), "filtration units", ""),
        ]
        assumptions = (
            Assumption("sub_gaussian", self.assumption_statements[0], True,
                       "xi_t is a 1-Lipschitz function of i.i.d. N(0, sigma^2) noise (max of |clip|): Gaussian "
                       "concentration gives P(xi - E xi > u) <= exp(-u^2 / (2 sigma^2))"),
            Assumption("stability_constant", self.assumption_statements[1], bool(ratio <= inp.L_c + 1e-12),
                       f"max d_PH / xi_t = {ratio:.6g} <= L_c = {inp.L_c:g}", inp.L_c - ratio),
        ) + self._extra_assumptions(inp, mean_xi, n_s)

        def recheck() -> tuple[bool | None, Rigor]:
            strict_lo = float(beta_dist.ppf(1e-6, hits, n_s - hits + 1)) if hits else 0.0
            return (True if strict_lo > bound else None), Rigor.EMPIRICAL

        decision = decide(measured=p_hat, bound=bound, sense="<=", band=band, rigor=Rigor.EMPIRICAL,
                          assumptions=assumptions, recheck=recheck)
        grid = np.linspace(0.0, max(3 * inp.eps, float(d.max(initial=0.0))), 40)
        plot = {"type": "series", "title": "tail of d_PH against the claimed bound", "x": grid.tolist(),
                "ys": {"P_hat(d_PH > e)": [float(np.mean(d > e)) for e in grid],
                       "2 exp(-e^2/(2 L_c^2 sigma^2))": [min(2.0, 2 * math.exp(-e ** 2 / (2 * inp.L_c ** 2 * inp.sigma ** 2)))
                                                          for e in grid]},
                "xlabel": "e", "ylabel": "probability"}
        return Evidence(decision, bound, p_hat, tuple(quantities), assumptions, artifacts={"plots": [plot]})

    def _extra_assumptions(self, inp: NoiseInput, mean_xi: float, n_samples: int) -> tuple[Assumption, ...]:
        return ()

    def _bound(self, inp: NoiseInput, mean_xi: float, n_samples: int) -> tuple[float, str]:
        return 2.0 * math.exp(-inp.eps ** 2 / (2 * inp.L_c ** 2 * inp.sigma ** 2)), "2 exp(-eps^2 / (2 L_c^2 sigma^2))"

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        return st.builds(
            lambda g, s, k: NoiseInput(g.edges, g.n_nodes, 1.0 + 0.1 * np.arange(g.n_edges) / max(g.n_edges, 1), s,
                                       k * s, n_samples=200),
            ost.connected_weighted_graphs(max_nodes=10, weighted=False), st.floats(0.01, 0.2), st.floats(0.5, 4.0))

    def canonical_input(self) -> NoiseInput:
        """A chain of 31 equally spaced objects (30 relations, 'typical graphs of 10-50 nodes'), every
        filtration value 1, noise sigma = 0.05, eps = 2 sigma, L_c = 1 (the stability constant). All H0
        bars die at 1, so d_PH is the largest of the 30 perturbations, whose mean is far from 0."""
        m = 30
        edges = np.array([[k, k + 1] for k in range(m)])
        return NoiseInput(edges, m + 1, np.ones(m), 0.05, 0.1, 1.0, 1000, 0)

    def from_user(self, scene: Any = None, design: Any = None) -> NoiseInput | None:
        """The scene's f_t (alpha = beta = 1), sigma = 5% of its mean value, eps = 2 sigma, 500 samples."""
        from onnverify.topology import edge_filtration

        if scene is None or getattr(scene, "states", None) is None:
            return None
        f = edge_filtration(scene)
        sigma = 0.05 * float(f.values.mean()) if f.values.size and f.values.mean() > 0 else 0.05
        return NoiseInput(f.edges, f.n_nodes, f.values, sigma, 2 * sigma, 1.0, 500, 0)


# ------------------------------------------------------------------ NS.surgery


def _dense_laplacian(edges: np.ndarray, w: np.ndarray, n: int) -> np.ndarray:
    """Exactly symmetric dense Laplacian (weights may be 0: an absent edge)."""
    lap = np.zeros((n, n))
    for (i, j), x in zip(edges.tolist(), w.tolist()):
        lap[i, i] += x
        lap[j, j] += x
        lap[i, j] -= x
        lap[j, i] -= x
    return lap


def _persistent_cycles(edges: np.ndarray, states: np.ndarray, we: np.ndarray, wv: np.ndarray, n: int,
                       inp: SurgeryInput) -> tuple[int, np.ndarray, Any]:
    from onnverify.topology import diagrams, edge_filtration

    f = edge_filtration(edges, states, alpha=inp.alpha, beta=inp.beta, edge_weight=we, node_weight=wv, n_nodes=n)
    dg = diagrams(f, complex="clique", max_dim=1)
    pers = dg[1][:, 1] - dg[1][:, 0]
    return int(np.sum(pers >= inp.eps_neck)), pers, (f, dg)


_ORDER = {Verdict.REFUTED: 0, Verdict.INCONCLUSIVE: 1, Verdict.HOLDS: 2}


@certificates.register
class NSSurgery(_TopologyClaim):
    id = "NS.surgery"
    source = "thm:neck_surgery, alg:neck_surgery"
    statement = ("neck surgery terminates and (1) does not increase L_ricci-internal, (2) does not decrease "
                 "lambda_2, (3) keeps every cycle with pers >= eps_neck")
    reading = ("onnverify.topology.neck_surgery with its documented choices (clique complex to dimension 2, one "
               "highest-|Ric| edge cut per validated cycle, E_new empty, optional L-BFGS-B re-weighting). "
               "(1) L_ri(G') <= L_ri(G); (2) lambda_2 of the weighted Laplacian of G' >= that of G; (3) the number "
               "of H1 bars of the clique complex with persistence >= eps_neck (infinite ones included) does not "
               "drop. Each is decided separately; the certificate's verdict is the worst of the three (REFUTED > "
               "INCONCLUSIVE > HOLDS), and its numbers are those of that property. Termination is by "
               "construction (one pass over finitely many bars).")
    input_kind = "surgery"
    units = "see property"
    for_all = True
    input_cls = SurgeryInput
    assumption_statements = ("the surgery changes the graph (at least one validated neck was cut)",)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import flint

        from certificates import exact
        from onnverify.topology import algebraic_connectivity, neck_surgery

        inp = _expect(input, SurgeryInput)
        n = inp.n_nodes
        we = np.ones(len(inp.edges)) if inp.edge_weight is None else inp.edge_weight
        wv = np.ones(n) if inp.node_weight is None else inp.node_weight
        r = neck_surgery(inp.edges, inp.states, eps_neck=inp.eps_neck, alpha=inp.alpha, beta=inp.beta,
                         edge_weight=we, node_weight=wv, n_nodes=n, reweight=inp.reweight)
        changed = Assumption("changed", self.assumption_statements[0], bool(r.removed),
                             f"{len(r.cycles)} short-lived cycles, {sum(c.validated for c in r.cycles)} validated, "
                             f"{len(r.removed)} edges cut" if r.removed else
                             "no validated neck: G' = G and the three properties hold with equality")
        lam_old = algebraic_connectivity(inp.edges, we, n_nodes=n)
        lam_new = algebraic_connectivity(r.edges, r.edge_weights, n_nodes=n)
        c_old, p_old, (f_old, d_old) = _persistent_cycles(inp.edges, inp.states, we, wv, n, inp)
        c_new, p_new, (f_new, d_new) = _persistent_cycles(r.edges, inp.states, r.edge_weights, wv, n, inp)
        quantities = [
            Quantity("L_ricci-internal before", r.loss_before, "curvature^2", ""),
            Quantity("L_ricci-internal after", r.loss_after, "curvature^2", ""),
            Quantity("lambda_2 before", lam_old, "weight", "algebraic connectivity"),
            Quantity("lambda_2 after", lam_new, "weight", ""),
            Quantity("persistent cycles before", float(c_old), "count", "H1 bars with pers >= eps_neck"),
            Quantity("persistent cycles after", float(c_new), "count", ""),
            Quantity("short-lived cycles", float(len(r.cycles)), "count", "0 < pers < eps_neck"),
            Quantity("validated", float(sum(c.validated for c in r.cycles)), "count", "phase 2"),
            Quantity("edges cut", float(len(r.removed)), "count", "phase 3"),
            Quantity("validation threshold", r.threshold, "curvature", "mean Ric + 2 std Ric"),
        ]

        def recheck_loss() -> tuple[bool | None, Rigor]:
            with flint.ctx.workprec(128):  # eq:forman_ricci edge by edge in balls
                def loss(edges: np.ndarray, w: np.ndarray) -> Any:
                    ric = tc.arb_forman(edges, w, wv, n)
                    mean = sum(ric, tc.arb_of(0.0)) / max(len(ric), 1)
                    return sum(((x - mean) ** 2 for x in ric), tc.arb_of(0.0))

                old, new = loss(inp.edges, we), loss(r.edges, r.edge_weights)
                if new > old:
                    return True, Rigor.EXACT
                return (False if new <= old else None), Rigor.EXACT

        def recheck_lambda() -> tuple[bool | None, Rigor]:
            # lambda_2(L) > t  <=>  L + (t + 1) 11'/n - t I is positive definite (the ones vector gets
            # eigenvalue 1, the others lambda_i - t); decided exactly for a rational t between the two.
            if n < 2:
                return None, Rigor.EXACT
            t = (Fraction(lam_new) + Fraction(lam_old)) / 2
            shift = np.full((n, n), (t + 1) / n, dtype=object) - np.diag([t] * n).astype(object)

            def above(lap: np.ndarray) -> bool:
                return exact.is_positive_definite(exact.to_fractions(lap) + shift)

            old_above = above(_dense_laplacian(inp.edges, we, n))
            new_above = above(_dense_laplacian(r.edges, r.edge_weights, n))
            if old_above and not new_above:
                return True, Rigor.EXACT  # lambda_2(G') <= t < lambda_2(G)
            return None, Rigor.EXACT

        def recheck_cycles() -> tuple[bool | None, Rigor]:
            # Counts are robust when every bar's persistence is farther than twice the enclosure error of
            # the filtration values from eps_neck (each bar moves by at most that error in each coordinate).
            with flint.ctx.workprec(128):
                errs = []
                for f, edges, w in ((f_old, inp.edges, we), (f_new, r.edges, r.edge_weights)):
                    ric = tc.arb_forman(edges, w, wv, n)
                    errs.append(float(tc.max_error(f.values, tc.arb_filtration(edges, inp.states, ric, inp.alpha,
                                                                                inp.beta)).upper()))
            margin = min([abs(p - inp.eps_neck) for p in (*p_old, *p_new) if np.isfinite(p)] + [inp.eps_neck],
                         default=inp.eps_neck)
            robust = margin > 2 * max(errs) * (1 + 1e-12)
            return (True if robust else None), Rigor.VERIFIED_FLOAT

        parts = [
            ("L_ricci-internal", decide(measured=r.loss_after, bound=r.loss_before, sense="<=",
                                        band=band_for(tolerance, r.loss_before), rigor=Rigor.NUMERICAL,
                                        assumptions=[changed], recheck=recheck_loss),
             r.loss_after, r.loss_before, "curvature^2"),
            ("lambda_2", decide(measured=lam_new, bound=lam_old, sense=">=", band=band_for(tolerance, lam_old),
                                rigor=Rigor.NUMERICAL, assumptions=[changed], recheck=recheck_lambda),
             lam_new, lam_old, "weight"),
            # integer counts: c_new >= c_old  <=>  c_new >= c_old - 1/2, decided outside a band of 1/4
            ("persistent cycles", decide(measured=float(c_new), bound=c_old - 0.5, sense=">=", band=0.25,
                                         rigor=Rigor.NUMERICAL, assumptions=[changed], recheck=recheck_cycles),
             float(c_new), float(c_old), "count"),
        ]
        if not r.removed:
            name, decision, measured, bound, unit = parts[0]
        else:
            name, decision, measured, bound, unit = min(parts, key=lambda p: _ORDER[p[1].verdict])
        summary = "; ".join(f"({k + 1}) {p[0]}: {p[1].verdict}" for k, p in enumerate(parts))
        decision = Decision(decision.verdict, decision.rigor, decision.slack,
                            f"{name}: {decision.reason} [{summary}]")
        plot = _diagram_plot("clique-complex diagrams before and after surgery", [("G", d_old), ("G'", d_new)])
        return Evidence(decision, bound, measured, tuple(quantities), (changed,), units=unit,
                        artifacts={"plots": [plot]})

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        return st.builds(lambda g, e: SurgeryInput(g.edges, g.n_nodes, g.states, e, g.edge_weights, g.node_weights,
                                                   beta=0.2),
                         ost.connected_weighted_graphs(min_nodes=4, max_nodes=8, max_extra_edges=12),
                         st.floats(0.1, 2.0))

    def canonical_input(self) -> SurgeryInput:
        """The canonical scene graph (a square with a late diagonal, two triangles), eps_neck = 1."""
        edges, states = _canonical_graph()
        return SurgeryInput(edges, 6, states, 1.0, beta=0.25)

    def from_user(self, scene: Any = None, design: Any = None) -> SurgeryInput | None:
        """The scene with eps_neck = 25% of the spread of its filtration f_t (alpha = beta = 1)."""
        from onnverify.topology import edge_filtration

        if scene is None or getattr(scene, "states", None) is None:
            return None
        f = edge_filtration(scene)
        spread = float(np.ptp(f.values)) if f.values.size else 0.0
        return SurgeryInput(np.asarray(scene.edges), int(scene.n_nodes), np.asarray(scene.states, dtype=float),
                            0.25 * spread if spread > 0 else 1.0, getattr(scene, "edge_weights", None),
                            getattr(scene, "node_weights", None))


# ------------------------------------------------------------------ SP.weyl


class _WeylBase(_TopologyClaim):
    input_kind = "edge_perturbation"
    units = "eigenvalue units"
    for_all = True
    input_cls = PerturbationInput

    def _bound(self, eps: float, norm_max: float, d_lap: float) -> float:
        return eps * norm_max

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import flint

        from certificates import exact

        inp = _expect(input, PerturbationInput)
        for name in ("weight", "weight_new"):
            w = getattr(inp, name)
            if not np.all(np.isfinite(w)) or np.any(w < 0):
                raise ClaimInputError(f"{name}: expected finite weights >= 0 (0 = absent edge)", field=name)
        n = inp.n_nodes
        lap, lap_t = _dense_laplacian(inp.edges, inp.weight, n), _dense_laplacian(inp.edges, inp.weight_new, n)
        ev, ev_t = np.linalg.eigvalsh(lap), np.linalg.eigvalsh(lap_t)
        d_lam = float(np.abs(ev_t - ev).max(initial=0.0))
        n_l, n_lt = float(np.abs(ev).max(initial=0.0)), float(np.abs(ev_t).max(initial=0.0))
        d_lap = float(np.abs(np.linalg.eigvalsh(lap_t - lap)).max(initial=0.0))
        dw = inp.weight_new - inp.weight
        norm_max = max(n_l, n_lt)
        eps = {"laplacian_2": d_lap, "relative": d_lap / norm_max if norm_max > 0 else 0.0,
               "weights_inf": float(np.abs(dw).max(initial=0.0)), "weights_2": float(np.linalg.norm(dw))}[inp.norm]
        bound = self._bound(eps, norm_max, d_lap)
        quantities = [
            Quantity("max_i |lambda_i(L~) - lambda_i(L)|", d_lam, self.units, ""),
            Quantity("||L||_2", n_l, self.units, ""), Quantity("||L~||_2", n_lt, self.units, ""),
            Quantity("||L~ - L||_2", d_lap, self.units, "Weyl's bound: |Delta lambda_i| <= ||L~ - L||_2"),
            Quantity("eps", eps, "1" if inp.norm == "relative" else self.units, f"reading {inp.norm!r}"),
            Quantity("claimed bound", bound, self.units, "eps max(||L||, ||L~||)"),
            Quantity("max ||Delta w||_inf", float(np.abs(dw).max(initial=0.0)), "weight", ""),
        ]
        # LAPACK's symmetric eigensolver is backward stable: each eigenvalue within ~ n u ||L||.
        band = 32 * max(n, 1) * _EPS * max(1.0, norm_max, d_lap)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.errors import ExactArithmeticError

            diff = lap_t - lap
            if any(Fraction(a) - Fraction(b) != Fraction(c) for a, b, c in zip(lap_t.ravel().tolist(),
                                                                                  lap.ravel().tolist(),
                                                                                  diff.ravel().tolist())):
                return None, Rigor.EXACT  # the float difference is not the exact one
            try:
                ea, eb = exact.eigvalsh(lap), exact.eigvalsh(lap_t)
            except ExactArithmeticError:
                return None, Rigor.EXACT
            with flint.ctx.workprec(128):
                def top(values: Any) -> Any:
                    return max(values, key=lambda x: float(x.mid()), default=tc.arb_of(0.0))

                upper_only = False
                try:
                    d_lap_b = top([abs(x) for x in exact.eigvalsh(diff)])
                except ExactArithmeticError:
                    upper_only = inp.norm in ("laplacian_2", "relative") or self.id.endswith("corrected")
                    # clustered eigenvalues (a low-rank change): ||dL||_2 <= max row sum, exactly; an upper
                    # bound only, which is the direction a confirmed violation needs
                    fr = exact.to_fractions(diff)
                    d_lap_b = tc.arb_of(max((sum(abs(x) for x in row) for row in fr), default=Fraction(0)))
                lhs = top([abs(b - a) for a, b in zip(ea, eb)])
                nmax = top([abs(x) for x in (*ea, *eb)])
                dw_exact = [abs(Fraction(b) - Fraction(a)) for a, b in zip(inp.weight.tolist(), inp.weight_new.tolist())]
                eps_b = {"laplacian_2": d_lap_b, "relative": d_lap_b / nmax if nmax > 0 else tc.arb_of(0.0),
                         "weights_inf": tc.arb_of(max(dw_exact, default=Fraction(0))),
                         "weights_2": tc.arb_of(sum((x * x for x in dw_exact), Fraction(0))).sqrt()}[inp.norm]
                rhs = self._bound(eps_b, nmax, d_lap_b)
                if lhs > rhs:
                    return True, Rigor.EXACT
                return (False if lhs <= rhs and not upper_only else None), Rigor.EXACT

        decision = decide(measured=d_lam, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL, recheck=recheck)
        plot = {"type": "series", "title": "Laplacian spectrum before and after", "x": list(range(1, n + 1)),
                "ys": {"lambda_i(L)": ev.tolist(), "lambda_i(L~)": ev_t.tolist()}, "xlabel": "i",
                "ylabel": "eigenvalue"}
        return Evidence(decision, bound, d_lam, tuple(quantities), artifacts={"plots": [plot]})

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        @st.composite
        def build(draw: Any) -> PerturbationInput:
            g = draw(ost.connected_weighted_graphs(max_nodes=8, min_weight=0.05, max_weight=2.0))
            scale = draw(st.lists(st.floats(0.5, 1.5), min_size=g.n_edges, max_size=g.n_edges))
            return PerturbationInput(g.edges, g.n_nodes, g.edge_weights, g.edge_weights * np.array(scale))

        return build()

    def canonical_input(self) -> PerturbationInput:
        """A 4-object ring with similarity weights 1/16 .. 3/32 (||L|| < 1), one relation strengthened from
        3/32 to 5/32 (dyadic weights: the Laplacian difference is exact in floating point)."""
        edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0]])
        w = np.array([0.0625, 0.09375, 0.078125, 0.0625])
        w2 = w.copy()
        w2[1] = 0.15625
        return PerturbationInput(edges, 4, w, w2)

    def from_user(self, scene: Any = None, design: Any = None) -> PerturbationInput | None:
        """The scene's edge weights, and the same with the heaviest relation's weight raised by 10%."""
        if scene is None or not hasattr(scene, "edges"):
            return None
        e = np.asarray(scene.edges)
        w = np.ones(len(e)) if getattr(scene, "edge_weights", None) is None else np.asarray(scene.edge_weights, float)
        w2 = w.copy()
        if w2.size:
            w2[int(np.argmax(w2))] *= 1.1
        return PerturbationInput(e, int(scene.n_nodes), w, w2)


@certificates.register
class SPWeyl(_WeylBase):
    id = "SP.weyl"
    source = "thm:spectral_stability"
    statement = "edge perturbations Delta E with ||Delta E|| <= eps satisfy |lambda_i(L~) - lambda_i(L)| <= eps max(||L||, ||L~||)"
    reading = ("L, L~ the weighted combinatorial Laplacians before and after (same vertex set; a weight 0 is an "
               "absent edge); ||.|| the spectral norm; ||Delta E|| read as the input says: 'laplacian_2' (default) "
               "eps = ||L~ - L||_2, 'relative' eps = ||L~ - L||_2 / max(||L||, ||L~||) (then the claim is exactly "
               "Weyl's inequality), or the inf / 2 norm of the weight change. Checked: max_i |Delta lambda_i| <= "
               "eps max(||L||, ||L~||). Under an absolute reading the two sides scale differently (weights x c: "
               "left x c, right x c^2), so it fails on every graph once the weights are small enough.")


@certificates.register
class SPWeylCorrected(_WeylBase):
    id = "SP.weyl.corrected"
    source = "thm:spectral_stability (Weyl's inequality)"
    statement = "|lambda_i(L~) - lambda_i(L)| <= ||L~ - L||_2"
    reading = "Weyl's inequality for the symmetric Laplacians: max_i |Delta lambda_i| <= ||L~ - L||_2 (no normalization)"

    def _bound(self, eps: float, norm_max: float, d_lap: float) -> float:
        return d_lap


@certificates.register
class PHProbabilisticCorrected(PHProbabilistic):
    id = "PH.probabilistic.corrected"
    source = "thm:probabilistic_ph_stability (with E[xi_t] kept)"
    statement = "P(d_PH > eps) <= exp(-(eps - L_c E[xi_t])^2 / (2 L_c^2 sigma^2)) for eps > L_c E[xi_t], xi_t = ||f_t - f_t+delta||_inf"
    reading = ("the same Monte Carlo as PH.probabilistic against the bound that keeps E[xi_t] (one-sided Gaussian "
               "concentration of the 1-Lipschitz xi_t, so no factor 2 is needed). E[xi_t] is replaced by its "
               "upper confidence bound mean + sigma sqrt(2 ln(1e3) / n_samples) (the sample mean of sigma^2-"
               "sub-Gaussian draws), which only enlarges the bound; eps <= L_c E[xi_t] is ASSUMPTIONS_UNMET.")

    def _e_up(self, inp: NoiseInput, mean_xi: float, n_samples: int) -> float:
        return mean_xi + inp.sigma * math.sqrt(2 * math.log(1e3) / n_samples)

    def _extra_assumptions(self, inp: NoiseInput, mean_xi: float, n_samples: int) -> tuple[Assumption, ...]:
        e_up = self._e_up(inp, mean_xi, n_samples)
        return (Assumption("eps_above_mean", "eps > L_c E[xi_t]", inp.eps > inp.L_c * e_up,
                           f"eps = {inp.eps:g}, L_c E[xi_t] <= {inp.L_c * e_up:.4g} (upper confidence bound)",
                           inp.eps - inp.L_c * e_up),)

    def _bound(self, inp: NoiseInput, mean_xi: float, n_samples: int) -> tuple[float, str]:
        e_up = self._e_up(inp, mean_xi, n_samples) + inp.sigma * math.sqrt(2 * math.log(1e3) / n_samples)
        gap = inp.eps - inp.L_c * e_up
        if gap <= 0:
            return 1.0, f"1 (eps <= L_c E[xi] = {inp.L_c * e_up:.4g}: no information)"
        return (math.exp(-gap ** 2 / (2 * inp.L_c ** 2 * inp.sigma ** 2)),
                f"exp(-(eps - L_c E[xi])^2 / (2 L_c^2 sigma^2)), E[xi] <= {e_up:.4g}")

    def canonical_input(self) -> NoiseInput:
        """PH.probabilistic's chain of 30 equal bars with eps = 4 sigma = 0.2 (above L_c E[xi_t] ~ 0.12)."""
        base = PHProbabilistic().canonical_input()
        return NoiseInput(base.edges, base.n_nodes, base.f, base.sigma, 0.2, base.L_c, base.n_samples, base.seed)
