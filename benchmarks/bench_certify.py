"""Time ``certify`` on the tabletop example and ``audit`` of every claim, serial against a pool.

    python benchmarks/bench_certify.py [--repeat 3] [--workers 2]

Reports, for each workload, the median wall time of a serial run (``max_workers=1``, the
reference measured in the same run), of a process pool with ``--workers`` processes, and
their ratio; then the wall and CPU time of the CLI commands a user types (imports and report
included), against the goals of issue 5 (certify <= 30 s, audit <= 5 min on 2 cores), and the
load average, since a shared machine inflates wall times.
"""

from __future__ import annotations

import argparse
import os
import resource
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


def _cli_s(*args: str) -> tuple[float, float]:
    """Wall time and CPU time (user + sys of the command and its worker processes) in seconds.

    On a shared machine the wall time grows with the load; the CPU time hardly does, and it
    bounds the wall time the command needs on one free core.
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "onnverify", *args, "--no-progress"], cwd=ROOT, env=env,
                          capture_output=True, text=True, check=False)
    elapsed = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"onnverify {' '.join(args)} failed ({done.returncode}):\n{done.stderr[-3000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return elapsed, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    from certificates.auditing import audit
    from certificates.certification import certify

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
        certify_wall, certify_cpu = _cli_s(*certify_args)
        audit_wall, audit_cpu = _cli_s("audit", "--report", out, "--workers", str(args.workers))
    load = os.getloadavg()[0]
    print(f"CLI `onnverify certify` (imports + report): wall {certify_wall:6.2f} s, CPU {certify_cpu:6.2f} s "
          f"(goal <= 30 s wall on 2 cores)")
    print(f"CLI `onnverify audit`   (imports + report): wall {audit_wall:6.2f} s, CPU {audit_cpu:6.2f} s "
          f"(goal <= 300 s wall on 2 cores)")
    print(f"load average while measuring: {load:.1f} on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
