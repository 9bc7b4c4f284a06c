"""The exact stability chart of a delayed loop over the delay (stability switches).

For ``L(s) = L0(s) e^{-s dt}`` (def:loop_gain_delay) the closed-loop characteristic function
``chi(s) = D(s) + N(s) e^{-s dt}`` has a root on the imaginary axis only at a gain crossover
``w_i`` (``|L0(j w_i)| = 1``) and only at the delays

.. math::  \\tau_{i,k} = (\\phi_i + 2 \\pi k)/\\omega_i, \\quad
           \\phi_i = (\\arg L0(j\\omega_i) + \\pi) \\bmod 2\\pi, \\quad k = 0, 1, \\dots

(the smallest of them is the exact delay margin of prop:delay_margin's setting). At each one a
conjugate pair crosses the axis in the direction ``sign F'(w_i)``, ``F = |D(jw)|^2 - |N(jw)|^2``
(Cooke and van den Driessche 1986; derived in :mod:`onnverify.ortsf._internal.switches`): into
the right half plane where ``|L0|`` decreases through 1 (+2), out of it where ``|L0|`` increases
(-2), a touch without crossing where ``F`` does not change sign (0). Starting from the exact count
at zero delay (the roots of ``D + N``), the count on every interval between switches follows
by adding directions: the chart below, in closed form and with a cost independent of the size
of the delay (``floor((tau w_i - phi_i)/2pi) + 1`` switches of crossover ``i`` lie below ``tau``).
Every crossover is a certified root of an exact polynomial (:mod:`._internal.exact`), so none is
missed. A negative count would be an internal inconsistency and raises ``ArithmeticError``.

Neutral loops (biproper ``L0``): ``|L(j inf)| >= 1`` gives infinitely many RHP roots at every
delay > 0 (count ``inf``); ``|L(j inf)| < 1`` is handled like a retarded loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from onnverify.ortsf._internal.switches import _REL, SwitchLaw, _check
from onnverify.ortsf.design import LoopDesign, check_delay

__all__ = ["DelayInterval", "DelaySwitch", "StabilityChart", "stability_chart"]


@dataclass(frozen=True)
class DelaySwitch:
    """A delay at which closed-loop roots sit on the imaginary axis.

    Attributes:
        delay_s: ``tau_{i,k} = (phi_i + 2 pi k)/w_i`` in [s], ``phi_i = (arg L0(j w_i) + pi) mod 2pi``.
        omega_rad_s: the gain crossover ``w_i`` in [rad/s] where the roots cross (0 for a real
            root passing through ``s = 0``, possible only when ``D(0) + N(0) = 0``).
        k: the branch index ``k >= 0``.
        direction: +2 when a conjugate pair enters the right half plane as the delay increases,
            -2 when it leaves, 0 for a tangential touch (the pair returns to its side); +1/-1 for
            the real root through the origin.
    """

    delay_s: float
    omega_rad_s: float
    k: int
    direction: int


@dataclass(frozen=True)
class DelayInterval:
    """An open interval ``(lo_s, hi_s)`` of delays [s] with a constant closed-loop root count.

    ``rhp_roots`` counts the roots with ``Re s > 0`` there, and the roots fixed at ``s = 0``
    (when ``D(0) + N(0) = 0``) as unstable too: an integer value, or ``math.inf`` for a neutral
    loop with ``|L(j inf)| >= 1``. ``hi_s`` may be ``math.inf`` (the last interval of a chart made
    with ``max_delay_s=None``; see :attr:`StabilityChart.tail_count_is_minimum`). A degenerate
    interval ``lo_s == hi_s`` (from :meth:`StabilityChart.first_unstable`) is a single delay.
    """

    lo_s: float
    hi_s: float
    rhp_roots: float

    @property
    def stable(self) -> bool:
        return self.rhp_roots == 0

    def to_dict(self) -> dict[str, Any]:
        return {"lo_s": _j(self.lo_s), "hi_s": _j(self.hi_s), "rhp_roots": _j(self.rhp_roots), "stable": self.stable}


def _j(x: float) -> Any:
    return ("inf" if x > 0 else "-inf") if isinstance(x, float) and math.isinf(x) else x


@dataclass(frozen=True)
class StabilityChart:
    """The closed-loop RHP root count over the delay ``[0, max_delay_s]`` (made by :func:`stability_chart`).

    Attributes:
        max_delay_s: the chart lists every switch and interval on ``[0, max_delay_s]`` [s].
        rhp_roots_at_zero: roots of ``D + N`` (delay 0) with ``Re s >= 0``; a root on the axis at
            zero delay is also a switch at delay 0.
        switches: every :class:`DelaySwitch` with ``delay_s <= max_delay_s``, ascending (ties by
            frequency); switches of different crossovers may share a delay (their directions add).
        intervals: the open intervals between consecutive switch delays, consecutive, covering
            ``(0, max_delay_s]`` minus the switch delays (delay 0 is ``rhp_roots_at_zero``).
        tail_count_is_minimum: True for a chart made with ``max_delay_s=None`` whose last interval
            ``(max_delay_s, inf)`` holds switches that are not listed: beyond the last stability
            switch the loop is unstable at every delay (proven by ``Z(tau) >= b0 + S tau``, ``S =
            sum_i d_i w_i/2pi > 0``), and that interval's ``rhp_roots`` is the smallest count on it;
            :meth:`rhp_root_count` gives the exact count at any delay.
        _law: internal: the closed-form switch law
            (``onnverify.ortsf._internal.switches.SwitchLaw``) behind :meth:`rhp_root_count`;
            not part of the API, excluded from ``repr`` and ``==``.
    """

    max_delay_s: float
    rhp_roots_at_zero: float
    switches: tuple[DelaySwitch, ...]
    intervals: tuple[DelayInterval, ...]
    tail_count_is_minimum: bool = False
    _law: SwitchLaw = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    def rhp_root_count(self, delay_s: float) -> float:
        """Closed-loop roots with ``Re s >= 0`` at ``delay_s`` [s], in closed form (any finite delay).

        At a switch delay the roots on the axis count (as unstable); ``inf`` for a neutral loop
        with ``|L(j inf)| >= 1`` and ``delay_s > 0``.
        """
        return self._law.count(check_delay(delay_s))

    def is_stable(self, delay_s: float) -> bool:
        """No closed-loop root with ``Re s >= 0`` at ``delay_s`` [s]."""
        return self.rhp_root_count(delay_s) == 0

    def stable_intervals(self) -> tuple[tuple[float, float], ...]:
        """The open stable delay sets ``(lo_s, hi_s)``, ascending, merged where they touch at a stable
        delay (a switch delay is never stable, so intervals split by a switch stay apart)."""
        out: list[tuple[float, float]] = []
        for iv in self.intervals:
            if not iv.stable:
                continue
            if out and out[-1][1] == iv.lo_s and self._law.count(iv.lo_s) == 0:
                out[-1] = (out[-1][0], iv.hi_s)
            else:
                out.append((iv.lo_s, iv.hi_s))
        return tuple(out)

    def first_unstable(self, lo_s: float, hi_s: float) -> DelayInterval | None:
        """The first unstable interval, or switch delay (as ``DelayInterval(t, t, count)``), meeting
        ``[lo_s, hi_s)``; ``None`` when the loop is stable on all of it. Beyond ``max_delay_s`` of a
        bounded chart the chart is extended first."""
        lo, hi = check_delay(lo_s, field="lo_s"), float(hi_s)
        if not hi > lo:
            return None
        # covered: the chart's range (its last interval may end just below max_delay_s when a
        # switch falls on the end, so both count; an extended chart covers hi and never recurses)
        last = max(self.intervals[-1].hi_s, self.max_delay_s) if self.intervals else self.max_delay_s
        if hi > last and not math.isinf(last):
            # an unbounded range needs the half-line chart (a bounded one would list switches to inf)
            return stability_chart_from_law(self._law, None if math.isinf(hi) else hi).first_unstable(lo, hi)
        if lo <= 0.0 < hi and self.rhp_roots_at_zero > 0:
            return DelayInterval(0.0, 0.0, self.rhp_roots_at_zero)
        points = sorted({s.delay_s for s in self.switches if s.delay_s > 0})
        events: list[DelayInterval] = []
        j = 0
        for iv in self.intervals:
            while j < len(points) and points[j] <= iv.lo_s * (1 + _REL):
                t = points[j]
                events.append(DelayInterval(t, t, self._law.count(t)))
                j += 1
            events.append(iv)
        for ev in events:
            meets = (lo <= ev.lo_s < hi) if ev.lo_s == ev.hi_s else (ev.lo_s < hi and ev.hi_s > lo)
            if meets and not ev.stable:
                return ev
        return None

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible form (``inf`` written as ``"inf"``)."""
        return {
            "max_delay_s": _j(self.max_delay_s),
            "rhp_roots_at_zero": _j(self.rhp_roots_at_zero),
            "switches": [
                {"delay_s": s.delay_s, "omega_rad_s": s.omega_rad_s, "k": s.k, "direction": s.direction}
                for s in self.switches
            ],
            "intervals": [iv.to_dict() for iv in self.intervals],
            "stable_intervals": [[_j(a), _j(b)] for a, b in self.stable_intervals()],
            "tail_count_is_minimum": self.tail_count_is_minimum,
        }


