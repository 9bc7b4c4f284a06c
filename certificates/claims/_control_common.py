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
from typing import Any

import numpy as np

from certificates.errors import ClaimInputError

__all__ = [
    "bode_plot",
    "certified_rhp_root",
    "decode_design",
    "encode_design",
    "nyquist_plot",
    "paper_numbers_design",
    "servo_design",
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
    return np.logspace(math.log10(mid) - 3, math.log10(mid) + 2, n)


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
