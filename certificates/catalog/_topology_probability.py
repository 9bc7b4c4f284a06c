"""Probabilistic PH stability and its confidence constants. Registered through
certificates.catalog.topology.

The paper states two theorems. The unlabelled "Theorem (Probabilistic Stability)" of the section
"Probabilistic PH Stability (Complete Proof)" (line 2514) drops E[xi_t] ("typically ~ 0"):
``P(d_PH > eps) <= 2 exp(-eps^2 / (2 L_c^2 sigma^2))`` (PH.probabilistic). The labelled
thm:probabilistic_ph_stability keeps it: ``P(d_PH > eps) <= 2 exp(-(eps - L_c E[xi_t])^2 /
(2 L_c^2 sigma_f^2))`` (PH.probabilistic.labelled), for every eps as stated, although its proof's
step 3 needs ``u = (eps - L_c E[xi_t]) / L_c >= 0``; PH.probabilistic.corrected is that theorem on
eps > L_c E[xi_t].

P is estimated by Monte Carlo and decided with exact binomial (Clopper-Pearson) intervals: the
number of samples is doubled (up to 8 times the input's) until the interval excludes the bound;
a violation is confirmed by the interval at confidence 1 - 1e-6. Rigor "empirical" throughout,
except where the bound is >= 1 (a probability never exceeds it: exact).
"""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.registry import Evidence
from certificates.catalog import _topology_common as tc
from certificates.catalog._topology_inputs import ConfidenceInput, NoiseInput
from certificates.core import (
    Assumption,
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
from certificates.errors import ClaimInputError

# ------------------------------------------------------------------ PH.confidence_constants

LEVEL = LiteralAssumption("confidence_level", "eps_{1-alpha} is the eps at which the theorem's bound "
                          "2 exp(-eps^2 / (2 L_c^2 sigma^2)) equals alpha, for 1 - alpha = 0.95 and 0.99",
                          "Probabilistic PH Stability, step 5 (lines 2559-2560)")


def _confidence_evidence(inp: ConfidenceInput, arguments: list[Fraction], label: str) -> Evidence:
    import flint

    ok = all(0 < lv < 1 for lv in inp.levels) and all(a > 1 for a in arguments)
    level = tc.checked(LEVEL, ok, f"levels {list(inp.levels)}, log arguments {[str(a) for a in arguments]}")
    if not ok:
        decision = decide(measured=None, bound=None, band=0.0, rigor=Rigor.EXACT, assumptions=[level])
        return Evidence(decision, None, None, (), (level,))
    half_unit = Fraction(1, 2 * 10 ** inp.decimals)
    quantities, gaps = [], []
    for lvl, arg, stated in zip(inp.levels, arguments, inp.stated):
        value = math.sqrt(2 * math.log(float(arg)))
        alpha = 1 - lvl
        quantities += [
            Quantity(f"sqrt(2 ln {float(arg):g})", value, "L_c sigma", f"{label} at confidence {lvl:g}"),
            Quantity(f"stated at {lvl:g}", float(Fraction(stated)), "L_c sigma", "the decimal stated"),
            Quantity(f"sqrt(2 ln(2/alpha)) at {lvl:g}", math.sqrt(2 * math.log(2 / alpha)), "L_c sigma",
                     "two-sided: 2 exp(-x^2/2) = alpha, the theorem's factor 2"),
            Quantity(f"sqrt(2 ln(1/alpha)) at {lvl:g}", math.sqrt(2 * math.log(1 / alpha)), "L_c sigma",
                     "one-sided: exp(-x^2/2) = alpha, without the factor 2"),
        ]
        gaps.append(abs(value - float(Fraction(stated))))
    measured = max(gaps)
    bound = float(half_unit)

    def recheck() -> RecheckResult:
        # every quantity again from the input's decimals: ln, sqrt and the gap in 200-bit balls; one gap
        # proved above half a unit refutes, whatever another level's enclosure says
        undecided = False
        for arg, stated in zip(arguments, inp.stated):
            with flint.ctx.workprec(200):
                gap = abs((2 * tc.arb_of(arg).log()).sqrt() - tc.arb_of(stated))
                if gap > tc.arb_of(half_unit):
                    return True, Rigor.EXACT
                if not (gap < tc.arb_of(half_unit)):
                    undecided = True  # ln of a rational is transcendental: never exactly half a unit
        if undecided:
            return (None, Rigor.EXACT, "200-bit ball arithmetic could not separate a level's gap from half a unit "
                    "(and proved none above it)")
        return False, Rigor.EXACT

    decision = decide(measured=measured, bound=bound, sense="<=", band=64 * tc.EPS * 4, rigor=Rigor.VERIFIED_FLOAT,
                      assumptions=[level], recheck=recheck, decisive_recheck=True)
    if decision.verdict is Verdict.HOLDS and decision.rigor is not Rigor.EXACT:
        # the statement is this arithmetic: decide it in balls too, so that HOLDS is a proof
        violated, rigor, why = recheck_outcome(recheck())
        if violated is False:
            decision = Decision(Verdict.HOLDS, rigor, decision.slack, f"{decision.reason}; every gap < half a unit in "
                                "200-bit ball arithmetic")
        elif violated is None:
            decision = Decision(Verdict.INCONCLUSIVE, Rigor.VERIFIED_FLOAT, decision.slack, why or "ball arithmetic undecided")
    return Evidence(decision, bound, measured, tuple(quantities), (level,),
                    units="L_c sigma (|computed - stated|, bound: half a unit of the last stated decimal)")


@certificates.register
class PHConfidenceConstants(tc.TopologyClaim):
    id = "PH.confidence_constants"
    source = "Probabilistic PH Stability, step 5 (lines 2559-2560)"
    statement = "eps_0.95 = L_c sigma sqrt(2 ln 40) ~= 2.45 L_c sigma; eps_0.99 = L_c sigma sqrt(2 ln 200) ~= 3.03 L_c sigma"
    reading = ("the arithmetic: |sqrt(2 ln a) - stated| <= half a unit of the stated last decimal (0.005), for each "
               "(a, stated) as written; evaluated in ball arithmetic, which decides it (a logarithm of a rational "
               "other than 1 is transcendental, so the gap is never exactly half a unit). The arguments 40 = 2/0.05 "
               "and 200 = 2/0.01 are those of the two-sided bound 2 exp(-eps^2/(2 L_c^2 sigma^2)); the stated "
               "decimals 2.45 and 3.03 are sqrt(2 ln 20) and sqrt(2 ln 100), the one-sided values without the factor 2.")
    input_kind = "confidence_constants"
    units = "L_c sigma"
    input_cls = ConfidenceInput
    literal_assumptions = (LEVEL,)
    decides_statement = True
    search_space = "the paper's own (level, log argument, stated decimal) triples, one or both"
    canonical_stated: tuple[str, ...] = ("2.45", "3.03")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = tc.expect_input(input, ConfidenceInput)
        return _confidence_evidence(inp, [Fraction(a) for a in inp.log_arguments], "as written")

    def strategy(self) -> Any:
        # the statement is two arithmetic facts: its inputs are those facts (a stated decimal we drew would be
        # our number, not the paper's)
        from hypothesis import strategies as st

        full = self.canonical_input()
        return st.sampled_from([(0,), (1,), (0, 1)]).map(lambda ix: ConfidenceInput(
            tuple(full.levels[i] for i in ix), tuple(full.log_arguments[i] for i in ix),
            tuple(full.stated[i] for i in ix)))

    def canonical_input(self) -> ConfidenceInput:
        return ConfidenceInput(stated=self.canonical_stated)


@certificates.register
class PHConfidenceConstantsCorrected(PHConfidenceConstants):
    id = "PH.confidence_constants.corrected"
    source = "Probabilistic PH Stability, step 5 (lines 2559-2560); thm:probabilistic_ph_stability, Confidence Intervals"
    statement = "eps_{1-alpha} = L_c sigma sqrt(2 ln(2/alpha)): 2.72 L_c sigma at 95%, 3.26 L_c sigma at 99%"
    reading = ("the corrected decimals of the two-sided bound: |sqrt(2 ln(2/alpha)) - stated| <= 0.005 with "
               "alpha = 1 - level (the log arguments are 2/alpha, the paper's own 40 and 200; only the decimals "
               "differ from the paper's). The labelled theorem's 'Confidence Intervals' give the same radius "
               "L_c sigma_f sqrt(2 ln(2/alpha)) above L_c E[xi_t].")
    reading_of = "PH.confidence_constants"
    relaxation = "keeps the paper's formula sqrt(2 ln(2/alpha)) and replaces its decimals 2.45, 3.03 by the computed ones"
    canonical_stated = ("2.72", "3.26")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = tc.expect_input(input, ConfidenceInput)
        args = [Fraction(2) / (1 - Fraction(str(lv))) for lv in inp.levels]
        return _confidence_evidence(inp, args, "2/alpha")


# ------------------------------------------------------------------ Monte Carlo and Clopper-Pearson


def _cp(hits: int, n: int, delta: float) -> tuple[float, float]:
    """The two-sided Clopper-Pearson interval at confidence 1 - delta (exact binomial)."""
    from scipy.stats import beta as beta_dist

    lo = float(beta_dist.ppf(delta / 2, hits, n - hits + 1)) if hits else 0.0
    hi = float(beta_dist.ppf(1 - delta / 2, hits + 1, n - hits)) if hits < n else 1.0
    return lo, hi


@dataclasses.dataclass
class _Samples:
    d: np.ndarray
    xi: np.ndarray


def bare_graph_diagrams(edges: np.ndarray, values: np.ndarray, n: int) -> list[np.ndarray]:
    """H0 and H1 of the bare graph under the vertex convention 'zero' (every vertex at 0), by Kruskal's
    union-find: an edge that joins two components kills one H0 class at its value (both were born at 0),
    an edge that closes a cycle starts an H1 class that never dies."""
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    h0, h1 = [], []
    for k in np.argsort(values, kind="stable").tolist():
        a, b = root(int(edges[k, 0])), root(int(edges[k, 1]))
        if a == b:
            h1.append((float(values[k]), math.inf))
        else:
            parent[a] = b
            h0.append((0.0, float(values[k])))
    h0 += [(0.0, math.inf)] * sum(1 for i in range(n) if root(i) == i)
    return [np.array(h0, dtype=float).reshape(-1, 2), np.array(h1, dtype=float).reshape(-1, 2)]


def simple_graph(edges: np.ndarray) -> bool:
    """Whether ``edges`` has no self-loop and no parallel edge (what :func:`bare_graph_values` needs)."""
    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    if e.size == 0:
        return True
    lo, hi = np.minimum(e[:, 0], e[:, 1]), np.maximum(e[:, 0], e[:, 1])
    if np.any(lo == hi):
        return False
    key = lo * (int(hi.max()) + 1) + hi
    return bool(np.unique(key).size == key.size)


def bare_graph_values(edges: np.ndarray, values: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, int]:
    """The diagrams of :func:`bare_graph_diagrams` as value multisets, for a simple graph, without a Python
    loop: ``(h0_deaths, h1_births, components)``, both sorted. Kruskal's forest with the stable order of
    ``values`` is the unique minimum spanning forest of the edge *ranks* (distinct integers 1..m), found by
    ``scipy.sparse.csgraph.minimum_spanning_tree``; its edges' values are the H0 deaths, the other edges'
    values the H1 births (an edge closes a cycle exactly when it is not in that forest)."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components, minimum_spanning_tree

    e = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
    v = np.asarray(values, dtype=float)
    m = e.shape[0]
    order = np.argsort(v, kind="stable")
    rank = np.empty(m, dtype=np.float64)
    rank[order] = np.arange(1, m + 1, dtype=np.float64)
    lo, hi = np.minimum(e[:, 0], e[:, 1]), np.maximum(e[:, 0], e[:, 1])
    G = sp.csr_array((rank, (lo, hi)), shape=(n, n))
    T = sp.coo_array(minimum_spanning_tree(G))
    in_tree = np.zeros(m, dtype=bool)
    in_tree[order[T.data.astype(np.int64) - 1]] = True
    components = int(connected_components(G, directed=False)[0]) if n else 0
    return np.sort(v[in_tree]), np.sort(v[~in_tree]), components


def _values_diagrams(values: tuple[np.ndarray, np.ndarray, int]) -> list[np.ndarray]:
    """The (birth, death) diagrams H0, H1 of :func:`bare_graph_values`' multisets."""
    h0, h1, comps = values
    d0 = np.column_stack([np.zeros(h0.size + comps), np.concatenate([h0, np.full(comps, math.inf)])])
    d1 = np.column_stack([h1, np.full(h1.size, math.inf)])
    return [d0, d1]


#: Largest diagrams (points in all) for which the first draw is also matched by hera (``delta=0``), an
#: independent matcher (it took 51 s on the 20,000-point H0 diagrams of a 10^5-edge graph).
_HERA_CHECK_POINTS = 2000


def _draw(inp: NoiseInput, n: int, start: int) -> _Samples:
    """``n`` draws of ``(d_PH, xi_t)``. The diagrams of each draw come from the minimum spanning forest of
    the edge ranks (:func:`bare_graph_values`, a simple graph) or Kruskal's union-find in Python
    (:func:`bare_graph_diagrams`, parallel edges or self-loops); d_PH = max_k d_B by
    :func:`onnverify.topology.diagram_distance.bottleneck` (exact: sorted matching of the infinite bars, and
    the line algorithm for H0, whose finite points all have birth 0). ``gudhi.bottleneck_distance(e=0)``
    is not used: in gudhi 3.13.0 it over-estimates (3.766 against the exact 2.523 on four H0 points; fixed
    upstream in GUDHI/gudhi-devel#1367). The first draw is checked against the library's own diagrams and
    distance (``onnverify.topology``) and, up to :data:`_HERA_CHECK_POINTS` points, against hera's exact
    matcher; a disagreement is an error, never a sample."""
    from onnverify.topology import diagrams, from_values, ph_distance
    from onnverify.topology.diagram_distance import bottleneck

    f = from_values(inp.edges, inp.f, inp.n_nodes)  # validates f as a filtration of the graph
    fast = simple_graph(inp.edges)

    def graph_diagrams(values: np.ndarray) -> list[np.ndarray]:
        if fast:
            return _values_diagrams(bare_graph_values(inp.edges, values, inp.n_nodes))
        return bare_graph_diagrams(inp.edges, values, inp.n_nodes)

    df = graph_diagrams(inp.f)
    rng = np.random.default_rng([inp.seed, start])
    m = inp.edges.shape[0]
    d, xi = np.empty(n), np.empty(n)
    for k in range(n):
        g = np.maximum(inp.f + rng.normal(0.0, inp.sigma, m), 0.0)
        dg = graph_diagrams(g)
        d[k] = max((bottleneck(a, b) for a, b in zip(df, dg)), default=0.0)
        xi[k] = float(np.abs(g - inp.f).max(initial=0.0))
        if k == 0:
            _check_first_draw(d[0], f, g, df, dg, diagrams, ph_distance)
    return _Samples(d, xi)


def _check_first_draw(d0: float, f: Any, g: np.ndarray, df: list[np.ndarray], dg: list[np.ndarray],
                      diagrams: Any, ph_distance: Any) -> None:
    """Raise ArithmeticError when the first draw's d_PH disagrees with the library's diagrams and
    distance, or (small diagrams) with hera's exact matcher on the finite points."""
    ref = ph_distance(diagrams(f), diagrams(dataclasses.replace(f, values=g)))
    if abs(ref - d0) > 1e-12 * max(1.0, ref):
        raise ArithmeticError(f"d_PH of the first draw: {d0!r} here, {ref!r} by onnverify.topology")
    from gudhi.hera import bottleneck_distance

    finite = [(a[np.isfinite(a[:, 1])], b[np.isfinite(b[:, 1])]) for a, b in zip(df, dg)]
    if sum(fa.shape[0] + fb.shape[0] for fa, fb in finite) > _HERA_CHECK_POINTS:
        return
    parts = []
    for (a, b), (fa, fb) in zip(zip(df, dg), finite):
        ia, ib = np.sort(a[np.isinf(a[:, 1]), 0]), np.sort(b[np.isinf(b[:, 1]), 0])
        parts.append(math.inf if ia.size != ib.size else float(np.max(np.abs(ia - ib), initial=0.0)))
        fa, fb = fa[fa[:, 1] > fa[:, 0]], fb[fb[:, 1] > fb[:, 0]]  # hera refuses points on the diagonal
        if fa.size and fb.size:
            parts.append(float(bottleneck_distance(fa, fb, delta=0)))
        elif fa.size or fb.size:
            rest = fa if fa.size else fb
            parts.append(float(((rest[:, 1] - rest[:, 0]) / 2).max()))
    hera = max(parts, default=0.0)
    if abs(hera - d0) > 1e-12 * max(1.0, d0):
        raise ArithmeticError(f"d_PH of the first draw: {d0!r} here, {hera!r} by hera's exact matcher")


def tail_xi(f: np.ndarray, sigma: float, t: float) -> float:
    """``P(xi_t > t)`` in closed form for ``g = max(f + x, 0)``, ``x`` i.i.d. N(0, sigma^2): edge e exceeds t
    when ``x > t``, or ``x < -t`` with ``f_e > t`` (clipped at 0, it moves by f_e); the edges are independent."""
    return _tail_sorted(np.sort(np.asarray(f, dtype=float)), sigma, t)


def _tail_sorted(f_sorted: np.ndarray, sigma: float, t: float) -> float:
    """:func:`tail_xi` on sorted ``f``: the ``k`` edges with ``f_e > t`` (one binary search) exceed ``t``
    with probability ``2q``, the others with ``q = P(x > t)``: O(log m) per evaluation instead of O(m)."""
    if t < 0:
        return 1.0
    m = f_sorted.size
    return _tail_counts(t, m - int(np.searchsorted(f_sorted, t, side="right")), m, sigma)


def _tail_counts(t: float, k: int, m: int, sigma: float) -> float:
    """``P(xi_t > t) = 1 - (1 - q)^(m - k) (1 - 2q)^k`` with ``q = P(x > t) = erfc(t / (sigma sqrt 2)) / 2``,
    for ``t >= 0`` with ``k`` of the ``m`` edges above ``t``."""
    q = 0.5 * math.erfc(t / (sigma * math.sqrt(2)))
    log_p = 0.0
    if m - k:
        log_p += (m - k) * math.log1p(-q) if q < 1.0 else -math.inf
    if k:
        log_p += k * math.log1p(-2.0 * q) if 2.0 * q < 1.0 else -math.inf
    return float(-math.expm1(log_p))


def mean_xi(f: np.ndarray, sigma: float) -> tuple[float, float]:
    """``E[xi_t] = int_0^inf P(xi_t > t) dt`` by adaptive quadrature (breakpoints at the jumps t = f_e),
    and the quadrature's error estimate. Between two breakpoints the number of edges above ``t`` is
    constant (:func:`_tail_counts`), so each evaluation is O(1)."""
    from scipy.integrate import quad

    fs = np.sort(np.asarray(f, dtype=float))
    m = fs.size
    top = float(fs[-1]) if m else 0.0
    total, err = 0.0, 0.0
    cuts = np.unique(np.concatenate([[0.0], fs[fs > 0]]))
    # on (cuts[j], cuts[j + 1]) the edges above t are those with f_e >= cuts[j + 1]
    above = m - np.searchsorted(fs, cuts[1:], side="left")
    for a, b, k in zip(cuts[:-1].tolist(), cuts[1:].tolist(), above.tolist()):
        v, e = quad(_tail_counts, a, b, args=(k, m, sigma), limit=200)
        total, err = total + v, err + e
    v, e = quad(_tail_counts, top, top + 40 * sigma, args=(0, m, sigma), limit=200)
    return total + v, err + e + 1e-300


SUB_GAUSSIAN_WITNESS = ("xi_t = max_e |max(f_e + xi_e, 0) - f_e| is a 1-Lipschitz function (in the 2 norm) of the "
                        "i.i.d. N(0, sigma^2) noise: Gaussian concentration (Tsirelson-Ibragimov-Sudakov) gives "
                        "E exp(t (xi - E xi) / sigma) <= exp(t^2 / 2), the paper's definition with parameter sigma^2")

UNLABELLED = (
    LiteralAssumption("sub_gaussian", "the filtration perturbation X = ||f_t - f_t+delta||_inf is sub-Gaussian with "
                      "parameter sigma^2", "Probabilistic PH Stability, Theorem (Probabilistic Stability), line 2514; step 2 (line 2531)"),
    LiteralAssumption("stability_constant", "d_PH <= L_c ||f_t - f_t+delta||_inf (bottleneck stability)",
                      "Probabilistic PH Stability, step 1 (line 2522)"),
)
LABELLED = (
    LiteralAssumption("sub_gaussian", "xi_t = ||f_t - f_t+delta||_inf satisfies E exp(t (xi_t - E xi_t) / sigma_f) <= "
                      "exp(t^2 / 2) (Assumption (Stochastic Filtration Model))", "thm:probabilistic_ph_stability, line 3025"),
    LiteralAssumption("stability_constant", "d_PH <= L_c xi_t (bottleneck stability)",
                      "thm:probabilistic_ph_stability, proof step 1 (line 3042)"),
)


class _ProbabilisticBase(tc.TopologyClaim):
    input_kind = "noise_model"
    units = "probability"
    input_cls = NoiseInput
    for_all = True
    search_space = ("connected graphs of 2-10 nodes or paths of 10-40 nodes ('typical graphs of 10-50 nodes'; "
                    "bare graph H0, H1, vertex convention 'zero'), edge values 1 + a 1% spread, g = max(f + N(0, "
                    "sigma^2), 0) with sigma in [0.01, 0.2], eps = k sigma, k in [1.2, 4], 100 samples (up to 800)")
    uses_mean = False  # the labelled theorem keeps E[xi_t]

    def _bound(self, eps: float, lc: float, sigma: float, e_lo: float, e_hi: float) -> tuple[float, float]:
        """(smallest, largest) value of the claimed bound over E[xi_t] in [e_lo, e_hi]."""
        b = 2.0 * math.exp(-eps ** 2 / (2 * lc ** 2 * sigma ** 2))
        return b, b

    def canonical_input(self) -> NoiseInput:
        """PH.probabilistic's chain of 30 equal bars with eps = 4 sigma = 0.2 (above L_c E[xi_t] ~ 0.12)."""
        base = PHProbabilistic().canonical_input()
        return NoiseInput(base.edges, base.n_nodes, base.f, base.sigma, 0.2, None, base.n_samples, base.seed)

    def _extra(self, inp: NoiseInput, lc: float, e_lo: float, e_hi: float) -> list[Assumption]:
        return []

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = tc.expect_input(input, NoiseInput)
        for name in ("sigma", "eps"):
            if not (math.isfinite(getattr(inp, name)) and getattr(inp, name) > 0):
                raise ClaimInputError(f"{name}={getattr(inp, name)!r}: expected a finite number > 0", field=name)
        if inp.L_c is not None and not (math.isfinite(inp.L_c) and inp.L_c > 0):
            raise ClaimInputError(f"L_c={inp.L_c!r}: expected a finite number > 0 or None", field="L_c")
        if inp.n_samples < 10:
            raise ClaimInputError(f"n_samples={inp.n_samples}: expected at least 10", field="n_samples")
        lc = 1.0 if inp.L_c is None else inp.L_c
        looks, delta = 4, 1e-3
        per_look = delta / looks  # a union bound over the sequential looks
        # E[xi_t] and P(xi_t > eps) in closed form / by quadrature; d_PH <= xi_t (bottleneck stability), so
        # P(xi_t > eps) below the bound proves it on this input without sampling
        e_mean, e_err = mean_xi(inp.f, inp.sigma)
        e_lo, e_hi = max(0.0, e_mean - 10 * e_err - 1e-12), e_mean + 10 * e_err + 1e-12
        tail = tail_xi(inp.f, inp.sigma, inp.eps)
        b_min, b_max = self._bound(inp.eps, lc, inp.sigma, e_lo, e_hi)
        proved = b_min >= 1.0 or tail * (1 + 1e-9) < b_min
        samples = _draw(inp, min(inp.n_samples, 50) if proved else inp.n_samples, 0)  # a few, for the plot
        n_look = 1
        while True:
            n = samples.d.size
            hits = int(np.sum(samples.d > inp.eps))
            lo, hi = _cp(hits, n, per_look)
            b_min, b_max = self._bound(inp.eps, lc, inp.sigma, e_lo, e_hi)
            if hi < b_min or lo > b_max or b_min >= 1.0 or tail * (1 + 1e-9) < b_min or n_look >= looks:
                break
            samples = _Samples(*(np.concatenate(p) for p in zip((samples.d, samples.xi),
                                                                  dataclasses.astuple(_draw(inp, n, n_look)))))
            n_look += 1
        ratio = float(np.max(np.where(samples.xi > 0, samples.d / np.where(samples.xi > 0, samples.xi, 1.0), 0.0)))
        la_sub, la_stab = self.literal_assumptions
        assumptions = [
            tc.checked(la_sub, True, SUB_GAUSSIAN_WITNESS),
            tc.checked(la_stab, bool(ratio <= lc + 1e-12), f"max d_PH / xi_t over the samples = {ratio:.6g} <= "
                       f"L_c = {lc:g} (bottleneck stability: d_PH <= xi_t always)", lc - ratio),
        ] + self._extra(inp, lc, e_lo, e_hi)
        p_hat = hits / n
        quantities = [
            Quantity("P_hat(d_PH > eps)", p_hat, "probability", f"{hits} of {n} samples ({n_look} looks)"),
            Quantity("Clopper-Pearson lower", lo, "probability", f"confidence 1 - {per_look:g} per look"),
            Quantity("Clopper-Pearson upper", hi, "probability", ""),
            Quantity("claimed bound (smallest)", b_min, "probability", "over the quadrature interval of E[xi_t]"
                     if self.uses_mean else "2 exp(-eps^2 / (2 L_c^2 sigma^2))"),
            Quantity("claimed bound (largest)", b_max, "probability", ""),
            Quantity("E[xi_t]", e_mean, "filtration units", f"int_0^inf P(xi_t > t) dt by quadrature, in [{e_lo:.6g}, "
                     f"{e_hi:.6g}]; sample mean {float(samples.xi.mean()):.6g}"),
            Quantity("P(xi_t > eps)", tail, "probability", "closed form: an upper bound of P(d_PH > eps) (d_PH <= xi_t)"),
            Quantity("max d_PH / xi_t", ratio, "1", "measured stability constant (<= 1 by the stability theorem)"),
            Quantity("mean d_PH", float(samples.d.mean()), "filtration units", ""),
            Quantity("samples", float(n), "count", ""),
        ]
        pre = decide(measured=0.0, bound=1.0, band=0.0, rigor=Rigor.EMPIRICAL, assumptions=assumptions)
        bound = 0.5 * (b_min + b_max)
        if pre.verdict is not Verdict.HOLDS:
            decision = pre
        elif b_min >= 1.0:
            decision = Decision(Verdict.HOLDS, Rigor.EXACT, b_min - 1.0,
                                f"the bound is {b_min:.6g} >= 1 over the whole interval of E[xi_t]: no probability exceeds it")
        elif tail * (1 + 1e-9) < b_min:
            decision = Decision(Verdict.HOLDS, Rigor.VERIFIED_FLOAT, b_min - tail,
                                f"P(d_PH > eps) <= P(xi_t > eps) = {tail:.6g} (closed form; d_PH <= xi_t by bottleneck "
                                f"stability) < bound {b_min:.6g}")
        elif hi < b_min:
            decision = Decision(Verdict.HOLDS, Rigor.EMPIRICAL, b_min - hi, f"Clopper-Pearson upper {hi:.4g} < "
                                f"bound {b_min:.4g} ({n} samples, confidence 1 - {delta:g})")
        elif lo > b_max:
            strict_lo, _ = _cp(hits, n, 1e-6)
            if strict_lo > b_max:
                decision = Decision(Verdict.REFUTED, Rigor.EMPIRICAL, b_max - lo, f"Clopper-Pearson lower {lo:.4g} > "
                                    f"bound {b_max:.4g}; confirmed at confidence 1 - 1e-6 (lower {strict_lo:.4g})")
            else:
                decision = Decision(Verdict.INCONCLUSIVE, Rigor.EMPIRICAL, b_max - lo,
                                    f"lower {lo:.4g} > bound {b_max:.4g} at 1 - {delta:g} but not at 1 - 1e-6")
        else:
            decision = Decision(Verdict.INCONCLUSIVE, Rigor.EMPIRICAL, None,
                                f"the Clopper-Pearson interval [{lo:.4g}, {hi:.4g}] ({n} samples) meets the bound "
                                f"[{b_min:.4g}, {b_max:.4g}]: P is too close to it to decide by sampling")
        grid = np.linspace(0.0, max(3 * inp.eps, float(samples.d.max(initial=0.0))), 40)
        plot = {"type": "series", "title": "tail of d_PH against the claimed bound", "x": grid.tolist(),
                "ys": {"P_hat(d_PH > e)": [float(np.mean(samples.d > e)) for e in grid],
                       "claimed bound": [min(2.0, self._bound(e, lc, inp.sigma, e_lo, e_hi)[1]) for e in grid]},
                "xlabel": "e", "ylabel": "probability"}
        return Evidence(decision, bound, p_hat, tuple(quantities), tuple(assumptions), artifacts={"plots": [plot]},
                        constants=(self._lc_constant(inp, lc, lo, hi, e_lo, e_hi),))

    def _lc_constant(self, inp: NoiseInput, lc: float, lo: float, hi: float, e_lo: float, e_hi: float) -> FreeConstant:
        if inp.L_c is not None:
            return FreeConstant("L_c", "user", lc, "1", "any L_c with d_PH <= L_c xi_t")
        # the bound grows with L_c; where it crosses the interval of P
        grid = np.geomspace(1.0, 64.0, 400)
        refuted = [g for g in grid if self._bound(inp.eps, g, inp.sigma, e_lo, e_hi)[1] < lo]
        holds = [g for g in grid if self._bound(inp.eps, g, inp.sigma, e_lo, e_hi)[0] > hi]
        thr = max(refuted) if refuted else None
        text = (f"REFUTED for 1 <= L_c <= {max(refuted):.4g}; " if refuted else "") + \
               (f"HOLDS for L_c >= {min(holds):.4g}" if holds else "HOLDS for no L_c in [1, 64]")
        return FreeConstant("L_c", "tightest", 1.0, "1", "L_c is step 1's constant: d_PH <= L_c xi_t for every "
                            "perturbation; bottleneck stability gives 1, and no smaller value holds for all of them "
                            "(a constant shift attains it). A larger L_c is a weaker statement.",
                            verdict_as_function=text, threshold=thr)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        def path(n: int) -> np.ndarray:
            return np.array([[k, k + 1] for k in range(n - 1)])

        graphs = st.one_of(
            ost.connected_weighted_graphs(min_nodes=2, max_nodes=10, weighted=False).map(lambda g: (g.edges, g.n_nodes)),
            st.integers(10, 40).map(lambda n: (path(n), n)))
        return st.builds(
            lambda g, s, k: NoiseInput(g[0], g[1], 1.0 + 0.01 * np.arange(len(g[0])) / max(len(g[0]), 1), s, k * s,
                                       n_samples=100),
            graphs, st.floats(0.01, 0.2), st.floats(1.2, 4.0))

    def from_user(self, scene: Any = None, design: Any = None) -> NoiseInput | None:
        """The scene's f_t (alpha = beta = 1), sigma = 5% of its mean value, eps = 2 sigma, 500 samples."""
        from onnverify.topology import edge_filtration

        if scene is None or getattr(scene, "states", None) is None:
            return None
        f = edge_filtration(scene)
        sigma = 0.05 * float(f.values.mean()) if f.values.size and f.values.mean() > 0 else 0.05
        return NoiseInput(f.edges, f.n_nodes, f.values, sigma, 2 * sigma, None, 500, 0)


@certificates.register
class PHProbabilistic(_ProbabilisticBase):
    id = "PH.probabilistic"
    source = "Probabilistic PH Stability (Complete Proof), Theorem (Probabilistic Stability), line 2514"
    statement = ("under sub-Gaussian filtration perturbations with parameter sigma^2: "
                 "P(d_PH(G_C(t), G_C(t+delta)) > eps) <= 2 exp(-eps^2 / (2 L_c^2 sigma^2))")
    reading = ("the unlabelled theorem, which drops E[xi_t] ('typically ~ 0'): g = max(f + xi, 0) with xi i.i.d. "
               "N(0, sigma^2) per edge (so X = ||f - g||_inf is sub-Gaussian with parameter sigma^2, by Gaussian "
               "concentration of a 1-Lipschitz function); d_PH = max_k d_B on the graph's H0, H1 (convention "
               "'zero'); P by Monte Carlo, decided with Clopper-Pearson intervals (samples doubled until the "
               "interval excludes the bound, up to 8x). L_c = 1 unless the input gives it (see constants).")
    literal_assumptions = UNLABELLED

    def canonical_input(self) -> NoiseInput:
        """A chain of 31 equally spaced objects (30 relations, 'typical graphs of 10-50 nodes'), every
        filtration value 1, noise sigma = 0.05, eps = 2 sigma. All H0 bars die at 1, so d_PH is the
        largest of the 30 perturbations, whose mean is far from 0."""
        m = 30
        edges = np.array([[k, k + 1] for k in range(m)])
        return NoiseInput(edges, m + 1, np.ones(m), 0.05, 0.1, None, 400, 0)


@certificates.register
class PHProbabilisticLabelled(_ProbabilisticBase):
    id = "PH.probabilistic.labelled"
    source = "thm:probabilistic_ph_stability"
    statement = ("under the sub-Gaussian assumption: P(d_PH(G_C(t), G_C(t+delta)) > eps) <= "
                 "2 exp(-(eps - L_c E[xi_t])^2 / (2 L_c^2 sigma_f^2))")
    reading = ("the labelled theorem as stated, for every eps > 0 (it states no condition on eps; its proof's step 3 "
               "needs u = (eps - L_c E[xi_t]) / L_c >= 0, so below L_c E[xi_t] the bound can fall under P). Same "
               "model as PH.probabilistic with sigma_f = sigma; E[xi_t] is not known in closed form, so the bound is "
               "taken over E[xi_t] = int_0^inf P(xi_t > t) dt (closed-form tail, adaptive quadrature, +- 10x its "
               "error estimate): HOLDS needs P below its smallest value, REFUTED above its largest.")
    literal_assumptions = LABELLED
    uses_mean = True
    search_space = _ProbabilisticBase.search_space.replace("k in [1.2, 4]", "k in [0.1, 4]")

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        # eps below L_c E[xi_t] too: the statement names no lower limit
        return st.builds(lambda inp, k: NoiseInput(inp.edges, inp.n_nodes, inp.f, inp.sigma, k * inp.sigma,
                                                   n_samples=inp.n_samples), super().strategy(), st.floats(0.1, 4.0))

    def _bound(self, eps: float, lc: float, sigma: float, e_lo: float, e_hi: float) -> tuple[float, float]:
        def b(e: float) -> float:
            return 2.0 * math.exp(-(eps - lc * e) ** 2 / (2 * lc ** 2 * sigma ** 2))

        ends = (b(e_lo), b(e_hi))
        top = 2.0 if lc * e_lo <= eps <= lc * e_hi else max(ends)
        return min(ends), top

    def canonical_input(self) -> NoiseInput:
        """PH.probabilistic's chain of 30 equal bars with eps = sigma = 0.05, below L_c E[xi_t] ~ 0.12 (the
        statement names no lower limit): P(d_PH > eps) = 1 - (1 - 2 Phi(-1))^30 ~ 1 against a bound ~ 0.83."""
        base = PHProbabilistic().canonical_input()
        return NoiseInput(base.edges, base.n_nodes, base.f, base.sigma, 0.05, None, base.n_samples, base.seed)


@certificates.register
class PHProbabilisticCorrected(PHProbabilisticLabelled):
    id = "PH.probabilistic.corrected"
    source = "thm:probabilistic_ph_stability (on eps > L_c E[xi_t], where its proof applies)"
    statement = ("P(d_PH > eps) <= 2 exp(-(eps - L_c E[xi_t])^2 / (2 L_c^2 sigma_f^2)) for eps > L_c E[xi_t], "
                 "xi_t = ||f_t - f_t+delta||_inf")
    reading = ("PH.probabilistic.labelled restricted to eps above L_c E[xi_t] (the upper end of its quadrature "
               "interval), the range where the proof's u >= 0; below it: ASSUMPTIONS_UNMET.")
    reading_of = "PH.probabilistic.labelled"
    relaxation = ("adds the condition eps > L_c E[xi_t], which the labelled theorem does not state but its proof "
                  "(step 3, u >= 0) needs")

    def canonical_input(self) -> NoiseInput:
        """PH.probabilistic's chain of 30 equal bars with eps = 4 sigma = 0.2 (above L_c E[xi_t] ~ 0.12)."""
        base = PHProbabilistic().canonical_input()
        return NoiseInput(base.edges, base.n_nodes, base.f, base.sigma, 0.2, None, base.n_samples, base.seed)

    def _extra(self, inp: NoiseInput, lc: float, e_lo: float, e_hi: float) -> list[Assumption]:
        return [Assumption("eps_above_mean", "eps > L_c E[xi_t]", inp.eps > lc * e_hi,
                           f"eps = {inp.eps:g}, L_c E[xi_t] <= {lc * e_hi:.6g} (quadrature)",
                           inp.eps - lc * e_hi, literal=False)]

    search_space = _ProbabilisticBase.search_space.replace("k in [1.2, 4]", "k in [2.5, 6]")

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        # eps mostly above the mean of the largest perturbation: the reading's own range
        return st.builds(lambda inp, k: NoiseInput(inp.edges, inp.n_nodes, inp.f, inp.sigma, k * inp.sigma,
                                                   n_samples=inp.n_samples), _ProbabilisticBase.strategy(self),
                         st.floats(2.5, 6.0))
