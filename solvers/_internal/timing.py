"""A wall-clock stopwatch for setup and solve times, and the phases of a comparison's timed span."""

from __future__ import annotations

import time
from contextlib import contextmanager
from typing import Iterator

__all__ = ["PHASES", "stopwatch"]

#: The phases of the span a comparison times for every competitor alike, in order, from the
#: problem's input to the judged answer: ``build`` (the problem from its input: a scene
#: program and its QP), ``setup`` (the method's own setup: native data structures,
#: factorization), ``solve``, ``check`` (the rest of the call: conversion to the native
#: form, validation, our residual check and verdict).
PHASES = ("build", "setup", "solve", "check")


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
