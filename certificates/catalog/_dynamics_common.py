"""Helpers of the sequence, trace and rate claims (``dynamics.py``, ``ortsf_trace.py``).

The ONN run along a :class:`onnverify.SceneSequence` (:func:`run_onn`) is the one object
T3.tracking and T7.adaptation are computed from. Its time model (documented in both claims):

* on interval ``[t_k, t_{k+1})`` the layer iterates ``x_{j+1} = T_k(x_j)`` (the projection-
  consensus operator of scene ``k``, eq:projection_consensus_op, default step
  ``1/(L + ||L1||)``) ``n`` times, evenly spaced: iterate ``j`` sits at ``t_k + j d_k / n``
  and ``c_t`` is the piecewise-linear path through the iterates, so ``||c_dot||`` on a
  sub-interval is ``||x_{j+1} - x_j|| / (d_k / n)``;
* at ``t_{k+1}`` the state just before is ``c^- = x_n`` (scene ``k``); the sequence's
  transition map carries it, ``phi_k c^- + o_k`` (kept edges keep their value, an added edge
  starts at the new scene's ``x_hat``), and the layer's first update on the new scene is the
  state just after, ``c^+ = T_{k+1}(phi_k c^- + o_k)``; so
  ``e_k = ||c^+ - (phi_k c^- + o_k)||`` (eq:tracking_error).

Each iterate is feasible for its scene (``T`` ends with the projection onto
``{Cx = tau}``); a run whose iterates are not feasible to the tolerance is recorded as an
inaccurate solve (the verdict is then INCONCLUSIVE).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from certificates.catalog import _onn_common as onn
from certificates.core import SolveRecord
from certificates.errors import ClaimInputError

__all__ = [
    "OnnRun",
    "arb_norm",
    "check_number",
    "decode_sequence",
    "encode_sequence",
    "fixed_point",
    "perturbed_sequence",
    "run_onn",
]


def check_number(value: Any, field: str, *, positive: bool = False, nonnegative: bool = False,
                 allow_none: bool = True) -> float | None:
    """``value`` as a finite float (``None`` passes when allowed), else :class:`ClaimInputError`."""
    if value is None:
        if allow_none:
            return None
        raise ClaimInputError(f"{field}: expected a number, got None", field=field)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ClaimInputError(f"{field}={value!r}: expected a number", field=field)
    v = float(value)
    if not math.isfinite(v):
        raise ClaimInputError(f"{field}={value!r}: expected a finite number", field=field)
    if positive and v <= 0:
        raise ClaimInputError(f"{field}={value!r}: expected a number > 0", field=field)
    if nonnegative and v < 0:
        raise ClaimInputError(f"{field}={value!r}: expected a number >= 0", field=field)
    return v


def check_sequence(sequence: Any, field: str = "sequence", *, min_scenes: int = 2) -> Any:
    from onnverify.sequence import SceneSequence

    if not isinstance(sequence, SceneSequence):
        raise ClaimInputError(f"{field}: expected an onnverify.SceneSequence, got {type(sequence).__name__}",
                              field=field)
    if len(sequence) < min_scenes:
        raise ClaimInputError(f"{field}: expected at least {min_scenes} scenes, got {len(sequence)}", field=field)
    for k, s in enumerate(sequence.scenes):
        if not s.is_connected:
            raise ClaimInputError(f"{field}.scenes[{k}]: the ONN layer needs a connected scene "
                                  f"({s.n_components} components)", field=f"{field}.scenes[{k}]")
        onn.check_size(s.n_edges, f"{field}.scenes[{k}].edges")
    return sequence


def encode_sequence(sequence: Any) -> dict[str, Any]:
    """``SceneSequence.to_dict`` (which round-trips exactly)."""
    return check_sequence(sequence, min_scenes=1).to_dict()


def decode_sequence(data: Mapping[str, Any]) -> Any:
    from onnverify.sequence import SceneSequence

    return SceneSequence.from_dict(dict(data))


@dataclass(frozen=True, eq=False)
class OnnRun:
    """The layer's run along a sequence (module docstring).

    ``iterates[k]``: ``(n+1, m_k)`` states on interval ``k`` (``k < K-1``); ``dt_s[k]`` the
    spacing ``d_k / n``; ``x_minus[k]``, ``carried[k]``, ``x_plus[k]`` the states at
    transition ``k`` (into scene ``k+1``); ``rates[k]`` the exact contraction factor of
    ``T_k`` on its feasible set; ``records`` one feasibility record per scene.
    """

    sequence: Any
    steps: int
    iterates: tuple[np.ndarray, ...]
    dt_s: tuple[float, ...]
    x_minus: tuple[np.ndarray, ...]
    carried: tuple[np.ndarray, ...]
    x_plus: tuple[np.ndarray, ...]
    rates: tuple[float | None, ...]
    records: tuple[SolveRecord, ...]

    @property
    def tracking_errors(self) -> np.ndarray:
        """``e_k = ||c^+ - (phi_k c^- + o_k)||`` per transition."""
        return np.array([float(np.linalg.norm(p - c)) for p, c in zip(self.x_plus, self.carried)])

    @property
    def interval_rates(self) -> np.ndarray:
        """``max_j ||x_{j+1} - x_j|| / (d_k / n)`` per interval (the max of ``||c_dot||`` on it)."""
        out = []
        for its, dt in zip(self.iterates, self.dt_s):
            steps = np.linalg.norm(np.diff(its, axis=0), axis=1) if its.shape[0] > 1 else np.zeros(1)
            out.append(float(steps.max(initial=0.0)) / dt)
        return np.array(out)


def _iterate(program: Any, x0: np.ndarray, n: int) -> np.ndarray:
    """``[x0, T x0, ..., T^n x0]``; an exactly-converged run (step 0) is held at its limit."""
    its, _ = _iterate_with_rate(program, x0, n)
    return its


def _iterate_with_rate(program: Any, x0: np.ndarray, n: int) -> tuple[np.ndarray, float | None]:
    """:func:`_iterate` and the exact contraction factor of ``T`` on its feasible set."""
    from onnverify.programs.consensus import consensus_iteration

    trace = consensus_iteration(program, x0=x0, max_iter=n, rtol=0.0, store_iterates=True)
    its = np.asarray(trace.iterates)
    if its.shape[0] < n + 1:
        its = np.vstack([its, np.repeat(its[-1:], n + 1 - its.shape[0], axis=0)])
    return its, trace.exact_rate


def _feasibility_record(label: str, scene: Any, states: np.ndarray, tolerance: float) -> SolveRecord:
    C, tau = onn.dense(scene.C).reshape(-1, scene.n_edges), np.asarray(scene.tau, dtype=float)
    if C.shape[0] == 0 or states.shape[0] == 0:
        worst = 0.0
    else:
        worst = float(np.max(np.linalg.norm(states @ C.T - tau[None, :], axis=1)))
    scale = max(1.0, float(np.linalg.norm(tau)), float(np.abs(states).max(initial=0.0)))
    return onn.own_record(label, "onnverify.consensus_iteration", accurate=worst <= 10 * tolerance * scale,
                          residuals={"max_constraint_violation": worst})


def run_onn(sequence: Any, *, steps: int, x0: Any = None, tolerance: float) -> OnnRun:
    """The layer's run along ``sequence`` with ``steps`` iterations per interval (module docstring)."""
    from onnverify.programs.consensus import build_consensus

    scenes = sequence.scenes
    durations = np.asarray(sequence.durations_s, dtype=float)
    x = np.array(scenes[0].x_hat if x0 is None else x0, dtype=float)
    if x.shape != (scenes[0].n_edges,) or not np.all(np.isfinite(x)):
        raise ClaimInputError(f"x0: expected {scenes[0].n_edges} finite numbers, got shape {x.shape}", field="x0")
    iterates, dts, minus, carried, plus, rates, records = [], [], [], [], [], [], []
    start = x
    for k in range(len(scenes) - 1):
        program = build_consensus(scenes[k])
        rates.append(_iterate_with_rate(program, start, 1)[1])
        if k == 0:
            its = _iterate(program, start, steps)
        else:
            its = _iterate(program, start, steps + 1)
            plus.append(its[1].copy())
            its = its[1:]
        records.append(_feasibility_record(f"ONN run on scene {k}", scenes[k], its[0 if k else 1:], tolerance))
        iterates.append(its)
        dts.append(float(durations[k]) / steps)
        minus.append(its[-1].copy())
        start = sequence.transitions[k].apply(its[-1])
        carried.append(start.copy())
    last = build_consensus(scenes[-1])
    its = _iterate(last, start, 1)
    plus.append(its[1].copy())
    records.append(_feasibility_record(f"ONN update on scene {len(scenes) - 1}", scenes[-1], its[1:], tolerance))
    return OnnRun(sequence, steps, tuple(iterates), tuple(dts), tuple(minus), tuple(carried), tuple(plus),
                  tuple(rates), tuple(records))


