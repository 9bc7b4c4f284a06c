"""Helpers of the control claims: the design codec, loop quantities, plots, certified roots.

The certified root (:func:`certified_rhp_root`) is the highest-rigor recheck available for an
instability: a root of the closed-loop characteristic quasi-polynomial
``chi(s) = D(s) + N(s) e^{-s dt}`` enclosed by the Krawczyk operator in ``flint.acb`` ball
arithmetic (every coefficient and the delay are binary64 numbers, so exact inputs) with its
real part certified positive. Existence follows from Brouwer's theorem: the Krawczyk operator
``K(X) = m - chi(m)/d + (1 - chi'(X)/d)(X - m)`` of a box ``X`` with ``K(X) ⊆ X`` contains a root.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from certificates.core import Rigor
from certificates.errors import ClaimInputError

__all__ = [
    "abs2_exact",
    "ball_min",
    "bode_plot",
    "axis_sup_float",
    "certified_axis_sup",
    "certified_chart",
    "certified_gain_margin",
    "certified_in_hinf",
    "certified_rhp_root",
    "certified_stable",
    "chain",
    "chart_plot",
    "decode_design",
    "encode_design",
    "first_order",
    "nyquist_plot",
    "paper_numbers_design",
    "perturbed",
    "pm_balls",
    "robust_radius",
    "servo_design",
    "unstable_witness",
]


def encode_design(design: Any) -> dict[str, Any]:
    from onnverify.ortsf import LoopDesign

    if not isinstance(design, LoopDesign):
        raise ClaimInputError(f"input: expected an onnverify.ortsf.LoopDesign, got {type(design).__name__}", field="input")
    return design.to_dict()


def decode_design(data: Mapping[str, Any]) -> Any:
    from onnverify.ortsf import LoopDesign

    return LoopDesign.from_dict(data)


def servo_design() -> Any:
    """The bundled robot-joint servo (examples/designs/servo_delay.json), built in code."""
    import control as ct

    from onnverify.ortsf import LoopDesign, ortsf_compensator

    J, B, kp, td = 0.05, 0.2, 4.0, 0.15
    return LoopDesign(
        ct.tf([1.0], [J, B, 0.0]),
        ct.tf([kp * td, kp], [td / 10, 1.0]),
        ortsf_compensator(0.02, 2.0).transfer_function,
        delay_s=0.02,
        name="servo_delay",
    )


def paper_numbers_design() -> Any:
    """A loop realizing eq:delay_numeric's figures: ``||G||_inf = 0.8``, ``K_c = ||C||_inf = 1.2``,
    nominal gain margin ``gamma = 2.5``, with the delay 0.9 s (inside the claimed 0.954 s).

    ``G = 0.8 (1 - T s)/((1 + T s)(1 + s))`` (|G| <= 0.8, peak at w = 0), ``C = 1.2``; ``T``
    solves ``2 atan(w T) + atan(w) = pi`` at the w where ``|C G| = 1/2.5``.
    """
    import control as ct

    from onnverify.ortsf import LoopDesign

    w = math.sqrt((0.96 * 2.5) ** 2 - 1.0)
    T = math.tan((math.pi - math.atan(w)) / 2) / w
    plant = ct.tf([-0.8 * T, 0.8], np.polymul([T, 1.0], [1.0, 1.0]).tolist())
    return LoopDesign(plant, 1.2, None, delay_s=0.9, name="paper_numbers")


def _grid(design: Any, centre: list[float], n: int = 300) -> np.ndarray:
    finite = [c for c in centre if c and math.isfinite(c)]
    mid = math.exp(np.mean(np.log(finite))) if finite else 1.0
    return np.logspace(math.log10(mid) - 2.5, math.log10(mid) + 1.5, n)


def nyquist_plot(design: Any, *, delay_s: float, delay_margin_s: float | None, crossovers: list[float], title: str) -> dict[str, Any]:
    w = _grid(design, crossovers)
    L = design.frequency_response(w, delay_s=delay_s)
    keep = np.abs(L) < 1e3
    return {
        "type": "nyquist",
        "title": title,
        "omega_rad_s": w[keep].tolist(),
        "re": L.real[keep].tolist(),
        "im": L.imag[keep].tolist(),
        "delay_s": float(delay_s),
        "delay_margin_s": None if delay_margin_s is None or not math.isfinite(delay_margin_s) else float(delay_margin_s),
    }


def bode_plot(design: Any, *, delay_s: float, crossovers: list[float], title: str) -> dict[str, Any]:
    from onnverify.ortsf.analysis import scaled_loop

    w = _grid(design, crossovers)
    core = scaled_loop(design)
    mag = 20 * np.log10(np.maximum(np.abs(design.frequency_response(w, delay_s=0.0)), 1e-300))
    phase = np.degrees(core.phase0(w / core.w0) - w * delay_s)
    return {
        "type": "bode",
        "title": title,
        "omega_rad_s": w.tolist(),
        "mag_db": mag.tolist(),
        "phase_deg": phase.tolist(),
        "crossovers_rad_s": [float(c) for c in crossovers],
        "delay_s": float(delay_s),
    }


def chain(design: Any) -> Any:
    """``C = C_delay * C``: everything in the loop but the plant."""
    return design.controller if design.compensator is None else design.compensator * design.controller


def _chi(num: np.ndarray, den: np.ndarray, dt: float, s: complex) -> tuple[complex, complex]:
    n, d = np.polyval(num, s), np.polyval(den, s)
    dn, dd = np.polyval(np.polyder(num), s) if num.size > 1 else 0.0, np.polyval(np.polyder(den), s) if den.size > 1 else 0.0
    e = np.exp(-s * dt)
    return d + n * e, dd + (dn - dt * n) * e


def certified_rhp_root(num: Any, den: Any, delay_s: float, start: complex) -> tuple[bool | None, complex]:
    """Certify a root of ``D(s) + N(s) e^{-s dt}`` with ``Re s > 0`` near ``start``.

    Returns ``(True, root)`` when a Krawczyk box in the open right half plane is proven to
    contain a root, ``(None, root)`` when the proof does not close (never ``False``: failing
    to enclose a root does not show there is none).
    """
    import flint

    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    dt = float(delay_s)
    s = complex(start)
    with np.errstate(all="ignore"):  # a diverging Newton run is abandoned, not reported
        for _ in range(60):
            f, df = _chi(num, den, dt, s)
            if df == 0 or not np.isfinite(f) or not np.isfinite(df):
                break
            step = f / df
            s -= step
            if not np.isfinite(s) or abs(step) <= 1e-15 * max(1.0, abs(s)):
                break
    if not (np.isfinite(s.real) and np.isfinite(s.imag)) or s.real <= 0:
        return None, s

    def horner(coeffs: np.ndarray, x: Any) -> Any:
        out = flint.acb(0)
        for c in coeffs:
            out = out * x + flint.acb(float(c))
        return out

    dnum = np.polyder(num) if num.size > 1 else np.zeros(1)
    dden = np.polyder(den) if den.size > 1 else np.zeros(1)
    for bits in (53, 128, 256):
        with flint.ctx.workprec(bits):
            m = flint.acb(s.real, s.imag)
            dtb = flint.arb(dt)
            for rel in (1e-12, 1e-10, 1e-8, 1e-6):
                r = rel * max(1.0, abs(s))
                X = flint.acb(flint.arb(s.real, r), flint.arb(s.imag, r))

                def chi(x: Any) -> Any:
                    return horner(den, x) + horner(num, x) * (-x * dtb).exp()

                def dchi(x: Any) -> Any:
                    e = (-x * dtb).exp()
                    return horner(dden, x) + (horner(dnum, x) - dtb * horner(num, x)) * e

                d = dchi(m)
                K = m - chi(m) / d + (1 - dchi(X) / d) * (X - m)
                if X.contains(K) and K.real > 0:
                    return True, s
    return None, s


def unstable_witness(design: Any, delay_s: float) -> tuple[bool | None, Rigor, str]:
    """Confirm instability at ``delay_s`` by a certified right-half-plane root (ball arithmetic),
    started from the rightmost pole of the converged Pade approximation."""
    from onnverify.ortsf import pade_closed_loop_poles

    num, den = np.trim_zeros(np.asarray(design.open_loop_num, dtype=float), "f"), np.trim_zeros(
        np.asarray(design.open_loop_den, dtype=float), "f")
    candidates: list[complex] = []
    if num.size == den.size and abs(num[0] / den[0]) > 1 and delay_s > 0:
        # a neutral chain: 1 + c e^{-s dt} = 0 with c = L(j inf) has roots (ln|c| - j(theta + 2 pi k))/dt,
        # which the true roots approach as k grows (tried first: Pade converges slowly on neutral loops)
        c = num[0] / den[0]
        theta = 0.0 if c < 0 else math.pi
        candidates += [complex(math.log(abs(c)), -(theta + 2 * math.pi * k)) / delay_s for k in (0, 1, 3, 10, 30, 100)]
    for p in candidates:
        ok, root = certified_rhp_root(design.open_loop_num, design.open_loop_den, delay_s, p)
        if ok:
            return True, Rigor.EXACT, f"closed-loop root enclosed at s = {root:.6g} (Re > 0) at delay {delay_s:.6g} s"
    pade = pade_closed_loop_poles(design, delay_s=delay_s)
    for p in sorted((p for p in pade.poles if p.real > 0), key=lambda p: -p.real)[:4]:
        ok, root = certified_rhp_root(design.open_loop_num, design.open_loop_den, delay_s, p)
        if ok:
            return True, Rigor.EXACT, f"closed-loop root enclosed at s = {root:.6g} (Re > 0) at delay {delay_s:.6g} s"
    # not proven: the float verdict stands unconfirmed, so the certificate must not say REFUTED
    return False, Rigor.EXACT, "no right-half-plane root could be enclosed"


def robust_radius(design: Any) -> tuple[float, float, complex]:
    """``(1/||M||_inf, w*, -1/M(jw*))`` with ``M = C e^{-s dt}/(1 + L)``: the peak found on a dense
    log grid and refined (a numerical sup; the refutation is rechecked on an explicit Delta G)."""
    from scipy.optimize import minimize_scalar

    from onnverify.ortsf.analysis import scaled_loop

    core = scaled_loop(design)
    chain_tf = chain(design)
    cn, cd = np.asarray(chain_tf.num[0][0], dtype=float), np.asarray(chain_tf.den[0][0], dtype=float)

    def M(w: Any) -> Any:
        s = 1j * np.asarray(w, dtype=float)
        L = design.frequency_response(w)
        return np.polyval(cn, s) / np.polyval(cd, s) * np.exp(-s * design.delay_s) / (1 + L)

    w = np.logspace(-4, 4, 8001) * core.w0
    mags = np.abs(M(w))
    i = int(np.argmax(mags))
    lo, hi = w[max(i - 1, 0)], w[min(i + 1, w.size - 1)]
    res = minimize_scalar(lambda x: -abs(complex(M(np.asarray([x]))[0])), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-12 * hi})
    w_star = float(res.x) if -res.fun > mags[i] else float(w[i])
    m = complex(M(np.asarray([w_star]))[0])
    return 1.0 / abs(m), w_star, -1.0 / m


def perturbed(design: Any, radius: float, w_star: float, target: complex) -> Any:
    """``G + Delta G`` with ``Delta G = +/- radius (a - s)/(a + s)`` matching ``arg(target)`` at ``w*``."""
    import control as ct

    from onnverify.ortsf import LoopDesign

    theta = math.atan2(target.imag, target.real)
    if abs(theta) < 1e-9 or abs(abs(theta) - math.pi) < 1e-9:
        dg = ct.tf([radius * (1.0 if abs(theta) < 1e-9 else -1.0)], [1.0])
    elif theta < 0:
        a = w_star / math.tan(-theta / 2)
        dg = ct.tf([-radius, radius * a], [1.0, a])
    else:
        a = w_star / math.tan((math.pi - theta) / 2)
        dg = ct.tf([radius, -radius * a], [1.0, a])
    return LoopDesign(design.plant + dg, design.controller, design.compensator, delay_s=design.delay_s,
                      name=f"{design.name}+DeltaG")


def abs2_exact(desc: np.ndarray, w: Fraction) -> Fraction:
    """``|p(j w)|^2`` exactly for binary64 coefficients (highest power first) and rational w."""
    re, im = Fraction(0), Fraction(0)
    n = len(desc) - 1
    for i, c in enumerate(desc):
        k = n - i
        term = Fraction(float(c)) * w**k
        if k % 4 == 0:
            re += term
        elif k % 4 == 1:
            im += term
        elif k % 4 == 2:
            re -= term
        else:
            im -= term
    return re * re + im * im


def pm_balls(design: Any, crossovers: list[float], phase_margins_deg: list[float], delay_s: float) -> list[Any] | None:
    """Ball enclosures of ``PM_i(dt) = 180 + arg L0(j w_i) - w_i dt`` (degrees) at every crossover,
    each crossover first bracketed by an exact sign change of ``|N|^2 - |D|^2``; ``None`` if a
    bracket cannot be certified."""
    import flint

    from certificates import exact

    num, den = design.open_loop_num, design.open_loop_den
    out = []
    for w, pm in zip(crossovers, phase_margins_deg):
        rho = 1e-9
        lo, hi = Fraction(w) * (1 - Fraction(rho)), Fraction(w) * (1 + Fraction(rho))
        g_lo = abs2_exact(num, lo) - abs2_exact(den, lo)
        g_hi = abs2_exact(num, hi) - abs2_exact(den, hi)
        if g_lo == 0 or g_hi == 0 or (g_lo > 0) == (g_hi > 0):
            return None
        with flint.ctx.workprec(128):
            wb = flint.arb(w, w * rho * 1.0000001)
            value = -exact.freq_response(num, den, wb)  # -L0: its argument is PM near 0, away from the cut
            arg = exact.phase_rad(value)
            k = round((math.radians(pm) - float(arg.mid())) / (2 * math.pi))
            ball = (arg + 2 * k * flint.arb.pi() - wb * flint.arb(delay_s)) * 180 / flint.arb.pi()
        out.append(ball)
    return out


def trim(coefficients: Any) -> np.ndarray:
    """Descending polynomial coefficients without their leading (highest-power) zeros; the zero
    polynomial keeps one coefficient."""
    c = np.trim_zeros(np.ravel(np.asarray(coefficients, dtype=float)), "f")
    return c if c.size else np.zeros(1)


def ball_min(balls: list[Any]) -> tuple[float, float]:
    return min(float(b.lower()) for b in balls), min(float(b.upper()) for b in balls)


def first_order(comp: Any) -> tuple[Fraction, Fraction, Fraction] | None:
    """``(K_c, alpha, T)`` exactly (Fractions of the binary64 coefficients) when
    ``comp = K_c (1 + alpha T s)/(1 + T s)``, else ``None``."""
    num, den = trim(np.asarray(comp.num[0][0], dtype=float)), trim(np.asarray(comp.den[0][0], dtype=float))
    if den.size != 2 or num.size > 2:
        return None
    a1, a0 = Fraction(float(den[0])), Fraction(float(den[1]))
    b1, b0 = (Fraction(float(num[0])), Fraction(float(num[1]))) if num.size == 2 else (Fraction(0), Fraction(float(num[0])))
    if a0 == 0 or b0 == 0:
        return None
    k_c, T = b0 / a0, a1 / a0
    if T == 0:
        return None
    return k_c, (b1 / b0) / T, T


# --------------------------------------------------------------------------- certified loop quantities
#
# The exact recheck of Theorem 4 recomputes every quantity of its bound from the design's
# binary64 coefficients (each one a dyadic rational, so the polynomials below are exact):
# the phase crossovers as the real roots of Im(N(jw) conj D(jw)) isolated by FLINT
# (``fmpq_poly.complex_roots``: certified isolating balls, real roots with an exactly zero
# imaginary part), |L| there in ball arithmetic, the axis suprema ||C||_inf and ||G||_inf from
# the isolated critical points of |H(jw)|^2, and the stability chart over delay from the
# isolated gain crossovers (roots of |D|^2 - |N|^2), the signs of its derivative there, and the
# crossing delays (arg(-L0(jw_i)) + 2 pi k)/w_i as balls. ``None`` means "could not be decided".

_PRECISIONS = (64, 128, 256, 512)


def _fq(value: float) -> Any:
    import flint

    f = Fraction(float(value))
    return flint.fmpq(f.numerator, f.denominator)


def _poly(desc: Any) -> Any:
    """The exact ``fmpq_poly`` of binary64 coefficients given highest power first."""
    import flint

    c = trim(np.asarray(desc, dtype=float))
    return flint.fmpq_poly([_fq(v) for v in c[::-1]])


def _jw_parts(p: Any) -> tuple[Any, Any]:
    """``(R, I)`` with ``p(jw) = R(w) + j I(w)``, exact polynomials in ``w``."""
    import flint

    re, im = [0] * (p.degree() + 1), [0] * (p.degree() + 1)
    for k, c in enumerate(p.coeffs()):
        sign = 1 if k % 4 in (0, 1) else -1
        (re if k % 2 == 0 else im)[k] = sign * c
    return flint.fmpq_poly(re), flint.fmpq_poly(im)


def _even_to_x(p: Any) -> Any:
    """An even polynomial in ``w`` as a polynomial in ``x = w^2``."""
    import flint

    return flint.fmpq_poly(p.coeffs()[::2])


def _abs2_x(p: Any) -> Any:
    """``|p(j sqrt(x))|^2`` as an exact polynomial in ``x``."""
    re, im = _jw_parts(p)
    return _even_to_x(re * re + im * im)


def _positive_roots(p: Any) -> list[tuple[Any, int]] | None:
    """Certified isolating balls of the real roots ``> 0`` of the nonzero polynomial ``p``, with
    their multiplicities (at the current working precision); ``None`` if undecidable here."""
    coeffs = p.coeffs()
    m = next(i for i, c in enumerate(coeffs) if c != 0)
    q = type(p)(coeffs[m:])  # the root 0 removed exactly
    if q.degree() < 1:
        return []
    out = []
    for root, mult in q.complex_roots():
        if not root.imag.is_zero():
            continue
        if root.real > 0:
            out.append((root.real, mult))
        elif not root.real < 0:
            return None
    return out


def _sign(value: Any) -> int | None:
    if value > 0:
        return 1
    if value < 0:
        return -1
    return None


def certified_stable(num: Any, den: Any) -> tuple[int, bool] | None:
    """``(roots with Re > 0, a root on the axis?)`` of ``D + N``: the closed loop at zero delay,
    from certified root isolation; ``None`` when a root cannot be placed."""
    import flint

    p = _poly(den) + _poly(num)
    for bits in _PRECISIONS:
        with flint.ctx.workprec(bits):
            roots = p.complex_roots() if p.degree() >= 1 else []
            signs = [_sign(r.real) for r, m in roots for _ in range(m)]
            if None not in signs:
                return sum(1 for s in signs if s > 0), False
            if p(0) == 0:
                return sum(1 for s in signs if s == 1), True
    return None


def certified_in_hinf(desc_den: Any) -> bool | None:
    """Every root of ``den`` has ``Re < 0`` (certified); ``None`` if one cannot be placed."""
    import flint

    p = _poly(desc_den)
    if p.degree() < 1:
        return True
    if p(0) == 0:
        return False
    for bits in _PRECISIONS:
        with flint.ctx.workprec(bits):
            signs = [_sign(r.real) for r, _ in p.complex_roots()]
            if None not in signs:
                return all(s < 0 for s in signs)
    return None


def certified_axis_sup(num: Any, den: Any) -> Any | None:
    """An ``arb`` enclosure of ``sup_{w >= 0} |N(jw)/D(jw)|`` (``w -> inf`` included), ``inf`` as
    ``float('inf')`` for an improper ``N/D`` or a pole on the axis, ``None`` if undecided."""
    import flint

    a, b = _abs2_x(_poly(num)), _abs2_x(_poly(den))
    if a.degree() < 0:
        return flint.arb(0)
    if a.degree() > b.degree() or b(0) == 0:
        return math.inf
    crit = a.derivative() * b - a * b.derivative()
    for bits in _PRECISIONS:
        with flint.ctx.workprec(bits):
            poles = _positive_roots(b)
            if poles is None:
                continue
            if poles:
                return math.inf
            values = [flint.arb(a(0) / b(0))]
            if a.degree() == b.degree():
                values.append(flint.arb(a.leading_coefficient() / b.leading_coefficient()))
            points = [] if crit.degree() < 1 else _positive_roots(crit)
            if points is None:
                continue
            arb_a, arb_b = flint.arb_poly(a), flint.arb_poly(b)
            values += [arb_a(x) / arb_b(x) for x, _ in points]
            # the sup lies in [max of the lower ends, max of the upper ends]
            lo = max((v.lower() for v in values), key=float)
            hi = max((v.upper() for v in values), key=float)
            ball = flint.arb.union(lo, hi)
            if float(ball.rad()) <= 1e-12 * max(1.0, float(ball.mid())):
                return ball.sqrt()
    return None


def certified_gain_margin(num: Any, den: Any) -> Any | None:
    """An ``arb`` enclosure of the upward gain margin of ``L0 = N/D`` at zero delay: ``min 1/|L0|``
    over every phase crossover with ``|L0| < 1``, ``w = 0`` and ``w -> inf`` included; ``inf``
    (the float) when there is none; ``None`` if undecided."""
    import flint

    N, D = _poly(num), _poly(den)
    rn, i_n = _jw_parts(N)
    rd, i_d = _jw_parts(D)
    im, re = i_n * rd - rn * i_d, rn * rd + i_n * i_d
    exact: list[Any] = []  # |L0| at the crossovers with an exact value
    n0, d0 = N(0), D(0)
    if d0 != 0 and n0 * d0 < 0:
        exact.append(abs(n0 / d0))
    if N.degree() == D.degree():
        r = N.leading_coefficient() / D.leading_coefficient()
        if r < 0:
            exact.append(abs(r))
    if im.degree() < 0:  # L0(jw) real at every w: a constant loop is the only one handled
        if N.degree() > 0 or D.degree() > 0:
            return None
        roots: list[tuple[Any, int]] = []
    for bits in _PRECISIONS:
        with flint.ctx.workprec(bits):
            roots = [] if im.degree() < 1 else _positive_roots(im)
            if roots is None:
                continue
            mags: list[Any] = [flint.arb(v) for v in exact]
            ok = True
            a_re, a_n2, a_d2 = flint.arb_poly(re), flint.arb_poly(rn * rn + i_n * i_n), flint.arb_poly(rd * rd + i_d * i_d)
            for w, _ in roots:
                s = _sign(a_re(w))
                d2 = a_d2(w)
                if s is None or not d2 > 0:
                    ok = False
                    break
                if s < 0:
                    mags.append((a_n2(w) / d2).sqrt())
            if not ok:
                continue
            below = []
            for m in mags:
                if m < 1:
                    below.append(1 / m)
                elif not m > 1:
                    ok = False
            if not ok:
                continue
            if not below:
                return math.inf
            best = below[0]
            for g in below[1:]:
                if g.upper() < best.upper():
                    best = g
            lo = min(float(g.lower()) for g in below)
            return flint.arb.union(flint.arb(lo), best.upper()) if lo < float(best.lower()) else best
    return None


@dataclass(frozen=True)
class ExactSwitch:
    """A crossing of the imaginary axis by closed-loop roots: at ``delay`` (an ``arb``, seconds)
    roots sit at ``+-j omega``; ``direction`` +2 enter the right half plane, -2 leave, 0 touch."""

    delay: Any
    omega: Any
    direction: int


@dataclass(frozen=True)
class ExactChart:
    """The certified stability chart of ``D(s) + N(s) e^{-s dt}`` on ``[0, horizon_s]``.

    ``rhp_at_zero``: roots with Re > 0 at zero delay; ``neutral_unstable``: ``|L(j inf)| > 1``
    (infinitely many right-half-plane roots at every delay > 0); ``switches``: every crossing
    with delay ``<= horizon_s``, sorted by the midpoint of its ball.
    """

    horizon_s: float
    rhp_at_zero: int
    neutral_unstable: bool
    switches: tuple[ExactSwitch, ...]
    crossovers: int = 0  # gain crossovers w > 0 (each gives switches at some delays, all > 0)
    complete_below_s: float = math.inf  # every switch below this delay is listed

    def clusters(self) -> list[tuple[Any, Any, int]] | None:
        """Switches grouped where their balls overlap: ``(lower, upper, total direction)``."""
        out: list[list[Any]] = []
        for sw in self.switches:
            lo, hi = sw.delay.lower(), sw.delay.upper()
            if out and not out[-1][1] < lo:
                out[-1][1] = max(out[-1][1], hi, key=float)
                out[-1][2] += sw.direction
            else:
                out.append([lo, hi, sw.direction])
        return [(a, b, int(c)) for a, b, c in out]

    def first_nonstable(self) -> Any | None:
        """A ball of the smallest delay > 0 at which the loop is not stable (``None``: none up to
        the horizon); 0 when it is not stable at zero delay or neutral-unstable."""
        import flint

        if self.rhp_at_zero or self.neutral_unstable:
            return flint.arb(0)
        return self.switches[0].delay if self.switches else None

    def first_unstable_interval(self, upto: Any) -> tuple[Any, Any, float] | None:
        """``(lo, hi, rhp roots)`` of the first open interval of delays below ``upto`` (an
        ``arb``, certified) on which roots lie in the right half plane, ``hi`` clipped to
        ``upto``'s lower end; ``None`` if there is none or the order cannot be certified."""
        import flint

        limit = upto.lower() if hasattr(upto, "lower") else flint.arb(upto)
        limit = min(limit, flint.arb(self.complete_below_s), key=float) if math.isfinite(self.complete_below_s) else limit
        if self.neutral_unstable:
            first = self.switches[0].delay.lower() if self.switches else limit
            return flint.arb(0), min(first, limit, key=float), math.inf
        count = self.rhp_at_zero
        groups = self.clusters() or []
        if count > 0:
            end = groups[0][0] if groups else limit
            return flint.arb(0), min(end, limit, key=float), float(count)
        for i, (_, hi, total) in enumerate(groups):
            count += total
            if count < 0:
                return None  # an internal contradiction, never clamped
            if not hi < limit:
                return None
            if count > 0:
                end = groups[i + 1][0] if i + 1 < len(groups) else limit
                return hi, min(end, limit, key=float), float(count)
        return None


