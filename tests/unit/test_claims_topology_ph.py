"""PH.bottleneck and PH.multiscale against a brute-force bottleneck distance (every bijection of the
diagrams augmented with diagonal projections, here) and a soft threshold written out by hand."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from certificates import Verdict, check
from certificates.catalog._topology_inputs import FiltrationPairInput, MultiscaleInput
from onnverify.topology import diagrams, from_values


def brute_bottleneck(a, b):
    a, b = np.asarray(a, float).reshape(-1, 2), np.asarray(b, float).reshape(-1, 2)
    ia, ib = np.sort(a[np.isinf(a[:, 1]), 0]), np.sort(b[np.isinf(b[:, 1]), 0])
    if ia.size != ib.size:
        return math.inf
    inf_part = float(np.abs(ia - ib).max(initial=0.0))
    fa, fb = [tuple(p) for p in a[np.isfinite(a[:, 1])]], [tuple(p) for p in b[np.isfinite(b[:, 1])]]
    left = [("p", p) for p in fa] + [("d", q) for q in fb]  # a's points, then b's points' diagonal copies
    right = [("p", q) for q in fb] + [("d", p) for p in fa]

    def cost(x, y):
        (kx, px), (ky, py) = x, y
        if kx == "p" and ky == "p":
            return max(abs(px[0] - py[0]), abs(px[1] - py[1]))
        if kx == "p":
            return (px[1] - px[0]) / 2
        if ky == "p":
            return (py[1] - py[0]) / 2
        return 0.0

    best = min((max((cost(left[i], right[j]) for i, j in enumerate(perm)), default=0.0)
                for perm in itertools.permutations(range(len(right)))), default=0.0)
    return max(inf_part, best)


small_pairs = st.integers(2, 4).flatmap(lambda n: st.tuples(
    st.just(n),
    st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(lambda e: e[0] < e[1]), min_size=1,
             max_size=3, unique=True),
    st.lists(st.sampled_from([0.25, 0.5, 1.0, 1.5, 2.0]), min_size=3, max_size=3),
    st.lists(st.sampled_from([0.25, 0.5, 1.0, 1.5, 2.0, 2.5]), min_size=3, max_size=3)))


@settings(max_examples=25, deadline=None)
@given(small_pairs)
def test_bottleneck_claim_matches_brute_force(data):
    n, edges, f, g = data
    edges = np.array(edges)
    f, g = np.array(f[: len(edges)]), np.array(g[: len(edges)])
    da, db = diagrams(from_values(edges, f, n)), diagrams(from_values(edges, g, n))
    brute = max(brute_bottleneck(x, y) for x, y in zip(da, db))
    cert = check("PH.bottleneck", FiltrationPairInput(edges, n, f, g))
    assert cert.measured == pytest.approx(brute, abs=1e-12)
    assert brute <= np.abs(f - g).max() + 1e-12  # the stability theorem, by the brute force
    assert cert.verdict is Verdict.HOLDS


@settings(max_examples=15, deadline=None)
@given(small_pairs, st.sampled_from([0.0, 0.25, 0.5, 1.0]))
def test_multiscale_soft_threshold_matches_brute_force(data, s):
    n, edges, f, g = data
    edges = np.array(edges)
    f, g = np.array(f[: len(edges)]), np.array(g[: len(edges)])

    def soft(x):
        return np.sign(x) * np.maximum(np.abs(x) - s, 0.0)

    da, db = diagrams(from_values(edges, soft(f), n)), diagrams(from_values(edges, soft(g), n))
    brute = max(brute_bottleneck(x, y) for x, y in zip(da, db))
    cert = check("PH.multiscale", MultiscaleInput(FiltrationPairInput(edges, n, f, g), (s,), "soft_threshold"))
    assert cert.quantity(f"d_B at sigma={s:g}").value == pytest.approx(brute, abs=1e-12)
    assert cert.verdict is Verdict.HOLDS


def test_heat_kernel_is_the_named_reading_not_the_paper():
    pair = FiltrationPairInput(np.array([[0, 1], [1, 2], [2, 0]]), 3, [1.0, 2.0, 3.0], [1.0, 2.0, 3.5])
    paper = check("PH.multiscale", MultiscaleInput(pair, (0.0, 1.0), "heat"))
    assert paper.verdict is Verdict.ASSUMPTIONS_UNMET and "PH.multiscale.heat" in paper.reason
    reading = check("PH.multiscale.heat", MultiscaleInput(pair, (0.0, 1.0), "heat"))
    assert reading.verdict is Verdict.HOLDS
    assert {a.name: a.holds for a in reading.assumptions}["pointwise"] is False  # reported, relaxed
