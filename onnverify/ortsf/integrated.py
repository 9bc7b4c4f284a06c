"""The integrated ONN + ORTSF loop of alg:integrated, frame by frame.

Per frame ``t_k = k T`` (``T = frame_period_s``):

1. *ONN reasoning*: the active scene (from a :class:`onnverify.SceneSequence`, or one scene per
   frame) goes through the cycle-constraint projection layer (CPL,
   :func:`onnverify.programs.build_projection`): ``x* = argmin 1/2 ||x - x_hat||_W^2 s.t. Cx = tau``.
   The program is built (and validated) by :mod:`onnverify.programs` once per topology; each
   frame then applies its KKT solution ``x* = x_hat - W^-1 C' S^-1 (C x_hat - tau)`` with
   ``S = C W^-1 C'`` factorized once, and checks ``||C x* - tau||`` itself.
2. *Trace*: ``R(t) = (S_i(t), x*(t))``; the predictor of eq:predict_discrete with ``h = T`` and
   ``delta = horizon_s`` (default the loop delay) gives ``R_pred(t + delta)``.
3. *Control*: the reference ``r = readout(R_pred)`` (default: the mean of the first state
   coordinate), the compensator and controller ``C_delay C`` (discretized by zero-order hold at
   ``T``) act on ``e = r - y``, and ``u`` reaches the plant after the loop delay (an exact delay
   line of ``delay_s / T`` frames).
4. *Checks*: phase margin >= ``safe_phase_deg`` (exact analysis of the design at its delay),
   ``||C x* - tau||``, and, every ``context_every`` frames, context preservation
   ``D_context(Pre-ORTSF(t), Post-ORTSF(t))`` between the scene and the scene with predicted
   states (eq:ortsf_context; :func:`onnverify.topology.context.context_distance`).

The per-frame latency (steps 1-3 and the constraint check) is recorded; the context check is
timed separately because it computes persistence diagrams.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from onnverify.errors import ControlDesignError, DelayError, InvalidValueError
from onnverify.ortsf.analysis import analyze_loop
from onnverify.ortsf.design import LoopDesign
from onnverify.ortsf.predictor import FiniteDifferencePredictor

__all__ = ["IntegratedLoop", "IntegratedRun", "run_integrated"]


def _default_readout(states: np.ndarray, signal: np.ndarray) -> float:
    return float(np.mean(states[:, 0]))


@dataclass(frozen=True)
class IntegratedRun:
    """What :func:`run_integrated` recorded, one entry per frame (alg:integrated).

    Attributes:
        loop: the :class:`IntegratedLoop` that was run.
        times_s: frame times ``t_k`` in [s]: ``k T`` for an iterable of scenes, ``t_0 + k T``
            for a SceneSequence starting at ``t_0``.
        reference: ``r_k = readout(R_pred(t_k + delta))``, the reference computed from the
            predicted trace (eq:predict_discrete).
        control: ``u(t_k)``, the output of ``C_delay C`` at frame ``k`` (before the delay
            line; it reaches the plant ``delay_s / T`` frames later).
        output: ``y(t_k)``, the plant output at frame ``k``, before this frame's input acts
            (any plant feedthrough is ignored, which is exact for a strictly proper plant).
        constraint_residuals: ``||C x* - tau||_2`` of the projected edge signal at each
            frame, recomputed from the scene's ``C`` and ``tau`` (not trusted from a solver).
        context_distances: ``(k, D_context(Pre-ORTSF(t_k), Post-ORTSF(t_k)))`` at the frames
            ``k`` with ``k % context_every == 0`` (eq:ortsf_context), the scene against the
            scene with predicted states; empty when ``context_every == 0``.
        latency_s: per-frame wall-clock time in [s] (``time.perf_counter``) of steps 1-3 and
            the constraint check; the context check is excluded.
        context_latency_s: wall-clock time in [s] of each context check, one per entry of
            ``context_distances``.
        phase_margin_deg: the smallest effective phase margin in [deg] of ``loop.design`` at
            its delay, from the exact analysis (:func:`onnverify.ortsf.analyze_loop`,
            eq:phase_margin); ``inf`` when the loop has no gain crossover.
        delay_margin_s: the exact delay margin in [s] of ``loop.design`` from the same
            analysis.
        phase_margin_ok: the alg:integrated Phase 3 check: the loop is stable at its delay
            and ``phase_margin_deg >= loop.safe_phase_deg`` (``phi_safe``, eq:phase_safe).
    """

    loop: IntegratedLoop
    times_s: tuple[float, ...]
    reference: tuple[float, ...]
    control: tuple[float, ...]  # u(t)
    output: tuple[float, ...]  # y(t)
    constraint_residuals: tuple[float, ...]  # ||C x* - tau||
    context_distances: tuple[tuple[int, float], ...]  # (frame, D_context) where checked
    latency_s: tuple[float, ...]
    context_latency_s: tuple[float, ...]
    phase_margin_deg: float
    delay_margin_s: float | None
    phase_margin_ok: bool

    @property
    def latency_median_s(self) -> float:
        return float(np.median(self.latency_s))

    @property
    def latency_p99_s(self) -> float:
        return float(np.percentile(self.latency_s, 99))

    @property
    def max_constraint_residual(self) -> float:
        return float(max(self.constraint_residuals, default=0.0))


class _Projection:
    """The CPL program's KKT solution with ``S = C W^-1 C'`` factorized once per topology."""

    def __init__(self, scene: Any) -> None:
        import scipy.linalg

        from onnverify.programs import build_projection

        self.program = build_projection(scene)  # validates connectivity and the rank of C
        self.key = (scene.edges.tobytes(), scene.C.toarray().tobytes() if hasattr(scene.C, "toarray") else np.asarray(scene.C).tobytes())
        C = scene.C.toarray() if hasattr(scene.C, "toarray") else np.asarray(scene.C, dtype=float)
        self.C = C
        self.winv = 1.0 / np.asarray(self.program.weights, dtype=float)
        self.factor = scipy.linalg.cho_factor((C * self.winv) @ C.T) if C.shape[0] else None

    def matches(self, scene: Any) -> bool:
        C = scene.C.toarray() if hasattr(scene.C, "toarray") else np.asarray(scene.C)
        return self.key == (scene.edges.tobytes(), np.asarray(C, dtype=float).tobytes())

    def __call__(self, x_hat: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, float]:
        if self.factor is None:
            return x_hat.copy(), 0.0
        import scipy.linalg

        y = scipy.linalg.cho_solve(self.factor, self.C @ x_hat - tau)
        x = x_hat - self.winv * (self.C.T @ y)
        return x, float(np.linalg.norm(self.C @ x - tau))


@dataclass(frozen=True)
class IntegratedLoop:
    """An ONN + ORTSF loop: ``design`` (plant, controller, compensator, delay) at ``frame_period_s``.

    ``readout(states, signal) -> float`` maps the predicted trace (node states ``(n, d)`` and
    the projected edge signal ``(m,)``) to the scalar reference; ``horizon_s`` is the
    predictor's delta (default ``design.delay_s``).

    Attributes:
        design: the :class:`LoopDesign`: plant ``G``, controller ``C``, compensator
            ``C_delay`` and loop delay ``Delta t``. ``C_delay C`` must be proper to run in
            discrete time, and ``design.delay_s`` a whole number of frames (else
            :class:`DelayError`).
        frame_period_s: ``T`` in [s], > 0: the frame period; also the predictor's history
            window ``h`` (eq:predict_discrete) and the zero-order-hold period of ``C_delay C``
            and ``G``.
        readout: ``readout(states, signal) -> float``, the reference ``r`` from the predicted
            trace; ``None`` (default) takes the mean of the first state coordinate over nodes.
        horizon_s: the prediction horizon ``delta`` in [s] of eq:predict_discrete; ``None``
            (default) uses ``design.delay_s``.
        safe_phase_deg: ``phi_safe`` in [deg] of eq:phase_safe, the alg:integrated Phase 3
            threshold for ``IntegratedRun.phase_margin_ok``; default 20.
        context_every: compute ``D_context`` (eq:ortsf_context) every this many frames
            (frames ``0, n, 2n, ...``); 0 (default) never, since it computes persistence
            diagrams.
    """

    design: LoopDesign
    frame_period_s: float
    readout: Callable[[np.ndarray, np.ndarray], float] | None = None
    horizon_s: float | None = None
    safe_phase_deg: float = 20.0
    context_every: int = 0

    def __post_init__(self) -> None:
        if not isinstance(self.design, LoopDesign):
            raise ControlDesignError(f"design: expected a LoopDesign, got {type(self.design).__name__}", field="design")
        T = float(self.frame_period_s)
        if not (math.isfinite(T) and T > 0):
            raise InvalidValueError(f"frame_period_s={self.frame_period_s!r}: expected > 0 seconds", field="frame_period_s")
        frames = self.design.delay_s / T
        if abs(frames - round(frames)) > 1e-9 * max(1.0, frames):
            raise DelayError(
                f"design.delay_s={self.design.delay_s!r}: the integrated loop needs a whole number of frames "
                f"of {T!r} s (got {frames:.6g})",
                field="delay_s",
            )
        if not isinstance(self.context_every, int) or self.context_every < 0:
            raise InvalidValueError(f"context_every={self.context_every!r}: expected an integer >= 0", field="context_every")


def _discrete(tf_num: np.ndarray, tf_den: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    import scipy.signal

    A, B, C, D = scipy.signal.tf2ss(tf_num, tf_den)
    Ad, Bd, Cd, Dd, _ = scipy.signal.cont2discrete((A, B, C, D), T, method="zoh")
    return Ad, Bd[:, 0], Cd[0, :], float(Dd[0, 0])


def run_integrated(loop: IntegratedLoop, scenes: Any, *, n_frames: int | None = None) -> IntegratedRun:
    """Run alg:integrated over ``scenes`` (a SceneSequence, or an iterable of scenes, one per frame).

    With a SceneSequence the active scene at ``t_k`` is the one whose interval contains it and
    ``n_frames`` defaults to covering the last scene for one frame; with an iterable, one frame
    per scene.

    Args:
        loop: the :class:`IntegratedLoop` (design, frame period, readout, checks).
        scenes: a :class:`onnverify.SceneSequence`, or a non-empty iterable of
            :class:`onnverify.Scene` objects, one per frame. The CPL program is rebuilt (and
            the predictor's history reset) whenever the topology changes.
        n_frames: number of frames to run. ``None`` (default): for a SceneSequence,
            ``floor((t_last - t_0) / T) + 1``; for an iterable, one per scene. With an
            iterable, a larger value repeats the last scene and a smaller one truncates.

    Raises :class:`UnstableLoopError` when ``loop.design`` is unstable at zero delay,
    :class:`ControlDesignError` when ``C_delay C`` is improper, and
    :class:`InvalidValueError` for an empty iterable of scenes.
    """
    T = float(loop.frame_period_s)
    frames = _frames(scenes, T, n_frames)
    analysis = analyze_loop(loop.design)
    design = loop.design
    ctrl = design.controller if design.compensator is None else design.compensator * design.controller
    cn, cd = np.asarray(ctrl.num[0][0], dtype=float), np.asarray(ctrl.den[0][0], dtype=float)
    if np.trim_zeros(cn, "f").size > np.trim_zeros(cd, "f").size:
        raise ControlDesignError("controller: the integrated loop needs a proper C_delay * C to run in discrete time", field="controller")
    Ac, Bc, Cc, Dc = _discrete(cn, cd, T)
    Ap, Bp, Cp, Dp = _discrete(np.asarray(design.plant.num[0][0], dtype=float), np.asarray(design.plant.den[0][0], dtype=float), T)
    delay_frames = int(round(design.delay_s / T))
    predictor = FiniteDifferencePredictor(design.delay_s if loop.horizon_s is None else loop.horizon_s, T)
    readout = loop.readout or _default_readout
    xc, xp = np.zeros(Ac.shape[0]), np.zeros(Ap.shape[0])
    line = [0.0] * delay_frames
    projection: _Projection | None = None
    previous_trace: tuple[np.ndarray, np.ndarray] | None = None
    rec: dict[str, list] = {k: [] for k in ("t", "r", "u", "y", "res", "lat", "ctx", "ctx_lat")}
    for k, (t, scene) in enumerate(frames):
        start = time.perf_counter()
        if projection is None or not projection.matches(scene):
            projection = _Projection(scene)
            previous_trace = None
        x_star, residual = projection(np.asarray(scene.x_hat, dtype=float), np.asarray(scene.tau, dtype=float))
        states = np.asarray(scene.states, dtype=float)
        if previous_trace is None:
            previous_trace = (states, x_star)
        pred_states = predictor.predict(states, previous_trace[0])
        pred_signal = predictor.predict(x_star, previous_trace[1])
        previous_trace = (states, x_star)
        r = float(readout(pred_states, pred_signal))
        y = float(Cp @ xp)  # strictly proper plant: no feedthrough from this frame's input
        e = r - y
        u = float(Cc @ xc) + Dc * e
        xc = Ac @ xc + Bc * e
        line.append(u)
        applied = line.pop(0)
        xp = Ap @ xp + Bp * applied
        rec["lat"].append(time.perf_counter() - start)
        rec["t"].append(t)
        rec["r"].append(r)
        rec["u"].append(u)
        rec["y"].append(y)
        rec["res"].append(residual)
        if loop.context_every and k % loop.context_every == 0:
            from onnverify.topology.context import context_distance

            c0 = time.perf_counter()
            d = context_distance(scene, scene.replace_states(pred_states)).total
            rec["ctx_lat"].append(time.perf_counter() - c0)
            rec["ctx"].append((k, float(d)))
    pm = analysis.phase_margin_deg
    return IntegratedRun(
        loop=loop,
        times_s=tuple(rec["t"]),
        reference=tuple(rec["r"]),
        control=tuple(rec["u"]),
        output=tuple(rec["y"]),
        constraint_residuals=tuple(rec["res"]),
        context_distances=tuple(rec["ctx"]),
        latency_s=tuple(rec["lat"]),
        context_latency_s=tuple(rec["ctx_lat"]),
        phase_margin_deg=pm,
        delay_margin_s=analysis.delay_margin_s,
        phase_margin_ok=bool(analysis.stable and pm >= loop.safe_phase_deg),
    )


def _frames(scenes: Any, T: float, n_frames: int | None) -> Iterable[tuple[float, Any]]:
    from onnverify.sequence import SceneSequence

    if isinstance(scenes, SceneSequence):
        times = np.asarray(scenes.times_s, dtype=float)
        count = n_frames if n_frames is not None else int(math.floor((times[-1] - times[0]) / T)) + 1
        out = []
        for k in range(count):
            t = times[0] + k * T
            idx = int(np.searchsorted(times, t + 1e-12, side="right") - 1)
            out.append((t, scenes.scenes[max(idx, 0)]))
        return out
    items = list(scenes)
    if not items:
        raise InvalidValueError("scenes: expected at least one scene", field="scenes")
    if n_frames is not None:
        items = [items[min(k, len(items) - 1)] for k in range(n_frames)]
    return [(k * T, s) for k, s in enumerate(items)]
