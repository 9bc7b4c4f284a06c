"""Report writing under faults ("lost or corrupt data"): SIGKILL, SIGTERM and SIGINT at each stage
of a write (rendering, before the temporary directory, between two files, mid-file, before and
after the swap), with and without a previous report, through the API and the CLI; two to four
concurrent writers; a full disk (a report directory holding a link to ``/dev/full``, and ENOSPC
injected); ``report.json`` being a directory; ``--report ""``; metadata 500 deep; foreign files;
pool workers outliving a killed parent.

Truth for every fault: afterwards the report directory holds either the previous complete set
or one complete new set (three files, one run id), and the next writer succeeds; when the write
fails after the computation, the error is named and the results are in a fallback file.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from benchmarks.reliability.checks import cli_error, named_error, report_intact, report_state
from benchmarks.reliability.harness import ROOT, Case, Outcome, Run

TABLETOP = str(ROOT / "examples/scenes/tabletop.json")
SERVO = str(ROOT / "examples/designs/servo_delay.json")
CHEAP = ["--claims", "FR.unit_weights", "--no-progress", "--workers", "1"]
SIGNALS = ("SIGKILL", "SIGTERM", "SIGINT")
STAGES = ("render", "before_tempdir", "between_files", "mid_file", "before_swap", "after_swap")

_P = "import os, sys, json\nfrom pathlib import Path\nfrom benchmarks.reliability import _payload as P\n"


def _recovers(target: str):
    """The next writer after the fault must succeed and leave no staging directory behind."""

    def also(run: Run) -> str | None:
        code = _P + f"P.write({str(run.work / target)!r}, 'recovery')\n"
        proc = subprocess.run([sys.executable, "-c", code], cwd=run.work, capture_output=True, text=True, timeout=120,
                              env={**os.environ, "PYTHONPATH": str(ROOT), "TMPDIR": str(run.work / "tmp")})
        if proc.returncode != 0:
            return f"the next writer failed: {proc.stderr.strip()[-300:]}"
        state, _ = report_state(run.work / target)
        if state != "complete":
            return f"after the next writer, {target} is {state}"
        left = [p.name for p in run.work.iterdir() if ".tmp-" in p.name or ".old-" in p.name]
        return f"staging left after the next write: {left}" if left else None

    return also


def _stage_cases() -> list[Case]:
    out = []
    for stage in STAGES:
        for sig in SIGNALS:
            for previous in (True, False):
                code = _P + textwrap.dedent(f"""
                    target = os.path.join(os.getcwd(), "report")
                    if {previous}:
                        first = P.write(target, "previous")
                        Path("previous_run_id").write_text(first)
                    P.install_fault({stage!r}, {sig!r})
                    try:
                        P.write(target, "new", log="new_ids")
                    except KeyboardInterrupt:
                        result = {{"interrupted": True}}
                    else:
                        result = {{"interrupted": False}}
                """)
                out.append(Case(
                    id=f"report/{sig}/{stage}/{'over-previous' if previous else 'fresh'}", klass="lost_data",
                    title=f"{sig} {stage.replace('_', ' ')} of a report write ({'over a previous report' if previous else 'new directory'})",
                    truth="the previous complete set (or none) or one complete new set; the next writer succeeds",
                    check=report_intact("report", also=_recovers("report")), code=code, timeout_s=90,
                ))
    # the same through the CLI: onnverify certify killed at each stage of its report write
    for stage in ("between_files", "mid_file", "before_swap", "after_swap"):
        for sig in ("SIGKILL", "SIGINT"):
            code = _P + textwrap.dedent(f"""
                from onnverify.cli import main
                argv = ["certify", {TABLETOP!r}, *{CHEAP!r}, "--report", "report"]
                assert main(argv) == 0
                Path("previous_run_id").write_text(P.run_id("report"))
                P.install_fault({stage!r}, {sig!r})
                code = main(argv)
                result = {{"exit": code}}
            """)

            def also(run: Run, _sig: str = sig) -> str | None:
                if _sig == "SIGINT" and run.value is not None and run.value.get("exit") != 130:
                    return f"an interrupted certify exited {run.value.get('exit')}, not 130"
                return None

            out.append(Case(
                id=f"report/cli/{sig}/{stage}", klass="lost_data", title=f"certify --report: {sig} {stage.replace('_', ' ')}",
                truth="the previous report or the new one, never a mix; SIGINT exits 130",
                check=report_intact("report", also=also), code=code, timeout_s=120,
            ))
    # a CLI writer killed from outside at fixed delays (wherever it is)
    for delay in (0.5, 1.5, 2.5, 3.5, 4.5):
        for sig in ("SIGKILL", "SIGINT"):
            code = _P + textwrap.dedent(f"""
                import signal, subprocess, time
                argv = [sys.executable, "-m", "onnverify", "certify", {TABLETOP!r}, *{CHEAP!r}, "--report", "report"]
                subprocess.run(argv, check=True, capture_output=True)
                Path("previous_run_id").write_text(P.run_id("report"))
                proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
                time.sleep({delay})
                proc.send_signal(signal.{sig})
                out, err = proc.communicate(timeout=60)
                result = {{"exit": proc.returncode, "stderr": err.decode()[-500:]}}
            """)
            out.append(Case(
                id=f"report/cli-killed-after/{delay}s/{sig}", klass="lost_data",
                title=f"certify --report killed by {sig} after {delay} s",
                truth="the previous report or the new one, never a mix; no traceback from the interrupted run",
                check=_no_child_traceback(report_intact("report")), code=code, timeout_s=120,
            ))
    return out


def _no_child_traceback(inner):
    def check(run: Run):
        if run.value and "Traceback" in (run.value.get("stderr") or ""):
            return Outcome.TRACEBACK, "the interrupted CLI printed a traceback: " + run.value["stderr"][-200:]
        return inner(run)

    return check


def _chain(run: Run, *, writers: int, runs: int) -> str | None:
    """Every write either is the final report or was announced as replaced by exactly one later write."""
    lines = [line.split() for line in (run.work / "ids").read_text().splitlines() if line.strip()]
    own = [a for a, _ in lines]
    replaced = [b for _, b in lines if b != "-"]
    if len(own) != writers * runs:
        return f"{len(own)} of {writers * runs} writes completed"
    state, final = report_state(run.work / "report")
    if state != "complete":
        return f"final report {state} {final}"
    if final not in own:
        return f"the final report {final} is none of the writes"
    lost = sorted(set(own) - set(replaced) - {final})
    if lost or len(replaced) != len(set(replaced)) or len(replaced) != len(own) - 1:
        return f"writes lost without notice: {lost}; replaced {len(replaced)} of {len(own) - 1}"
    return None


def _concurrency_cases() -> list[Case]:
    out = []
    for writers, runs in ((2, 5), (3, 4), (4, 3)):
        code = _P + textwrap.dedent(f"""
            import subprocess
            child = "import sys\\nfrom benchmarks.reliability import _payload as P\\n" \\
                    "for i in range({runs}): P.write('report', f'writer {{sys.argv[1]}} run {{i}}', log='ids')\\n"
            procs = [subprocess.Popen([sys.executable, "-c", child, str(k)], stderr=subprocess.PIPE) for k in range({writers})]
            errs = [p.communicate(timeout=200)[1].decode()[-300:] for p in procs]
            result = {{"exits": [p.returncode for p in procs], "errs": errs}}
        """)

        def check(run: Run, _w: int = writers, _r: int = runs) -> tuple[Outcome, str]:
            if run.value is None:
                return Outcome.TRACEBACK, f"no result: {run.out[-300:]}"
            if any(run.value["exits"]) or any("Traceback" in e for e in run.value["errs"]):
                return Outcome.TRACEBACK, f"a writer failed: {run.value}"
            problem = _chain(run, writers=_w, runs=_r)
            return (Outcome.LOST_REPORT, problem) if problem else (Outcome.OK, f"{_w * _r} writes chained")

        out.append(Case(id=f"report/concurrent/api-{writers}x{runs}", klass="lost_data",
                        title=f"{writers} concurrent API writers, {runs} reports each, one directory",
                        truth="one complete set at the end; every other write announced as replaced by a later one",
                        check=check, code=code, timeout_s=240))
    for writers in (2, 3):
        code = _P + textwrap.dedent(f"""
            import subprocess
            argv = [sys.executable, "-m", "onnverify", "certify", {TABLETOP!r}, *{CHEAP!r}, "--report", "report"]
            procs = [subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE) for _ in range({writers})]
            outs = [p.communicate(timeout=200) for p in procs]
            result = {{"exits": [p.returncode for p in procs], "out": [o.decode() + e.decode() for o, e in outs]}}
        """)

        def check_cli(run: Run, _w: int = writers) -> tuple[Outcome, str]:
            if run.value is None:
                return Outcome.TRACEBACK, f"no result: {run.out[-300:]}"
            if any(run.value["exits"]) or any("Traceback" in o for o in run.value["out"]):
                return Outcome.TRACEBACK, f"a writer failed: {run.value['exits']} {run.value['out'][0][-300:]}"
            state, final = report_state(run.work / "report")
            if state != "complete":
                return Outcome.LOST_REPORT, f"final report {state} {final}"
            told = sum("replaced the previous report" in o for o in run.value["out"])
            if told != _w - 1:
                return Outcome.LOST_REPORT, f"{_w} writers, {told} said they replaced a report"
            return Outcome.OK, f"{_w} writers, {told} replacements announced"

        out.append(Case(id=f"report/concurrent/cli-{writers}", klass="lost_data",
                        title=f"{writers} concurrent `onnverify certify --report` into one directory",
                        truth="one complete set; each replaced report is announced", check=check_cli, code=code,
                        timeout_s=240))
    return out


def _fallback_saved(run: Run) -> str | None:
    """The named error must point at a fallback file holding the results' JSON."""
    text = (run.error or {}).get("message", "") if run.error else run.stderr
    if "saved to " not in text:
        return f"no fallback named: {text[-300:]!r}"
    path = Path(text.rsplit("saved to ", 1)[1].split()[0].rstrip(".;,)"))
    try:
        json.loads(path.read_text())
    except (OSError, ValueError) as err:
        return f"fallback {path} unreadable: {err}"
    return None


