"""Reports of a :class:`~certificates.certification.CertificateSet`: JSON, Markdown and one HTML page.

- :func:`render_json`: ``{"schema": "onnverify.report/1", "certificates": [...], ...}``, each
  certificate as :meth:`certificates.Certificate.to_dict` (keys ``claim``, ``verdict``,
  ``rigor``, ``reading``, ``bound``, ``measured``, ``slack``, ``units``, ``assumptions``,
  ``input``, ``solutions``, ``elapsed_s``, ...); non-finite numbers become ``"inf"``,
  ``"-inf"``, ``"nan"`` so that the file is strict JSON. An input larger than 16 kB is written
  once, in the top-level ``inputs`` table under its SHA-256 digest, and the certificates that use
  it carry ``{"kind", "digest", "bytes"}`` (:mod:`certificates._internal.inputs`);
  :func:`read_report` reads either form back with the data inline. :func:`write_json` streams
  the file, one certificate at a time.
- :func:`render_markdown`: a summary table, then one section per claim (an input is named by
  kind, size and digest, never copied).
- :func:`render_html`: a self-contained page (jinja2 with autoescaping, plots inline as
  base64 PNG, a Content-Security-Policy that forbids every network request, no script).

All text that comes from a claim or a user (ids, labels, readings, witnesses) is escaped.
"""

from __future__ import annotations

import io
import json
import math
import re
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TextIO

from certificates._internal.explanation import explanation_blocks
from certificates._internal import inputs as _inputs
from certificates._internal.inputs import StoredInput, jsonable, resolve_inputs, store_input
from certificates.certification import REPORT_SCHEMA, CertificateSet
from certificates.core import Certificate
from certificates.errors import CertificateError, ReportError
from onnverify._internal.markdown import md_escape as _md_escape

__all__ = ["FINDING_COLUMNS", "as_certificate_set", "finding_row", "read_report", "render_html", "render_json", "render_markdown",
           "resolve_inputs", "write_json", "write_report", "write_report_set"]

#: Background colours of the verdict badges (HTML) - colour-blind-distinguishable by lightness too.
VERDICT_COLOURS: Mapping[str, str] = {
    "HOLDS": "#1a7f37",
    "REFUTED": "#cf222e",
    "ASSUMPTIONS_UNMET": "#9a6700",
    "INCONCLUSIVE": "#57606a",
}
#: Badges of the statement-level findings (no green: NOT REFUTED is not HOLDS).
FINDING_COLOURS: Mapping[str, str] = {"REFUTED": "#cf222e", "NOT REFUTED": "#57606a", "PROVED": "#0969da"}

_MAX_INLINE_JSON_CHARS = 6000
_MAX_MARKDOWN_JSON_CHARS = 1500


def as_certificate_set(value: CertificateSet | Certificate | Iterable[Certificate], *, kind: str = "certify") -> CertificateSet:
    """``value`` as a :class:`CertificateSet` (a single certificate or a list is wrapped)."""
    if isinstance(value, CertificateSet):
        return value
    if isinstance(value, Certificate):
        return CertificateSet(certificates=(value,), kind=kind)
    try:
        items = tuple(value)
    except TypeError:
        raise ReportError(
            f"report: expected a CertificateSet, a Certificate or a list of them, got {type(value).__name__}",
            field="certificates",
        ) from None
    bad = [type(c).__name__ for c in items if not isinstance(c, Certificate)]
    if bad:
        raise ReportError(f"report: expected Certificates, got {sorted(set(bad))}", field="certificates")
    return CertificateSet(certificates=items, kind=kind)


_jsonable = jsonable  # a strict-JSON copy (numpy to Python, non-finite floats to strings)


def report_dict(value: CertificateSet | Certificate | Iterable[Certificate]) -> dict[str, Any]:
    """The JSON-compatible dict that :func:`render_json` writes (every stored input decoded:
    :func:`write_json` streams the same document without that)."""
    return _jsonable(as_certificate_set(value).to_dict())


def _nested(value: Any, indent: str) -> str:
    """``value`` as ``json.dumps(..., indent=2)`` writes it at the nesting depth of ``indent``
    (JSON text has no raw newline inside a string, so indenting each line is exact)."""
    return json.dumps(_jsonable(value), indent=2, allow_nan=False).replace("\n", "\n" + indent)


