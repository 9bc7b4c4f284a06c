"""The ORTSF trace claims under issue 13's rules: the paper's literal assumptions on every path,
every constant with its source (L_phi quantified, the user's or the tightest; Patch-B's L_P),
tight cases decided exactly, the time-unit dependence of 1 + delta L_phi, canonical inputs that
exercise their claims, a search that never crashes, and a second, independent computation of
each decisive quantity (SVD, vertex enumeration and power iteration for ||P||; quadrature and
scipy's bounded minimizer for the prediction error and M; a frequency sweep with scipy's
minimizer and python-control's frequency response for the Hinf gains)."""

from __future__ import annotations

import math

import control as ct
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, optimize

import certificates
from certificates.catalog.ortsf_trace import ContinuityInput, PredictionInput, PredictorInput, certified_hinf_upper
from certificates.core import Rigor, Verdict
from certificates.errors import ClaimInputError
from onnverify.ortsf import LoopDesign
from onnverify.ortsf.analysis import hinf_norm

IDS = ["ORTSF.predictor_lipschitz", "ORTSF.prediction_error", "ORTSF.prediction_error.corrected", "ORTSF.continuity"]


def sine(**kw) -> dict:
    return {"kind": "sinusoid", "amplitude": 1.0, "omega_rad_s": 1.0, **kw}


def static_chain(k: float = 2.0, delay_s: float = 0.05, plant_tau_s: float = 1.0, **kw) -> ContinuityInput:
    """F = k P (the plant is not part of F)."""
    return ContinuityInput(LoopDesign(ct.tf([1.0], [plant_tau_s, 1.0]), k, delay_s=delay_s), **kw)


# ---------------------------------------------------------------- literal assumptions, every path


def _path_inputs() -> list[tuple[str, object]]:
    improper = LoopDesign(ct.tf([1.0], [1.0, 1.0, 0.0]), ct.tf([0.1, 1.0], [1.0]), delay_s=0.05)
    quad = {"kind": "polynomial", "coefficients": [2.0, 0.0, 0.0]}
    return [
        *[(i, certificates.claim(i).canonical_input()) for i in IDS],
        ("ORTSF.predictor_lipschitz", PredictorInput(0.0, 0.1)),  # delta = 0: decided for every L_phi
        ("ORTSF.predictor_lipschitz", PredictorInput(0.1, 0.1, L_phi=1.0)),  # the user's L_phi
        ("ORTSF.prediction_error", PredictionInput(quad, 0.125, 0.25, 0.5, L_phi=0.9)),  # ASSUMPTIONS_UNMET
        ("ORTSF.prediction_error.corrected", PredictionInput(quad, 0.125, 0.0, 0.5)),  # delta = 0
        ("ORTSF.continuity", ContinuityInput(improper)),  # early return: ||C|| infinite
        ("ORTSF.continuity", static_chain(L_phi=1.0)),  # early return: P not L_P-Lipschitz
    ]


@pytest.mark.parametrize(("claim_id", "inp"), _path_inputs())
def test_every_certificate_checks_every_literal_assumption(claim_id, inp):
    claim = certificates.claim(claim_id)
    cert = certificates.check(claim_id, inp)
    by_name = {a.name: a for a in cert.assumptions}
    assert claim.literal_assumptions
    for lit in claim.literal_assumptions:
        assert lit.name in by_name, f"{claim_id}: {lit.name} missing on {inp!r}"
        assert by_name[lit.name].source == lit.source and lit.source
        assert by_name[lit.name].literal is True
    for constant in cert.constants:
        assert constant.source in ("paper", "user", "tightest", "quantified")
    if cert.verdict is Verdict.ASSUMPTIONS_UNMET:
        failed = [a.name for a in cert.assumptions if a.holds is False]
        assert failed and all(name in cert.reason for name in failed)


def test_claims_are_for_all_and_name_their_search_space():
    for claim_id in IDS:
        claim = certificates.claim(claim_id)
        assert claim.for_all and claim.search_space and not claim.decides_statement
    corrected = certificates.claim("ORTSF.prediction_error.corrected")
    assert corrected.reading_of == "ORTSF.prediction_error" and corrected.relaxation


# ---------------------------------------------------------------- ORTSF.predictor_lipschitz


