"""compare() enforces the time limit of a backend without a native one: its solves run in a
worker process killed at the limit (issue 14), and come back as ``time_limit`` rows."""

from __future__ import annotations

import dataclasses
import multiprocessing
import os
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest

import solvers
import solvers._internal.compare_run as compare_run
from solvers import registry
from solvers._internal import timelimit
from solvers.comparison import Comparison, compare
from solvers.registry import BackendSpec, Capabilities

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="the fake backends reach the worker by fork")

_CAPS = dict(inequalities=False, bounds=False, warm_start=False, sparse=True, duals=True,
             infeasibility_detection=False, rank_deficient_equalities=True)


def _qp() -> solvers.QP:
    rng = np.random.default_rng(0)
    n, m = 6, 2
    M = rng.standard_normal((n, n))
    return solvers.QP(M @ M.T + np.eye(n), rng.standard_normal(n), rng.standard_normal((m, n)),
                      rng.standard_normal(m))


@pytest.fixture
def fakes(monkeypatch, tmp_path):
    """Registers ``fake:sleepy`` (sleeps 60 s, writes its pid first) and ``fake:fast`` (the
    direct solve), neither with a native time limit, in a module that forked workers inherit."""
    from solvers import direct

    pid_file = tmp_path / "sleepy.pid"
    module = types.ModuleType("_onnverify_fake_backends")

    def solve_qp(qp, spec, *, tolerance, warm_start, max_iter, time_limit_s, options):
        assert time_limit_s is None  # no native limit: never passed one
        if spec.variant == "sleepy":
            pid_file.write_text(str(os.getpid()))
            time.sleep(60)
        solution = direct.solve_qp(qp, spec, tolerance=tolerance, warm_start=None,
                                   max_iter=None, time_limit_s=None, options={})
        return dataclasses.replace(solution, backend=spec.name)

    module.solve_qp = solve_qp
    monkeypatch.setitem(sys.modules, module.__name__, module)
    for variant in ("sleepy", "fast"):
        name = f"fake:{variant}"
        spec = BackendSpec(name, module.__name__, None, None, variant,
                           Capabilities(time_limit=False, **_CAPS), f"test backend {variant}")
        monkeypatch.setitem(registry._REGISTRY, name, spec)
    compare_run._registered.cache_clear()
    yield pid_file
    compare_run._registered.cache_clear()


def _key(run) -> tuple:
    # NaN (no point, no residual) compares equal to itself here.
    return tuple("nan" if isinstance(v, float) and v != v else v
                 for v in dataclasses.astuple(run))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def test_a_backend_without_native_limit_is_killed_at_the_limit(fakes: Path, tmp_path: Path):
    limit = 1.0
    start = time.perf_counter()
    result = compare({"p": _qp()}, backends=["fake:sleepy", "fake:fast"], repeats=2,
                     time_limit_s=limit)
    elapsed = time.perf_counter() - start
    assert elapsed < limit + 5.0  # not the 60 s of the sleep
    sleepy, fast = result.runs
    assert sleepy.status == "time_limit" and not sleepy.success and not sleepy.found
    assert limit < sleepy.time_s < limit + 5.0
    assert fast.status == "optimal", fast
    assert fast.success and fast.primal_residual < 1e-9
    # The worker that slept was killed and reaped; the fast one was closed with the batch.
    pid = int(fakes.read_text())
    assert pid != os.getpid() and not _alive(pid)
    assert multiprocessing.active_children() == []
    assert timelimit._WORKERS == {}
    # The rows survive the CSV round trip, time_limit included.
    back = Comparison.from_csv(result.to_csv(tmp_path / "runs.csv"), time_limit_s=limit)
    assert [_key(r) for r in back.runs] == [_key(r) for r in result.runs]
    summary = {s.backend: s for s in back.summary()}
    assert summary["fake:sleepy"].success_rate == 0.0
    assert summary["fake:fast"].success_rate == 1.0


