"""The claims about contextual stability: ``T7.adaptation``, ``T7.context`` (claim ids of the paper).

T7.adaptation is computed from one run of the ONN layer along a :class:`onnverify.SceneSequence`
(as T3.tracking, :mod:`certificates.claims.tracking`); T7.context compares two scenes through
:func:`onnverify.topology.context_distance`. A REFUTED verdict is re-checked in ball arithmetic
(python-flint) on the run's binary64 states, so it is exact for that run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

import certificates
from certificates.claim import Claim, Evidence, band_for, tolerance_value
from certificates.claims import _dynamics_common as dc
from certificates.claims import _onn_common as onn
from certificates.claims._dynamics_inputs import (
    ContextInput,
    TrackingInput,
    _square,
    _TrackingBase,
    adaptation_sequence,
)
from certificates.core import Assumption, Quantity, Rigor, decide
from certificates.errors import ClaimInputError

__all__ = ["ContextInput", "TrackingInput", "adaptation_sequence"]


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
