"""Soak of the ORTSF loop analysis against the independent reference (issue 12, item 5).

Draws random rational loops (order <= 8, the eight classes of
``tests/property/_loop_reference.py``: stable lags, integrators, open-loop RHP poles,
non-minimum-phase zeros, lightly damped resonances, negative DC gain, biproper with
``|L(j inf)|`` below and above 1) from a seeded numpy generator, and compares the library with
the reference on every quantity: delay-free phase crossovers, upward and downward gain margins,
gain crossovers, delay margin, the gain margins of the delayed loop at a random delay, RHP root
counts at two random delays, and the stability chart
over delay (switch delays and directions, the count inside every interval and just across each
switch).  Prints the disagreements per quantity with replayable examples (the loop's parts as
``(num, den)`` lists, the delay) and the total time.

Run from the repository root::

    python benchmarks/soak_loops.py                 # 10^4 loops, seed 0
    python benchmarks/soak_loops.py --n 2000 --seed 1 --jobs 2

Loop ``i`` of seed ``s`` is drawn from ``np.random.default_rng([s, i])``: ``--only i`` replays it.
Draws the reference finds numerically degenerate (a root within rounding of the axis, a
tangential crossover, coinciding crossing delays) are counted as skipped, not compared.
The exit status is 1 when any disagreement was found.
"""

from __future__ import annotations

import argparse
import collections
import math
import os
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor
from typing import Any

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
sys.path.insert(0, os.path.join(HERE, "..", "tests", "property"))

import numpy as np  # noqa: E402

import _loop_reference as ref  # noqa: E402
from onnverify.ortsf import LoopDesign, analyze_loop  # noqa: E402

try:
    from onnverify.ortsf.chart import stability_chart  # noqa: E402
except ImportError:  # before the chart API lands
    stability_chart = None

QUANTITIES = (
    "exception",
    "stable_at_zero",
    "gain_crossovers",
    "phase_crossovers",
    "gain_margin",
    "lower_gain_margin",
    "delayed_gain_margins",
    "delay_margin",
    "root_count",
    "chart_switches",
    "chart_counts",
    "chart_stable_intervals",
    "reference_self_check",
)
REL = 1e-6


def _close(a: Any, b: Any, rel: float = REL) -> bool:
    if a is None or b is None:
        return a is b
    a, b = float(a), float(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-12)


def design_of(loop: ref.Loop) -> LoopDesign:
    return LoopDesign(loop.parts[0], loop.parts[1], name=loop.kind)


def _scaled(loop: ref.Loop, k: float) -> ref.Loop:
    return ref.Loop(loop.num * k, loop.den, loop.parts, loop.kind)


def _check_margins(loop: ref.Loop, tau: float, up: float, down: float, bad: Any) -> None:
    """The reference's own consistency: the loop with its gain scaled by ``k`` stays stable for
    ``down < k < up`` (checked just inside both ends by the contour count) and, where the
    crossing is transversal, is unstable just outside."""
    try:
        for k in ([up * (1 - 1e-5)] if math.isfinite(up) else []) + ([down * (1 + 1e-5)] if down > 0 else []):
            c = ref.rhp_count(_scaled(loop, k), tau)
            if c != 0:
                bad("reference_self_check", f"gain scaled by {k!r} (inside the reference margins {down!r}, {up!r}) has {c} RHP roots", tau)
    except ref.Degenerate:
        pass