def _svd_norm(r: float, dim: int = 3) -> float:
    eye = np.eye(dim)
    return float(np.linalg.svd(np.hstack([(1 + r) * eye, -r * eye]), compute_uv=False)[0])


def _power_iteration_norm(r: float, iterations: int = 200) -> float:
    A = np.array([[1 + r, -r]])
    v = np.array([1.0, 0.3])
    for _ in range(iterations):
        v = A.T @ (A @ v)
        v /= np.linalg.norm(v)
    return float(np.linalg.norm(A @ v))


def _max_norm_by_vertices(r: float) -> float:
    # ||(1+r) a - r b|| over max(|a|, |b|) <= 1 is convex in (a, b): its max is at a vertex
    return max(abs((1 + r) * a - r * b) for a in (-1.0, 1.0) for b in (-1.0, 1.0))


@settings(max_examples=30, deadline=None)
@given(st.floats(1e-4, 1.0), st.floats(1e-3, 1.0))
def test_predictor_norm_matches_svd_power_iteration_and_vertices(delta, h):
    r = delta / h
    euclid = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(delta, h)).measured
    assert euclid == pytest.approx(_svd_norm(r), rel=1e-12)
    assert euclid == pytest.approx(_power_iteration_norm(r), rel=1e-9)
    biggest = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(delta, h, norm="max")).measured
    assert biggest == pytest.approx(_max_norm_by_vertices(r), rel=1e-12)


@pytest.mark.parametrize("norm", ["euclidean", "max", "current"])
def test_predictor_threshold_separates_refuted_from_holds(norm):
    delta, h = 0.03, 0.02
    X = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(delta, h, norm=norm)).quantity(
        "L_phi_threshold").value
    # within 1e-9 of the threshold the float margin lies in the band: the exact decision decides
    below = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(delta, h, L_phi=X * (1 - 1e-9), norm=norm))
    above = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(delta, h, L_phi=X * (1 + 1e-9), norm=norm))
    assert below.verdict is Verdict.REFUTED and below.rigor is Rigor.EXACT
    assert above.verdict is Verdict.HOLDS and above.rigor is Rigor.EXACT


def test_predictor_exact_tie_and_one_ulp_below():
    # delta = 0.5, h = 0.25 (r = 2), max norm: ||P|| = 5 = 1 + 0.5 * 8 exactly
    tie = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(0.5, 0.25, L_phi=8.0, norm="max"))
    assert tie.verdict is Verdict.HOLDS and tie.rigor is Rigor.EXACT and tie.slack == 0.0
    below = certificates.check("ORTSF.predictor_lipschitz",
                               PredictorInput(0.5, 0.25, L_phi=float(np.nextafter(8.0, 0.0)), norm="max"))
    assert below.verdict is Verdict.REFUTED and below.rigor is Rigor.EXACT


def test_predictor_canonical_input_exercises_the_threshold():
    claim = certificates.claim("ORTSF.predictor_lipschitz")
    inp = claim.canonical_input()
    cert = certificates.check(claim.id, inp)
    (L_phi,) = cert.constants
    assert L_phi.source == "quantified" and cert.verdict is Verdict.INCONCLUSIVE
    X = L_phi.threshold
    assert 0 < X < 2 / inp.history_s  # Patch-B's L_phi >= 2/h is above it: Patch-B's L_P holds
    assert cert.quantity("L_P_patch_b").value >= cert.measured
    low = certificates.check(claim.id, PredictorInput(inp.horizon_s, inp.history_s, L_phi=X / 2))
    high = certificates.check(claim.id, PredictorInput(inp.horizon_s, inp.history_s, L_phi=2 / inp.history_s))
    assert low.verdict is Verdict.REFUTED and high.verdict is Verdict.HOLDS


def test_predictor_verdict_under_a_fixed_L_phi_flips_with_the_time_unit():
    # the same predictor (r = 1) with times in s and in ms, the number L_phi = 60 kept
    seconds = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(0.02, 0.02, L_phi=60.0))
    millis = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(20.0, 20.0, L_phi=60.0))
    assert seconds.measured == millis.measured == pytest.approx(math.sqrt(5))
    assert seconds.verdict is Verdict.REFUTED and millis.verdict is Verdict.HOLDS
    assert seconds.quantity("dimensionally_consistent").value == 0.0
    u = seconds.quantity("time_unit_at_flip_s").value
    assert u == pytest.approx(0.02 * 60.0 / (math.sqrt(5) - 1), rel=1e-12)
    for factor, verdict in ((0.9, Verdict.HOLDS), (1.1, Verdict.REFUTED)):
        unit = u * factor  # time measured in units of `unit` seconds
        cert = certificates.check("ORTSF.predictor_lipschitz", PredictorInput(0.02 / unit, 0.02 / unit, L_phi=60.0))
        assert cert.verdict is verdict


