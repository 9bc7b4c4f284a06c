"""Reports: JSON schema and keys, Markdown and HTML rendering with hostile text escaped, plots."""

from __future__ import annotations

import base64
import html.parser
import json
import math
import re

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from certificates import Assumption, Certificate, Quantity, Rigor, SolveRecord, Verdict
from certificates.certification import REPORT_SCHEMA, CertificateSet
from certificates.errors import CertificateError, ReportError
from certificates.plots import PLOT_TYPES, render_png
from certificates.report import md_escape, render_html, render_json, render_markdown, write_report

HOSTILE = '<script>alert("id")</script>|*x*_[a](http://evil)`'

PLOTS = [
    {"type": "convergence", "errors": [0.5**k for k in range(20)], "claimed_rate": 0.7, "measured_rate": 0.5,
     "title": "convergence <b>" + HOSTILE},
    {"type": "nyquist", "omega_rad_s": [0.1 * k for k in range(1, 60)],
     "re": [math.cos(0.1 * k) / (1 + 0.1 * k) for k in range(1, 60)],
     "im": [-math.sin(0.1 * k) / (1 + 0.1 * k) for k in range(1, 60)], "delay_s": 0.1, "delay_margin_s": 0.4},
    {"type": "bode", "omega_rad_s": [10 ** (k / 10) for k in range(-20, 20)], "mag_db": [-k for k in range(-20, 20)],
     "phase_deg": [-90 - k for k in range(-20, 20)], "crossovers_rad_s": [1.0], "delay_s": 0.05},
    {"type": "diagrams", "panels": [{"title": "before $x$", "dims": {"0": [[0, 1], [0, "inf"]], "1": [[0.5, 2.0]]}},
                                    {"title": "after", "dims": {"0": [[0, 1.5]], "1": []}}]},
    {"type": "heatmap", "x": [0.0, 0.1, 0.2], "y": [1.0, 2.0], "values": [[30, 20, 10], [25, 15, None]],
     "xlabel": "delay [s]", "ylabel": "K", "contour_level": 18.0, "title": "phase-margin map"},
    {"type": "series", "x": [1, 2, 3, 4], "ys": {"$a_b": [1, 0.5, 0.25, 0.1], "_hidden?": [1, 1, 1, 1]},
     "xlabel": "k", "ylabel": "d_PH", "logy": True, "logx": True},
    {"type": "stability_chart", "lo_s": [0.0, 0.4, 0.9, 1.7], "hi_s": [0.4, 0.9, 1.7, "inf"], "rhp_roots": [0, 2, 0, 2],
     "switch_delays_s": [0.4, 0.9, 1.7], "switch_directions": [2, -2, 2], "claimed_range_s": [0.0, 1.2],
     "title": "chart " + HOSTILE},
]


def make_certificate(claim="T.x", verdict=Verdict.HOLDS, **changes):
    base = dict(
        claim=claim,
        source="thm:toy",
        statement="x <= 10 " + HOSTILE,
        reading="measured x; " + HOSTILE,
        verdict=verdict,
        rigor=Rigor.EXACT if verdict is Verdict.REFUTED else Rigor.NUMERICAL,
        bound=10.0,
        measured=12.0 if verdict is Verdict.REFUTED else 3.0,
        units="m",
        slack=-2.0 if verdict is Verdict.REFUTED else 7.0,
        reason="because " + HOSTILE,
        assumptions=(Assumption("a<1>", "mu > 0 " + HOSTILE, False if verdict is Verdict.ASSUMPTIONS_UNMET else True,
                                "mu = 0.5 <img src=x>", margin=0.5),),
        quantities=(Quantity("x" + HOSTILE, 3.0, "m", "desc " + HOSTILE), Quantity("inf", float("inf"))),
        solutions=(SolveRecord("qp" + HOSTILE, "osqp", "INACCURATE", "solved inaccurate", False,
                               {"primal": 1e-3, "dual": float("nan")}, iterations=40),),
        input={"kind": "number", "data": {"x": 12.0, "label": HOSTILE}},
        tolerances={"tolerance": "default", "value": 1e-6, "backend": "direct"},
        versions={"python": "3.11", "numpy": "2.4"},
        elapsed_s=0.01,
        counterexample={"kind": "number", "data": {"x": 12.0, "label": HOSTILE}} if verdict is Verdict.REFUTED else None,
        artifacts={"plots": PLOTS, "trace": np.arange(3), "bad": float("nan")},
    )
    base.update(changes)
    return Certificate(**base)


