"""What every differentiable layer shares: the :class:`Differentiability` verdict, batching of
the data along a leading axis, and the checks that turn bad input into named errors.

A layer maps its data ``theta`` (a fixed, ordered tuple of arrays, ``Layer.data_shapes``) to the
solution ``x(theta)`` of its program. ``forward`` returns a :class:`LayerState` that keeps the
factorization of the forward solve; ``state.vjp(g)`` returns ``(d<g, x>/d theta_1, ...)`` and
``state.jvp(dtheta_1, ...)`` returns ``dx``, both by implicit differentiation of the optimality
conditions with that same factorization.

Batching: any datum may carry one extra leading axis of length ``B`` (the same ``B`` for all that
carry one); the others are shared by every item. The solution is then ``(B, ...)``; a cotangent
of an unbatched datum is summed over the batch (the adjoint of broadcasting).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from onnverify.errors import InvalidValueError, NotDifferentiableError, ShapeError

__all__ = ["Differentiability", "Layer", "LayerState"]

RIGORS = ("exact", "numerical", "none")

# Relative KKT residual of a forward solve above which its derivative is not trusted.
FORWARD_RESIDUAL_TOL = 1e-8


@dataclass(frozen=True)
class Differentiability:
    """Whether the solution map of a layer is differentiable at the input.

    Attributes:
        differentiable: ``True``, ``False``, or ``None`` when it cannot be decided (the forward
            solve was inaccurate, so the point it describes is not known well enough).
        reason: one sentence: why (names the constraint, edge or level and the margin).
        rigor: ``"exact"`` (decided from structure: positive weights, fundamental-cycle rows),
            ``"numerical"`` (decided by a floating-point margin against a tolerance: a
            complementarity gap, a singular value), ``"none"`` (undecided).
        margin: the margin the decision rests on (strict-complementarity margin, smallest
            eigenvalue or singular value, rank gap); ``nan`` when there is none.
        details: the numbers behind it (recomputed residuals, active sets, ranks).
    """

    differentiable: bool | None
    reason: str
    rigor: str
    margin: float
    details: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.rigor not in RIGORS:
            raise InvalidValueError(f"rigor: expected one of {RIGORS}, got {self.rigor!r}", field="rigor")

    def __bool__(self) -> bool:
        return self.differentiable is True

    def require(self) -> None:
        """Raise :class:`NotDifferentiableError` unless ``differentiable`` is ``True``."""
        if self.differentiable is not True:
            raise NotDifferentiableError(
                self.reason, field=self.details.get("field"), reason=self.reason,
                where=self.details.get("where"), margin=self.margin,
            )


def index_text(index) -> str:
    """``[3]`` or ``[1, 3]`` for a numpy index (plain ints, never ``np.int64(3)``)."""
    return "[" + ", ".join(str(int(i)) for i in index) + "]"


def as_data(value: Any, name: str, shape: tuple[int, ...]) -> tuple[np.ndarray, bool]:
    """Return ``(array, batched)``: ``value`` as floats of ``shape`` or ``(B,) + shape``.

    Raises:
        ShapeError: another shape; InvalidValueError: NaN or infinite entries (the first named).
    """
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidValueError(f"{name}: expected an array of numbers, got {type(value).__name__}",
                                field=name) from err
    if a.shape == shape:
        batched = False
    elif a.ndim == len(shape) + 1 and a.shape[1:] == shape:
        batched = True
    else:
        raise ShapeError(f"{name}: expected shape {shape} or (batch,) + {shape}, got {a.shape}",
                         field=name)
    bad = np.argwhere(~np.isfinite(a))
    if bad.size:
        raise InvalidValueError(f"{name}{index_text(bad[0])}: expected a finite number, got {a[tuple(bad[0])]}",
                                field=name)
    return a, batched


class Layer:
    """Base of the differentiable layers: ``forward``, stateless ``vjp``/``jvp``, shapes."""

    #: names of the data, in the order ``forward`` takes them
    data_names: tuple[str, ...] = ()

    @property
    def data_shapes(self) -> dict[str, tuple[int, ...]]:
        """``{name: shape}`` of one (unbatched) item of each datum, in argument order."""
        return dict(self._shapes)

    @property
    def output_shape(self) -> tuple[int, ...]:
        """Shape of one (unbatched) solution ``x``."""
        return self._output_shape

    def _batch(self, data: tuple) -> tuple[list[np.ndarray], list[bool], int | None]:
        if len(data) != len(self.data_names):
            raise InvalidValueError(
                f"data: expected {len(self.data_names)} arrays {self.data_names}, got {len(data)}",
                field="data")
        arrays, flags = [], []
        for value, name in zip(data, self.data_names):
            a, b = as_data(value, name, self._shapes[name])
            arrays.append(a)
            flags.append(b)
        sizes = {a.shape[0] for a, b in zip(arrays, flags) if b}
        if len(sizes) > 1:
            raise ShapeError(f"data: batched inputs disagree on the batch size: {sorted(sizes)}",
                             field="data")
        return arrays, flags, (sizes.pop() if sizes else None)

    def forward(self, *data: Any) -> LayerState:  # pragma: no cover - overridden
        """Solve the program at ``data`` and return the state that differentiates it."""
        raise NotImplementedError

    def vjp(self, *args: Any) -> tuple[np.ndarray, ...]:
        """``vjp(*data, g_x)``: forward solve, then the cotangents of the data (one call)."""
        if len(args) != len(self.data_names) + 1:
            raise InvalidValueError(
                f"vjp: expected the {len(self.data_names)} data {self.data_names} and g_x, got "
                f"{len(args)} arguments", field="g_x")
        return self.forward(*args[:-1]).vjp(args[-1])

    def jvp(self, *args: Any) -> np.ndarray:
        """``jvp(*data, *tangents)``: forward solve, then ``dx`` (``None`` tangents are zero)."""
        k = len(self.data_names)
        if len(args) != 2 * k:
            raise InvalidValueError(
                f"jvp: expected the data {self.data_names} and one tangent for each, got "
                f"{len(args)} arguments", field="tangents")
        return self.forward(*args[:k]).jvp(*args[k:])


class LayerState:
    """The forward solution ``x`` of a layer with what its derivatives need.

    Attributes:
        layer: the layer it came from.
        x: the solution, ``layer.output_shape`` or ``(B,) + layer.output_shape``.
        batch: the batch size, or ``None`` when no datum was batched.
        residuals: the KKT residuals of the forward solve, recomputed from the data.
    """

    layer: Layer
    x: np.ndarray
    batch: int | None
    residuals: dict

    def _require_accurate(self) -> None:
        """Raise :class:`NotDifferentiableError` when the forward solve's recomputed KKT residuals
        exceed ``FORWARD_RESIDUAL_TOL`` (a numerically singular system: its derivative would be
        a number about a point that was not found)."""
        worst = max(self.residuals.values(), default=0.0)
        if not worst <= FORWARD_RESIDUAL_TOL:
            reason = (f"the forward solve is inaccurate (relative KKT residual {worst:.3g} > "
                      f"{FORWARD_RESIDUAL_TOL:g}): the KKT matrix is numerically singular")
            raise NotDifferentiableError(reason, field="data", reason=reason, where="forward solve",
                                         margin=float(worst))

    def _cotangent(self, g: Any) -> np.ndarray:
        shape = self.layer.output_shape if self.batch is None else (self.batch,) + self.layer.output_shape
        a = np.asarray(g, dtype=float)
        if a.shape != shape:
            raise ShapeError(f"g_x: expected shape {shape} (the shape of x), got {a.shape}", field="g_x")
        if not np.all(np.isfinite(a)):
            raise InvalidValueError("g_x: contains NaN or inf", field="g_x")
        return a

    def _tangents(self, tangents: tuple) -> list[np.ndarray]:
        layer = self.layer
        if len(tangents) != len(layer.data_names):
            raise InvalidValueError(
                f"jvp: expected one tangent for each of {layer.data_names}, got {len(tangents)}",
                field="tangents")
        out = []
        for t, name in zip(tangents, layer.data_names):
            shape = layer._shapes[name]
            full = shape if self.batch is None else (self.batch,) + shape
            if t is None:
                out.append(np.zeros(full))
                continue
            a, batched = as_data(t, "d" + name, shape)
            if batched and self.batch is None:
                raise ShapeError(f"d{name}: batched tangent {a.shape} for an unbatched forward "
                                 f"solve (expected {shape})", field="d" + name)
            if batched and a.shape[0] != self.batch:
                raise ShapeError(f"d{name}: batch {a.shape[0]} != forward batch {self.batch}",
                                 field="d" + name)
            out.append(np.broadcast_to(a, full).copy())
        return out

    def _reduce(self, grads: list[np.ndarray], flags: list[bool]) -> tuple[np.ndarray, ...]:
        """Sum the cotangents of unbatched data over the batch axis."""
        if self.batch is None:
            return tuple(grads)
        return tuple(g if b else g.sum(axis=0) for g, b in zip(grads, flags))

    def vjp(self, g_x: Any) -> tuple[np.ndarray, ...]:  # pragma: no cover - overridden
        """Cotangents ``(dL/dtheta_1, ...)`` for ``g_x = dL/dx``."""
        raise NotImplementedError

    def jvp(self, *tangents: Any) -> np.ndarray:  # pragma: no cover - overridden
        """``dx = J (dtheta_1, ...)``."""
        raise NotImplementedError


def relative(value: float, *scales: float) -> float:
    """``value / (1 + max(scales))``: the relative residual used throughout."""
    return float(value) / (1.0 + max((abs(float(s)) for s in scales), default=0.0))


def inf_norm(a: np.ndarray) -> float:
    return float(np.abs(a).max(initial=0.0))


def finite_or_nan(v: float) -> float:
    return float(v) if math.isfinite(v) else float("nan")
