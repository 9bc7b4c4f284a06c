"""The claims about scene sequences and rates: ``T3.tracking``, ``T7.context``,
``T7.adaptation``, ``PH.rate`` (claim ids of the paper).

T3 and T7.adaptation are computed from one run of the ONN layer along a
:class:`onnverify.SceneSequence` (time model in :mod:`certificates.claims._dynamics_common`):
``e_k`` at each transition, ``L_phi = max_k ||phi_k||_2``, ``M = max ||c_dot||`` between
transitions, ``T = t_last - t_0``. T7.context compares two scenes through
:func:`onnverify.topology.context_distance`. PH.rate follows ``d_PH`` of the edge-signal
filtration along the projection-consensus iteration. A REFUTED verdict is re-checked in ball
arithmetic (python-flint) on the run's binary64 states, so it is exact for that run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

import certificates
from certificates.claim import Claim, Evidence, band_for, tolerance_value
from certificates.claims import _dynamics_common as dc
from certificates.claims import _onn_common as onn
from certificates.core import Assumption, Quantity, Rigor, decide
from certificates.errors import ClaimInputError

__all__ = ["ContextInput", "RateInput", "TrackingInput", "adaptation_sequence", "canonical_sequence"]


# ---------------------------------------------------------------------------- inputs


@dataclass(frozen=True, eq=False)
class TrackingInput:
    """A scene sequence and the run's parameters: ``steps_per_interval`` iterations of the layer
    per interval, the start ``x0`` (default scene 0's ``x_hat``), and the constants the paper
    leaves open: ``mu`` (a number, ``"onn"`` for the layer's own decay rate, or ``None``: the
    tightest valid mu is computed) and ``L_context`` (T7.adaptation; ``None``: tightest valid)."""

    sequence: Any
    steps_per_interval: int = 10
    x0: Any = None
    mu: float | str | None = None
    L_context: float | None = None

    def __post_init__(self) -> None:
        dc.check_sequence(self.sequence)
        n = self.steps_per_interval
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= 10000:
            raise ClaimInputError(f"steps_per_interval={n!r}: expected an integer in [1, 10000]",
                                  field="steps_per_interval")
        object.__setattr__(self, "steps_per_interval", int(n))
        if isinstance(self.mu, str):
            if self.mu != "onn":
                raise ClaimInputError(f"mu={self.mu!r}: expected a number > 0, 'onn' or None", field="mu")
        else:
            object.__setattr__(self, "mu", dc.check_number(self.mu, "mu", positive=True))
        object.__setattr__(self, "L_context", dc.check_number(self.L_context, "L_context", nonnegative=True))
        if self.x0 is not None:
            x0 = np.asarray(self.x0, dtype=float)
            if x0.shape != (self.sequence.scenes[0].n_edges,) or not np.all(np.isfinite(x0)):
                raise ClaimInputError(f"x0: expected {self.sequence.scenes[0].n_edges} finite numbers, "
                                      f"got shape {x0.shape}", field="x0")
            object.__setattr__(self, "x0", x0)


@dataclass(frozen=True, eq=False)
class ContextInput:
    """Two scenes at ``t`` and ``t + delta_s`` (same edge set) and the constants of
    eq:contextual_stability_bound the paper leaves to the user: ``L_context``, ``L_total``
    (the composite loss at ``t``), ``eps_conf``, ``L_c``, ``sigma``."""

    scene_t: Any
    scene_t_delta: Any
    delta_s: float = 1.0
    L_context: float | None = None
    L_total: float | None = None
    eps_conf: float | None = None
    L_c: float | None = None
    sigma: float | None = None

    def __post_init__(self) -> None:
        onn.check_scene(self.scene_t, "scene_t")
        onn.check_scene(self.scene_t_delta, "scene_t_delta")
        object.__setattr__(self, "delta_s", dc.check_number(self.delta_s, "delta_s", positive=True, allow_none=False))
        for name in ("L_context", "L_total", "L_c", "sigma"):
            object.__setattr__(self, name, dc.check_number(getattr(self, name), name, nonnegative=True))
        eps = dc.check_number(self.eps_conf, "eps_conf")
        if eps is not None and not 0 < eps < 1:
            raise ClaimInputError(f"eps_conf={eps!r}: expected a probability in (0, 1)", field="eps_conf")
        object.__setattr__(self, "eps_conf", eps)


@dataclass(frozen=True, eq=False)
class RateInput:
    """A scene, the step ``eta`` (default ``1/(L + ||L1||)``), the iteration count ``iterations``
    and the start ``x0`` (default ``x_hat``) of the projection-consensus iteration (PH.rate)."""

    scene: Any
    eta: float | None = None
    iterations: int = 200
    x0: Any = None

    def __post_init__(self) -> None:
        onn.check_scene(self.scene)
        object.__setattr__(self, "eta", dc.check_number(self.eta, "eta", positive=True))
        n = self.iterations
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 2 <= int(n) <= 5000:
            raise ClaimInputError(f"iterations={n!r}: expected an integer in [2, 5000]", field="iterations")
        object.__setattr__(self, "iterations", int(n))
        if self.x0 is not None:
            x0 = np.asarray(self.x0, dtype=float)
            if x0.shape != (self.scene.n_edges,) or not np.all(np.isfinite(x0)):
                raise ClaimInputError(f"x0: expected {self.scene.n_edges} finite numbers, got shape {x0.shape}",
                                      field="x0")
            object.__setattr__(self, "x0", x0)


# ---------------------------------------------------------------------------- canonical inputs


def _square(x_hat: Any, tau: Any, *, diagonal: bool = True, name: str = "square") -> Any:
    from onnverify.scene import Scene

    edges = [("table", "book"), ("book", "cup"), ("cup", "shelf"), ("shelf", "table")]
    if diagonal:
        edges.append(("table", "cup"))
    return Scene(node_ids=("table", "book", "cup", "shelf"), edges=edges, x_hat=x_hat, tau=tau, name=name)


def canonical_sequence(n_scenes: int = 6, duration_s: float = 0.5) -> Any:
    """The T1 square with its diagonal, alternately removed and restored (``n_scenes`` scenes,
    ``duration_s`` each), the observed signal drifting by 0.1 per scene."""
    from onnverify.sequence import SceneSequence

    base = np.array([1.0, 0.5, -0.25, 0.75, 2.0])
    scenes = []
    for k in range(n_scenes):
        x = base + 0.1 * k
        if k % 2 == 0:
            scenes.append(_square(x, [0.5, -1.0], name=f"square {k}"))
        else:
            scenes.append(_square(x[:4], [0.5], diagonal=False, name=f"square {k} (no diagonal)"))
    return SceneSequence(scenes=tuple(scenes), times_s=tuple(duration_s * k for k in range(n_scenes)))


def adaptation_sequence(n_scenes: int = 4, duration_s: float = 0.5, growth: float = 0.1,
                        tau: Any = (2.0, -3.0)) -> Any:
    """The T1 square with its diagonal, its cycle constraints reweighted ``C_k = (1 + growth k) C``
    (a constraint whose confidence grows) and ``tau`` fixed: a feasible ``x`` for scene ``k``
    has ``||C_{k+1} x - tau|| = growth/(1 + growth k) ||tau||`` while the tightest
    ``L_context d = growth ||C||_F``; the claim holds iff ``||tau|| <= (1 + growth k) ||C||_F``."""
    from onnverify.sequence import SceneSequence

    base = _square([1.0, 0.5, -0.25, 0.75, 2.0], list(tau))
    C = onn.dense(base.C)
    scenes = tuple(base.replace_constraints(C * (1.0 + growth * k), list(tau)).with_(name=f"square {k}")
                   for k in range(n_scenes))
    return SceneSequence(scenes=scenes, times_s=tuple(duration_s * k for k in range(n_scenes)))


# ---------------------------------------------------------------------------- shared


class _TrackingBase(Claim):
    input_kind = "scene_sequence"

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, TrackingInput):
            raise TypeError(f"expected a TrackingInput, got {type(input).__name__}")
        return {"sequence": dc.encode_sequence(input.sequence), "steps_per_interval": input.steps_per_interval,
                "x0": None if input.x0 is None else [float(v) for v in input.x0], "mu": input.mu,
                "L_context": input.L_context}

    def decode(self, data: Mapping[str, Any]) -> TrackingInput:
        return TrackingInput(dc.decode_sequence(data["sequence"]), steps_per_interval=int(data["steps_per_interval"]),
                             x0=data.get("x0"), mu=data.get("mu"), L_context=data.get("L_context"))

    def canonical_input(self) -> TrackingInput:
        # mu is the paper's "exponential decay rate": the layer's own rate is its most faithful value.
        return TrackingInput(canonical_sequence(), mu="onn")

    def from_user(self, scene: Any = None, design: Any = None) -> TrackingInput | None:
        seq = dc.perturbed_sequence(scene)
        return None if seq is None else TrackingInput(seq)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        return st.builds(TrackingInput, ost.scene_sequences(max_scenes=4, max_nodes=6),
                         steps_per_interval=st.integers(1, 8),
                         mu=st.one_of(st.none(), st.just("onn"), st.floats(0.05, 5.0)),
                         L_context=st.one_of(st.none(), st.floats(0.0, 10.0)))

    @staticmethod
    def _check(input: Any) -> TrackingInput:
        if not isinstance(input, TrackingInput):
            raise ClaimInputError(f"input: expected a TrackingInput, got {type(input).__name__}", field="input")
        return input


def _tracking_bound(L_phi: float, M: float, mu: float, T: float) -> float:
    """(L_phi M / mu)(1 - e^{-mu T}) (eq:cumulative_tracking); the limit L_phi M T at mu -> 0."""
    if mu == 0:
        return L_phi * M * T
    if math.isinf(mu):
        return 0.0
    return L_phi * M * (-math.expm1(-mu * T)) / mu


def _tightest_mu(total: float, L_phi: float, M: float, T: float) -> float | None:
    """The largest mu > 0 with (L_phi M/mu)(1 - e^{-mu T}) >= total (the bound decreases in mu
    from L_phi M T at 0+ to 0); inf when total == 0; None when no mu > 0 works."""
    from scipy.optimize import brentq

    sup = L_phi * M * T
    if total <= 0:
        return math.inf
    if not total < sup:
        return None
    hi = 1.0 / T
    while _tracking_bound(L_phi, M, hi, T) >= total:
        hi *= 2.0
    lo = hi / 2.0
    while _tracking_bound(L_phi, M, lo, T) < total and lo > 1e-300:
        lo /= 2.0
    return float(brentq(lambda mu: _tracking_bound(L_phi, M, mu, T) - total, lo, hi, xtol=1e-15 * hi, rtol=1e-13))


# ---------------------------------------------------------------------------- T3.tracking


@certificates.register
class Tracking(_TrackingBase):
    id = "T3.tracking"
    source = "thm:dynamic_tracking, def:tracking_error, def:piecewise_static, eq:onn_tracking_bound, eq:perf_tracking"
    statement = ("If the transition maps are uniformly L_phi-Lipschitz and ||c_dot_t|| <= M, the cumulative tracking "
                 "error satisfies sum_{k=0}^{N-1} e_k <= (L_phi M / mu)(1 - e^{-mu T}), e_k = ||c_{t_k^+} - "
                 "phi_k(c_{t_k^-})||, mu > 0 'the exponential decay rate', T the total observation time.")
    reading = ("On the layer's run along the sequence (n iterations of T_k evenly spaced on each interval, c_t "
               "piecewise linear through them; c^+ = T_{k+1}(phi_k c^- + o_k), the layer's first update after the "
               "transition): e_k = ||c^+ - (phi_k c^- + o_k)||, L_phi = max_k ||phi_k||_2 (dense 2-norm), "
               "M = max ||c_dot|| between transitions (the tightest valid M), T = t_last - t_0. mu: the user's number; "
               "'onn': the layer's slowest decay rate min_k -ln(rho_k)/(d_k/n) per second; unspecified: the theorem "
               "leaves mu free, so the claim is read as 'some mu > 0 makes it hold', i.e. sum e_k < sup_mu bound = "
               "L_phi M T, and the largest valid mu* is reported. The bound is at most L_phi M/mu for every T "
               "(eq:perf_tracking) while the sum grows with the number of transitions N: with a fixed mu long "
               "sequences must fail; and when the layer holds still between transitions (M = 0) any jump fails.")
    units = "1 (edge-signal norm)"
    assumption_statements = ("L_phi < inf", "mu > 0 (when supplied)", "every iterate feasible for its scene")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = self._check(input)
        tol = tolerance_value(tolerance)
        seq = inp.sequence
        run = dc.run_onn(seq, steps=inp.steps_per_interval, x0=inp.x0, tolerance=tol)
        e = run.tracking_errors
        total = float(e.sum())
        norms = [t.operator_norm for t in seq.transitions]
        dense_norms = [float(np.linalg.norm(t.matrix.toarray(), 2)) if t.matrix.size else 0.0 for t in seq.transitions]
        L_phi = max(dense_norms)
        rates = run.interval_rates
        M = float(rates.max())
        T = float(seq.times_s[-1] - seq.times_s[0])
        onn_rates = [(-math.log(r) / dt if r and r > 0 else math.inf) for r, dt in zip(run.rates, run.dt_s)
                     if r is not None]
        mu_onn = min(onn_rates) if onn_rates else None
        mu_star = _tightest_mu(total, L_phi, M, T)
        if inp.mu is None:
            mu_used, bound = None, L_phi * M * T
            reading_mu = "none supplied: existence of a valid mu (bound = sup over mu > 0)"
        else:
            mu_used = mu_onn if inp.mu == "onn" else float(inp.mu)
            bound = None if mu_used is None else _tracking_bound(L_phi, M, mu_used, T)
            reading_mu = "the layer's decay rate" if inp.mu == "onn" else "supplied by the user"
        assumptions = [
            Assumption("transition_maps_lipschitz", "the transition maps are uniformly Lipschitz (L_phi < inf)",
                       bool(math.isfinite(L_phi)), f"L_phi = max_k ||phi_k||_2 = {L_phi:.6g}"),
        ]
        if inp.mu is not None:
            assumptions.append(Assumption("mu_positive", "mu > 0 (the exponential decay rate)",
                                          None if mu_used is None else bool(mu_used > 0),
                                          f"mu = {mu_used!r} ({reading_mu})"))
        quantities = [
            Quantity("sum_tracking_errors", total, "1", "sum_k e_k over the N transitions"),
            Quantity("N", float(len(e)), "1", "number of transitions"),
            Quantity("max_tracking_error", float(e.max(initial=0.0)), "1", "max_k e_k"),
            Quantity("L_phi", L_phi, "1", "max_k ||phi_k||_2 (dense 2-norm of each transition matrix)"),
            Quantity("L_phi_sequence", max(norms), "1", "max_k TransitionMap.operator_norm"),
            Quantity("M", M, "1/s", "max ||c_dot|| between transitions (the tightest valid M)"),
            Quantity("T", T, "s", "total observation time t_last - t_0"),
            Quantity("mu", mu_used, "1/s", f"mu used ({reading_mu})"),
            Quantity("mu_tightest", mu_star, "1/s", "largest mu > 0 for which the bound holds on this run "
                     "(inf: any mu; None: no mu > 0 works)"),
            Quantity("mu_onn", mu_onn, "1/s", "slowest decay rate of the layer, min_k -ln(rho_k)/(d_k/n)"),
            Quantity("bound_sup_over_mu", L_phi * M * T, "1", "L_phi M T, the bound's supremum over mu > 0"),
            Quantity("bound_at_mu_onn", None if mu_onn is None else _tracking_bound(L_phi, M, mu_onn, T), "1",
                     "(L_phi M/mu_onn)(1 - e^{-mu_onn T})"),
            Quantity("perf_bound_at_mu_onn", None if not mu_onn else L_phi * M / mu_onn, "1",
                     "L_phi M / mu_onn (eq:perf_tracking, independent of T and N)"),
            Quantity("sum_offsets", float(sum(np.linalg.norm(t.offset) for t in seq.transitions)), "1",
                     "sum_k ||o_k|| (initial values of added edges)"),
        ]
        times = np.asarray(seq.times_s)
        cum = np.cumsum(e)
        plot_bound = [L_phi * M * (t - times[0]) if mu_used is None else _tracking_bound(L_phi, M, mu_used, t - times[0])
                      for t in times[1:]]
        artifacts = {"plots": [{
            "type": "series", "title": "T3.tracking: cumulative tracking error vs the bound",
            "x": [float(t) for t in times[1:]], "ys": {"sum_{j<=k} e_j": [float(c) for c in cum],
                                                       "bound (T = t_k - t_0)": [float(b) for b in plot_bound]},
            "xlabel": "t (s)", "ylabel": "cumulative error"}]}
        band = band_for(tolerance, total, bound if bound is not None else 0.0)

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import compare

            lhs = flint.arb(0)
            for k, tr in enumerate(seq.transitions):
                lhs += dc.arb_diff_norm(run.x_plus[k].tolist(), dc.arb_apply(tr, run.x_minus[k]))
            M_b = flint.arb(0)
            for k, its in enumerate(run.iterates):
                dt = (flint.arb(float(seq.times_s[k + 1])) - flint.arb(float(seq.times_s[k]))) / run.steps
                for j in range(its.shape[0] - 1):
                    M_b = M_b.max(dc.arb_diff_norm(its[j + 1].tolist(), its[j].tolist()) / dt)
            T_b = flint.arb(float(seq.times_s[-1])) - flint.arb(float(seq.times_s[0]))
            L_b = flint.arb(L_phi)
            if mu_used is None:
                rhs = L_b * M_b * T_b
            elif math.isinf(mu_used):
                rhs = flint.arb(0)
            else:
                mu_b = flint.arb(mu_used)
                rhs = L_b * M_b * (1 - (-mu_b * T_b).exp()) / mu_b
            holds = compare(lhs, rhs, "<=")
            return (None if holds is None else not holds), Rigor.VERIFIED_FLOAT

        decision = decide(measured=total, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=run.records, recheck=recheck)
        return Evidence(decision, bound, total, tuple(quantities), tuple(assumptions), tuple(run.records), artifacts)


# ---------------------------------------------------------------------------- T7.adaptation


def _aligned_constraint_change(seq: Any, k: int) -> tuple[float | None, float | None]:
    """(||C_{k+1} phi_k - C_k||_F, ||tau_{k+1} - tau_k||) when the constraint counts agree, else Nones."""
    a, b = seq.scenes[k], seq.scenes[k + 1]
    if a.n_constraints != b.n_constraints:
        return None, None
    Ca = onn.dense(a.C).reshape(-1, a.n_edges)
    Cb = onn.dense(b.C).reshape(-1, b.n_edges) @ seq.transitions[k].matrix.toarray()
    return float(np.linalg.norm(Cb - Ca, "fro")), float(np.linalg.norm(np.asarray(b.tau) - np.asarray(a.tau)))


def _d_ph(a: Any, b: Any) -> float:
    """d_PH of the two scenes' own filtrations (as in onnverify.topology.context_distance)."""
    from onnverify.topology.bottleneck import ph_distance
    from onnverify.topology.filtration import edge_filtration
    from onnverify.topology.persistence import diagrams

    return float(ph_distance(diagrams(edge_filtration(a)), diagrams(edge_filtration(b))))


@certificates.register
class Adaptation(_TrackingBase):
    id = "T7.adaptation"
    source = "eq:onn_context_stability, thm:contextual_stability"
    statement = "||C(t+d) x(t+d) - tau(t+d)|| <= ||C(t) x(t) - tau(t)|| + L_context d."
    reading = ("Along the layer's run (as T3.tracking), at each transition k with d = d_k: x(t) is the layer's state at "
               "the end of interval k (on scene k) and x(t+d) the state carried into scene k+1 before the layer "
               "updates, phi_k x(t) + o_k (after the update the residual is 0 and the claim is empty). Checked: "
               "max_k (||C_{k+1} x(t+d) - tau_{k+1}|| - ||C_k x(t) - tau_k|| - L_context d_k) <= 0. L_context: the "
               "user's, else the tightest valid max(L_C, L_tau, L_PH) from the data: max_k of ||C_{k+1} phi_k - "
               "C_k||_F/d_k, ||tau_{k+1} - tau_k||/d_k, d_PH(G_k, G_{k+1})/d_k (INCONCLUSIVE naming L_context "
               "when a transition changes the number of constraints). The triangle inequality only gives "
               "(L_C ||x|| + L_tau) d, so the claim fails for large signals when C moves.")
    units = "1 (constraint-residual norm)"

    def canonical_input(self) -> TrackingInput:
        return TrackingInput(adaptation_sequence())

    assumption_statements = ("L_context valid: at least max(L_C, L_tau, L_PH) of the data", "iterates feasible")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        inp = self._check(input)
        tol = tolerance_value(tolerance)
        seq = inp.sequence
        run = dc.run_onn(seq, steps=inp.steps_per_interval, x0=inp.x0, tolerance=tol)
        durations = np.asarray(seq.durations_s, dtype=float)
        lhs, res, lc_rates, lt_rates, lph_rates = [], [], [], [], []
        undefined = []
        for k in range(len(seq) - 1):
            a, b = seq.scenes[k], seq.scenes[k + 1]
            Ca, Cb = onn.dense(a.C).reshape(-1, a.n_edges), onn.dense(b.C).reshape(-1, b.n_edges)
            res.append(float(np.linalg.norm(Ca @ run.x_minus[k] - a.tau)) if Ca.shape[0] else 0.0)
            lhs.append(float(np.linalg.norm(Cb @ run.carried[k] - b.tau)) if Cb.shape[0] else 0.0)
            dC, dtau = _aligned_constraint_change(seq, k)
            if dC is None:
                undefined.append(k)
            else:
                lc_rates.append(dC / float(durations[k]))
                lt_rates.append(dtau / float(durations[k]))
            lph_rates.append(_d_ph(a, b) / float(durations[k]))
        tight = None if undefined else max([*lc_rates, *lt_rates, *lph_rates])
        L_ctx = inp.L_context if inp.L_context is not None else tight
        lhs_a, res_a = np.array(lhs), np.array(res)
        quantities = [
            Quantity("max_residual_after", float(lhs_a.max()), "1", "max_k ||C_{k+1} x(t+d) - tau_{k+1}||"),
            Quantity("max_residual_before", float(res_a.max()), "1", "max_k ||C_k x(t) - tau_k||"),
            Quantity("L_context", L_ctx, "1/s", "L_context used (user's, else the tightest valid)"),
            Quantity("L_context_tightest", tight, "1/s", "max(L_C, L_tau, L_PH) of the data (None: undefined)"),
            Quantity("L_C", max(lc_rates) if lc_rates else None, "1/s", "max_k ||C_{k+1} phi_k - C_k||_F / d_k"),
            Quantity("L_tau", max(lt_rates) if lt_rates else None, "1/s", "max_k ||tau_{k+1} - tau_k|| / d_k"),
            Quantity("L_PH", max(lph_rates), "1/s", "max_k d_PH(G_k, G_{k+1}) / d_k"),
            Quantity("max_state_norm", float(max(np.linalg.norm(x) for x in run.x_minus)), "1", "max_k ||x(t_k)||"),
        ]
        assumptions: list[Assumption] = []
        if inp.L_context is None:
            assumptions.append(Assumption(
                "L_context_defined", "L_context is supplied or computable (same number of constraints across "
                "each transition)", None if undefined else True,
                f"missing constant L_context: transitions {undefined} change the number of constraints" if undefined
                else f"tightest L_context = {tight:.6g}"))
        elif tight is not None:
            assumptions.append(Assumption(
                "L_context_valid", "L_context >= max(L_C, L_tau, L_PH), the Lipschitz rates the data require",
                bool(inp.L_context >= tight * (1 - 1e-12)),
                f"L_context = {inp.L_context:.6g}, data require {tight:.6g}", float(inp.L_context - tight)))
        if L_ctx is None:
            d = decide(measured=None, bound=0.0, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions,
                       solutions=run.records)
            return Evidence(d, 0.0, None, tuple(quantities), tuple(assumptions), tuple(run.records))
        excess = lhs_a - res_a - L_ctx * durations
        worst = int(np.argmax(excess))
        measured = float(excess[worst])
        quantities += [Quantity("worst_transition", float(worst), "1", "k attaining the max excess"),
                       Quantity("excess", measured, "1", "max_k (lhs_k - rhs_k)")]
        band = band_for(tolerance, float(lhs_a.max()), float(res_a.max()), L_ctx * float(durations.max()))
        artifacts = {"plots": [{
            "type": "series", "title": "T7.adaptation: residual after each transition vs the claimed bound",
            "x": [float(t) for t in seq.times_s[1:]],
            "ys": {"||C(t+d)x(t+d) - tau(t+d)||": lhs_a.tolist(),
                   "||C(t)x(t) - tau(t)|| + L_context d": (res_a + L_ctx * durations).tolist()},
            "xlabel": "t (s)", "ylabel": "residual"}]}

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import compare

            k = worst
            a, b = seq.scenes[k], seq.scenes[k + 1]
            Ca, Cb = onn.dense(a.C).reshape(-1, a.n_edges), onn.dense(b.C).reshape(-1, b.n_edges)
            carried = dc.arb_apply(seq.transitions[k], run.x_minus[k])

            def residual(C: np.ndarray, x: list[Any], tau: np.ndarray) -> Any:
                rows = []
                for i in range(C.shape[0]):
                    acc = -flint.arb(float(tau[i]))
                    for j in range(C.shape[1]):
                        if C[i, j]:
                            acc += flint.arb(float(C[i, j])) * flint.arb(x[j])
                    rows.append(acc)
                return dc.arb_diff_norm(rows, [flint.arb(0)] * len(rows))

            left = residual(Cb, carried, np.asarray(b.tau))
            right = residual(Ca, [flint.arb(float(v)) for v in run.x_minus[k]], np.asarray(a.tau)) + \
                flint.arb(L_ctx) * (flint.arb(float(seq.times_s[k + 1])) - flint.arb(float(seq.times_s[k])))
            holds = compare(left, right, "<=")
            return (None if holds is None else not holds), Rigor.VERIFIED_FLOAT

        decision = decide(measured=measured, bound=0.0, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=run.records, recheck=recheck)
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(run.records), artifacts)