def fixed_point(program: Any, *, tolerance: float) -> tuple[np.ndarray, SolveRecord]:
    """``x* = argmin_{Cx = tau} E`` (the layer's structured solve), judged by its own residuals:
    the fixed-point residual ``||T(x*) - x*||`` and the feasibility ``||C x* - tau||``."""
    from onnverify.programs.consensus import consensus_iteration

    trace = consensus_iteration(program, x0=np.asarray(program.scene.x_hat, dtype=float), max_iter=1, rtol=0.0,
                                store_iterates=False)
    x_star = np.asarray(trace.fixed_point, dtype=float)
    step = consensus_iteration(program, x0=x_star, max_iter=1, rtol=0.0, store_iterates=True)
    fp_res = float(np.linalg.norm(np.asarray(step.iterates)[-1] - x_star))
    scene = program.scene
    C = onn.dense(scene.C).reshape(-1, scene.n_edges)
    feas = float(np.linalg.norm(C @ x_star - np.asarray(scene.tau))) if C.shape[0] else 0.0
    scale = max(1.0, float(np.linalg.norm(x_star)))
    record = onn.own_record("fixed point x* (structured KKT solve)", "onnverify.consensus_iteration",
                            accurate=max(fp_res, feas) <= 10 * tolerance * scale,
                            residuals={"fixed_point_residual": fp_res, "constraint_violation": feas})
    return x_star, record


