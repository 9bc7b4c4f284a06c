"""The finite-difference trace predictor of ORTSF (eq:predict_discrete, alg:ortsf step 1).

.. math::  P(R(t), R(t-h)) = R(t) + \\delta\\,\\frac{R(t) - R(t-h)}{h}
           = (1 + r)\\,R(t) - r\\,R(t-h), \\qquad r = \\delta / h

``delta`` (``horizon_s``) is the prediction horizon (the expected system delay) and ``h``
(``history_s``) the history window. ``P`` is linear in the history ``H = (R(t), R(t-h))``, so
its exact Lipschitz constant with respect to the history is the operator norm of
``[(1 + r) I, -r I]``:

- ``norm="euclidean"`` (``||H|| = sqrt(||R(t)||^2 + ||R(t-h)||^2)``): ``sqrt((1+r)^2 + r^2)``;
- ``norm="max"`` (``||H|| = max(||R(t)||, ||R(t-h)||)``): ``1 + 2 r``;
- ``norm="current"`` (only ``R(t)`` perturbed, the past held): ``1 + r``.

:meth:`FiniteDifferencePredictor.attaining_histories` returns two histories on which the
constant is attained (equality, not just a bound). The paper states ``L_P = 1 + delta L_phi``
(eq:lipschitz_predictor); which of these that matches is for the claim to decide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from onnverify.errors import ControlDesignError, InvalidValueError, ShapeError

__all__ = ["FiniteDifferencePredictor", "HistoryNorm"]

HistoryNorm = Literal["euclidean", "max", "current"]
_NORMS = ("euclidean", "max", "current")


def _positive(value: Any, field: str, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise InvalidValueError(f"{field}={value!r}: expected a finite number of seconds", field=field)
    v = float(value)
    if not math.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        expected = ">= 0" if allow_zero else "> 0"
        raise ControlDesignError(f"{field}={value!r}: expected a finite time in seconds {expected}", field=field)
    return v


@dataclass(frozen=True)
class FiniteDifferencePredictor:
    """``P(R(t), R(t-h)) = R(t) + horizon_s (R(t) - R(t-h)) / history_s`` (eq:predict_discrete).

    ``horizon_s`` (delta, >= 0) and ``history_s`` (h, > 0) are in seconds.
    """

    horizon_s: float
    history_s: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "horizon_s", _positive(self.horizon_s, "horizon_s", allow_zero=True))
        object.__setattr__(self, "history_s", _positive(self.history_s, "history_s"))

    @property
    def ratio(self) -> float:
        """``r = delta / h``."""
        return self.horizon_s / self.history_s

    def predict(self, current: Any, previous: Any) -> np.ndarray:
        """``R_pred(t + delta)`` from ``R(t)`` and ``R(t - h)`` (arrays of equal shape)."""
        x = np.asarray(current, dtype=float)
        y = np.asarray(previous, dtype=float)
        if x.shape != y.shape:
            raise ShapeError(f"previous: expected shape {x.shape} (that of current), got {y.shape}", field="previous")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise InvalidValueError("current/previous: the trace contains NaN or infinite values", field="current")
        r = self.ratio
        return (1.0 + r) * x - r * y

    def predict_trace(self, times_s: Any, states: Any) -> np.ndarray:
        """Predict from a sampled trace: ``states[k]`` at ``times_s[k]`` (increasing).

        Uses the last sample as ``R(t)`` and the sample at ``t - history_s`` (which must be
        one of the times, to 1e-9 relative) as ``R(t - h)``.
        """
        t = np.asarray(times_s, dtype=float)
        s = np.asarray(states, dtype=float)
        if t.ndim != 1 or t.size < 2 or s.shape[:1] != t.shape:
            raise ShapeError(f"states: expected {t.size} samples matching times_s, got shape {s.shape}", field="states")
        if np.any(np.diff(t) <= 0):
            raise InvalidValueError("times_s: expected strictly increasing times", field="times_s")
        target = t[-1] - self.history_s
        k = int(np.argmin(np.abs(t - target)))
        if abs(t[k] - target) > 1e-9 * max(1.0, abs(target)):
            raise InvalidValueError(
                f"times_s: no sample at t - h = {target!r} (nearest {t[k]!r}); resample the trace", field="times_s"
            )
        return self.predict(s[-1], s[k])

    def predict_scene(self, current: Any, previous: Any) -> Any:
        """Predict a scene's semantic states (and edge signal) from two scenes of one trace.

        ``current`` and ``previous`` are :class:`onnverify.Scene` objects with the same nodes
        and edges; returns ``current`` with ``states`` and ``x_hat`` replaced by predictions.
        """
        if getattr(current, "node_ids", None) != getattr(previous, "node_ids", None):
            raise ShapeError("previous: the two scenes have different nodes", field="previous")
        states = self.predict(current.states, previous.states)
        signal = self.predict(current.x_hat, previous.x_hat)
        return current.replace_states(states).replace_signal(signal)

    # -- Lipschitz constant --------------------------------------------------------------
    def lipschitz_constant(self, *, norm: HistoryNorm = "euclidean") -> float:
        """The exact Lipschitz constant of ``P`` with respect to the history in ``norm`` (see module)."""
        r = self.ratio
        if norm == "euclidean":
            return math.hypot(1.0 + r, r)
        if norm == "max":
            return 1.0 + 2.0 * r
        if norm == "current":
            return 1.0 + r
        raise InvalidValueError(f"norm={norm!r}: expected one of {_NORMS}", field="norm")

    def attaining_histories(
        self, *, shape: tuple[int, ...] = (1,), norm: HistoryNorm = "euclidean"
    ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """Two histories ``H1 = (R1(t), R1(t-h))`` and ``H2 = (R2(t), R2(t-h))`` with
        ``||P(H1) - P(H2)|| = lipschitz_constant(norm) * ||H1 - H2||`` exactly (up to rounding).

        ``H2`` is zero; ``H1`` is the unit direction that the operator stretches most.
        """
        self.lipschitz_constant(norm=norm)  # validates norm
        e = np.zeros(shape)
        e.flat[0] = 1.0
        r = self.ratio
        if norm == "euclidean":
            c = math.hypot(1.0 + r, r)
            h1 = ((1.0 + r) / c * e, -r / c * e)
        elif norm == "max":
            h1 = (e.copy(), -e)
        else:
            h1 = (e.copy(), np.zeros(shape))
        zero = (np.zeros(shape), np.zeros(shape))
        return h1, zero

    @staticmethod
    def history_distance(h1: tuple[Any, Any], h2: tuple[Any, Any], *, norm: HistoryNorm = "euclidean") -> float:
        """``||H1 - H2||`` in the history norm ``norm``."""
        a = np.linalg.norm(np.asarray(h1[0], dtype=float) - np.asarray(h2[0], dtype=float))
        b = np.linalg.norm(np.asarray(h1[1], dtype=float) - np.asarray(h2[1], dtype=float))
        if norm == "euclidean":
            return float(math.hypot(a, b))
        if norm == "max":
            return float(max(a, b))
        if norm == "current":
            if b != 0:
                raise InvalidValueError("norm='current': the two histories must share R(t-h)", field="h2")
            return float(a)
        raise InvalidValueError(f"norm={norm!r}: expected one of {_NORMS}", field="norm")