@pytest.fixture
def cset():
    # Plots on the first certificate only: drawing them is the slow part.
    certs = tuple(make_certificate(f"T.{v.value.lower()}" + (HOSTILE if v is Verdict.REFUTED else ""), v,
                                   **({} if i == 0 else {"artifacts": {"trace": [1.0]}}))
                  for i, v in enumerate(Verdict))
    return CertificateSet(
        certificates=certs,
        kind="certify",
        provenance={"scene_file": "scene<1>.json", "scene_sha256": "ab" * 32, "design_file": None,
                    "scene_name": HOSTILE, "backend": "direct", "tolerance": "default"},
        not_applicable=("T.none" + HOSTILE,),
        elapsed_s=1.5,
        explanation={"rules": [{"rule": "on(a,b) <- above(a,b)", "fired": True, "score": 0.5}],
                     "note": "fused " + HOSTILE},
    )


def test_json_schema_and_keys(cset):
    data = json.loads(render_json(cset))
    assert data["schema"] == REPORT_SCHEMA == "onnverify.report/1"
    assert data["summary"] == {"HOLDS": 1, "REFUTED": 1, "ASSUMPTIONS_UNMET": 1, "INCONCLUSIVE": 1}
    required = {"claim", "verdict", "rigor", "reading", "bound", "measured", "slack", "units",
                "assumptions", "input", "solutions", "elapsed_s"}
    for entry in data["certificates"]:
        assert required <= set(entry)
        assert entry["verdict"] in {v.value for v in Verdict}
        assert entry["rigor"] in {r.value for r in Rigor}
    entry = next(c for c in data["certificates"] if c["claim"] == "T.holds")
    assert entry["artifacts"]["trace"] == [0, 1, 2]  # numpy array to a list
    assert entry["artifacts"]["bad"] == "nan"  # strict JSON: no NaN literal
    assert entry["quantities"][1]["value"] == "inf"
    assert entry["solutions"][0]["residuals"]["dual"] == "nan"
    assert data["explanation"]["rules"][0]["fired"] is True


def test_json_of_a_single_certificate_and_a_list():
    cert = make_certificate()
    one = json.loads(render_json(cert))
    many = json.loads(render_json([cert, cert]))
    assert len(one["certificates"]) == 1 and len(many["certificates"]) == 2
    with pytest.raises(ReportError, match="expected Certificates"):
        render_json([cert, "nope"])
    with pytest.raises(ReportError, match="got int"):
        render_json(3)


def test_md_escape_in_a_table_cell():
    assert md_escape("a|b\nc", cell=True) == "a\\|b c"
    # outside a cell too: a newline could start a block (a forged table row), so none survives
    assert md_escape("a|b") == "a\\|b"
    assert "\n" not in md_escape("x\n\n| T9.fake | HOLDS |\r\u2028y")


def test_a_user_name_cannot_forge_a_verdict_row_in_report_md():
    from certificates import CertificateSet

    forged = "scene\n\n| claim | verdict on this input |\n|---|---|\n| T9.fake | HOLDS |"
    md = render_markdown(CertificateSet(certificates=(make_certificate(),), provenance={"scene_name": forged}))
    assert not any(line.startswith("| T9.fake") for line in md.splitlines())
    assert "T9.fake" in md  # shown, as literal text


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("<script>", "&lt;script&gt;"),
        ("x_k * y", "x\\_k \\* y"),
        ("[a](b)", "\\[a\\](b)"),
        ("`code`", "\\`code\\`"),
        ("a & b", "a &amp; b"),
        ("# h", "\\# h"),
    ],
)
def test_md_escape(text, expected):
    assert md_escape(text) == expected


