"""Tune a lead compensator through the differentiable phase margin of the exact loop analysis.

Plant ``G(s) = 4 / (s (s + 1))`` behind a delay of ``0.1`` s (kept exact, ``e^{-j w dt}``). We want
the gain crossover at ``w_c = 2`` rad/s with a phase margin of 50 degrees. With the lead
``C(s) = K (1 + T_z s)/(1 + T_p s)`` parameterized by ``theta = log(K, T_z, T_p)`` we minimize

    J(theta) = (PM(theta) - 50)^2 + mu (180/pi)^2 log|L0(j w_c)|^2,

the phase margin at the *fixed* crossover ``w_c`` plus a term that keeps ``w_c`` the crossover,
with the exact gradient of :func:`onnverify.diff.lead_phase_margin` (scipy's BFGS, ``jac=True``).
The result is then checked by :func:`onnverify.ortsf.analyze_loop` on the tuned loop: its own
gain crossover and phase margin, and the tracked-crossover margin of the differentiable map.

Run: python examples/tune_lead_phase_margin.py [--target 50] [--crossover 2] [--delay 0.1]
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.optimize import minimize

from onnverify.diff import lead_phase_margin
from onnverify.ortsf import analyze_loop
from onnverify.ortsf.compensators import LeadLag

PLANT = ([4.0], [1.0, 1.0, 0.0])


def run(*, target_deg: float = 50.0, crossover_rad_s: float = 2.0, delay_s: float = 0.1, mu: float = 1.0,
        plant=PLANT) -> dict:
    """Tune and return the history, the lead and the exact analysis of the tuned loop."""
    history: list[tuple[float, float, float]] = []
    theta0 = np.log([1.0, 1.0, 1.0])  # no lead: C = 1

    def objective(theta: np.ndarray) -> tuple[float, np.ndarray]:
        p = np.exp(theta)
        r = lead_phase_margin(plant, p, delay_s=delay_s, crossover_rad_s=crossover_rad_s)
        e_pm = r.phase_margin_deg - target_deg
        e_mag = math.degrees(1.0) * r.log_magnitude  # in "degrees" so both terms weigh alike
        value = e_pm**2 + mu * e_mag**2
        grad = 2.0 * e_pm * r.gradient_deg + 2.0 * mu * e_mag * math.degrees(1.0) * r.log_magnitude_gradient
        history.append((value, r.phase_margin_deg, r.log_magnitude))
        return value, grad * p  # chain rule through p = exp(theta)

    res = minimize(objective, theta0, jac=True, method="BFGS", options={"gtol": 1e-10, "maxiter": 200})
    K, Tz, Tp = np.exp(res.x)
    lead = LeadLag(float(K), float(Tz), float(Tp))
    tracked = lead_phase_margin(plant, lead, delay_s=delay_s, crossover_rad_s=crossover_rad_s, track_crossover=True)
    exact = analyze_loop(tracked.design)
    before = analyze_loop(lead_phase_margin(plant, (1.0, 1.0, 1.0), delay_s=delay_s, crossover_rad_s=crossover_rad_s).design,
                          allow_unstable=True)
    return {
        "history": history, "lead": lead, "objective": float(res.fun), "iterations": int(res.nit),
        "phase_margin_deg": exact.phase_margin_deg, "crossover_rad_s": exact.gain_crossovers_rad_s,
        "tracked": tracked, "before_phase_margin_deg": before.phase_margin_deg,
        "before_crossover_rad_s": before.gain_crossovers_rad_s, "stable": exact.stable,
        "delay_margin_s": exact.delay_margin_s,
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--target", type=float, default=50.0, help="phase margin target [deg]")
    parser.add_argument("--crossover", type=float, default=2.0, help="crossover [rad/s]")
    parser.add_argument("--delay", type=float, default=0.1, help="loop delay [s]")
    args = parser.parse_args(argv)
    r = run(target_deg=args.target, crossover_rad_s=args.crossover, delay_s=args.delay)
    ld = r["lead"]
    print(f"before: PM = {r['before_phase_margin_deg']:.3f} deg at w = {r['before_crossover_rad_s']} rad/s")
    print(f"tuned lead: K = {ld.gain:.6g}, T_z = {ld.zero_time_constant_s:.6g} s, T_p = {ld.pole_time_constant_s:.6g} s "
          f"({r['iterations']} BFGS iterations, J = {r['objective']:.3g})")
    print(f"exact analysis of the tuned loop: PM = {r['phase_margin_deg']:.6f} deg at w = {r['crossover_rad_s']} rad/s, "
          f"stable = {r['stable']}, delay margin = {r['delay_margin_s']:.4g} s")
    t = r["tracked"]
    print(f"dPM/d(K, T_z, T_p) at the tracked crossover: {np.array2string(t.gradient_deg, precision=4)} deg per unit")
    return r


if __name__ == "__main__":
    main()