def arb_norm(values: Any) -> Any:
    """An ``arb`` enclosure of the Euclidean norm of a float vector (its exact binary64 entries)."""
    import flint

    total = flint.arb(0)
    for v in np.asarray(values, dtype=float).ravel():
        b = flint.arb(float(v))
        total += b * b
    return total.sqrt()


def arb_apply(transition: Any, x: np.ndarray) -> list[Any]:
    """``phi_k x + o_k`` entry by entry in ``arb`` (the map's entries are exact floats)."""
    import flint

    M = transition.matrix.tocsr()
    out = []
    for i in range(M.shape[0]):
        acc = flint.arb(float(transition.offset[i]))
        for p in range(M.indptr[i], M.indptr[i + 1]):
            acc += flint.arb(float(M.data[p])) * flint.arb(float(x[M.indices[p]]))
        out.append(acc)
    return out


def arb_diff_norm(a: Any, b: Any) -> Any:
    """``||a - b||`` in ``arb`` for two sequences of numbers or balls.

    The sum of squares is clipped to its nonnegative part before the square root: a difference
    whose ball contains 0 (a residual that is zero up to rounding, e.g. a feasible iterate) squares
    to a ball reaching below 0, whose square root would be NaN and leave every comparison with it
    undecided.
    """
    import flint

    total = flint.arb(0)
    for u, v in zip(a, b):
        d = flint.arb(u) - flint.arb(v) if not isinstance(u, flint.arb) or not isinstance(v, flint.arb) else u - v
        total += d * d
    return total.nonnegative_part().sqrt()


def perturbed_sequence(scene: Any, *, relative: float = 0.05, duration_s: float = 1.0) -> Any | None:
    """A short sequence built from a user's scene (``from_user``): the scene; the scene with its
    observed signal perturbed (``x_hat + 5% max|x_hat|`` on every other edge) and ``tau`` shifted
    by the same amount; then that scene with one cycle edge removed (the last non-bridge edge),
    if it has one. One second per interval. ``None`` for a disconnected or edgeless scene."""
    import networkx as nx

    from onnverify.sequence import SceneSequence

    if scene is None or getattr(scene, "n_edges", 0) == 0 or not scene.is_connected:
        return None
    if scene.n_edges > onn.DENSE_MAX:
        return None
    x = np.asarray(scene.x_hat, dtype=float)
    amp = relative * max(1.0, float(np.abs(x).max(initial=0.0)))
    bump = np.where(np.arange(x.size) % 2 == 0, amp, 0.0)
    second = scene.replace_signal(x + bump)
    if scene.n_constraints:
        second = second.replace_tau(np.asarray(scene.tau, dtype=float) + amp)
    scenes = [scene, second]
    G = nx.Graph()
    G.add_nodes_from(range(scene.n_nodes))
    G.add_edges_from(map(tuple, np.asarray(scene.edges).tolist()))
    bridges = {frozenset(b) for b in nx.bridges(G)}
    cycle_edges = [e for e, (s, t) in enumerate(np.asarray(scene.edges).tolist()) if frozenset((s, t)) not in bridges]
    if cycle_edges and scene.constraints_kind == "fundamental":
        drop = cycle_edges[-1]
        keep = np.array([e for e in range(scene.n_edges) if e != drop])
        ids = scene.node_ids
        third = type(scene)(
            node_ids=ids, edges=[(ids[s], ids[t]) for s, t in np.asarray(scene.edges)[keep].tolist()],
            states=scene.states, node_labels=scene.node_labels, node_weights=scene.node_weights,
            relations=tuple(scene.relations[e] for e in keep), edge_weights=np.asarray(scene.edge_weights)[keep],
            x_hat=(x + bump)[keep], name=f"{scene.name} (edge {drop} removed)")
        scenes.append(third)
    times = tuple(float(k) * duration_s for k in range(len(scenes)))
    return SceneSequence(scenes=tuple(scenes), times_s=times)
