"""Phase-margin maps of the servo design: direct compensation, ORTSF, Smith predictor.

    python examples/ortsf_phase_margin_map.py --out pm_maps.png [--size 40]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from onnverify.ortsf import LoopDesign  # noqa: E402
from onnverify.ortsf.maps import phase_margin_map, plot_phase_margin_map  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--design", default=str(Path(__file__).resolve().parent / "designs" / "servo_delay.json"))
    parser.add_argument("--out", default="pm_maps.png")
    parser.add_argument("--size", type=int, default=40)
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    design = LoopDesign.from_file(args.design)
    delays = np.linspace(0.0, 0.12, args.size)
    crossovers = np.linspace(4.0, 30.0, args.size)
    fig, axes = plt.subplots(1, 3, figsize=(18, 4.5))
    for ax, method in zip(axes, ("direct", "ortsf", "smith")):
        size = args.size if method != "smith" else max(8, args.size // 3)
        m = phase_margin_map(design, delays_s=delays[:: max(1, args.size // size)], values=crossovers[:: max(1, args.size // size)],
                             method=method, max_workers=args.workers)
        plot_phase_margin_map(m, ax=ax)
        print(f"{method}: largest safe delay (PM >= 20 deg) per crossover: "
              + ", ".join(f"{w:.0f}->{d * 1e3:.0f}ms" for w, d in list(zip(m.values, m.max_safe_delay_s()))[:: max(1, len(m.values) // 6)]))
    fig.savefig(args.out, dpi=110, bbox_inches="tight")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