# ---------------------------------------------------------------- ORTSF.prediction_error


def _error_by_quadrature(R_prime, t: float, d: float, h: float) -> float:
    """delta |mean of R' on [t-h, t] - mean of R' on [t, t+delta]| (the integral form of the error)."""
    past = integrate.quad(R_prime, t - h, t, epsabs=1e-13, epsrel=1e-12, limit=200)[0] / h
    future = integrate.quad(R_prime, t, t + d, epsabs=1e-13, epsrel=1e-12, limit=200)[0] / d
    return d * abs(past - future)


def _max_by_minimizer(f, a: float, b: float) -> float:
    grid = np.linspace(a, b, 20001)
    values = np.abs(f(grid))
    k = int(np.argmax(values))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    best = optimize.minimize_scalar(lambda s: -abs(f(s)), bounds=(lo, hi), method="bounded",
                                    options={"xatol": 1e-13})
    return max(float(values.max()), -float(best.fun))


@settings(max_examples=30, deadline=None)
@given(certificates.claim("ORTSF.prediction_error").strategy())
def test_prediction_error_and_M_match_quadrature_and_a_minimizer(inp):
    cert = certificates.check("ORTSF.prediction_error", inp)
    R, t, d, h = inp.trace, inp.t_s, inp.horizon_s, inp.history_s
    error = _error_by_quadrature(lambda s: float(R.derivative(s)), t, d, h)
    M = _max_by_minimizer(lambda s: R.derivative(s), t - h, t + d)
    scale = 1.0 + float(np.max(np.abs(R.value(np.array([t - h, t, t + d])))))
    assert cert.measured == pytest.approx(error, abs=1e-9 * scale)
    assert cert.quantity("M").value == pytest.approx(M, rel=1e-8, abs=1e-12)
    if cert.verdict is Verdict.REFUTED:
        assert error > M * d + 1e-9 * scale
    elif cert.verdict is Verdict.HOLDS:
        assert error <= M * d + 1e-9 * scale


def test_prediction_error_known_answer_quadratic():
    # R = a t^2: P - R(t + delta) = -a delta (h + delta) for every t (closed form)
    a, d, h = -1.5, 0.375, 0.25
    for t in (-1.0, 0.0, 0.7):
        cert = certificates.check("ORTSF.prediction_error",
                                  PredictionInput({"kind": "polynomial", "coefficients": [a, 0.0, 0.0]}, t, d, h))
        assert cert.measured == pytest.approx(abs(a) * d * (h + d), rel=1e-12)
        assert cert.quantity("M").value == pytest.approx(2 * abs(a) * max(abs(t - h), abs(t + d)), rel=1e-12)
        assert cert.verdict is Verdict.HOLDS  # |a| d (h + d) <= 2|a| d max(|t - h|, |t + d|): window length h + d


def test_prediction_error_canonical_refutes_with_every_literal_assumption_met():
    claim = certificates.claim("ORTSF.prediction_error")
    cert = certificates.check(claim.id, claim.canonical_input())
    assert cert.verdict is Verdict.REFUTED
    assert all(a.holds is True for a in cert.assumptions)
    L_phi = {c.name: c for c in cert.constants}["L_phi"]
    assert L_phi.source == "tightest" and L_phi.value == 1.0 and L_phi.threshold > 1.0
    inp = claim.canonical_input()
    error = _error_by_quadrature(lambda s: float(inp.trace.derivative(s)), inp.t_s, inp.horizon_s, inp.history_s)
    M = _max_by_minimizer(lambda s: inp.trace.derivative(s), inp.t_s - inp.history_s, inp.t_s + inp.horizon_s)
    assert error > M * inp.horizon_s  # the independent numbers refute it too
    # nor does it rest on M taken over the window only: the sup of |R'| over all t is below the threshold too
    M_const = {c.name: c for c in cert.constants}["M"]
    assert cert.quantity("M_all_time").value == pytest.approx(2 * math.pi)
    assert 2 * math.pi < M_const.threshold


