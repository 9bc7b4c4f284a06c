"""T1.averaged(.corrected) between the exact budget and the sparse path: the verified-float recheck.

Above ``EXACT_MAX`` unknowns the exact Rayleigh ratio of the witness is out of reach; the dense
path then encloses ``||Rv||^2`` and ``2 <Rv, v>`` (``R = I - Pi(I - eta H)``, ``Pi`` the exact
projector onto ``ker C``) in verified floating point (:meth:`_Analysis.verified_alpha_at`) and
compares them with a certified enclosure of the claimed constant. Checked here against a second
computation written differently: the exact rational linear part (``exact_linear_part``, FLINT's
exact ``(CC')^-1``) and a closed form (unit weights: the cycle space is fixed by ``R``).
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings

import certificates
from certificates import Rigor, Verdict
from certificates.catalog import _onn_common as common
from certificates.catalog import _onn_consensus_common as cc
from certificates.catalog import onn_consensus as oc
from certificates.catalog.onn_consensus import ConsensusInput, consensus_analysis
from certificates.errors import ExactArithmeticError
from certificates.exact import ball, recheck_violation
from onnverify.benchsets import generate_scene
from onnverify.scene import Scene


def exact_num_den(an, v) -> tuple[Fraction, Fraction]:
    """``(||Rv||^2, 2 <Rv, v>)`` over Q from the exact linear part (exact projector, exact products)."""
    M = an.exact_linear_part(an.eta)
    x = common.frac_vec(v)
    Rv = x - M @ x
    return common.frac_dot(Rv, Rv), 2 * common.frac_dot(Rv, x)


def q(cert, name):
    return next(x.value for x in cert.quantities if x.name == name)


def no_exact(monkeypatch):
    monkeypatch.setattr(common, "EXACT_MAX", 0)


def unit_weight_scene(edges: int, seed: int = 0) -> Scene:
    """A geometric scene with unit weights and ``tau = 0``: W commutes with the projector onto ker C
    (and L1 = B1 B1' maps into it), so alpha_tight = 1/2 exactly, the claimed constant at the default
    step; ``tau = 0`` makes the feasibility gap exactly 0, so a tiny tolerance keeps the assumptions."""
    g = generate_scene("geometric", edges, seed=seed)
    return Scene(node_ids=g.node_ids, edges=g.edges, x_hat=g.x_hat, tau=np.zeros(g.C.shape[0]))


@pytest.fixture(scope="module")
def scene_exact() -> Scene:
    s = generate_scene("geometric", 40)
    assert 20 < s.n_edges <= common.EXACT_MAX  # the exact route runs by default
    return s


def test_known_answer_encloses_the_exact_ratio_tightly():
    # the T1 square with unequal weights: alpha_tight > 1/2; the witness's exact ratio over Q
    an = consensus_analysis(certificates.claim("T1.averaged").canonical_input())
    alpha, v = an.alpha_tight
    num, den = exact_num_den(an, v)
    exact = oc._exact_alpha_at(an, v)
    assert exact == num / den
    res = an.verified_alpha_at(v)
    assert res["ran"] and res["num"] is not None
    assert res["num"][0] <= num <= res["num"][1] and res["den"][0] <= den <= res["den"][1]
    lo, hi = res["lower"], res["upper"]
    assert lo <= exact <= hi
    assert hi - lo <= 1e-12 * float(exact)
    assert lo > 0.5  # the violation is certified, not only estimated
    lt_lo, lt_hi, _ = an.verified_L_total  # L + ||L1|| = 4 + 4 (max weight, lambda_max of the square's L1)
    assert lt_lo <= 8.0 <= lt_hi and lt_hi - lt_lo < 1e-8


def test_known_answer_closed_form_on_the_cycle_space():
    # unit weights: for v = C'y (the cycle space) Pi v = 0 and H v = v, so R v = v: ratio exactly 1/2
    s = unit_weight_scene(60)
    an = consensus_analysis(certificates.claim("T1.averaged").from_user(scene=s))
    v = an.C.T @ np.random.default_rng(3).standard_normal(an.C.shape[0])
    res = an.verified_alpha_at(v)
    assert res["lower"] <= 0.5 <= res["upper"] and res["upper"] - res["lower"] <= 1e-12
    x = common.frac_vec(v)
    nv = common.frac_dot(x, x)  # ||Rv||^2 = ||v||^2 and 2 <Rv, v> = 2 ||v||^2 exactly
    assert res["num"][0] <= nv <= res["num"][1] and res["den"][0] <= 2 * nv <= res["den"][1]
    assert res["den"][1] - res["den"][0] <= 1e-12 * 2 * float(nv)


@settings(max_examples=12, deadline=None)
@given(cc.consensus_inputs(state_constants=True, programs=True))
def test_property_enclosures_contain_the_exact_values(inp):
    # every input the claim is drawn on (scenes and users' programs): the certified ends contain
    # the exact ||Rv||^2 and 2<Rv, v> of the float witness, whatever its quality
    an = consensus_analysis(inp)
    alpha, v = an.alpha_tight
    if v is None:
        return
    try:
        num, den = exact_num_den(an, v)
    except ExactArithmeticError:  # C exactly rank deficient: no projector formula
        assert not an.verified_alpha_at(v)["ran"] or an.C_rank["rank"] == an.C.shape[0]
        return
    res = an.verified_alpha_at(v)
    if not res["ran"]:
        assert an.C_rank["rank"] < an.C.shape[0]
        return
    if res["num"] is None:
        assert res["reason"]
        return
    assert res["num"][0] <= num <= res["num"][1]
    assert res["den"][0] <= den <= res["den"][1]
    if den > 0 and res["den"][0] > 0:
        assert res["lower"] <= num / den <= res["upper"]


def test_midsize_route_agrees_with_the_exact_route(monkeypatch, scene_exact):
    cid = "T1.averaged"
    inp = certificates.claim(cid).from_user(scene=scene_exact)
    exact = certificates.check(cid, inp)
    an = consensus_analysis(inp)
    alpha, v = an.alpha_tight
    ratio = oc._exact_alpha_at(an, v)
    assert exact.verdict is Verdict.REFUTED and exact.rigor is Rigor.EXACT
    no_exact(monkeypatch)
    mid = certificates.check(cid, inp)
    assert mid.verdict is exact.verdict and mid.rigor is Rigor.VERIFIED_FLOAT, mid.reason
    assert mid.reason.count("confirmed at rigor verified-float") == 2  # both conventions
    assert q(mid, "alpha_witness_verified_lo") <= ratio <= q(mid, "alpha_witness_verified_hi")
    assert q(mid, "L_total_certified_lo") <= an.L_total * (1 + 1e-12)
    # the corrected bound (Combettes-Yamada) holds: neither route confirms a violation of it
    corrected = lambda L_total: 2 / (4 - ball(an.eta) * L_total)  # noqa: E731
    assert oc._verified_recheck(an, v, corrected) == (False, Rigor.VERIFIED_FLOAT)
    monkeypatch.setattr(common, "EXACT_MAX", 120)
    exact_corr = recheck_violation(lambda: (ratio, 2 / (4 - ball(an.eta) * an.ball_L_total())))()
    assert exact_corr == (False, Rigor.EXACT)


def test_refuted_at_verified_float_on_a_few_hundred_edges():
    # above the exact budget by default: no monkeypatch, the audit-size route is off by itself
    s = generate_scene("geometric", 300)
    assert s.n_edges > common.EXACT_MAX and s.n_edges <= cc.SPARSE_ABOVE
    for cid in ("T1.averaged", "T1.averaged.corrected"):
        cert = certificates.check(cid, certificates.claim(cid).from_user(scene=s))
        if cid == "T1.averaged":
            assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.VERIFIED_FLOAT, cert.reason
            assert "not possible" not in cert.reason
            lo, hi = q(cert, "alpha_witness_verified_lo"), q(cert, "alpha_witness_verified_hi")
            assert lo <= cert.measured + 1e-12 and cert.measured <= hi + 1e-12 and hi - lo < 1e-10
            assert lo > cert.bound
        else:
            assert cert.verdict is Verdict.HOLDS  # below its bound: no recheck needed


def test_float_violation_inside_the_error_bound_is_inconclusive(monkeypatch):
    # alpha_tight = 1/2 = alpha_claimed exactly; the float computation overshoots by ~1e-15, which a
    # tolerance of 1e-20 does not absorb: the recheck runs and cannot confirm it under either convention
    s = unit_weight_scene(40)
    cid = "T1.averaged"
    inp = certificates.claim(cid).from_user(scene=s)
    an = consensus_analysis(inp)
    alpha, v = an.alpha_tight
    excess = alpha - max(an.alpha_claimed(), 1 - an.alpha_claimed())
    assert 0 < excess < 1e-13  # the input's precondition: an apparent violation at rounding level
    no_exact(monkeypatch)
    cert = certificates.check(cid, inp, tolerance=1e-20)
    assert cert.verdict is Verdict.INCONCLUSIVE and cert.rigor is Rigor.VERIFIED_FLOAT, cert.reason
    assert cert.reason.count("verified-float recheck does not confirm it") == 2
    lo, hi = q(cert, "alpha_witness_verified_lo"), q(cert, "alpha_witness_verified_hi")
    assert lo <= 0.5 <= hi and hi - lo > excess  # the violation lies inside the error bound


def test_rank_deficient_constraints_cannot_run(monkeypatch):
    # a user's program whose C repeats a row: no projector formula C'(CC')^-1 C and no certified rank
    # in floating point, so the recheck reports "not possible" (None), as the exact route does
    rng = np.random.default_rng(0)
    n = 6
    B = rng.standard_normal((n, n))
    row = rng.standard_normal(n)
    prog = certificates.claim("T1.averaged").from_program(
        P=B.T @ B + np.eye(n), c=rng.standard_normal(n), C=np.vstack([row, row]), tau=[0.5, 0.5],
        eta=0.01, L=float(np.linalg.eigvalsh(B.T @ B + np.eye(n))[-1]) + 1)
    an = consensus_analysis(prog)
    res = an.verified_alpha_at(np.ones(n))
    assert not res["ran"] and "rank" in res["reason"]
    no_exact(monkeypatch)
    assert oc._verified_recheck(an, np.ones(n), lambda L_total: L_total) == (None, Rigor.VERIFIED_FLOAT)


def test_sparse_and_dense_inputs_are_not_mixed(monkeypatch, scene_exact):
    # the sparse path certifies its own witness; the dense recheck declines it rather than guess
    monkeypatch.setattr(cc, "SPARSE_ABOVE", 10)
    an = consensus_analysis(ConsensusInput(scene_exact))
    assert an.sparse and not an.verified_alpha_at(np.ones(an.m))["ran"]
