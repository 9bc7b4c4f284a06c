"""Loop designs: plant, controller, compensator and delay in unity negative feedback.

The open loop of a :class:`LoopDesign` is (def:loop_gain_delay, eq:plant_delay)

.. math::  L(s) = C_{delay}(s)\\, C(s)\\, G(s)\\, e^{-s\\,\\Delta t}

with SISO python-control parts. The rational part ``L0 = N/D`` is kept as the *uncancelled*
product of the parts' numerators and denominators, so a pole-zero cancellation between parts
(a hidden mode) still shows in the closed-loop characteristic ``D(s) + N(s) e^{-s dt}``.
A part may be improper (a PD controller) as long as ``L0`` is proper.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from onnverify.errors import (
    ControlDesignError,
    DelayError,
    ImproperSystemError,
    InvalidValueError,
    MIMOError,
    SceneFileError,
)
from onnverify.ortsf._internal.poly import trim

if TYPE_CHECKING:  # python-control (and the pyplot it imports) is loaded on first use
    import control

__all__ = ["DESIGN_SCHEMA", "LoopDesign", "as_transfer_function", "check_delay", "load_design"]

DESIGN_SCHEMA = "onnverify.design/1"
_PARTS = ("plant", "controller", "compensator")


def check_delay(delay_s: Any, *, field: str = "delay_s") -> float:
    """Validate a delay in seconds: a finite real number >= 0 (raises :class:`DelayError`)."""
    if isinstance(delay_s, bool) or not isinstance(delay_s, (int, float, np.floating, np.integer)):
        raise DelayError(f"{field}={delay_s!r}: expected a finite number of seconds >= 0", field=field)
    value = float(delay_s)
    if not math.isfinite(value) or value < 0:
        raise DelayError(f"{field}={delay_s!r}: expected a finite number of seconds >= 0", field=field)
    return value


def _coefficients(values: Any, field: str) -> np.ndarray:
    from onnverify._internal.scene_validate import reject_complex

    try:
        reject_complex(values, field)
    except InvalidValueError as err:
        raise ControlDesignError(str(err), field=field) from None
    if isinstance(values, (bool, np.bool_)) or (
        isinstance(values, (list, tuple)) and any(isinstance(v, (bool, np.bool_)) for v in values)
    ):
        raise ControlDesignError(f"{field}: expected numbers, got a boolean coefficient", field=field)
    try:
        arr = np.asarray(values, dtype=float)
    except (TypeError, ValueError) as err:
        raise ControlDesignError(f"{field}: expected a list of numbers, got {values!r}", field=field) from err
    if arr.ndim != 1 or arr.size == 0:
        raise ControlDesignError(
            f"{field}: expected a non-empty 1-D list of coefficients (highest power first), got shape {arr.shape}",
            field=field,
        )
    if not np.all(np.isfinite(arr)):
        raise ControlDesignError(f"{field}: coefficients must be finite, got {arr.tolist()}", field=field)
    return arr


def as_transfer_function(part: Any, *, field: str = "part") -> control.TransferFunction:
    """A SISO python-control ``TransferFunction`` from a TF, a StateSpace, a number or ``(num, den)``.

    Raises :class:`MIMOError` for several inputs/outputs and :class:`ControlDesignError` for
    empty, non-finite or all-zero coefficient lists.
    """
    import control

    if isinstance(part, control.StateSpace):
        if part.ninputs != 1 or part.noutputs != 1:
            raise MIMOError(f"{field}: expected a SISO system, got {part.noutputs}x{part.ninputs}", field=field)
        if not part.isctime():
            raise ControlDesignError(f"{field}: expected a continuous-time system, got dt={part.dt}", field=field)
        part = control.ss2tf(part)
    if isinstance(part, control.TransferFunction):
        if part.ninputs != 1 or part.noutputs != 1:
            raise MIMOError(f"{field}: expected a SISO system, got {part.noutputs}x{part.ninputs}", field=field)
        if not part.isctime():
            raise ControlDesignError(f"{field}: expected a continuous-time system, got dt={part.dt}", field=field)
        num, den = part.num[0][0], part.den[0][0]
    elif isinstance(part, (int, float, np.floating, np.integer)) and not isinstance(part, bool):
        num, den = [float(part)], [1.0]
    elif isinstance(part, (tuple, list)) and len(part) == 2:
        num, den = part
    else:
        raise ControlDesignError(
            f"{field}: expected a python-control TransferFunction/StateSpace, a number or (num, den), "
            f"got {type(part).__name__}",
            field=field,
        )
    num = trim(_coefficients(num, f"{field}.num"))
    den = trim(_coefficients(den, f"{field}.den"))
    if not np.any(den):
        raise ControlDesignError(f"{field}.den: the denominator is identically zero", field=f"{field}.den")
    return control.TransferFunction(num, den)


def _rational_at(num: np.ndarray, den: np.ndarray, s: np.ndarray) -> np.ndarray:
    """``N(s)/D(s)`` (descending coefficients) without spurious overflow: both polynomials are
    scaled to unit max coefficient, evaluated in ``s`` where ``|s| <= 1`` and reversed in ``1/s``
    elsewhere (``p(s) = s^deg p_rev(1/s)``), so inf/inf = NaN cannot arise from a gain of 1e300 or a
    high frequency; the result overflows only where the true value does."""
    kn, kd = float(np.max(np.abs(num))), float(np.max(np.abs(den)))
    if kn == 0.0:
        return np.zeros(np.shape(s), dtype=complex)
    n, d = num / kn, den / kd
    s = np.asarray(s, dtype=complex)
    out = np.empty(s.shape, dtype=complex)
    small = np.abs(s) <= 1.0
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        out[small] = np.polyval(n, s[small]) / np.polyval(d, s[small])
        big = s[~small]
        inv = 1.0 / big
        out[~small] = big ** (n.size - d.size) * np.polyval(n[::-1], inv) / np.polyval(d[::-1], inv)
        return out * (kn / kd)


def _num_den(tf: control.TransferFunction) -> tuple[np.ndarray, np.ndarray]:
    return trim(np.asarray(tf.num[0][0], dtype=float)), trim(np.asarray(tf.den[0][0], dtype=float))


@dataclass(frozen=True, eq=False)
class LoopDesign:
    """A SISO loop in unity negative feedback with open loop ``L = C_delay C G e^{-s delay_s}``.

    Parameters
    ----------
    plant, controller, compensator:
        python-control ``TransferFunction``/``StateSpace`` (SISO, continuous), a number, or a
        ``(num, den)`` pair of coefficient lists (highest power first). ``controller`` defaults
        to 1 and ``compensator`` to none. Parts are stored as ``TransferFunction``.
    delay_s:
        The loop delay ``Delta t`` in [s] (eq:plant_delay), finite and >= 0.
    name:
        A label used in reports (default ``""``); not used in any computation.
    metadata:
        Free-form, JSON-serializable mapping carried along with the design (provenance,
        units of the plant's signals, ...); written by :meth:`to_dict`, and a design file's
        top-level ``"description"`` is stored here as ``metadata["description"]``. It is not
        used in any computation, but it counts in equality (``==`` compares :meth:`to_dict`).
        Default: empty.

    Raises :class:`MIMOError`, :class:`ControlDesignError`, :class:`DelayError`, and
    :class:`ImproperSystemError` when the rational open loop is improper.
    """

    plant: Any
    controller: Any = 1.0
    compensator: Any = None
    delay_s: float = 0.0
    name: str = ""
    metadata: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "plant", as_transfer_function(self.plant, field="plant"))
        object.__setattr__(self, "controller", as_transfer_function(self.controller, field="controller"))
        if self.compensator is not None:
            object.__setattr__(self, "compensator", as_transfer_function(self.compensator, field="compensator"))
        object.__setattr__(self, "delay_s", check_delay(self.delay_s))
        if not isinstance(self.name, str):
            raise ControlDesignError(f"name={self.name!r}: expected a string", field="name")
        num, den = self.open_loop_num, self.open_loop_den
        if not np.any(num):
            zero = next((k for k, p in (("plant", self.plant), ("controller", self.controller),
                                         ("compensator", self.compensator))
                         if p is not None and not np.any(_num_den(p)[0])), None)
            if zero is None:  # no part is zero: their product underflows
                raise ControlDesignError("open loop: the numerator C_delay*C*G is identically zero in floating "
                                         "point (the parts' coefficients underflow); rescale them", field="plant.num")
            raise ControlDesignError(f"{zero}.num: identically zero, so the open loop's numerator C_delay*C*G is "
                                     "identically zero (no loop to analyze)", field=f"{zero}.num")
        if num.size > den.size:
            raise ImproperSystemError(
                f"open loop L = C_delay*C*G is improper: numerator degree {num.size - 1} > denominator "
                f"degree {den.size - 1}; a part may be improper only if the product is proper",
                field="open_loop",
                numerator_degree=num.size - 1,
                denominator_degree=den.size - 1,
            )

    # -- the rational open loop ---------------------------------------------------------
    @property
    def parts(self) -> tuple[control.TransferFunction, ...]:
        """The non-empty parts in loop order (compensator, controller, plant)."""
        items = [self.compensator, self.controller, self.plant]
        return tuple(p for p in items if p is not None)

    @cached_property
    def open_loop_num(self) -> np.ndarray:
        """Numerator N of ``L0 = N/D`` (descending), the uncancelled product of the parts' numerators."""
        out = np.ones(1)
        for p in self.parts:
            out = np.convolve(out, _num_den(p)[0])
        return trim(out)

    @cached_property
    def open_loop_den(self) -> np.ndarray:
        """Denominator D of ``L0 = N/D`` (descending), the uncancelled product of the parts' denominators."""
        out = np.ones(1)
        for p in self.parts:
            out = np.convolve(out, _num_den(p)[1])
        return trim(out)

    @property
    def order(self) -> int:
        """Degree of D: the order of the (uncancelled) rational open loop."""
        return int(self.open_loop_den.size - 1)

    @property
    def is_biproper(self) -> bool:
        return self.open_loop_num.size == self.open_loop_den.size

    def open_loop(self) -> control.TransferFunction:
        """The rational part ``L0 = C_delay C G`` (no delay) as a TransferFunction."""
        import control

        return control.TransferFunction(self.open_loop_num, self.open_loop_den)

    def frequency_response(self, omega_rad_s: Any, *, delay_s: float | None = None) -> np.ndarray:
        """``L(j w) = L0(j w) e^{-j w dt}`` with the delay exact (``delay_s`` defaults to the design's)."""
        dt = self.delay_s if delay_s is None else check_delay(delay_s)
        w = np.asarray(omega_rad_s, dtype=float)
        s = 1j * w
        return _rational_at(self.open_loop_num, self.open_loop_den, s) * np.exp(-s * dt)

    # -- derived designs ----------------------------------------------------------------
    def with_delay(self, delay_s: float) -> LoopDesign:
        return LoopDesign(self.plant, self.controller, self.compensator, delay_s, self.name, dict(self.metadata))

    def with_compensator(self, compensator: Any) -> LoopDesign:
        return LoopDesign(self.plant, self.controller, compensator, self.delay_s, self.name, dict(self.metadata))

    # -- serialization ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The JSON design-file form (schema ``onnverify.design/1``); :meth:`from_dict` inverts it."""

        def part(p: control.TransferFunction | None) -> dict[str, list[float]] | None:
            if p is None:
                return None
            num, den = _num_den(p)
            return {"num": [float(x) for x in num], "den": [float(x) for x in den]}

        return {
            "schema": DESIGN_SCHEMA,
            "name": self.name,
            "plant": part(self.plant),
            "controller": part(self.controller),
            "compensator": part(self.compensator),
            "delay_s": self.delay_s,
            "metadata": dict(self.metadata),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, path: str | None = None) -> LoopDesign:
        """Build a design from its JSON form, validating every field (errors name the field)."""
        if not isinstance(data, Mapping):
            raise SceneFileError(f"design: expected a JSON object, got {type(data).__name__}", field="", path=path)
        schema = data.get("schema", DESIGN_SCHEMA)
        if schema != DESIGN_SCHEMA:
            raise SceneFileError(f"schema: expected {DESIGN_SCHEMA!r}, got {schema!r}", field="schema", path=path)
        unknown = sorted(set(data) - {"schema", "name", "description", "delay_s", "metadata", *_PARTS})
        if unknown:
            raise SceneFileError(f"design: unknown field(s) {unknown}", field=unknown[0], path=path)
        if "plant" not in data or data["plant"] is None:
            raise SceneFileError("plant: required field missing", field="plant", path=path)
        parts: dict[str, Any] = {}
        for name in _PARTS:
            value = data.get(name)
            if value is None:
                parts[name] = None
                continue
            if not isinstance(value, Mapping) or set(value) != {"num", "den"}:
                got = sorted(value) if isinstance(value, Mapping) else type(value).__name__
                raise SceneFileError(f"{name}: expected an object with 'num' and 'den' lists, got {got}", field=name, path=path)
            for key in ("num", "den"):
                if not isinstance(value[key], list) or not all(
                    isinstance(x, (int, float)) and not isinstance(x, bool) for x in value[key]
                ):
                    raise ControlDesignError(f"{name}.{key}: expected a list of numbers, got {value[key]!r}", field=f"{name}.{key}")
            parts[name] = (value["num"], value["den"])
        metadata = data.get("metadata", {})
        if metadata is None:
            metadata = {}
        if not isinstance(metadata, Mapping):
            raise SceneFileError(f"metadata: expected an object, got {type(metadata).__name__}", field="metadata", path=path)
        for key in ("name", "description"):
            if key in data and not isinstance(data[key], str):
                raise SceneFileError(f"{key}: expected a string, got {type(data[key]).__name__}", field=key, path=path)
        if isinstance(data.get("delay_s"), bool):
            raise SceneFileError("delay_s: expected a number of seconds, got a boolean", field="delay_s", path=path)
        if "description" in data:
            metadata = {**metadata, "description": data["description"]}
        return cls(
            plant=parts["plant"],
            controller=parts["controller"] if parts["controller"] is not None else 1.0,
            compensator=parts["compensator"],
            delay_s=data.get("delay_s", 0.0),
            name=str(data.get("name", "")),
            metadata=metadata,
        )

    @classmethod
    def from_file(cls, path: str | Path) -> LoopDesign:
        """Load a JSON design file (schema in the README, "Design files")."""
        from onnverify._internal.jsonfile import load_json_file

        p = Path(path)
        return cls.from_dict(load_json_file(p, kind="design"), path=str(p))

    def to_file(self, path: str | Path) -> Path:
        """Write the design as an indented JSON design file (schema ``onnverify.design/1``);
        returns the path. :meth:`from_file` reads it back equal."""
        p = Path(path)
        p.write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")
        return p

    def save(self, path: str | Path) -> Path:
        """Deprecated alias of :meth:`to_file` (every file type has ``from_file``/``to_file`` since 0.2)."""
        import warnings

        warnings.warn("LoopDesign.save is deprecated; use LoopDesign.to_file", DeprecationWarning, stacklevel=2)
        return self.to_file(path)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LoopDesign):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = object.__hash__

    def __repr__(self) -> str:
        return (
            f"LoopDesign(name={self.name!r}, order={self.order}, delay_s={self.delay_s!r}, "
            f"L0=({self.open_loop_num.tolist()})/({self.open_loop_den.tolist()}))"
        )


def load_design(path: str | Path) -> LoopDesign:
    """Load a JSON design file (schema ``onnverify.design/1``); alias of :meth:`LoopDesign.from_file`.

    Args:
        path: path of the JSON file (``str`` or :class:`pathlib.Path`).

    Raises :class:`SceneFileError` for an unreadable file, invalid JSON, an unknown schema or
    field, or a missing plant; the errors of :class:`LoopDesign` for invalid parts or delay.
    """
    return LoopDesign.from_file(path)

