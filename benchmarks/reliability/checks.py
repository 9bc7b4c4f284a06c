"""Checkers: each turns a :class:`~benchmarks.reliability.harness.Run` into an outcome, against
the truth its case carries. Factories, so a family of cases shares one checker."""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from benchmarks.reliability.harness import Check, Outcome, Run

OK = (Outcome.OK, "")


def _names_field(text: str, fields: Iterable[str]) -> bool:
    return any(f in text for f in fields)


_LOCATION = re.compile(r"\b(line|column|byte|char|position|offset) \d+")


def named_error(*fields: str, types: Iterable[str] = (), accept_result: Callable[[Any], bool] | None = None,
                location_ok: bool = False) -> Check:
    """A snippet must raise one of our errors whose ``field`` or message names one of ``fields``
    (any field when none is given), of one of ``types`` when given. ``accept_result``: a returned
    value it accepts is also correct (for inputs the library may legitimately accept).
    ``location_ok``: for a token a JSON parser meets before any path exists (NaN, a huge
    integer), a line/column/byte location stands for the field."""
    types = tuple(types)

    def check(run: Run) -> tuple[Outcome, str]:
        err = run.error
        if err is None:
            if run.result is None:
                return Outcome.TRACEBACK, f"no result (exit {run.rc}): {run.out.strip()[-300:]!r}"
            if accept_result is not None and accept_result(run.value):
                return OK
            return Outcome.SILENT_WRONG, f"accepted: returned {str(run.value)[:200]!r}"
        if not err.get("ours"):
            return Outcome.TRACEBACK, f"{err['type']}: {err['message'][:200]}"
        if types and not set(types) & set(err["bases"]):
            return Outcome.UNCLEAR, f"expected one of {types}, got {err['type']}: {err['message'][:200]}"
        text = f"{err.get('field') or ''} {err['message']}"
        if fields and not _names_field(text, fields) and not (location_ok and _LOCATION.search(err["message"])):
            return Outcome.UNCLEAR, f"{err['type']} does not name {fields[0]!r}: {err['message'][:200]}"
        if not fields and not err.get("field") and not re.match(r"^[\w\[\].\-:'=\" ]{1,80}?:", err["message"]):
            return Outcome.UNCLEAR, f"{err['type']} names no field: {err['message'][:200]}"
        return (Outcome.OK, f"{err['type']}: {err['message'][:160]}")

    return check


def cli_error(*fields: str, rc: int = 2) -> Check:
    """A CLI run must exit ``rc`` (2: a usage or input error) with one ``error:`` line naming a field."""

    def check(run: Run) -> tuple[Outcome, str]:
        if run.rc == 0:
            return Outcome.SILENT_WRONG, f"exit 0: {run.out.strip()[-200:]!r}"
        if run.rc != rc:
            return Outcome.UNCLEAR, f"exit {run.rc}, expected {rc}: {run.stderr.strip()[-300:]!r}"
        if "error:" not in run.stderr:
            return Outcome.UNCLEAR, f"no error line: {run.stderr.strip()[-300:]!r}"
        if fields and not _names_field(run.stderr, fields):
            return Outcome.UNCLEAR, f"the message does not name {fields[0]!r}: {run.stderr.strip()[-300:]!r}"
        return Outcome.OK, run.stderr.strip().splitlines()[-1][:160]

    return check


def cli_ok(predicate: Callable[[Run], str | None] | None = None) -> Check:
    """A CLI run that must succeed (exit 0) and, when given, pass ``predicate`` (a problem or None)."""

    def check(run: Run) -> tuple[Outcome, str]:
        if run.rc != 0:
            return Outcome.UNCLEAR if run.rc == 2 else Outcome.TRACEBACK, f"exit {run.rc}: {run.stderr.strip()[-300:]!r}"
        problem = predicate(run) if predicate else None
        return (Outcome.SILENT_WRONG, problem) if problem else OK

    return check


