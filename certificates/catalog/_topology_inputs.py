"""Inputs of the topology claims (certificates.catalog.topology) and their JSON encoding.

Every input is a frozen dataclass of plain arrays (edges ``(m, 2)``, per-edge and per-node
values); :func:`encode` / :func:`decode` turn it into JSON lists and back exactly (JSON floats
round-trip).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from fractions import Fraction
from typing import Any

import numpy as np

from certificates.errors import ClaimInputError

__all__ = [
    "NORMS",
    "ConfidenceInput",
    "FiltrationPairInput",
    "GraphInput",
    "LossBoundInput",
    "MultiscaleInput",
    "NoiseInput",
    "PerturbationInput",
    "SurgeryInput",
    "decode",
    "encode",
    "perturbed_states",
]


def _edges(value: Any, field: str = "edges") -> np.ndarray:
    e = np.asarray(value)
    if e.size == 0:
        e = e.reshape(0, 2)
    if e.ndim != 2 or e.shape[1] != 2 or e.dtype.kind not in "iu":
        raise ClaimInputError(f"{field}: expected an (m, 2) integer array, got shape {e.shape} dtype {e.dtype}",
                              field=field)
    return e.astype(np.int64)


def _vec(value: Any, field: str, n: int | None = None, *, allow_none: bool = False) -> np.ndarray | None:
    if value is None:
        if allow_none:
            return None
        raise ClaimInputError(f"{field}: required", field=field)
    try:
        v = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ClaimInputError(f"{field}: expected numbers, got {type(value).__name__}", field=field) from err
    if n is not None and v.shape[:1] != (n,):
        raise ClaimInputError(f"{field}: expected length {n}, got shape {v.shape}", field=field)
    return v


def _num(value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ClaimInputError(f"{field}: expected a number, got {value!r}", field=field)
    return float(value)


@dataclasses.dataclass(frozen=True, eq=False)
class GraphInput:
    """A graph with optional weights (FR.unit_weights)."""

    edges: Any
    n_nodes: int
    edge_weight: Any = None
    node_weight: Any = None

    def __post_init__(self) -> None:
        e = _edges(self.edges)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "n_nodes", int(self.n_nodes))
        object.__setattr__(self, "edge_weight", _vec(self.edge_weight, "edge_weight", len(e), allow_none=True))
        object.__setattr__(self, "node_weight", _vec(self.node_weight, "node_weight", self.n_nodes, allow_none=True))


@dataclasses.dataclass(frozen=True, eq=False)
class FiltrationPairInput:
    """Two edge filtrations ``f``, ``g`` of one graph (PH.bottleneck)."""

    edges: Any
    n_nodes: int
    f: Any
    g: Any
    convention: str = "zero"
    complex: str = "graph"
    max_dim: int = 1

    def __post_init__(self) -> None:
        e = _edges(self.edges)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "n_nodes", int(self.n_nodes))
        object.__setattr__(self, "f", _vec(self.f, "f", len(e)))
        object.__setattr__(self, "g", _vec(self.g, "g", len(e)))
        object.__setattr__(self, "max_dim", int(self.max_dim))


@dataclasses.dataclass(frozen=True, eq=False)
class MultiscaleInput:
    """A filtration pair and the scales ``Sigma`` of a smoothing operator (PH.multiscale)."""

    pair: FiltrationPairInput
    scales: Any = (0.0, 0.5, 1.0, 2.0)
    kind: str = "shrink"

    def __post_init__(self) -> None:
        if not isinstance(self.pair, FiltrationPairInput):
            raise ClaimInputError(f"pair: expected a FiltrationPairInput, got {type(self.pair).__name__}",
                                  field="pair")
        object.__setattr__(self, "scales", tuple(float(s) for s in self.scales))


@dataclasses.dataclass(frozen=True, eq=False)
class LossBoundInput:
    """One graph at two times (states ``S(t)``, ``S(t + delta)``), with ``C``, ``tau`` and the edge
    signal ``x`` at ``t`` (PH.loss_bound). ``C1``/``C2`` given: checked as given; None: the
    claim's range ``[0.5, 2]`` is used."""

    edges: Any
    n_nodes: int
    states_t: Any
    states_t2: Any
    C: Any
    tau: Any
    x: Any
    edge_weight: Any = None
    node_weight: Any = None
    alpha: float = 1.0
    beta: float = 1.0
    C1: float | None = None
    C2: float | None = None

    def __post_init__(self) -> None:
        e = _edges(self.edges)
        n = int(self.n_nodes)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "n_nodes", n)
        for name in ("states_t", "states_t2"):
            s = _vec(getattr(self, name), name, n)
            object.__setattr__(self, name, s[:, None] if s.ndim == 1 else s)
        c = np.asarray(self.C.toarray() if hasattr(self.C, "toarray") else self.C, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != len(e):
            raise ClaimInputError(f"C: expected (q, {len(e)}), got {c.shape}", field="C")
        object.__setattr__(self, "C", c)
        object.__setattr__(self, "tau", _vec(self.tau, "tau", c.shape[0]))
        object.__setattr__(self, "x", _vec(self.x, "x", len(e)))
        object.__setattr__(self, "edge_weight", _vec(self.edge_weight, "edge_weight", len(e), allow_none=True))
        object.__setattr__(self, "node_weight", _vec(self.node_weight, "node_weight", n, allow_none=True))
        for name in ("alpha", "beta"):
            object.__setattr__(self, name, _num(getattr(self, name), name))
        for name in ("C1", "C2"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, _num(getattr(self, name), name))


@dataclasses.dataclass(frozen=True, eq=False)
class NoiseInput:
    """A filtration ``f`` and the perturbation model of PH.probabilistic: ``g = max(f + xi, 0)``,
    ``xi`` i.i.d. ``N(0, sigma^2)`` per edge, ``n_samples`` draws from ``seed`` (more when they do not
    decide). ``L_c``: the caller's stability constant, or ``None`` for the tightest valid one (1)."""

    edges: Any
    n_nodes: int
    f: Any
    sigma: float
    eps: float
    L_c: float | None = None
    n_samples: int = 2000
    seed: int = 0

    def __post_init__(self) -> None:
        e = _edges(self.edges)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "n_nodes", int(self.n_nodes))
        object.__setattr__(self, "f", _vec(self.f, "f", len(e)))
        for name in ("sigma", "eps"):
            object.__setattr__(self, name, _num(getattr(self, name), name))
        if self.L_c is not None:
            object.__setattr__(self, "L_c", _num(self.L_c, "L_c"))
        object.__setattr__(self, "n_samples", int(self.n_samples))
        object.__setattr__(self, "seed", int(self.seed))


