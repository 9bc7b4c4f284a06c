"""Campaigns: one picklable function over many inputs, serially, on a process pool, or on Dask.

The sweeps behind ``onnverify bench``, ``certify`` over many scenes and phase-margin maps are
independent tasks. :func:`map_tasks` runs them where the caller says and hands back the
results in input order, so that what a campaign returns does not depend on where it ran:

* serially in this process when ``max_workers == 1`` or there is at most one item;
* on a local :class:`concurrent.futures.ProcessPoolExecutor` by default;
* on a Dask cluster when ``client=`` (a ``distributed.Client``) or ``scheduler="tcp://HOST:PORT"``
  is given. The task function must then be importable on the workers (an installed package).

No home-made distribution: the process pool and Dask do the scheduling. The engine is
:mod:`solvers`'s (``solvers._internal.executor``, shared with :func:`solvers.compare`, so that
:mod:`solvers` imports nothing from :mod:`onnverify`); here it raises :mod:`onnverify.errors`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any, TypeVar

from solvers._internal.executor import (
    DEFAULT_CONNECT_TIMEOUT_S,
    TaskErrors,
    default_workers,
    die_with_parent,
    run_tasks,
)

from onnverify.errors import InvalidValueError, SchedulerError, TaskFailedError

__all__ = [
    "DEFAULT_CONNECT_TIMEOUT_S",
    "default_workers",
    "die_with_parent",
    "map_tasks",
]

T = TypeVar("T")
R = TypeVar("R")

_ERRORS = TaskErrors(invalid=InvalidValueError, scheduler=SchedulerError, task_failed=TaskFailedError)


def map_tasks(
    fn: Callable[[T], R],
    items: Iterable[T],
    *,
    scheduler: str | None = None,
    client: Any = None,
    max_workers: int | None = None,
    progress: str | None = None,
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S,
) -> list[R]:
    """Return ``[fn(item) for item in items]``, computed where the caller says.

    Args:
        fn: a picklable top-level function of one argument; it must be deterministic for
            the results not to depend on the executor.
        items: the inputs (each picklable).
        scheduler: address ``"tcp://HOST:PORT"`` of a running Dask scheduler.
        client: a ``distributed.Client`` to run on (not closed here).
        max_workers: processes of the local pool (default: the usable CPU cores, at most
            ``len(items)``); ``1`` runs serially in this process. Ignored on Dask.
        progress: description for a progress bar on stderr (drawn only on a terminal);
            ``None`` for none.
        connect_timeout_s: how long to wait for ``scheduler`` before raising.

    Returns:
        The results, in the order of ``items``.

    Raises:
        onnverify.errors.TaskFailedError: a task raised; it names the item's index and value
            and chains the task's own exception.
        onnverify.errors.SchedulerError: ``scheduler`` is malformed or unreachable within
            ``connect_timeout_s``.
        onnverify.errors.InvalidValueError: ``fn`` is not callable, ``max_workers`` is not a
            positive integer, or both ``client`` and ``scheduler`` are given.
    """
    return run_tasks(fn, items, scheduler=scheduler, client=client, max_workers=max_workers,
                     progress=progress, connect_timeout_s=connect_timeout_s, errors=_ERRORS)
