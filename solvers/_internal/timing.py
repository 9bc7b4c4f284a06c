"""A wall-clock stopwatch for setup and solve times."""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Iterator

__all__ = ["stopwatch"]


class _Box(list):
    """``box[0]`` holds the elapsed seconds once the block exits; ``elapsed()`` reads the
    clock inside the block (for an early ``return``)."""

    def __init__(self) -> None:
        super().__init__([0.0])
        self.start = time.perf_counter()

    def elapsed(self) -> float:
        return time.perf_counter() - self.start


@contextmanager
def stopwatch() -> Iterator[_Box]:
    """Yield a one-element list that holds the elapsed seconds once the block exits."""
    box = _Box()
    try:
        yield box
    finally:
        box[0] = box.elapsed()
