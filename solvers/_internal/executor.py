"""Running one picklable function over many inputs: serially, on a process pool, or on Dask.

The engine behind :func:`onnverify.campaign.map_tasks` and :func:`solvers.compare`; it lives in
:mod:`solvers` so that :mod:`solvers` imports nothing from :mod:`onnverify` (the layers of
DESIGN.md). Each caller says which exception classes it raises (:class:`TaskErrors`), so
``onnverify.campaign.map_tasks`` keeps raising :mod:`onnverify.errors` (whose
``SchedulerError``/``TaskFailedError`` subclass the :mod:`solvers.errors` ones).
"""

from __future__ import annotations

import concurrent.futures
import os
import re
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, TypeVar

from solvers.errors import InvalidOptionError, SchedulerError, TaskFailedError

__all__ = ["DEFAULT_CONNECT_TIMEOUT_S", "TaskErrors", "default_workers", "die_with_parent", "run_tasks"]


@dataclass(frozen=True)
class TaskErrors:
    """The exception classes :func:`run_tasks` raises: a bad argument, an unusable scheduler, a
    task that raised (constructed as ``task_failed(index, item, error)``)."""

    invalid: type[Exception] = InvalidOptionError
    scheduler: type[Exception] = SchedulerError
    task_failed: type[Exception] = TaskFailedError


T = TypeVar("T")
R = TypeVar("R")

#: How long :func:`run_tasks` waits for a Dask scheduler before raising ``SchedulerError``.
DEFAULT_CONNECT_TIMEOUT_S = 10.0

# host is a name, an IPv4 address, or a bracketed IPv6 address; the port is mandatory so that
# a typo like "tcp://host" fails here instead of after a connection timeout.
_ADDRESS = re.compile(r"^(tcp|tls)://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(\d{1,5})$")


def default_workers() -> int:
    """The number of CPU cores this process may run on (its affinity mask where known)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS and Windows have no affinity mask
        return max(1, os.cpu_count() or 1)


def _check_address(scheduler: Any, errors: TaskErrors) -> str:
    match = _ADDRESS.match(scheduler) if isinstance(scheduler, str) else None
    if match is None:
        raise errors.scheduler(
            f"scheduler={scheduler!r}: expected an address 'tcp://HOST:PORT' (or 'tls://HOST:PORT')",
            field="scheduler",
            address=scheduler,
        )
    port = int(match.group(3))
    if not 0 < port < 65536:
        raise errors.scheduler(
            f"scheduler={scheduler!r}: expected a port in 1..65535, got {port}",
            field="scheduler",
            address=scheduler,
        )
    return scheduler


@contextmanager
def _progress(description: str | None, total: int) -> Iterator[Callable[[], None]]:
    """Yield ``advance()``; draws a rich progress bar on stderr when it is a terminal."""
    if description is None:
        yield lambda: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    bar = Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=console,
        disable=not console.is_terminal,
        transient=False,
    )
    with bar:
        task = bar.add_task(description, total=total)
        yield lambda: bar.advance(task)


def _run_serial(fn: Callable[[T], R], items: Sequence[T], advance: Callable[[], None],
                errors: TaskErrors) -> list[R]:
    results = []
    for index, item in enumerate(items):
        try:
            results.append(fn(item))
        except Exception as err:
            raise errors.task_failed(index, item, err) from err
        advance()
    return results


def die_with_parent() -> None:
    """Pool-worker initializer: on Linux, ask the kernel to SIGKILL this worker when the process
    that started it dies (PR_SET_PDEATHSIG), so a killed ``onnverify`` leaves no orphan workers
    holding its pipes open. Elsewhere the executor's own shutdown is all there is."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes
    import signal

    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
    except OSError:
        return
    if os.getppid() == 1:  # the parent died before prctl took effect
        os._exit(1)


def _run_pool(
    fn: Callable[[T], R], items: Sequence[T], workers: int, advance: Callable[[], None],
    errors: TaskErrors,
) -> list[R]:
    results: list[Any] = [None] * len(items)
    executor = concurrent.futures.ProcessPoolExecutor(max_workers=workers, initializer=die_with_parent)
    try:
        futures = {executor.submit(fn, item): index for index, item in enumerate(items)}
        pending = set(futures)
        while pending:
            done, pending = concurrent.futures.wait(
                pending, return_when=concurrent.futures.FIRST_EXCEPTION
            )
            # Report the failure of the earliest item so that the error does not depend on
            # which worker happened to finish first.
            failed = sorted((futures[f] for f in done if f.exception() is not None))
            if failed:
                index = failed[0]
                err = next(f for f in done if futures[f] == index).exception()
                raise errors.task_failed(index, items[index], err) from err
            for future in done:
                results[futures[future]] = future.result()
                advance()
    finally:
        executor.shutdown(wait=True, cancel_futures=True)
    return results


def _run_dask(fn: Callable[[T], R], items: Sequence[T], client: Any, advance: Callable[[], None],
              errors: TaskErrors) -> list[R]:
    from distributed import as_completed

    # pure=False: two equal items are still two tasks (a timing run must not be deduplicated).
    futures = client.map(fn, list(items), pure=False)
    index_of = {future.key: index for index, future in enumerate(futures)}
    try:
        for future in as_completed(futures, loop=client.loop):
            if future.status == "error":
                index = index_of[future.key]
                err = future.exception()
                raise errors.task_failed(index, items[index], err) from err
            advance()
        return client.gather(futures)
    finally:
        client.cancel([f for f in futures if not f.done()])


