"""The T1 rechecks' answers (certificates.core.decide): an exact recheck that ran and decided nothing
(a ball that straddles, an exact step that fails) does not confirm the float violation (INCONCLUSIVE),
and a violation on an input over the exact budget is REFUTED at the float rigor naming the size and
the budget, not 'the recheck was not possible'. Each test fails on the parent commit."""

from __future__ import annotations

import pytest

import certificates
import certificates.exact as exact
from certificates import Rigor, Verdict
from certificates.catalog import _onn_common as onn
from certificates.errors import ExactArithmeticError


def canonical(claim_id: str):
    return certificates.check(claim_id, certificates.claim(claim_id).canonical_input())


def fail(*a, **k):
    raise ExactArithmeticError("matrix: exactly singular (forced by the test)", field="matrix")


@pytest.mark.parametrize("claim_id", ["T1.averaged", "T1.rate"])
@pytest.mark.parametrize("forced", [lambda *a, **k: None, fail], ids=["straddle", "exact-step-fails"])
def test_t1_exact_recheck_that_decides_nothing_does_not_confirm(monkeypatch, claim_id, forced):
    before = canonical(claim_id)
    assert before.verdict is Verdict.REFUTED and before.rigor is Rigor.EXACT
    monkeypatch.setattr(exact, "compare", forced)
    cert = canonical(claim_id)
    assert cert.verdict is Verdict.INCONCLUSIVE, cert.reason
    assert "does not confirm" in cert.reason and "not possible" not in cert.reason


def test_t1_rate_over_the_exact_budget_names_size_and_budget(monkeypatch):
    monkeypatch.setattr(onn, "EXACT_MAX", 0)
    cert = canonical("T1.rate")
    assert cert.verdict is Verdict.REFUTED and cert.rigor is Rigor.NUMERICAL, cert.reason
    assert "over the exact budget of 0" in cert.reason and "not possible" not in cert.reason
