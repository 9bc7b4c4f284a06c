"""Independent confirmation of the exact verdicts: Pade closed-loop poles and simulation.

Neither method is used by :func:`onnverify.ortsf.analyze_loop` or
:func:`onnverify.ortsf.stability_chart`; they exist to confirm their verdicts by other means:

- :func:`pade_closed_loop_poles`: the delay replaced by a cascade of ``m`` diagonal Pade blocks
  ``R_k(s dt/m)^m`` (each block all-pass, so only the phase is approximated), closed-loop poles
  from the eigenvalues of the balanced state matrix; ``m`` is doubled until two successive
  orders give the same number of right-half-plane poles ("order chosen so the count is right").
- :func:`simulate_loop`: the loop simulated in time with the delay as an exact delay line of
  ``K`` samples (``h = dt / K``), the rational part discretized by first-order hold (exact for
  piecewise-linear inputs, so it adds no half-sample lag), from a non-zero initial state; the
  verdict is the sign of the fitted growth rate of the output envelope.
- :func:`confirm_chart`: the stability chart checked by Pade poles at a delay inside every
  interval and just before and after every switch (a bounded number of points).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onnverify.errors import ControlDesignError
from onnverify.ortsf.analysis import scaled_loop
from onnverify.ortsf.chart import StabilityChart
from onnverify.ortsf.design import LoopDesign, check_delay

__all__ = [
    "ChartConfirmation",
    "ChartPoint",
    "PadeConfirmation",
    "SimulationResult",
    "confirm_chart",
    "pade_closed_loop_poles",
    "simulate_loop",
]


@dataclass(frozen=True)
class PadeConfirmation:
    """Closed-loop poles of the Pade-approximated loop at ``delay_s``.

    Made by :func:`pade_closed_loop_poles`; an independent check of the Nyquist verdict of
    :func:`onnverify.ortsf.analyze_loop`, not a proof (``stable`` is ``rhp_count == 0``).

    Attributes:
        design: the :class:`LoopDesign` whose loop was approximated.
        delay_s: ``Delta t`` in [s] replaced by the Pade cascade.
        blocks: ``m``, the number of cascaded Pade blocks ``R_k(s dt/m)`` in the reported
            approximation (the last order tried); 0 when ``delay_s == 0`` (no approximation).
        block_order: ``k``, the numerator and denominator degree of each diagonal block;
            the approximation has ``order = m k`` extra states.
        poles: the closed-loop poles in [rad/s] of the rational loop in series with the
            ``m``-block cascade (eigenvalues of the balanced closed-loop state matrix); they
            include the cascade's own modes.
        rhp_count: number of ``poles`` with ``Re s >= -1e-10 |s|`` (a pole on the imaginary
            axis counts as unstable).
        converged: the count agreed between ``m/2`` and ``m`` blocks (always True at zero
            delay); False when ``max_blocks`` was reached first, and then the count is
            unconfirmed.
    """

    design: LoopDesign
    delay_s: float
    blocks: int  # m, the number of cascaded Pade blocks
    block_order: int  # k, the order of each block
    poles: tuple[complex, ...]
    rhp_count: int
    converged: bool  # the count agreed between m and 2m

    @property
    def stable(self) -> bool:
        return self.rhp_count == 0

    @property
    def order(self) -> int:
        return self.blocks * self.block_order


def _ss(num_desc: np.ndarray, den_desc: np.ndarray) -> tuple[np.ndarray, ...]:
    import scipy.signal

    A, B, C, D = scipy.signal.tf2ss(num_desc, den_desc)
    return np.atleast_2d(A), np.atleast_2d(B), np.atleast_2d(C), np.atleast_2d(D)


def _pade_block(tau: float, k: int) -> tuple[np.ndarray, ...]:
    from control import pade

    num, den = pade(tau, k)
    return _ss(np.asarray(num, dtype=float), np.asarray(den, dtype=float))


def _series(first: tuple[np.ndarray, ...], second: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.hstack([D2 @ C1, C2])
    return A, B, C, D2 @ D1


def _closed_loop_matrix(sys: tuple[np.ndarray, ...]) -> np.ndarray:
    A, B, C, D = sys
    if A.size == 0:
        return A
    return A - B @ np.linalg.solve(np.eye(D.shape[0]) + D, C)


def _rhp(poles: np.ndarray) -> int:
    return int(np.sum(poles.real >= -1e-10 * np.abs(poles)))


def pade_closed_loop_poles(
    design: LoopDesign, *, delay_s: float | None = None, block_order: int = 3, max_blocks: int = 256
) -> PadeConfirmation:
    """Closed-loop poles with ``e^{-s dt}`` replaced by ``m`` cascaded Pade(``block_order``) blocks.

    ``m`` starts where each block sees ``w dt / m <= 0.5`` at the largest gain crossover and is
    doubled until the right-half-plane count agrees for ``m`` and ``2m`` (``converged``).

    Args:
        design: the :class:`LoopDesign` (plant, controller, compensator).
        delay_s: ``Delta t`` in [s], >= 0; ``None`` (default) uses ``design.delay_s``.
        block_order: ``k``, the degree of each diagonal Pade block
            (``control.pade(dt/m, k)``), an integer in [1, 6]; default 3.
        max_blocks: the largest ``m`` tried (default 256); if the count has not settled by
            then, the result has ``converged=False``.

    Raises :class:`DelayError` for a negative or non-finite delay and
    :class:`ControlDesignError` for a ``block_order`` outside [1, 6].
    """
    import scipy.linalg

    dt = design.delay_s if delay_s is None else check_delay(delay_s)
    if not isinstance(block_order, int) or not 1 <= block_order <= 6:
        raise ControlDesignError(f"block_order={block_order!r}: expected an integer in [1, 6]", field="block_order")
    core = scaled_loop(design)
    tau = dt * core.w0
    loop = _ss(core.num[::-1], core.den[::-1])
    if tau == 0:
        poles = scipy.linalg.eigvals(scipy.linalg.matrix_balance(_closed_loop_matrix(loop))[0]) * core.w0
        return PadeConfirmation(design, dt, 0, block_order, tuple(complex(p) for p in poles), _rhp(poles), True)
    wc = core.gain_crossovers()
    w_top = max(float(wc.max()) if wc.size else 1.0, 1e-3)
    m = max(1, math.ceil(2.0 * w_top * tau))

    def count(m: int) -> tuple[np.ndarray, int]:
        block = _pade_block(tau / m, block_order)
        chain = block
        for _ in range(m - 1):
            chain = _series(chain, block)
        A = _closed_loop_matrix(_series(chain, loop))
        poles = scipy.linalg.eigvals(scipy.linalg.matrix_balance(A)[0])
        return poles, _rhp(poles)

    poles, z = count(m)
    converged = False
    while 2 * m <= max_blocks:
        poles2, z2 = count(2 * m)
        m *= 2
        if z2 == z:
            poles, converged = poles2, True
            break
        poles, z = poles2, z2
    return PadeConfirmation(design, dt, m, block_order, tuple(complex(p * core.w0) for p in poles), z, converged)


@dataclass(frozen=True)
class SimulationResult:
    """A time-domain run of the closed loop from a non-zero initial state, reference zero.

    Made by :func:`simulate_loop`; an independent check of the Nyquist verdict, not a proof:
    a loop close to marginal (growth rate near 0) can be misjudged over a finite horizon.

    Attributes:
        design: the :class:`LoopDesign` simulated.
        delay_s: ``Delta t`` in [s], realized as an exact delay line.
        step_s: the simulation step ``h`` in [s]; ``h = delay_s / delay_samples`` when
            ``delay_s > 0``.
        delay_samples: ``K``, the length of the delay line in steps (0 without delay).
        times_s: sample times in [s] of ``output``, starting at 0, downsampled by a
            uniform stride to about 2000 points.
        output: the loop output ``y(t)`` at ``times_s`` (units of the plant output); the run
            stops early once ``|y|`` exceeds 1e150 or is not finite.
        growth_rate_per_s: fitted slope in [1/s] of ``log`` of the envelope of ``|y|``
            (maxima over windows of two periods of the largest gain crossover), over the last
            half of the windows; ``inf`` when the run diverged within fewer than 4 windows.
        stable: ``growth_rate_per_s < 0``.
    """

    design: LoopDesign
    delay_s: float
    step_s: float
    delay_samples: int
    times_s: tuple[float, ...]  # downsampled to at most 2000 points
    output: tuple[float, ...]
    growth_rate_per_s: float  # fitted slope of log(envelope of |y|)
    stable: bool


def simulate_loop(
    design: LoopDesign,
    *,
    delay_s: float | None = None,
    periods: float = 80.0,
    samples_per_delay: int | None = None,
) -> SimulationResult:
    """Simulate ``y = L0 (r - y(t - dt))`` with an exact delay line and decide stability.

    The horizon is ``periods`` periods of the largest gain crossover frequency; the step is
    ``h = dt / K`` with ``K`` (``samples_per_delay``) chosen so that ``h`` resolves both the
    crossover and the fastest open-loop pole.

    Args:
        design: the :class:`LoopDesign` (plant, controller, compensator).
        delay_s: ``Delta t`` in [s], >= 0; ``None`` (default) uses ``design.delay_s``.
        periods: horizon length in periods ``2 pi / w_c`` of the largest gain crossover
            ``w_c`` (of the frequency-scaling constant when the loop has no crossover);
            default 80.
        samples_per_delay: ``K``, the delay-line length in steps; ``None`` (default) picks
            ``K = clip(ceil(dt / h_max), 20, 20000)`` with ``h_max = min(0.02 / w_c,
            0.1 / |fastest open-loop pole|)``. Ignored when the delay is 0 (then ``h = h_max``).

    Raises :class:`DelayError` for a negative or non-finite delay.
    """
    import scipy.signal

    dt = design.delay_s if delay_s is None else check_delay(delay_s)
    core = scaled_loop(design)
    tau = dt * core.w0
    A, B, C, D = _ss(core.num[::-1], core.den[::-1])
    wc = core.gain_crossovers()
    w_top = max(float(wc.max()) if wc.size else 1.0, 1e-3)
    fastest = max([w_top, *np.abs(np.linalg.eigvals(A)).tolist()]) if A.size else w_top
    h_max = min(0.02 / w_top, 0.1 / fastest)
    if tau > 0:
        k = samples_per_delay or min(20000, max(20, math.ceil(tau / h_max)))
        h = tau / k
    else:
        k, h = 0, h_max
    T = periods * 2 * math.pi / w_top
    steps = int(math.ceil(T / h))
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), h, method="foh")
    d = float(Dd[0, 0])
    x = np.ones(A.shape[0]) / math.sqrt(max(1, A.shape[0]))
    y_hist = np.zeros(steps + 1)
    buffer = np.zeros(k)  # delay line: at step n, buffer[i] = y[n - k + i]
    Bv, Cv = Bd[:, 0], Cd[0, :]
    for n in range(steps + 1):
        if k > 0:
            e = -buffer[0]
            y = float(Cv @ x) + d * e
            buffer[:-1] = buffer[1:]
            buffer[-1] = y
        else:
            e = -float(Cv @ x) / (1.0 + d)
            y = -e
        y_hist[n] = y
        if not math.isfinite(y) or abs(y) > 1e150:
            y_hist = y_hist[: n + 1]
            break
        x = Ad @ x + Bv * e
    t = np.arange(y_hist.size) * h
    window = max(1, int(round(2 * (2 * math.pi / w_top) / h)))
    n_win = y_hist.size // window
    env = np.array([np.max(np.abs(y_hist[i * window:(i + 1) * window])) for i in range(n_win)])
    env = np.maximum(env, 1e-300)
    half = max(2, n_win // 2)
    tw = (np.arange(n_win) + 0.5) * window * h
    if n_win >= 4:
        slope = float(np.polyfit(tw[-half:], np.log(env[-half:]), 1)[0])
    else:  # diverged within a few windows
        slope = math.inf
    stride = max(1, y_hist.size // 2000)
    return SimulationResult(
        design=design,
        delay_s=dt,
        step_s=h / core.w0,
        delay_samples=k,
        times_s=tuple(float(v) for v in t[::stride] / core.w0),
        output=tuple(float(v) for v in y_hist[::stride]),
        growth_rate_per_s=slope * core.w0,
        stable=bool(slope < 0),
    )


@dataclass(frozen=True)
class ChartPoint:
    """One delay at which :func:`confirm_chart` compared the chart with the Pade poles.

    Attributes:
        delay_s: the delay in [s].
        where: ``"interval"`` (inside an interval of the chart), ``"before"`` / ``"after"``
            (just before / after the switch at ``switch_delay_s``).
        switch_delay_s: the switch this point brackets (``None`` for an interval point).
        chart_rhp_roots: the chart's count at ``delay_s`` (``rhp_root_count``).
        pade_rhp_roots: right-half-plane poles of the converged Pade approximation.
        pade_converged: the Pade count settled (:class:`PadeConfirmation` ``converged``).
        agrees: the counts agree (for a neutral loop with infinitely many roots: the Pade loop is
            unstable too); ``None`` when the Pade count did not converge (no evidence either way).
    """

    delay_s: float
    where: str
    switch_delay_s: float | None
    chart_rhp_roots: float
    pade_rhp_roots: int
    pade_converged: bool
    agrees: bool | None


@dataclass(frozen=True)
class ChartConfirmation:
    """The stability chart checked point by point by Pade poles (made by :func:`confirm_chart`).

    Attributes:
        chart: the :class:`~onnverify.ortsf.chart.StabilityChart` checked.
        points: every :class:`ChartPoint` compared, ascending in delay.
        skipped_switches: switches not bracketed because of ``max_points``.
    """

    chart: StabilityChart
    points: tuple[ChartPoint, ...]
    skipped_switches: int

    @property
    def disagreements(self) -> tuple[ChartPoint, ...]:
        return tuple(p for p in self.points if p.agrees is False)

    @property
    def agrees(self) -> bool:
        """Every converged point agrees (and at least one converged)."""
        return not self.disagreements and any(p.agrees for p in self.points)


def confirm_chart(
    design: LoopDesign, chart: StabilityChart | None = None, *, max_points: int = 12, block_order: int = 3
) -> ChartConfirmation:
    """Check ``chart`` (default: ``stability_chart(design)``) by Pade closed-loop poles.

    One delay inside each interval (its midpoint; ``lo + 1 s + lo`` for an unbounded one) and,
    for each switch, one just before and one just after it (a fraction 0.02 of the gap to the
    neighbouring switches, at most 2 % of the delay, so the bracket holds no other switch), up to
    ``max_points`` delays in all (intervals first, then switches in ascending delay). The Pade
    method is independent of the chart (it never sees the crossovers), so agreement at these
    points confirms every count change of the chart.

    Args:
        design: the :class:`LoopDesign` (its own delay is ignored).
        chart: the chart to check; ``None`` builds ``stability_chart(design)``.
        max_points: the largest number of delays checked (each costs one Pade eigenvalue problem).
        block_order: the Pade block degree passed to :func:`pade_closed_loop_poles`.
    """
    from onnverify.ortsf.chart import stability_chart

    if chart is None:
        chart = stability_chart(design)
    if not isinstance(max_points, int) or max_points < 1:
        raise ControlDesignError(f"max_points={max_points!r}: expected a positive integer", field="max_points")
    todo: list[tuple[float, str, float | None]] = []
    for iv in chart.intervals:
        t = 0.5 * (iv.lo_s + iv.hi_s) if math.isfinite(iv.hi_s) else iv.lo_s * 2.0 + 1.0
        if t > 0:
            todo.append((t, "interval", None))
    delays = sorted({s.delay_s for s in chart.switches if s.delay_s > 0})
    skipped = 0
    for i, t in enumerate(delays):
        if len(todo) + 2 > max_points:
            skipped = len(delays) - i
            break
        prev = delays[i - 1] if i > 0 else 0.0
        nxt = delays[i + 1] if i + 1 < len(delays) else math.inf
        gap = min(t - prev, nxt - t, 1.0 * t)
        eps = min(0.02 * gap, 0.02 * t)
        todo.append((t - eps, "before", t))
        todo.append((t + eps, "after", t))
    todo = todo[:max_points]
    points = []
    for t, where, sw in sorted(todo):
        z = chart.rhp_root_count(t)
        pade = pade_closed_loop_poles(design, delay_s=t, block_order=block_order)
        if not pade.converged:
            agrees = None
        elif math.isinf(z):
            agrees = not pade.stable
        else:
            agrees = pade.rhp_count == z
        points.append(ChartPoint(t, where, sw, z, pade.rhp_count, pade.converged, agrees))
    return ChartConfirmation(chart, tuple(points), skipped)