# ---------------------------------------------------------------------------- T7.context


def _sub_gaussian_quantile(eps: float) -> float:
    """P^{-1}(1 - eps) read so that P^{-1}(1 - eps) sqrt(2 L_c^2 sigma^2) = L_c sigma sqrt(2 ln(2/eps)), the
    threshold of thm:probabilistic_ph_stability (P(d_PH > e) <= 2 exp(-e^2/(2 L_c^2 sigma^2)))."""
    return math.sqrt(math.log(2.0 / eps))


@certificates.register
class Context(Claim):
    id = "T7.context"
    source = "thm:contextual_stability, def:contextual_stability, eq:contextual_distance, eq:contextual_stability_bound"
    statement = ("D_context(t, t+delta) <= L_context delta + sqrt(L_total(t)) + P^{-1}(1 - eps_conf) sqrt(2 L_c^2 "
                 "sigma^2), L_context = max(L_C, L_tau, L_PH), D_context = d_PH + ||C(t1) - C(t2)||_F + "
                 "||tau(t1) - tau(t2)||.")
    reading = ("D_context from eq:contextual_distance (onnverify.topology.context_distance) between the two scenes vs "
               "the sum of the three terms. L_context: the user's, else the tightest valid constant the data admit, "
               "max(||dC||_F, ||dtau||, d_PH)/delta (each Lipschitz constant is at least its difference quotient). "
               "P^{-1}(1 - eps) sqrt(2 L_c^2 sigma^2) is read as L_c sigma sqrt(2 ln(2/eps)), the threshold of "
               "thm:probabilistic_ph_stability (PH.confidence_constants). L_total(t) (the composite loss, never "
               "defined), eps_conf, L_c and sigma come from the user: missing ones make the verdict INCONCLUSIVE "
               "naming them, unless D_context <= L_context delta already (every omitted term is >= 0). With the "
               "tightest L_context, D_context = sum of three terms can reach 3 max of them: the max in L_context "
               "should be a sum.")
    input_kind = "scene_pair"
    units = "1 (D_context)"
    assumption_statements = ("same edge set at t and t + delta", "L_context valid (>= the data's difference quotients)",
                             "the user's constants supplied where the bound needs them")

    def canonical_input(self) -> ContextInput:
        a = _square([1.0, 0.5, -0.25, 0.75, 2.0], [0.5, -1.0], name="square at t")
        b = a.replace_tau([0.7, -0.9]).replace_states([[0.0], [0.1], [0.0], [0.2]])
        # The noiseless reading at a loss-free state (L_total = 0, sigma = 0): the bound is L_context delta.
        return ContextInput(a, b, delta_s=0.5, L_total=0.0, sigma=0.0)

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, ContextInput):
            raise TypeError(f"expected a ContextInput, got {type(input).__name__}")
        return {"scene_t": onn.encode_scene(input.scene_t), "scene_t_delta": onn.encode_scene(input.scene_t_delta),
                "delta_s": input.delta_s, "L_context": input.L_context, "L_total": input.L_total,
                "eps_conf": input.eps_conf, "L_c": input.L_c, "sigma": input.sigma}

    def decode(self, data: Mapping[str, Any]) -> ContextInput:
        return ContextInput(onn.decode_scene(data["scene_t"]), onn.decode_scene(data["scene_t_delta"]),
                            delta_s=data["delta_s"], L_context=data.get("L_context"), L_total=data.get("L_total"),
                            eps_conf=data.get("eps_conf"), L_c=data.get("L_c"), sigma=data.get("sigma"))

    def from_user(self, scene: Any = None, design: Any = None) -> ContextInput | None:
        """The user's scene and the same scene with its states moved by 5% of their scale (every
        other node) and tau shifted by the same amount, 1 s later."""
        if scene is None or getattr(scene, "n_edges", 0) == 0:
            return None
        S = np.asarray(scene.states, dtype=float)
        amp = 0.05 * max(1.0, float(np.abs(S).max(initial=0.0)))
        bump = np.where((np.arange(S.shape[0]) % 2 == 0)[:, None], amp, 0.0)
        moved = scene.replace_states(S + bump)
        if scene.n_constraints:
            moved = moved.replace_tau(np.asarray(scene.tau, dtype=float) + amp)
        return ContextInput(scene, moved, delta_s=1.0)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        @st.composite
        def build(draw: Any) -> ContextInput:
            a = draw(ost.scenes(min_nodes=3, max_nodes=6, min_cycles=1))
            shift = draw(st.lists(st.floats(-1, 1), min_size=a.n_constraints, max_size=a.n_constraints))
            S = np.asarray(a.states, dtype=float)
            dS = draw(st.lists(st.floats(-1, 1), min_size=S.size, max_size=S.size))
            b = a.replace_tau(np.asarray(a.tau) + np.asarray(shift)).replace_states(S + np.reshape(dS, S.shape))
            L = draw(st.one_of(st.none(), st.floats(0, 5)))
            return ContextInput(a, b, delta_s=draw(st.floats(0.05, 2.0)), L_context=L,
                                L_total=draw(st.one_of(st.none(), st.floats(0, 2))))

        return build()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.errors import ShapeError
        from onnverify.topology import context_distance

        if not isinstance(input, ContextInput):
            raise ClaimInputError(f"input: expected a ContextInput, got {type(input).__name__}", field="input")
        inp = input
        try:
            cd = context_distance(inp.scene_t, inp.scene_t_delta)
        except ShapeError as err:
            same = Assumption("same_constraint_space", "C(t), C(t+delta) over the same edges, tau of one length "
                              "(the Frobenius term of eq:contextual_distance is defined)", False, str(err))
            d = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=[same])
            return Evidence(d, None, None, (), (same,))
        D = float(cd.total)
        delta = inp.delta_s
        tight = max(cd.d_ph, cd.c_frobenius, cd.tau_norm) / delta
        L_ctx = inp.L_context if inp.L_context is not None else tight
        term_L = L_ctx * delta
        term_loss = None if inp.L_total is None else math.sqrt(inp.L_total)
        prob_missing = [n for n in ("eps_conf", "L_c", "sigma") if getattr(inp, n) is None]
        term_prob = None if prob_missing else inp.L_c * inp.sigma * math.sqrt(2.0) * _sub_gaussian_quantile(inp.eps_conf)
        if inp.sigma == 0 or inp.L_c == 0:
            term_prob, prob_missing = 0.0, []
        missing = (["L_total"] if term_loss is None else []) + prob_missing
        lower = term_L + (term_loss or 0.0) + (term_prob or 0.0)
        band = band_for(tolerance, D, lower)
        quantities = [
            Quantity("D_context", D, "1", "d_PH + ||C(t) - C(t+delta)||_F + ||tau(t) - tau(t+delta)||"),
            Quantity("d_PH", cd.d_ph, "1", "bottleneck distance of the two scenes' diagrams (max over H0, H1)"),
            Quantity("C_frobenius", cd.c_frobenius, "1", "||C(t) - C(t+delta)||_F (edges aligned)"),
            Quantity("tau_norm", cd.tau_norm, "1", "||tau(t) - tau(t+delta)||"),
            Quantity("delta", delta, "s", "time between the scenes"),
            Quantity("L_context", L_ctx, "1/s", "L_context used (user's, else the tightest valid)"),
            Quantity("L_context_tightest", tight, "1/s", "max(d_PH, ||dC||_F, ||dtau||)/delta"),
            Quantity("term_L_context_delta", term_L, "1", "L_context delta"),
            Quantity("term_sqrt_L_total", term_loss, "1", "sqrt(L_total(t)) (user-supplied)"),
            Quantity("term_probabilistic", term_prob, "1", "L_c sigma sqrt(2 ln(2/eps_conf))"),
            Quantity("term_probabilistic_gaussian",
                     None if term_prob is None or inp.eps_conf is None or inp.L_c is None or inp.sigma is None else
                     _gaussian_quantile(inp.eps_conf) * math.sqrt(2.0) * inp.L_c * inp.sigma, "1",
                     "the Gaussian reading Phi^{-1}(1 - eps) sqrt(2 L_c^2 sigma^2)"),
            Quantity("bound_lower", lower, "1", "the sum of the terms that are known"),
            Quantity("sqrt_L_total_needed", max(0.0, D - term_L - (term_prob or 0.0)), "1",
                     "the smallest sqrt(L_total) for which the bound would hold"),
        ]
        assumptions = []
        if inp.L_context is not None:
            assumptions.append(Assumption(
                "L_context_valid", "L_context >= max(L_C, L_tau, L_PH) >= their difference quotients",
                bool(inp.L_context >= tight * (1 - 1e-12)),
                f"L_context = {inp.L_context:.6g}, data require {tight:.6g}", float(inp.L_context - tight)))
        if missing and not D <= lower - band:
            assumptions.append(Assumption(
                f"constants_supplied (missing: {', '.join(missing)})", "the constants the bound needs are supplied", None,
                f"missing constant(s) {', '.join(missing)}: D_context = {D:.6g} > the known terms {lower:.6g}"))
        bound = lower

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import ball, compare
            from onnverify.topology.bottleneck import bottleneck_exact
            from onnverify.topology.filtration import edge_filtration
            from onnverify.topology.persistence import diagrams

            da = diagrams(edge_filtration(inp.scene_t))
            db = diagrams(edge_filtration(inp.scene_t_delta))
            d_ph = ball(0)
            for x, y in zip(da, db):
                d_ph = d_ph.max(ball(bottleneck_exact(x, y)))
            Ca, Cb = onn.dense(inp.scene_t.C), _aligned_c(inp.scene_t, inp.scene_t_delta)  # exact permutation/signs
            lhs = d_ph + dc.arb_diff_norm(Ca.ravel().tolist(), Cb.ravel().tolist()) + \
                dc.arb_diff_norm(np.asarray(inp.scene_t.tau).tolist(), np.asarray(inp.scene_t_delta.tau).tolist())
            rhs = flint.arb(L_ctx) * flint.arb(delta)
            if term_loss is not None:
                rhs += flint.arb(inp.L_total).sqrt()
            if term_prob:
                rhs += flint.arb(inp.L_c) * flint.arb(inp.sigma) * (2 * (2 / flint.arb(inp.eps_conf)).log()).sqrt()
            holds = compare(lhs, rhs, "<=")
            return (None if holds is None else not holds), Rigor.VERIFIED_FLOAT

        decision = decide(measured=D, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck)
        return Evidence(decision, bound, D, tuple(quantities), tuple(assumptions))