def certified_chart(num: Any, den: Any, horizon_s: float) -> ExactChart | None:
    """The certified chart up to ``horizon_s`` (``inf``: the first two crossings of every
    crossover); ``None`` when a root, a crossing direction or a phase cannot be certified (a
    tangential or repeated crossing, |L(j inf)| = 1)."""
    import flint

    N, D = _poly(num), _poly(den)
    zero = certified_stable(num, den)
    if zero is None or zero[1]:
        return None
    neutral = False
    if N.degree() == D.degree():
        r = abs(N.leading_coefficient() / D.leading_coefficient())
        if r == 1:
            return None
        neutral = r > 1
    F = _abs2_x(D) - _abs2_x(N)
    if F.degree() < 0:
        return None
    dF = F.derivative()
    rn, i_n = _jw_parts(N)
    rd, i_d = _jw_parts(D)
    for bits in _PRECISIONS:
        with flint.ctx.workprec(bits):
            roots = _positive_roots(F)
            if roots is None or any(m != 1 for _, m in roots):
                if roots is not None:
                    return None  # a tangential or repeated crossover: no direction to certify
                continue
            switches: list[ExactSwitch] = []
            ok = True
            two_pi = 2 * flint.arb.pi()
            for x, _ in roots:
                direction = _sign(flint.arb_poly(dF)(x))
                w = x.sqrt()
                value = -(flint.acb(flint.arb_poly(rn)(w), flint.arb_poly(i_n)(w))
                          / flint.acb(flint.arb_poly(rd)(w), flint.arb_poly(i_d)(w)))
                if direction is None or value.real.contains(0) and value.imag.contains(0):
                    ok = False
                    break
                # arg(-L0) in [0, 2pi): from arg(L0) when -L0 lies in the left half plane (away from the cut)
                if value.real < 0:
                    phi = (-value).arg() + flint.arb.pi()
                elif value.imag > 0 or value.imag.is_zero() and value.real > 0:
                    phi = value.arg()
                elif value.imag < 0:
                    phi = value.arg() + two_pi
                else:
                    ok = False
                    break
                if not phi > 0:
                    ok = False  # phi = 0: a root on the axis at zero delay
                    break
                k = 0
                while True:
                    tau = (phi + k * two_pi) / w
                    if tau.lower() > horizon_s or (math.isinf(horizon_s) and k == 2):
                        break
                    switches.append(ExactSwitch(tau, w, 2 * direction))
                    k += 1
                    if len(switches) > 20000:
                        return None
            if not ok:
                continue
            switches.sort(key=lambda sw: float(sw.delay.mid()))
            complete = float(horizon_s) if math.isfinite(horizon_s) else min(
                (float((sw.delay + two_pi / sw.omega).lower()) for sw in switches), default=math.inf)
            if math.isinf(horizon_s):  # two switches per crossover: complete below the smallest third one
                switches = [sw for sw in switches if float(sw.delay.lower()) < complete]
            return ExactChart(float(horizon_s), zero[0], neutral, tuple(switches), len(roots), complete)
    return None


