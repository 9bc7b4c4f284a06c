"""Theorem 1 (thm:fejer_monotonicity): literal assumptions, constants, conventions, user programs.

Every decisive number is recomputed here by a different route: x* by cvxpy (Clarabel) instead of
our KKT solve and iteration; the contraction factor by powers of the iteration map instead of an
eigenvalue formula; the averagedness constant by the PSD characterization alpha (R + R') - R'R >= 0
(bisection on scipy eigenvalues) instead of the generalized eigenproblem.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

import certificates
from certificates import Verdict
from certificates.catalog.onn_consensus import ConsensusInput, consensus_analysis, consensus_inputs
from certificates.catalog.onn_consensus import averaged_scene, canonical_scene
from certificates.errors import ClaimInputError

T1_IDS = ("T1.fixed_point", "T1.averaged", "T1.averaged.corrected", "T1.rate", "T1.rate.corrected", "T1.step_range")


def program(**kw):
    """A 3-variable energy: P SPD and not diagonal, L1 a rank-1 PSD coupling, one constraint."""
    P = np.array([[3.0, 1.0, 0.0], [1.0, 2.0, 0.5], [0.0, 0.5, 1.5]])
    g = np.array([1.0, -1.0, 0.5])
    args = dict(P=P, c=[1.0, -2.0, 0.5], C=[[1.0, 1.0, 1.0]], tau=[1.0], L1=np.outer(g, g))
    args.update(kw)
    return args


def cvxpy_minimizer(an):
    cp = pytest.importorskip("cvxpy")
    x = cp.Variable(an.m)
    objective = 0.5 * cp.quad_form(x, cp.psd_wrap(an.H)) + an.c @ x
    cons = [an.C @ x == an.tau] if an.C.shape[0] else []
    cp.Problem(cp.Minimize(objective), cons).solve(solver="CLARABEL")
    return np.asarray(x.value)


@pytest.mark.parametrize("claim_id", T1_IDS)
def test_every_certificate_carries_the_literal_assumptions_with_their_labels(claim_id):
    the_claim = certificates.claim(claim_id)
    inputs = [the_claim.canonical_input(),
              ConsensusInput(program=certificates.claim(claim_id).from_program(**program()).program, eta=10.0)]
    for inp in inputs:  # the second fails eta_in_range (or is judged over eta): an early return
        cert = certificates.check(claim_id, inp)
        by_name = {a.name: a for a in cert.assumptions}
        for lit in the_claim.literal_assumptions:
            assert lit.name in by_name, (claim_id, lit.name)
            assert by_name[lit.name].source == lit.source and by_name[lit.name].literal
    assert {a.source for a in the_claim.literal_assumptions} <= {"thm:fejer_monotonicity", "def:energy_operator"}
    assert the_claim.for_all


def test_fixed_point_of_a_user_program_matches_cvxpy():
    inp = certificates.claim("T1.fixed_point").from_program(**program(), eta=0.1)
    cert = certificates.check("T1.fixed_point", inp)
    assert cert.verdict is Verdict.HOLDS
    an = consensus_analysis(inp)
    x_cvx = cvxpy_minimizer(an)
    assert np.linalg.norm(an.apply_T(x_cvx) - x_cvx) < 1e-6  # cvxpy's x* is T's fixed point
    assert np.linalg.norm(an.program.x_star - x_cvx) < 1e-6
    eta = next(c for c in cert.constants if c.name == "eta")
    L = next(c for c in cert.constants if c.name == "L")
    assert eta.source == "user" and L.source == "tightest" and "widest" in L.verdict_as_function


@settings(max_examples=10, deadline=None)
@given(consensus_inputs(programs=True))
def test_property_contraction_factor_by_powers_of_the_map(inp):
    # rho_true = spectral radius of Z'(I - eta H)Z; Gelfand: ||M^k||^(1/k) -> rho from above.
    an = consensus_analysis(inp)
    if an.Z.shape[1] == 0:
        return
    M = an.Z.T @ (np.eye(an.m) - an.eta * an.H) @ an.Z
    k = 200
    # ||M^k|| as a product of per-step norms: M^k itself underflows to 0 for rho ~ 0.02 at k = 200
    # (0.02^200 ~ 1e-340), which made the estimate 0 on such draws
    log_norm, P = 0.0, np.eye(M.shape[0])
    for _ in range(k):
        P = P @ M
        s = np.linalg.norm(P, 2)
        if s == 0.0:
            log_norm = -np.inf
            break
        log_norm += np.log(s)
        P /= s
    est = float(np.exp(log_norm / k))
    assert est == pytest.approx(an.rho_true(), abs=5e-2 * max(an.rho_true(), 1e-3) + 1e-12)


@settings(max_examples=10, deadline=None)
@given(consensus_inputs(programs=True))
def test_property_alpha_tight_by_bisection_on_the_psd_characterization(inp):
    an = consensus_analysis(inp)
    alpha, _ = an.alpha_tight
    if not np.isfinite(alpha):
        return
    R = np.eye(an.m) - an.linear_part()
    scale = max(1.0, np.linalg.norm(R, 2) ** 2)
    lo, hi = 0.0, 2.0

    def averaged(a):
        return np.linalg.eigvalsh(a * (R + R.T) - R.T @ R)[0] >= -1e-10 * scale

    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if averaged(mid) else (mid, hi)
    assert hi == pytest.approx(alpha, abs=1e-6)


def test_averaged_canonical_refutes_under_both_conventions_and_exercises_the_weights():
    cert = certificates.check("T1.averaged", certificates.claim("T1.averaged").canonical_input())
    assert cert.verdict is Verdict.REFUTED and cert.rigor is certificates.Rigor.EXACT
    assert cert.bound == pytest.approx(0.5) and cert.quantity("alpha_claimed_other_convention").value == pytest.approx(0.5)
    assert all(a.holds for a in cert.assumptions if a.literal)
    assert {c.name: c.source for c in cert.constants} == {"eta": "user", "L": "user"}
    # The unequal weights are what refutes it: with unit weights at the same default step, W commutes
    # with the projector and alpha_tight = 1/2 (P_C alone), so the claim is not refuted.
    unit = canonical_scene()
    L = 1.0
    same = certificates.check("T1.averaged", ConsensusInput(unit, eta=1.0 / (L + unit.norm_L1.value), L=L))
    assert same.verdict is not Verdict.REFUTED
    assert same.measured == pytest.approx(0.5, abs=1e-9)
    # And the sampled pairs never exceed the tight constant (a lower estimate, independent of it).
    assert cert.quantity("alpha_sampled_max").value <= cert.measured + 1e-9


def test_averaged_canonical_constants_are_the_scene_s_own():
    scene = averaged_scene()
    inp = certificates.claim("T1.averaged").canonical_input()
    assert inp.L == max(scene.edge_weights)
    assert inp.eta == pytest.approx(1.0 / (inp.L + scene.norm_L1.value))


def test_rate_canonical_is_refuted_by_the_small_step_and_holds_at_the_default_one():
    rate = certificates.claim("T1.rate")
    inp = rate.canonical_input()
    cert = certificates.check("T1.rate", inp)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is certificates.Rigor.EXACT
    assert all(a.holds for a in cert.assumptions if a.literal)
    # The rate recomputed by simulation: 50 steps of the linear part from the worst direction.
    an = consensus_analysis(inp)
    v = an.worst_direction()
    x = v.copy()
    for _ in range(50):
        x = an.Pi @ (x - an.eta * an.H @ x)
    assert np.linalg.norm(x) ** (1 / 50) == pytest.approx(cert.measured, rel=1e-6)
    assert np.linalg.norm(x) ** (1 / 50) > cert.bound
    mu = next(c for c in cert.constants if c.name == "mu")
    assert mu.source == "user" and mu.threshold < inp.mu  # the verdict flips below mu.threshold
    default = certificates.check("T1.rate", ConsensusInput(inp.scene, eta=1.0 / an.L_total, L=inp.L, mu=inp.mu))
    assert default.verdict is Verdict.HOLDS  # the step is what the refutation rests on


def test_rate_without_stated_constants_is_never_refuted():
    inp = certificates.claim("T1.rate").canonical_input()
    cert = certificates.check("T1.rate", ConsensusInput(inp.scene, eta=inp.eta))
    assert cert.verdict is Verdict.INCONCLUSIVE and "does not state L, mu" in cert.reason
    assert {c.name: c.source for c in cert.constants} == {"eta": "user", "L": "quantified", "mu": "quantified"}


def test_mu_must_be_a_modulus_of_the_task_energy():
    # def:energy_operator: L itself is mu-strongly convex. On the program lambda_min(P) < lambda_min(P + L1):
    # a mu between them is a modulus of E but not of L, so the literal assumption fails.
    inp = certificates.claim("T1.rate").from_program(**program(), eta=0.05)
    an = consensus_analysis(inp)
    assert an.mu_task < an.mu_true
    mu = 0.5 * (an.mu_task + an.mu_true)
    cert = certificates.check("T1.rate", ConsensusInput(program=inp.program, eta=0.05, L=an.L_true, mu=mu))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    failed = {a.name for a in cert.assumptions if a.holds is False}
    assert failed == {"task_smooth_strongly_convex"}


def test_corrected_forms_name_the_claim_they_read():
    for cid, of in (("T1.rate.corrected", "T1.rate"), ("T1.averaged.corrected", "T1.averaged")):
        cert = certificates.check(cid, certificates.claim(cid).canonical_input())
        assert cert.reading_of == of and cert.verdict is Verdict.HOLDS
        assert {c.source for c in cert.constants} <= {"user", "tightest"}


def test_step_range_on_a_user_program():
    inp = certificates.claim("T1.step_range").from_program(**program())
    cert = certificates.check("T1.step_range", inp)
    assert cert.verdict is Verdict.HOLDS
    an = consensus_analysis(inp)
    # 100 steps of the map at the largest sampled step contract, recomputed here.
    eta = 0.999 * 2.0 / an.L_total
    x = an.x_hat.copy()
    xs = cvxpy_minimizer(an)
    e0 = np.linalg.norm(x - xs)
    for _ in range(100):
        x = an.apply_T(x, eta)
    assert np.linalg.norm(x - xs) < e0


def test_user_program_replays():
    inp = certificates.claim("T1.averaged").from_program(**program(), eta=0.2, L=4.0)
    cert = certificates.check("T1.averaged", inp)
    again = certificates.replay(cert.to_dict())
    assert again.verdict is cert.verdict and again.measured == cert.measured


@pytest.mark.parametrize("kwargs, match", [
    (dict(P=[[1.0, 2.0], [0.0, 1.0]]), "P: expected a symmetric matrix"),
    (dict(P=np.eye(3)[:2]), "P: expected a square matrix"),
    (dict(c=[1.0, float("nan"), 0.0]), "c: expected finite entries"),
    (dict(c=[1.0, 2.0]), "c: expected length 3"),
    (dict(C=[[1.0, 1.0]]), r"C: expected shape \(None, 3\)"),
    (dict(tau=[1.0, 2.0]), "tau: expected length 1"),
    (dict(L1=-np.eye(3)), "L1: expected a positive semidefinite matrix"),
])
def test_bad_programs_name_the_field(kwargs, match):
    with pytest.raises(ClaimInputError, match=match):
        certificates.claim("T1.rate").from_program(**program(**kwargs))


def test_scene_and_program_are_exclusive():
    with pytest.raises(ClaimInputError, match="exactly one of a scene or a ProgramInput"):
        ConsensusInput()


def test_inconsistent_user_constraints_are_an_assumption_not_an_exception():
    inp = certificates.claim("T1.fixed_point").from_program(**program(C=[[1.0, 1.0, 1.0], [1.0, 1.0, 1.0]],
                                                                     tau=[1.0, 2.0]))
    cert = certificates.check("T1.fixed_point", inp)
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert any(a.name == "constraint_set_nonempty" and a.holds is False for a in cert.assumptions)


def test_search_finds_literal_witnesses_for_averaged():
    cert = certificates.search("T1.averaged", max_examples=40, seed=0)
    assert cert.verdict is Verdict.REFUTED
    assert all(a.holds for a in cert.assumptions if a.literal)
    assert all(c.source == "user" for c in cert.constants)


def test_fixed_point_canonical_is_exercised_by_its_constraints_and_consensus_term():
    # x* differs both from the task's own minimizer x_hat and from the minimizer without L1: the
    # constraint set and the consensus energy both shape the fixed point the claim is about.
    inp = certificates.claim("T1.fixed_point").canonical_input()
    an = consensus_analysis(inp)
    x_star = cvxpy_minimizer(an)
    assert np.linalg.norm(x_star - an.x_hat) > 0.1
    assert np.linalg.norm(an.C @ an.x_hat - an.tau) > 0.1
    cert = certificates.check("T1.fixed_point", inp)
    assert cert.verdict is Verdict.HOLDS
    assert cert.quantity("fixed_point_residual_of_qp").value < 1e-9
    assert np.linalg.norm(an.apply_T(x_star) - x_star) < 1e-6


def test_corrected_rate_met_with_equality_is_decided_exactly():
    # P = 2I, L1 = 0: every eigenvalue of Z'HZ is 2 = mu = L, so rho_true = |1 - 2 eta| = the bound.
    inp = certificates.claim("T1.rate.corrected").from_program(P=2 * np.eye(3), c=[1.0, 0.0, -1.0],
                                                               C=[[1.0, 1.0, 1.0]], tau=[0.5], eta=0.125)
    cert = certificates.check("T1.rate.corrected", inp)
    assert cert.measured == pytest.approx(cert.bound, abs=1e-15) == pytest.approx(0.75)
    assert cert.verdict is Verdict.HOLDS and cert.rigor is certificates.Rigor.EXACT


def test_exact_psd_test_against_eigenvalues():
    from certificates.catalog._onn_common import is_psd_exact

    rng = np.random.default_rng(3)
    for _ in range(20):
        B = rng.integers(-2, 3, size=(4, 2)).astype(float)
        S = B @ B.T  # PSD of rank <= 2, integer entries
        assert is_psd_exact(S)
        for shift in (-0.5, 0.5, float(np.linalg.eigvalsh(S)[-1]) + 0.5):
            shifted = S - shift * np.eye(4)
            assert is_psd_exact(shifted) == bool(np.linalg.eigvalsh(shifted)[0] >= 0)