def _with(check_a, extra):
    def check(run: Run) -> tuple[Outcome, str]:
        outcome, detail = check_a(run)
        if outcome is Outcome.OK:
            problem = extra(run)
            if problem:
                return Outcome.LOST_REPORT, problem
        return outcome, detail

    return check


def _disk_cases() -> list[Case]:
    out = []

    def link_prepare(name: str, target: str = "/dev/full"):
        def prepare(work: Path) -> None:
            rep = work / "report"
            rep.mkdir()
            (rep / name).symlink_to(target)

        return prepare

    def link_kept(name: str):
        def extra(run: Run) -> str | None:
            p = run.work / "report" / name
            return None if p.is_symlink() else f"report/{name}: the link was replaced or followed"

        return extra

    for name in ("report.json", "report.md", "report.html"):
        for force in (False, True):
            code = _P + f"P.write('report', 'new', force={force})\nresult = {{'wrote': True}}\n"
            out.append(Case(id=f"report/dev-full-link/{name}/{'force' if force else 'plain'}", klass="lost_data",
                            title=f"report/{name} is a link to /dev/full{' (force=True)' if force else ''}",
                            truth="refused (ReportError naming the link), nothing written through it",
                            check=_with(named_error("symbolic link", types=("ReportError",)), link_kept(name)),
                            code=code, prepare=link_prepare(name)))
        out.append(Case(id=f"report/dev-full-link/{name}/cli", klass="lost_data",
                        title=f"certify --report DIR with DIR/{name} -> /dev/full",
                        truth="exit 2 naming the link; the link untouched",
                        check=_with(cli_error("symbolic link"), link_kept(name)),
                        argv=["certify", TABLETOP, *CHEAP, "--report", "{work}/report", "--force"],
                        prepare=link_prepare(name)))
    out.append(Case(id="report/target-is-link", klass="lost_data", title="the report directory is a symbolic link",
                    truth="refused naming the link", check=named_error("symbolic link", types=("ReportError",)),
                    code=_P + "os.mkdir('real')\nos.symlink('real', 'report')\nP.write('report', 'x')\n"))
    out.append(Case(id="report/target-is-dev-full", klass="lost_data", title="--report /dev/full",
                    truth="exit 2: not a directory", check=cli_error("not a directory"),
                    argv=["certify", TABLETOP, *CHEAP, "--report", "/dev/full"]))
    out.append(Case(id="report/parent-is-dev-full", klass="lost_data", title="--report /dev/full/report",
                    truth="exit 2: the parent cannot be created", check=cli_error("report"),
                    argv=["certify", TABLETOP, *CHEAP, "--report", "/dev/full/report"]))
    # ENOSPC injected at each stage of the write: a named error, the results in a fallback, the old set intact
    for stage in ("before_tempdir", "between_files", "mid_file", "before_swap"):
        code = _P + textwrap.dedent(f"""
            Path("previous_run_id").write_text(P.write("report", "previous"))
            P.install_fault({stage!r}, enospc=True)
            P.write("report", "new")
        """)
        out.append(Case(id=f"report/enospc/{stage}", klass="lost_data", title=f"ENOSPC {stage.replace('_', ' ')}",
                        truth="ReportError naming the fallback file (which holds the JSON); the previous set intact",
                        check=_with(named_error("No space left", types=("ReportError",)),
                                    lambda r: _fallback_saved(r) or _intact(r)),
                        code=code))
    code = _P + textwrap.dedent("""
        from onnverify.cli import main
        argv = ["certify", sys.argv[0] if False else %r, "--claims", "FR.unit_weights", "--no-progress", "--workers", "1", "--report", "report"]
        assert main(argv) == 0
        Path("previous_run_id").write_text(P.run_id("report"))
        P.install_fault("mid_file", enospc=True)
        code = main(argv)
        sys.stderr.flush()
        result = {"exit": code}
    """ % TABLETOP)

    def cli_enospc(run: Run) -> tuple[Outcome, str]:
        if run.value is None or run.value.get("exit") != 2:
            return Outcome.UNCLEAR, f"exit {run.value}, expected 2: {run.stderr[-300:]}"
        problem = _fallback_saved(run)
        if problem:
            return Outcome.LOST_REPORT, problem
        return report_intact("report")(run)

    out.append(Case(id="report/enospc/cli", klass="lost_data", title="certify --report on a full disk (ENOSPC)",
                    truth="exit 2 naming the fallback file with the results; the previous report intact",
                    check=cli_enospc, code=code, timeout_s=120))
    # a file or directory in the way
    def json_dir(work: Path) -> None:
        (work / "report" / "report.json").mkdir(parents=True)
        (work / "report" / "report.json" / "x").write_text("in the way")

    out.append(Case(id="report/report-json-is-directory/api", klass="lost_data", title="report/report.json is a directory",
                    truth="a complete new set, or a named error with the results in a fallback",
                    check=either_ok_new_or_fallback(), code=_P + "P.write('report', 'new')\nresult = {'wrote': True}\n",
                    prepare=json_dir))
    out.append(Case(id="report/report-json-is-directory/cli", klass="lost_data",
                    title="certify --report DIR where DIR/report.json is a directory",
                    truth="a complete new set, or exit 2 naming the fallback", check=either_ok_new_or_fallback(cli=True),
                    argv=["certify", TABLETOP, *CHEAP, "--report", "{work}/report"], prepare=json_dir))
    for command in (["certify", TABLETOP, *CHEAP], ["search", "FR.unit_weights", "--max-examples", "2", "--no-progress"],
                    ["audit", "--claims", "FR.unit_weights", "--search-examples", "0", "--no-progress", "--workers", "1"]):
        out.append(Case(id=f"report/empty-report-arg/{command[0]}", klass="lost_data", title=f"{command[0]} --report ''",
                        truth="exit 2 naming --report (never exit 0 with nothing written)", check=cli_error("report"),
                        argv=[*command, "--report", ""], timeout_s=120))
    # foreign files
    def foreign(work: Path) -> None:
        (work / "report").mkdir()
        (work / "report" / "thesis.tex").write_text("precious")

    def kept(run: Run) -> str | None:
        p = run.work / "report" / "thesis.tex"
        return None if p.exists() and p.read_text() == "precious" else "the user's file was deleted"

    out.append(Case(id="report/foreign-files/cli", klass="lost_data", title="--report into a directory holding a user's file",
                    truth="exit 2 naming the file (--force to replace); the file intact",
                    check=_with(cli_error("thesis.tex"), kept),
                    argv=["certify", TABLETOP, *CHEAP, "--report", "{work}/report"], prepare=foreign))
    out.append(Case(id="report/foreign-files/cli-force", klass="lost_data", title="--report --force over a user's directory",
                    truth="a complete new set", check=report_intact("report", previous_file=None, must_be_new=True),
                    argv=["certify", TABLETOP, *CHEAP, "--report", "{work}/report", "--force"], prepare=foreign))
    # deep data
    for where in ("explanation", "provenance"):
        code = _P + textwrap.dedent(f"""
            Path("previous_run_id").write_text(P.write("report", "previous"))
            deep = {{}}
            node = deep
            for _ in range(500):
                node["x"] = {{}}
                node = node["x"]
            from certificates.report import write_report
            cs = P.cset("deep")
            import dataclasses
            cs = dataclasses.replace(cs, **{{{where!r}: ({{"scene_name": "deep", "extra": deep}} if {where!r} == "provenance" else deep)}})
            write_report(cs, "report")
            result = {{"wrote": True}}
        """)
        out.append(Case(id=f"report/nested-500/{where}", klass="lost_data", title=f"{where} nested 500 deep",
                        truth="written, or a ReportError naming the file; the previous set intact",
                        check=_with(named_error("report", accept_result=lambda v: bool(v)), _intact),
                        code=code))
    deep_design = json.loads(Path(SERVO).read_text())
    node: dict = deep_design.setdefault("metadata", {})
    for _ in range(500):
        node["x"] = {}
        node = node["x"]
    out.append(Case(id="report/nested-500/design-metadata-cli", klass="lost_data",
                    title="certify --design with metadata nested 500 deep", truth="exit 2 naming the file's nesting",
                    check=cli_error("deep"), argv=["certify", "--design", "d.json", "--claims", "ORTSF.causal",
                                                  "--no-progress", "--workers", "1", "--report", "{work}/report"],
                    files={"d.json": json.dumps(deep_design)}))
    return out


