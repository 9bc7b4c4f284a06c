"""A wall-clock stopwatch for setup and solve times."""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Iterator

__all__ = ["stopwatch"]


@contextmanager
def stopwatch() -> Iterator[list[float]]:
    """Yield a one-element list that holds the elapsed seconds once the block exits."""
    box = [0.0]
    start = time.perf_counter()
    try:
        yield box
    finally:
        box[0] = time.perf_counter() - start