def write_json(value: CertificateSet | Certificate | Iterable[Certificate], fh: TextIO) -> None:
    """Write ``report.json`` to the text file ``fh`` piece by piece: the same text as
    ``json.dumps(report_dict(value), indent=2) + "\n"``, but one certificate at a time, and each
    large input copied once from its stored text into the ``inputs`` table (compact JSON, never
    decoded), so that the document is never held whole in memory.

    ``value`` is a :class:`CertificateSet`, one :class:`Certificate`, or an iterable of them.
    """
    cset = as_certificate_set(value)
    table: dict[str, Any] = {}
    fh.write("{")
    for index, (key, item) in enumerate(cset.json_items(table)):
        fh.write(("," if index else "") + "\n  " + json.dumps(key) + ": ")
        if key == "certificates":
            count = 0
            for count, cert in enumerate(item, start=1):
                fh.write(("[" if count == 1 else ",") + "\n    " + _nested(cert, "    "))
            fh.write("\n  ]" if count else "[]")
        elif key == "inputs":
            for count, (digest, stored) in enumerate(item.items(), start=1):
                fh.write(("{" if count == 1 else ",") + "\n    " + json.dumps(digest) + ": ")
                stored.write_text(fh)
            fh.write("\n  }" if item else "{}")
        else:
            fh.write(_nested(item, "  "))
    fh.write("\n}\n")


def render_json(value: CertificateSet | Certificate | Iterable[Certificate]) -> str:
    """``report.json``: the certificates with schema ``onnverify.report/1`` (strict JSON).

    ``value`` is a :class:`CertificateSet`, one :class:`Certificate`, or an iterable of them.
    A large report is better streamed to its file with :func:`write_json`.
    """
    out = io.StringIO()
    write_json(value, out)
    return out.getvalue()


def read_report(path: str | Path, *, verify: bool = True) -> dict[str, Any]:
    """Load a ``report.json`` (or one certificate's JSON) with every certificate's ``input`` and
    ``counterexample`` carrying its ``data`` inline, ready for :func:`certificates.replay`:
    inputs stored once in the ``inputs`` table are looked up by digest (and, with ``verify``,
    checked against it); a report written before the table existed reads as it is.

    Raises:
        certificates.errors.ReportError: the file cannot be read, is not JSON, or names an
            input its table does not hold (or that does not match its digest).
    """
    try:
        document = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as err:
        raise ReportError(f"path={str(path)!r}: cannot read it ({err.strerror or err})", field="path") from err
    except json.JSONDecodeError as err:
        raise ReportError(f"path={str(path)!r}: not JSON ({err.msg} at line {err.lineno})", field="path") from err
    if not isinstance(document, dict):
        raise ReportError(f"path={str(path)!r}: expected a JSON object, got {type(document).__name__}", field="path")
    return resolve_inputs(document, verify=verify)


# --------------------------------------------------------------------------- text helpers


def fmt_number(value: Any) -> str:
    """A number for humans: 6 significant digits, ``-`` for missing."""
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return str(value)
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(number):
        return "nan"
    if math.isinf(number):
        return "inf" if number > 0 else "-inf"
    return f"{number:.6g}"


md_escape = _md_escape  # user text as literal single-line Markdown (onnverify._internal.markdown)


def _unit_suffix(unit: str) -> str:
    """`` [unit]`` after a number, nothing for a dimensionless one (unit ``"1"`` or empty)."""
    return "" if unit in ("1", "") else f" [{unit}]"


def _holds_text(value: bool | None) -> str:
    return {True: "yes", False: "NO", None: "undecided"}[value]


def _residuals_text(residuals: Mapping[str, Any]) -> str:
    return ", ".join(f"{k}={fmt_number(v)}" for k, v in residuals.items()) or "-"


def _compact_json(value: Any, *, one_line: bool = False, limit: int = _MAX_INLINE_JSON_CHARS) -> str:
    """JSON text of ``value`` for a report, cut at ``limit`` characters (report.json has it all)."""
    if one_line:
        text = json.dumps(_jsonable(value), separators=(", ", ": "), allow_nan=False)
    else:
        text = json.dumps(_jsonable(value), indent=1, allow_nan=False)
    if len(text) > limit:
        text = text[:limit] + f"\n... ({len(text) - limit} more characters in report.json)"
    return text


