"""Trace-predictor claims (certificates/catalog/ortsf_trace.py): ORTSF.predictor_lipschitz,
ORTSF.prediction_error, ORTSF.continuity. Expected outcomes come from closed forms computed
here (the predictor's operator norms, Taylor remainders, the gain of a static chain)."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import certificates
from certificates.catalog import ortsf_trace as ot
from certificates.catalog.ortsf_trace import ContinuityInput, PredictionInput, PredictorInput, Trace
from certificates.core import Rigor, Verdict
from certificates.errors import ClaimInputError
from onnverify.ortsf import FiniteDifferencePredictor, LoopDesign

IDS = ["ORTSF.predictor_lipschitz", "ORTSF.prediction_error", "ORTSF.prediction_error.corrected", "ORTSF.continuity"]


# ---------------------------------------------------------------- ORTSF.predictor_lipschitz


@pytest.mark.parametrize(("delta", "h"), [(0.02, 0.02), (0.1, 0.03), (0.01, 0.5)])
def test_predictor_euclidean_constant_exceeds_one_plus_r(delta, h):
    # with the user's L_phi = 1/h the claimed L_P is 1 + r < sqrt((1+r)^2 + r^2)
    r = delta / h
    cert = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(delta, h, L_phi=1 / h))
    assert cert.measured == pytest.approx(math.sqrt((1 + r) ** 2 + r**2), rel=1e-12)
    assert cert.bound == pytest.approx(1 + r, rel=1e-12)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT


@pytest.mark.parametrize(("delta", "h"), [(0.02, 0.02), (0.1, 0.03), (0.01, 0.5)])
def test_predictor_without_L_phi_reports_the_threshold(delta, h):
    r = delta / h
    cert = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(delta, h))
    X = (math.sqrt((1 + r) ** 2 + r**2) - 1) / delta
    (L_phi,) = [c for c in cert.constants if c.name == "L_phi"]
    assert L_phi.source == "quantified" and L_phi.threshold == pytest.approx(X, rel=1e-12)
    assert cert.verdict is Verdict.INCONCLUSIVE and cert.rigor is not Rigor.EXACT
    assert f"{X:.12g}" in cert.reason


@pytest.mark.parametrize("factor", [0.99, 1.01])
def test_predictor_verdict_crosses_at_the_exact_constant(factor):
    delta, h = 0.05, 0.1
    exact = math.hypot(1.5, 0.5)
    L_phi = factor * (exact - 1) / delta  # 1 + delta L_phi = exact at factor 1
    cert = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(delta, h, L_phi=L_phi))
    assert cert.verdict is (Verdict.HOLDS if factor > 1 else Verdict.REFUTED)


@pytest.mark.parametrize(("norm", "L_phi_h", "verdict"), [
    ("current", 1.0, Verdict.HOLDS),  # 1 + r = 1 + r exactly (binary values): decided exactly
    ("max", 2.0, Verdict.HOLDS),      # 1 + 2r = 1 + 2r exactly
    ("max", 2.1, Verdict.HOLDS),
    ("max", 1.0, Verdict.REFUTED),
])
def test_predictor_other_history_norms(norm, L_phi_h, verdict):
    # delta = 0.5, h = 0.25 and L_phi = L_phi_h / h are exact in binary, so the ties are exact
    cert = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(0.5, 0.25, L_phi=L_phi_h / 0.25, norm=norm))
    assert cert.verdict is verdict and cert.rigor is Rigor.EXACT


def test_predictor_zero_horizon_is_the_identity():
    cert = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(0.0, 0.1))
    assert cert.measured == pytest.approx(1.0)
    assert cert.verdict is Verdict.HOLDS and cert.rigor is Rigor.EXACT  # ||P|| = 1 = 1 + 0 L_phi for every L_phi


def test_predictor_constant_not_attained_is_inconclusive(monkeypatch):
    def half(self, *, shape=(1,), norm="euclidean"):
        e = np.ones(shape)
        return (e, e), (np.zeros(shape), np.zeros(shape))  # (1, 1): stretched by 1, not by L_P

    monkeypatch.setattr(FiniteDifferencePredictor, "attaining_histories", half)
    cert = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(0.02, 0.02))
    assert cert.verdict is Verdict.INCONCLUSIVE and "inaccurate" in cert.reason


# ---------------------------------------------------------------- ORTSF.prediction_error


def sine(**kw) -> dict:
    return {"kind": "sinusoid", "amplitude": 1.0, "omega_rad_s": 1.0, **kw}


def test_prediction_error_fails_across_a_turn():
    # R = sin, t = pi/2, h = delta = pi/2: P = 1 + (pi/2)(1 - 0)/(pi/2) = 2, R(pi) = 0; M = 1
    cert = certificates.check("ORTSF.prediction_error", PredictionInput(sine(), math.pi / 2, math.pi / 2, math.pi / 2))
    assert cert.measured == pytest.approx(2.0, abs=1e-12)
    assert cert.bound == pytest.approx(math.pi / 2, rel=1e-12)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.VERIFIED_FLOAT


def test_prediction_error_holds_for_a_short_horizon_on_a_slope():
    # at t = 0 the sine is nearly linear: error = O(delta (h + delta)) << M delta ~ delta
    cert = certificates.check("ORTSF.prediction_error", PredictionInput(sine(), 0.0, 0.1, 0.1))
    assert cert.verdict is Verdict.HOLDS
    assert cert.measured <= 0.5 * 0.1 * 0.2 * 1.0 + 1e-15  # delta (h + delta) max|R''| / 2


def test_prediction_error_is_zero_on_a_line():
    cert = certificates.check("ORTSF.prediction_error",
                              PredictionInput({"kind": "polynomial", "coefficients": [3.0, 1.0]}, 0.7, 0.2, 0.1))
    assert cert.measured == pytest.approx(0.0, abs=1e-14) and cert.bound == pytest.approx(3.0 * 0.2)
    assert cert.verdict is Verdict.HOLDS


@pytest.mark.parametrize("L_phi", [None, 0.9, 1.0, 1.1])
def test_prediction_error_quadratic_centred_window_attains_the_bound(L_phi):
    # R = a t^2 at t = (h - delta)/2: error = |a| delta (h + delta) = M delta exactly (binary values)
    a, delta, h = 2.0, 0.25, 0.5
    t = (h - delta) / 2
    cert = certificates.check("ORTSF.prediction_error",
                              PredictionInput({"kind": "polynomial", "coefficients": [a, 0.0, 0.0]}, t, delta, h,
                                              L_phi=L_phi))
    assert cert.measured == pytest.approx(a * delta * (h + delta), rel=1e-12)
    assert cert.quantity("M").value == pytest.approx(a * (h + delta), rel=1e-12)
    # L_phi < 1 is not a Lipschitz constant of the identity (the transition map on one complex)
    expected = {None: Verdict.HOLDS, 0.9: Verdict.ASSUMPTIONS_UNMET, 1.0: Verdict.HOLDS, 1.1: Verdict.HOLDS}[L_phi]
    assert cert.verdict is expected
    if L_phi in (None, 1.0):
        assert cert.rigor is Rigor.EXACT  # the tie is decided in rationals


@settings(max_examples=25, deadline=None)
@given(certificates.claim("ORTSF.prediction_error").strategy())
def test_prediction_error_never_exceeds_twice_M_delta(inp):
    # error = delta |mean R' on [t-h, t] - mean R' on [t, t+delta]| <= 2 M delta, for every trace
    cert = certificates.check("ORTSF.prediction_error", inp)
    M, d = cert.quantity("M").value, inp.horizon_s
    assert cert.measured <= 2 * M * d * (1 + 1e-9) + 1e-12
    if cert.verdict is Verdict.REFUTED:
        assert cert.measured > cert.bound


# ---------------------------------------------------------------- ORTSF.continuity


def static_chain(k: float = 2.0, delay_s: float = 0.05, **kw) -> ContinuityInput:
    """F = k P: its gain at w = pi/h is k (1 + 2r), above the claimed k (1 + r)."""
    design = LoopDesign(ct.tf([1.0], [1.0, 1.0]), k, delay_s=delay_s)
    return ContinuityInput(design, **kw)


def test_continuity_static_chain_attains_patch_b_at_the_predictor_peak():
    inp = static_chain(trace={"kind": "sinusoid", "amplitude": 1.0, "omega_rad_s": math.pi / 0.05})
    cert = certificates.check("ORTSF.continuity", inp)
    assert cert.bound == pytest.approx(2.0 * 3.0, rel=1e-9)  # k (1 + 2r), Patch-B's L_P, r = 1
    assert cert.measured == pytest.approx(2.0 * 3.0, rel=2e-2)  # k |P(j pi/h)| = k (1 + 2r), up to the transient
    assert cert.verdict is Verdict.HOLDS


def test_continuity_with_L_phi_one_over_h_breaks_patch_b_hypothesis():
    # L_P = 1 + r < ||P||_Hinf = 1 + 2r: P is not L_P-Lipschitz, which Patch-B's theorem assumes
    inp = static_chain(trace={"kind": "sinusoid", "amplitude": 1.0, "omega_rad_s": math.pi / 0.05}, L_phi=1 / 0.05)
    cert = certificates.check("ORTSF.continuity", inp)
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET and "predictor_lipschitz" in cert.reason


@pytest.mark.parametrize("L_phi_h", [1.9, 2.1])
def test_continuity_crosses_with_the_predictor_constant(L_phi_h):
    inp = static_chain(L_phi=L_phi_h / 0.05)  # default trace: the worst grid frequency, an odd multiple of pi/h
    cert = certificates.check("ORTSF.continuity", inp)
    # L_P = 1 + L_phi h r >= ||P||_Hinf = 1 + 2r iff L_phi h >= 2 (Patch-B's hypothesis on P)
    assert cert.verdict is (Verdict.HOLDS if L_phi_h > 2 else Verdict.ASSUMPTIONS_UNMET)


def test_continuity_slow_trace_holds():
    cert = certificates.check("ORTSF.continuity", static_chain(trace=sine(omega_rad_s=0.5)))
    assert cert.verdict is Verdict.HOLDS and cert.measured < cert.bound


def test_continuity_improper_controller_is_assumptions_unmet():
    design = LoopDesign(ct.tf([1.0], [1.0, 1.0, 0.0]), ct.tf([0.1, 1.0], [1.0]), delay_s=0.05)
    cert = certificates.check("ORTSF.continuity", ContinuityInput(design))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET


def test_continuity_unresolved_simulation_is_inconclusive(monkeypatch):
    real = ot._simulate

    calls: list[float] = []

    def jittery(chain, inp, step, m, duration):
        out = real(chain, inp, step, m, duration)
        calls.append(step)  # the fine simulation comes first: only it is perturbed
        return {**out, "ratio_l2": out["ratio_l2"] * (1.5 if len(calls) == 1 else 1.0)}

    monkeypatch.setattr(ot, "_simulate", jittery)
    cert = certificates.check("ORTSF.continuity", static_chain(trace=sine(omega_rad_s=0.5)))
    assert cert.verdict is Verdict.INCONCLUSIVE and "inaccurate" in cert.reason


# ---------------------------------------------------------------- replay, bad inputs, from_user


@pytest.mark.parametrize("claim_id", IDS)
def test_canonical_certificates_replay(claim_id):
    cert = certificates.check(claim_id, certificates.claim(claim_id).canonical_input())
    again = certificates.replay(cert.to_dict())
    assert again.verdict is cert.verdict and again.measured == cert.measured and again.bound == cert.bound


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: PredictorInput(-0.1, 0.1), "horizon_s"),
        (lambda: PredictorInput(0.1, 0.0), "history_s"),
        (lambda: PredictorInput(0.1, 0.1, norm="l1"), "norm"),
        (lambda: PredictorInput(0.1, 0.1, L_phi=float("nan")), "L_phi"),
        (lambda: PredictionInput({"kind": "spline"}, 0.0, 0.1, 0.1), "trace.kind"),
        (lambda: PredictionInput({"kind": "polynomial", "coefficients": []}, 0.0, 0.1, 0.1), "coefficients"),
        (lambda: PredictionInput({"kind": "sinusoid", "omega_rad_s": -1.0}, 0.0, 0.1, 0.1), "omega_rad_s"),
        (lambda: PredictionInput({"kind": "sinusoid", "colour": 1}, 0.0, 0.1, 0.1), "unknown field"),
        (lambda: PredictionInput(sine(), float("inf"), 0.1, 0.1), "t_s"),
        (lambda: ContinuityInput("design"), "design"),
        (lambda: ContinuityInput(LoopDesign(ct.tf([1.0], [1.0, 1.0]), 1.0)), "history_s"),
        (lambda: static_chain(shift_s=-1.0), "shift_s"),
        (lambda: static_chain(delay_s=1e-12), "history_s"),
    ],
)
def test_bad_inputs_raise_naming_the_field(build, match):
    with pytest.raises(ClaimInputError, match=match):
        build()


def test_from_user_uses_the_design_delay():
    design = LoopDesign(ct.tf([1.0], [1.0, 1.0]), 2.0, delay_s=0.1)
    p = certificates.claim("ORTSF.predictor_lipschitz").from_user(design=design)
    assert p.horizon_s == p.history_s == 0.1
    c = certificates.claim("ORTSF.continuity").from_user(design=design)
    assert c.shift_s == 0.1 and c.trace.kind == "sinusoid"
    e = certificates.claim("ORTSF.prediction_error").from_user(design=design)
    assert e.horizon_s == 0.1
    assert certificates.claim("ORTSF.continuity").from_user(design=design.with_delay(0.0)) is None
    assert certificates.claim("ORTSF.continuity").from_user(scene=object()) is None


def test_trace_derivative_bound_is_certified_above_the_exact_max():
    tr = Trace("polynomial", coefficients=(1.0, -2.0, 0.5, 3.0))
    exact = tr.max_abs_derivative(-1.0, 2.0)
    grid = np.abs(tr.derivative(np.linspace(-1.0, 2.0, 100001))).max()
    assert exact >= grid - 1e-9
    assert float(tr.arb_sup_abs_derivative(-1.0, 2.0, 512).upper()) >= exact


# ---------------------------------------------------------------- ORTSF.prediction_error.corrected


def test_corrected_prediction_error_is_attained_by_a_centred_quadratic():
    # error = |a| delta (h + delta) and K = 2|a|: delta (h + delta) K / 2 is the error itself
    a, delta, h = 2.0, 0.3, 0.5
    inp = PredictionInput({"kind": "polynomial", "coefficients": [a, 0.0, 0.0]}, (h - delta) / 2, delta, h)
    cert = certificates.check("ORTSF.prediction_error.corrected", inp)
    assert cert.bound == pytest.approx(a * delta * (h + delta), rel=1e-12)
    # 0.3 and 0.5 are not binary: the exact decision is on the binary64 values, so it is the
    # rational comparison, not a tie; with binary values it is an exact tie (HOLDS exactly)
    assert cert.verdict is Verdict.HOLDS and cert.rigor is Rigor.EXACT
    tie = PredictionInput({"kind": "polynomial", "coefficients": [a, 0.0, 0.0]}, 0.125, 0.25, 0.5)
    exact = certificates.check("ORTSF.prediction_error.corrected", tie)
    assert exact.measured == exact.bound and exact.verdict is Verdict.HOLDS and exact.rigor is Rigor.EXACT


def test_corrected_prediction_error_holds_where_the_paper_bound_fails():
    inp = PredictionInput(sine(), math.pi / 2, math.pi / 2, math.pi / 2)
    assert certificates.check("ORTSF.prediction_error", inp).verdict is Verdict.REFUTED
    cert = certificates.check("ORTSF.prediction_error.corrected", inp)
    assert cert.bound == pytest.approx(0.5 * (math.pi / 2) * math.pi * 1.0, rel=1e-12)  # K = 1
    assert cert.verdict is Verdict.HOLDS


@settings(max_examples=25, deadline=None)
@given(certificates.claim("ORTSF.prediction_error").strategy())
def test_corrected_prediction_error_is_never_refuted(inp):
    cert = certificates.check("ORTSF.prediction_error.corrected", inp)
    assert cert.verdict is not Verdict.REFUTED
    assert cert.measured <= cert.bound * (1 + 1e-9) + 1e-12
