"""Differential tests of the ORTSF loop analysis against an independent reference (issue 12, item 5).

The reference (:mod:`_loop_reference`, no ``onnverify`` import) counts right-half-plane roots of
``D(s) + N(s) e^{-s tau}`` by a verified argument-principle contour, cross-checked by the poles
of a Pade-cascade closed loop, and finds crossovers on dense grids by bracketing.  Random
rational loops of order <= 8 from eight classes (stable lags, integrators, open-loop RHP poles,
non-minimum-phase zeros, lightly damped resonances with several gain crossovers, negative DC
gain, biproper with ``|L(j inf)| < 1`` and ``> 1``) are compared on gain margins, delay-free
phase crossovers, delay margins, root counts at random delays and the stability chart over delay.

Numerically degenerate draws (a root within about 1e-6 of the axis, a tangential or double
crossover, two crossing delays that coincide) are skipped with ``hypothesis.assume``; the
number skipped per test is printed at the end of the module's run.
"""

from __future__ import annotations

import collections
import math

import numpy as np
import pytest
from hypothesis import assume, given, note, settings
from hypothesis import strategies as st

import _loop_reference as ref
from onnverify.ortsf import LoopDesign, analyze_loop

from onnverify.ortsf.chart import stability_chart

REL = 1e-6  # relative agreement of margins and frequencies
NEAR = 1e-6  # a delay this close (relative) to a crossing delay is degenerate
SKIPPED: collections.Counter[str] = collections.Counter()
RUN: collections.Counter[str] = collections.Counter()


@pytest.fixture(scope="module", autouse=True)
def _report_skips(request):
    yield
    tr = request.config.pluginmanager.get_plugin("terminalreporter")
    lines = [f"{name}: {RUN[name]} calls, {SKIPPED[name]} skipped as degenerate" for name in sorted(RUN)]
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if tr is not None and lines and capture is not None:
        with capture.global_and_fixture_disabled():
            tr.write_line("")
            tr.write_line("test_ortsf_differential degenerate draws: " + "; ".join(lines))


def skip_if(cond: bool, test: str, why: str) -> None:
    if cond:
        SKIPPED[test] += 1
        note(f"skipped: {why}")
    assume(not cond)


class _HypothesisSource:
    """The reference's ``source`` interface over a hypothesis ``draw``."""

    def __init__(self, draw):
        self.draw = draw

    def uniform(self, lo: float, hi: float) -> float:
        return self.draw(st.floats(min_value=lo, max_value=hi, allow_nan=False, allow_infinity=False))

    def integer(self, lo: int, hi: int) -> int:
        return self.draw(st.integers(min_value=lo, max_value=hi))

    def choice(self, items):
        return self.draw(st.sampled_from(list(items)))


@st.composite
def loops(draw, kinds=ref.KINDS):
    loop = ref.build_loop(_HypothesisSource(draw), kind=draw(st.sampled_from(kinds)))
    note(f"loop ({loop.kind}): parts={loop.replay()}")
    return loop


def design_of(loop: ref.Loop) -> LoopDesign:
    plant, controller = loop.parts[0], (loop.parts[1] if len(loop.parts) > 1 else 1.0)
    return LoopDesign(plant, controller, name=loop.kind)


def zero_delay_count(loop: ref.Loop, test: str) -> float:
    try:
        return ref.rhp_count(loop, 0.0, cross_check=True)
    except ref.Degenerate as err:
        skip_if(True, test, str(err))
        raise AssertionError("unreachable")


def close(a: float, b: float, rel: float = REL) -> bool:
    if math.isinf(a) or math.isinf(b):
        return a == b
    return math.isclose(a, b, rel_tol=rel, abs_tol=1e-12)


