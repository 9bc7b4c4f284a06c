"""Theorems 5 and 6: literal assumptions, named readings, user programs, independent recomputation.

Independent routes: rho* = ||lambda*|| against a bisection on rho that solves the penalty problem
with cvxpy (a conic solver) and looks for the smallest weight whose minimizer is feasible; the
dense dual root against cvxpy at a weight below the threshold; level uniqueness by SVD against an
exact rational rank (FLINT); the implicit-function derivative of T6.continuity against a finite
difference of exact rational lexicographic solves.
"""

from __future__ import annotations

import numpy as np
import pytest

import certificates
from certificates import Verdict
from certificates.catalog.onn_consensus import canonical_scene
from certificates.catalog.onn_hierarchy import (
    HierarchyInput,
    exact_lexicographic,
    level1_derivative,
    level_uniqueness,
    literal_hierarchy,
    rank_change_hierarchy,
)
from certificates.catalog.onn_penalty import PenaltyInput, dense_penalty_solve, inconsistent_scene
from certificates.errors import ClaimInputError

PAPER_AND_READINGS = ("T5.exact_penalty", "T5.infeasible", "T5.infeasible.least_violation", "T6.hierarchy",
                      "T6.hierarchy.attained", "T6.continuity", "T6.continuity.rank_change")


def user_program(**kw):
    P = np.array([[2.0, 0.5, 0.0], [0.5, 1.0, 0.25], [0.0, 0.25, 3.0]])
    args = dict(P=P, c=[1.0, -1.0, 2.0], C=[[1.0, 1.0, 0.0], [0.0, 1.0, -1.0]], tau=[1.0, 0.5])
    args.update(kw)
    return args


def cvxpy_penalty(P, c, C, tau, rho):
    cp = pytest.importorskip("cvxpy")
    x = cp.Variable(P.shape[0])
    cp.Problem(cp.Minimize(0.5 * cp.quad_form(x, cp.psd_wrap(P)) + c @ x + rho * cp.norm(C @ x - tau, 2))).solve(
        solver="CLARABEL")
    return np.asarray(x.value)


@pytest.mark.parametrize("claim_id", PAPER_AND_READINGS)
def test_literal_assumptions_on_the_canonical_input_and_readings_name_their_paper_id(claim_id):
    the_claim = certificates.claim(claim_id)
    cert = certificates.check(claim_id, the_claim.canonical_input())
    by_name = {a.name: a for a in cert.assumptions}
    for lit in the_claim.literal_assumptions:
        assert lit.name in by_name and by_name[lit.name].source == lit.source, (claim_id, lit.name)
    if the_claim.reading_of is not None:
        assert the_claim.relaxes and the_claim.relaxation
        assert set(the_claim.relaxes) <= {a.name for a in certificates.claim(the_claim.reading_of).literal_assumptions}
    # The paper's ids are never refuted through a relaxed assumption.
    if the_claim.reading_of is None and cert.verdict is Verdict.REFUTED:
        assert all(a.holds for a in cert.assumptions if a.literal)


# ---------------------------------------------------------------------------- Theorem 5


def test_threshold_is_the_smallest_weight_with_a_feasible_minimizer_by_cvxpy_bisection():
    inp = certificates.claim("T5.exact_penalty").from_program(**user_program())
    cert = certificates.check("T5.exact_penalty", inp)
    assert cert.verdict is Verdict.HOLDS
    prog = inp.program
    lo, hi = 0.0, 4.0 * cert.quantity("rho_star_tight").value + 1.0
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        x = cvxpy_penalty(prog.P, prog.c, prog.C, prog.tau, mid)
        lo, hi = (lo, mid) if np.linalg.norm(prog.C @ x - prog.tau) < 1e-6 else (mid, hi)
    assert hi == pytest.approx(cert.quantity("rho_star_tight").value, rel=1e-3)


def test_dense_dual_root_matches_cvxpy_below_the_threshold():
    prog = certificates.claim("T5.exact_penalty").from_program(**user_program()).program
    rho = 0.5 * certificates.check("T5.exact_penalty", PenaltyInput(program=prog)).quantity("rho_star_tight").value
    x, _, nu = dense_penalty_solve(prog.P, prog.c, prog.C, prog.tau, rho)
    assert nu > 0  # infeasible below the threshold
    x_cvx = cvxpy_penalty(prog.P, prog.c, prog.C, prog.tau, rho)

    def objective(z):
        return 0.5 * z @ prog.P @ z + prog.c @ z + rho * np.linalg.norm(prog.C @ z - prog.tau)

    assert np.linalg.norm(x - x_cvx) < 1e-4  # Clarabel's default accuracy
    assert objective(x) <= objective(x_cvx) + 1e-12  # and the dual root is at least as good