def _title(cset: CertificateSet) -> str:
    return {"certify": "onnverify certify report", "audit": "onnverify audit of the paper's claims",
            "search": "onnverify counterexample search"}.get(cset.kind, f"onnverify {cset.kind} report")


def _provenance_lines(cset: CertificateSet) -> list[tuple[str, str]]:
    p = cset.provenance
    lines = []
    for key, label in (("scene_file", "scene"), ("design_file", "design")):
        if p.get(key):
            digest = p.get(key.replace("_file", "_sha256"))
            lines.append((label, f"{p[key]}" + (f" (sha256 {str(digest)[:12]}...)" if digest else "")))
    for key, label in (("scene_name", "scene name"), ("design_name", "design name"), ("inputs", "inputs"),
                       ("backend", "backend"), ("tolerance", "tolerance"), ("created_utc", "generated (UTC)")):
        if p.get(key) is not None:
            lines.append((label, str(p[key])))
    shown = {"scene_file", "design_file", "scene_sha256", "design_sha256", "scene_name", "design_name", "inputs",
             "backend", "tolerance", "created_utc"}
    lines += [(str(key).replace("_", " "), str(value)) for key, value in p.items() if key not in shown and value is not None]
    lines.append(("elapsed", f"{cset.elapsed_s:.2f} s"))
    return lines


# --------------------------------------------------------------------------- Markdown


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(row) + " |" for row in rows]
    return out


def _fenced(text: str, info: str = "json") -> list[str]:
    """A fenced code block whose fence is longer than any run of backticks in ``text`` (so
    user text cannot close it); inside it Markdown renders the text literally."""
    longest = max((len(run) for run in re.findall(r"`+", text)), default=0)
    fence = "`" * max(3, longest + 1)
    return [fence + info, text, fence]


def _scope_text(cert: Certificate) -> str:
    if cert.reading_of:
        relaxed = f", relaxing {', '.join(cert.relaxes)}" if cert.relaxes else ""
        return f"a named reading of {cert.reading_of}{relaxed}"
    return "the paper's statement checked on this input"


def _assumption_origin(a: Any) -> str:
    where = a.source or "-"
    return where if getattr(a, "literal", True) else f"{where} (not literal: a reading's)"


#: Columns of the statement-level findings table (report.md, report.html and the README).
FINDING_COLUMNS = ["claim", "finding", "scope", "witness", "literal assumptions met", "constants", "search"]


def _constants_text(constants: Iterable[Any]) -> str:
    parts = []
    for c in constants:
        if c.source == "quantified":
            parts.append(f"{c.name}: {c.verdict_as_function or 'quantified'}")
        else:
            parts.append(f"{c.name} from the {c.source}")
    return "; ".join(parts) or "-"


def finding_row(f: Any) -> list[str]:
    """One row of :data:`FINDING_COLUMNS` for a :class:`certificates.findings.Finding`; the
    cells hold no run-dependent numbers (times, evaluation counts), so the README's table is
    reproducible from the audit."""
    scope = "paper" if f.reading_of is None else f"reading of {f.reading_of}"
    if f.relaxes:
        scope += f" (relaxes {', '.join(f.relaxes)})"
    witness = {"canonical": "canonical input", "search": "search"}.get(f.witness_from or "", "-")
    kept = [a for a in f.assumptions if a.name not in f.relaxes]
    met = {True: "yes", False: "no", None: "not all checked"}[f.literal_assumptions_met] if kept else "- (none kept)"
    if f.search is None:
        search = "-"
    elif f.search.error:
        search = "failed"
    else:
        search = f"seed {f.search.seed}, {f.search.max_examples} examples"
    return [f.claim, f.verdict.value, scope, witness, met, _constants_text(f.constants), search]


