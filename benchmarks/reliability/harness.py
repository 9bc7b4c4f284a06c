"""The corpus machinery: a :class:`Case`, the subprocess that runs it, and the outcome it gets.

Each case runs in a fresh process (``python -m onnverify ...`` or a Python snippet through
:data:`PROBE`) in its own working directory, under a wall-clock limit, with its process group
killed at the limit. The snippet's last act is one ``@@RESULT`` line: its value, or the exception
it raised (type, module, message, ``field``, and whether it belongs to one of the project's error
hierarchies). The case's own checker then turns what happened into an :class:`Outcome`.
"""

from __future__ import annotations

import functools
import json
import os
import re
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]

#: Corpus classes, in the order of issue 14.
CLASSES: dict[str, str] = {
    "silent_wrong": "Silent wrong results",
    "lost_data": "Lost or corrupt data",
    "unbounded": "Unbounded work",
    "tracebacks": "Tracebacks and unclear messages",
}


class Outcome(str, Enum):
    """What a case came to; only ``OK`` is a pass."""

    OK = "OK"
    TRACEBACK = "TRACEBACK"  # "Traceback" on the console, or an exception outside our hierarchies
    SILENT_WRONG = "SILENT_WRONG"  # a result (exit 0, HOLDS, OPTIMAL, a load) the case's truth forbids
    LOST_REPORT = "LOST_REPORT"  # the report directory is neither the previous set nor one new set
    HUNG = "HUNG"  # ran past the case's limit
    NOISY = "NOISY"  # a numpy RuntimeWarning or a native solver's output on the console
    UNCLEAR = "UNCLEAR"  # a named error that does not name the field, or a non-2 exit for bad usage


@dataclass
class Run:
    """What one case's process did."""

    rc: int | None
    stdout: str
    stderr: str
    elapsed_s: float
    timed_out: bool
    work: Path
    result: dict[str, Any] | None = None

    @property
    def out(self) -> str:
        """stdout and stderr together."""
        return self.stdout + "\n" + self.stderr

    @property
    def error(self) -> dict[str, Any] | None:
        """The snippet's exception record, or None when it returned (or printed no result)."""
        return None if self.result is None or self.result.get("ok") else self.result

    @property
    def value(self) -> Any:
        """The snippet's ``result`` when it returned."""
        return self.result.get("value") if self.result and self.result.get("ok") else None


Check = Callable[[Run], "tuple[Outcome, str]"]


@dataclass
class Case:
    """One corpus case: what to run, what is true, and how to judge what happened.

    ``argv`` (the words after ``onnverify``) or ``code`` (a snippet that sets ``result``) runs in
    ``work``, a fresh directory; ``{work}``, ``{root}`` and ``{port}`` in either are replaced by
    the directory, the repository root and the port of the case's TCP server (``server``:
    ``"silent"`` accepts and says nothing, ``"banner"`` sends an SSH banner).
    """

    id: str
    klass: str
    title: str
    truth: str
    check: Check
    argv: list[str] | None = None
    code: str | None = None
    files: dict[str, bytes | str] = field(default_factory=dict)
    prepare: Callable[[Path], None] | None = None
    timeout_s: float = 60.0
    quick: bool = False  # set from run.QUICK
    env: dict[str, str] = field(default_factory=dict)
    server: str | None = None

    def __post_init__(self) -> None:
        if self.klass not in CLASSES:
            raise ValueError(f"case {self.id!r}: klass={self.klass!r} is not one of {sorted(CLASSES)}")
        if (self.argv is None) == (self.code is None):
            raise ValueError(f"case {self.id!r}: give exactly one of argv and code")


# The snippet runner. The exception record says whether it is one of ours; a foreign one is printed
# with its traceback (the classifier counts it). KeyboardInterrupt is recorded, not printed: the
# signal cases send it on purpose.
PROBE = r'''
import json, sys, traceback, warnings
warnings.simplefilter("default")
_ns = {"__name__": "__case__"}
def _emit(record):
    sys.stdout.flush()
    print("@@RESULT " + json.dumps(record, default=repr), flush=True)
try:
    with open(sys.argv[1], encoding="utf-8") as _fh:
        _source = _fh.read()
    exec(compile(_source, "case.py", "exec"), _ns)
except BaseException as err:
    roots = []
    for mod, name in (("onnverify.errors", "OnnverifyError"), ("solvers.errors", "SolverError"),
                      ("certificates.errors", "CertificateError")):
        try:
            roots.append(getattr(__import__(mod, fromlist=[name]), name))
        except Exception:
            pass
    ours = isinstance(err, tuple(roots))
    if not ours and not isinstance(err, (KeyboardInterrupt, SystemExit)):
        traceback.print_exc()
    _emit({"ok": False, "type": type(err).__name__, "module": type(err).__module__, "ours": ours,
           "message": str(err)[:4000], "field": getattr(err, "field", None),
           "exit": err.code if isinstance(err, SystemExit) else None,
           "bases": [c.__name__ for c in type(err).__mro__]})
else:
    _emit({"ok": True, "value": _ns.get("result")})
'''

_NOISE = [
    (re.compile(r"\b\w*Warning: "), "a Python warning"),
    (re.compile(r"OSQP v\d|\bProxQP\b[^\n]*(iter|version)|qpOASES -- |\+\+\+ qpOASES|This is Ipopt|CVXPY\s+v\d|"
                r"\bQRQP\b|Running HiGHS|HiGHS [Vv]\d|\bDAQP\b"), "native solver output"),
    (re.compile(r"^-{20,}$", re.M), "a native solver's table rule"),
    (re.compile(r"^\s*iter\s+\S", re.M | re.I), "a native iteration log"),
]