def test_corrected_canonical_is_not_vacuous():
    inp = certificates.claim("ORTSF.prediction_error").canonical_input()
    cert = certificates.check("ORTSF.prediction_error.corrected", inp)
    assert cert.verdict is Verdict.HOLDS and 0.5 * cert.bound < cert.measured <= cert.bound


def test_tiny_leading_coefficient_no_longer_crashes():
    # np.roots overflowed on a subnormal leading coefficient (the seeded search's LinAlgError)
    inp = PredictionInput({"kind": "polynomial", "coefficients": [5e-324, 1.0, -2.0, 0.5]}, 0.3, 0.2, 0.1)
    for claim_id in ("ORTSF.prediction_error", "ORTSF.prediction_error.corrected"):
        cert = certificates.check(claim_id, inp)
        assert cert.verdict is Verdict.HOLDS and cert.rigor is Rigor.EXACT
    M = _max_by_minimizer(lambda s: inp.trace.derivative(s), 0.2, 0.5)
    assert certificates.check("ORTSF.prediction_error", inp).quantity("M").value == pytest.approx(M, rel=1e-12)


def test_overflowing_trace_is_a_clear_input_error():
    with pytest.raises(ClaimInputError, match="overflows"):
        PredictionInput({"kind": "polynomial", "coefficients": [1e300, 0.0, 0.0, 0.0]}, 1e10, 0.1, 0.1)


@pytest.mark.parametrize("claim_id", ["ORTSF.prediction_error", "ORTSF.prediction_error.corrected"])
def test_seeded_search_does_not_crash(claim_id):
    cert = certificates.search(claim_id, max_examples=40, seed=0)
    counts = cert.artifacts["search"]["verdicts"]
    if claim_id == "ORTSF.prediction_error":
        assert cert.verdict is Verdict.REFUTED  # a literal counterexample is found
        assert all(a.holds is True for a in cert.assumptions)
        again = certificates.replay(cert)
        assert again.verdict is Verdict.REFUTED
    else:
        assert counts["REFUTED"] == 0  # the second-order bound is a theorem
    assert counts["INCONCLUSIVE"] <= 4


def test_predictor_search_finds_nothing_to_refute():
    cert = certificates.search("ORTSF.predictor_lipschitz", max_examples=20, seed=0)
    counts = cert.artifacts["search"]["verdicts"]
    assert counts["REFUTED"] == 0 and counts["ASSUMPTIONS_UNMET"] == 0


# ---------------------------------------------------------------- ORTSF.continuity


def _hinf_by_sweep(tf) -> float:
    w = np.logspace(-4, 7, 200001)
    mag = np.abs(np.asarray(ct.frequency_response(tf, w).magnitude).ravel())
    k = int(np.argmax(mag))
    if k == w.size - 1:
        return float(mag[k])
    res = optimize.minimize_scalar(lambda lw: -float(np.abs(tf(1j * 10**lw))), bounds=(np.log10(w[max(k - 1, 0)]),
                                   np.log10(w[k + 1])), method="bounded", options={"xatol": 1e-12})
    return max(float(mag[k]), -float(res.fun))


@pytest.mark.parametrize("tf", [ct.tf([1.0], [1.0, 0.4, 1.0]), ct.tf([2.0, 4.0], [0.002, 1.0]),
                                ct.tf([1.0, 0.5], [1.0, 3.0, 2.0]), ct.tf([0.3, 1.0], [1.0, 1.0])])
def test_hinf_norm_matches_a_sweep_and_is_certified(tf):
    value, _ = hinf_norm(tf)
    sweep = _hinf_by_sweep(tf)
    assert value == pytest.approx(sweep, rel=1e-6)
    assert value >= sweep * (1 - 1e-9)
    gamma = certified_hinf_upper(tf, value)
    assert gamma is not None and float(gamma) >= value
    assert certified_hinf_upper(tf, 0.99 * value) is None  # a bound below the norm is never certified


