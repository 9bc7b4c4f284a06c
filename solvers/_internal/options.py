"""Validation of the keyword arguments shared by every backend."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from solvers.errors import InvalidOptionError

__all__ = ["WarmStart", "check_max_iter", "check_options", "check_time_limit", "check_warm_start"]


@dataclass(frozen=True)
class WarmStart:
    """A starting point: ``x`` and, when known, the multipliers (``None`` where unknown)."""

    x: np.ndarray
    y: np.ndarray | None = None
    z: np.ndarray | None = None
    z_box: np.ndarray | None = None


def check_warm_start(warm_start: Any, n: int, n_eq: int, n_ineq: int) -> WarmStart | None:
    """Normalize ``warm_start=`` (``None``, a Solution, or a length-``n`` primal guess)."""
    if warm_start is None:
        return None
    if hasattr(warm_start, "x") and hasattr(warm_start, "z_box"):
        if warm_start.x is None:
            raise InvalidOptionError(
                "warm_start: expected a Solution with a primal point, got one with x=None",
                field="warm_start",
            )
        sol = warm_start
        parts = [(sol.x, n, "x"), (sol.y, n_eq, "y"), (sol.z, n_ineq, "z"), (sol.z_box, n, "z_box")]
    else:
        parts = [(warm_start, n, "x")]
    out: dict[str, np.ndarray | None] = {}
    for value, length, name in parts:
        if value is None:
            out[name] = None
            continue
        try:
            arr = np.array(value, dtype=float).reshape(-1)
        except (TypeError, ValueError) as err:
            raise InvalidOptionError(
                f"warm_start.{name}: expected a numeric vector, got {type(value).__name__}",
                field="warm_start",
            ) from err
        if arr.shape != (length,) or not np.all(np.isfinite(arr)):
            raise InvalidOptionError(
                f"warm_start.{name}: expected {length} finite values, got shape {arr.shape}"
                f"{'' if np.all(np.isfinite(arr)) else ' with NaN/inf'}",
                field="warm_start",
            )
        out[name] = arr
    return WarmStart(**out)  # type: ignore[arg-type]


def check_max_iter(max_iter: Any) -> int | None:
    """``max_iter=``: ``None`` or a positive integer."""
    if max_iter is None:
        return None
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise InvalidOptionError(
            f"max_iter={max_iter!r}: expected a positive integer or None", field="max_iter"
        )
    return int(max_iter)


def check_time_limit(time_limit_s: Any) -> float | None:
    """``time_limit_s=``: ``None`` or a positive finite number of seconds."""
    if time_limit_s is None:
        return None
    if (
        isinstance(time_limit_s, bool)
        or not isinstance(time_limit_s, (int, float, np.floating, np.integer))
        or not math.isfinite(time_limit_s)
        or time_limit_s <= 0
    ):
        raise InvalidOptionError(
            f"time_limit_s={time_limit_s!r}: expected a positive number of seconds or None",
            field="time_limit_s",
        )
    return float(time_limit_s)


def check_options(options: Any) -> dict[str, Any]:
    """``options=``: ``None`` or a dict of native options passed to the backend verbatim."""
    if options is None:
        return {}
    if not isinstance(options, dict) or not all(isinstance(k, str) for k in options):
        raise InvalidOptionError(
            f"options={options!r}: expected a dict of native option names to values",
            field="options",
        )
    return dict(options)
