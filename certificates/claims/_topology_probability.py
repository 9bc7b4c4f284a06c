"""Probabilistic PH stability (thm:probabilistic_ph_stability) and its confidence constants
(Probabilistic PH Stability, step 5). Registered through certificates.claims.topology."""

from __future__ import annotations

import dataclasses
import math
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.claim import Evidence
from certificates.claims import _topology_common as tc
from certificates.claims._topology_inputs import ConfidenceInput, NoiseInput
from certificates.core import Assumption, Quantity, Rigor, decide
from certificates.errors import ClaimInputError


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
    decision = decide(measured=measured, bound=bound, sense="<=", band=64 * tc.EPS * 4, rigor=Rigor.VERIFIED_FLOAT,
                      recheck=recheck)
    return Evidence(decision, bound, measured, tuple(quantities),
                    units="L_c sigma (|computed - stated|, bound: half a unit of the last stated decimal)")


@certificates.register
class PHConfidenceConstants(tc.TopologyClaim):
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
        inp = tc.expect_input(input, ConfidenceInput)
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
        inp = tc.expect_input(input, ConfidenceInput)
        args = [Fraction(2) / (1 - Fraction(str(lv))) for lv in inp.levels]
        return _confidence_evidence(inp, args, "2/alpha")

    def canonical_input(self) -> ConfidenceInput:
        return ConfidenceInput(stated=("2.72", "3.26"))


# ------------------------------------------------------------------ PH.probabilistic


@certificates.register
class PHProbabilistic(tc.TopologyClaim):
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

        inp = tc.expect_input(input, NoiseInput)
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
            # same graph every draw: reuse the validated filtration, only the (clipped, >= 0) values change
            d[k] = ph_distance(df, diagrams(dataclasses.replace(f, values=g)))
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
            # the stricter interval not clearing the bound is "not confirmed" (INCONCLUSIVE)
            return bool(strict_lo > bound), Rigor.EMPIRICAL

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
                                       k * s, n_samples=100),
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

