"""A hard time limit for backends that have no native one (ProxQP, the casadi plugins...).

Such a backend cannot be stopped from inside its own ``solve``: on a Maros-Meszaros problem
ProxQP ran for over 15 minutes in one call (issue 14). A comparison therefore runs each of its
solves in a :class:`SolveWorker`, a child process killed at the limit (SIGTERM, then SIGKILL
after a short grace), as qpbenchmark does; the run comes back as an :class:`Answer` with
status ``time_limit`` and the elapsed time.

The common path stays cheap: one worker per backend is reused for every solve of a
comparison (a ``fork`` context on Linux, ``spawn`` elsewhere), talking over one pipe, and a
QP is pickled and sent once, then named by a token for each repeat and tier. Workers die with
their parent (:func:`solvers._internal.executor.die_with_parent`) and are daemonic, so a normal exit
of the parent terminates them too.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import pickle
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from solvers._internal.compare_records import Answer
from solvers.errors import SolverError
from solvers.problem import QP
from solvers.solution import Status
from solvers.tolerance import Tolerance

__all__ = ["GRACE_S", "SolveWorker", "solve_with_hard_limit", "worker_scope", "shutdown_workers"]

#: Seconds between SIGTERM and SIGKILL of a worker past its limit.
GRACE_S = 0.5


def _context() -> Any:
    method = "fork" if sys.platform.startswith("linux") else "spawn"
    return multiprocessing.get_context(method)


def _worker_main(conn: Any, blas_threads: int | None) -> None:
    from solvers._internal.executor import die_with_parent

    die_with_parent()
    import solvers.interface

    solvers.interface._IN_PROCESS.set(True)  # this process is the worker: solve here

    limiter = None
    if blas_threads is not None:
        from solvers._internal.compare_run import _blas_controller

        controller = _blas_controller()
        if controller is not None:
            limiter = controller.limit(limits=blas_threads, user_api="blas")
    qps: dict[int, QP] = {}
    while True:
        try:
            message = conn.recv_bytes()
        except (EOFError, OSError):
            return
        kind, token, payload = pickle.loads(message)
        if kind == "qp":
            qps.clear()  # one problem at a time: the previous one is done
            qps[token] = pickle.loads(payload)
            continue
        backend, tol, limit = payload  # limit: the native one (None: the kill enforces it)
        try:
            start = time.perf_counter()
            solution = solvers.interface.solve(qps[token], backend, tolerance=tol,
                                               time_limit_s=limit)
            # The span's check phase measured here, where the call ran (not the pipe).
            check_s = max(0.0, time.perf_counter() - start - solution.setup_time_s
                          - solution.solve_time_s)
            answer = Answer.from_solution(solution, keep_residuals=True)
            reply = ("ok", dataclasses.replace(answer, check_time_s=check_s))
        except Exception as err:  # noqa: BLE001 - sent back and raised in the parent
            # By name and text: the errors of solvers.errors do not survive pickling.
            reply = ("err", (isinstance(err, SolverError), type(err).__name__, str(err)))
        data = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
        try:
            conn.send_bytes(data)
        except (BrokenPipeError, OSError):
            return
    del limiter  # pragma: no cover


def _rebuilt(is_solver_error: bool, name: str, message: str) -> Exception:
    # An error of the same name and text (what a comparison row records), and of the same
    # family: a SolverError stays one, so that compare records it instead of raising.
    base = SolverError if is_solver_error else RuntimeError
    return type(name, (base,), {"__module__": "solvers._internal.timelimit"})(message)


class SolveWorker:
    """One child process that solves QPs with one backend, killed if it passes a limit."""

    def __init__(self, blas_threads: int | None = 1) -> None:
        ctx = _context()
        self._conn, child = ctx.Pipe(duplex=True)
        self._proc = ctx.Process(target=_worker_main, args=(child, blas_threads), daemon=True,
                                 name="onnverify-solve-worker")
        self._proc.start()
        child.close()
        self._qp_id: int | None = None
        self._token = 0

    @property
    def pid(self) -> int | None:
        return self._proc.pid

    def alive(self) -> bool:
        return self._proc.is_alive()

    def solve(self, qp: QP, backend: str, tol: Tolerance,
              time_limit_s: float, *, native_limit: bool = False) -> Answer | None:
        """The answer, or ``None`` when the worker was killed at ``time_limit_s``
        (``native_limit``: the backend also gets the limit natively, and the kill waits a short
        grace after it, so a backend that stops by itself returns its own TIME_LIMIT)."""
        if self._qp_id != id(qp):
            self._token += 1
            blob = pickle.dumps(qp, protocol=pickle.HIGHEST_PROTOCOL)
            self._conn.send_bytes(pickle.dumps(("qp", self._token, blob)))
            self._qp_id = id(qp)
        native = time_limit_s if native_limit else None
        self._conn.send_bytes(pickle.dumps(("solve", self._token, (backend, tol, native))))
        # the grace lets a native limit fire first (the backend's own TIME_LIMIT, with its iterate)
        wait_s = time_limit_s + min(1.0, max(0.25, 0.1 * time_limit_s)) if native_limit else time_limit_s
        if not self._conn.poll(wait_s):
            self.kill()
            return None
        try:
            kind, value = pickle.loads(self._conn.recv_bytes())
        except (EOFError, OSError) as err:
            self.kill()
            raise RuntimeError(f"the {backend} worker process died: {err}") from err
        if kind == "err":
            raise _rebuilt(*value)
        return value

    def kill(self) -> None:
        """SIGTERM, SIGKILL after :data:`GRACE_S`, and reap: no process is left behind."""
        proc = self._proc
        if proc.is_alive():
            proc.terminate()
            proc.join(GRACE_S)
            if proc.is_alive():
                proc.kill()
        proc.join()
        self._conn.close()

    def close(self) -> None:
        """Ask the worker to exit (it sees the pipe close), then make sure of it."""
        try:
            self._conn.close()
        except OSError:
            pass
        self._proc.join(GRACE_S)
        if self._proc.is_alive():
            self.kill()
        else:
            self._proc.join()


_WORKERS: dict[str, SolveWorker] = {}


def shutdown_workers() -> None:
    """Close every cached worker of this process."""
    while _WORKERS:
        _, worker = _WORKERS.popitem()
        worker.close()


@contextmanager
def worker_scope() -> Iterator[None]:
    """Workers started inside are reused inside and closed at the end (one batch)."""
    try:
        yield
    finally:
        shutdown_workers()


def _can_fork_children() -> bool:
    # A daemonic process (a Dask or multiprocessing.Pool worker) may not start children.
    return not multiprocessing.current_process().daemon


def solve_with_hard_limit(qp: QP, backend: str, tol: Tolerance,
                          time_limit_s: float, *, native_limit: bool = False) -> Answer | None:
    """Solve in this backend's cached worker; ``None`` when no worker can be started here
    (the caller then solves in-process). A solve killed at the limit is a ``time_limit``
    Answer whose solve time is the elapsed time."""
    if not _can_fork_children():
        return None
    worker = _WORKERS.get(backend)
    if worker is None or not worker.alive():
        # A forked worker inherits the caller's BLAS thread limit; a spawned one gets 1.
        worker = _WORKERS[backend] = SolveWorker(None if _context().get_start_method() == "fork"
                                                 else 1)
    start = time.perf_counter()
    try:
        answer = worker.solve(qp, backend, tol, time_limit_s, native_limit=native_limit)
    except BaseException:
        if not worker.alive():
            _WORKERS.pop(backend, None)
        raise
    if answer is not None:
        return answer
    _WORKERS.pop(backend, None)
    elapsed = max(time.perf_counter() - start, math.nextafter(time_limit_s, math.inf))
    return Answer(x=None, found=False, native_status="killed at the time limit",
                  setup_time_s=0.0, solve_time_s=elapsed, status=Status.TIME_LIMIT.value)


# ---------------------------------------------------------------------------------------------
# Benchmark note: ``python -m solvers._internal.timelimit [backend ...]``


def _bench_qp(n: int) -> QP:
    import numpy as np

    rng = np.random.default_rng(n)
    m = n // 4
    M = rng.standard_normal((n, n))
    return QP(M @ M.T / n + np.eye(n), rng.standard_normal(n), rng.standard_normal((m, n)),
              rng.standard_normal(m), G=rng.standard_normal((m, n)), h=np.ones(m))


def bench(backends: list[str], sizes: tuple[int, ...] = (20, 100),
          solves: int = 30) -> list[dict[str, Any]]:
    """Median wall time of one solve in-process and in a reused worker, same QP, same run.

    The worker's time includes the pipe round trip and unpickling the Answer; the QP is sent
    once per problem (as in a comparison). ``start_s`` is the cost of starting a worker.
    """
    import statistics

    import solvers.interface
    from solvers.tolerance import resolve_tolerance

    tol = resolve_tolerance("default")
    rows = []
    for backend in backends:
        for n in sizes:
            qp = _bench_qp(n)
            t0 = time.perf_counter()
            worker = SolveWorker(1)
            start_s = time.perf_counter() - t0
            try:
                worker.solve(qp, backend, tol, 600.0)  # warm-up (and the one QP transfer)
                solvers.interface.solve(qp, backend, tolerance=tol)
                inproc, inworker = [], []
                for _ in range(solves):  # interleaved, so that drift hits both alike
                    t = time.perf_counter()
                    solvers.interface.solve(qp, backend, tolerance=tol)
                    inproc.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    worker.solve(qp, backend, tol, 600.0)
                    inworker.append(time.perf_counter() - t)
            finally:
                worker.close()
            a, b = statistics.median(inproc), statistics.median(inworker)
            rows.append({"backend": backend, "n": n, "in_process_s": a, "worker_s": b,
                         "ratio": b / a, "overhead_s": b - a, "start_s": start_s})
    return rows


def main(argv: list[str] | None = None) -> int:
    from solvers._internal.compare_run import _blas_controller

    names = list(sys.argv[1:] if argv is None else argv) or ["proxsuite", "casadi:qrqp"]
    controller = _blas_controller()
    limit = controller.limit(limits=1, user_api="blas") if controller is not None else None
    try:
        rows = bench(names)
    finally:
        if limit is not None:
            limit.unregister()
    print(f"{'backend':<16}{'n':>5}{'in-process':>13}{'worker':>13}{'ratio':>8}"
          f"{'overhead':>11}{'start':>10}")
    for r in rows:
        print(f"{r['backend']:<16}{r['n']:>5}{r['in_process_s'] * 1e3:>11.3f}ms"
              f"{r['worker_s'] * 1e3:>11.3f}ms{r['ratio']:>8.2f}{r['overhead_s'] * 1e6:>9.0f}us"
              f"{r['start_s'] * 1e3:>8.1f}ms")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
