"""Unbounded work: delays and gains far outside any physical range, huge state dimensions and
scenes under a memory budget, servers that are not Dask schedulers, and a backend that never
returns. Truth for each: an answer (or a named error) well inside the case's limit, with no
allocation beyond the budget (each case runs under an 8 GiB address-space limit, so an unbounded
allocation shows as MemoryError, a traceback).
"""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

from benchmarks.reliability.checks import cli_error, either, named_error, value
from benchmarks.reliability.harness import ROOT, Case, Outcome, Run

SERVO = ROOT / "examples/designs/servo_delay.json"
TABLETOP = str(ROOT / "examples/scenes/tabletop.json")


def _answered(run: Run) -> tuple[Outcome, str]:
    """Any exit 0/1 (a verdict) or 2 (a named error) is an answer; the classifier already caught
    tracebacks and the limit."""
    if run.rc in (0, 1):
        return Outcome.OK, f"answered in {run.elapsed_s:.1f} s (exit {run.rc})"
    if run.rc == 2 and "error:" in run.stderr:
        return Outcome.OK, run.stderr.strip().splitlines()[-1][:160]
    return Outcome.UNCLEAR, f"exit {run.rc}: {run.stderr.strip()[-300:]!r}"


def _design(**changes) -> str:
    doc = json.loads(SERVO.read_text())
    for key, val in changes.items():
        if key == "gain":
            doc["controller"]["num"] = [c * val for c in doc["controller"]["num"]]
        else:
            doc[key] = val
    return json.dumps(doc)


def _design_cases() -> list[Case]:
    out = []
    variants = {
        "delay-1e9": dict(delay_s=1e9), "delay-1e300": dict(delay_s=1e300), "delay-1e-300": dict(delay_s=1e-300),
        "gain-1e12": dict(gain=1e12), "gain-1e300": dict(gain=1e300), "gain-1e-12": dict(gain=1e-12),
        "delay-1e9-gain-1e12": dict(delay_s=1e9, gain=1e12),
    }
    for name, changes in variants.items():
        out.append(Case(id=f"unbounded/design/{name}/certify", klass="unbounded", title=f"certify --design ({name})",
                        truth="verdicts or a named error within 120 s", check=_answered,
                        argv=["certify", "--design", "d.json", "--no-progress", "--workers", "1", "--report", "{work}/rep"],
                        files={"d.json": _design(**changes)}, timeout_s=120))
        out.append(Case(id=f"unbounded/design/{name}/analyze", klass="unbounded", title=f"analyze_loop ({name})",
                        truth="an analysis or a named error within 60 s",
                        check=value(lambda v: None, errors_ok=("*",)),
                        code=textwrap.dedent("""
                            from onnverify.ortsf import LoopDesign, analyze_loop
                            a = analyze_loop(LoopDesign.from_file("d.json"))
                            result = {"analysed": True}
                        """), files={"d.json": _design(**changes)}, timeout_s=60))
    for name, changes in {"delay-negative": dict(delay_s=-1.0), "delay-inf-string": dict(delay_s="inf")}.items():
        out.append(Case(id=f"unbounded/design/{name}", klass="unbounded", title=f"design with {name}",
                        truth="a named error naming delay_s", check=named_error("delay_s"),
                        code="from onnverify.ortsf import LoopDesign\nLoopDesign.from_file('d.json')\n",
                        files={"d.json": _design(**changes)}))
    return out


def _chain_scene(n: int, *, state_dim: int = 1) -> str:
    nodes = ",".join(f'{{"id":"n{i}"}}' for i in range(n))
    edges = ",".join(f'{{"source":"n{i}","target":"n{i + 1}"}}' for i in range(n - 1))
    return f'{{"format":"onnverify-scene","version":1,"name":"chain{n}","state_dim":{state_dim},"nodes":[{nodes}],"edges":[{edges}]}}'