# ------------------------------------------------------------------------------------------
# exact known answers (issue 12, "Done when")
# ------------------------------------------------------------------------------------------
def test_gain_margin_at_the_zero_frequency_phase_crossover():
    # L = -0.5/(s+1): L(0) = -0.5 is a phase crossover at w = 0, gain margin 2
    a = analyze_loop(LoopDesign(([-0.5], [1.0, 1.0])))
    assert ref.gain_margins(ref.Loop.from_coefficients([-0.5], [1.0, 1.0])) == (2.0, 0.0)
    assert a.gain_margin == pytest.approx(2.0, rel=1e-12)


def test_lower_gain_margin_at_the_zero_frequency_phase_crossover():
    # L = 2/(s-1): stable closed loop (s + 1), L(0) = -2, downward gain margin 0.5
    a = analyze_loop(LoopDesign(([2.0], [1.0, -1.0])))
    assert ref.gain_margins(ref.Loop.from_coefficients([2.0], [1.0, -1.0])) == (math.inf, 0.5)
    assert a.lower_gain_margin == pytest.approx(0.5, rel=1e-12)


def test_reference_methods_agree_on_a_textbook_loop():
    # L = 2/(s+1): w_c = sqrt 3, lag 2 pi/3, crossing delays (2 pi/3 + 2 pi k)/sqrt 3, +2 each
    loop = ref.Loop.from_coefficients([2.0], [1.0, 1.0])
    chart = ref.reference_chart(loop, 10.0, cross_check=True)
    first = 2 * math.pi / 3 / math.sqrt(3)
    assert [t for t, _ in chart.switches] == pytest.approx([first + 2 * math.pi * k / math.sqrt(3) for k in range(3)])
    assert [c for _, _, c in chart.intervals] == [0.0, 2.0, 4.0, 6.0]


# ------------------------------------------------------------------------------------------
# delay-free gain margins and phase crossovers
# ------------------------------------------------------------------------------------------
@settings(max_examples=90)
@given(loops())
def test_gain_margins_and_phase_crossovers_match_the_reference(loop):
    name = "gain_margins"
    RUN[name] += 1
    c0 = zero_delay_count(loop, name)
    try:
        pcs = ref.phase_crossovers_delay_free(loop)
        up, down = ref.gain_margins(loop)
    except ref.Degenerate as err:
        skip_if(True, name, str(err))
    a = analyze_loop(design_of(loop), delay_s=0.0, allow_unstable=True)
    assert a.stable == (c0 == 0)
    assert a.stable_at_zero_delay == (c0 == 0)
    if c0 != 0:
        assert a.gain_margin is None and a.lower_gain_margin is None
        return
    note(f"reference: GM up {up!r}, down {down!r}, phase crossovers {pcs!r}")
    note(f"library: GM up {a.gain_margin!r}, down {a.lower_gain_margin!r}, pc {a.phase_crossovers_rad_s!r}")
    finite_ref = sorted(w for w, _ in pcs if 0 < w < math.inf)
    finite_lib = sorted(w for w in a.phase_crossovers_rad_s if 0 < w < math.inf)
    if not a.phase_crossovers_complete:
        # L0 real on the whole axis (e.g. a constant after a pole-zero cancellation): the
        # crossovers fill intervals (the reference's grid finds thousands); only the margins,
        # which the library still decides exactly, are comparable
        assert len(finite_ref) > len(finite_lib) or not finite_ref, (finite_lib, finite_ref)
        assert close(a.gain_margin, up), (a.gain_margin, up)
        assert close(a.lower_gain_margin, down), (a.lower_gain_margin, down)
        return
    assert len(finite_lib) == len(finite_ref), (finite_lib, finite_ref)
    assert all(close(x, y) for x, y in zip(finite_lib, finite_ref)), (finite_lib, finite_ref)
    extra = set(w for w in a.phase_crossovers_rad_s if w == 0 or math.isinf(w))
    assert extra <= set(w for w, _ in pcs if w == 0 or math.isinf(w))
    assert close(a.gain_margin, up), (a.gain_margin, up)
    assert close(a.lower_gain_margin, down), (a.lower_gain_margin, down)