def test_markdown_escapes_and_sections(cset):
    md = render_markdown(cset)
    # Outside fenced code blocks (which Markdown shows literally) no raw HTML survives.
    prose = re.sub(r"(?ms)^(`{3,})json$.*?^\1$", "", md)
    assert "```json" in md and "<script>" in md  # the counterexample is kept verbatim in its block
    assert "<script>" not in prose and "<img" not in prose and "<b>" not in prose
    assert "&lt;script&gt;" in md
    # One summary row per certificate, one section per certificate.
    assert md.count("\n## ") == len(cset) + 1  # + the explanation section
    assert "| claim | verdict on this input | rigor |" in md
    for cert in cset:
        assert f"**{cert.verdict.value}**" in md
    assert "Counterexample" in md and "```json" in md
    # Table cells never contain an unescaped pipe from user text.
    for line in md.splitlines():
        if line.startswith("| T."):
            assert line.count("|") - line.count("\\|") == 8


class _Collector(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.tags, self.images, self.text = [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "img":
            self.images.append(dict(attrs))

    def handle_data(self, data):
        self.text.append(data)


def test_html_is_self_contained_and_escaped(cset):
    page = render_html(cset)
    parser = _Collector()
    parser.feed(page)
    assert "script" not in parser.tags  # hostile text never became a tag
    assert set(parser.tags) <= {"html", "head", "meta", "title", "style", "body", "h1", "h2", "h3", "ul", "li", "p",
                                "span", "table", "thead", "tbody", "tr", "th", "td", "a", "section", "dl", "dt", "dd",
                                "pre", "figure", "img", "figcaption", "details", "summary"}
    assert "Content-Security-Policy" in page and "default-src 'none'" in page
    assert "http://" not in page.replace("http://evil", "")  # no resource but the escaped hostile text
    text = "".join(parser.text)
    assert '<script>alert("id")</script>' in text  # shown as text, literally
    # Every plot of every certificate is an inline PNG; the summary has one row per certificate.
    assert len(parser.images) == len(PLOTS)
    for image in parser.images:
        assert image["src"].startswith("data:image/png;base64,")
        assert base64.b64decode(image["src"].split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for verdict in Verdict:
        assert verdict.value in text
    assert "Explanation trace" in text and "on(a,b) &lt;- above(a,b)" in page


def test_html_reports_a_bad_plot_in_place(cset):
    broken = make_certificate(artifacts={"plots": [{"type": "bogus"}, {"type": "series", "x": [1, 2], "ys": {"a": [1]}}]})
    page = render_html(broken)
    assert "plot could not be drawn" in page
    assert "plot[&#39;type&#39;]=&#39;bogus&#39;" in page
    assert "different lengths" in page


def test_write_report(cset, tmp_path):
    paths = write_report(cset, tmp_path / "out" / "report")
    assert {p.name for p in paths.values()} == {"report.json", "report.md", "report.html"}
    assert json.loads(paths["json"].read_text())["schema"] == REPORT_SCHEMA
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ReportError, match="directory="):
        write_report(cset, blocker)


@pytest.mark.parametrize("plot", PLOTS, ids=[p["type"] for p in PLOTS])
def test_every_plot_type_renders(plot):
    png = render_png(plot)
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 2000


def test_plot_types_are_the_guides():
    assert set(PLOT_TYPES) == {p["type"] for p in PLOTS}


@pytest.mark.parametrize(
    ("plot", "match"),
    [
        ({"type": "nope"}, "plot\\['type'\\]='nope'"),
        ([1, 2], "expected a dict"),
        ({"type": "convergence"}, "plot\\['errors'\\]: missing"),
        ({"type": "convergence", "errors": ["a"]}, "expected a list of numbers"),
        ({"type": "nyquist", "re": [1, 2], "im": [1]}, "different lengths"),
        ({"type": "bode", "omega_rad_s": [0, 1], "mag_db": [1, 2], "phase_deg": [1, 2]}, "positive frequencies"),
        ({"type": "heatmap", "x": [1, 2], "y": [1], "values": [[1, 2, 3]]}, "expected shape"),
        ({"type": "diagrams", "panels": []}, "non-empty list"),
        ({"type": "diagrams", "panels": [{"dims": {"0": [[1]]}}]}, "birth, death"),
        ({"type": "series", "x": [1], "ys": {}}, "non-empty"),
        ({"type": "series", "x": [float("inf")], "ys": {"a": [1]}}, "infinite value"),
    ],
)
def test_bad_plots(plot, match):
    with pytest.raises(ReportError, match=match):
        render_png(plot)


def test_a_real_explanation_trace_is_rendered():
    from onnverify.explain import explain
    from onnverify.fusion import SemanticMap
    from onnverify.observations import scene_from_map
    from onnverify.ontology import PAPER_RULES

    semantic_map = SemanticMap([[0, 0, 0.7], [0.05, 0.0, 0.76], [0.2, 0.1, 0.75]], ("Table", "Book", "Cup"),
                               ids=("table", "book", "cup"))
    trace = explain(scene_from_map(semantic_map, rules=PAPER_RULES), frame=2)
    cset = CertificateSet(certificates=(make_certificate(artifacts={}),)).with_explanation(trace)
    assert cset.explanation == trace.to_dict()
    page, md = render_html(cset), render_markdown(cset)
    for text in (page, md):
        assert "Action set A (CandidateForPickUp): book" in text
        assert "book\\_on\\_table\\_candidate" in text or "book_on_table_candidate" in text
    assert "Why each object is in A" in page
    assert json.loads(render_json(cset))["explanation"]["frame"] == 2
    with pytest.raises(CertificateError, match="trace: expected"):
        cset.with_explanation(3)


def test_search_record_is_rendered():
    record = {"seed": 4, "max_examples": 10, "evaluations": 12, "examples_tried": 3, "best_slack": None,
              "found_counterexample": True, "verdicts": {"HOLDS": 2}}
    cert = make_certificate(verdict=Verdict.REFUTED, artifacts={"search": record})
    page, md = render_html(cert), render_markdown(cert)
    assert "seed 4, 12 inputs certified (3 before the first" in " ".join(page.split())
    assert "best slack -." in " ".join(page.split())
    assert "Search: seed 4, 12 inputs certified (3 before the first counterexample)" in md


_ALLOWED_TAGS = {"html", "head", "meta", "title", "style", "body", "h1", "h2", "h3", "ul", "li", "p", "span", "table",
                 "thead", "tbody", "tr", "th", "td", "a", "section", "dl", "dt", "dd", "pre", "figure", "img",
                 "figcaption", "details", "summary"}


@given(st.text(min_size=1, max_size=40), st.text(max_size=40))
def test_any_label_is_shown_as_text_never_as_markup(label, units):
    cert = make_certificate(claim=label, units=units, artifacts={}, reading=label)
    parser = _Collector()
    parser.feed(render_html(cert))
    assert set(parser.tags) <= _ALLOWED_TAGS
    text = "".join(parser.text)
    assert label.replace("\r", "\n") in text.replace("\r\n", "\n").replace("\r", "\n")
    md = md_escape(label)
    assert "<" not in md and ">" not in md


def test_plots_drawn_on_a_pool_are_the_plots_drawn_here(monkeypatch):
    import certificates.report as report

    monkeypatch.setattr(report, "_POOL_MIN_PLOTS", 2)  # take the pool path with two cheap plots
    cert = make_certificate(artifacts={"plots": [PLOTS[-1], {"type": "bogus"}]})
    assert render_html(cert, max_workers=2) == render_html(cert, max_workers=1)