def _groups(switches: list[tuple[float, float, int, int]]) -> list[tuple[float, int]]:
    """``(delay, summed direction)`` per distinct switch delay (ties within rounding merged)."""
    out: list[tuple[float, int]] = []
    for d, _, _, direction in switches:
        if out and d - out[-1][0] <= _REL * max(d, 1e-300):
            out[-1] = (out[-1][0], out[-1][1] + direction)
        else:
            out.append((d, direction))
    return out


def _count_after_zero(law: SwitchLaw) -> int:
    c = law.constant + sum(x.direction for x in law.crossovers if x.phi == 0.0)
    if law.origin_delay_s == 0.0:
        c += law.origin_direction
    return c


def _intervals(law: SwitchLaw, groups: list[tuple[float, int]], end: float) -> list[DelayInterval]:
    count = _count_after_zero(law)
    _check(count, 0.0)
    out: list[DelayInterval] = []
    lo = 0.0
    for d, direction in groups:
        if d <= 0.0:
            continue
        out.append(DelayInterval(lo, d, float(count)))
        count += direction
        _check(count, d)
        lo = d
    if end - lo > _REL * end:  # no sliver when the last switch is at the end to rounding
        out.append(DelayInterval(lo, end, float(count)))
    # the incremental counts must equal the closed form (an independent path through the law)
    for iv in out[:3] + out[-3:]:
        mid = 0.5 * (iv.lo_s + iv.hi_s) if math.isfinite(iv.hi_s) else iv.lo_s + 1.0 + iv.lo_s
        if law.count(mid) != iv.rhp_roots and not math.isinf(iv.hi_s):
            raise ArithmeticError(f"stability chart: the interval count {iv.rhp_roots} disagrees with the closed form at {mid!r} s")
    return out


