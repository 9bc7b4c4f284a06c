"""Import cost of onnverify, measured against ``import numpy`` in the same run.

Run from the repository root::

    python benchmarks/bench_import_time.py            # 7 fresh interpreters per statement
    python benchmarks/bench_import_time.py --repeat 15
    git archive 0d41f95 | tar -x -C /tmp/base && python benchmarks/bench_import_time.py --baseline /tmp/base

Every statement runs in a fresh ``python -X importtime -c ...`` subprocess (so nothing is
cached in ``sys.modules``), alternating statements round by round so machine load hits all of
them alike. The cumulative microseconds of the statement's top-level modules (``-X importtime``
lines at nesting depth 0, minus the interpreter's own ``site`` start-up) are summed; the table
reports the median and its ratio to the median of ``import numpy``, since absolute times on a
shared machine are noise. ``--heavy`` adds python-control and scipy.signal as references, the
modules ``onnverify.ortsf`` no longer imports at import time; ``--baseline DIR`` times the
statements of another source tree (a checkout before the lazy imports) in the same rounds.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import statistics
import subprocess
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")

STATEMENTS = {
    "numpy (reference)": "import numpy",
    "onnverify.ortsf": "import onnverify.ortsf",
    "onnverify, solvers, certificates": "import onnverify, solvers, certificates",
}
HEAVY = {"control (python-control)": "import control", "scipy.signal": "import scipy.signal"}
_LINE = re.compile(r"^import time:\s+(\d+)\s+\|\s+(\d+)\s+\|( *)(\S+)")


def import_time_us(statement: str, root: str = ROOT) -> int:
    """Cumulative import time in microseconds of ``statement``'s top-level imports (fresh process)."""
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", statement], capture_output=True, text=True, env=env, check=True, cwd=root
    )
    total = 0
    for line in out.stderr.splitlines():
        m = _LINE.match(line)
        # depth 0 is one space after the bar; site and the encodings are interpreter start-up
        if m and len(m.group(3)) == 1 and m.group(4) not in {"site", "encodings", "_io", "marshal", "posix", "zipimport"}:
            total += int(m.group(2))
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7, help="fresh interpreters per statement (default 7)")
    parser.add_argument("--heavy", action="store_true", help="also time python-control and scipy.signal")
    parser.add_argument("--baseline", metavar="DIR", help="another source tree whose imports are timed alongside")
    args = parser.parse_args()
    runs = {name: (statement, ROOT) for name, statement in STATEMENTS.items()}
    if args.baseline:
        base = os.path.abspath(args.baseline)
        runs.update({f"{name} [baseline]": (st, base) for name, st in STATEMENTS.items() if name != "numpy (reference)"})
    if args.heavy:
        runs.update({name: (statement, ROOT) for name, statement in HEAVY.items()})
    for statement, root in runs.values():
        import_time_us(statement, root)  # warm the .pyc files and the OS file cache
    samples: dict[str, list[int]] = {name: [] for name in runs}
    for _ in range(args.repeat):
        for name, (statement, root) in runs.items():
            samples[name].append(import_time_us(statement, root))
    ref = statistics.median(samples["numpy (reference)"])
    print(f"# import time, median of {args.repeat} fresh interpreters; python {platform.python_version()}, {platform.machine()}, {os.cpu_count()} cpus")
    print(f"| {'statement':<45} | {'median ms':>9} | {'min ms':>7} | {'/ numpy':>7} |")
    print(f"|{'-' * 47}|{'-' * 11}|{'-' * 9}|{'-' * 9}|")
    for name, values in samples.items():
        med = statistics.median(values)
        print(f"| {name:<45} | {med / 1e3:>9.1f} | {min(values) / 1e3:>7.1f} | {med / ref:>7.2f} |")


if __name__ == "__main__":
    main()
