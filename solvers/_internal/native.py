"""Calling into a backend's own code: its exceptions become ``BackendFailed``, chained."""

from __future__ import annotations

import os
import sys
import threading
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


_SILENCE_LOCK = threading.Lock()
_silence_depth = 0
_saved_fds: list[int] = []


@contextmanager
def silenced_fds() -> Iterator[None]:
    """Redirect the process's stdout/stderr file descriptors to /dev/null.

    C/C++ solvers (casadi's plugins, OSQP's polish message) print with ``printf``, which
    ``contextlib.redirect_stdout`` does not catch; only redirecting the descriptors does.
    Descriptors are process-wide, so concurrent solves in threads share one redirection
    (the first to enter installs it, the last to leave restores it); while any such solve
    runs, other threads' prints are silenced too.
    """
    global _silence_depth
    with _SILENCE_LOCK:
        if _silence_depth == 0:
            try:
                sys.stdout.flush()
                sys.stderr.flush()
                saved = [os.dup(1), os.dup(2)]
            except (OSError, ValueError, AttributeError):
                saved = []  # no usable descriptors 1/2 (a daemon): nothing to silence
            if saved:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 1)
                os.dup2(devnull, 2)
                os.close(devnull)
            _saved_fds[:] = saved
        _silence_depth += 1
    try:
        yield
    finally:
        with _SILENCE_LOCK:
            _silence_depth -= 1
            if _silence_depth == 0 and _saved_fds:
                try:
                    sys.stdout.flush()
                    sys.stderr.flush()
                except (OSError, ValueError, AttributeError):
                    pass
                os.dup2(_saved_fds[0], 1)
                os.dup2(_saved_fds[1], 2)
                for fd in _saved_fds:
                    os.close(fd)
                _saved_fds.clear()
