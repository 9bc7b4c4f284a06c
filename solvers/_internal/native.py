"""Calling into a backend's own code: its exceptions become ``BackendFailed``, chained."""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from typing import Any, Callable, Iterator, TypeVar

from solvers.errors import BackendFailed, SolverError

__all__ = ["native_call", "silenced_fds"]

T = TypeVar("T")


def native_call(backend: str, fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``fn(*args, **kwargs)``; any non-:class:`SolverError` exception is re-raised as
    :class:`BackendFailed` with the native exception as its cause."""
    try:
        return fn(*args, **kwargs)
    except SolverError:
        raise
    except Exception as err:  # noqa: BLE001 - wrapped and chained, never swallowed
        raise BackendFailed(backend, err) from err


@contextmanager
def silenced_fds() -> Iterator[None]:
    """Redirect the process's stdout/stderr file descriptors to /dev/null.

    C/C++ solvers (casadi's plugins) print with ``printf``, which ``contextlib.redirect_stdout``
    does not catch; only redirecting the descriptors does.
    """
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = [os.dup(1), os.dup(2)]
        devnull = os.open(os.devnull, os.O_WRONLY)
    except (OSError, ValueError, AttributeError):
        # no usable descriptors 1/2 (a daemon, a closed stream): nothing to silence
        yield
        return
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except (OSError, ValueError, AttributeError):
            pass
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)
