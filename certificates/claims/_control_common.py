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
from fractions import Fraction
from typing import Any

import numpy as np

from certificates.core import Rigor
from certificates.errors import ClaimInputError

__all__ = [
    "abs2_exact",
    "ball_min",
    "bode_plot",
    "chain",
    "certified_rhp_root",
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

    pade = pade_closed_loop_poles(design, delay_s=delay_s)
    candidates = sorted((p for p in pade.poles if p.real > 0), key=lambda p: -p.real)
    for p in candidates[:4]:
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


def ball_min(balls: list[Any]) -> tuple[float, float]:
    return min(float(b.lower()) for b in balls), min(float(b.upper()) for b in balls)


def first_order(comp: Any) -> tuple[Fraction, Fraction, Fraction] | None:
    """``(K_c, alpha, T)`` exactly (Fractions of the binary64 coefficients) when
    ``comp = K_c (1 + alpha T s)/(1 + T s)``, else ``None``."""
    from onnverify.ortsf._internal.poly import trim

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
