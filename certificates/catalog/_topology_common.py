"""Shared machinery of the topology claims: the claim base class, exact and ball-arithmetic
rechecks, diagram plots, and the canonical scene graph.

The ``arb_*`` helpers recompute eq:forman_ricci and eq:filtration_function in ball arithmetic
(python-flint); :func:`exact_db` runs the rational bottleneck matcher on the exact values of float
filtrations; :func:`dense_laplacian` builds an exactly symmetric Laplacian for the eigenvalue rechecks.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from fractions import Fraction
from typing import Any

import numpy as np

from certificates.registry import Claim
from certificates.catalog._topology_inputs import FiltrationPairInput, decode, encode, perturbed_states
from certificates.errors import ClaimInputError

__all__ = [
    "EPS",
    "EXACT_MAX_POINTS",
    "TopologyClaim",
    "arb_filtration",
    "arb_forman",
    "arb_of",
    "canonical_graph",
    "checked",
    "db_band",
    "dense_laplacian",
    "diagram_panel",
    "diagram_plot",
    "normalized_laplacian",
    "exact_db",
    "exact_sup",
    "expect_input",
    "filtrations",
    "max_error",
    "pair_from_scene",
    "pair_strategy",
]

EPS = float(np.finfo(float).eps)
EXACT_MAX_POINTS = 80  # the rational matcher is O(k^2) candidates x Hopcroft-Karp


def checked(literal: Any, holds: bool | None, witness: str = "", margin: float | None = None,
            unit: str = "1") -> Any:
    """The :class:`~certificates.Assumption` of a :class:`~certificates.LiteralAssumption`, checked:
    same name, statement and source, ``literal=True``."""
    from certificates.core import Assumption

    return Assumption(literal.name, literal.statement, holds, witness, margin, unit, source=literal.source)


def expect_input(inp: Any, cls: type) -> Any:
    if not isinstance(inp, cls):
        raise ClaimInputError(f"input: expected a {cls.__name__}, got {type(inp).__name__}", field="input")
    return inp


class TopologyClaim(Claim):
    input_cls: type = FiltrationPairInput

    def encode(self, input: Any) -> dict[str, Any]:
        return encode(expect_input(input, self.input_cls))

    def decode(self, data: Mapping[str, Any]) -> Any:
        return decode(data)


# ------------------------------------------------------------------ diagrams and exact rechecks


def filtrations(edges: np.ndarray, f: np.ndarray, g: np.ndarray, n: int, convention: str) -> tuple[Any, Any]:
    from onnverify.topology import from_values

    return (from_values(edges, f, n, convention=convention), from_values(edges, g, n, convention=convention))


def exact_sup(ff: Any, gg: Any) -> Fraction:
    """``||f - g||_inf`` over edges and vertices, exactly (float values are dyadic rationals)."""
    pairs = list(zip(ff.values.tolist(), gg.values.tolist())) + list(zip(ff.vertex_values.tolist(),
                                                                         gg.vertex_values.tolist()))
    return max((abs(Fraction(a) - Fraction(b)) for a, b in pairs), default=Fraction(0))


def exact_db(da: Any, db: Any) -> Fraction | float | None:
    """``max_k d_B`` in rational arithmetic, or None when a diagram is too large to match exactly."""
    from onnverify.topology import bottleneck_exact

    if any(len(x) > EXACT_MAX_POINTS for x in (*da, *db)):
        return None
    return max((bottleneck_exact(a, b) for a, b in zip(da, db)), default=Fraction(0))


def exact_db_too_large(*pairs: tuple[Any, Any]) -> str:
    """Why :func:`exact_db` answered ``None`` on some of these ``(da, db)`` pairs of diagrams (one
    per dimension each): the largest diagram's size against the rational matcher's budget."""
    largest = max((len(x) for da, db in pairs for x in (*da, *db)), default=0)
    return (f"no exact recheck: a diagram of {largest} points, over the rational matcher's budget of "
            f"{EXACT_MAX_POINTS}")


def db_band(*values: np.ndarray) -> float:
    # Diagram coordinates are copies of input values; hera's matching adds a few ulps of the
    # values' magnitude (measured: within 1 ulp of the rational matcher). 64 ulps of the scale.
    scale = max([1.0, *(float(np.abs(v).max()) for v in values if np.size(v))])
    return 64 * EPS * scale


def diagram_plot(title: str, panels: list[tuple[str, Any]]) -> dict[str, Any]:
    return {"type": "diagrams", "title": title, "panels": [diagram_panel(t, d) for t, d in panels]}


def pair_strategy(max_nodes: int = 8) -> Any:
    from onnverify import strategies as ost

    return ost.filtration_pairs(ost.connected_weighted_graphs(max_nodes=max_nodes, weighted=False)).map(
        lambda p: FiltrationPairInput(p[0].edges, p[0].n_nodes, p[0].values, p[1].values))


def canonical_graph() -> tuple[np.ndarray, np.ndarray]:
    """A small scene graph: a table (0) with five objects, two cycles, one square with a late diagonal."""
    edges = np.array([[0, 1], [1, 2], [2, 3], [3, 0], [0, 2], [3, 4], [4, 5], [5, 3], [1, 5]])
    states = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 2.0], [0.6, 2.0]])
    return edges, states


def pair_from_scene(scene: Any) -> FiltrationPairInput | None:
    from onnverify.topology import edge_filtration

    if scene is None or getattr(scene, "states", None) is None:
        return None
    f = edge_filtration(scene)
    s2 = perturbed_states(np.asarray(scene.states, dtype=float))
    g = edge_filtration(scene, s2)
    return FiltrationPairInput(f.edges, f.n_nodes, f.values, g.values)



def dense_laplacian(edges: np.ndarray, w: np.ndarray, n: int) -> np.ndarray:
    """Exactly symmetric dense Laplacian (weights may be 0: an absent edge)."""
    lap = np.zeros((n, n))
    for (i, j), x in zip(edges.tolist(), w.tolist()):
        lap[i, i] += x
        lap[j, j] += x
        lap[i, j] -= x
        lap[j, i] -= x
    return lap


def normalized_laplacian(edges: np.ndarray, w: np.ndarray, n: int) -> np.ndarray:
    """``I - D^-1/2 A D^-1/2`` (dense; rows and columns of isolated vertices are 0)."""
    lap = dense_laplacian(edges, w, n)
    deg = np.diag(lap).copy()
    scale = np.where(deg > 0, 1.0 / np.sqrt(np.where(deg > 0, deg, 1.0)), 0.0)
    out = scale[:, None] * lap * scale[None, :]
    return (out + out.T) / 2  # exactly symmetric


# ---------------------------------------------------------------- ball arithmetic


def arb_of(value: Any) -> Any:
    """An arb enclosing ``value`` (a float exactly, a Fraction or decimal string rounded outward)."""
    import flint

    if isinstance(value, str):
        value = Fraction(value)
    if isinstance(value, Fraction):
        return flint.arb(flint.fmpq(value.numerator, value.denominator))
    return flint.arb(float(value))


def arb_forman(edges: np.ndarray, we: np.ndarray, wv: np.ndarray, n: int) -> list[Any]:
    """eq:forman_ricci edge by edge in ball arithmetic (the formula as written, no simplification)."""
    incident: list[list[int]] = [[] for _ in range(n)]
    for k, (i, j) in enumerate(edges.tolist()):
        incident[i].append(k)
        incident[j].append(k)
    w = [arb_of(x) for x in we]
    v = [arb_of(x) for x in wv]
    out = []
    for k, (i, j) in enumerate(edges.tolist()):
        total = (v[i] + v[j]) / w[k]
        for end in (i, j):
            for l in incident[end]:
                if l != k:
                    total -= v[end] / (w[k] * w[l]).sqrt()
        out.append(w[k] * total)
    return out


def arb_filtration(edges: np.ndarray, states: np.ndarray, ric: list[Any], alpha: float, beta: float) -> list[Any]:
    """eq:filtration_function in ball arithmetic from arb curvatures ``ric``."""
    a, b = arb_of(alpha), arb_of(beta)
    out = []
    for k, (i, j) in enumerate(edges.tolist()):
        sq = arb_of(0.0)
        for x, y in zip(states[i].tolist(), states[j].tolist()):
            d = arb_of(x) - arb_of(y)
            sq += d * d
        out.append(a * sq.sqrt() + b * abs(ric[k]))
    return out


def max_error(float_values: np.ndarray, balls: list[Any]) -> Any:
    """An arb upper bound of ``max_k |float_values[k] - true value k|``."""
    err = arb_of(0.0)
    for x, ball in zip(float_values.tolist(), balls):
        e = (ball - arb_of(x)).abs_upper()
        if e > err:
            err = e
        elif not (e <= err):
            err = arb_of(max(float(err.upper()), float(e.upper())) * (1 + 2**-50))
    return err


def diagram_panel(title: str, dgms: Any, *, max_points: int = 400) -> dict[str, Any]:
    """A ``"diagrams"`` plot panel (at most ``max_points`` points per dimension, most persistent first)."""
    dims = {}
    for k, d in enumerate(dgms):
        d = np.asarray(d)
        if d.shape[0] > max_points:
            pers = np.where(np.isinf(d[:, 1]), np.inf, d[:, 1] - d[:, 0])
            d = d[np.argsort(-pers, kind="stable")[:max_points]]
        dims[str(k)] = [[float(b), "inf" if math.isinf(x) else float(x)] for b, x in d.tolist()]
    return {"title": title, "dims": dims}
