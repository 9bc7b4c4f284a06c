"""Forman-Ricci claims: the unit-weight identity of eq:forman_ricci (FR.unit_weights) and the
consistency of the paper's two curvature formulas, eq:forman_ricci and eq:onn_ricci_curvature
(FR.loss_formula).

Both are decided for the whole class, not only on the input: at unit weights eq:forman_ricci is
an affine polynomial in the two end degrees (``deg(i) - 1`` edges other than ``e_ij`` at ``i``,
each contributing ``w(v_i) / sqrt(w(e_ij) w(e_k)) = 1``), and the identity is checked in
``Q[deg_i, deg_j]`` (python-flint ``fmpq_mpoly``); the two formulas differ exactly by the
``e_k = e_ij`` terms, ``w(e_ij) (w(v_i) + w(v_j)) / sqrt(w(e_ij)^2) = w(v_i) + w(v_j) > 0``.
On the input, both formulas are evaluated edge by edge as written: in rationals where every
``sqrt(w w')`` is rational, otherwise in ball arithmetic.
"""

from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.registry import Evidence
from certificates.catalog import _topology_common as tc
from certificates.catalog._topology_inputs import GraphInput
from certificates.core import Decision, LiteralAssumption, Quantity, Rigor, Verdict, decide

__all__ = ["FRLossFormula", "FRUnitWeights", "forman_as_written"]

POSITIVE = LiteralAssumption("positive_weights", "w(v_i) and w(e_ij) are positive weights", "eq:forman_ricci (line 193)")
SIMPLE = LiteralAssumption("simple_graph", "G = (V, E) is a graph: edges e_ij join two distinct vertices, at most once "
                           "(the sums run over the edges e_k ~ v_i)", "eq:forman_ricci")
UNIT = LiteralAssumption("unit_weights", "all edge and vertex weights are 1 (the identity's hypothesis)",
                         "eq:forman_ricci (CLAIMS.md FR.unit_weights)")


def _weights(inp: GraphInput) -> tuple[np.ndarray, np.ndarray]:
    we = np.ones(len(inp.edges)) if inp.edge_weight is None else inp.edge_weight
    wv = np.ones(inp.n_nodes) if inp.node_weight is None else inp.node_weight
    return we, wv


def _graph_assumptions(inp: GraphInput) -> list[Any]:
    we, wv = _weights(inp)
    positive = bool(np.all(np.isfinite(we)) and np.all(we > 0) and np.all(np.isfinite(wv)) and np.all(wv > 0))
    pairs = [tuple(sorted(e)) for e in inp.edges.tolist()]
    loops = sum(1 for i, j in pairs if i == j)
    repeats = len(pairs) - len(set(pairs))
    in_range = bool(inp.edges.size == 0 or (inp.edges.min() >= 0 and inp.edges.max() < inp.n_nodes))
    simple = loops == 0 and repeats == 0 and in_range
    return [
        tc.checked(POSITIVE, positive, "every weight > 0" if positive else
                   f"min edge weight {float(np.min(we, initial=np.inf)):g}, min vertex weight "
                   f"{float(np.min(wv, initial=np.inf)):g}", float(min(np.min(we, initial=np.inf),
                                                                         np.min(wv, initial=np.inf)))),
        tc.checked(SIMPLE, simple, f"{len(pairs)} edges, no self-loop, no repeated edge" if simple else
                   f"{loops} self-loops, {repeats} repeated edges, vertices in range: {in_range}"),
    ]


def _sqrt_exact(x: Fraction) -> Fraction | None:
    if x < 0:
        return None
    p, q = math.isqrt(x.numerator), math.isqrt(x.denominator)
    return Fraction(p, q) if p * p == x.numerator and q * q == x.denominator else None