def test_exact_penalty_rank_deficient_user_constraints_are_reported_not_raised():
    inp = certificates.claim("T5.exact_penalty").from_program(**user_program(C=[[1.0, 1.0, 0.0], [2.0, 2.0, 0.0]],
                                                                            tau=[1.0, 2.0]))
    cert = certificates.check("T5.exact_penalty", inp)
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert {a.name for a in cert.assumptions if a.holds is False} == {"rank_C_equals_q", "licq_threshold"}


def test_exact_penalty_constant_is_the_tightest_when_not_supplied():
    cert = certificates.check("T5.exact_penalty", PenaltyInput(canonical_scene()))
    const = next(c for c in cert.constants if c.name == "rho_star")
    assert const.source == "tightest" and const.value == pytest.approx(cert.quantity("rho_star_tight").value)
    # Exercised: just below the threshold the minimizer is infeasible, so the threshold is not vacuous.
    assert cert.quantity("violation_below").value > 1e-4


def test_infeasible_on_a_user_program_is_judged_only_by_its_reading():
    args = user_program(C=[[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]], tau=[1.0, 2.0])
    paper = certificates.check("T5.infeasible", certificates.claim("T5.infeasible").from_program(**args))
    assert paper.verdict is Verdict.ASSUMPTIONS_UNMET
    reading = certificates.check("T5.infeasible.least_violation",
                                 certificates.claim("T5.infeasible.least_violation").from_program(**args))
    assert reading.verdict is Verdict.REFUTED and reading.reading_of == "T5.infeasible"
    # Independently: x_LV minimizes L on {x1 + x2 = 1.5}; grad L(x_LV) != 0, so the penalty minimizer
    # (cvxpy at a large weight) stays away from x_LV.
    P, c = np.asarray(args["P"]), np.asarray(args["c"])
    a = np.array([1.0, 1.0, 0.0])
    K = np.block([[P, a[:, None]], [a[None, :], np.zeros((1, 1))]])
    x_lv = np.linalg.solve(K, np.concatenate([-c, [1.5]]))[:3]
    assert reading.quantity("grad_L_at_x_LV").value == pytest.approx(np.linalg.norm(P @ x_lv + c), rel=1e-8)
    x_rho = cvxpy_penalty(P, c, np.array(args["C"]), np.array(args["tau"]), 1e3)
    assert 1e-5 < np.linalg.norm(x_rho - x_lv) < 1e-2  # O(1/rho), never 0