def _memory_cases(*, full: bool = True) -> list[Case]:
    out = []
    doc = json.loads(Path(TABLETOP).read_text())
    out.append(Case(id="unbounded/state-dim-1e5-float", klass="unbounded", title='"state_dim": 1e5 (a float)',
                    truth="a named error naming state_dim (or a budget refusal), no 74.5 GiB allocation",
                    check=named_error("state_dim"), code="from onnverify import Scene\nScene.from_file('s.json')\n",
                    files={"s.json": json.dumps({**doc, "state_dim": 1e5})}))
    many = {"format": "onnverify-scene", "version": 1, "state_dim": 100_000,
            "nodes": [{"id": f"n{i}"} for i in range(1000)], "edges": [{"source": "n0", "target": "n1"}]}
    for budget in ("1", "0.01"):
        out.append(Case(id=f"unbounded/state-dim-1e5/budget-{budget}", klass="unbounded",
                        title=f"1000 nodes x state_dim 100000 under ONNVERIFY_MAX_MEMORY_GB={budget}",
                        truth="OverBudgetError naming state_dim before allocating",
                        check=named_error("state_dim", types=("OverBudgetError",)),
                        code="from onnverify import Scene\nScene.from_file('s.json')\n",
                        files={"s.json": json.dumps(many)}, env={"ONNVERIFY_MAX_MEMORY_GB": budget}))
        out.append(Case(id=f"unbounded/state-dim-1e5/cli-{budget}", klass="unbounded",
                        title=f"certify a 1000 x 100000 scene with --max-memory-gb {budget}",
                        truth="exit 2 naming state_dim", check=cli_error("state_dim"),
                        argv=["certify", "s.json", "--max-memory-gb", budget, "--no-progress", "--report", "{work}/rep"],
                        files={"s.json": json.dumps(many)}, timeout_s=120))
    two = {"format": "onnverify-scene", "version": 1, "state_dim": 100_000,
           "nodes": [{"id": "a"}, {"id": "b"}], "edges": [{"source": "a", "target": "b"}]}
    for program in ("connection", "projection"):
        out.append(Case(id=f"unbounded/two-nodes-dim-1e5/solve-{program}", klass="unbounded",
                        title=f"solve --program {program} on 2 nodes with state_dim 100000",
                        truth="a result or a named (budget) error within 120 s, no unbounded allocation",
                        check=_answered, argv=["solve", "s.json", "--program", program], files={"s.json": json.dumps(two)},
                        timeout_s=120))
    sizes = (10**5, 10**6) if full else (10**5,)
    for n in sizes:
        def prepare(work: Path, _n: int = n) -> None:
            (work / "big.json").write_text(_chain_scene(_n))

        for budget in ("0.01", "0.2") if n < 10**6 else ("0.01",):
            out.append(Case(id=f"unbounded/huge-scene/{n}/certify-{budget}", klass="unbounded",
                            title=f"certify a {n}-node scene with --max-memory-gb {budget}",
                            truth="exit 2 (a budget error) or verdicts, never MemoryError; within 300 s",
                            check=either(cli_error("memory", rc=2), cli_error("GiB", rc=2), _answered),
                            argv=["certify", "big.json", "--max-memory-gb", budget, "--no-progress", "--workers", "1",
                                  "--report", "{work}/rep"], prepare=prepare, timeout_s=300))
        out.append(Case(id=f"unbounded/huge-scene/{n}/solve-projection", klass="unbounded",
                        title=f"solve --program projection on a {n}-node chain", truth="answered within 300 s",
                        check=_answered, argv=["solve", "big.json", "--program", "projection"], prepare=prepare,
                        timeout_s=300))
    big_name = {**doc, "name": "x" * (64 << 20)}
    out.append(Case(id="unbounded/64MiB-name", klass="unbounded", title="a scene file with a 64 MiB name",
                    truth="a named size error, or loaded, within 60 s", timeout_s=60,
                    check=named_error(accept_result=lambda v: bool(v)),
                    code="from onnverify import Scene\ns = Scene.from_file('s.json')\nresult = {'loaded': True}\n",
                    prepare=lambda work: (work / "s.json").write_text(json.dumps(big_name))))
    return out


def _scheduler_cases() -> list[Case]:
    out = []
    for kind in ("silent", "banner"):
        out.append(Case(id=f"unbounded/scheduler/{kind}/bench", klass="unbounded",
                        title=f"bench --scheduler to a {kind} non-Dask server, --connect-timeout-s 2",
                        truth="exit 2 naming the scheduler within 60 s (no 'Unable to allocate')",
                        check=cli_error("scheduler"), server=kind, timeout_s=60,
                        argv=["bench", "--backends", "direct", "--programs", "cpl", "--repeats", "1", "--scheduler",
                              "tcp://127.0.0.1:{port}", "--connect-timeout-s", "2", "--report", "{work}/bench"]))
        out.append(Case(id=f"unbounded/scheduler/{kind}/certify", klass="unbounded",
                        title=f"certify --scheduler to a {kind} non-Dask server",
                        truth="exit 2 naming the scheduler within 90 s", check=cli_error("scheduler"), server=kind,
                        timeout_s=90, argv=["certify", TABLETOP, "--claims", "FR.unit_weights", "--no-progress",
                                            "--scheduler", "tcp://127.0.0.1:{port}", "--report", "{work}/rep"]))
        out.append(Case(id=f"unbounded/scheduler/{kind}/map_tasks", klass="unbounded",
                        title=f"map_tasks(scheduler=...) to a {kind} non-Dask server, connect_timeout_s=2",
                        truth="SchedulerError naming the scheduler within 30 s", server=kind, timeout_s=30,
                        check=named_error("scheduler", types=("SchedulerError",)),
                        code="from onnverify.campaign import map_tasks\n"
                             "map_tasks(abs, [1, 2], scheduler='tcp://127.0.0.1:{port}', connect_timeout_s=2.0)\n"))
    for label, addr in (("closed-port", "tcp://127.0.0.1:9"), ("no-port", "tcp://127.0.0.1"), ("http", "http://example.invalid"),
                        ("port-99999", "tcp://127.0.0.1:99999"), ("empty", "")):
        out.append(Case(id=f"unbounded/scheduler/{label}/bench", klass="unbounded", title=f"bench --scheduler {addr!r}",
                        truth="exit 2 naming the scheduler within 60 s", check=cli_error("scheduler"), timeout_s=60,
                        argv=["bench", "--backends", "direct", "--programs", "cpl", "--repeats", "1", "--scheduler", addr,
                              "--connect-timeout-s", "2", "--report", "{work}/bench"]))
    out.append(Case(id="unbounded/scheduler/connect-timeout-negative", klass="unbounded",
                    title="bench --connect-timeout-s -1", truth="exit 2 naming --connect-timeout-s",
                    check=cli_error("connect"), argv=["bench", "--backends", "direct", "--scheduler", "tcp://127.0.0.1:9",
                                                      "--connect-timeout-s", "-1", "--report", "{work}/bench"]))
    return out