def test_the_worker_is_reused_across_problems_repeats_and_tiers(fakes: Path, monkeypatch):
    started = []
    real_init = timelimit.SolveWorker.__init__

    def counting_init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        started.append(self.pid)

    monkeypatch.setattr(timelimit.SolveWorker, "__init__", counting_init)
    problems = {"a": _qp(), "b": _qp()}
    result = compare(problems, backends=["fake:fast", "direct"], tolerance=["low", "high"],
                     repeats=3)
    assert all(r.success for r in result.runs)
    assert len(started) == 1  # one worker per backend for the whole batch; direct in-process
    assert multiprocessing.active_children() == []


def test_errors_in_the_worker_become_rows(fakes: Path):
    # fake:fast cannot take inequalities: UnsupportedProblem raised in the worker, recorded.
    qp = solvers.QP(np.eye(3), np.ones(3), G=np.ones((1, 3)), h=[0.5])
    (row,) = compare({"q": qp}, backends=["fake:fast"]).runs
    assert row.status == "unsupported" and not row.success
    assert row.message.startswith("UnsupportedProblem:")


def test_a_native_limit_backend_runs_in_the_worker_with_its_native_limit_passed_on(monkeypatch):
    # OSQP's own limit leaves its setup out (a 49 s KKT factorization under a 1 s limit), so it
    # too runs in the killable worker; the native limit is passed on (native_limit=True). When no
    # worker can start (None), the solve falls back to this process, natively limited.
    called = []
    monkeypatch.setattr(timelimit, "solve_with_hard_limit",
                        lambda *a, **k: called.append((a[1], k.get("native_limit"))) or None)
    monkeypatch.setattr(compare_run, "solve_with_hard_limit", timelimit.solve_with_hard_limit)
    spec = registry.get_backend("osqp")
    assert spec.capabilities.time_limit
    if registry.is_installed("osqp"):
        (row,) = compare({"p": _qp()}, backends=["osqp"]).runs
        assert row.success
        assert called and all(c == ("osqp", True) for c in called)


def test_solve_bounds_a_native_limit_backend_whose_setup_is_slow():
    import numpy as np
    import scipy.sparse as sp

    import solvers

    n = 1200
    M = sp.random(n, n, density=0.3, random_state=0)
    qp = solvers.QP(P=(M @ M.T + 1e-6 * sp.eye(n)).tocsc(), q=np.ones(n),
                    G=sp.vstack([sp.eye(n), -sp.eye(n)]).tocsc(), h=np.ones(2 * n))
    sol = solvers.solve(qp, "osqp", time_limit_s=0.05)  # OSQP's setup alone takes seconds here
    assert sol.status is solvers.Status.TIME_LIMIT


def test_solve_bounds_a_backend_without_a_native_time_limit():
    # ProxQP dense on data of size 1e50 ran for minutes inside one solve (reliability issue):
    # solve(..., time_limit_s=) now runs it in a worker process killed at the limit
    import numpy as np

    import solvers

    qp = solvers.QP(P=np.eye(2), q=[1e50, -1e50], G=[[1.0, 1.0]], h=[1e50])
    sol = solvers.solve(qp, "proxsuite:dense", time_limit_s=1.0)
    assert sol.status is not solvers.Status.OPTIMAL or sol.is_accurate()
    assert sol.status in (solvers.Status.TIME_LIMIT, solvers.Status.MAX_ITER, solvers.Status.OPTIMAL,
                          solvers.Status.INACCURATE, solvers.Status.ERROR)
    infeasible = solvers.QP(P=np.eye(2), q=[1.0, -1.0], G=[[1.0, 1.0], [-1.0, -1.0]], h=[1.0, -2.0])
    assert solvers.solve(infeasible, "proxsuite", time_limit_s=30.0).status is solvers.Status.PRIMAL_INFEASIBLE
    small = solvers.QP(P=np.eye(2), q=[1.0, -1.0], G=[[1.0, 1.0]], h=[1.0])
    ok = solvers.solve(small, "proxsuite:dense", time_limit_s=30.0)
    assert ok.status == solvers.Status.OPTIMAL
    assert np.allclose(ok.x, [-1.0, 1.0], atol=1e-6)