@settings(max_examples=50)
@given(loops(kinds=tuple(k for k in ref.KINDS if not k.startswith("biproper"))), st.floats(min_value=0.0, max_value=1.0),
       st.sampled_from([0.1, 0.5, 2.0]))
def test_gain_margins_of_the_delayed_loop_match_the_reference(loop, fraction, scale):
    name = "delayed_gain_margins"
    RUN[name] += 1
    assume(not loop.biproper)  # a filter, not a degeneracy: the neutral tail is not compared here
    c0 = zero_delay_count(loop, name)
    assume(c0 == 0)  # margins are None for a loop unstable at zero delay
    try:
        wc = ref.gain_crossovers(loop)
        tau = fraction * scale * 2 * math.pi / (float(np.max(wc)) if wc.size else 1.0)
        up, down = ref.gain_margins_delayed(loop, tau)
    except ref.Degenerate as err:
        skip_if(True, name, str(err))
    a = analyze_loop(design_of(loop), delay_s=tau, allow_unstable=True)
    note(f"tau={tau!r}: reference GM up {up!r}, down {down!r}; library {a.gain_margin!r}, {a.lower_gain_margin!r}")
    assert close(a.gain_margin, up), (a.gain_margin, up)
    assert close(a.lower_gain_margin, down), (a.lower_gain_margin, down)


# Disagreements found by benchmarks/soak_loops.py (seed 0, loops #94, #866, #867, #890, #1751,
# #1926; fixed by 6802306 "continuous branch for RHP roots"): loops with open-loop RHP poles at a
# small delay.  The library missed a low-frequency phase crossover of the delayed loop (lower gain
# margin 0 instead of the reference's), or listed w = Im(RHP pole) as a phase crossover where L
# is not real.  The reference's crossings are confirmed by a plain sign-change scan of Im L on a
# linear grid (Re L < 0), and its margins by contour counts of the loop with its gain scaled just
# inside and outside them (stable inside, 2 RHP roots outside).
DELAYED_GM_CASES = {
    "soak0-94-missed": (
        [([6.3074592364230195, 9.194059258611503, 2.859508501091092], [1.0, -0.6396410957224199, 0.26038724354254067, 0.02736330973842322]), ([1.0], [1.0])],
        0.0053644841832581535, 46.210437088309526, 0.14641956223904734,
    ),
    "soak0-866-missed": (
        [([30.554145518242702, 10.753506049836778], [1.0]), ([1.0], [1.0, 15.44941169525294, -3.9768774481374987, 0.9187239897855904])],
        0.05270597044141833, 10.373865221990918, 0.1379079652568876,
    ),
    "soak0-867-spurious": (
        [([3.220722709149843, 26.935742298637265, 11.056976011895372, 0.7937262936285446], [1.0, 1.8218599645030846, -0.5874039409678011, 3.5747911985325946, 7.32453615857688]), ([1.0], [1.0])],
        0.098276689406531, 2.7504281972811797, 0.23127907943146717,
    ),
    "soak0-890-spurious": (
        [([0.7718358652284254], [1.0, -2.7421522372173377, 5.95930952668959, 4.163328128817232, 0.48229720675654103]), ([1.0, 21.113870070937356, 29.080769861278384, 12.414087594856337, 2.1164060216081992, 0.1261199487586123], [1.0, 3.3221413790413794, 9.958201739973047])],
        0.11155212124143798, 84.18132867319748, 0.0,
    ),
    "soak0-1751-missed": (
        [([62.75189001707193, 73.39751226750073, 14.4725799259283], [1.0, 1.8786335218694228]), ([1.0], [1.0, -0.750865911185863, 3.0765612269691016])],
        0.006729388199116535, 3.719254994302749, 0.015817888150229557,
    ),
    "soak0-1926-missed": (
        [([0.11080256822326373], [1.0]), ([1.0, 0.20929592820344373], [1.0, -0.0949451937146322, 0.012556684500124548])],
        0.08412762159867589, 166.73109635182263, 0.8723475732280427,
    ),
}


