"""Time ``certify`` on the tabletop example and ``audit`` of every claim, serial against a pool.

    python benchmarks/bench_certify.py [--repeat 3] [--workers 2]

Reports, for each workload, the median wall time of a serial run (``max_workers=1``, the
reference measured in the same run), of a process pool with ``--workers`` processes, and
their ratio; then the wall time of the CLI commands a user types (imports included), against
the goals of issue 5 (certify <= 30 s, audit <= 5 min on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCENE = ROOT / "examples" / "scenes" / "tabletop.json"
DESIGN = ROOT / "examples" / "designs" / "servo_delay.json"


def _median_s(fn, repeat: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def _cli_s(*args: str) -> float:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "onnverify", *args, "--no-progress"], cwd=ROOT, env=env,
                          capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"onnverify {' '.join(args)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    from certificates.audit import audit
    from certificates.certify import certify

    design = DESIGN if DESIGN.is_file() else None
    workloads = {
        f"certify tabletop{' + servo_delay' if design else ''}": lambda w: certify(
            SCENE, design=design, max_workers=w, progress=False),
        "audit (every claim)": lambda w: audit(max_workers=w, progress=False),
    }
    print(f"{'workload':34s} {'claims':>6s} {'serial s':>9s} {f'{args.workers} procs s':>10s} {'ratio':>6s}")
    for name, run in workloads.items():
        run(1)  # warm the imports and caches
        serial_s, cset = _median_s(lambda: run(1), args.repeat)
        pooled_s, _ = _median_s(lambda: run(args.workers), args.repeat)
        print(f"{name:34s} {len(cset):6d} {serial_s:9.2f} {pooled_s:10.2f} {serial_s / pooled_s:6.2f}")

    with tempfile.TemporaryDirectory() as out:
        certify_args = ["certify", str(SCENE), "--report", out, "--workers", str(args.workers)]
        if design:
            certify_args += ["--design", str(design)]
        cli_certify_s = _cli_s(*certify_args)
        cli_audit_s = _cli_s("audit", "--report", out, "--workers", str(args.workers))
    print(f"CLI `onnverify certify` (imports + report): {cli_certify_s:6.2f} s  (goal <= 30 s; {cli_certify_s / 30:.2f} of it)")
    print(f"CLI `onnverify audit`   (imports + report): {cli_audit_s:6.2f} s  (goal <= 300 s; {cli_audit_s / 300:.2f} of it)")


if __name__ == "__main__":
    main()