def either(*checks: Check) -> Check:
    """The first passing check wins; else the first check's verdict."""

    def check(run: Run) -> tuple[Outcome, str]:
        results = [c(run) for c in checks]
        for r in results:
            if r[0] is Outcome.OK:
                return r
        return results[0]

    return check


def value(predicate: Callable[[Any], str | None], *, errors_ok: Iterable[str] = ()) -> Check:
    """A snippet whose returned value must pass ``predicate`` (it returns the problem, or None); an
    error of ours whose type is in ``errors_ok`` (any of ours when ``errors_ok`` is ``("*",)``) is
    also correct."""
    errors_ok = tuple(errors_ok)

    def check(run: Run) -> tuple[Outcome, str]:
        err = run.error
        if err is not None:
            if err.get("ours") and ("*" in errors_ok or set(errors_ok) & set(err["bases"])):
                return Outcome.OK, f"{err['type']}: {err['message'][:160]}"
            return Outcome.UNCLEAR, f"unexpected {err['type']}: {err['message'][:200]}"
        if run.result is None:
            return Outcome.TRACEBACK, f"no result (exit {run.rc}, killed?): {run.out.strip()[-300:]!r}"
        problem = predicate(run.value)
        return (Outcome.SILENT_WRONG, problem) if problem else (Outcome.OK, str(run.value)[:160])

    return check


# ------------------------------------------------------------------ report directories
REPORT_FILES = ("report.json", "report.md", "report.html")


def report_state(directory: Path) -> tuple[str, str]:
    """``("absent", "")``, ``("complete", run_id)`` or ``("broken", why)`` for a report directory."""
    if not directory.exists() and not directory.is_symlink():
        return "absent", ""
    if directory.is_symlink() or not directory.is_dir():
        return "broken", "not a directory"
    names = sorted(p.name for p in directory.iterdir())
    if names != sorted(REPORT_FILES):
        return "broken", f"files {names}"
    try:
        data = json.loads((directory / "report.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        return "broken", f"report.json does not parse ({err})"
    run_id = str((data.get("provenance") or {}).get("run_id") or "")
    if not run_id:
        return "broken", "report.json has no run id"
    for name in ("report.md", "report.html"):
        text = (directory / name).read_text(encoding="utf-8", errors="replace")
        if run_id not in text:
            return "broken", f"{name} is not of run {run_id} (a mixed set)"
        if name == "report.html" and "</html>" not in text.lower():
            return "broken", "report.html is truncated"
    return "complete", run_id


def report_intact(target: str, *, previous_file: str | None = "previous_run_id", new_file: str | None = None,
                  must_be_new: bool = False, also: Callable[[Run], str | None] | None = None) -> Check:
    """After a fault, ``work/target`` must be the previous complete set (its run id in
    ``work/previous_file``; absent when there was none) or one complete new set (``new_file``,
    when the snippet records it, must then hold its run id)."""

    def check(run: Run) -> tuple[Outcome, str]:
        state, detail = report_state(run.work / target)
        prev = None
        if previous_file and (run.work / previous_file).exists():
            prev = (run.work / previous_file).read_text().strip()
        if state == "broken":
            return Outcome.LOST_REPORT, f"{target}: {detail}"
        if state == "absent":
            if prev:
                return Outcome.LOST_REPORT, f"{target}: the previous report {prev} is gone"
            if must_be_new:
                return Outcome.LOST_REPORT, f"{target}: no report written"
        elif state == "complete" and detail != prev:
            if new_file and (run.work / new_file).exists():
                new = (run.work / new_file).read_text().split()
                if detail not in new:
                    return Outcome.LOST_REPORT, f"{target}: run {detail} is neither the previous ({prev}) nor a new one {new}"
        elif must_be_new:
            return Outcome.LOST_REPORT, f"{target}: still the previous report {prev}"
        if also is not None:
            problem = also(run)
            if problem:
                return Outcome.LOST_REPORT, problem
        return Outcome.OK, f"{target}: {state} {detail}".strip()

    return check
