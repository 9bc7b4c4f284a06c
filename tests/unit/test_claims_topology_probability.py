"""PH.probabilistic (the unlabelled theorem), PH.probabilistic.labelled (thm:probabilistic_ph_stability as
stated), its .corrected reading, and the confidence constants. Independent computations here: the
closed-form tail of the largest of m Gaussian bars (scipy.stats.norm), a Monte Carlo mean against the
quadrature of E[xi_t], the library's diagrams against the claim's union-find, binomial tails against
the Clopper-Pearson bounds, and Python's math against the ball arithmetic of the constants."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from scipy.stats import binom, norm

import certificates
from certificates import Verdict, check
from certificates.catalog._topology_inputs import ConfidenceInput, NoiseInput
from certificates.catalog._topology_probability import _cp, bare_graph_diagrams, mean_xi, tail_xi
from onnverify import strategies as ost


def chain(m, eps, n_samples=300, sigma=0.05, lc=None):
    edges = np.array([[k, k + 1] for k in range(m)])
    return NoiseInput(edges, m + 1, np.ones(m), sigma, eps, lc, n_samples, 1)


def p_chain(m, k):
    # m H0 bars dying at 1 > eps: d_PH = xi_t = max_e |x_e|, P = 1 - (1 - 2 Phi(-k))^m
    return 1 - (1 - 2 * norm.sf(k)) ** m


def test_single_bar_holds_by_the_closed_form_tail():
    # P(|N| > 2 s) = 0.0455 < 2 e^-2 = 0.271: proved on this input without sampling (d_PH <= xi_t)
    cert = check("PH.probabilistic", chain(1, 0.1))
    assert cert.verdict is Verdict.HOLDS and cert.rigor.value == "verified-float"
    assert cert.quantity("P(xi_t > eps)").value == pytest.approx(p_chain(1, 2.0), rel=1e-9)


def test_thirty_equal_bars_refute_the_unlabelled_bound():
    p = p_chain(30, 2.0)
    assert p > 2 * math.exp(-2) + 0.3
    cert = check("PH.probabilistic", certificates.claim("PH.probabilistic").canonical_input())
    assert cert.verdict is Verdict.REFUTED and cert.rigor.value == "empirical"
    assert cert.quantity("P_hat(d_PH > eps)").value == pytest.approx(p, abs=0.08)
    assert cert.quantity("Clopper-Pearson lower").value > cert.bound
    constants = {c.name: c for c in cert.constants}
    assert constants["L_c"].source == "tightest" and "REFUTED for 1 <= L_c" in constants["L_c"].verdict_as_function
    assert "line 2514" in certificates.claim("PH.probabilistic").source


def test_labelled_theorem_fails_below_the_mean():
    # eps = sigma < L_c E[xi_t] ~ 0.12: P ~ 1, the bound 2 exp(-(eps - E xi)^2 / (2 sigma^2)) ~ 0.83
    inp = certificates.claim("PH.probabilistic.labelled").canonical_input()
    e_mean, _ = mean_xi(inp.f, inp.sigma)
    bound = 2 * math.exp(-(inp.eps - e_mean) ** 2 / (2 * inp.sigma ** 2))
    assert p_chain(30, 1.0) > bound + 0.15
    cert = check("PH.probabilistic.labelled", inp)
    assert cert.verdict is Verdict.REFUTED
    assert certificates.claim("PH.probabilistic.labelled").source == "thm:probabilistic_ph_stability"
    # the corrected reading says nothing there (its own assumption), and holds above the mean
    below = check("PH.probabilistic.corrected", inp)
    assert below.verdict is Verdict.ASSUMPTIONS_UNMET
    assert certificates.claim("PH.probabilistic.corrected").reading_of == "PH.probabilistic.labelled"
    above = check("PH.probabilistic.corrected", certificates.claim("PH.probabilistic.corrected").canonical_input())
    assert above.verdict is Verdict.HOLDS


def test_mean_of_the_largest_perturbation_quadrature_vs_monte_carlo():
    f = np.array([1.0, 0.02, 0.5, 0.03])  # two values below eps-scale: the clipping matters
    sigma = 0.05
    e_mean, err = mean_xi(f, sigma)
    rng = np.random.default_rng(7)
    x = rng.normal(0, sigma, (200_000, f.size))
    xi = np.abs(np.maximum(f + x, 0) - f).max(axis=1)
    assert e_mean == pytest.approx(xi.mean(), abs=4 * xi.std() / math.sqrt(xi.size))
    for t in (0.01, 0.04, 0.1):
        assert tail_xi(f, sigma, t) == pytest.approx(np.mean(xi > t), abs=0.005)


@settings(max_examples=20, deadline=None)
@given(ost.connected_weighted_graphs(min_nodes=2, max_nodes=9, weighted=False))
def test_union_find_diagrams_match_the_library(g):
    from onnverify.topology import bottleneck_by_dim, diagrams, from_values

    rng = np.random.default_rng(len(g.edges))
    values = rng.uniform(0, 2, len(g.edges))
    ours = bare_graph_diagrams(np.asarray(g.edges), values, g.n_nodes)
    lib = diagrams(from_values(g.edges, values, g.n_nodes))
    assert np.all(bottleneck_by_dim(lib, ours) == 0)


@pytest.mark.parametrize("hits, n", [(0, 50), (7, 100), (100, 100), (391, 400)])
def test_clopper_pearson_bounds_are_binomial_tails(hits, n):
    lo, hi = _cp(hits, n, 1e-3)
    if hits:
        assert binom.sf(hits - 1, n, lo) == pytest.approx(5e-4, rel=1e-6)
    if hits < n:
        assert binom.cdf(hits, n, hi) == pytest.approx(5e-4, rel=1e-6)


def test_a_user_constant_is_used_as_given():
    cert = check("PH.probabilistic", chain(30, 0.1, lc=3.0))
    assert {c.name: c.source for c in cert.constants}["L_c"] == "user"
    assert cert.verdict is Verdict.HOLDS  # 2 exp(-4 / 18) ~ 1.6 >= 1: no probability exceeds it
    assert cert.rigor.value == "exact"


def test_searches_decide_most_draws():
    cert = certificates.search("PH.probabilistic", max_examples=12, seed=0)
    counts = cert.artifacts["search"]["verdicts"]
    assert counts["REFUTED"] >= 1
    assert counts["INCONCLUSIVE"] <= counts["HOLDS"] + counts["REFUTED"]


# ------------------------------------------------------------------ confidence constants


def test_confidence_constants_arithmetic():
    # sqrt(2 ln 40) = 2.716..., sqrt(2 ln 200) = 3.255...; the paper states 2.45 and 3.03 (= sqrt(2 ln 20), ln 100)
    assert abs(math.sqrt(2 * math.log(40)) - 2.45) > 0.005
    assert abs(math.sqrt(2 * math.log(20)) - 2.45) < 0.005
    cert = check("PH.confidence_constants", ConfidenceInput())
    assert cert.verdict is Verdict.REFUTED and cert.rigor.value == "exact"
    assert cert.quantity("sqrt(2 ln 40)").value == pytest.approx(math.sqrt(2 * math.log(40)))
    corrected = check("PH.confidence_constants.corrected", ConfidenceInput(stated=("2.72", "3.26")))
    assert corrected.verdict is Verdict.HOLDS and corrected.rigor.value == "exact"


@pytest.mark.parametrize("stated", ["2.715", "2.72", "2.725", "2.70"])
def test_confidence_constants_cross_the_rounding_bound(stated):
    holds = abs(math.sqrt(2 * math.log(40)) - float(stated)) <= 0.005
    cert = check("PH.confidence_constants", ConfidenceInput((0.95,), ("40",), (stated,)))
    assert cert.verdict is (Verdict.HOLDS if holds else Verdict.REFUTED)


def test_confidence_searches_draw_the_statements_own_numbers():
    # the corrected statement is never refuted by a decimal we drew ourselves (the old strategy's bug)
    assert certificates.search("PH.confidence_constants.corrected", max_examples=20, seed=0).verdict is Verdict.HOLDS
    assert certificates.search("PH.confidence_constants", max_examples=20, seed=0).verdict is Verdict.REFUTED