def _lin_scan_margins(loop: ref.Loop, tau: float, w_max: float) -> tuple[float, float]:
    """A third, plain check: phase crossovers by sign changes of Im L on a linear grid."""
    w = np.linspace(1e-6, w_max, 400_001)
    v = loop.L0(w) * np.exp(-1j * w * tau)
    i = np.flatnonzero((np.sign(v.imag[:-1]) != np.sign(v.imag[1:])) & (v.real[:-1] < 0))
    mags = np.abs(v[i])
    return float(np.min(1 / mags[mags < 1], initial=math.inf)), float(np.max(1 / mags[mags > 1], initial=0.0))


@pytest.mark.parametrize("case", sorted(DELAYED_GM_CASES))
def test_delayed_gain_margins_of_soak_disagreements(case):
    parts, tau, up, down = DELAYED_GM_CASES[case]
    loop = ref.Loop(np.polymul(parts[0][0], parts[1][0]), np.polymul(parts[0][1], parts[1][1]), tuple(parts), case)
    assert ref.gain_margins_delayed(loop, tau) == pytest.approx((up, down), rel=1e-9)
    scan_up, scan_down = _lin_scan_margins(loop, tau, 100.0)
    assert scan_down == pytest.approx(down, rel=1e-3)
    assert math.isinf(scan_up) or scan_up >= up * (1 - 1e-3)  # the grid stops at w = 100
    a = analyze_loop(LoopDesign(*parts), delay_s=tau)
    assert a.lower_gain_margin == pytest.approx(down, rel=1e-6, abs=1e-12)
    assert a.gain_margin == pytest.approx(up, rel=1e-6)


# ------------------------------------------------------------------------------------------
# gain crossovers and the delay margin
# ------------------------------------------------------------------------------------------
@settings(max_examples=70)
@given(loops())
def test_gain_crossovers_and_delay_margin_match_the_reference(loop):
    name = "delay_margin"
    RUN[name] += 1
    c0 = zero_delay_count(loop, name)
    try:
        wc = ref.gain_crossovers(loop)
        dm, wcrit = ref.delay_margin(loop) if c0 == 0 else (None, None)
    except ref.Degenerate as err:
        skip_if(True, name, str(err))
    a = analyze_loop(design_of(loop), delay_s=0.0, allow_unstable=True)
    note(f"reference: wc {wc.tolist()!r}, DM {dm!r}; library: wc {a.gain_crossovers_rad_s!r}, DM {a.delay_margin_s!r}")
    assert len(a.gain_crossovers_rad_s) == wc.size
    assert all(close(x, y) for x, y in zip(a.gain_crossovers_rad_s, wc))
    if c0 != 0:
        assert a.delay_margin_s is None
        return
    assert close(a.delay_margin_s, dm), (a.delay_margin_s, dm)
    if 0 < dm < math.inf:  # the reference's own consistency: stable just below, unstable just above
        try:
            below, above = ref.rhp_count(loop, dm * (1 - 1e-4)), ref.rhp_count(loop, dm * (1 + 1e-4))
        except ref.Degenerate as err:
            skip_if(True, name, str(err))
        assert below == 0 and above > 0


# ------------------------------------------------------------------------------------------
# root counts at random delays
# ------------------------------------------------------------------------------------------
@settings(max_examples=90)
@given(loops(), st.floats(min_value=0.0, max_value=1.0), st.sampled_from([0.3, 1.0, 3.0, 10.0]))
def test_rhp_root_counts_at_random_delays_match_the_reference(loop, fraction, scale):
    name = "root_counts"
    RUN[name] += 1
    try:
        wc = ref.gain_crossovers(loop)
        w_top = float(np.max(wc)) if wc.size else 1.0
        tau = fraction * scale * 2 * math.pi / w_top
        switches = [t for t, _ in ref.crossing_delays(loop, 2 * tau + 1.0)] if not loop.neutral_unbounded else []
        skip_if(any(abs(t - tau) < NEAR * max(t, 1e-12) for t in switches), name, "delay at a crossing")
        expected = ref.rhp_count(loop, tau, cross_check=True)
    except ref.Degenerate as err:
        skip_if(True, name, str(err))
    a = analyze_loop(design_of(loop), delay_s=tau, allow_unstable=True)
    got = a.rhp_root_count(tau)
    note(f"tau={tau!r}: reference {expected}, library {got}")
    assert got == expected
    assert a.is_stable(tau) == (expected == 0)
    assert a.stable == (expected == 0)


