"""The verdict rules of certificates.decide, path by path (DESIGN.md, certificates section)."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from certificates import Assumption, Rigor, SolveRecord, Verdict, decide

OK_SOLVE = SolveRecord("qp", "direct", "OPTIMAL", "solved", accurate=True)
BAD_SOLVE = SolveRecord("qp", "osqp", "INACCURATE", "solved inaccurate", accurate=False)
MET = Assumption("convex", "mu > 0", True, "mu = 0.5")
UNMET = Assumption("convex", "mu > 0", False, "mu = -0.1", margin=-0.1)
UNDECIDED = Assumption("convex", "mu > 0", None, "lambda_min straddles 0")


class Recheck:
    """A recheck that answers ``answer`` and counts its calls."""

    def __init__(self, answer, rigor=Rigor.EXACT):
        self.answer, self.rigor, self.calls = answer, rigor, 0

    def __call__(self):
        self.calls += 1
        return self.answer, self.rigor


def run(measured, bound=1.0, *, sense="<=", band=1e-3, assumptions=(), solutions=(), recheck=None):
    return decide(
        measured=measured,
        bound=bound,
        sense=sense,
        band=band,
        rigor=Rigor.NUMERICAL,
        assumptions=assumptions,
        solutions=solutions,
        recheck=recheck,
    )


@pytest.mark.parametrize(
    ("kwargs", "verdict", "reason"),
    [
        # Rule 1: a false assumption wins over everything else, bad solves included.
        (dict(measured=0.5, assumptions=(UNMET,)), Verdict.ASSUMPTIONS_UNMET, "mu = -0.1"),
        (dict(measured=5.0, assumptions=(UNMET, MET), solutions=(BAD_SOLVE,)), Verdict.ASSUMPTIONS_UNMET, "convex"),
        # Rule 2: a failed solve, an undecided assumption, a non-number.
        (dict(measured=0.5, solutions=(OK_SOLVE, BAD_SOLVE)), Verdict.INCONCLUSIVE, "inaccurate solve"),
        (dict(measured=5.0, solutions=(BAD_SOLVE,)), Verdict.INCONCLUSIVE, "osqp: INACCURATE"),
        (dict(measured=0.5, assumptions=(UNDECIDED,)), Verdict.INCONCLUSIVE, "undecided: convex"),
        (dict(measured=float("nan")), Verdict.INCONCLUSIVE, "not a finite number"),
        (dict(measured=None), Verdict.INCONCLUSIVE, "not a finite number"),
        (dict(measured=0.5, bound=float("inf")), Verdict.INCONCLUSIVE, "not a finite number"),
        # Rule 3: inside the band either way.
        (dict(measured=1.0), Verdict.INCONCLUSIVE, "inside the tolerance band"),
        (dict(measured=1.0 + 0.9e-3), Verdict.INCONCLUSIVE, "inside the tolerance band"),
        (dict(measured=1.0 - 0.9e-3), Verdict.INCONCLUSIVE, "inside the tolerance band"),
        # Rule 5: clear slack.
        (dict(measured=0.5, assumptions=(MET,), solutions=(OK_SOLVE,)), Verdict.HOLDS, "slack 0.5"),
        (dict(measured=2.0, sense=">="), Verdict.HOLDS, "slack 1"),
        (dict(measured=1.0 + 1e-4, sense="=="), Verdict.HOLDS, "|measured - bound|"),
        # Rule 4: a violation without a recheck is REFUTED at float rigor.
        (dict(measured=1.5), Verdict.REFUTED, "no exact recheck"),
        (dict(measured=0.5, sense=">="), Verdict.REFUTED, "no exact recheck"),
        (dict(measured=1.5, sense="=="), Verdict.REFUTED, "no exact recheck"),
    ],
)
def test_rules(kwargs, verdict, reason):
    decision = run(**kwargs)
    assert decision.verdict is verdict
    assert reason in decision.reason


def test_slack_sign_convention():
    assert run(0.25).slack == pytest.approx(0.75)
    assert run(1.25, sense=">=").slack == pytest.approx(0.25)
    assert run(1.25, sense="==").slack == pytest.approx(-0.25)
    assert run(0.5, assumptions=(UNMET,)).slack is None
    assert run(0.5, solutions=(BAD_SOLVE,)).slack is None


@pytest.mark.parametrize(
    ("answer", "verdict", "rigor", "reason"),
    [
        (True, Verdict.REFUTED, Rigor.EXACT, "confirmed at rigor exact"),
        # an INCONCLUSIVE decided nothing: it keeps the float rigor, never "exact"
        (False, Verdict.INCONCLUSIVE, Rigor.NUMERICAL, "does not confirm"),
        (None, Verdict.REFUTED, Rigor.NUMERICAL, "recheck was not possible"),
    ],
)
def test_recheck_paths(answer, verdict, rigor, reason):
    recheck = Recheck(answer)
    decision = run(2.0, recheck=recheck)
    assert (decision.verdict, decision.rigor) == (verdict, rigor)
    assert reason in decision.reason
    assert recheck.calls == 1


@pytest.mark.parametrize("measured", [0.2, 1.0, 1.0005])
def test_recheck_not_called_without_apparent_violation(measured):
    recheck = Recheck(True)
    run(measured, recheck=recheck)
    assert recheck.calls == 0


def test_recheck_not_called_when_a_solve_failed():
    recheck = Recheck(True)
    assert run(5.0, solutions=(BAD_SOLVE,), recheck=recheck).verdict is Verdict.INCONCLUSIVE
    assert recheck.calls == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (dict(band=-1e-3), "band=-0.001"),
        (dict(band=float("nan")), "band=nan"),
        (dict(band=float("inf")), "band=inf"),
        (dict(sense="<"), "sense='<'"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        run(0.5, **kwargs)


finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
bands = st.floats(min_value=0.0, max_value=10.0, allow_nan=False)


@given(finite, finite, bands, st.sampled_from(["<=", ">="]))
def test_inequality_verdict_is_the_sign_of_the_slack(measured, bound, band, sense):
    decision = run(measured, bound, sense=sense, band=band)
    slack = bound - measured if sense == "<=" else measured - bound
    assert decision.slack == pytest.approx(slack)
    if slack > band:
        assert decision.verdict is Verdict.HOLDS
    elif slack >= -band:
        assert decision.verdict is Verdict.INCONCLUSIVE
    else:
        assert decision.verdict is Verdict.REFUTED


@given(finite, finite, bands, st.sampled_from(["<=", ">=", "=="]), st.booleans())
def test_never_holds_on_a_failed_solve(measured, bound, band, sense, undecided):
    extra = (UNDECIDED,) if undecided else ()
    decision = run(measured, bound, sense=sense, band=band, solutions=(OK_SOLVE, BAD_SOLVE), assumptions=extra)
    assert decision.verdict is Verdict.INCONCLUSIVE


@given(st.floats(min_value=-10, max_value=10, allow_nan=False), bands)
def test_crossing_the_bound_changes_the_verdict(offset, band):
    # measured = bound + offset for `<=`: HOLDS below the band, REFUTED above it.
    decision = run(1.0 + offset, 1.0, band=band, recheck=Recheck(True))
    margin = 1e-9  # keep away from the float rounding of 1.0 + offset
    if -offset > band + margin:
        assert decision.verdict is Verdict.HOLDS
    elif offset > band + margin:
        assert decision.verdict is Verdict.REFUTED and decision.rigor is Rigor.EXACT
    elif abs(offset) < band - margin:
        assert decision.verdict is Verdict.INCONCLUSIVE


def test_an_inconclusive_never_carries_rigor_exact():
    from certificates.core import Decision

    assert Decision(Verdict.INCONCLUSIVE, Rigor.EXACT, None, "x").rigor is Rigor.NUMERICAL
    assert Decision(Verdict.REFUTED, Rigor.EXACT, -1.0, "x").rigor is Rigor.EXACT
    assert Decision(Verdict.HOLDS, Rigor.EXACT, 1.0, "x").rigor is Rigor.EXACT


def test_a_recheck_that_does_not_exist_here_names_why_in_the_reason():
    from certificates.core import Rigor, Verdict, decide

    d = decide(measured=2.0, bound=1.0, sense="<=", band=1e-9, rigor=Rigor.NUMERICAL,
               recheck=lambda: (None, Rigor.EXACT), no_recheck="no exact recheck: 500 unknowns, over the budget of 120")
    assert d.verdict is Verdict.REFUTED and d.rigor is Rigor.NUMERICAL
    assert d.reason == "violated by 1; no exact recheck: 500 unknowns, over the budget of 120"
    ran = decide(measured=2.0, bound=1.0, sense="<=", band=1e-9, rigor=Rigor.NUMERICAL,
                 recheck=lambda: (False, Rigor.EXACT), no_recheck="never used")
    assert ran.verdict is Verdict.INCONCLUSIVE and "never used" not in ran.reason


def test_a_recheck_names_what_stopped_it_in_its_third_element():
    """``(None, rigor, why)``: the recheck's own words replace decide's generic ones, for a
    confirming recheck (no recheck here: REFUTED at the float rigor) and for a decisive one
    (undecided: INCONCLUSIVE); with any other outcome the words are not used."""
    from certificates.core import Rigor, Verdict, decide, recheck_outcome

    why = "a diagram of 90 points, over the budget of 80"
    d = decide(measured=2.0, bound=1.0, sense="<=", band=1e-9, rigor=Rigor.NUMERICAL,
               recheck=lambda: (None, Rigor.EXACT, why), no_recheck="generic words")
    assert d.verdict is Verdict.REFUTED and d.rigor is Rigor.NUMERICAL
    assert d.reason == f"violated by 1; {why}"
    for measured in (2.0, 1.0):  # a violation, and an equality inside the band
        d = decide(measured=measured, bound=1.0, sense="<=", band=1e-9, rigor=Rigor.NUMERICAL,
                   recheck=lambda: (None, Rigor.EXACT, why), decisive_recheck=True)
        assert d.verdict is Verdict.INCONCLUSIVE and d.reason.endswith(f"; {why}"), d.reason
        assert "not possible" not in d.reason
    plain = decide(measured=2.0, bound=1.0, sense="<=", band=1e-9, rigor=Rigor.NUMERICAL,
                   recheck=lambda: (None, Rigor.EXACT), decisive_recheck=True)
    assert plain.reason.endswith("the exact recheck was not possible")
    confirmed = decide(measured=2.0, bound=1.0, sense="<=", band=1e-9, rigor=Rigor.NUMERICAL,
                       recheck=lambda: (True, Rigor.EXACT, why))
    assert confirmed.verdict is Verdict.REFUTED and confirmed.rigor is Rigor.EXACT and why not in confirmed.reason
    holds = decide(measured=1.0, bound=1.0, sense="<=", band=1e-9, rigor=Rigor.NUMERICAL,
                   recheck=lambda: (False, Rigor.EXACT, why), decisive_recheck=True)
    assert holds.verdict is Verdict.HOLDS and why not in holds.reason
    assert recheck_outcome((None, Rigor.EXACT)) == (None, Rigor.EXACT, None)
    assert recheck_outcome((False, Rigor.EXACT, why)) == (False, Rigor.EXACT, None)
    assert recheck_outcome((None, Rigor.EXACT, "")) == (None, Rigor.EXACT, None)
