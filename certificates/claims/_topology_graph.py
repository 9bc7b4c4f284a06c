"""Graph claims of the topology section: the unit-weight Forman-Ricci identity (eq:forman_ricci),
neck surgery (thm:neck_surgery) and spectral stability (thm:spectral_stability).
Registered through certificates.claims.topology."""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.claim import Evidence, band_for
from certificates.claims import _topology_common as tc
from certificates.claims._topology_inputs import GraphInput, PerturbationInput, SurgeryInput
from certificates.core import Assumption, Decision, Quantity, Rigor, Verdict, decide
from certificates.errors import ClaimInputError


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
class FRUnitWeights(tc.TopologyClaim):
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

        inp = tc.expect_input(input, GraphInput)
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
        return GraphInput(tc.canonical_graph()[0], 6)

    def from_user(self, scene: Any = None, design: Any = None) -> GraphInput | None:
        """The scene's graph at unit weights (the identity is a statement about unit weights)."""
        if scene is None or not hasattr(scene, "edges"):
            return None
        return GraphInput(np.asarray(scene.edges), int(scene.n_nodes))


# ------------------------------------------------------------------ NS.surgery


def _persistent_cycles(edges: np.ndarray, states: np.ndarray, we: np.ndarray, wv: np.ndarray, n: int,
                       inp: SurgeryInput) -> tuple[int, np.ndarray, Any]:
    from onnverify.topology import diagrams, edge_filtration

    f = edge_filtration(edges, states, alpha=inp.alpha, beta=inp.beta, edge_weight=we, node_weight=wv, n_nodes=n)
    dg = diagrams(f, complex="clique", max_dim=1)
    pers = dg[1][:, 1] - dg[1][:, 0]
    return int(np.sum(pers >= inp.eps_neck)), pers, (f, dg)


_ORDER = {Verdict.REFUTED: 0, Verdict.INCONCLUSIVE: 1, Verdict.HOLDS: 2}


@certificates.register
class NSSurgery(tc.TopologyClaim):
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

        inp = tc.expect_input(input, SurgeryInput)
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

            old_above = above(tc.dense_laplacian(inp.edges, we, n))
            new_above = above(tc.dense_laplacian(r.edges, r.edge_weights, n))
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
            return robust, Rigor.VERIFIED_FLOAT  # a bar within the error of eps_neck: not confirmed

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
        plot = tc.diagram_plot("clique-complex diagrams before and after surgery", [("G", d_old), ("G'", d_new)])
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
        edges, states = tc.canonical_graph()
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


class _WeylBase(tc.TopologyClaim):
    input_kind = "edge_perturbation"
    units = "eigenvalue units"
    for_all = True
    input_cls = PerturbationInput

    def _bound(self, eps: float, norm_max: float, d_lap: float) -> float:
        return eps * norm_max

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import flint

        from certificates import exact

        inp = tc.expect_input(input, PerturbationInput)
        for name in ("weight", "weight_new"):
            w = getattr(inp, name)
            if not np.all(np.isfinite(w)) or np.any(w < 0):
                raise ClaimInputError(f"{name}: expected finite weights >= 0 (0 = absent edge)", field=name)
        n = inp.n_nodes
        build = tc.dense_laplacian if inp.laplacian == "combinatorial" else tc.normalized_laplacian
        lap, lap_t = build(inp.edges, inp.weight, n), build(inp.edges, inp.weight_new, n)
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
            Quantity("worst_case max|Delta lambda| / ||L~ - L||_2", 1.0, "1",
                     "sup over all perturbations (closed form: Weyl, attained by changing one edge of a single-edge "
                     "graph); the claim therefore needs max(||L||, ||L~||) >= 1 under the laplacian_2 reading"),
        ]
        # LAPACK's symmetric eigensolver is backward stable: each eigenvalue within ~ n u ||L||.
        band = 32 * max(n, 1) * tc.EPS * max(1.0, norm_max, d_lap)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.errors import ExactArithmeticError

            if inp.laplacian != "combinatorial":
                return None, Rigor.EXACT  # square roots of degrees: the float matrix is not the exact one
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
               "eps max(||L||, ||L~||). With the combinatorial Laplacian (default) and an absolute reading the two "
               "sides scale differently (weights x c: left x c, right x c^2), so it fails on every graph once the "
               "weights are small enough. With the normalized Laplacian (input laplacian='normalized') ||L|| >= 1 "
               "whenever there is an edge (trace = number of non-isolated vertices k, lambda_1 = 0, so "
               "lambda_max >= k/(k-1)), and the claim follows from Weyl's inequality.")


@certificates.register
class SPWeylCorrected(_WeylBase):
    id = "SP.weyl.corrected"
    source = "thm:spectral_stability (Weyl's inequality)"
    statement = "|lambda_i(L~) - lambda_i(L)| <= ||L~ - L||_2"
    reading = "Weyl's inequality for the symmetric Laplacians: max_i |Delta lambda_i| <= ||L~ - L||_2 (no normalization)"

    def _bound(self, eps: float, norm_max: float, d_lap: float) -> float:
        return d_lap

