"""Reports are one atomic set: never truncated, never a mix of two runs, never lost on failure."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from certificates import CertificateSet
from certificates.errors import ReportError
from certificates.report import write_report, write_report_set

ROOT = Path(__file__).resolve().parents[2]


def _cset(name: str = "a") -> CertificateSet:
    import dataclasses

    from test_certificates_report import make_certificate

    # no plots: the file writing is under test here, not matplotlib
    cert = dataclasses.replace(make_certificate(), artifacts={})
    return CertificateSet(certificates=(cert,), provenance={"scene_name": name})


def _run_ids(directory: Path) -> set[str]:
    data = json.loads((directory / "report.json").read_text())
    run = data["provenance"]["run_id"]
    md = (directory / "report.md").read_text()
    html = (directory / "report.html").read_text()
    return {run} | ({run} if run in md and run in html else {"mixed"})


def test_the_three_files_share_a_run_id_and_a_rewrite_replaces_the_whole_set(tmp_path):
    target = tmp_path / "report"
    paths, replaced = write_report_set(_cset(), target)
    assert replaced is None and len(_run_ids(target)) == 1
    first = _run_ids(target)
    _, replaced = write_report_set(_cset("b"), target)
    assert replaced in first and _run_ids(target) != first and len(_run_ids(target)) == 1
    assert sorted(p.name for p in target.iterdir()) == ["report.html", "report.json", "report.md"]
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name or ".old-" in p.name]


def test_links_and_foreign_directories_are_refused(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    with pytest.raises(ReportError, match="symbolic link"):
        write_report(_cset(), tmp_path / "link")
    inside = tmp_path / "inside"
    write_report(_cset(), inside)
    (inside / "report.md").unlink()
    (inside / "report.md").symlink_to(tmp_path / "elsewhere.md")
    with pytest.raises(ReportError, match="report.md is a symbolic link"):
        write_report(_cset(), inside)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    with pytest.raises(ReportError, match="not an onnverify report.*thesis.tex"):
        write_report(_cset(), mine)
    assert (mine / "thesis.tex").read_text() == "precious"
    write_report(_cset(), mine, force=True)
    assert len(_run_ids(mine)) == 1
    with pytest.raises(ReportError, match="directory=''"):
        write_report(_cset(), "")


def test_a_failed_write_keeps_the_previous_report_and_saves_the_results(tmp_path, monkeypatch):
    target = tmp_path / "report"
    write_report(_cset(), target)
    before = _run_ids(target)

    def full(_fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(ReportError, match="No space left.*results were saved to (\\S+)") as info:
        write_report(_cset("b"), target)
    saved = Path(str(info.value).rsplit("saved to ", 1)[1])
    assert json.loads(saved.read_text())["provenance"]["scene_name"] == "b"
    saved.unlink()
    assert _run_ids(target) == before


def test_unserializable_results_name_the_file_and_write_nothing(tmp_path):
    deep: dict = {}
    node = deep
    for _ in range(5000):
        node["x"] = {}
        node = node["x"]
    cset = CertificateSet(certificates=_cset().certificates, explanation=deep)
    with pytest.raises(ReportError, match="report.json: the results cannot be serialized"):
        write_report(cset, tmp_path / "report")
    assert not (tmp_path / "report").exists()


_WRITER = textwrap.dedent("""
    import sys
    sys.path[:0] = [{root!r}, {tests!r}]
    from test_report_atomic import _cset
    from certificates.report import write_report
    write_report(_cset("warm-up"), sys.argv[3] + ".warm")  # imports and first render paid before "ready"
    print("ready", flush=True)
    for i in range(int(sys.argv[2])):
        write_report(_cset(f"writer {{sys.argv[1]}} run {{i}}"), sys.argv[3])
""")


def _writer(tmp_path: Path, tag: str, runs: int, target: Path) -> subprocess.Popen:
    script = tmp_path / "writer.py"
    script.write_text(_WRITER.format(root=str(ROOT), tests=str(ROOT / "tests" / "unit")))
    proc = subprocess.Popen([sys.executable, str(script), tag, str(runs), str(target)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"ready", proc.stderr.read().decode()[-2000:]
    return proc


def test_two_concurrent_writers_never_mix_or_lose_a_set(tmp_path):
    target = tmp_path / "report"
    procs = [_writer(tmp_path, tag, 4, target) for tag in ("A", "B")]
    for p in procs:
        _, err = p.communicate(timeout=240)
        assert p.returncode == 0, err.decode()[-2000:]
    assert len(_run_ids(target)) == 1
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name or ".old-" in p.name]


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_a_killed_writer_leaves_the_old_set_or_the_new_one(tmp_path, sig):
    target = tmp_path / "report"
    write_report(_cset("before"), target)
    proc = _writer(tmp_path, "K", 10_000, target)
    for delay_s in (0.05, 0.13, 0.21, 0.37):  # the writer is mid-loop: kill it at several points
        time.sleep(delay_s)
        proc.send_signal(sig)
        try:
            proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:  # SIGINT lands between bytecodes; the state is what matters
            proc.kill()
            proc.communicate(timeout=20)
        assert target.is_dir(), f"the report directory vanished (signal {sig!r} after {delay_s} s)"
        assert len(_run_ids(target)) == 1, f"a mixed set after {sig!r} at {delay_s} s"
        json.loads((target / "report.json").read_text())
        proc = _writer(tmp_path, "K", 10_000, target)
    proc.kill()
    proc.communicate(timeout=60)
    write_report(_cset("after"), target)  # the next writer clears what the killed ones left
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".report.tmp-") or p.name.startswith(".report.old-")]