def test_continuity_violation_from_a_wrong_gain_is_not_confirmed(monkeypatch):
    # a float gain below the true ||C||_Hinf makes the product look violated; the recheck re-proves
    # the gains from the exact coefficients, cannot, and the verdict is not REFUTED
    import onnverify.ortsf.analysis as analysis

    real = analysis.hinf_norm

    def low(system, *, field="system"):
        value, w = real(system, field=field)
        return (0.5 * value, w) if field == "controller" else (value, w)

    monkeypatch.setattr(analysis, "hinf_norm", low)
    cert = certificates.check("ORTSF.continuity", certificates.claim("ORTSF.continuity").canonical_input())
    assert cert.measured > cert.bound
    assert cert.verdict is Verdict.INCONCLUSIVE and "does not confirm" in cert.reason


def test_unstable_or_improper_gain_is_never_certified():
    assert certified_hinf_upper(ct.tf([1.0], [1.0, -1.0]), 1e6) is None
    assert certified_hinf_upper(ct.tf([1.0, 0.0], [1.0]), 1e6) is None


def test_continuity_canonical_exercises_the_predictor_constant():
    claim = certificates.claim("ORTSF.continuity")
    inp = claim.canonical_input()
    cert = certificates.check(claim.id, inp)
    assert cert.verdict is Verdict.HOLDS
    q = {x.name: x.value for x in cert.quantities}
    # the predictor's factor matters: with L_P = 1 + r the product is exceeded, with Patch-B's 1 + 2r it is not
    assert q["L_control"] * q["L_delay"] * q["L_P_one_plus_r"] < cert.measured <= cert.bound
    assert cert.measured > 0.95 * cert.bound
    # independent: the steady-state gain at the trace's frequency, python-control's response times |P(jw)|
    w = inp.trace.omega_rad_s
    r = inp.horizon_s / inp.history_s
    chain = inp.design.controller * inp.design.compensator
    gain = float(np.abs(ct.frequency_response(chain, [w]).magnitude).ravel()[0]) * abs(
        (1 + r) - r * np.exp(-1j * w * inp.history_s))
    assert cert.measured == pytest.approx(gain, rel=0.05)
    constants = {c.name: c for c in cert.constants}
    assert constants["L_P"].source == "tightest" and constants["L_P"].value == pytest.approx(1 + 2 * r)
    assert constants["L_Pi"].value == pytest.approx(1 / inp.history_s) and constants["rho"].value == 1.0
    assert constants["L_control"].value == pytest.approx(_hinf_by_sweep(inp.design.controller), rel=1e-6)


def test_continuity_static_chain_gain_is_k_times_one_plus_two_r():
    # F = k P and |P(j pi/h)| = 1 + 2r: the long sine at pi/h attains k (1 + 2r), Patch-B's product
    inp = static_chain(trace=sine(omega_rad_s=math.pi / 0.05))
    cert = certificates.check("ORTSF.continuity", inp)
    assert cert.measured == pytest.approx(2.0 * 3.0, rel=1e-2) and cert.bound == pytest.approx(6.0)


def test_continuity_verdict_under_a_fixed_L_phi_flips_with_the_time_unit():
    # the same chain and trace in s and in ms, the number L_phi = 38 kept: L_P = 1 + delta L_phi
    # is 2.9 < ||P|| = 3 in seconds (Patch-B's hypothesis fails) and 1901 in milliseconds
    seconds = static_chain(trace=sine(omega_rad_s=math.pi / 0.05), L_phi=38.0)
    millis = static_chain(delay_s=50.0, plant_tau_s=1000.0, trace=sine(omega_rad_s=math.pi / 50.0), L_phi=38.0)
    s_cert, ms_cert = certificates.check("ORTSF.continuity", seconds), certificates.check("ORTSF.continuity", millis)
    assert s_cert.verdict is Verdict.ASSUMPTIONS_UNMET and ms_cert.verdict is Verdict.HOLDS
    assert s_cert.quantity("dimensionally_consistent").value == 0.0
    patch_b = certificates.check("ORTSF.continuity", static_chain(trace=sine(omega_rad_s=math.pi / 0.05)))
    patch_b_ms = certificates.check("ORTSF.continuity",
                                    static_chain(delay_s=50.0, plant_tau_s=1000.0, trace=sine(omega_rad_s=math.pi / 50.0)))
    assert patch_b.bound == pytest.approx(patch_b_ms.bound)  # Patch-B's L_P = 1 + 2 delta/h has no unit
    assert patch_b.verdict is patch_b_ms.verdict is Verdict.HOLDS
