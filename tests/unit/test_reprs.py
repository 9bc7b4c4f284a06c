"""Short reprs and notebook tables of certificates, solutions, comparisons and loop analyses (issue 15).

The repr must stay a line or a few whatever the object holds (a certificate's dataclass repr
was 5,446 characters); the HTML and Markdown forms are verdict tables in which user text
(claim ids, reasons, units, design and backend names) stays text: parsed back, a cell holds
exactly the string that went in, and no tag or table row can be injected.
"""

from __future__ import annotations

import dataclasses
import math
from html.parser import HTMLParser

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import solvers
from certificates import Certificate, CertificateSet, Rigor, Verdict
from certificates._internal.display import REASON_CHARS, shorten
from onnverify.ortsf import LoopDesign, analyze_loop

HOSTILE = 'T9.<script>alert("x")</script>|*b*_[l](http://e)\n| T9.fake | HOLDS |'


class _Cells(HTMLParser):
    """Collects the tags opened and the text of every ``<td>``/``<th>``/``<caption>``/``<div>``."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[str] = []
        self.cells: list[str] = []
        self._open = False

    def handle_starttag(self, tag: str, attrs: list) -> None:
        self.tags.append(tag)
        if tag in ("td", "th", "caption", "div", "li", "summary"):
            self.cells.append("")
            self._open = True

    def handle_endtag(self, tag: str) -> None:
        if tag in ("td", "th", "caption", "div", "li", "summary"):
            self._open = False

    def handle_data(self, data: str) -> None:
        if self._open:
            self.cells[-1] += data


def _parse(text: str) -> _Cells:
    p = _Cells()
    p.feed(text)
    p.close()
    return p


def _cert(claim: str = "T1.rate", reason: str = "slack 0.37 > tolerance band 1e-05", **kw) -> Certificate:
    base = dict(
        claim=claim, source="thm:rate", statement="the rate is at most 1/2", reading="rho <= 1/2 measured",
        verdict=Verdict.HOLDS, rigor=Rigor.NUMERICAL, bound=0.5, measured=0.25, units="1", slack=0.25,
        reason=reason, input={"kind": "toy", "data": {"x": [0.0] * 500}},
        artifacts={"series": list(range(2000))},
    )
    base.update(kw)
    return Certificate(**base)


# -- certificates ---------------------------------------------------------------------------


def test_certificate_repr_is_one_short_line_with_id_verdict_rigor_and_reason() -> None:
    long_reason = "the exact recheck found " + "a very long explanation " * 40
    r = repr(_cert(reason=long_reason, verdict=Verdict.REFUTED, rigor=Rigor.EXACT, slack=-0.1))
    assert "\n" not in r and len(r) < 200, r
    assert r.startswith("Certificate(T1.rate REFUTED exact, slack -0.1 [1]: 'the exact recheck found")
    assert r.endswith("...')")
    assert str(list(range(2000))) not in r  # artifacts and inputs stay out of the repr


def test_set_repr_counts_verdicts_and_lists_a_few_lines() -> None:
    certs = tuple(_cert(claim=f"T{i:02d}", verdict=Verdict.REFUTED if i % 4 == 0 else Verdict.HOLDS) for i in range(20))
    cset = CertificateSet(certs, not_applicable=("X.a", "X.b"))
    lines = repr(cset).splitlines()
    assert lines[0] == "CertificateSet(certify: 20 certificates (15 HOLDS, 5 REFUTED), 2 not applicable)"
    assert 2 <= len(lines) <= 10 and lines[-1].strip().startswith("... and 12 more")
    assert lines[1].split()[:3] == ["T00", "REFUTED", "numerical,"]
    assert len(repr(cset)) < 1200


def test_certificate_html_escapes_user_text_and_keeps_it_verbatim() -> None:
    cert = _cert(claim=HOSTILE, reason=HOSTILE, units="<b>m</b>", statement="<img src=x onerror=alert(1)>")
    cset = CertificateSet((cert, _cert()), provenance={"scene_name": "<iframe>"})
    for text in (cert._repr_html_(), cset._repr_html_()):
        parsed = _parse(text)
        assert set(parsed.tags) <= {"table", "caption", "thead", "tbody", "tr", "th", "td", "div"}, parsed.tags
        flat = " ".join(HOSTILE.split())
        assert flat in parsed.cells  # the claim id and the reason, as text
        assert "<b>m</b>" in parsed.cells
    assert "<img src=x onerror=alert(1)>" in _parse(cert._repr_html_()).cells  # the caption
    assert any("<iframe>" in c for c in _parse(cset._repr_html_()).cells)


def test_markdown_table_has_one_row_per_certificate_whatever_the_reason() -> None:
    certs = (_cert(claim=HOSTILE, reason=HOSTILE), _cert())
    md = CertificateSet(certs)._repr_markdown_()
    rows = [line for line in md.splitlines() if line.startswith("|")]
    assert len(rows) == 2 + len(certs)  # header, rule, one per certificate: no forged row
    assert "<script>" not in md and "T9.fake" in md


@given(st.text(min_size=0, max_size=300))
def test_html_cell_round_trips_any_reason(reason: str) -> None:
    parsed = _parse(_cert(reason=reason)._repr_html_())
    assert " ".join(reason.split()) in parsed.cells
    assert set(parsed.tags) <= {"table", "caption", "thead", "tbody", "tr", "th", "td", "div"}


@given(st.text(max_size=400), st.integers(min_value=8, max_value=120))
def test_shorten_is_one_bounded_line_and_a_prefix_of_the_text(text: str, limit: int) -> None:
    out = shorten(text, limit)
    flat = " ".join(text.split())
    assert len(out) <= limit and "\n" not in out
    if len(flat) <= limit:
        assert out == flat
    else:
        assert out.endswith("...") and flat.startswith(out[:-3])


def test_reason_limit_is_what_the_repr_uses() -> None:
    reason = "x" * (REASON_CHARS + 50)
    assert repr(_cert(reason=reason)).count("x") == REASON_CHARS - 3


# -- the CLI table ---------------------------------------------------------------------------


def test_cli_table_has_a_reason_column_and_never_reads_markup() -> None:
    from rich.console import Console

    from onnverify._cli.certificate_common import _summary_table

    cset = CertificateSet((_cert(reason="[bold red]not markup[/] " + "why " * 10), _cert(claim="T2.other")))
    console = Console(width=200, record=True, color_system=None)
    console.print(_summary_table(cset, 200))
    text = console.export_text()
    header = next(line for line in text.splitlines() if "claim" in line)
    assert "reason" in header
    assert "[bold red]not markup[/] why" in text
    assert max(len(line) for line in text.splitlines()) <= 200


# -- solvers ---------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def qp() -> solvers.QP:
    return solvers.QP(P=np.eye(2), q=np.array([1.0, -1.0]), A=np.ones((1, 2)), b=np.array([1.0]))


def test_solution_repr_and_html(qp: solvers.QP) -> None:
    sol = solvers.solve(qp, backend="direct")
    assert "\n" not in repr(sol) and len(repr(sol)) < 400
    hostile = dataclasses.replace(sol, backend="<script>x</script>", native_status="<b>", info={"reason": HOSTILE})
    parsed = _parse(hostile._repr_html_())
    assert set(parsed.tags) <= {"table", "tr", "th", "td"}
    assert "<script>x</script>" in parsed.cells and "OPTIMAL" in parsed.cells
    assert "-0.75" in parsed.cells  # 1/2 x'x + q'x at x = (0, 1): 1/2 - 1
    md = hostile._repr_markdown_()
    assert len([line for line in md.splitlines() if line.startswith("|")]) == len(parsed.cells) // 2 + 2


def test_comparison_repr_and_html(qp: solvers.QP) -> None:
    cmp = solvers.compare({"p<1>": qp, "p2": qp}, backends=["direct"])
    r = repr(cmp)
    assert "\n" not in r and r.startswith("Comparison(2 runs: 2 problems x 1 backend x 1 tier, 2 succeeded")
    failed = dataclasses.replace(cmp.runs[0], success=False, message="<script>boom</script>", backend="<i>b</i>")
    cmp2 = solvers.Comparison((failed, cmp.runs[1]))
    parsed = _parse(cmp2._repr_html_())
    assert set(parsed.tags) <= {"table", "caption", "thead", "tbody", "tr", "th", "td", "details", "summary", "ul", "li"}
    assert "<i>b</i>" in parsed.cells
    assert any("<script>boom</script>" in c for c in parsed.cells)
    assert "|" in cmp2._repr_markdown_()


# -- loop analyses ---------------------------------------------------------------------------


def test_loop_analysis_repr_known_answer() -> None:
    # L = 2/(s(s+1)): |L(jw)| = 1 at w^2 = (sqrt(17) - 1)/2, PM = 90 - atan(w) deg,
    # delay margin = PM(rad)/w at zero delay
    a = analyze_loop(LoopDesign(plant=([1.0], [1.0, 1.0, 0.0]), controller=2.0, delay_s=0.0, name="<script>"))
    w = math.sqrt((math.sqrt(17.0) - 1.0) / 2.0)
    pm = 90.0 - math.degrees(math.atan(w))
    r = repr(a)
    assert "\n" not in r and len(r) < 200, r
    assert f"PM {pm:.4g} deg at {w:.4g} rad/s" in r
    assert f"delay margin {math.radians(pm) / w:.4g} s" in r
    assert r.startswith("LoopAnalysis('<script>', delay 0 s: stable;") and "GM inf" in r


def test_loop_analysis_html_has_margins_and_a_bode_thumbnail() -> None:
    pytest.importorskip("matplotlib")
    a = analyze_loop(LoopDesign(plant=([1.0], [1.0, 1.0, 0.0]), controller=2.0, delay_s=0.1, name="<script>x</script>"))
    html = a._repr_html_()
    assert "<svg" in html and "<script" not in html and "&lt;script&gt;x&lt;/script&gt;" in html
    assert len(html) < 80_000  # an inline thumbnail, not a full-size figure
    parsed = _parse(html.split("<svg")[0])
    assert "<script>x</script>" in parsed.cells
    assert f"{a.delay_margin_s:.4g} s" in parsed.cells
    md = a._repr_markdown_()
    assert "delay margin (exact)" in md and "<script>" not in md
