"""The audit's statement-level findings: REFUTED only on a witness that meets every literal
assumption, PROVED only from a decision procedure, otherwise NOT REFUTED with the search stated.

Toy claims with known arithmetic: the verdict each must get follows from the numbers in the test.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import pytest
from hypothesis import strategies as st

from certificates import Assumption, Claim, Evidence, FreeConstant, LiteralAssumption, Rigor, Verdict, audit, check, decide
from certificates.registry import _REGISTRY
from certificates.registry import claims as registered_claims
from certificates.findings import StatementVerdict, judge_statement
from certificates.report import render_markdown


class _Toy(Claim):
    source = "toy:label"
    statement = "for every x >= 0: x <= 10"
    reading = "x against 10"
    input_kind = "number"
    for_all = True
    literal_assumptions = (LiteralAssumption("nonneg", "x >= 0", "toy:eq1"),)
    search_space = "floats in [-5, 50]"

    def strategy(self) -> Any:
        return st.floats(min_value=-5, max_value=50, allow_nan=False)

    def canonical_input(self) -> Any:
        return 3.0

    def encode(self, input: Any) -> dict[str, Any]:
        return {"x": float(input)}

    def decode(self, data: Mapping[str, Any]) -> Any:
        return float(data["x"])

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        nonneg = Assumption("nonneg", "x >= 0", x >= 0, f"x = {x}", source="toy:eq1")
        d = decide(measured=x, bound=10.0, band=1e-9, rigor=Rigor.EXACT, assumptions=(nonneg,),
                   recheck=lambda: (x > 10, Rigor.EXACT))
        return Evidence(d, 10.0, x, assumptions=(nonneg,))


class ToyForAll(_Toy):
    """Canonical 3 holds; the search over [-5, 50] finds x > 10 (which meets x >= 0)."""

    id = "TOYF.forall"


class ToyTrue(_Toy):
    """x <= 60 on [-5, 50]: never refuted."""

    id = "TOYF.true"

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        nonneg = Assumption("nonneg", "x >= 0", x >= 0, f"x = {x}", source="toy:eq1")
        d = decide(measured=x, bound=60.0, band=1e-9, rigor=Rigor.EXACT, assumptions=(nonneg,))
        return Evidence(d, 60.0, x, assumptions=(nonneg,))


class ToyUnlisted(_Toy):
    """REFUTED on its canonical input, but it does not report its literal assumption."""

    id = "TOYF.unlisted"

    def canonical_input(self) -> Any:
        return 20.0

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        d = decide(measured=x, bound=10.0, band=1e-9, rigor=Rigor.EXACT, recheck=lambda: (x > 10, Rigor.EXACT))
        return Evidence(d, 10.0, x)


class ToyRelaxed(_Toy):
    """REFUTED on its canonical input -1, where the literal x >= 0 fails but a relaxed one holds:
    the certificate itself is ASSUMPTIONS_UNMET for the paper's id; the reading below is REFUTED."""

    id = "TOYF.relaxed"

    def canonical_input(self) -> Any:
        return -1.0


class ToyRelaxedReading(_Toy):
    """The reading 'for every x >= -20: x <= -5': relaxes x >= 0 and is refuted at x = -1."""

    id = "TOYF.relaxed.reading"
    reading_of = "TOYF.relaxed"
    relaxes = ("nonneg",)
    relaxation = "x >= -20 instead of x >= 0"

    def canonical_input(self) -> Any:
        return -1.0

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        nonneg = Assumption("nonneg", "x >= 0", x >= 0, f"x = {x}", source="toy:eq1")
        ours = Assumption("relaxed", "x >= -20", x >= -20, literal=False)
        d = decide(measured=x, bound=-5.0, band=1e-9, rigor=Rigor.EXACT, assumptions=(ours,),
                   recheck=lambda: (x > -5, Rigor.EXACT))
        return Evidence(d, -5.0, x, assumptions=(nonneg, ours))


class ToyAdded(_Toy):
    """An assumption the claim adds (literal=False) narrows the class; its witness still refutes."""

    id = "TOYF.added"

    def canonical_input(self) -> Any:
        return 20.0

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        nonneg = Assumption("nonneg", "x >= 0", x >= 0, f"x = {x}", source="toy:eq1")
        finite = Assumption("finite", "x is finite (the bound needs it)", x < float("inf"), literal=False)
        d = decide(measured=x, bound=10.0, band=1e-9, rigor=Rigor.EXACT, assumptions=(nonneg, finite),
                   recheck=lambda: (x > 10, Rigor.EXACT))
        return Evidence(d, 10.0, x, assumptions=(nonneg, finite))


class ToyIdentity(_Toy):
    """An identity decided for the whole class: exact HOLDS means PROVED."""

    id = "TOYF.identity"
    decides_statement = True

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Evidence:
        nonneg = Assumption("nonneg", "x >= 0", True, "the class", source="toy:eq1")
        d = decide(measured=0.0, bound=0.0, sense="==", band=0.0, rigor=Rigor.EXACT, assumptions=(nonneg,))
        return Evidence(d, 0.0, 0.0, assumptions=(nonneg,),
                        constants=(FreeConstant("c", "quantified", None, "1", "c > 0", "HOLDS for every c > 0"),))


class ToyReading(ToyForAll):
    id = "TOYF.forall.reading"
    reading_of = "TOYF.forall"
    relaxes = ("nonneg",)
    relaxation = "drops x >= 0"