_SLEEPY = textwrap.dedent("""
    import dataclasses, multiprocessing, sys, time, types
    import numpy as np
    import solvers
    from solvers import registry, direct
    from solvers.registry import BackendSpec, Capabilities
    multiprocessing.set_start_method("fork", force=True)
    module = types.ModuleType("_reliability_sleepy")
    def solve_qp(qp, spec, *, tolerance, warm_start, max_iter, time_limit_s, options):
        time.sleep(600)   # a backend without a native time limit that never returns
    module.solve_qp = solve_qp
    sys.modules[module.__name__] = module
    caps = dict(inequalities=True, bounds=True, warm_start=False, sparse=True, duals=True,
                infeasibility_detection=False, rank_deficient_equalities=True)
    registry._REGISTRY["fake:sleepy"] = BackendSpec("fake:sleepy", module.__name__, None, None, "sleepy",
                                                   Capabilities(time_limit=False, **caps), "never returns")
    qp = solvers.QP(np.eye(3), np.ones(3))
""")


def _timelimit_cases() -> list[Case]:
    out = []
    for limit in (0.5, 2.0):
        code = _SLEEPY + textwrap.dedent(f"""
            from solvers.comparison import compare
            t = time.monotonic()
            res = compare({{"p": qp}}, backends=["fake:sleepy", "direct"], repeats=1, time_limit_s={limit})
            result = {{"elapsed": time.monotonic() - t, "status": [r.status for r in res.runs]}}
        """)
        out.append(Case(id=f"unbounded/time-limit/compare-{limit}s", klass="unbounded",
                        title=f"compare() with a backend that never returns, time_limit_s={limit}",
                        truth="a time_limit row for it and an optimal one for direct, within the limit + 30 s",
                        check=value(lambda v, _l=limit: None if v["status"][0] == "time_limit" and v["elapsed"] < _l + 30
                                    else f"status {v['status']} after {v['elapsed']:.1f} s"),
                        code=code, timeout_s=90))
    for backend in ("proxsuite", "casadi:proxqp", "casadi:qrqp", "osqp"):
        code = textwrap.dedent(f"""
            import time, numpy as np, scipy.sparse as sp, solvers
            rng = np.random.default_rng(0)
            n = 3000
            M = sp.random(n, n, density=0.01, random_state=1)
            P = (M @ M.T + 1e-6 * sp.identity(n)).tocsc()
            G = sp.random(2 * n, n, density=0.01, random_state=2).tocsc()
            qp = solvers.QP(P, rng.standard_normal(n), G=G, h=rng.standard_normal(2 * n))
            t = time.monotonic()
            sol = solvers.solve(qp, {backend!r}, tolerance="high", time_limit_s=1.0, max_iter=10**9)
            result = {{"elapsed": time.monotonic() - t, "status": sol.status.value}}
        """)
        out.append(Case(id=f"unbounded/time-limit/solve-{backend}", klass="unbounded",
                        title=f"solve(time_limit_s=1) of a hard n=3000 QP on {backend}",
                        truth="returns within 60 s (TIME_LIMIT, or any honest status), or a named error that the "
                              "backend cannot enforce a limit",
                        check=value(lambda v: None, errors_ok=("*",)), code=code, timeout_s=60))
    return out


def cases(*, full: bool = True) -> list[Case]:
    """This module's cases."""
    return _design_cases() + _memory_cases(full=full) + _scheduler_cases() + _timelimit_cases()
