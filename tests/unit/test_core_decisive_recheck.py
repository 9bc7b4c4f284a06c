"""``decide(..., decisive_recheck=True)``: an exact decision procedure settles in-band margins."""

from __future__ import annotations

import pytest

from certificates import Rigor, Verdict, decide


def _exact(violated):
    calls = []

    def recheck():
        calls.append(1)
        return violated, Rigor.EXACT

    return recheck, calls


@pytest.mark.parametrize(
    "measured, violated, expected",
    [
        (1.0, False, Verdict.HOLDS),  # attained with equality, exact says it holds
        (1.0 + 1e-9, True, Verdict.REFUTED),  # in band, exact says violated
        (1.0 + 1e-9, None, Verdict.INCONCLUSIVE),  # in band, exact not possible
        (2.0, False, Verdict.HOLDS),  # float says violated, the exact procedure overrules it
        (2.0, True, Verdict.REFUTED),
    ],
)
def test_decisive_recheck_decides_in_and_outside_the_band(measured, violated, expected):
    recheck, calls = _exact(violated)
    decision = decide(measured=measured, bound=1.0, band=1e-6, rigor=Rigor.NUMERICAL,
                      recheck=recheck, decisive_recheck=True)
    assert decision.verdict is expected
    assert calls == [1]
    # a decision carries the exact rigor; an INCONCLUSIVE decided nothing and keeps the float one
    assert decision.rigor is (Rigor.NUMERICAL if expected is Verdict.INCONCLUSIVE else Rigor.EXACT)


def test_non_decisive_recheck_leaves_the_band_inconclusive_and_is_not_called():
    recheck, calls = _exact(False)
    decision = decide(measured=1.0, bound=1.0, band=1e-6, rigor=Rigor.NUMERICAL, recheck=recheck)
    assert decision.verdict is Verdict.INCONCLUSIVE
    assert calls == []


def test_clear_margin_never_calls_the_recheck():
    recheck, calls = _exact(True)
    decision = decide(measured=0.5, bound=1.0, band=1e-6, rigor=Rigor.NUMERICAL,
                      recheck=recheck, decisive_recheck=True)
    assert decision.verdict is Verdict.HOLDS and calls == []


def test_failed_solve_wins_over_an_exact_recheck():
    from certificates import SolveRecord

    recheck, calls = _exact(False)
    bad = SolveRecord("x*", "osqp", "INACCURATE", "solved inaccurate", accurate=False)
    decision = decide(measured=1.0, bound=1.0, band=1e-6, rigor=Rigor.NUMERICAL, solutions=[bad],
                      recheck=recheck, decisive_recheck=True)
    assert decision.verdict is Verdict.INCONCLUSIVE and calls == []
