"""Analyse the robot-joint servo design exactly and confirm its delay margin three ways.

    python examples/ortsf_servo.py [examples/designs/servo_delay.json]
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from onnverify.ortsf import LoopDesign, analyze_loop, pade_closed_loop_poles, simulate_loop  # noqa: E402


def main(path: str) -> None:
    design = LoopDesign.from_file(path)
    a = analyze_loop(design)
    print(f"{design.name}: order {design.order}, delay {design.delay_s * 1e3:.1f} ms")
    for w, pm0, pm in zip(a.gain_crossovers_rad_s, a.design_phase_margins_deg, a.phase_margins_deg):
        print(f"  crossover {w:.4f} rad/s ({w / 6.283185307179586:.3f} Hz): PM {pm0:.2f} deg at zero delay, {pm:.2f} deg at the delay")
    print(f"  gain margin at the delay {a.gain_margin:.3f} ({a.gain_margin_db:.2f} dB) at {a.gain_margin_frequency_rad_s:.3f} rad/s")
    print(f"  exact delay margin {a.delay_margin_s * 1e3:.3f} ms (at {a.critical_frequency_rad_s:.3f} rad/s)")
    for f in (0.97, 1.03):
        dt = f * a.delay_margin_s
        p = pade_closed_loop_poles(design, delay_s=dt)
        s = simulate_loop(design, delay_s=dt)
        print(f"  at {f:.2f} x margin: Nyquist {'stable' if a.is_stable(dt) else 'unstable'}, "
              f"Pade({p.order}) {'stable' if p.stable else 'unstable'}, "
              f"simulation {'stable' if s.stable else 'unstable'} (growth {s.growth_rate_per_s:+.3f} 1/s)")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else str(Path(__file__).resolve().parent / "designs" / "servo_delay.json"))
