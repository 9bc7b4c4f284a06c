"""Bottleneck distances between persistence diagrams (eq:ph_distance), per dimension and weighted.

``d_B(D, D') = inf_gamma sup_x ||x - gamma(x)||_inf`` over bijections extended by the diagonal.
Finite points are matched by ``gudhi.hera.bottleneck_distance(A, B, delta=0)``, which is exact
(``gudhi.bottleneck_distance`` in gudhi 3.13.0 can over-estimate), except when all finite points
share one birth (``H0`` under the "zero" convention), where an exact line algorithm replaces hera
(hera took 51 s on the 20,000-point ``H0`` diagrams of a 10^5-edge graph). Infinite bars are handled
explicitly and identically for both diagrams: a point ``(b, inf)`` can only be matched to another
``(b', inf)`` at cost ``|b - b'|``, so different numbers of infinite bars give ``d_B = inf`` and
equal numbers are matched in sorted order of births (optimal for a sup on a line). Points on the
diagonal are dropped first (they are free and hera refuses them).
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any, Sequence

import numpy as np

from onnverify.errors import InvalidValueError, ShapeError

__all__ = ["bottleneck", "bottleneck_by_dim", "bottleneck_exact", "ph_distance"]


def _as_diagram(d: Any, field: str) -> np.ndarray:
    try:
        arr = np.asarray(d, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise InvalidValueError(f"{field}: expected a (k, 2) array of (birth, death)", field=field) from err
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ShapeError(f"{field}: expected a (k, 2) array of (birth, death), got shape {arr.shape}", field=field)
    if np.isnan(arr).any():
        k = int(np.argwhere(np.isnan(arr))[0][0])
        raise InvalidValueError(f"{field}[{k}]: NaN in a persistence diagram", field=field, index=k)
    if not np.isfinite(arr[:, 0]).all():
        k = int(np.flatnonzero(~np.isfinite(arr[:, 0]))[0])
        raise InvalidValueError(f"{field}[{k}]: birth must be finite, got {float(arr[k, 0])!r}", field=field, index=k)
    if (arr[:, 1] < arr[:, 0]).any() or (arr[:, 1] == -np.inf).any():
        k = int(np.flatnonzero(arr[:, 1] < arr[:, 0])[0])
        raise InvalidValueError(f"{field}[{k}]: death {float(arr[k, 1])!r} < birth {float(arr[k, 0])!r}", field=field, index=k)
    return arr[arr[:, 1] != arr[:, 0]]


def _infinite_part(a: np.ndarray, b: np.ndarray) -> float:
    ia = np.sort(a[np.isinf(a[:, 1]), 0])
    ib = np.sort(b[np.isinf(b[:, 1]), 0])
    if ia.size != ib.size:
        return float("inf")
    return float(np.abs(ia - ib).max()) if ia.size else 0.0


def _one_sided(a: np.ndarray, b: np.ndarray, eps: float) -> bool:
    """Can every point of sorted ``a`` get its own point of sorted ``b`` within ``eps``? Greedy on a
    line (each ``a_i`` takes the first free ``b >= a_i - eps``): ``j_i = max(j_{i-1} + 1, L_i)``, i.e.
    ``j_i = i + cummax(L_k - k)``, vectorized."""
    if a.size == 0:
        return True
    if a.size > b.size:
        return False
    low = np.searchsorted(b, a - eps, side="left")
    idx = np.arange(a.size)
    j = idx + np.maximum.accumulate(low - idx)
    if j[-1] >= b.size:
        return False
    return bool(np.all(b[j] <= a + eps))


def _line_bottleneck(a: np.ndarray, b: np.ndarray, birth: float) -> float:
    """Bottleneck distance of two finite diagrams whose points all have the same ``birth``
    (``H0`` under the "zero" convention): a problem on a line, solved by bisection on ``eps``
    with an exact feasibility test. Points farther than ``2 eps`` from the diagonal must be matched;
    by the Mendelsohn-Dulmage theorem a matching covering both sides' mandatory points exists iff
    each side's can be covered on its own, and each one-sided test is a greedy sweep."""
    a, b = np.sort(a), np.sort(b)

    def feasible(eps: float) -> bool:
        ma, mb = a[a - birth > 2 * eps], b[b - birth > 2 * eps]
        return _one_sided(ma, b, eps) and _one_sided(mb, a, eps)

    lo, hi = 0.0, float(max((a - birth).max(initial=0.0), (b - birth).max(initial=0.0))) / 2
    if feasible(lo):
        return 0.0
    while True:  # invariant: infeasible(lo), feasible(hi); ends on adjacent floats
        mid = lo + (hi - lo) / 2
        if mid <= lo or mid >= hi:
            return hi
        if feasible(mid):
            hi = mid
        else:
            lo = mid