def check_one(seed: int, i: int, max_order: int) -> dict[str, Any]:
    """Compare one loop; returns ``{"kind", "skipped": [...], "bad": [(quantity, detail)], "compared": [...]}``."""
    rng = np.random.default_rng([seed, i])
    src = ref.NumpySource(rng)
    loop = ref.build_loop(src, max_order=max_order)
    out: dict[str, Any] = {"i": i, "kind": loop.kind, "skipped": [], "bad": [], "compared": []}
    replay = loop.replay()

    def bad(q: str, detail: str, delay: float | None = None) -> None:
        out["bad"].append((q, f"loop #{i} ({loop.kind}) parts={replay}" + (f" delay_s={delay!r}" if delay is not None else "") + f": {detail}"))

    def compared(q: str) -> None:
        out["compared"].append(q)

    design = design_of(loop)
    # -- zero delay: stability, crossovers, margins -------------------------------------
    try:
        c0 = ref.rhp_count(loop, 0.0, cross_check=True)
    except ref.Degenerate:
        out["skipped"].append("all")
        return out
    except AssertionError as err:
        bad("reference_self_check", str(err), 0.0)
        return out
    try:
        a0 = analyze_loop(design, delay_s=0.0, allow_unstable=True)
    except Exception as err:  # noqa: BLE001 - every library error is a finding here
        bad("exception", f"analyze_loop(delay_s=0) raised {type(err).__name__}: {err}", 0.0)
        return out
    compared("stable_at_zero")
    if a0.stable_at_zero_delay != (c0 == 0) or a0.stable != (c0 == 0):
        bad("stable_at_zero", f"library stable_at_zero_delay={a0.stable_at_zero_delay}, reference RHP count {c0}", 0.0)
    try:
        wc = ref.gain_crossovers(loop)
        compared("gain_crossovers")
        lib_wc = a0.gain_crossovers_rad_s
        if len(lib_wc) != wc.size or not all(_close(x, y) for x, y in zip(lib_wc, wc)):
            bad("gain_crossovers", f"library {list(lib_wc)}, reference {wc.tolist()}")
    except ref.Degenerate:
        wc = None
        out["skipped"].append("gain_crossovers")
    if c0 == 0:
        try:
            pcs = ref.phase_crossovers_delay_free(loop)
            up, down = ref.gain_margins(loop)
            for q in ("phase_crossovers", "gain_margin", "lower_gain_margin"):
                compared(q)
            fr = sorted(w for w, _ in pcs if 0 < w < math.inf)
            fl = sorted(w for w in a0.phase_crossovers_rad_s if 0 < w < math.inf)
            if len(fr) != len(fl) or not all(_close(x, y) for x, y in zip(fl, fr)):
                bad("phase_crossovers", f"library {list(a0.phase_crossovers_rad_s)}, reference {pcs}", 0.0)
            if not _close(a0.gain_margin, up):
                bad("gain_margin", f"library {a0.gain_margin!r}, reference {up!r} (phase crossovers (w, |L0|) {pcs})", 0.0)
            if not _close(a0.lower_gain_margin, down):
                bad("lower_gain_margin", f"library {a0.lower_gain_margin!r}, reference {down!r} (phase crossovers (w, |L0|) {pcs})", 0.0)
            _check_margins(loop, 0.0, up, down, bad)
        except ref.Degenerate:
            out["skipped"].append("gain_margins")
        if wc is not None:
            try:
                dm, _ = ref.delay_margin(loop)
                compared("delay_margin")
                if not _close(a0.delay_margin_s, dm):
                    bad("delay_margin", f"library {a0.delay_margin_s!r}, reference {dm!r}")
                if 0 < dm < math.inf:  # the reference's own consistency across its delay margin
                    lo, hi = ref.rhp_count(loop, dm * (1 - 1e-4)), ref.rhp_count(loop, dm * (1 + 1e-4))
                    if lo != 0 or hi == 0:
                        bad("reference_self_check", f"contour counts {lo} / {hi} across the reference DM {dm!r}")
            except ref.Degenerate:
                out["skipped"].append("delay_margin")
    elif a0.delay_margin_s is not None or a0.gain_margin is not None:
        bad("delay_margin", f"unstable at zero delay but library margins DM={a0.delay_margin_s!r}, GM={a0.gain_margin!r}")
    if wc is None:
        out["skipped"].append("delays")
        return out

    # -- root counts at two random delays -----------------------------------------------
    w_top = float(np.max(wc)) if wc.size else 1.0
    if c0 == 0 and not loop.biproper:  # gain margins of the delayed loop
        tau = float(rng.uniform(0, 1)) * float(rng.choice([0.1, 0.5, 2.0])) * 2 * math.pi / w_top
        try:
            up, down = ref.gain_margins_delayed(loop, tau)
            compared("delayed_gain_margins")
            a = analyze_loop(design, delay_s=tau, allow_unstable=True)
            if not (_close(a.gain_margin, up) and _close(a.lower_gain_margin, down)):
                bad("delayed_gain_margins", f"library GM {a.gain_margin!r} / lower {a.lower_gain_margin!r}, reference {up!r} / {down!r}", tau)
            if ref.rhp_count(loop, tau) == 0:
                _check_margins(loop, tau, up, down, bad)
        except ref.Degenerate:
            out["skipped"].append("delayed_gain_margins")
        except Exception as err:  # noqa: BLE001
            bad("exception", f"analyze_loop(delay_s={tau!r}) raised {type(err).__name__}: {err}", tau)
    for _ in range(2):
        tau = float(rng.uniform(0, 1)) * float(rng.choice([0.3, 1.0, 3.0, 10.0])) * 2 * math.pi / w_top
        try:
            sw = [] if loop.neutral_unbounded else [t for t, _ in ref.crossing_delays(loop, 2 * tau + 1.0)]
            if any(abs(t - tau) < 1e-6 * t for t in sw):
                out["skipped"].append("root_count")
                continue
            expected = ref.rhp_count(loop, tau, cross_check=True)
        except ref.Degenerate:
            out["skipped"].append("root_count")
            continue
        except AssertionError as err:
            bad("reference_self_check", str(err), tau)
            continue
        compared("root_count")
        try:
            a = analyze_loop(design, delay_s=tau, allow_unstable=True)
            got = a.rhp_root_count(tau)
            if got != expected or a.stable != (expected == 0):
                bad("root_count", f"library rhp_root_count {got!r} (stable={a.stable}), reference {expected!r}", tau)
        except Exception as err:  # noqa: BLE001
            bad("exception", f"analyze_loop(delay_s={tau!r}) raised {type(err).__name__}: {err}", tau)

    # -- the stability chart ------------------------------------------------------------
    if stability_chart is None:
        return out
    T = (float(rng.uniform(0.5, 3.0)) * 2 * math.pi / w_top + min(ref._lag(loop, w) / w for w in wc)) if wc.size else 10.0
    try:
        cr = ref.reference_chart(loop, T, cross_check=True)
    except ref.Degenerate:
        out["skipped"].append("chart")
        return out
    except AssertionError as err:
        bad("reference_self_check", str(err))
        return out
    try:
        chart = stability_chart(design, max_delay_s=T)
    except Exception as err:  # noqa: BLE001
        bad("exception", f"stability_chart(max_delay_s={T!r}) raised {type(err).__name__}: {err}")
        return out
    for q in ("chart_switches", "chart_counts", "chart_stable_intervals"):
        compared(q)
    ctx = f"max_delay_s={T!r}"
    if chart.rhp_roots_at_zero != c0:
        bad("chart_counts", f"{ctx}: rhp_roots_at_zero {chart.rhp_roots_at_zero!r}, reference {c0!r}", 0.0)
    if loop.neutral_unbounded:
        for t in (T * 1e-3, T):
            if chart.rhp_root_count(t) != math.inf:
                bad("chart_counts", f"{ctx}: count {chart.rhp_root_count(t)!r}, reference inf (neutral, |L(j inf)| >= 1)", t)
        return out
    lib_sw = [s for s in chart.switches if s.delay_s <= T * (1 + 1e-9)]
    ok = len(lib_sw) == len(cr.switches) and all(
        _close(s.delay_s, t, 1e-7) and _close(s.omega_rad_s, w) and (d is None or s.direction == d)
        for s, (t, w), d in zip(lib_sw, cr.switches, cr.directions + (None,))
    )
    if not ok:
        bad("chart_switches", f"{ctx}: library {[(s.delay_s, s.omega_rad_s, s.direction) for s in lib_sw]}, "
            f"reference {[(t, w, d) for (t, w), d in zip(cr.switches, cr.directions + (None,))]}")
    wrong = []
    for lo, hi, c in cr.raw:
        eps = 1e-5 * (hi - lo)
        for t in (0.5 * (lo + hi), lo + eps if lo > 0 else None, hi - eps if hi < T else None):
            if t is not None and chart.rhp_root_count(t) != c:
                wrong.append((t, chart.rhp_root_count(t), c))
    if wrong:
        t, got, c = wrong[0]
        bad("chart_counts", f"{ctx}: {len(wrong)} wrong counts, first at delay {t!r}: library {got!r}, reference {c!r} "
            f"(reference intervals {cr.intervals})", t)
    rs = [(lo, hi) for lo, hi, c in cr.intervals if c == 0]
    ls = [(lo, min(hi, T)) for lo, hi in chart.stable_intervals() if lo < T]
    if len(rs) != len(ls) or not all(_close(a, b, 1e-7) and _close(c, d, 1e-7) for (a, c), (b, d) in zip(ls, rs)):
        bad("chart_stable_intervals", f"{ctx}: library {ls}, reference {rs}")
    return out