def _intact(run: Run) -> str | None:
    outcome, detail = report_intact("report")(run)
    return None if outcome is Outcome.OK else detail


def either_ok_new_or_fallback(*, cli: bool = False):
    def check(run: Run) -> tuple[Outcome, str]:
        state, rid = report_state(run.work / "report")
        failed = (run.rc == 2) if cli else (run.error is not None)
        if not failed:
            if cli and run.rc != 0:
                return Outcome.UNCLEAR, f"exit {run.rc}: {run.stderr[-300:]}"
            return (Outcome.OK, f"new set {rid}") if state == "complete" else (Outcome.LOST_REPORT, f"report {state} {rid}")
        problem = _fallback_saved(run)
        return (Outcome.LOST_REPORT, problem) if problem else (Outcome.OK, "named error with fallback")

    return check


def _orphan_cases() -> list[Case]:
    out = []
    parent = textwrap.dedent("""
        import os, sys, time
        from onnverify.campaign import map_tasks
        def task(i):
            with open("pids", "a") as fh:
                fh.write(f"{os.getpid()}\\n")
            time.sleep(120)
        if __name__ == "__main__":
            map_tasks(task, [0, 1], max_workers=2)
    """)
    code = textwrap.dedent("""
        import os, signal, subprocess, sys, time
        from pathlib import Path
        Path("parent.py").write_text(@PARENT@)
        p = subprocess.Popen([sys.executable, "parent.py"])
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not Path("pids").exists() or len(Path("pids").read_text().split()) < 2):
            time.sleep(0.1)
        workers = [int(x) for x in Path("pids").read_text().split()]
        p.send_signal(signal.SIGKILL); p.wait()
        def alive(pid):
            try:
                return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
            except OSError:
                return False
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(alive(w) for w in workers):
            time.sleep(0.1)
        left = [w for w in workers if alive(w)]
        for w in left:
            os.kill(w, signal.SIGKILL)
        result = {"workers": len(workers), "orphans": left}
    """).replace("@PARENT@", repr(parent))
    out.append(Case(id="report/orphan-workers/map_tasks", klass="lost_data",
                    title="map_tasks pool workers after their parent is SIGKILLed",
                    truth="every worker dies with its parent (within 20 s)",
                    check=_orphans, code=code, timeout_s=120))
    code = textwrap.dedent(f"""
        import os, signal, subprocess, sys, time
        from pathlib import Path
        p = subprocess.Popen([sys.executable, "-m", "onnverify", "certify", {TABLETOP!r}, "--design", {SERVO!r},
                              "--no-progress", "--workers", "2", "--report", "report"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        def children(pid):
            out = []
            for t in Path(f"/proc/{{pid}}/task").glob("*"):
                try:
                    out += [int(c) for c in (t / "children").read_text().split()]
                except OSError:
                    pass
            return out
        deadline = time.monotonic() + 60
        kids = []
        while time.monotonic() < deadline and len(kids) < 2:
            time.sleep(0.2)
            kids = [k for k in children(p.pid)]
        time.sleep(1.0)
        kids = children(p.pid)
        p.send_signal(signal.SIGKILL); p.wait()
        def alive(pid):
            try:
                return Path(f"/proc/{{pid}}/stat").read_text().split()[2] != "Z"
            except OSError:
                return False
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and any(alive(k) for k in kids):
            time.sleep(0.1)
        left = [k for k in kids if alive(k)]
        for k in left:
            os.kill(k, signal.SIGKILL)
        result = {{"workers": len(kids), "orphans": left}}
    """)
    out.append(Case(id="report/orphan-workers/certify-cli", klass="lost_data",
                    title="certify --workers 2 SIGKILLed mid-run: its workers", truth="the workers die with it",
                    check=_orphans, code=code, timeout_s=150))
    return out


def _orphans(run: Run) -> tuple[Outcome, str]:
    if run.value is None:
        return Outcome.TRACEBACK, f"no result: {run.out[-300:]}"
    if not run.value["workers"]:
        return Outcome.UNCLEAR, "no worker process was seen"
    if run.value["orphans"]:
        return Outcome.LOST_REPORT, f"{len(run.value['orphans'])} of {run.value['workers']} workers outlived the killed parent"
    return Outcome.OK, f"{run.value['workers']} workers died with the parent"


def cases() -> list[Case]:
    """This module's cases."""
    return _stage_cases() + _concurrency_cases() + _disk_cases() + _orphan_cases()
