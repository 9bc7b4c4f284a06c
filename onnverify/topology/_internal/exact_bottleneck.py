"""An exact bottleneck matcher in rational arithmetic, for small diagrams.

The bottleneck distance (eq:ph_distance) is attained at one of finitely many candidate values:
an L_inf distance between two off-diagonal points, or a point's distance to the diagonal
``(d - b) / 2``. For each candidate (binary search on the sorted list) a perfect matching of the
diagonal-augmented bipartite graph is sought with scipy's Hopcroft-Karp. Every comparison is
between :class:`fractions.Fraction` values (floats convert exactly), so the answer is exact.
"""

from __future__ import annotations

from fractions import Fraction
from typing import Sequence

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import maximum_bipartite_matching

__all__ = ["exact_bottleneck_finite"]

Point = tuple[Fraction, Fraction]


def _dist(p: Point, q: Point) -> Fraction:
    return max(abs(p[0] - q[0]), abs(p[1] - q[1]))


def _has_perfect_matching(a: Sequence[Point], b: Sequence[Point], c: Fraction) -> bool:
    na, nb = len(a), len(b)
    size = na + nb
    rows, cols = [], []
    for i, p in enumerate(a):
        for j, q in enumerate(b):
            if _dist(p, q) <= c:
                rows.append(i)
                cols.append(j)
        if (p[1] - p[0]) / 2 <= c:
            rows.append(i)
            cols.append(nb + i)  # p to the diagonal
    for j, q in enumerate(b):
        if (q[1] - q[0]) / 2 <= c:
            rows.append(na + j)
            cols.append(j)  # the diagonal to q
        for i in range(na):
            rows.append(na + j)
            cols.append(nb + i)  # diagonal to diagonal, free
    if size == 0:
        return True
    graph = sp.csr_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(size, size))
    match = maximum_bipartite_matching(graph, perm_type="column")
    return bool((match >= 0).all())


def exact_bottleneck_finite(a: Sequence[Sequence[object]], b: Sequence[Sequence[object]]) -> Fraction:
    """Exact bottleneck distance between two diagrams of finite points (rationals or floats)."""
    pa = [(Fraction(x), Fraction(y)) for x, y in a]
    pb = [(Fraction(x), Fraction(y)) for x, y in b]
    cands = {Fraction(0)}
    cands.update((p[1] - p[0]) / 2 for p in pa)
    cands.update((q[1] - q[0]) / 2 for q in pb)
    cands.update(_dist(p, q) for p in pa for q in pb)
    ordered = sorted(cands)
    lo, hi = 0, len(ordered) - 1  # the largest candidate always admits a matching
    while lo < hi:
        mid = (lo + hi) // 2
        if _has_perfect_matching(pa, pb, ordered[mid]):
            hi = mid
        else:
            lo = mid + 1
    return ordered[lo]