def _aligned_c(a: Any, b: Any) -> np.ndarray:
    """C_b with its columns put in a's edge order and negated where an edge is reversed (the
    alignment eq:contextual_distance needs; a permutation and sign flips, both exact)."""
    where = {frozenset(e): (j, int(e[0])) for j, e in enumerate(np.asarray(b.edges).tolist())}
    Cb = onn.dense(b.C).reshape(-1, b.n_edges)
    out = np.empty((Cb.shape[0], a.n_edges))
    for k, (u, v) in enumerate(np.asarray(a.edges).tolist()):
        j, src = where[frozenset((u, v))]
        out[:, k] = Cb[:, j] if src == u else -Cb[:, j]
    return out


def _gaussian_quantile(eps: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(1.0 - eps))


# ---------------------------------------------------------------------------- PH.rate


@certificates.register
class Rate(Claim):
    id = "PH.rate"
    source = "cor:convergence_rate, eq:convergence_rate, eq:theoretical_rate, eq:empirical_fit"
    statement = ("Under the ONN iteration, E[d_PH(G_C(k), G_C*)] = O(k^{-1/2}); empirically d_PH(k) = "
                 "0.127 k^{-0.51} + 0.003 (R^2 = 0.94).")
    reading = ("G_C(k) is the scene's graph filtered by the iterate's edge values x_k (G_C* by x*; vertices enter at the "
               "min of their incident edges); d_PH = max over "
               "H0, H1 of the bottleneck distance; the iteration is deterministic, so E[.] is the value. Read as an "
               "upper bound (eq:convergence_rate): 'there is c with d_PH(k) <= c k^{-1/2} for every k >= 1'. Certified "
               "with c = ||x_1 - x*||_2 max_{k>=1} sqrt(k) rho^{k-1} (bottleneck stability d_PH <= ||x_k - x*||_inf "
               "and the exact contraction rho of T on C): measured = the tightest c on the run, max_k sqrt(k) "
               "d_PH(k), must be <= that c. The iteration converges linearly, so the upper bound holds with room "
               "to spare while the power-law fit of eq:empirical_fit is not what the iteration does: the fitted "
               "exponent and the fitted geometric rate are reported, not judged.")
    input_kind = "consensus_run"
    units = "1 (c in d_PH(k) <= c k^-1/2)"
    _linear = False  # PH.rate.corrected checks the linear rate on the same run
    assumption_statements = ("C not empty, E strongly convex (rho < 1)", "eta in (0, 2/(L + ||L1||))")

    def canonical_input(self) -> RateInput:
        return RateInput(_square([1.0, 0.5, -0.25, 0.75, 2.0], [0.5, -1.0]), iterations=200)

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, RateInput):
            raise TypeError(f"expected a RateInput, got {type(input).__name__}")
        return {"scene": onn.encode_scene(input.scene), "eta": input.eta, "iterations": input.iterations,
                "x0": None if input.x0 is None else [float(v) for v in input.x0]}

    def decode(self, data: Mapping[str, Any]) -> RateInput:
        return RateInput(onn.decode_scene(data["scene"]), eta=data.get("eta"), iterations=int(data["iterations"]),
                         x0=data.get("x0"))

    def from_user(self, scene: Any = None, design: Any = None) -> RateInput | None:
        if scene is None or getattr(scene, "n_edges", 0) == 0 or not scene.is_connected:
            return None
        return RateInput(scene)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from certificates.claims.onn_consensus import consensus_inputs

        return consensus_inputs().map(lambda c: RateInput(c.scene, eta=c.eta, iterations=60))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.programs.consensus import build_consensus, consensus_iteration
        from onnverify.topology.bottleneck import ph_distance
        from onnverify.topology.filtration import from_values
        from onnverify.topology.persistence import diagrams

        if not isinstance(input, RateInput):
            raise ClaimInputError(f"input: expected a RateInput, got {type(input).__name__}", field="input")
        tol = tolerance_value(tolerance)
        scene = input.scene
        onn.check_size(scene.n_edges, "scene.edges")
        program = build_consensus(scene)
        eta = input.eta if input.eta is not None else 1.0 / (program.L + program.norm_L1.value)
        eta_ok = 0 < eta < program.eta_max
        rho = consensus_iteration(program, eta=eta, max_iter=1, tol=0.0, store_iterates=False).exact_rate \
            if eta_ok else None
        assumptions = [
            Assumption("eta_in_range", "eta in (0, 2/(L + ||L1||))", eta_ok,
                       f"eta = {eta:.6g}, 2/(L + ||L1||) = {program.eta_max:.6g}"),
            Assumption("contraction", "T contracts on C (rho < 1: E strongly convex on ker C)",
                       None if rho is None else bool(rho < 1), f"rho = {rho!r}"),
        ]
        if not eta_ok or rho is None or rho >= 1:
            d = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(d, None, None, (), tuple(assumptions))
        x_star, record = dc.fixed_point(program, tolerance=tol)
        trace = consensus_iteration(program, eta=eta, x0=input.x0, max_iter=input.iterations, tol=0.0)
        its = np.asarray(trace.iterates)
        edges, n = scene.edges, scene.n_nodes
        D_star = diagrams(from_values(edges, x_star, n, convention="min_incident"))
        ks = np.arange(1, its.shape[0])
        d = np.array([ph_distance(diagrams(from_values(edges, its[k], n, convention="min_incident")), D_star)
                      for k in ks])
        sup_err = np.array([float(np.abs(its[k] - x_star).max()) for k in ks])
        e1 = float(np.linalg.norm(its[1] - x_star))
        if rho > 0:
            k_peak = 1.0 / (2.0 * math.log(1.0 / rho))
            cands = {1, max(1, math.floor(k_peak)), max(1, math.ceil(k_peak))}
        else:
            cands = {1}
        c_rate = e1 * max(math.sqrt(k) * rho ** (k - 1) for k in cands)
        scaled = np.sqrt(ks) * d
        measured = float(scaled.max())
        scale = max(1.0, float(np.linalg.norm(x_star)))
        fit_mask = d > max(1e-12 * scale, 1e-10 * float(d[0]))
        fit = _fits(ks[fit_mask], d[fit_mask])
        quantities = [
            Quantity("c_tightest_on_run", measured, "1", "max_k sqrt(k) d_PH(k): the tightest c on the run"),
            Quantity("c_certified", c_rate, "1", "||x_1 - x*|| max_k sqrt(k) rho^{k-1} (valid for every k)"),
            Quantity("rho", rho, "1", "exact contraction factor of T on C"),
            Quantity("eta", eta, "1", "step"),
            Quantity("d_PH_first", float(d[0]), "1", "d_PH(G(1), G*)"),
            Quantity("d_PH_last", float(d[-1]), "1", f"d_PH(G({int(ks[-1])}), G*)"),
            Quantity("stability_violation", float(np.max(d - sup_err)), "1",
                     "max_k (d_PH(k) - ||x_k - x*||_inf): <= 0 by bottleneck stability"),
            Quantity("fitted_power_exponent", fit["power_exponent"], "1",
                     "least-squares slope of log d_PH vs log k (claimed -1/2; paper's fit -0.51)"),
            Quantity("fitted_power_r2", fit["power_r2"], "1", "R^2 of the power-law fit"),
            Quantity("fitted_geometric_rate", fit["geometric_rate"], "1", "exp(slope of log d_PH vs k)"),
            Quantity("fitted_geometric_r2", fit["geometric_r2"], "1", "R^2 of the geometric fit"),
            Quantity("fit_points", float(fit_mask.sum()), "1", "iterates above rounding used in the fits"),
        ]
        artifacts = {"plots": [{
            "type": "convergence", "title": "PH.rate: d_PH(G(k), G*) along the iteration",
            "errors": [float(v) for v in d[:2000]], "claimed_rate": None, "measured_rate": float(rho)},
            {"type": "series", "title": "PH.rate: d_PH(k) vs c k^-1/2", "x": [float(k) for k in ks[:1000]],
             "ys": {"d_PH(k)": [max(float(v), 1e-300) for v in d[:1000]],
                    "c_certified k^-1/2": [float(c_rate / math.sqrt(k)) for k in ks[:1000]]},
             "xlabel": "k", "ylabel": "d_PH", "logy": True, "logx": True}]}
        band = band_for(tolerance, measured, c_rate)

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import ball, compare
            from onnverify.topology.bottleneck import bottleneck_exact

            k = int(ks[int(np.argmax(scaled))])
            Dk = diagrams(from_values(edges, its[k], n, convention="min_incident"))
            dk = ball(0)
            for a, b in zip(Dk, D_star):
                dk = dk.max(ball(bottleneck_exact(a, b)))
            lhs = flint.arb(k).sqrt() * dk
            rho_b = flint.arb(rho)
            peak = ball(0)
            for j in sorted(cands):
                peak = peak.max(flint.arb(j).sqrt() * rho_b ** (j - 1))
            rhs = dc.arb_diff_norm(its[1].tolist(), x_star.tolist()) * peak
            holds = compare(lhs, rhs, "<=")
            return (None if holds is None else not holds), Rigor.VERIFIED_FLOAT

        if self._linear:
            # the corrected (linear) rate: d_PH(k) <= ||x_1 - x*|| rho^{k-1}, on the iterates above rounding
            use = np.flatnonzero(fit_mask) if rho > 0 else np.flatnonzero(ks == 1)
            use = use if use.size else np.array([0])
            ratios = d[use] / rho ** (ks[use] - 1.0) if rho > 0 else d[use]
            worst = int(use[int(np.argmax(ratios))])
            measured, bound = float(ratios.max()), e1
            quantities.append(Quantity("x1_error", e1, "1", "||x_1 - x*||_2"))
            band = band_for(tolerance, e1)

            def recheck() -> tuple[bool | None, Rigor]:
                import flint

                from certificates.exact import ball, compare
                from onnverify.topology.bottleneck import bottleneck_exact

                k = int(ks[worst])
                Dk = diagrams(from_values(edges, its[k], n, convention="min_incident"))
                dk = ball(0)
                for a, b in zip(Dk, D_star):
                    dk = dk.max(ball(bottleneck_exact(a, b)))
                rhs = dc.arb_diff_norm(its[1].tolist(), x_star.tolist()) * flint.arb(rho) ** (k - 1)
                holds = compare(dk, rhs, "<=")
                return (None if holds is None else not holds), Rigor.VERIFIED_FLOAT

            decision = decide(measured=measured, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                              assumptions=assumptions, solutions=[record], recheck=recheck)
            return Evidence(decision, bound, measured, tuple(quantities), tuple(assumptions), (record,), artifacts)
        decision = decide(measured=measured, bound=c_rate, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=[record], recheck=recheck)
        return Evidence(decision, c_rate, measured, tuple(quantities), tuple(assumptions), (record,), artifacts)