def _probe(scheduler: str, timeout_s: float, errors: TaskErrors) -> None:
    """A plain TCP connect to ``tcp://host:port`` within ``timeout_s`` (raises SchedulerError)."""
    import socket
    from urllib.parse import urlsplit

    parts = urlsplit(scheduler)
    if parts.scheme != "tcp" or parts.hostname is None or parts.port is None:
        return  # other transports: Client's own checks
    try:
        with socket.create_connection((parts.hostname, parts.port), timeout=timeout_s):
            pass
    except OSError as err:
        raise errors.scheduler(
            f"scheduler={scheduler!r}: could not connect within {timeout_s:g} s ({err}); "
            "check that `dask scheduler` runs there and that the port is reachable",
            field="scheduler", address=scheduler, timeout_s=timeout_s,
        ) from err


def _connect(scheduler: str, timeout_s: float, errors: TaskErrors) -> Any:
    try:
        from distributed import Client
    except ImportError as err:  # pragma: no cover - dask[distributed] is a dependency
        raise errors.scheduler(
            "scheduler= needs dask.distributed; install it with `pip install 'dask[distributed]'`",
            field="scheduler",
            address=scheduler,
        ) from err
    _probe(scheduler, timeout_s, errors)
    import threading

    box: dict[str, Any] = {}

    class _Client(Client):  # type: ignore[misc, valid-type]
        def __del__(self) -> None:
            # A Client whose handshake failed is closed again at garbage collection, and its close
            # times out against the same server: Python would print that traceback at exit.
            try:
                super().__del__()
            except Exception:  # noqa: BLE001 - nothing to report: the SchedulerError was raised
                pass

    def connect() -> None:
        try:
            box["client"] = _Client(scheduler, timeout=timeout_s, set_as_default=False)
        except BaseException as err:  # noqa: BLE001 - handed to the caller below
            box["error"] = err

    # A server that accepts the connection but is not a Dask scheduler can stall the handshake
    # past Client's own timeout; the wait here is bounded whatever the server does.
    thread = threading.Thread(target=connect, name="onnverify-dask-connect", daemon=True)
    thread.start()
    thread.join(timeout_s + 5.0)
    if thread.is_alive():
        raise errors.scheduler(
            f"scheduler={scheduler!r}: no Dask handshake within {timeout_s:g} s; the server there accepts "
            "connections but does not answer as a Dask scheduler",
            field="scheduler", address=scheduler, timeout_s=timeout_s,
        )
    err = box.get("error")
    if err is None:
        return box["client"]
    if isinstance(err, (MemoryError, ValueError, TypeError, EOFError)) or type(err).__name__ in ("CommClosedError",):
        # e.g. a banner read as a message length ("Unable to allocate 2.82 EiB")
        raise errors.scheduler(
            f"scheduler={scheduler!r}: the server there does not speak the Dask protocol ({type(err).__name__}: "
            f"{str(err)[:120]})", field="scheduler", address=scheduler, timeout_s=timeout_s,
        ) from err
    if not isinstance(err, (OSError, TimeoutError)):
        raise err
    raise errors.scheduler(
        f"scheduler={scheduler!r}: could not connect within {timeout_s:g} s ({err}); "
        "check that `dask scheduler` runs there and that the port is reachable",
        field="scheduler",
        address=scheduler,
        timeout_s=timeout_s,
    ) from err


def run_tasks(
    fn: Callable[[T], R],
    items: Iterable[T],
    *,
    scheduler: str | None = None,
    client: Any = None,
    max_workers: int | None = None,
    progress: str | None = None,
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S,
    errors: TaskErrors | None = None,
) -> list[R]:
    """``[fn(item) for item in items]``, serially, on a process pool or on Dask (the engine of
    :func:`onnverify.campaign.map_tasks` and :func:`solvers.compare`, which document the
    arguments); ``errors`` says which classes it raises (default: :mod:`solvers.errors`'s)."""
    errors = errors or TaskErrors()
    if not callable(fn):
        raise errors.invalid(f"fn: expected a callable, got {type(fn).__name__}", field="fn")
    if max_workers is not None and (
        isinstance(max_workers, bool) or not isinstance(max_workers, int) or max_workers < 1
    ):
        raise errors.invalid(
            f"max_workers={max_workers!r}: expected a positive integer or None", field="max_workers"
        )
    if client is not None and scheduler is not None:
        raise errors.invalid(
            "client= and scheduler= are both given: pass one (a Client already knows its scheduler)",
            field="scheduler",
        )
    if not (isinstance(connect_timeout_s, (int, float)) and connect_timeout_s > 0):
        raise errors.invalid(
            f"connect_timeout_s={connect_timeout_s!r}: expected a positive number of seconds",
            field="connect_timeout_s",
        )
    items = list(items)
    if scheduler is not None:
        _check_address(scheduler, errors)
    with _progress(progress, len(items)) as advance:
        if scheduler is not None:
            own_client = _connect(scheduler, float(connect_timeout_s), errors)
            try:
                return _run_dask(fn, items, own_client, advance, errors)
            finally:
                own_client.close()
        if client is not None:
            return _run_dask(fn, items, client, advance, errors)
        workers = default_workers() if max_workers is None else max_workers
        workers = min(workers, len(items))
        if workers <= 1:
            return _run_serial(fn, items, advance, errors)
        return _run_pool(fn, items, workers, advance, errors)