def cost_text(cost: Mapping[str, Any]) -> str:
    """A certificate's ``cost`` in words: wall time, peak memory, the estimate and the limit
    that stopped it (``"2.1 s, peak 130 MB (private 16 MB); estimated 64 MB, seconds"``)."""
    def mb(key: str) -> str:
        value = cost.get(key)
        return "-" if value is None else f"{float(value):.4g} MB"

    est = cost.get("estimate") or {}
    cpu = cost.get("cpu_s")
    text = (f"{float(cost.get('wall_s') or 0.0):.3g} s" + ("" if cpu is None else f" ({float(cpu):.3g} s CPU)")
            + f", peak {mb('peak_rss_mb')} (private {mb('peak_private_mb')})")
    if est:
        text += f"; estimated {float(est.get('memory_mb') or 0.0):.4g} MB, {est.get('time_class', '-')}"
    stopped = {"time": "stopped at the time limit", "memory": "stopped at the memory limit",
               "died": "its process died", "estimate": "not run (estimate over budget)"}
    if cost.get("stopped"):
        text += "; " + stopped.get(str(cost["stopped"]), str(cost["stopped"]))
    return text


def input_text(value: Any) -> str:
    """A certificate's input in words, never its data: kind, size of its canonical JSON and
    SHA-256 digest, and where ``report.json`` holds it (``"consensus, 2.4 MB of JSON, sha256:
    ab12cd34ef56..., in report.json's inputs table"``)."""
    if value is None:
        return "-"
    stored = store_input(value)
    if not isinstance(stored, StoredInput):
        return f"{value.get('kind', '?')}: none (the input could not be built)" if isinstance(value, Mapping) else "-"
    size = stored.size_bytes
    amount = f"{size / 1e6:.3g} MB" if size >= 1e6 else (f"{size / 1e3:.3g} kB" if size >= 1e3 else f"{size} bytes")
    where = "inline in report.json" if size <= _inputs.INLINE_INPUT_BYTES else "in report.json's inputs table"
    return f"{stored.kind}, {amount} of JSON, {stored.digest[:19]}..., {where}"


def _counterexample_text(cert: Certificate, *, one_line: bool, limit: int) -> str:
    """The counterexample for a report page: its JSON when small, else where report.json holds it."""
    counter = cert.counterexample
    if isinstance(counter, StoredInput) and counter.size_bytes > _inputs.INLINE_INPUT_BYTES:
        return f"{{\"kind\": {json.dumps(counter.kind)}, \"digest\": \"{counter.digest}\"}}: {input_text(counter)}"
    return _compact_json(counter, one_line=one_line, limit=limit)


def _md_certificate(cert: Certificate) -> list[str]:
    e = md_escape
    out = [f"## {e(cert.claim)}: {cert.verdict.value} ({cert.rigor.value})", ""]
    out.append(f"- **Scope:** this input only ({e(_scope_text(cert))})")
    out.append(f"- **Source:** {e(cert.source)}")
    out.append(f"- **Statement (as the paper states it):** {e(cert.statement)}")
    out.append(f"- **Reading checked:** {e(cert.reading)}")
    out.append(f"- **Why this verdict:** {e(cert.reason)}")
    out.append(
        f"- **Numbers:** measured {e(fmt_number(cert.measured))}, bound {e(fmt_number(cert.bound))}, "
        f"slack {e(fmt_number(cert.slack))}{e(_unit_suffix(cert.units))}; {cert.elapsed_s:.3g} s"
    )
    if cert.cost is not None:
        out.append(f"- **Cost:** {e(cost_text(cert.cost))}")
    out.append(f"- **Input:** {e(input_text(cert.input))}")
    out.append("")
    if cert.quantities:
        out += _md_table(
            ["quantity", "value", "unit", "description"],
            [[e(q.name, cell=True), e(fmt_number(q.value), cell=True), e(q.unit, cell=True), e(q.description, cell=True)]
             for q in cert.quantities],
        )
        out.append("")
    if cert.assumptions:
        out += _md_table(
            ["assumption", "paper", "holds", "witness", "margin"],
            [[e(f"{a.name}: {a.statement}", cell=True), e(_assumption_origin(a), cell=True), _holds_text(a.holds),
              e(a.witness, cell=True), e(fmt_number(a.margin) + ("" if a.margin is None else _unit_suffix(a.unit)), cell=True)]
             for a in cert.assumptions],
        )
        out.append("")
    if cert.constants:
        out += _md_table(
            ["constant", "source", "value", "admissible", "verdict as a function of it"],
            [[e(c.name, cell=True), c.source, e(fmt_number(c.value) + _unit_suffix(c.unit), cell=True),
              e(c.admissible, cell=True), e(c.verdict_as_function, cell=True)] for c in cert.constants],
        )
        out.append("")
    if cert.solutions:
        out += _md_table(
            ["solve", "backend", "status", "accurate", "residuals"],
            [[e(s.label, cell=True), e(s.backend, cell=True), e(f"{s.status} ({s.native_status})", cell=True),
              "yes" if s.accurate else "NO", e(_residuals_text(s.residuals), cell=True)] for s in cert.solutions],
        )
        out.append("")
    search = cert.artifacts.get("search") if isinstance(cert.artifacts, Mapping) else None
    if isinstance(search, Mapping):
        out.append(
            f"Search: seed {e(search.get('seed'))}, {e(search.get('evaluations'))} inputs certified "
            f"({e(search.get('examples_tried'))} before the first counterexample), "
            f"best slack {e(fmt_number(search.get('best_slack')))}."
        )
        out.append("")
    if cert.counterexample is not None:
        text = _counterexample_text(cert, one_line=True, limit=_MAX_MARKDOWN_JSON_CHARS)
        out += ["Counterexample (replay with `certificates.replay`):", "", *_fenced(text), ""]
    plots = cert.artifacts.get("plots") if isinstance(cert.artifacts, Mapping) else None
    if plots:
        titles = ", ".join(e(p.get("title") or p.get("type")) for p in plots if isinstance(p, Mapping))
        out += [f"Plots (in report.html): {titles}", ""]
    return out