def forman_as_written(edges: np.ndarray, we: np.ndarray, wv: np.ndarray, n: int, *, exclude_self: bool) -> list[Any]:
    """eq:forman_ricci (``exclude_self=True``: the sums skip ``e_k = e_ij``) or eq:onn_ricci_curvature
    (``False``: they do not), edge by edge as written: a list of Fractions when every square root
    is rational, else of arb balls (128 bits)."""
    import flint

    incident: list[list[int]] = [[] for _ in range(n)]
    for k, (i, j) in enumerate(edges.tolist()):
        incident[i].append(k)
        incident[j].append(k)
    w = [Fraction(x) for x in np.asarray(we, float).tolist()]
    v = [Fraction(x) for x in np.asarray(wv, float).tolist()]
    roots: dict[tuple[int, int], Fraction | None] = {}
    for k, (i, j) in enumerate(edges.tolist()):
        for end in (i, j):
            for l in incident[end]:
                if l != k or not exclude_self:
                    roots[(k, l)] = _sqrt_exact(w[k] * w[l])
    rational = all(r is not None for r in roots.values())
    out: list[Any] = []
    with flint.ctx.workprec(128):
        for k, (i, j) in enumerate(edges.tolist()):
            if rational:
                total: Any = (v[i] + v[j]) / w[k]
            else:
                total = (tc.arb_of(v[i]) + tc.arb_of(v[j])) / tc.arb_of(w[k])
            for end in (i, j):
                for l in incident[end]:
                    if l == k and exclude_self:
                        continue
                    if rational:
                        total -= v[end] / roots[(k, l)]
                    else:
                        total -= tc.arb_of(v[end]) / (tc.arb_of(w[k]) * tc.arb_of(w[l])).sqrt()
            out.append((w[k] if rational else tc.arb_of(w[k])) * total)
    return out


def _symbolic_unit_identity() -> tuple[Any, Any]:
    """eq:forman_ricci and eq:onn_ricci_curvature at unit weights as polynomials in the end degrees
    a = deg(i), b = deg(j) of a simple graph: (a - 1) other edges at i, (b - 1) at j, each term 1."""
    import flint

    ctx = flint.fmpq_mpoly_ctx.get(("a", "b"))
    a, b = ctx.gens()
    one = ctx.from_dict({(0, 0): 1})
    forman = one * (2 * one - (a - 1) * one - (b - 1) * one)  # sums skip e_k = e_ij
    onn = one * (2 * one - a * one - b * one)  # eq:onn_ricci_curvature: the sums include e_ij
    return forman - (4 - a - b), onn - forman


def _unmet_or_none(assumptions: list[Any], quantities: list[Quantity]) -> Evidence | None:
    if all(a.holds for a in assumptions):
        return None
    decision = decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.EXACT, assumptions=assumptions)
    return Evidence(decision, 0.0, None, tuple(quantities), tuple(assumptions))