def bottleneck(D1: Any, D2: Any) -> float:
    """Exact bottleneck distance ``d_B(D1, D2)`` between two ``(k, 2)`` diagrams of one dimension.

    When every finite point of both diagrams has the same birth (``H0`` under the ``"zero"``
    vertex convention) the problem lives on a line and is solved by :func:`_line_bottleneck`
    (bisection with an exact greedy test, O(k log k) per step); otherwise by hera. Both agree
    with the rational matcher :func:`bottleneck_exact` to a few ulps.

    Args:
        D1, D2: ``(k, 2)`` diagrams of one dimension (``inf`` deaths allowed).
    """
    from gudhi.hera import bottleneck_distance

    a, b = _as_diagram(D1, "D1"), _as_diagram(D2, "D2")
    inf_part = _infinite_part(a, b)
    if np.isinf(inf_part):
        return inf_part
    fa, fb = a[np.isfinite(a[:, 1])], b[np.isfinite(b[:, 1])]
    if fa.size == 0 and fb.size == 0:
        finite = 0.0
    elif fa.size == 0 or fb.size == 0:
        rest = fa if fa.size else fb
        finite = float(((rest[:, 1] - rest[:, 0]) / 2).max())  # everything to the diagonal
    elif np.all(fa[:, 0] == fa[0, 0]) and np.all(fb[:, 0] == fa[0, 0]):
        finite = _line_bottleneck(fa[:, 1], fb[:, 1], float(fa[0, 0]))
    else:
        finite = float(bottleneck_distance(fa, fb, delta=0))
    return max(inf_part, finite)


def bottleneck_exact(D1: Any, D2: Any) -> Fraction | float:
    """The same distance in exact rational arithmetic (small diagrams: O(k^2) candidates, each a
    Hopcroft-Karp matching). Float inputs are converted exactly; ``inf`` when the numbers of
    infinite bars differ.

    Args:
        D1, D2: ``(k, 2)`` diagrams of one dimension (``inf`` deaths allowed).
    """
    a, b = _as_diagram(D1, "D1"), _as_diagram(D2, "D2")
    ia = sorted(Fraction(x) for x in a[np.isinf(a[:, 1]), 0])
    ib = sorted(Fraction(x) for x in b[np.isinf(b[:, 1]), 0])
    if len(ia) != len(ib):
        return float("inf")
    from onnverify.topology._internal.exact_bottleneck import exact_bottleneck_finite

    inf_part = max((abs(x - y) for x, y in zip(ia, ib)), default=Fraction(0))
    finite = exact_bottleneck_finite(a[np.isfinite(a[:, 1])].tolist(), b[np.isfinite(b[:, 1])].tolist())
    return max(inf_part, finite)


def _check_same_kind(A: Any, B: Any) -> None:
    for attr in ("convention", "complex"):
        va, vb = getattr(A, attr, None), getattr(B, attr, None)
        if va is not None and vb is not None and va != vb:
            raise InvalidValueError(
                f"B.{attr}={vb!r} but A.{attr}={va!r}: diagrams built under different {attr}s are not "
                f"comparable; rebuild one of them with {attr}={va!r}", field=attr)
    if len(A) != len(B):
        raise ShapeError(f"B: has {len(B)} dimensions, A has {len(A)}", field="B")


def bottleneck_by_dim(A: Sequence[Any], B: Sequence[Any]) -> np.ndarray:
    """``[d_B(A[k], B[k]) for k]`` for two :class:`~onnverify.topology.persistence.Diagrams`
    (refused when built under different vertex conventions or complexes).

    Args:
        A, B: diagrams by dimension (:class:`Diagrams`).
    """
    _check_same_kind(A, B)
    return np.array([bottleneck(a, b) for a, b in zip(A, B)])


def ph_distance(A: Sequence[Any], B: Sequence[Any], *, dim_weights: Sequence[float] | None = None) -> float:
    """``d_PH`` between two multi-dimensional diagrams.

    Without ``dim_weights`` it is ``max_k d_B(A_k, B_k)``, which keeps the stability bound
    ``d_PH <= ||f - g||_inf`` of every dimension. With weights ``alpha_k >= 0`` it is the
    weighted sum ``sum_k alpha_k d_B(A_k, B_k)`` of the multi-dimensional bound
    (``<= ||f - g||_inf`` when ``sum alpha_k = 1``).

    Args:
        A, B: diagrams by dimension (:class:`Diagrams`).
        dim_weights: optional ``alpha_k >= 0``, one per dimension.
    """
    per_dim = bottleneck_by_dim(A, B)
    if dim_weights is None:
        return float(per_dim.max()) if per_dim.size else 0.0
    w = np.asarray(dim_weights, dtype=np.float64)
    if w.shape != per_dim.shape or not np.isfinite(w).all() or (w < 0).any():
        raise InvalidValueError(f"dim_weights: expected {per_dim.size} finite weights >= 0, got {dim_weights!r}",
                                field="dim_weights")
    terms = np.where(w == 0, 0.0, w * per_dim)
    return float(terms.sum())
