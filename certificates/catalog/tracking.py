"""The claim about tracking a scene sequence: ``T3.tracking`` (claim id of the paper).

T3 is computed from one run of the ONN layer along a :class:`onnverify.SceneSequence` (time
model in :mod:`certificates.catalog._dynamics_common`): ``e_k`` at each transition,
``L_phi = max_k ||phi_k||_2``, ``M = max ||c_dot||`` between transitions, ``T = t_last - t_0``.
A REFUTED verdict is re-checked in ball arithmetic (python-flint) on the run's binary64 states,
so it is exact for that run.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

import certificates
from certificates.registry import Evidence, band_for, tolerance_value
from certificates.catalog import _dynamics_common as dc
from certificates.catalog._dynamics_inputs import TrackingInput, _TrackingBase, canonical_sequence
from certificates.core import Assumption, Decision, FreeConstant, LiteralAssumption, Quantity, Rigor, Verdict, decide

__all__ = ["TrackingInput", "canonical_sequence"]

LIT_LIPSCHITZ = LiteralAssumption("transition_maps_lipschitz",
                                  "transition maps are uniformly Lipschitz with constant L_phi < inf",
                                  "thm:dynamic_tracking")
LIT_M = LiteralAssumption("dynamics_bounded", "the underlying dynamics satisfy ||c_dot_t|| <= M for some M > 0",
                          "thm:dynamic_tracking")


def _tracking_bound(L_phi: float, M: float, mu: float, T: float) -> float:
    """(L_phi M / mu)(1 - e^{-mu T}) (eq:cumulative_tracking); the limit L_phi M T at mu -> 0."""
    if mu == 0:
        return L_phi * M * T
    if math.isinf(mu):
        return 0.0
    return L_phi * M * (-math.expm1(-mu * T)) / mu


def _tightest_mu(total: float, L_phi: float, M: float, T: float) -> float | None:
    """The largest mu > 0 with (L_phi M/mu)(1 - e^{-mu T}) >= total (the bound decreases in mu
    from L_phi M T at 0+ to 0); inf when total == 0; None when no mu > 0 works."""
    from scipy.optimize import brentq

    sup = L_phi * M * T
    if total <= 0:
        return math.inf
    if not total < sup:
        return None
    hi = 1.0 / T
    while _tracking_bound(L_phi, M, hi, T) >= total:
        hi *= 2.0
    lo = hi / 2.0
    while _tracking_bound(L_phi, M, lo, T) < total and lo > 1e-300:
        lo /= 2.0
    return float(brentq(lambda mu: _tracking_bound(L_phi, M, mu, T) - total, lo, hi, xtol=1e-15 * hi, rtol=1e-13))


def sequence_input_from_user(scene: Any) -> TrackingInput | None:
    """The run along ``dc.perturbed_sequence(scene)`` (T3.tracking, T7.adaptation), or ``None`` for
    a scene without one (no scene, no edges, disconnected). A connected scene above
    ``DENSE_MAX`` edges raises :class:`onnverify.errors.OverBudgetError` naming its size and the
    limit (its certificate is INCONCLUSIVE, never silently "not applicable"): the run's transition
    maps and ``L_phi = max_k ||phi_k||_2`` are dense ``m x m``."""
    from certificates.catalog import _onn_common as onn

    if scene is not None and getattr(scene, "n_edges", 0) and getattr(scene, "is_connected", False):
        onn.check_size(int(scene.n_edges), "scene.edges (dense m x m transition maps and their 2-norms)")
    seq = dc.perturbed_sequence(scene)
    return None if seq is None else TrackingInput(seq)


# ---------------------------------------------------------------------------- T3.tracking


@certificates.register
class Tracking(_TrackingBase):
    id = "T3.tracking"
    source = "thm:dynamic_tracking, def:tracking_error, def:piecewise_static, eq:onn_tracking_bound, eq:perf_tracking"
    statement = ("If the transition maps are uniformly L_phi-Lipschitz and ||c_dot_t|| <= M, the cumulative tracking "
                 "error satisfies sum_{k=0}^{N-1} e_k <= (L_phi M / mu)(1 - e^{-mu T}), e_k = ||c_{t_k^+} - "
                 "phi_k(c_{t_k^-})||, mu > 0 'the exponential decay rate', T the total observation time.")
    reading = ("On the layer's run along the sequence (n iterations of T_k evenly spaced on each interval, c_t "
               "piecewise linear through them; c^+ = T_{k+1}(phi_k c^- + o_k), the layer's first update after the "
               "transition): e_k = ||c^+ - (phi_k c^- + o_k)||, L_phi = max_k ||phi_k||_2 (dense 2-norm), "
               "M = max ||c_dot|| between transitions (the tightest valid M: the theorem must hold for every valid "
               "M, the smallest included; M -> 0+ when the layer holds still), T = t_last - t_0. mu: the paper calls "
               "it 'the exponential decay rate' and fixes no value, so unless the user gives one (a number, or "
               "'onn' for the layer's slowest decay rate min_k -ln(rho_k)/(d_k/n)) it is quantified over mu > 0: the "
               "bound decreases in mu from L_phi M T (mu -> 0+) to 0, so the verdict is HOLDS for mu <= mu*, "
               "REFUTED for mu > mu* (mu* the largest valid mu, reported); the certificate says REFUTED only when "
               "the sum fails the bound for every mu > 0 (sum e_k >= L_phi M T), HOLDS only when it holds for every "
               "mu (sum e_k = 0), else INCONCLUSIVE naming mu*. The bound is at most L_phi M/mu for every T "
               "(eq:perf_tracking) while the sum grows with the number of transitions N: with a fixed mu long "
               "sequences must fail; and when the layer holds still between transitions (M = 0) any jump fails. A "
               "refutation is rechecked in ball arithmetic on the run's binary64 states (e_k, M, T recomputed, "
               "L_phi bounded above by sqrt(||phi_k||_1 ||phi_k||_inf)).")
    units = "1 (edge-signal norm)"
    assumption_statements = ("L_phi < inf", "||c_dot|| <= M for some M > 0", "every iterate feasible for its scene")
    literal_assumptions = (LIT_LIPSCHITZ, LIT_M)
    for_all = True
    search_space = ("onnverify.strategies.scene_sequences (up to 4 scenes of up to 6 nodes), 1-8 layer steps per "
                    "interval, the run started at scene 0's x_hat or at its fixed point, mu unspecified (quantified) "
                    "or a user value in [0.05, 5]")

    def from_user(self, scene: Any = None, design: Any = None) -> TrackingInput | None:
        return sequence_input_from_user(scene)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = self._check(input)
        tol = tolerance_value(tolerance)
        seq = inp.sequence
        run = dc.run_onn(seq, steps=inp.steps_per_interval, x0=inp.x0, tolerance=tol)
        e = run.tracking_errors
        total = float(e.sum())
        norms = [t.operator_norm for t in seq.transitions]
        dense_norms = [float(np.linalg.norm(t.matrix.toarray(), 2)) if t.matrix.size else 0.0 for t in seq.transitions]
        L_phi = max(dense_norms)
        rates = run.interval_rates
        M = float(rates.max())
        T = float(seq.times_s[-1] - seq.times_s[0])
        onn_rates = [(-math.log(r) / dt if r and r > 0 else math.inf) for r, dt in zip(run.rates, run.dt_s)
                     if r is not None]
        mu_onn = min(onn_rates) if onn_rates else None
        mu_star = _tightest_mu(total, L_phi, M, T)
        if inp.mu is None:
            mu_used, bound = None, L_phi * M * T
            reading_mu = "not fixed by the paper: quantified over mu > 0 (bound = its sup over mu, L_phi M T)"
        else:
            mu_used = mu_onn if inp.mu == "onn" else float(inp.mu)
            bound = None if mu_used is None else _tracking_bound(L_phi, M, mu_used, T)
            reading_mu = ("the user asked for the layer's own decay rate" if inp.mu == "onn"
                          else "supplied by the user")
        # L_phi: the smallest uniform Lipschitz constant of the affine maps phi_k c + o_k is max_k ||phi_k||_2;
        # M: the smallest valid bound is max ||c_dot|| (M -> 0+ when the layer holds still); both "tightest":
        # the theorem must hold for every valid L_phi and M, the smallest included.
        assumptions = [
            Assumption(LIT_LIPSCHITZ.name, LIT_LIPSCHITZ.statement, bool(math.isfinite(L_phi)),
                       f"L_phi = max_k ||phi_k||_2 = {L_phi:.6g}", source=LIT_LIPSCHITZ.source),
            Assumption(LIT_M.name, LIT_M.statement, bool(math.isfinite(M)),
                       f"max ||c_dot|| = {M:.6g} on the piecewise-linear path" + (
                           " (M -> 0+: the layer holds still between transitions)" if M == 0 else ""),
                       source=LIT_M.source),
        ]
        quantities = [
            Quantity("sum_tracking_errors", total, "1", "sum_k e_k over the N transitions"),
            Quantity("N", float(len(e)), "1", "number of transitions"),
            Quantity("max_tracking_error", float(e.max(initial=0.0)), "1", "max_k e_k"),
            Quantity("L_phi", L_phi, "1", "max_k ||phi_k||_2 (dense 2-norm of each transition matrix)"),
            Quantity("L_phi_sequence", max(norms), "1", "max_k TransitionMap.operator_norm"),
            Quantity("M", M, "1/s", "max ||c_dot|| between transitions (the tightest valid M)"),
            Quantity("T", T, "s", "total observation time t_last - t_0"),
            Quantity("mu", mu_used, "1/s", f"mu used ({reading_mu})"),
            Quantity("mu_tightest", mu_star, "1/s", "largest mu > 0 for which the bound holds on this run "
                     "(inf: any mu; None: no mu > 0 works)"),
            Quantity("mu_onn", mu_onn, "1/s", "slowest decay rate of the layer, min_k -ln(rho_k)/(d_k/n)"),
            Quantity("bound_sup_over_mu", L_phi * M * T, "1", "L_phi M T, the bound's supremum over mu > 0"),
            Quantity("bound_at_mu_onn", None if mu_onn is None else _tracking_bound(L_phi, M, mu_onn, T), "1",
                     "(L_phi M/mu_onn)(1 - e^{-mu_onn T})"),
            Quantity("perf_bound_at_mu_onn", None if not mu_onn else L_phi * M / mu_onn, "1",
                     "L_phi M / mu_onn (eq:perf_tracking, independent of T and N)"),
            Quantity("sum_offsets", float(sum(np.linalg.norm(t.offset) for t in seq.transitions)), "1",
                     "sum_k ||o_k|| (initial values of added edges)"),
        ]
        times = np.asarray(seq.times_s)
        cum = np.cumsum(e)
        plot_bound = [L_phi * M * (t - times[0]) if mu_used is None else _tracking_bound(L_phi, M, mu_used, t - times[0])
                      for t in times[1:]]
        artifacts = {"plots": [{
            "type": "series", "title": "T3.tracking: cumulative tracking error vs the bound",
            "x": [float(t) for t in times[1:]], "ys": {"sum_{j<=k} e_j": [float(c) for c in cum],
                                                       "bound (T = t_k - t_0)": [float(b) for b in plot_bound]},
            "xlabel": "t (s)", "ylabel": "cumulative error"}]}
        band = band_for(tolerance, total, bound if bound is not None else 0.0)

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import compare

            lhs = flint.arb(0)
            for k, tr in enumerate(seq.transitions):
                lhs += dc.arb_diff_norm(run.x_plus[k].tolist(), dc.arb_apply(tr, run.x_minus[k]))
            M_b = flint.arb(0)
            for k, its in enumerate(run.iterates):
                dt = (flint.arb(float(seq.times_s[k + 1])) - flint.arb(float(seq.times_s[k]))) / run.steps
                for j in range(its.shape[0] - 1):
                    M_b = M_b.max(dc.arb_diff_norm(its[j + 1].tolist(), its[j].tolist()) / dt)
            T_b = flint.arb(float(seq.times_s[-1])) - flint.arb(float(seq.times_s[0]))
            # ||phi_k||_2 <= sqrt(||phi_k||_1 ||phi_k||_inf), computed in balls from the exact entries: an upper
            # bound of L_phi, so a violation confirmed with it holds for the true L_phi.
            L_b = flint.arb(0)
            for tr in seq.transitions:
                Mk = abs(tr.matrix.toarray())
                if Mk.size:
                    n1 = max(sum((flint.arb(float(v)) for v in col), flint.arb(0)) for col in Mk.T)
                    ni = max(sum((flint.arb(float(v)) for v in row), flint.arb(0)) for row in Mk)
                    L_b = L_b.max((n1 * ni).sqrt())
            if mu_used is None:
                rhs = L_b * M_b * T_b
            elif math.isinf(mu_used):
                rhs = flint.arb(0)
            else:
                mu_b = flint.arb(mu_used)
                rhs = L_b * M_b * (1 - (-mu_b * T_b).exp()) / mu_b
            holds = compare(lhs, rhs, "<=")
            # a straddling enclosure ran and decided nothing: not confirmed (False, INCONCLUSIVE), never
            # "no recheck exists" (None, REFUTED at the float rigor in core.decide)
            return holds is False, Rigor.VERIFIED_FLOAT

        decision = decide(measured=total, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=run.records, recheck=recheck)
        if inp.mu is None:
            function = (f"REFUTED for every mu > 0 (sum e_k = {total:.6g} >= L_phi M T = {L_phi * M * T:.6g})"
                        if mu_star is None else
                        "HOLDS for every mu > 0 (sum e_k = 0)" if math.isinf(mu_star) else
                        f"HOLDS for mu <= {mu_star:.6g}, REFUTED for mu > {mu_star:.6g}")
            if decision.verdict is Verdict.REFUTED:
                decision = dataclasses.replace(decision, reason=f"fails for every mu > 0: {decision.reason}")
            elif decision.verdict is Verdict.HOLDS and not (mu_star is not None and math.isinf(mu_star)):
                decision = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, decision.slack,
                                    f"the paper leaves mu free: {function} (mu_onn = {mu_onn!r}, the layer's rate)")
            mu_constant = FreeConstant("mu", "quantified", None, "1/s", "mu > 0 ('the exponential decay rate', "
                                       "not fixed by the paper)", function,
                                       None if mu_star is None or math.isinf(mu_star) else mu_star)
        else:
            mu_constant = FreeConstant("mu", "user", mu_used, "1/s", "mu > 0", "")
        constants = (
            mu_constant,
            FreeConstant("L_phi", "tightest", L_phi, "1", "any L_phi >= max_k ||phi_k||_2; a larger one only weakens "
                         "the bound"),
            FreeConstant("M", "tightest", M, "1/s", "any M > 0 with M >= max ||c_dot||; a larger one only weakens "
                         "the bound"),
        )
        return Evidence(decision, bound, total, tuple(quantities), tuple(assumptions), tuple(run.records), artifacts,
                        constants=constants)