def _switch_objects(sw: list[tuple[float, float, int, int]]) -> tuple[DelaySwitch, ...]:
    return tuple(DelaySwitch(d, w, k, direction) for d, w, k, direction in sw)


def stability_chart_from_law(law: SwitchLaw, max_delay_s: float | None) -> StabilityChart:
    """The chart of a :class:`SwitchLaw` on ``[0, max_delay_s]`` (``None``: see :func:`stability_chart`)."""
    zero = float(law.closed_at_zero)
    if law.neutral_unbounded:
        end = math.inf if max_delay_s is None else max_delay_s
        ivs = (DelayInterval(0.0, end, math.inf),) if end > 0 else ()
        return StabilityChart(0.0 if max_delay_s is None else max_delay_s, zero, (), ivs, False, law)
    if max_delay_s is not None:
        sw = law.switch_list(max_delay_s)
        ivs = _intervals(law, _groups(sw), max_delay_s)
        return StabilityChart(max_delay_s, zero, _switch_objects(sw), tuple(ivs), False, law)
    b0, S = law.lower_bound_line()
    if S <= 0:  # no transversal crossover: the count changes only at the origin switch, if any
        T = law.origin_delay_s or 0.0
        sw = law.switch_list(T)
        ivs = _intervals(law, _groups(sw), T)
        tail = law.count(T + 1.0 + T) if T > 0 or law.crossovers else law.count(1.0)
        ivs.append(DelayInterval(T, math.inf, float(tail)))
        return StabilityChart(T, zero, _switch_objects(sw), tuple(ivs), False, law)
    t_star = max(0.0, (1.0 - b0) / S)  # Z(tau) >= 1 for every tau > t_star
    sw = law.switch_list(t_star)
    groups = _groups(sw)
    ivs = _intervals(law, groups, t_star)
    stable_ends = [iv.hi_s for iv in ivs if iv.stable]
    T = stable_ends[-1] if stable_ends else 0.0
    tail = [iv.rhp_roots for iv in ivs if iv.lo_s >= T]
    m = min(tail, default=float(_count_after_zero(law)) if T == 0.0 else math.inf)
    t2 = (m - b0) / S
    if t2 > t_star:  # below t2 a count smaller than m is not excluded by the bound yet
        ivs2 = _intervals(law, _groups(law.switch_list(t2)), t2)
        m = min([iv.rhp_roots for iv in ivs2 if iv.lo_s >= T] or [m])
    keep_sw = [s for s in sw if s[0] <= T * (1 + _REL)] if T > 0 else [s for s in sw if s[0] == 0.0]
    keep_iv = [iv for iv in ivs if iv.hi_s <= T * (1 + _REL)] if T > 0 else []
    keep_iv.append(DelayInterval(T, math.inf, float(m)))
    return StabilityChart(T, zero, _switch_objects(keep_sw), tuple(keep_iv), True, law)


