"""Helpers imported by the report-fault snippets (they run in the case's own process).

``cset`` builds a small real CertificateSet; ``install_fault`` makes the next report write die
(SIGKILL, SIGTERM) or be interrupted (SIGINT) at one stage of :func:`certificates.report.write_report`,
or fail with ENOSPC there; ``write`` writes one report and records the run ids it wrote and replaced.
"""

from __future__ import annotations

import errno
import os
import signal
from pathlib import Path
from typing import Any

STAGES = ("render", "before_tempdir", "mid_file", "between_files", "before_swap", "after_swap")


def cset(name: str = "a", **changes: Any) -> Any:
    """A one-certificate set whose scene name is ``name``."""
    import dataclasses

    from certificates import Certificate, CertificateSet
    from certificates.core import Rigor, Verdict

    cert = Certificate(claim="T.toy", source="thm:toy", statement="x <= 10", reading="measured x", verdict=Verdict.HOLDS,
                       rigor=Rigor.NUMERICAL, bound=10.0, measured=3.0, units="m", slack=7.0, reason="3 <= 10")
    base = CertificateSet(certificates=(cert,), provenance={"scene_name": name})
    return dataclasses.replace(base, **changes) if changes else base


def _die(sig: int) -> None:
    os.kill(os.getpid(), sig)
    # SIGINT: Python raises KeyboardInterrupt at the next bytecode, i.e. here


def install_fault(stage: str, sig: str | None = "SIGKILL", *, enospc: bool = False) -> None:
    """The next report write hits the fault at ``stage`` (one of :data:`STAGES`): the signal
    ``sig`` (by name), or with ``enospc`` an ``OSError(ENOSPC)``."""
    import shutil

    import certificates.report as report
    from certificates._internal import atomic

    def fault() -> None:
        if enospc:
            raise OSError(errno.ENOSPC, "No space left on device")
        _die(getattr(signal, sig or "SIGKILL"))

    if stage == "render":
        real_html = report.render_html

        def render_html(*a: Any, **k: Any) -> str:
            fault()
            return real_html(*a, **k)

        report.render_html = render_html
    elif stage == "before_tempdir":
        real_mkdtemp = atomic.tempfile.mkdtemp

        def mkdtemp(*a: Any, **k: Any) -> str:
            fault()
            return real_mkdtemp(*a, **k)

        atomic.tempfile.mkdtemp = mkdtemp
    elif stage in ("mid_file", "between_files"):
        real_open = open
        state = {"files": 0}

        class Half:
            def __init__(self, fh: Any) -> None:
                self.fh = fh

            def write(self, text: str) -> int:
                if stage == "mid_file" and state["files"] == 2:  # report.md: half of it, then the fault
                    self.fh.write(text[: len(text) // 2])
                    self.fh.flush()
                    fault()
                return self.fh.write(text)

            def __getattr__(self, name: str) -> Any:
                return getattr(self.fh, name)

            def __enter__(self) -> Half:
                return self

            def __exit__(self, *exc: Any) -> None:
                self.fh.close()

        def fake_open(path: Any, mode: str = "r", *a: Any, **k: Any) -> Any:
            if "w" in mode:
                state["files"] += 1
                if stage == "between_files" and state["files"] == 2:  # report.json complete, report.md not begun
                    fault()
                return Half(real_open(path, mode, *a, **k))
            return real_open(path, mode, *a, **k)

        atomic.open = fake_open
    elif stage in ("before_swap", "after_swap"):
        real_exchange, real_rename = atomic._exchange, os.rename

        def exchange(a: Path, b: Path) -> bool:
            if stage == "before_swap":
                fault()
            done = real_exchange(a, b)
            if stage == "after_swap":
                fault()
            return done

        def rename(src: Any, dst: Any, *a: Any, **k: Any) -> None:
            if stage == "before_swap" and ".tmp-" in str(src):
                fault()
            real_rename(src, dst, *a, **k)
            if stage == "after_swap" and ".tmp-" in str(src):
                fault()

        atomic._exchange = exchange
        atomic.os.rename = rename
    else:
        raise ValueError(f"stage={stage!r}: expected one of {STAGES}")
    del shutil


def write(target: str, name: str, *, log: str | None = None, **kw: Any) -> str | None:
    """Write one report of ``cset(name)`` to ``target``; append "own replaced" to ``log``."""
    import uuid

    from certificates.report import write_report_set

    own: list[str] = []
    real = uuid.uuid4

    def uuid4() -> Any:
        u = real()
        own.append(u.hex[:12])
        return u

    uuid.uuid4 = uuid4
    try:
        _, replaced = write_report_set(cset(name), target, **kw)
    finally:
        uuid.uuid4 = real
    if log:
        with open(log, "a", encoding="utf-8") as fh:
            fh.write(f"{own[0]} {replaced or '-'}\n")
    return own[0]


def run_id(target: str) -> str:
    """The run id of the report in ``target``."""
    import json

    return json.loads((Path(target) / "report.json").read_text())["provenance"]["run_id"]