@dataclasses.dataclass(frozen=True, eq=False)
class ConfidenceInput:
    """The paper's confidence constants: per level ``1 - alpha``, the argument ``a`` of
    ``sqrt(2 ln a)`` as written, and the stated decimal value (as a string, exact), with the
    number of decimals it is rounded to."""

    levels: Any = (0.95, 0.99)
    log_arguments: Any = ("40", "200")
    stated: Any = ("2.45", "3.03")
    decimals: int = 2

    def __post_init__(self) -> None:
        lv, la, st = tuple(self.levels), tuple(str(a) for a in self.log_arguments), tuple(str(s) for s in self.stated)
        if not (len(lv) == len(la) == len(st)) or not lv:
            raise ClaimInputError("levels, log_arguments, stated: expected equal non-zero lengths", field="levels")
        for s in (*la, *st):
            try:
                Fraction(s)
            except (ValueError, ZeroDivisionError) as err:
                raise ClaimInputError(f"stated/log_arguments: {s!r} is not a decimal number", field="stated") from err
        object.__setattr__(self, "levels", tuple(float(v) for v in lv))
        object.__setattr__(self, "log_arguments", la)
        object.__setattr__(self, "stated", st)
        object.__setattr__(self, "decimals", int(self.decimals))


@dataclasses.dataclass(frozen=True, eq=False)
class SurgeryInput:
    """A graph with node states and the neck threshold of alg:neck_surgery (NS.surgery)."""

    edges: Any
    n_nodes: int
    states: Any
    eps_neck: float
    edge_weight: Any = None
    node_weight: Any = None
    alpha: float = 1.0
    beta: float = 1.0
    reweight: bool = True

    def __post_init__(self) -> None:
        e = _edges(self.edges)
        n = int(self.n_nodes)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "n_nodes", n)
        s = _vec(self.states, "states", n)
        object.__setattr__(self, "states", s[:, None] if s.ndim == 1 else s)
        object.__setattr__(self, "edge_weight", _vec(self.edge_weight, "edge_weight", len(e), allow_none=True))
        object.__setattr__(self, "node_weight", _vec(self.node_weight, "node_weight", n, allow_none=True))
        for name in ("eps_neck", "alpha", "beta"):
            object.__setattr__(self, name, _num(getattr(self, name), name))
        object.__setattr__(self, "reweight", bool(self.reweight))