def render_markdown(value: CertificateSet | Certificate | Iterable[Certificate]) -> str:
    """``report.md``: provenance, the count by verdict, a summary table, a section per claim.

    ``value`` is a :class:`CertificateSet`, one :class:`Certificate`, or an iterable of them.
    """
    cset = as_certificate_set(value)
    e = md_escape
    out = [f"# {_title(cset)}", ""]
    out += [f"- {label}: {e(text)}" for label, text in _provenance_lines(cset)]
    out.append("")
    if cset.findings:
        out += ["## Findings on the paper's statements", "",
                "What the audit concludes about each *statement* (REFUTED: a replayable witness meeting every "
                "literal assumption; PROVED: a decision procedure for the whole class; NOT REFUTED: neither, "
                "after the search stated; never HOLDS).", ""]
        out.append(", ".join(f"**{count}** {verdict}" for verdict, count in cset.findings_summary.items()))
        out.append("")
        out += _md_table(FINDING_COLUMNS, [[e(cell, cell=True) for cell in finding_row(f)] for f in cset.findings])
        out += ["", "## Certificates (each judges one input)", ""]
    out.append(", ".join(f"**{count}** {verdict}" for verdict, count in cset.summary.items()) + " (verdicts on each certificate's input)")
    out.append("")
    out += _md_table(
        ["claim", "verdict on this input", "rigor", "measured", "bound", "slack", "units"],
        [[e(c.claim, cell=True), f"**{c.verdict.value}**", c.rigor.value, e(fmt_number(c.measured), cell=True),
          e(fmt_number(c.bound), cell=True), e(fmt_number(c.slack), cell=True), e(c.units, cell=True)]
         for c in cset.certificates],
    )
    out.append("")
    if cset.not_applicable:
        out += [f"Not applicable to this input: {', '.join(e(i) for i in cset.not_applicable)}.", ""]
    for cert in cset.certificates:
        out += _md_certificate(cert)
    blocks = explanation_blocks(_jsonable(cset.explanation) if cset.explanation is not None else None)
    if blocks:
        out += ["## Explanation trace", ""]
        for block in blocks:
            out += [f"### {e(block['title'])}", ""]
            if block["columns"]:
                out += _md_table([e(c, cell=True) for c in block["columns"]],
                                 [[e(v, cell=True) for v in row] for row in block["rows"]])
            else:
                out.append(e(block["text"]))
            out.append("")
    return "\n".join(out).rstrip() + "\n"