# ------------------------------------------------------------------------------------------
# the stability chart over delay
# ------------------------------------------------------------------------------------------
@settings(max_examples=60)
@given(loops(), st.floats(min_value=0.5, max_value=3.0))
def test_stability_chart_matches_the_reference(loop, periods):
    name = "chart"
    RUN[name] += 1
    try:
        c0 = ref.rhp_count(loop, 0.0, cross_check=True)
        wc = ref.gain_crossovers(loop)
        T = periods * 2 * math.pi / float(np.max(wc)) + (min(ref._lag(loop, w) / w for w in wc)) if wc.size else 10.0
        chart_ref = ref.reference_chart(loop, T, cross_check=True)
    except ref.Degenerate as err:
        skip_if(True, name, str(err))
    design = design_of(loop)
    chart = stability_chart(design, max_delay_s=T)
    note(f"T={T!r}; reference intervals {chart_ref.intervals!r}")
    note(f"library chart {chart!r}")
    assert chart.rhp_roots_at_zero == c0
    assert chart.rhp_root_count(0.0) == c0
    if loop.neutral_unbounded:
        for t in (T * 1e-3, T * 0.5, T):
            assert chart.rhp_root_count(t) == math.inf and not chart.is_stable(t)
        return
    # every reference crossing delay is a switch of the chart, with the same direction
    # (a switch at T itself, which periods = 1.0 can hit exactly, lies on the range's closed end:
    # the library lists it, the reference's half-open grid does not; both sides drop it)
    lib_sw = [s for s in chart.switches if s.delay_s < T * (1 - 1e-9)]
    ref_sw = [(t, w) for t, w in chart_ref.switches if t < T * (1 - 1e-9)]
    assert len(lib_sw) == len(ref_sw), ([s.delay_s for s in lib_sw], chart_ref.switches)
    for s, (t, w), d in zip(lib_sw, ref_sw, chart_ref.directions + (None,)):
        assert close(s.delay_s, t, 1e-7) and close(s.omega_rad_s, w)
        if d is not None:
            assert s.direction == d
    # at a switch delay the roots on the axis count: the larger of the counts either side. The
    # count is taken at the library's own switch delay (matched above to 1e-7): the reference's
    # grid-refined delay can sit 1e-13 on the wrong side of the exact one
    at = {t: s.delay_s for s, (t, _) in zip(lib_sw, ref_sw)}
    for (t, _), c_before, c_after in zip(chart_ref.switches, [c for *_, c in chart_ref.raw], [c for *_, c in chart_ref.raw[1:]]):
        if t in at:
            assert chart.rhp_root_count(at[t]) == max(c_before, c_after), (t, c_before, c_after)
    # the chart's own intervals at their midpoints (not a sliver between a switch and T that a
    # switch on T itself leaves: its side is a matter of the last ulp)
    for iv in chart.intervals:
        if iv.hi_s <= T and iv.hi_s - iv.lo_s > 1e-9 * max(T, 1.0):
            assert iv.rhp_roots == chart_ref.count(0.5 * (iv.lo_s + iv.hi_s)), iv
    # counts inside every interval, and just across each switch (never exactly at one)
    for lo, hi, c in chart_ref.raw:
        mid = 0.5 * (lo + hi)
        assert chart.rhp_root_count(mid) == c, (mid, c)
        assert chart.is_stable(mid) == (c == 0)
        eps = 1e-5 * (hi - lo)
        if lo > 0:
            assert chart.rhp_root_count(lo + eps) == c
        if hi < T:
            assert chart.rhp_root_count(hi - eps) == c
    # a fine delay grid against the contour count itself
    grid = np.linspace(0.0, T, 41)[1:]
    edges = [t for t, _ in chart_ref.switches] + [T]  # T itself may be a switch (see above)
    for t in grid:
        if any(abs(t - e) < 1e-4 * T for e in edges):
            continue
        assert chart.rhp_root_count(float(t)) == ref.rhp_count(loop, float(t)), float(t)
    # the stable set
    ref_stable = [(lo, hi) for lo, hi, c in chart_ref.intervals if c == 0]
    lib_stable = [(lo, min(hi, T)) for lo, hi in chart.stable_intervals() if lo < T]
    assert len(lib_stable) == len(ref_stable), (lib_stable, ref_stable)
    for (a0, a1), (b0, b1) in zip(lib_stable, ref_stable):
        assert close(a0, b0, 1e-7) and close(a1, b1, 1e-7)
    first = chart.first_unstable(0.0, T)
    ref_first = next(((lo, hi) for lo, hi, c in chart_ref.intervals if c > 0), None)
    if ref_first is None:
        assert first is None
    else:
        assert first is not None and close(first.lo_s, ref_first[0], 1e-7)
    a = analyze_loop(design, delay_s=0.0, allow_unstable=True)
    assert [tuple(x) for x in a.stable_delay_intervals(max_delay_s=T)] == [tuple(x) for x in chart.stable_intervals()]


