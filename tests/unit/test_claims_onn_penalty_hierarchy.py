"""Theorem 5 and 6 certificates on inputs whose answers follow from mathematics stated here."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings

import certificates
from certificates import Rigor, Verdict
from certificates.catalog.onn_consensus import canonical_scene
from certificates.catalog.onn_hierarchy import (
    HierarchyInput,
    exact_lexicographic,
    literal_hierarchy,
    rank_change_hierarchy,
)
from certificates.catalog.onn_penalty import PenaltyInput, inconsistent_scene
from certificates.errors import ClaimInputError


def multiplier(scene):
    """lambda* of min 1/2||x - x_hat||_W^2 s.t. Cx = tau, from the KKT system (sign Wx - Wx_hat + C'y = 0)."""
    C = scene.C.toarray()
    m, q = C.shape[1], C.shape[0]
    W = np.diag(scene.edge_weights)
    K = np.block([[W, C.T], [C, np.zeros((q, q))]])
    sol = np.linalg.solve(K, np.concatenate([W @ scene.x_hat, scene.tau]))
    return sol[m:]


# ---------------------------------------------------------------------------- T5.exact_penalty


def test_exact_penalty_threshold_is_the_multiplier_norm_and_tight():
    scene = canonical_scene()
    cert = certificates.check("T5.exact_penalty", PenaltyInput(scene))
    assert cert.verdict is Verdict.HOLDS
    rho_star = float(np.linalg.norm(multiplier(scene)))
    assert cert.quantity("rho_star_tight").value == pytest.approx(rho_star, rel=1e-8)
    assert cert.quantity("rho_star_layer").value == pytest.approx(rho_star, rel=1e-8)
    assert cert.quantity("violation_at_rho_checked").value < 1e-8
    assert cert.quantity("violation_below").value > 1e-4  # just below rho*, infeasible


@pytest.mark.parametrize("factor, verdict", [(1.1, Verdict.HOLDS), (0.9, Verdict.ASSUMPTIONS_UNMET)])
def test_exact_penalty_user_threshold_below_the_tight_one_is_rejected_not_the_theorem(factor, verdict):
    scene = canonical_scene()
    rho_star = float(np.linalg.norm(multiplier(scene)))
    cert = certificates.check("T5.exact_penalty", PenaltyInput(scene, rho_star=factor * rho_star))
    assert cert.verdict is verdict
    check = next(a for a in cert.assumptions if a.name == "supplied_threshold_valid")
    assert check.holds is (factor > 1) and check.literal is False
    if verdict is Verdict.ASSUMPTIONS_UNMET:
        assert "rejects the supplied rho*, not Theorem 5" in cert.reason
    const = next(c for c in cert.constants if c.name == "rho_star")
    assert const.source == "user" and const.threshold == pytest.approx(rho_star, rel=1e-8)


def test_exact_penalty_inconsistent_constraints_are_assumptions_unmet():
    cert = certificates.check("T5.exact_penalty", PenaltyInput(inconsistent_scene()))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET


def test_exact_penalty_inaccurate_constrained_solve_is_inconclusive(monkeypatch):
    import solvers
    from solvers.solution import Status, make_solution

    real = solvers.solve

    def corrupted(qp, backend="direct", **kw):
        sol = real(qp, backend, **kw)
        return make_solution(qp, backend="corrupted", claimed=Status.OPTIMAL, native_status="solved",
                             tolerance=kw.get("tolerance", "default"), x=np.asarray(sol.x) + 0.1, y=sol.y)

    monkeypatch.setattr(solvers, "solve", corrupted)
    cert = certificates.check("T5.exact_penalty", PenaltyInput(canonical_scene()))
    assert cert.verdict is Verdict.INCONCLUSIVE


def _inaccurate_programs(monkeypatch):
    import onnverify.programs as programs

    real = programs.solve

    def flagged(program, backend="direct", **kw):
        return dataclasses.replace(real(program, backend, **kw), accurate=False)

    monkeypatch.setattr(programs, "solve", flagged)


def test_penalty_inaccurate_penalty_solve_is_inconclusive(monkeypatch):
    _inaccurate_programs(monkeypatch)
    assert certificates.check("T5.exact_penalty", PenaltyInput(canonical_scene())).verdict is Verdict.INCONCLUSIVE
    assert certificates.check("T5.infeasible.least_violation",
                              PenaltyInput(inconsistent_scene())).verdict is Verdict.INCONCLUSIVE


# ---------------------------------------------------------------------------- T5.infeasible
# The triangle's cycle c = (1, 1, -1) is constrained to 0.5 and 1.5: the least-violation set is
# {c'x = 1}, x_LV = x_hat + (1 - c'x_hat)/3 c (W = I) and grad L(x_LV) = (1 - c'x_hat)/3 c.


@pytest.mark.parametrize("x_hat", [(1.0, -0.5, 0.25), (0.0, 0.0, 0.0), (1.0, 0.5, 0.5), (2.0, 0.0, 1.0)])
def test_infeasible_is_exact_iff_x_hat_is_least_violation(x_hat):
    cert = certificates.check("T5.infeasible.least_violation", PenaltyInput(inconsistent_scene(x_hat=x_hat)))
    c = np.array([1.0, 1.0, -1.0])
    gap = 1.0 - c @ np.array(x_hat)
    expected = abs(gap) * np.sqrt(3) / 3 / max(1.0, float(np.linalg.norm(x_hat)))
    assert cert.measured == pytest.approx(expected, abs=1e-9)
    assert cert.verdict is (Verdict.HOLDS if gap == 0 else Verdict.REFUTED)
    if gap != 0:
        assert cert.rigor is certificates.Rigor.EXACT
        slope = cert.quantity("fitted_slope_log_distance_vs_log_rho").value
        assert slope == pytest.approx(-1.0, abs=0.1)  # x_rho -> x_LV as O(1/rho)


def test_infeasible_on_consistent_constraints_is_assumptions_unmet():
    for claim_id in ("T5.infeasible", "T5.infeasible.least_violation"):
        cert = certificates.check(claim_id, PenaltyInput(inconsistent_scene(offset=0.0)))
        assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
        assert any(a.name == "constraints_infeasible" and a.holds is False for a in cert.assumptions)


@pytest.mark.parametrize("offset", [0.0, 1.0])
def test_infeasible_paper_id_is_never_judged(offset):
    # rank(C) = q makes Cx = tau consistent, so the sentence's premise and the theorem's exclude each
    # other: the paper's id names the one that fails and points at the reading, never REFUTED.
    cert = certificates.check("T5.infeasible", PenaltyInput(inconsistent_scene(offset=offset)))
    assert cert.verdict is Verdict.ASSUMPTIONS_UNMET
    assert "outside Theorem 5's hypotheses" in cert.reason and "T5.infeasible.least_violation" in cert.reason


# ---------------------------------------------------------------------------- T6.hierarchy


def _levels(*rows):
    return tuple((f"L{k}", np.atleast_2d(A), np.atleast_1d(b)) for k, (A, b) in enumerate(rows))


def test_hierarchy_unique_iff_the_stacked_kernel_is_trivial():
    one = HierarchyInput(_levels(([1.0, 1.0, 0.0], 1.0), ([0.0, 1.0, -1.0], 0.5)))
    # Level 1 has a plane of minimizers: the paper's literal assumption fails, the reading judges it.
    paper = certificates.check("T6.hierarchy", one)
    assert paper.verdict is Verdict.ASSUMPTIONS_UNMET and "T6.hierarchy.attained" in paper.reason
    cert = certificates.check("T6.hierarchy.attained", one)
    assert cert.verdict is Verdict.REFUTED and cert.measured == 1 and cert.rigor is certificates.Rigor.EXACT
    assert cert.reading_of == "T6.hierarchy" and cert.relaxes == ("unique_level_solutions",)
    two = HierarchyInput(one.levels + _levels(([0.0, 0.0, 1.0], 2.0)))
    cert2 = certificates.check("T6.hierarchy.attained", two)
    assert cert2.verdict is Verdict.HOLDS and cert2.measured == 0
    assert [q.value for q in cert2.quantities if q.name.startswith("nullspace_dim_after")] == [2.0, 1.0, 0.0]
    assert cert2.quantity("max_reduced_gradient_rel").value < 1e-9


def test_hierarchy_lower_level_cannot_improve_a_higher_one():
    # Level 1 fixes x1 + x2 = 1 exactly; level 2 wants x = (3, 3): the answer keeps level 1 optimal.
    inp = HierarchyInput(_levels(([1.0, 1.0], 1.0), (np.eye(2), [3.0, 3.0])))
    x, dim = exact_lexicographic(inp)
    assert dim == 0 and [float(v) for v in x] == [0.5, 0.5]
    assert certificates.check("T6.hierarchy.attained", inp).verdict is Verdict.HOLDS


def test_hierarchy_inaccurate_level_solve_is_inconclusive(monkeypatch):
    _inaccurate_programs(monkeypatch)
    inp = HierarchyInput(_levels(([1.0, 1.0], 1.0), (np.eye(2), [3.0, 3.0])))
    assert certificates.check("T6.hierarchy.attained", inp).verdict is Verdict.INCONCLUSIVE
    assert certificates.check("T6.continuity.rank_change", rank_change_hierarchy()).verdict is Verdict.INCONCLUSIVE
    assert certificates.check("T6.continuity", literal_hierarchy()).verdict is Verdict.INCONCLUSIVE


def test_hierarchy_infeasible_base_is_assumptions_unmet():
    inp = HierarchyInput(_levels((np.eye(2), [0.0, 0.0])), constraints=(np.array([[1.0, 0], [1.0, 0]]), [0.0, 1.0]))
    assert certificates.check("T6.hierarchy", inp).verdict is Verdict.ASSUMPTIONS_UNMET


# ---------------------------------------------------------------------------- T6.continuity


def test_continuity_fails_at_a_rank_change_and_holds_without_one():
    # Level 1 has a line of minimizers at t: outside the paper's literal assumption, so the paper's id
    # says ASSUMPTIONS_UNMET and the rank-change reading judges the jump.
    assert certificates.check("T6.continuity", rank_change_hierarchy()).verdict is Verdict.ASSUMPTIONS_UNMET
    jump = certificates.check("T6.continuity.rank_change", rank_change_hierarchy(jump=1.0))
    # x*(t + delta) = (1, 1) for every delta > 0, x*(t) = (1, 0): ||dx|| / delta grows like 1/delta.
    assert jump.quantity("jump_at_smallest_delta").value == pytest.approx(1.0, abs=1e-8)
    assert jump.measured == pytest.approx(1e4, rel=1e-6)
    assert jump.verdict is Verdict.REFUTED and jump.rigor is certificates.Rigor.EXACT
    smooth = certificates.check("T6.continuity.rank_change", rank_change_hierarchy(rank_change=False))
    assert smooth.measured == pytest.approx(1.0, rel=1e-6) and smooth.verdict is Verdict.HOLDS


@pytest.mark.parametrize("K1, verdict", [(2.0, Verdict.HOLDS), (0.5, Verdict.REFUTED)])
def test_continuity_with_user_constants(K1, verdict):
    # Without a rank change ||dx|| = delta exactly and g = 0: the bound K1 delta holds iff K1 >= 1.
    inp = dataclasses.replace(rank_change_hierarchy(rank_change=False), constants=(K1, 1.0))
    cert = certificates.check("T6.continuity.rank_change", inp)
    assert cert.measured == pytest.approx(1.0 / K1, rel=1e-6)
    assert cert.verdict is verdict


@pytest.mark.parametrize("rank_change, verdict", [(True, Verdict.INCONCLUSIVE), (False, Verdict.HOLDS)])
def test_continuity_with_a_nonzero_gradient(rank_change, verdict):
    # Level 2 now targets (5, 0): at x*(t) = (1, 0) its gradient is (-4, 0), so g = 4 > 0. A jump is
    # then allowed by the O(g) term for some K2 (undecidable without it); a smooth change is O(delta).
    base = rank_change_hierarchy(rank_change=rank_change)
    name, A, b = base.levels[1]
    inp = HierarchyInput((base.levels[0], (name, A, np.array([5.0, 0.0]))), None, base.perturbation)
    cert = certificates.check("T6.continuity.rank_change", inp)
    assert cert.quantity("max_level_gradient").value == pytest.approx(4.0)
    assert cert.verdict is verdict
    if verdict is Verdict.INCONCLUSIVE:
        assert "constant_K2_given" in cert.reason


@pytest.mark.parametrize("claim_id", ["T5.exact_penalty", "T5.infeasible", "T5.infeasible.least_violation",
                                      "T6.hierarchy", "T6.hierarchy.attained", "T6.continuity",
                                      "T6.continuity.rank_change"])
def test_replay_reproduces(claim_id):
    claim = certificates.claim(claim_id)
    cert = certificates.check(claim_id, claim.canonical_input())
    again = certificates.replay(cert.to_dict())
    assert again.verdict is cert.verdict and again.measured == cert.measured


@pytest.mark.parametrize("factory, match", [
    (lambda: PenaltyInput("scene"), "scene: expected an onnverify.Scene"),
    (lambda: PenaltyInput(canonical_scene(), rho_star=-1.0), "rho_star=-1.0: expected a finite number > 0"),
    (lambda: PenaltyInput(canonical_scene(), margin=2.0), "margin=2.0: expected a number in"),
    (lambda: HierarchyInput(()), "levels: expected at least one level"),
    (lambda: HierarchyInput((("a", np.eye(2), [0, 0]), ("b", np.eye(3), [0, 0, 0]))), r"levels\[1\].A: expected 2 columns"),
    (lambda: HierarchyInput((("a", np.eye(2), [0.0]),)), r"levels\[0\].b: expected length 2"),
    (lambda: HierarchyInput((("a", [[np.nan, 0]], [0.0]),)), r"levels\[0\].A: expected finite"),
    (lambda: HierarchyInput((("a", np.eye(2), [0, 0]),), delta=2.0), "delta=2.0"),
])
def test_bad_inputs(factory, match):
    with pytest.raises(ClaimInputError, match=match):
        factory()


@settings(max_examples=15, deadline=None)
@given(certificates.claim("T6.hierarchy.attained").strategy())
def test_property_hierarchy_nullity_matches_exact_and_layer(inp):
    cert = certificates.check("T6.hierarchy.attained", inp)
    _, dim = exact_lexicographic(inp)
    if cert.verdict in (Verdict.HOLDS, Verdict.REFUTED):
        assert cert.measured == dim
        layer = cert.quantity("layer_final_nullspace_dim").value
        if layer != dim:  # the float rank's tolerance (a subnormal row): the exact rank decided, and says so
            assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT
            assert cert.quantity("exact_final_nullspace_dim").value == dim
            assert f"the float rank said {layer:g}" in cert.reason


def test_hierarchy_nullity_of_a_subnormal_row_is_the_exact_one():
    """A = [[0, 2^-149]]: the float rank counts the row as zero (nullity 2), the exact rank does not
    (nullity 1). Found by the property above; the certificate showed the float nullity at rigor exact."""
    A = np.array([[0.0, 1.40129846e-45]])
    inp = HierarchyInput((("L1", A, np.zeros(1)),), perturbation=((np.zeros((1, 2)), np.zeros(1)),), delta=0.1)
    cert = certificates.check("T6.hierarchy.attained", inp)
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.EXACT
    assert cert.measured == 1.0 == exact_lexicographic(inp)[1] and cert.slack == -1.0
    assert "nullity 1 != 0 in exact rational arithmetic" in cert.reason and "float rank said 2" in cert.reason
    # two subnormal pivots: exactly full rank (unique), the float rank says nullity 2: not confirmed
    tiny = HierarchyInput((("L1", 1e-300 * np.eye(2), np.zeros(2)),), perturbation=((np.zeros((2, 2)), np.zeros(2)),),
                          delta=0.1)
    cert = certificates.check("T6.hierarchy.attained", tiny)
    assert cert.verdict is Verdict.INCONCLUSIVE and cert.measured == 0.0
    assert "the exact nullity is 0" in cert.reason


def test_infeasible_wrong_least_violation_point_is_inconclusive(monkeypatch):
    from onnverify.programs.penalty import LeastViolation, PenaltyProgram

    real = PenaltyProgram.least_violation

    def shifted(self):
        lv = real(self)
        return LeastViolation(x=lv.x + 0.05, violation=lv.violation, tau_reachable=lv.tau_reachable,
                              consistent=lv.consistent)

    monkeypatch.setattr(PenaltyProgram, "least_violation", shifted)
    cert = certificates.check("T5.infeasible.least_violation", PenaltyInput(inconsistent_scene(x_hat=(1.0, 0.5, 0.5))))
    assert cert.verdict is Verdict.INCONCLUSIVE