def stability_chart(design: LoopDesign, *, max_delay_s: float | None = None) -> StabilityChart:
    """The exact stability chart of ``design`` over the delay (see the module docstring).

    Args:
        design: the :class:`LoopDesign`; its own ``delay_s`` is ignored (the chart covers delays).
        max_delay_s: the chart covers ``[0, max_delay_s]`` [s]. ``None`` (default): up to the
            last stability switch, the end of the last stable interval (0 if the loop is stable at
            no delay > 0). Past it the count keeps changing but never reaches 0 again (every
            gain crossover adds its switches periodically and the destabilizing ones dominate:
            ``Z(tau) >= b0 + S tau`` with ``S > 0``), so the last interval is ``(max_delay_s, inf)``
            with the smallest count on it (``tail_count_is_minimum``). With no crossover that
            changes the count the last interval is ``(max_delay_s, inf)`` with the constant count.

    Raises :class:`OverBudgetError` (field ``max_delay_s``) when the range holds more than
    200 000 switches, :class:`DelayError` for a negative or non-finite ``max_delay_s``.
    """
    from onnverify.errors import ControlDesignError
    from onnverify.ortsf.analysis import switch_law_of

    if not isinstance(design, LoopDesign):
        raise ControlDesignError(f"design: expected a LoopDesign, got {type(design).__name__}", field="design")
    bound = None if max_delay_s is None else check_delay(max_delay_s, field="max_delay_s")
    return stability_chart_from_law(switch_law_of(design), bound)