@functools.lru_cache(maxsize=1)
def _our_warnings() -> frozenset[str]:
    """Warning classes of our own packages: deliberate diagnostics, not noise."""
    names = set()
    for module in ("onnverify.errors", "solvers.errors", "certificates.errors"):
        try:
            mod = __import__(module, fromlist=["_"])
        except ImportError:
            continue
        names |= {n for n, v in vars(mod).items() if isinstance(v, type) and issubclass(v, Warning)}
    return frozenset(names)


def noise(text: str) -> str | None:
    """The kind of console noise in ``text`` (a third-party warning such as numpy's
    RuntimeWarning, a native solver's log), or None."""
    ours = _our_warnings()
    for pattern, what in _NOISE:
        for match in pattern.finditer(text):
            if what == "a Python warning" and match.group(0)[:-2] in ours:
                continue
            line = text[max(0, text.rfind("\n", 0, match.start()) + 1):].split("\n", 1)[0]
            return f"{what}: {line[:160]!r}"
    return None


def _serve(kind: str) -> tuple[socket.socket, int]:
    """A loopback TCP server that is not Dask: ``silent`` or sending a ``banner``; it lives until closed."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(16)
    conns: list[socket.socket] = []

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                break
            conns.append(conn)
            if kind == "banner":
                try:
                    conn.sendall(b"SSH-2.0-OpenSSH_9.2p1 Debian-2\r\n" * 8)
                except OSError:
                    pass
        for c in conns:
            c.close()

    threading.Thread(target=serve, daemon=True).start()
    return server, server.getsockname()[1]


def _limits() -> None:  # in the child, before exec: a runaway case cannot take the shared machine down
    gib = 1 << 30
    resource.setrlimit(resource.RLIMIT_AS, (8 * gib, 8 * gib))


def run_case(case: Case, base: Path) -> Run:
    """Run ``case`` in a fresh process under ``base`` and return what it did."""
    work = Path(tempfile.mkdtemp(prefix=re.sub(r"[^\w.-]", "_", case.id)[:60] + "-", dir=base))
    server = None
    port = 0
    if case.server:
        server, port = _serve(case.server)

    def fill(text: str) -> str:
        return text.replace("{work}", str(work)).replace("{root}", str(ROOT)).replace("{port}", str(port))

    for name, content in case.files.items():
        path = work / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, str):
            path.write_text(fill(content), encoding="utf-8")
        else:
            path.write_bytes(content)
    if case.prepare is not None:
        case.prepare(work)
    if case.argv is not None:
        cmd = [sys.executable, "-m", "onnverify", *(fill(a) for a in case.argv)]
    else:
        (work / "case.py").write_text(fill(case.code or ""), encoding="utf-8")
        (work / "probe.py").write_text(PROBE, encoding="utf-8")
        cmd = [sys.executable, str(work / "probe.py"), str(work / "case.py")]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MKL_NUM_THREADS": "1", "COLUMNS": "200", "PYTHONWARNINGS": "default",
           "TMPDIR": str(work / "tmp"), **case.env}
    (work / "tmp").mkdir(exist_ok=True)
    env.pop("PYTHONHASHSEED", None)
    start = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=work, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, start_new_session=True, preexec_fn=_limits)
    timed_out = False
    try:
        out, err = proc.communicate(timeout=case.timeout_s)
    except subprocess.TimeoutExpired:
        timed_out = True
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        out, err = proc.communicate()
    finally:
        try:  # whatever the case left behind in its group (pool workers, writers it spawned)
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        if server is not None:
            server.close()
    elapsed = time.monotonic() - start
    stdout, stderr = out.decode("utf-8", "replace"), err.decode("utf-8", "replace")
    result = None
    for line in stdout.splitlines():
        if line.startswith("@@RESULT "):
            try:
                result = json.loads(line[len("@@RESULT "):])
            except ValueError:
                result = None
    stdout = "\n".join(line for line in stdout.splitlines() if not line.startswith("@@RESULT "))
    return Run(proc.returncode, stdout, stderr, elapsed, timed_out, work, result)


def classify(case: Case, run: Run) -> tuple[Outcome, str]:
    """The case's outcome: HUNG and TRACEBACK first (whatever the checker says), then the checker,
    then NOISY for a pass with a warning or solver log on the console."""
    if run.timed_out:
        return Outcome.HUNG, f"no answer within {case.timeout_s:g} s"
    if "Traceback (most recent call last)" in run.out:
        tail = run.out[run.out.rfind("Traceback"):].strip().splitlines()
        return Outcome.TRACEBACK, tail[-1][:300] if tail else "Traceback"
    err = run.error
    if err is not None and not err.get("ours") and err.get("type") not in ("KeyboardInterrupt", "SystemExit"):
        return Outcome.TRACEBACK, f"{err['module']}.{err['type']}: {err['message'][:300]}"
    try:
        outcome, detail = case.check(run)
    except Exception as exc:  # noqa: BLE001 - a checker bug must show as a failed case, not stop the corpus
        return Outcome.UNCLEAR, f"checker failed: {type(exc).__name__}: {exc}"
    if outcome is Outcome.OK:
        what = noise(run.out)
        if what:
            return Outcome.NOISY, what
    return outcome, detail