@certificates.register
class FRUnitWeights(tc.TopologyClaim):
    id = "FR.unit_weights"
    source = "eq:forman_ricci"
    statement = "with all weights 1, Ric_F(e_ij) = 4 - deg(i) - deg(j)"
    reading = ("for every simple graph: eq:forman_ricci at unit weights is 1 [(1 + 1)/1 - (deg(i) - 1) - (deg(j) - 1)] "
               "(deg(i) - 1 edges other than e_ij at i, each term 1/sqrt(1 * 1) = 1), checked to equal 4 - deg(i) - "
               "deg(j) as polynomials in Q[deg_i, deg_j] (a proof for the whole class); on the input, the formula is "
               "also evaluated edge by edge as written in rationals, and the vectorized float implementation "
               "(onnverify.topology.forman_ricci) is compared.")
    input_kind = "graph"
    units = "1"
    for_all = True
    decides_statement = True
    input_cls = GraphInput
    literal_assumptions = (POSITIVE, SIMPLE, UNIT)
    search_space = "connected simple graphs of 1-12 nodes at unit weights"

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.topology import forman_ricci

        inp = tc.expect_input(input, GraphInput)
        n = inp.n_nodes
        we, wv = _weights(inp)
        unit = bool(np.all(we == 1.0) and np.all(wv == 1.0))
        bad = int(np.sum(we != 1.0) + np.sum(wv != 1.0))
        assumptions = _graph_assumptions(inp) + [tc.checked(UNIT, unit, "all weights are 1" if unit else
                                                            f"{bad} weights differ from 1")]
        residual, _ = _symbolic_unit_identity()
        quantities = [Quantity("symbolic residual", 0.0 if residual.is_zero() else math.nan, "1",
                               f"eq:forman_ricci at unit weights - (4 - a - b) in Q[a, b] = {residual}")]
        unmet = _unmet_or_none(assumptions, quantities)
        if unmet is not None:
            return unmet
        deg = np.bincount(inp.edges.ravel(), minlength=n)
        rhs = 4 - deg[inp.edges[:, 0]] - deg[inp.edges[:, 1]]
        ric_float = forman_ricci(inp.edges, we, wv, n_nodes=n)
        exact = forman_as_written(inp.edges, we, wv, n, exclude_self=True)
        gap = max((abs(r - int(d)) for r, d in zip(exact, rhs)), default=Fraction(0))
        quantities += [Quantity("max |Ric_F(exact) - (4 - deg_i - deg_j)|", float(gap), "1", "eq:forman_ricci in rationals"),
                       Quantity("max |Ric_F(float) - (4 - deg_i - deg_j)|",
                                float(np.abs(ric_float - rhs).max(initial=0.0)), "1", "vectorized float code")]
        violated = gap != 0 or not residual.is_zero()
        # The measured gap is exact, so no band: the exact recheck decides (and the symbolic identity covers the class).
        decision = decide(measured=float(gap), bound=0.0, sense="==", band=0.0, rigor=Rigor.EXACT,
                          assumptions=assumptions, recheck=lambda: (violated, Rigor.EXACT), decisive_recheck=True)
        if decision.verdict is Verdict.HOLDS:
            decision = Decision(Verdict.HOLDS, Rigor.EXACT, 0.0,
                                "the identity holds in Q[deg_i, deg_j] (every simple graph) and, edge by edge in "
                                f"rationals, on the {len(exact)} edges of this input")
        return Evidence(decision, 0.0, float(gap), tuple(quantities), tuple(assumptions))

    def strategy(self) -> Any:
        from onnverify import strategies as ost

        return ost.connected_weighted_graphs(max_nodes=12, weighted=False).map(lambda g: GraphInput(g.edges, g.n_nodes))

    def canonical_input(self) -> GraphInput:
        return GraphInput(tc.canonical_graph()[0], 6)

    def from_user(self, scene: Any = None, design: Any = None) -> GraphInput | None:
        """The scene's graph at unit weights (the identity is a statement about unit weights)."""
        if scene is None or not hasattr(scene, "edges"):
            return None
        return GraphInput(np.asarray(scene.edges), int(scene.n_nodes))