def axis_sup_float(system: Any) -> tuple[float, float]:
    """``(sup_{w >= 0} |H(jw)|, w_peak)`` in floating point, with no stability requirement (the
    L-infinity norm on the axis that ``|C(jw)| <= K_c`` bounds): ``inf`` for an improper system
    or a pole on the axis. The certified value is :func:`certified_axis_sup`."""
    from onnverify.ortsf.design import as_transfer_function

    tf = as_transfer_function(system, field="system")
    num, den = trim(np.asarray(tf.num[0][0], dtype=float)), trim(np.asarray(tf.den[0][0], dtype=float))
    if not np.any(num):
        return 0.0, 0.0
    if num.size > den.size:
        return math.inf, math.nan
    poles = np.roots(den) if den.size > 1 else np.zeros(0)
    scale = max(1.0, float(np.max(np.abs(poles)))) if poles.size else 1.0
    if poles.size and np.any(np.abs(poles.real) <= 1e-12 * scale):
        return math.inf, math.nan
    # the critical points of |H|^2 from the exact x-polynomials, their roots in floating point
    crit = _abs2_x(_poly(num)).derivative() * _abs2_x(_poly(den)) - _abs2_x(_poly(num)) * _abs2_x(_poly(den)).derivative()
    xs = [] if crit.degree() < 1 else np.roots([float(c) for c in crit.coeffs()[::-1]])
    ws = [0.0] + [math.sqrt(float(x.real)) for x in np.atleast_1d(xs) if abs(x.imag) <= 1e-9 * max(1.0, abs(x)) and x.real > 0]
    vals = [abs(np.polyval(num, 1j * w) / np.polyval(den, 1j * w)) for w in ws]
    best = int(np.argmax(vals))
    peak, w_peak = float(vals[best]), float(ws[best])
    if num.size == den.size and abs(num[0] / den[0]) > peak:
        return float(abs(num[0] / den[0])), math.inf
    return peak, w_peak


def chart_plot(intervals: list[tuple[float, float, float]], switches: list[tuple[float, int]],
               claimed_hi_s: float, horizon_s: float, title: str) -> dict[str, Any]:
    """A ``stability_chart`` plot (:mod:`certificates.plots`): the RHP root count on each open
    interval of delay ``(lo, hi, count)``, the switch delays with their direction, and the
    claimed range ``[0, claimed_hi_s)`` shaded."""
    def num(v: float) -> float | str:
        return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")

    return {
        "type": "stability_chart",
        "title": title,
        "lo_s": [float(a) for a, _, _ in intervals],
        "hi_s": [num(min(float(b), horizon_s)) for _, b, _ in intervals],
        "rhp_roots": [num(float(c)) for _, _, c in intervals],
        "switch_delays_s": [float(d) for d, _ in switches if d <= horizon_s],
        "switch_directions": [int(k) for d, k in switches if d <= horizon_s],
        "claimed_range_s": [0.0, num(float(claimed_hi_s))],
        "max_delay_s": float(horizon_s),
    }
