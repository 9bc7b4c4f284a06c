"""``onnverify certify | audit | search`` end to end, as a user runs them.

The audit runs once per module (a module-scoped fixture); its report feeds the replay test
(every certificate replays to the same verdict and numbers) and the ``--fail-on`` tests, whose
expected exit codes follow from the verdicts in that report, never from a table.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from certificates import Claim
from certificates.certification import FAIL_ON, REPORT_SCHEMA
from certificates.registry import claims as registered_claims
from certificates.registry import replay

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "examples" / "scenes" / "tabletop.json"
DESIGN = ROOT / "examples" / "designs" / "servo_delay.json"


def onnverify(*args: str, timeout_s: float = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run(
        [sys.executable, "-m", "onnverify", *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout_s, check=False,
    )


def onnverify_here(capsys, *args: str) -> tuple[int, str, str]:
    """The CLI in this process (imports already paid): exit code, stdout, stderr."""
    from onnverify.cli import main

    capsys.readouterr()
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def _load(directory: Path) -> dict:
    for name in ("report.json", "report.md", "report.html"):
        assert (directory / name).is_file(), f"{name} missing in {directory}"
    data = json.loads((directory / "report.json").read_text())
    assert data["schema"] == REPORT_SCHEMA
    return data


def _expected_exit(verdicts: list[str], level: str) -> int:
    return 1 if any(v in {f.value for f in FAIL_ON[level]} for v in verdicts) else 0


@pytest.fixture(scope="module")
def audit_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("audit")
    done = onnverify("audit", "--report", str(out), "--workers", "2", "--no-progress")
    assert done.returncode == 0, done.stderr[-3000:]  # without --fail-on, REFUTED is not an error
    return out


@pytest.fixture(scope="module")
def audit_report(audit_dir) -> dict:
    return _load(audit_dir)


@pytest.mark.browser
def test_the_audit_html_opens_in_chromium(audit_dir, audit_report, tmp_path):
    from test_report_browser import _open

    console, pixels = _open(audit_dir / "report.html", tmp_path)
    assert console == [], "console messages:\n" + "\n".join(console)
    assert float(pixels[..., :3].std()) > 0.05
    html = (audit_dir / "report.html").read_text()
    plots = sum(len(c["artifacts"].get("plots", [])) for c in audit_report["certificates"])
    assert html.count('src="data:image/png;base64,') + html.count("plot could not be drawn") == plots


def test_audit_reports_every_registered_claim_once(audit_report):
    ids = [c["claim"] for c in audit_report["certificates"]]
    assert sorted(ids) == sorted(c.id for c in registered_claims())
    assert len(ids) == len(set(ids))
    assert audit_report["kind"] == "audit"
    assert sum(audit_report["summary"].values()) == len(ids)


def _same_number(a, b) -> bool:
    if a is None or isinstance(a, str) or b is None or isinstance(b, str):
        return a == b
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def _replay(entry: dict) -> dict:
    return replay(entry).to_dict()


def test_the_docs_findings_table_and_the_readme_summary_are_the_audits(audit_dir):
    # The findings table of docs/findings.md and the summary line of README.md are generated from
    # the audit (certificates/_internal/readme_findings.py): a code change that moves a finding
    # must regenerate them, or this fails.
    from certificates._internal.readme_findings import (
        BEGIN,
        SUMMARY_BEGIN,
        findings_summary,
        findings_table,
        replace_block,
        update,
    )

    report = json.loads((audit_dir / "report.json").read_text())
    regenerate = ("regenerate: onnverify audit --report audit && python -m "
                  "certificates._internal.readme_findings audit/report.json docs/findings.md README.md")
    page = (ROOT / "docs" / "findings.md").read_text(encoding="utf-8")
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert BEGIN in page and SUMMARY_BEGIN in readme
    assert replace_block(page, findings_table(report)) == page, "docs/findings.md table differs from the audit; " + regenerate
    assert update(readme, report) == readme, "README.md findings summary differs from the audit; " + regenerate
    # every claim id of the audit has its row, and the README's line counts what the table shows
    ids = [f["claim"] for f in report["findings"]]
    assert all(f"| `{i}` |" in page for i in ids)
    assert findings_summary(report) in readme and findings_summary(report) in page


def test_every_claim_reports_its_literal_assumptions(audit_report):
    # DESIGN.md: each claim carries the paper's assumptions as stated, with their labels, checked
    # and reported on every certificate (here: on its canonical input).
    from certificates.registry import claim

    for entry in audit_report["certificates"]:
        the_claim = claim(entry["claim"])
        literal = the_claim.literal_assumptions
        # a reading may relax every assumption of the id it reads, and keep none
        all_relaxed = the_claim.reading_of is not None and set(the_claim.relaxes) >= {
            a.name for a in claim(the_claim.reading_of).literal_assumptions}
        assert literal or all_relaxed, f"{entry['claim']}: no literal_assumptions"
        assert all(a.source for a in literal), f"{entry['claim']}: a literal assumption without its label or line"
        reported = {a["name"]: a for a in entry["assumptions"]}
        for a in literal:
            assert a.name in reported, f"{entry['claim']}: literal assumption {a.name!r} not on the certificate"
            assert reported[a.name]["source"] == a.source, (entry["claim"], a.name)
        # an INCONCLUSIVE decided nothing: it never carries rigor exact
        assert not (entry["verdict"] == "INCONCLUSIVE" and entry["rigor"] == "exact"), entry["claim"]


def test_every_reading_names_what_it_reads_and_relaxes():
    from certificates.registry import claim

    ids = {c.id for c in registered_claims()}
    for c in registered_claims():
        if c.reading_of is None:
            assert not c.relaxes, f"{c.id}: relaxes without reading_of"
            continue
        assert c.reading_of in ids and c.reading_of != c.id, c.id
        assert c.relaxation, f"{c.id}: a reading must say what it relaxes and why"
        names = {a.name for a in claim(c.reading_of).literal_assumptions}
        assert set(c.relaxes) <= names, f"{c.id}: relaxes {set(c.relaxes) - names}, not literal assumptions of {c.reading_of}"


def test_no_statement_the_library_refutes_stands_unrefuted(audit_report):
    # Every REFUTED finding has a replayable witness that meets every literal assumption; no
    # finding is HOLDS (the vocabulary has none).
    for f in audit_report["findings"]:
        assert f["verdict"] in {"REFUTED", "NOT REFUTED", "PROVED"}
        if f["verdict"] == "REFUTED":
            assert f["witness"]["verdict"] == "REFUTED" and f["literal_assumptions_met"] is True, f["claim"]
            assert replay(f["witness"]).verdict.value == "REFUTED", f["claim"]
        if f["verdict"] == "PROVED":
            assert f["canonical_verdict"] == "HOLDS", f["claim"]


def test_every_audit_certificate_replays_to_the_same_verdict_and_numbers(audit_report):
    from onnverify.campaign import map_tasks

    replayable = []
    for entry in audit_report["certificates"]:
        if entry["input"]["data"] is None:
            # Nothing to replay: the certificate must say why (never a silent HOLDS).
            assert entry["verdict"] == "INCONCLUSIVE", entry["claim"]
            assert "could not" in entry["reason"] or "raised" in entry["reason"], entry["reason"]
        else:
            replayable.append(entry)
    for entry, again in zip(replayable, map_tasks(_replay, replayable, max_workers=2)):
        assert (again["verdict"], again["rigor"]) == (entry["verdict"], entry["rigor"]), entry["claim"]
        for key in ("measured", "bound", "slack"):
            assert _same_number(again[key], entry[key]), (entry["claim"], key, again[key], entry[key])


def _fastest(audit_report: dict, verdict: str) -> str | None:
    entries = [c for c in audit_report["certificates"] if c["verdict"] == verdict]
    return min(entries, key=lambda c: c["elapsed_s"])["claim"] if entries else None


class _AlwaysInconclusive(Claim):
    """A claim whose computation fails numerically: check() makes it INCONCLUSIVE."""

    id = "CLITEST.inconclusive"
    source = statement = reading = "test"
    input_kind = "number"

    def evaluate(self, input, *, backend, tolerance):
        raise ZeroDivisionError("the test claim divides by zero")

    def strategy(self):
        from hypothesis import strategies as st

        return st.just(1.0)

    def canonical_input(self):
        return 1.0

    def encode(self, input):
        return {"x": input}

    def decode(self, data):
        return data["x"]


@pytest.fixture
def inconclusive_claim(monkeypatch) -> str:
    from certificates.registry import _REGISTRY

    registered_claims()
    monkeypatch.setitem(_REGISTRY, _AlwaysInconclusive.id, _AlwaysInconclusive())
    return _AlwaysInconclusive.id


@pytest.mark.parametrize(
    ("verdict", "level"),
    [("HOLDS", "inconclusive"), ("REFUTED", "refuted"), ("INCONCLUSIVE", "refuted"), ("INCONCLUSIVE", "inconclusive")],
)
def test_fail_on_exit_codes(audit_report, inconclusive_claim, capsys, verdict, level):
    # HOLDS and REFUTED: the fastest such claim of the real audit; INCONCLUSIVE: a test claim
    # (registered in this process, where the command runs), since the audit may have none.
    claim_id = inconclusive_claim if verdict == "INCONCLUSIVE" else _fastest(audit_report, verdict)
    if claim_id is None:
        pytest.skip(f"the audit has no {verdict} certificate to exercise --fail-on with")
    code, out, err = onnverify_here(capsys, "audit", "--claims", claim_id, "--fail-on", level, "--workers", "1",
                                    "--search-examples", "0", "--no-progress")
    assert code == _expected_exit([verdict], level), err[-2000:]
    if code:
        assert f"--fail-on {level}: {claim_id} ({verdict})" in err


def test_certify_the_example(tmp_path):
    # The README's main command: the tabletop scene with the servo loop design.
    assert DESIGN.is_file(), f"{DESIGN} is missing (the ORTSF example design)"
    done = onnverify("certify", str(SCENE), "--design", str(DESIGN), "--report", str(tmp_path),
                     "--fail-on", "inconclusive", "--explain", "--no-progress")
    data = _load(tmp_path)
    verdicts = [c["verdict"] for c in data["certificates"]]
    assert done.returncode == _expected_exit(verdicts, "inconclusive"), done.stderr[-3000:]
    assert data["certificates"], "no claim applies to the example"
    registered = {c.id for c in registered_claims()}
    assert {c["claim"] for c in data["certificates"]} | set(data["not_applicable"]) == registered
    assert data["provenance"]["scene_file"] == str(SCENE)
    assert data["provenance"]["design_file"] == str(DESIGN)
    html = (tmp_path / "report.html").read_text()
    markdown = (tmp_path / "report.md").read_text()
    for entry in data["certificates"]:
        assert entry["claim"] in html
        assert f"**{entry['verdict']}**" in markdown
    # --explain: the ontology trace of the scene rides along in every format.
    assert data["explanation"]["action"]["class"] == "CandidateForPickUp"
    assert "Explanation trace" in html and "## Explanation trace" in markdown


def test_search_cli_writes_a_replayable_report(audit_report, capsys, tmp_path):
    claim_id = _fastest(audit_report, "HOLDS") or audit_report["certificates"][0]["claim"]
    code, out, err = onnverify_here(capsys, "search", claim_id, "--max-examples", "3", "--seed", "7",
                                    "--report", str(tmp_path))
    assert code == 0, err[-3000:]
    assert "(seed 7)" in out
    data = _load(tmp_path)
    (entry,) = data["certificates"]
    assert entry["claim"] == claim_id and data["kind"] == "search"
    assert entry["artifacts"]["search"]["seed"] == 7
    assert replay(entry).verdict.value == entry["verdict"]


def test_list_claims_shows_every_id(capsys):
    code, out, err = onnverify_here(capsys, "certify", "--list-claims")
    assert code == 0, err
    for c in registered_claims():
        assert c.id in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["audit", "--backend", "osqq"], "did you mean 'osqp'"),
        (["search", "T1.rat"], "is not a registered claim"),
        (["certify", "no/such/scene.json"], "no/such/scene.json"),
        (["certify"], "give SCENE.json"),
        (["search", "T1.rate", "--max-examples", "0"], "max_examples=0"),
    ],
)
def test_cli_errors_are_clean_messages(capsys, args, message):
    code, out, err = onnverify_here(capsys, *args)
    assert code == 2, (code, err[-2000:])
    assert message in err
    assert "Traceback" not in err


def test_cli_error_from_a_fresh_process_is_clean():
    done = onnverify("certify", "no/such/scene.json")
    assert done.returncode == 2 and "no such scene file" in done.stderr and "Traceback" not in done.stderr