@pytest.mark.parametrize("kwargs, match", [
    (dict(P=[[1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "P: expected a symmetric matrix"),
    (dict(c=[1.0, 2.0]), "c: expected length 3"),
    (dict(tau=[1.0, float("inf")]), "tau: expected finite entries"),
])
def test_bad_penalty_programs_name_the_field(kwargs, match):
    with pytest.raises(ClaimInputError, match=match):
        certificates.claim("T5.exact_penalty").from_program(**user_program(**kwargs))


def test_penalty_user_program_replays():
    inp = certificates.claim("T5.exact_penalty").from_program(**user_program(), rho_star=10.0)
    cert = certificates.check("T5.exact_penalty", inp)
    again = certificates.replay(cert.to_dict())
    assert again.verdict is cert.verdict is Verdict.HOLDS and again.measured == cert.measured


# ---------------------------------------------------------------------------- Theorem 6


def test_level_uniqueness_agrees_with_exact_rank():
    from certificates.exact import nullspace, rank, to_fractions

    for inp in (literal_hierarchy(), rank_change_hierarchy()):
        holds, _, dims = level_uniqueness(inp)
        E = inp.constraints[0] if inp.constraints is not None else np.zeros((0, inp.n_vars))
        Z = nullspace(to_fractions(E)) if E.shape[0] else np.eye(inp.n_vars, dtype=object)
        A1 = to_fractions(inp.levels[0][1])
        exact_dim = Z.shape[1] - rank(A1 @ Z)
        assert dims[0] == exact_dim and holds is (exact_dim == 0)


def test_hierarchy_canonical_meets_the_literal_assumption_and_exercises_the_levels():
    inp = certificates.claim("T6.hierarchy").canonical_input()
    cert = certificates.check("T6.hierarchy", inp)
    assert cert.verdict is Verdict.HOLDS and all(a.holds for a in cert.assumptions if a.literal)
    x, dim = exact_lexicographic(inp)
    x = np.array([float(v) for v in x])
    # Level 2 alone would pick (1, 2, 3); the hierarchy keeps level 1 optimal over S_0 instead.
    assert np.linalg.norm(x - [1.0, 2.0, 3.0]) > 0.5 and dim == 0
    assert float(np.sum(x)) == pytest.approx(1.0)
    # Without level 1's second row level 1 has a line of minimizers: the literal assumption fails.
    (name, A1, b1), level2 = inp.levels
    weaker = HierarchyInput(((name, A1[:1], b1[:1]), level2), inp.constraints)
    assert certificates.check("T6.hierarchy", weaker).verdict is Verdict.ASSUMPTIONS_UNMET
    assert certificates.check("T6.hierarchy.attained", weaker).verdict is Verdict.HOLDS


def test_paper_hierarchy_of_a_scene_fails_the_literal_assumption():
    # eq:onn_hierarchical's level 1 (the consensus energy) does not involve the connection block.
    cert = certificates.check("T6.hierarchy", certificates.claim("T6.hierarchy").from_user(canonical_scene()))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert any(a.name == "unique_level_solutions" and a.holds is False for a in cert.assumptions)


def test_continuity_derivative_against_an_exact_finite_difference():
    inp = literal_hierarchy()
    x0, dx, sigma = level1_derivative(inp)
    h = 1e-6
    xa, _ = exact_lexicographic(inp)
    xb, _ = exact_lexicographic(inp.perturbed(h))
    fd = (np.array([float(v) for v in xb]) - np.array([float(v) for v in xa])) / h
    assert np.linalg.norm(fd - dx) < 1e-4 * max(1.0, np.linalg.norm(dx))
    assert np.linalg.norm(x0 - np.array([float(v) for v in xa])) < 1e-12
    cert = certificates.check("T6.continuity", inp)
    assert cert.verdict is Verdict.HOLDS
    assert cert.quantity("ift_derivative_norm").value == pytest.approx(np.linalg.norm(fd), rel=1e-4)
    k1 = next(c for c in cert.constants if c.name == "K1")
    assert k1.source == "quantified" and k1.threshold > 0  # the solution moves: exercised


def test_continuity_user_constants_that_fail_reject_the_constants_not_the_statement():
    inp = literal_hierarchy()
    small = HierarchyInput(inp.levels, inp.constraints, inp.perturbation, constants=(1e-3, 0.0))
    cert = certificates.check("T6.continuity", small)
    assert cert.verdict is Verdict.INCONCLUSIVE and "rejects the constants, not O(delta)" in cert.reason
    reading = certificates.check("T6.continuity.rank_change", small)
    assert reading.verdict is Verdict.REFUTED  # the reading judges the bound with the given constants


def test_continuity_rank_change_is_outside_the_paper_s_assumption():
    paper = certificates.check("T6.continuity", rank_change_hierarchy())
    assert paper.verdict is Verdict.ASSUMPTIONS_UNMET and "T6.continuity.rank_change" in paper.reason
    reading = certificates.check("T6.continuity.rank_change", rank_change_hierarchy())
    assert reading.verdict is Verdict.REFUTED and reading.relaxes == ("unique_level_solutions",)


def test_from_program_builds_and_validates_hierarchies():
    claim = certificates.claim("T6.continuity")
    inp = claim.from_program(levels=[("a", np.eye(2), [1.0, 0.0])], perturbation=[(np.zeros((2, 2)), [0.0, 1.0])])
    assert certificates.check("T6.continuity", inp).verdict is Verdict.HOLDS
    with pytest.raises(ClaimInputError, match=r"perturbation\[0\].dA: expected shape"):
        claim.from_program(levels=[("a", np.eye(2), [1.0, 0.0])], perturbation=[(np.zeros((3, 2)), [0.0, 1.0])])


@pytest.mark.parametrize("claim_id", ["T6.hierarchy", "T6.continuity"])
def test_search_meets_the_literal_assumption_and_does_not_refute(claim_id):
    cert = certificates.search(claim_id, max_examples=30, seed=0)
    verdicts = cert.artifacts["search"]["verdicts"]
    assert verdicts["REFUTED"] == 0
    assert verdicts["HOLDS"] > 0  # inputs that meet the literal assumption were drawn and judged


def test_rank_change_reading_with_constants_recomputes_the_gradient_term_exactly():
    # Level 2 targets (5, 0): at x*(t) = (1, 0) its gradient is (-4, 0), g = 4. The jump of 1 at the rank
    # change exceeds K1 delta + K2 g = delta + 0.4 for every sampled delta <= 0.1: REFUTED, exactly.
    base = rank_change_hierarchy()
    name, A, _ = base.levels[1]
    inp = HierarchyInput((base.levels[0], (name, A, np.array([5.0, 0.0]))), None, base.perturbation,
                         constants=(1.0, 0.1))
    cert = certificates.check("T6.continuity.rank_change", inp)
    assert cert.quantity("max_level_gradient").value == pytest.approx(4.0)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is certificates.Rigor.EXACT
    # With K2 = 0.3 the bound delta + 1.2 exceeds the jump: the constants suffice.
    ok = HierarchyInput(inp.levels, None, inp.perturbation, constants=(1.0, 0.3))
    assert certificates.check("T6.continuity.rank_change", ok).verdict is Verdict.HOLDS