@certificates.register
class RateCorrected(Rate):
    id = "PH.rate.corrected"
    source = "cor:convergence_rate (corrected: linear), thm:fejer_monotonicity"
    statement = ("Corrected PH.rate: under the projection-consensus iteration d_PH(G_C(k), G_C*) <= ||x_1 - x*|| "
                 "rho^{k-1} for k >= 1, rho the exact contraction factor of T on C: linear, not O(k^{-1/2}).")
    reading = ("measured = max over the iterates above rounding of d_PH(k) / rho^{k-1} (G_C(k) as in PH.rate), "
               "bound = ||x_1 - x*||_2 (x_1 is feasible, so x_k - x* stays in ker C where T contracts by rho, and "
               "bottleneck stability gives d_PH <= ||.||_inf <= ||.||_2). Equality when one edge carries the "
               "whole error (INCONCLUSIVE there).")


def _fits(k: np.ndarray, d: np.ndarray) -> dict[str, float | None]:
    """Least-squares fits of log d against log k (power law) and against k (geometric)."""
    out: dict[str, float | None] = {"power_exponent": None, "power_r2": None, "geometric_rate": None,
                                    "geometric_r2": None}
    if k.size < 3:
        return out
    y = np.log(d)

    def fit(x: np.ndarray) -> tuple[float, float]:
        A = np.vstack([x, np.ones_like(x)]).T
        coef, *_ = np.linalg.lstsq(A, y, rcond=None)
        resid = y - A @ coef
        ss = float(((y - y.mean()) ** 2).sum())
        return float(coef[0]), (1.0 - float(resid @ resid) / ss) if ss > 0 else 1.0

    out["power_exponent"], out["power_r2"] = fit(np.log(k.astype(float)))
    slope, out["geometric_r2"] = fit(k.astype(float))
    out["geometric_rate"] = math.exp(slope)
    return out