# --------------------------------------------------------------------------- HTML


def _plot_list(cert: Certificate) -> list[Any]:
    plots = cert.artifacts.get("plots") if isinstance(cert.artifacts, Mapping) else None
    return list(plots) if isinstance(plots, (list, tuple)) else []


def draw_plot(plot: Any) -> dict[str, Any]:
    """One plot as ``{"title", "png_base64", "error"}``: a plot that cannot be drawn keeps the
    report and says why in place of the picture (a top-level function: it runs in a pool)."""
    from certificates.plots import render_base64

    title = str(plot.get("title") or plot.get("type")) if isinstance(plot, Mapping) else "plot"
    try:
        return {"title": title, "png_base64": render_base64(plot), "error": None}
    except CertificateError as err:
        return {"title": title, "png_base64": None, "error": str(err)}
    except Exception as err:  # noqa: BLE001 - a plot that matplotlib cannot draw must not lose the report
        return {"title": title, "png_base64": None, "error": f"{type(err).__name__}: {err}"}


# Below this many plots a process pool costs more than it saves.
_POOL_MIN_PLOTS = 6


def _draw_all(certificates: Iterable[Certificate], max_workers: int | None) -> list[list[dict[str, Any]]]:
    """The drawn plots of each certificate, in order; on a process pool when there are many."""
    per_cert = [_plot_list(c) for c in certificates]
    flat = [p for plots in per_cert for p in plots]
    if len(flat) >= _POOL_MIN_PLOTS and max_workers != 1:
        import matplotlib  # noqa: F401 - imported once here so that forked workers share it

        from onnverify.campaign import map_tasks

        drawn = map_tasks(draw_plot, flat, max_workers=max_workers)
    else:
        drawn = [draw_plot(p) for p in flat]
    out, start = [], 0
    for plots in per_cert:
        out.append(drawn[start:start + len(plots)])
        start += len(plots)
    return out


def _certificate_view(cert: Certificate, index: int, plots: list[dict[str, Any]]) -> dict[str, Any]:
    artifacts = cert.artifacts if isinstance(cert.artifacts, Mapping) else {}
    other = {k: v for k, v in artifacts.items() if k not in ("plots", "search")}
    counterexample = (None if cert.counterexample is None
                      else _counterexample_text(cert, one_line=False, limit=_MAX_INLINE_JSON_CHARS))
    return {
        "anchor": f"claim-{index}",
        "claim": cert.claim,
        "source": cert.source,
        "statement": cert.statement,
        "reading": cert.reading,
        "scope": _scope_text(cert),
        "constants": [{"name": c.name, "source": c.source, "value": fmt_number(c.value) + _unit_suffix(c.unit),
                       "admissible": c.admissible, "verdict_as_function": c.verdict_as_function}
                      for c in cert.constants],
        "verdict": cert.verdict.value,
        "colour": VERDICT_COLOURS[cert.verdict.value],
        "rigor": cert.rigor.value,
        "reason": cert.reason,
        "measured": fmt_number(cert.measured),
        "bound": fmt_number(cert.bound),
        "slack": fmt_number(cert.slack),
        "units": cert.units,
        "unit_suffix": _unit_suffix(cert.units),
        "elapsed_s": f"{cert.elapsed_s:.3g}",
        "cost": None if cert.cost is None else cost_text(cert.cost),
        "quantities": [{"name": q.name, "value": fmt_number(q.value), "unit": q.unit, "description": q.description}
                       for q in cert.quantities],
        "assumptions": [{"name": a.name, "statement": a.statement, "holds": _holds_text(a.holds),
                         "origin": _assumption_origin(a),
                         "ok": a.holds, "witness": a.witness,
                         "margin": fmt_number(a.margin) + ("" if a.margin is None else _unit_suffix(a.unit))}
                        for a in cert.assumptions],
        "solutions": [{"label": s.label, "backend": s.backend, "status": s.status, "native_status": s.native_status,
                       "accurate": s.accurate, "residuals": _residuals_text(s.residuals),
                       "iterations": "-" if s.iterations is None else str(s.iterations)} for s in cert.solutions],
        "tolerances": ", ".join(f"{k}={v}" for k, v in cert.tolerances.items()),
        "input": input_text(cert.input),
        "counterexample": counterexample,
        "counterexample_open": counterexample is not None and len(counterexample) < 1500,
        "search": ({k: fmt_number(v) if isinstance(v, float) or v is None else v for k, v in artifacts["search"].items()}
                   if isinstance(artifacts.get("search"), Mapping) else None),
        "plots": plots,
        "other_artifacts": _compact_json(other) if other else None,
    }


