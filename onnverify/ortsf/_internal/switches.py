"""The closed-form law of the closed-loop RHP root count over the delay (stability switches).

For ``chi(s) = D(s) + N(s) e^{-s tau}`` (def:loop_gain_delay) a root is on the imaginary axis at
``s = j w`` (``w > 0``) iff ``|L0(jw)| = 1`` and ``arg L0(jw) - w tau = -pi mod 2 pi``: at a gain
crossover ``w_i`` and the delays ``tau_{i,k} = (phi_i + 2 pi k)/w_i``,
``phi_i = (arg L0(j w_i) + pi) mod 2 pi``, ``k = 0, 1, ...``.

Direction (Cooke and van den Driessche 1986). At a simple root, ``chi_s = D (tau - theta' + j g')``
and ``chi_tau = s D`` with ``g = log |L0(jw)|``, ``theta = arg L0(jw)`` (Cauchy-Riemann gives
``d/dx log|L0| = theta'``), so ``ds/dtau = -j w / (a + j g')`` with ``a = tau - theta'(w)`` and
``Re ds/dtau = -w g'/(a^2 + g'^2)``: ``sign Re ds/dtau = -sign g'(w_i) = sign F'(w_i)`` for
``F = |D|^2 - |N|^2``. A pair enters the RHP (+2) where ``|L0|`` decreases through 1 and leaves
(-2) where it increases, the same for every ``k``. Where ``F`` touches 0 without changing sign
(a tangential crossover, ``F' = 0``) the pair touches the axis and returns: direction 0, and near
the touch ``Re s ~ g / a``, so it stays on the side ``sign(g) sign(a)``. The direction is read
from the exact sign of ``F`` on both sides (multiplicity handled).

The origin: ``chi(0) = D(0) + N(0)`` does not depend on the delay. After removing a common
factor ``s^m`` of ``N`` and ``D`` (``m`` roots at 0 for every delay), if ``D1(0) + N1(0) = 0``
there is one more root at 0 for every delay, and a real root passes through 0 where
``c1(tau) = D1'(0) + N1'(0) - tau N1(0)`` vanishes, in the direction ``sign(N1(0)/chi1''(0))``
(``s ~ -2 c1/c2``). Roots fixed at the origin count as unstable (``Re s >= 0``).

Neutral loops (biproper): ``|L(j inf)| >= 1`` gives infinitely many roots with
``Re s >= log|L(j inf)|/tau`` for every ``tau > 0``; ``|L(j inf)| < 1`` keeps the count finite
and the switch analysis holds.

The count at any ``tau > 0`` that is not a switch is then
``Z(tau) = C + sum_i d_i n_i(tau) + d_0 [tau > tau_0]`` with ``n_i = floor((tau w_i - phi_i)/2pi) + 1``
switches of crossover ``i`` below ``tau``: a fixed number of operations whatever the delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

from onnverify._internal.lazy import LazyModule

flint = LazyModule("flint")  # imported on first use (its import costs more than this package)
import numpy as np

from onnverify.errors import DelayError, OverBudgetError
from onnverify.ortsf._internal.loop import TWO_PI, ScaledLoop

__all__ = ["Crossover", "SwitchLaw", "switch_law"]

MAX_SWITCHES = 200_000  # switches a chart may enumerate
_REL = 64 * np.finfo(float).eps  # a delay this close (in units of its own phase) is at a switch


@dataclass(frozen=True)
class Crossover:
    """A gain crossover ``w`` [rad/s] and its switch sequence."""

    w: float
    phi: float  # (arg L0(jw) + pi) mod 2pi in [0, 2pi); exactly 0 for a root on the axis at tau = 0
    direction: int  # +2 enters the RHP as tau increases, -2 leaves, 0 tangential touch
    g_sign: int  # sign of log|L0| beside a tangential crossover (+1: |L0| > 1 on both sides)
    dtheta_s: float  # d/dw arg L0(jw) at w, in [s]

    def side_before(self, tau: float) -> int:
        """Side (+1 RHP, -1 LHP, 0 undecided) the pair is on just before ``tau`` (a switch delay)."""
        if self.direction:
            return -1 if self.direction > 0 else 1
        a = tau - self.dtheta_s
        return 0 if a == 0 else (self.g_sign if a > 0 else -self.g_sign)

    def side_after(self, tau: float) -> int:
        if self.direction:
            return 1 if self.direction > 0 else -1
        return self.side_before(tau)

    def delay(self, k: int | np.ndarray) -> float | np.ndarray:
        return (self.phi + TWO_PI * np.asarray(k, dtype=float)) / self.w


@dataclass(frozen=True)
class SwitchLaw:
    """Everything the closed-form count needs, from one design (delays in [s], frequencies in rad/s)."""

    neutral_unbounded: bool  # biproper with |L(j inf)| >= 1
    closed_at_zero: int  # roots of D + N with Re s >= 0 (multiplicity)
    crossovers: tuple[Crossover, ...]
    constant: int  # C of Z(tau) = C + sum d_i n_i(tau) + d_0 [tau > tau_0]
    origin_delay_s: float | None  # tau_0: a real root passes through s = 0 (None: never, tau >= 0)
    origin_direction: int  # d_0 = +1 / -1

    # -- the closed form -------------------------------------------------------------------
    def _members(self, tau: float) -> tuple[list[tuple[Crossover, int]], bool]:
        """The crossovers switching at ``tau`` (with their k), and whether the origin switches there."""
        members = []
        for c in self.crossovers:
            n, frac = _branch(tau, c)
            # at a switch to rounding (the tolerance is capped: past ~1e10 switches a float delay
            # cannot single one out, and the count of the interval beside it is reported)
            tol = 1e-6 if n > 2**40 else min(_REL * max(1.0, n), 1e-6)
            if frac <= tol and n >= 0:
                members.append((c, n))
            elif 1.0 - frac <= tol and n + 1 >= 0:
                members.append((c, n + 1))
        t0 = self.origin_delay_s
        at_origin = t0 is not None and t0 > 0 and abs(tau - t0) <= _REL * t0
        return members, at_origin

    def _strict_count(self, tau: float, members: list[tuple[Crossover, int]], at_origin: bool) -> int:
        total = self.constant
        switching = {id(c): k for c, k in members}
        for c in self.crossovers:
            if not c.direction:
                continue
            if id(c) in switching:
                n = switching[id(c)]  # the switches k' < k
            else:
                fl, _ = _branch(tau, c)
                n = fl + 1 if fl >= 0 else 0
            total += c.direction * n
        t0 = self.origin_delay_s
        if t0 is not None and tau > t0 and not at_origin:
            total += self.origin_direction
        return total

    def count(self, tau: float) -> float:
        """Closed-loop roots with ``Re s >= 0`` at ``tau`` (inf for a neutral loop, tau > 0)."""
        if tau == 0.0:
            return float(self.closed_at_zero)
        if self.neutral_unbounded:
            return math.inf
        members, at_origin = self._members(tau)
        before = self._strict_count(tau, members, at_origin)
        _check(before, tau)
        extra = sum(2 for c, _ in members if c.side_before(tau) <= 0)  # came from the LHP (or undecided)
        if at_origin and self.origin_direction > 0:
            extra += 1
        try:
            return float(before + extra)
        except OverflowError:  # a count beyond the float range (a delay of ~1e300 s) rounds to inf
            return math.inf

    # -- enumeration -------------------------------------------------------------------------
    @cached_property
    def transversal(self) -> tuple[Crossover, ...]:
        return tuple(c for c in self.crossovers if c.direction)

    def switch_list(self, max_delay_s: float) -> list[tuple[float, float, int, int]]:
        """``(delay_s, omega_rad_s, k, direction)`` of every switch on ``[0, max_delay_s]``, ascending."""
        total = 0.0
        for c in self.crossovers:
            total += max(0.0, math.floor((max_delay_s * c.w - c.phi) / TWO_PI) + 1)
        if total > MAX_SWITCHES:
            raise OverBudgetError(
                f"max_delay_s={max_delay_s!r}: the chart would list {total:.3g} stability switches "
                f"(more than {MAX_SWITCHES}); ask for a smaller range (the count at any single delay "
                "is available in closed form: rhp_root_count)",
                field="max_delay_s",
            )
        out: list[tuple[float, float, int, int]] = []
        for c in self.crossovers:
            y = (max_delay_s * c.w - c.phi) / TWO_PI
            kmax = math.floor(y + _REL * max(1.0, abs(y)))  # a switch at max_delay_s to rounding is in
            if kmax < 0:
                continue
            ks = np.arange(kmax + 1)
            ds = c.delay(ks)
            for k, d in zip(ks.tolist(), ds.tolist()):
                if d <= max_delay_s * (1 + _REL):
                    out.append((float(d), c.w, int(k), c.direction))
        t0 = self.origin_delay_s
        if t0 is not None and 0 <= t0 <= max_delay_s:
            out.append((float(t0), 0.0, 0, self.origin_direction))
        out.sort(key=lambda t: (t[0], t[1]))
        return out

    def lower_bound_line(self) -> tuple[float, float]:
        """``(b0, S)`` with ``Z(tau) >= b0 + S tau`` for every tau > 0 off the switches."""
        S = sum(c.direction * c.w for c in self.transversal) / TWO_PI
        b0 = self.constant + min(0, self.origin_direction if self.origin_delay_s is not None else 0)
        b0 += sum(c.direction for c in self.transversal if c.direction < 0)
        b0 -= sum(c.direction * c.phi for c in self.transversal) / TWO_PI
        return b0, S


def _branch(tau: float, c: Crossover) -> tuple[int, float]:
    """``(floor(y), y - floor(y))`` for ``y = (tau w - phi)/2pi`` (exact ball arithmetic past 2^40)."""
    with np.errstate(over="ignore"):
        y = (tau * c.w - c.phi) / TWO_PI
    if abs(y) < 2.0**40:
        fl = math.floor(y)
        return fl, y - fl
    bits = 96 + int(math.log2(tau) + math.log2(c.w))
    with flint.ctx.workprec(bits):
        v = (flint.arb(tau) * flint.arb(c.w) - flint.arb(c.phi)) / (2 * flint.arb.pi())
        fl = v.floor()
        return int(fl.unique_fmpz()), float((v - fl).mid())


def _check(count: int, tau: float) -> None:
    if count < 0:
        raise ArithmeticError(
            f"stability chart: negative closed-loop RHP root count {count} at delay {tau!r} s; the crossing "
            "directions or the count at zero delay are inconsistent (an internal error: please report the design)"
        )


def _orders(asc: list[flint.fmpq]) -> int:
    for i, c in enumerate(asc):
        if c != 0:
            return i
    return len(asc)


def _origin(core: ScaledLoop) -> tuple[float | None, int]:
    """``(tau_0, d_0)``: the delay at which a real root passes through s = 0, and its direction."""
    n = core.exact.N.coeffs()
    d = core.exact.D.coeffs()
    on, od = _orders(n), _orders(d)
    if on != od:
        return None, 0
    m = on
    n1, d1 = n[m:], d[m:]

    def c(p: list[flint.fmpq], k: int) -> flint.fmpq:
        return p[k] if k < len(p) else flint.fmpq(0)

    if c(d1, 0) + c(n1, 0) != 0:
        return None, 0
    N0 = c(n1, 0)
    tau0 = (c(d1, 1) + c(n1, 1)) / N0
    if tau0 < 0:
        return None, 0
    c2 = 2 * c(d1, 2) + 2 * c(n1, 2) - 2 * tau0 * c(n1, 1) + tau0 * tau0 * N0
    if c2 == 0:
        from onnverify.errors import ControlDesignError

        raise ControlDesignError(
            f"open loop: a triple closed-loop root at s = 0 at delay {float(tau0):.6g} s is not supported",
            field="open_loop",
        )
    q = N0 / c2
    return float(tau0), (1 if q > 0 else -1)


def switch_law(core: ScaledLoop) -> SwitchLaw:
    """Build the law from the exact roots of ``core`` (cache it per design)."""
    ex = core.exact
    h_num, h_den = ex.N.coeffs()[-1], ex.D.coeffs()[-1]
    neutral = ex.N.degree() == ex.D.degree() and abs(h_num) >= abs(h_den)
    open0, axis, m0 = ex.zero_delay_roots()
    closed0 = open0 + m0 + 2 * sum(r.multiplicity for r in axis)

    crossovers = []
    roots = core.gain_crossover_roots
    axis_w = [r.w for r in axis]
    for r in roots:
        direction = (r.sign_above - r.sign_below)  # F from - to +: +2 (|L0| decreasing through 1)
        direction = 2 if direction > 0 else (-2 if direction < 0 else 0)
        g_sign = -r.sign_above if r.sign_above else -r.sign_below  # F > 0 <=> |L0| < 1 <=> g < 0
        L = complex(core.L0(r.w / core.w0))
        phi = (math.atan2(L.imag, L.real) + math.pi) % TWO_PI
        if any(abs(r.w - w) <= 1e-9 * r.w for w in axis_w):
            phi = 0.0  # L0(j w) = -1 exactly: a root on the axis at zero delay
        crossovers.append(Crossover(r.w, phi, direction, int(g_sign), core.phase_derivative_s(r.w)))
    for w in axis_w:
        if not any(abs(c.w - w) <= 1e-9 * w for c in crossovers):
            raise ArithmeticError(f"a closed-loop root on the axis at j{w:.6g} at zero delay is not at a gain crossover")
    tau0, d0 = _origin(core)

    # Z(0+) from the closed count at zero: the on-axis pairs that move left, and the origin root
    after0 = closed0
    for c in crossovers:
        if c.phi == 0.0 and c.side_after(0.0) < 0:
            after0 -= 2
    if tau0 == 0.0 and d0 < 0:
        after0 -= 1
    constant = after0 - sum(c.direction for c in crossovers if c.phi == 0.0) - (d0 if tau0 == 0.0 else 0)
    law = SwitchLaw(bool(neutral), int(closed0), tuple(crossovers), int(constant), tau0, d0)
    return law
