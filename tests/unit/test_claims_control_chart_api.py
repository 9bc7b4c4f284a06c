"""What the control certificates need from :func:`onnverify.ortsf.stability_chart`, pinned.

A known defect is kept as a strict xfail (it fails loudly once fixed, so the marker is removed):
the certificates work around it by asking for the whole half-line with ``max_delay_s=None``.
"""

from __future__ import annotations

import math

import control as ct
import pytest

from onnverify.ortsf import LoopDesign, stability_chart


def first_order(k: float = 2.0) -> LoopDesign:
    return LoopDesign(ct.tf([1.0], [1.0, 1.0]), k)  # DM = (2 pi/3)/sqrt(3) for k = 2


def test_first_unstable_on_the_half_line():
    dm = (2 * math.pi / 3) / math.sqrt(3)
    hit = stability_chart(first_order()).first_unstable(0.0, math.inf)
    assert hit is not None and hit.lo_s == pytest.approx(dm, rel=1e-12) and not hit.stable


def test_first_unstable_to_infinity_on_a_bounded_chart():
    # was an OverflowError: the bounded chart was extended through switch_list(inf)
    hit = stability_chart(first_order(), max_delay_s=5.0).first_unstable(0.0, math.inf)
    assert hit is not None and not hit.stable