@certificates.register
class FRLossFormula(tc.TopologyClaim):
    id = "FR.loss_formula"
    source = "eq:forman_ricci, eq:onn_ricci_curvature"
    statement = ("the curvature of the loss section (eq:onn_ricci_curvature, sums over all e_k ~ v_i) is the "
                 "Forman-Ricci curvature of eq:forman_ricci (sums over e_k ~ v_i, e_k != e_ij)")
    reading = ("the paper's two formulas agree: on the input, both are evaluated edge by edge as written (rationals "
               "where every sqrt(w w') is rational, else ball arithmetic) and max_e |Ric_onn(e) - Ric_F(e)| is "
               "compared with 0. For the whole class: the two differ exactly by the e_k = e_ij terms, "
               "w(e_ij) (w(v_i) + w(v_j)) / sqrt(w(e_ij)^2) = w(v_i) + w(v_j) > 0, and at unit weights "
               "eq:onn_ricci_curvature gives 2 - deg(i) - deg(j) instead of 4 - deg(i) - deg(j) (checked in "
               "Q[deg_i, deg_j]): an inconsistency of the paper on every edge of every graph.")
    input_kind = "graph"
    units = "1"
    for_all = True
    decides_statement = True
    input_cls = GraphInput
    literal_assumptions = (POSITIVE, SIMPLE)
    search_space = "connected simple graphs of 2-10 nodes, unit or positive edge and vertex weights"

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = tc.expect_input(input, GraphInput)
        n = inp.n_nodes
        we, wv = _weights(inp)
        assumptions = _graph_assumptions(inp)
        _, symbolic_gap = _symbolic_unit_identity()
        quantities = [Quantity("symbolic Ric_onn - Ric_F at unit weights", float(symbolic_gap.coeffs()[0])
                               if symbolic_gap.is_constant() and not symbolic_gap.is_zero() else 0.0, "1",
                               f"in Q[deg_i, deg_j]: {symbolic_gap}")]
        unmet = _unmet_or_none(assumptions, quantities)
        if unmet is not None:
            return unmet
        if len(inp.edges) == 0:
            # vacuous here; never an exact HOLDS, which decides_statement would read as a proof
            decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, None, "no edge: the two formulas are not compared "
                                "on this input (symbolically they differ by w(v_i) + w(v_j) on every edge)")
            return Evidence(decision, 0.0, 0.0, tuple(quantities), tuple(assumptions))
        f_forman = _float_formula(inp.edges, we, wv, n, exclude_self=True)
        f_onn = _float_formula(inp.edges, we, wv, n, exclude_self=False)
        gaps = np.abs(f_onn - f_forman)
        measured = float(gaps.max())
        expected = wv[inp.edges[:, 0]] + wv[inp.edges[:, 1]]
        quantities += [
            Quantity("max_e |Ric_onn(e) - Ric_F(e)|", measured, "1", "both formulas as written, floating point"),
            Quantity("min_e |Ric_onn(e) - Ric_F(e)|", float(gaps.min()), "1", ""),
            Quantity("max_e |gap - (w(v_i) + w(v_j))|", float(np.abs(gaps - expected).max()), "1",
                     "the gap is the e_k = e_ij terms"),
            Quantity("Ric_F on edge 0", float(f_forman[0]), "1", "eq:forman_ricci"),
            Quantity("Ric_onn on edge 0", float(f_onn[0]), "1", "eq:onn_ricci_curvature"),
        ]

        def recheck() -> tuple[bool | None, Rigor]:
            # recompute both formulas from the input's weights (rationals or balls) and their difference
            a = forman_as_written(inp.edges, we, wv, n, exclude_self=True)
            b = forman_as_written(inp.edges, we, wv, n, exclude_self=False)
            for x, y in zip(a, b):
                d = y - x
                if isinstance(d, Fraction):
                    if d != 0:
                        return True, Rigor.EXACT
                elif not d.contains(0):
                    return True, Rigor.EXACT
            return False, Rigor.EXACT

        band = 64 * tc.EPS * max(1.0, float(np.abs(f_forman).max()), float(np.abs(f_onn).max()))
        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck, decisive_recheck=True)
        if decision.verdict is Verdict.REFUTED:
            decision = Decision(Verdict.REFUTED, decision.rigor, decision.slack,
                                f"{decision.reason}: eq:onn_ricci_curvature keeps the e_k = e_ij terms that "
                                f"eq:forman_ricci excludes, so it is lower by w(v_i) + w(v_j) on every edge (at unit "
                                f"weights 2 - deg(i) - deg(j) instead of 4 - deg(i) - deg(j))")
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions))

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        return st.builds(lambda g, unit: GraphInput(g.edges, g.n_nodes, None if unit else g.edge_weights,
                                                    None if unit else g.node_weights),
                         ost.connected_weighted_graphs(min_nodes=2, max_nodes=10), st.booleans())

    def canonical_input(self) -> GraphInput:
        """The canonical scene graph at unit weights: Ric_F = 4 - deg(i) - deg(j), Ric_onn = 2 - deg(i) - deg(j)."""
        return GraphInput(tc.canonical_graph()[0], 6)

    def from_user(self, scene: Any = None, design: Any = None) -> GraphInput | None:
        """The scene's graph with its edge and node weights."""
        if scene is None or not hasattr(scene, "edges"):
            return None
        return GraphInput(np.asarray(scene.edges), int(scene.n_nodes), getattr(scene, "edge_weights", None),
                          getattr(scene, "node_weights", None))


def _float_formula(edges: np.ndarray, we: np.ndarray, wv: np.ndarray, n: int, *, exclude_self: bool) -> np.ndarray:
    incident: list[list[int]] = [[] for _ in range(n)]
    for k, (i, j) in enumerate(edges.tolist()):
        incident[i].append(k)
        incident[j].append(k)
    out = np.empty(len(edges))
    for k, (i, j) in enumerate(edges.tolist()):
        total = (wv[i] + wv[j]) / we[k]
        for end in (i, j):
            total -= sum(wv[end] / math.sqrt(we[k] * we[l]) for l in incident[end] if l != k or not exclude_self)
        out[k] = we[k] * total
    return out