def _worker(args: tuple[int, int, int]) -> dict[str, Any]:
    seed, i, max_order = args
    try:
        return check_one(seed, i, max_order)
    except Exception:  # noqa: BLE001 - a crash of the harness itself, reported as such
        return {"i": i, "kind": "?", "skipped": [], "compared": [], "bad": [("reference_self_check", f"loop #{i}: harness crash\n{traceback.format_exc()}")]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=10_000, help="number of random loops (default 10^4)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the numpy generator (default 0)")
    ap.add_argument("--max-order", type=int, default=8)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")
    ap.add_argument("--examples", type=int, default=3, help="examples printed per quantity")
    ap.add_argument("--only", type=int, default=None, help="replay loop index ONLY of this seed")
    ns = ap.parse_args(argv)

    indices = [ns.only] if ns.only is not None else list(range(ns.n))
    tasks = [(ns.seed, i, ns.max_order) for i in indices]
    t0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    try:
        from rich.progress import Progress
    except ImportError:  # pragma: no cover
        Progress = None  # type: ignore[assignment]
    with ProcessPoolExecutor(max_workers=max(1, ns.jobs)) if ns.jobs > 1 and len(tasks) > 1 else _Serial() as pool:
        it = pool.map(_worker, tasks, chunksize=8) if ns.jobs > 1 and len(tasks) > 1 else map(_worker, tasks)
        if Progress is not None and sys.stderr.isatty():
            with Progress() as progress:
                bar = progress.add_task("loops", total=len(tasks))
                for r in it:
                    results.append(r)
                    progress.advance(bar)
        else:
            results.extend(it)
    elapsed = time.perf_counter() - t0

    bad: dict[str, list[str]] = collections.defaultdict(list)
    compared: collections.Counter[str] = collections.Counter()
    skipped: collections.Counter[str] = collections.Counter()
    kinds: collections.Counter[str] = collections.Counter()
    loops_bad = 0
    for r in results:
        kinds[r["kind"]] += 1
        compared.update(r["compared"])
        skipped.update(r["skipped"])
        loops_bad += bool(r["bad"])
        for q, detail in r["bad"]:
            bad[q].append(detail)
    chart = "yes" if stability_chart is not None else "NOT AVAILABLE (onnverify.ortsf.chart missing)"
    print(f"soak_loops: {len(results)} loops, seed {ns.seed}, max order {ns.max_order}, chart API: {chart}")
    print("classes: " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())))
    print("skipped as degenerate (per quantity): " + (", ".join(f"{k} {v}" for k, v in sorted(skipped.items())) or "none"))
    print(f"{'quantity':<24}{'compared':>10}{'disagree':>10}")
    for q in QUANTITIES:
        print(f"{q:<24}{compared[q]:>10}{len(bad[q]):>10}")
    total = sum(len(v) for v in bad.values())
    print(f"total disagreements: {total} (in {loops_bad} loops)")
    for q in QUANTITIES:
        for detail in bad[q][: ns.examples]:
            print(f"  [{q}] {detail}")
    print(f"total time: {elapsed:.1f} s ({elapsed / max(1, len(results)) * 1e3:.1f} ms per loop, {ns.jobs} jobs)")
    return 1 if total else 0


class _Serial:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


if __name__ == "__main__":
    sys.exit(main())