TOYS = (ToyForAll, ToyTrue, ToyUnlisted, ToyRelaxed, ToyRelaxedReading, ToyAdded, ToyIdentity, ToyReading)


@pytest.fixture
def toys(monkeypatch):
    registered_claims()
    for cls in TOYS:
        monkeypatch.setitem(_REGISTRY, cls.id, cls())


def _audit(*ids: str, examples: int = 40) -> Any:
    return audit(claims=list(ids), max_workers=1, progress=False, search_examples=examples)


def test_a_for_all_claim_that_holds_on_its_canonical_input_is_refuted_by_the_search(toys):
    cset = _audit("TOYF.forall")
    assert cset.certificate("TOYF.forall").verdict is Verdict.HOLDS  # the canonical input: 3 <= 10
    f = cset.finding("TOYF.forall")
    assert f.verdict is StatementVerdict.REFUTED and f.witness_from == "search"
    assert f.witness.verdict is Verdict.REFUTED and f.witness.measured > 10
    assert f.literal_assumptions_met is True
    assert check("TOYF.forall", f.witness.measured).verdict is Verdict.REFUTED  # the witness replays


def test_without_a_search_the_statement_is_not_refuted_and_never_holds(toys):
    f = _audit("TOYF.forall", examples=0).finding("TOYF.forall")
    assert f.verdict is StatementVerdict.NOT_REFUTED and f.search is None
    assert "no search was run" in f.reason


def test_not_refuted_records_the_search(toys):
    f = _audit("TOYF.true", examples=25).finding("TOYF.true")
    assert f.verdict is StatementVerdict.NOT_REFUTED
    assert (f.search.seed, f.search.max_examples, f.search.space) == (0, 25, "floats in [-5, 50]")
    assert f.search.evaluations >= 25 and "REFUTED" not in [v for v, n in f.search.verdicts.items() if n]


def test_a_refuted_certificate_that_does_not_report_its_literal_assumptions_refutes_nothing(toys):
    cset = _audit("TOYF.unlisted", examples=0)
    assert cset.certificate("TOYF.unlisted").verdict is Verdict.REFUTED
    f = cset.finding("TOYF.unlisted")
    assert f.verdict is StatementVerdict.NOT_REFUTED
    assert "not checked on the witness: nonneg" in f.reason


def test_a_witness_of_a_relaxed_reading_refutes_the_reading_not_the_paper(toys):
    cset = _audit("TOYF.relaxed", "TOYF.relaxed.reading", examples=0)
    assert cset.certificate("TOYF.relaxed").verdict is Verdict.ASSUMPTIONS_UNMET  # x = -1 < 0
    assert cset.finding("TOYF.relaxed").verdict is StatementVerdict.NOT_REFUTED
    reading = cset.finding("TOYF.relaxed.reading")
    assert reading.verdict is StatementVerdict.REFUTED and reading.reading_of == "TOYF.relaxed"
    assert reading.literal_assumptions_met is None  # its only literal assumption is the relaxed one


def test_an_added_assumption_does_not_disqualify_a_witness(toys):
    assert _audit("TOYF.added", examples=0).finding("TOYF.added").verdict is StatementVerdict.REFUTED


def test_a_decision_procedure_proves_and_a_reading_is_labelled(toys):
    cset = _audit("TOYF.identity", "TOYF.forall.reading")
    assert cset.finding("TOYF.identity").verdict is StatementVerdict.PROVED
    reading = cset.finding("TOYF.forall.reading")
    assert reading.reading_of == "TOYF.forall" and reading.relaxes == ("nonneg",)
    assert reading.to_dict()["scope"] == "a named reading of TOYF.forall"


def test_judge_statement_prefers_the_canonical_witness(toys):
    from certificates.registry import claim

    bad = check("TOYF.forall", 30.0)
    f = judge_statement(claim("TOYF.forall"), bad)
    assert f.verdict is StatementVerdict.REFUTED and f.witness_from == "canonical"


def test_reports_carry_the_findings_and_say_each_certificate_is_about_its_input(toys):
    cset = _audit("TOYF.forall", "TOYF.identity")
    data = json.loads(json.dumps(cset.to_dict()))
    assert data["findings_summary"] == {"REFUTED": 1, "NOT REFUTED": 0, "PROVED": 1}
    assert [f["claim"] for f in data["findings"]] == ["TOYF.forall", "TOYF.identity"]
    assert all(c["scope"] == "this input" for c in data["certificates"])
    assert data["findings"][1]["constants"][0]["verdict_as_function"] == "HOLDS for every c > 0"
    md = render_markdown(cset)
    assert "## Findings on the paper's statements" in md
    assert "| TOYF.forall | REFUTED | paper | search | yes |" in md
    assert "verdict on this input" in md


def test_audit_rejects_a_bad_budget(toys):
    from certificates.errors import ClaimInputError

    with pytest.raises(ClaimInputError, match="search_examples=-1"):
        audit(claims=["TOYF.true"], search_examples=-1, progress=False)


def test_the_audit_search_stops_at_the_first_witness(toys):
    from certificates import search

    first = search("TOYF.forall", max_examples=40, seed=0, shrink=False)
    shrunk = search("TOYF.forall", max_examples=40, seed=0)
    assert first.verdict is shrunk.verdict is Verdict.REFUTED
    record = first.artifacts["search"]
    # hypothesis replays the failing example once to report it; nothing is shrunk
    assert record["shrink"] is False and record["examples_tried"] <= record["evaluations"] <= record["examples_tried"] + 1
    assert shrunk.artifacts["search"]["evaluations"] >= record["evaluations"]