@settings(max_examples=40)
@given(loops(kinds=tuple(k for k in ref.KINDS if k != "biproper_hi")), st.lists(st.floats(0.0, 1.0), min_size=3, max_size=3))
def test_unbounded_chart_is_exact_and_never_stable_past_its_end(loop, us):
    # max_delay_s=None: the chart ends at the last stable delay; past it the loop is unstable
    # at every delay, and the closed-form count stays exact there
    name = "chart_unbounded"
    RUN[name] += 1
    try:
        c0 = ref.rhp_count(loop, 0.0, cross_check=True)
        wc = ref.gain_crossovers(loop)
    except ref.Degenerate as err:
        skip_if(True, name, str(err))
    chart = stability_chart(design_of(loop))
    T = chart.max_delay_s
    note(f"library chart {chart!r}")
    skip_if(not math.isfinite(T), name, "infinite chart end")
    if wc.size == 0:
        assert chart.stable_intervals() == (((0.0, math.inf),) if c0 == 0 else ())
        return
    period = 2 * math.pi / float(np.max(wc))
    horizon = T + 3 * period
    try:
        chart_ref = ref.reference_chart(loop, horizon)
    except ref.Degenerate as err:
        skip_if(True, name, str(err))
    ref_stable = [(lo, hi) for lo, hi, c in chart_ref.intervals if c == 0]
    lib_stable = list(chart.stable_intervals())
    note(f"reference stable {ref_stable!r} up to {horizon!r}; library {lib_stable!r}")
    assert all(hi <= T * (1 + 1e-9) for _, hi in ref_stable), "stable past the chart's end"
    assert len(lib_stable) == len(ref_stable)
    for (a0, a1), (b0, b1) in zip(lib_stable, ref_stable):
        assert close(a0, b0, 1e-7) and close(a1, b1, 1e-7)
    # the horizon itself can be a switch (T + 3 periods), which the reference's half-open grid omits
    edges = [t for t, _ in chart_ref.switches] + [horizon]
    for u in us:
        t = T + u * (horizon - T)
        if t <= 0 or any(abs(t - e) < 1e-6 * e for e in edges):
            continue
        assert chart.rhp_root_count(t) == chart_ref.count(t), t
        if t > T:
            assert not chart.is_stable(t)