def _environment() -> Any:
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("certificates", "templates"),
        autoescape=True,  # every {{ }} is HTML-escaped; nothing in the template is marked safe
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def render_html(value: CertificateSet | Certificate | Iterable[Certificate], *, max_workers: int | None = None) -> str:
    """``report.html``: one self-contained page (inline CSS and PNG plots, no script, no network).

    ``value`` is a :class:`CertificateSet`, one :class:`Certificate`, or an iterable of them.
    The plots are drawn on a process pool of ``max_workers`` processes when there are many
    (``1``: in this process).
    """
    cset = as_certificate_set(value)
    drawn = _draw_all(cset.certificates, max_workers)
    versions = next((c.versions for c in cset.certificates if c.versions), {})
    template = _environment().get_template("report.html.j2")
    return template.render(
        title=_title(cset),
        schema=REPORT_SCHEMA,
        provenance=_provenance_lines(cset),
        summary=[{"verdict": v, "count": n, "colour": VERDICT_COLOURS[v]} for v, n in cset.summary.items()],
        finding_columns=FINDING_COLUMNS,
        findings=[{"cells": finding_row(f), "verdict": f.verdict.value, "colour": FINDING_COLOURS[f.verdict.value],
                   "reason": f.reason} for f in cset.findings],
        findings_summary=[{"verdict": v, "count": n, "colour": FINDING_COLOURS[v]} for v, n in cset.findings_summary.items()],
        certificates=[_certificate_view(c, i, drawn[i]) for i, c in enumerate(cset.certificates)],
        not_applicable=list(cset.not_applicable),
        explanation=explanation_blocks(_jsonable(cset.explanation) if cset.explanation is not None else None),
        versions=sorted(versions.items()),
    )


def write_report(
    value: CertificateSet | Certificate | Iterable[Certificate],
    directory: str | Path,
    *,
    max_workers: int | None = None,
    force: bool = False,
) -> dict[str, Path]:
    """Write ``report.json``, ``report.md`` and ``report.html`` into ``directory`` as one atomic
    set and return their paths by format (``"json"``, ``"md"``, ``"html"``).

    The three files share a run id (``provenance.run_id``); they appear together or not at all
    (:mod:`certificates._internal.atomic`: staged beside the target, then swapped in under a lock),
    so an interrupted or concurrent write never leaves a mix of two runs. A previous onnverify
    report in ``directory`` is replaced (:func:`write_report_set` also returns its run id); a
    directory holding other files is refused unless ``force``, and a symbolic link (or a link
    inside the directory) always. When writing fails after the computation,
    the JSON is saved to a fallback file and the :class:`ReportError` names it.
    ``value`` as in :func:`render_json`; ``max_workers`` as in :func:`render_html`.
    """
    paths, _ = write_report_set(value, directory, max_workers=max_workers, force=force)
    return paths


def write_report_set(
    value: CertificateSet | Certificate | Iterable[Certificate],
    directory: str | Path,
    *,
    max_workers: int | None = None,
    force: bool = False,
) -> tuple[dict[str, Path], str | None]:
    """:func:`write_report`, also returning the run id of the report it replaced (``None`` if none)."""
    import dataclasses
    import uuid

    from certificates._internal.atomic import Streamed, write_atomic_set

    cset = as_certificate_set(value)
    run_id = uuid.uuid4().hex[:12]
    cset = dataclasses.replace(cset, provenance={**dict(cset.provenance), "run_id": run_id})
    # report.json is streamed into its file (at 10^5 edges the whole text would be gigabytes)
    texts = {"json": Streamed(lambda fh: write_json(cset, fh)), "md": lambda: render_markdown(cset),
             "html": lambda: render_html(cset, max_workers=max_workers)}
    return write_atomic_set(directory, texts, run_id=run_id, force=force)