NORMS = ("laplacian_2", "relative", "weights_inf", "weights_2")


@dataclasses.dataclass(frozen=True, eq=False)
class PerturbationInput:
    """Edge weights before and after a perturbation of one edge set (a weight 0 is an absent edge),
    and, when the caller fixes it, the reading of ``||Delta E|| <= eps`` (SP.weyl): ``"laplacian_2"``
    ``eps = ||L~ - L||_2``, ``"relative"`` ``eps = ||L~ - L||_2 / max(||L||, ||L~||)``,
    ``"weights_inf"``/``"weights_2"`` the norm of the weight change; ``laplacian``:
    ``"combinatorial"`` ``L = D - A`` or ``"normalized"`` ``I - D^-1/2 A D^-1/2`` (0 rows and columns
    at isolated vertices). ``None`` (default) leaves the choice open: the paper names neither, so
    SP.weyl checks every reading and each named reading its own."""

    edges: Any
    n_nodes: int
    weight: Any
    weight_new: Any
    norm: str | None = None
    laplacian: str | None = None

    def __post_init__(self) -> None:
        e = _edges(self.edges)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "n_nodes", int(self.n_nodes))
        object.__setattr__(self, "weight", _vec(self.weight, "weight", len(e)))
        object.__setattr__(self, "weight_new", _vec(self.weight_new, "weight_new", len(e)))
        if self.norm is not None and self.norm not in NORMS:
            raise ClaimInputError(f"norm={self.norm!r}: expected one of {list(NORMS)}", field="norm")
        if self.laplacian is not None and self.laplacian not in ("combinatorial", "normalized"):
            raise ClaimInputError(f"laplacian={self.laplacian!r}: expected 'combinatorial' or 'normalized'",
                                  field="laplacian")


_CLASSES = {c.__name__: c for c in (GraphInput, FiltrationPairInput, MultiscaleInput, LossBoundInput, NoiseInput,
                                     ConfidenceInput, SurgeryInput, PerturbationInput)}


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value):
        return encode(value)
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return value


def encode(inp: Any) -> dict[str, Any]:
    """JSON-compatible form ``{"type": class name, field: list or number, ...}``."""
    if type(inp).__name__ not in _CLASSES or not dataclasses.is_dataclass(inp):
        raise ClaimInputError(f"input: expected one of {sorted(_CLASSES)}, got {type(inp).__name__}", field="input")
    out = {"type": type(inp).__name__}
    for f in dataclasses.fields(inp):
        out[f.name] = _plain(getattr(inp, f.name))
    return out


def decode(data: Mapping[str, Any]) -> Any:
    """The inverse of :func:`encode`."""
    cls = _CLASSES[data["type"]]
    kwargs = {}
    for f in dataclasses.fields(cls):
        if f.name not in data:
            continue
        v = data[f.name]
        if isinstance(v, Mapping) and "type" in v:
            v = decode(v)
        elif f.name == "edges":
            v = np.asarray(v, dtype=np.int64).reshape(-1, 2)
        kwargs[f.name] = v
    return cls(**kwargs)


def perturbed_states(states: np.ndarray, *, relative: float = 0.01, seed: int = 0) -> np.ndarray:
    """The documented perturbation used by ``from_user``: ``S + relative * s * Z`` with ``Z`` a
    standard normal draw from ``seed`` and ``s`` the standard deviation of the states (1 if 0)."""
    s = float(np.std(states)) or 1.0
    z = np.random.default_rng(seed).standard_normal(states.shape)
    return states + relative * s * z
