"""The claims about contextual stability: ``T7.adaptation``, ``T7.context`` (claim ids of the paper).

T7.adaptation is computed from one run of the ONN layer along a :class:`onnverify.SceneSequence`
(as T3.tracking, :mod:`certificates.catalog.tracking`); T7.context compares two scenes through
:func:`onnverify.topology.context_distance`. A REFUTED verdict is re-checked in ball arithmetic
(python-flint) on the run's binary64 states, so it is exact for that run.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

import certificates
from certificates.registry import Claim, Evidence, band_for, tolerance_value
from certificates.catalog import _dynamics_common as dc
from certificates.catalog import _onn_common as onn
from certificates.catalog._dynamics_inputs import (
    ContextInput,
    TrackingInput,
    _square,
    _TrackingBase,
    adaptation_sequence,
    envelope_assumption,
)
from certificates.core import Assumption, Decision, FreeConstant, LiteralAssumption, Quantity, Rigor, Verdict, decide
from certificates.errors import ClaimInputError

__all__ = ["ContextInput", "TrackingInput", "adaptation_sequence", "canonical_context_input", "composite_loss"]

LIPSCHITZ_STATEMENT = ("the constraint evolution satisfies ||C_dot(t)||_F <= L_C and ||tau_dot(t)|| <= L_tau for "
                       "Lipschitz constants L_C, L_tau > 0")
ENVELOPE_STATEMENT = ("the system operates within the robustness envelope ||Delta G||_inf < r_robust and "
                      "sigma_max < sigma*")
LIT_CTX_LIPSCHITZ = LiteralAssumption("constraint_evolution_lipschitz", LIPSCHITZ_STATEMENT, "thm:contextual_stability")
LIT_CTX_ENVELOPE = LiteralAssumption("robustness_envelope", ENVELOPE_STATEMENT, "thm:contextual_stability")
_VIA = "thm:contextual_stability (via thm:onn_guarantees, 'under the seven-theorem framework')"
LIT_ADAPT_LIPSCHITZ = LiteralAssumption("constraint_evolution_lipschitz", LIPSCHITZ_STATEMENT, _VIA)
LIT_ADAPT_ENVELOPE = LiteralAssumption("robustness_envelope", ENVELOPE_STATEMENT, _VIA)


#: Above this many edges the composite loss and its minimum (T7.context) use the scene's sparse
#: ``L1`` and ``C`` (one sparse solve) instead of dense ``m x m`` matrices.
COMPOSITE_DENSE_MAX = 1500


def _with_undecided(numeric: Decision, assumptions: list[Assumption]) -> Decision:
    """The verdict once the assumptions are applied: an unmet one wins (decide's rule 1), an
    undecidable one makes it INCONCLUSIVE but the reason keeps what the numbers alone say."""
    failed = [a for a in assumptions if a.holds is False]
    if failed:
        return decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
    undecided = [a for a in assumptions if a.holds is None]
    if undecided:
        names = "; ".join(f"{a.name} ({a.witness})" for a in undecided)
        return Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, numeric.slack,
                        f"assumption undecided: {names}. On the numbers alone: {numeric.verdict.value} "
                        f"({numeric.reason})")
    return numeric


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
    from onnverify.topology.diagram_distance import ph_distance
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
               "user's, else quantified: L_context = max(L_C, L_tau, L_PH) is at least max(L_C, L_tau) at their "
               "tightest (max_k ||C_{k+1} phi_k - C_k||_F/d_k, ||tau_{k+1} - tau_k||/d_k) and unbounded above "
               "(L_PH is never defined), so the verdict is HOLDS for L_context >= L_needed, REFUTED below: HOLDS "
               "when even max(L_C, L_tau) suffices, else INCONCLUSIVE naming L_needed. thm:contextual_stability's "
               "robustness envelope (||Delta G|| < r_robust, sigma_max < sigma*) is undecidable unless the user "
               "gives its numbers (then INCONCLUSIVE, the numbers' verdict in the reason). The triangle inequality "
               "only gives (L_C ||x|| + L_tau) d, so the claim fails for large signals when C moves: L_C d has C's "
               "unit while the residual has that of C x, so the statement is dimensionally consistent only for a "
               "unitless signal.")
    units = "1 (constraint-residual norm)"

    def canonical_input(self) -> TrackingInput:
        return TrackingInput(adaptation_sequence())

    def from_user(self, scene: Any = None, design: Any = None) -> TrackingInput | None:
        from certificates.catalog.tracking import sequence_input_from_user

        return sequence_input_from_user(scene)

    assumption_statements = ("||C_dot||_F <= L_C, ||tau_dot|| <= L_tau (L_context >= max(L_C, L_tau))",
                             "the robustness envelope (undecidable unless its numbers are given)", "iterates feasible")
    literal_assumptions = (LIT_ADAPT_LIPSCHITZ, LIT_ADAPT_ENVELOPE)
    for_all = True
    search_space = ("onnverify.strategies.scene_sequences (up to 4 scenes of up to 6 nodes), 1-8 layer steps per "
                    "interval, the run started at x_hat or at scene 0's fixed point, L_context unspecified "
                    "(quantified) or a user value in [0, 10]; no envelope numbers (so never REFUTED for the paper)")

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
        # L_context = max(L_C, L_tau, L_PH): L_C, L_tau at their tightest (the claim must hold for every valid
        # constant, the smallest included); L_PH is never defined by the paper, so it ranges over [0, inf) and
        # without the user's L_context the verdict is a function of it.
        tight = None if undefined else max([*lc_rates, *lt_rates])
        L_ctx = inp.L_context if inp.L_context is not None else tight
        lhs_a, res_a = np.array(lhs), np.array(res)
        needed = float(np.max((lhs_a - res_a) / durations))
        quantities = [
            Quantity("max_residual_after", float(lhs_a.max()), "1", "max_k ||C_{k+1} x(t+d) - tau_{k+1}||"),
            Quantity("max_residual_before", float(res_a.max()), "1", "max_k ||C_k x(t) - tau_k||"),
            Quantity("L_context", L_ctx, "1/s", "L_context used (user's, else max(L_C, L_tau) at L_PH = 0)"),
            Quantity("L_context_tightest", tight, "1/s", "max(L_C, L_tau) of the data (None: undefined)"),
            Quantity("L_context_needed", needed, "1/s", "max_k (lhs_k - ||C_k x(t) - tau_k||)/d_k: the claim holds "
                     "iff L_context >= this"),
            Quantity("L_C", max(lc_rates) if lc_rates else None, "1/s", "max_k ||C_{k+1} phi_k - C_k||_F / d_k"),
            Quantity("L_tau", max(lt_rates) if lt_rates else None, "1/s", "max_k ||tau_{k+1} - tau_k|| / d_k"),
            Quantity("L_PH_difference_quotient", max(lph_rates), "1/s",
                     "max_k d_PH(G_k, G_{k+1}) / d_k (L_PH is not defined by the paper; reported only)"),
            Quantity("max_state_norm", float(max(np.linalg.norm(x) for x in run.x_minus)), "1", "max_k ||x(t_k)||"),
        ]
        lipschitz = Assumption(
            LIT_ADAPT_LIPSCHITZ.name, LIT_ADAPT_LIPSCHITZ.statement,
            None if undefined and inp.L_context is None else (
                True if inp.L_context is None or tight is None else bool(inp.L_context >= tight * (1 - 1e-12))),
            (f"C changes size at transitions {undefined}: L_C undefined, L_context must come from the user"
             if undefined and inp.L_context is None else
             f"tightest L_C = {max(lc_rates) if lc_rates else float('nan'):.6g}, L_tau = "
             f"{max(lt_rates) if lt_rates else float('nan'):.6g}" +
             ("" if inp.L_context is None else f"; the user's L_context = {inp.L_context:.6g}")),
            None if inp.L_context is None or tight is None else float(inp.L_context - tight),
            source=LIT_ADAPT_LIPSCHITZ.source)
        assumptions: list[Assumption] = [lipschitz, envelope_assumption(inp.envelope, LIT_ADAPT_ENVELOPE.source)]
        function = ("" if L_ctx is None else
                    f"HOLDS for L_context >= {needed:.6g}, REFUTED for L_context < {needed:.6g}")
        constants = (FreeConstant(
            "L_context", "user" if inp.L_context is not None else "quantified", L_ctx, "1/s",
            "L_context = max(L_C, L_tau, L_PH) >= max(L_C, L_tau) of the data; L_PH is never defined, so it is "
            "unbounded above", function, needed),)
        if L_ctx is None:
            d = decide(measured=None, bound=0.0, band=0.0, rigor=Rigor.NUMERICAL,
                       assumptions=[a for a in assumptions if a.holds is not None], solutions=run.records)
            return Evidence(_with_undecided(d, assumptions), 0.0, None, tuple(quantities), tuple(assumptions),
                            tuple(run.records), constants=constants)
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
            # a straddling enclosure ran and decided nothing: not confirmed (False, INCONCLUSIVE), never
            # "no recheck exists" (None, REFUTED at the float rigor in core.decide)
            return holds is False, Rigor.VERIFIED_FLOAT

        decided = [a for a in assumptions if a.holds is not None]
        numeric = decide(measured=measured, bound=0.0, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                         assumptions=decided, solutions=run.records, recheck=recheck)
        if inp.L_context is None and numeric.verdict is not Verdict.HOLDS and numeric.verdict is not \
                Verdict.ASSUMPTIONS_UNMET and all(r.accurate for r in run.records):
            # below the needed constant for the tightest admissible L_context, above it for a large L_PH
            numeric = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, numeric.slack,
                               f"L_PH is free (never defined): {function}; max(L_C, L_tau) = {L_ctx:.6g}")
        decision = _with_undecided(numeric, assumptions)
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(run.records), artifacts,
                        constants=constants)


# ---------------------------------------------------------------------------- T7.context


def _sub_gaussian_quantile(eps: float) -> float:
    """P^{-1}(1 - eps) read so that P^{-1}(1 - eps) sqrt(2 L_c^2 sigma^2) = L_c sigma sqrt(2 ln(2/eps)), the
    threshold of thm:probabilistic_ph_stability (P(d_PH > e) <= 2 exp(-e^2/(2 L_c^2 sigma^2)))."""
    return math.sqrt(math.log(2.0 / eps))


def composite_loss(scene: Any, x: Any) -> float:
    """L_total(x) = L_consensus + L_connection + L_context (eq:onn_unified_loss): L_consensus = L(x) + 1/2 <x,
    L1 x> with the layer's task energy L(x) = 1/2 ||x - x_hat||_W^2 (eq:onn_consensus_loss), L_connection =
    1/2 sum w_ij ||T_ij S_j - S_i||^2 on the semantic states (eq:onn_connection_loss), L_context = ||C x -
    tau||^2 (line 862)."""
    x = np.asarray(x, dtype=float)
    w = np.asarray(scene.edge_weights, dtype=float)
    r = x - np.asarray(scene.x_hat, dtype=float)
    if scene.n_edges > COMPOSITE_DENSE_MAX:  # the sparse L1 and C themselves: O(nnz), no m x m copy
        import scipy.sparse as sp

        L1, C = sp.csr_array(scene.L1), sp.csr_array(scene.C, shape=(scene.n_constraints, scene.n_edges))
    else:
        L1 = onn.dense(scene.L1)
        C = onn.dense(scene.C).reshape(-1, scene.n_edges)
    res = C @ x - np.asarray(scene.tau, dtype=float)
    return 0.5 * float(r @ (w * r)) + 0.5 * float(x @ (L1 @ x)) + _connection_loss(scene) + float(res @ res)


def _connection_loss(scene: Any) -> float:
    S = np.asarray(scene.states, dtype=float)
    T = np.asarray(scene.transforms_or_identity, dtype=float)
    edges = np.asarray(scene.edges, dtype=int).reshape(-1, 2)
    if T.shape[1:] != (S.shape[1], S.shape[1]):
        raise ClaimInputError(f"scene_t.transforms: expected {S.shape[1]}x{S.shape[1]} blocks for the states, got "
                              f"{T.shape[1:]}", field="scene_t.transforms")
    res = np.einsum("eab,eb->ea", T, S[edges[:, 1]]) - S[edges[:, 0]]
    return 0.5 * float(np.sum(np.asarray(scene.edge_weights, dtype=float) * np.sum(res * res, axis=1)))


def _composite_minimum(scene: Any) -> tuple[float, np.ndarray]:
    """min_x L_total(x): the quadratic's stationary point, (W + L1 + 2 C'C) x = W x_hat + 2 C' tau."""
    w = np.asarray(scene.edge_weights, dtype=float)
    if scene.n_edges > COMPOSITE_DENSE_MAX:
        # H is sparse (nnz(L1) + nnz(C'C) + m) and positive definite (W > 0): one sparse LU solve, judged by
        # its residual (a solve that does not reach it raises, and the claim is INCONCLUSIVE)
        import scipy.sparse as sp
        import scipy.sparse.linalg as spla

        from onnverify.errors import SingularSystemError

        Cs = sp.csc_array(scene.C, shape=(scene.n_constraints, scene.n_edges))
        H = sp.csc_array(sp.diags_array(w) + sp.csr_array(scene.L1) + 2.0 * (Cs.T @ Cs))
        g = w * np.asarray(scene.x_hat, dtype=float) + 2.0 * (Cs.T @ np.asarray(scene.tau, dtype=float))
        x = spla.spsolve(H, g)
        res = float(np.linalg.norm(H @ x - g))
        if not np.all(np.isfinite(x)) or res > 1e-8 * max(1.0, float(np.linalg.norm(g))):
            raise SingularSystemError(f"scene_t: min_x L_total: the sparse solve of (W + L1 + 2 C'C) x = g left a "
                                      f"residual {res:.3g}", field="scene_t", residual=res)
        return composite_loss(scene, x), x
    C = onn.dense(scene.C).reshape(-1, scene.n_edges)
    H = np.diag(w) + onn.dense(scene.L1) + 2 * C.T @ C
    g = w * np.asarray(scene.x_hat, dtype=float) + 2 * C.T @ np.asarray(scene.tau, dtype=float)
    x = np.linalg.solve(H, g)
    return composite_loss(scene, x), x


def _exact_composite_loss(scene: Any, x: Any) -> Any:
    """:func:`composite_loss` in rationals (every input entry is an exact binary64 number)."""
    from fractions import Fraction

    from certificates.exact import to_fractions

    xf = to_fractions(np.asarray(x, dtype=float))
    w = to_fractions(scene.edge_weights)
    r = xf - to_fractions(scene.x_hat)
    L1 = to_fractions(onn.dense(scene.L1))
    C = to_fractions(onn.dense(scene.C).reshape(-1, scene.n_edges))
    res = C @ xf - to_fractions(scene.tau) if C.shape[0] else np.array([], dtype=object)
    S = to_fractions(scene.states)
    T = to_fractions(scene.transforms_or_identity)
    conn = Fraction(0)
    for e, (i, j) in enumerate(np.asarray(scene.edges, dtype=int).reshape(-1, 2)):
        v = T[e] @ S[j] - S[i]
        conn += w[e] * onn.frac_dot(v, v)
    return (onn.frac_dot(r, w * r) + onn.frac_dot(xf, L1 @ xf) + conn) / 2 + (
        onn.frac_dot(res, res) if res.size else Fraction(0))


def canonical_context_input() -> ContextInput:
    """The T1 square with its diagonal at t carrying a cycle flow x_hat = (1, 1, 0, 0, -1) (L1 x_hat = 0),
    tau = C x_hat and equal semantic states, so the state x_t = x_hat has L_total(t) = 0 by eq:onn_unified_loss
    (every term vanishes, computed, not assumed); at t + delta the constraints' tau and two states move. No
    noise model is given (eps_conf, L_c, sigma), so the probabilistic term is quantified over [0, inf); the
    robustness envelope's numbers are not given either: the paper never gives them."""
    flow = [1.0, 1.0, 0.0, 0.0, -1.0]
    base = _square(flow, [0.0, 0.0], name="square at t")
    a = base.replace_tau(onn.dense(base.C).reshape(-1, base.n_edges) @ np.asarray(flow))
    b = a.replace_tau(np.asarray(a.tau) + np.array([0.2, 0.1])).replace_states([[0.0], [0.1], [0.0], [0.2]])
    return ContextInput(a, b, delta_s=0.5, x_t=np.asarray(flow))


@certificates.register
class Context(Claim):
    id = "T7.context"
    source = "thm:contextual_stability, def:contextual_stability, eq:contextual_distance, eq:contextual_stability_bound"
    statement = ("D_context(t, t+delta) <= L_context delta + sqrt(L_total(t)) + P^{-1}(1 - eps_conf) sqrt(2 L_c^2 "
                 "sigma^2), L_context = max(L_C, L_tau, L_PH), D_context = d_PH + ||C(t1) - C(t2)||_F + "
                 "||tau(t1) - tau(t2)||.")
    reading = ("D_context from eq:contextual_distance (onnverify.topology.context_distance) between the two scenes vs "
               "the bound, every free constant quantified over its admissible range: L_context = max(L_C, L_tau, "
               "L_PH) with L_C, L_tau at their tightest (||dC||_F/delta, ||dtau||/delta: the claim must hold for "
               "every valid Lipschitz constant) and L_PH never defined (so unbounded above) unless the user gives "
               "L_context; L_total(t) from eq:onn_unified_loss at the input's state x_t, else the user's (checked "
               "attainable: >= min_x L_total), else any value in [min_x L_total, inf); the probabilistic term 0 "
               "when sigma or L_c is 0, else P^{-1} read both as the sub-Gaussian threshold sqrt(ln(2/eps)) "
               "(thm:probabilistic_ph_stability) and as the Gaussian quantile, and [0, inf) when a constant is "
               "missing. HOLDS when the bound holds at the strongest admissible values, REFUTED only when it fails "
               "at the weakest (all constants given), else INCONCLUSIVE naming the thresholds. The robustness "
               "envelope ||Delta G||_inf < r_robust, sigma_max < sigma* is undecidable unless the user gives its "
               "numbers: then the verdict is INCONCLUSIVE naming it, the numbers' verdict in the reason. With the "
               "tightest L_context, D_context = sum of three terms can reach 3 max of them: the max in L_context "
               "should be a sum. Dimensions, reported and not decided: D_context adds a bottleneck distance (the "
               "unit of the filtration f_t), ||dC||_F (C's unit) and ||dtau|| (tau's unit, that of C x), and the "
               "bound adds sqrt(L_total) (a loss mixing squared signal and squared state units); the statement is "
               "consistent only when every one of them is unitless.")
    input_kind = "scene_pair"
    units = "1 (D_context)"
    for_all = True
    assumption_statements = ("same edge set at t and t + delta", "||C_dot||_F <= L_C, ||tau_dot|| <= L_tau",
                             "the robustness envelope (undecidable unless its numbers are given)",
                             "L_total attainable (>= min_x L_total) when the user gives it")
    literal_assumptions = (LIT_CTX_LIPSCHITZ, LIT_CTX_ENVELOPE)
    search_space = ("onnverify.strategies.scenes (3-6 nodes, at least one cycle) and the same scene with tau and the "
                    "states moved by up to 1, delta in [0.05, 2], L_context unspecified or in [0, 5], the state x_t "
                    "= x_hat or unspecified, sigma = 0 or unspecified; no envelope numbers (so never REFUTED for "
                    "the paper)")

    def canonical_input(self) -> ContextInput:
        return canonical_context_input()

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, ContextInput):
            raise TypeError(f"expected a ContextInput, got {type(input).__name__}")
        return {"scene_t": onn.encode_scene(input.scene_t), "scene_t_delta": onn.encode_scene(input.scene_t_delta),
                "delta_s": input.delta_s, "L_context": input.L_context, "L_total": input.L_total,
                "eps_conf": input.eps_conf, "L_c": input.L_c, "sigma": input.sigma,
                "x_t": None if input.x_t is None else [float(v) for v in input.x_t],
                "envelope": None if input.envelope is None else dict(input.envelope)}

    def decode(self, data: Mapping[str, Any]) -> ContextInput:
        return ContextInput(onn.decode_scene(data["scene_t"]), onn.decode_scene(data["scene_t_delta"]),
                            delta_s=data["delta_s"], L_context=data.get("L_context"), L_total=data.get("L_total"),
                            eps_conf=data.get("eps_conf"), L_c=data.get("L_c"), sigma=data.get("sigma"),
                            x_t=data.get("x_t"), envelope=data.get("envelope"))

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
            x_t = np.asarray(a.x_hat, dtype=float) if draw(st.booleans()) else None
            return ContextInput(a, b, delta_s=draw(st.floats(0.05, 2.0)), L_context=L, x_t=x_t,
                                sigma=draw(st.sampled_from([None, 0.0])))

        return build()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.errors import ShapeError
        from onnverify.topology import context_distance

        if not isinstance(input, ContextInput):
            raise ClaimInputError(f"input: expected a ContextInput, got {type(input).__name__}", field="input")
        inp = input
        envelope = envelope_assumption(inp.envelope, LIT_CTX_ENVELOPE.source)
        try:
            cd = (_context_distance_sparse(inp.scene_t, inp.scene_t_delta) if inp.scene_t.n_edges > COMPOSITE_DENSE_MAX
                  else context_distance(inp.scene_t, inp.scene_t_delta))
        except ShapeError as err:
            same = Assumption("same_constraint_space", "C(t), C(t+delta) over the same edges, tau of one length "
                              "(the Frobenius term of eq:contextual_distance is defined)", False, str(err))
            lip = Assumption(LIT_CTX_LIPSCHITZ.name, LIT_CTX_LIPSCHITZ.statement, None,
                             "||dC||_F undefined across different edge sets", source=LIT_CTX_LIPSCHITZ.source)
            assumptions = [same, lip, envelope]
            d = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(d, None, None, (), tuple(assumptions))
        D = float(cd.total)
        delta = inp.delta_s
        L_C, L_tau, L_PH_quot = cd.c_frobenius / delta, cd.tau_norm / delta, cd.d_ph / delta
        L_low = max(L_C, L_tau)
        lipschitz = Assumption(
            LIT_CTX_LIPSCHITZ.name, LIT_CTX_LIPSCHITZ.statement,
            True if inp.L_context is None else bool(inp.L_context >= L_low * (1 - 1e-12)),
            f"tightest L_C = {L_C:.6g}, L_tau = {L_tau:.6g} (difference quotients over delta)" +
            ("" if inp.L_context is None else f"; the user's L_context = {inp.L_context:.6g}"),
            None if inp.L_context is None else float(inp.L_context - L_low), source=LIT_CTX_LIPSCHITZ.source)
        assumptions = [lipschitz, envelope]
        # L_context: fixed by the user, else in [max(L_C, L_tau), inf) (L_PH never defined)
        Lc_lo, Lc_hi = (inp.L_context, inp.L_context) if inp.L_context is not None else (L_low, math.inf)
        # L_total(t): from the state x_t, else the user's (attainable), else anywhere in [min, inf)
        L_min, _ = _composite_minimum(inp.scene_t)
        if inp.x_t is not None:
            L_tot = composite_loss(inp.scene_t, inp.x_t)
            Lt_lo = Lt_hi = L_tot
            lt_source = "paper"
        elif inp.L_total is not None:
            Lt_lo = Lt_hi = inp.L_total
            lt_source = "user"
            attainable = bool(inp.L_total >= L_min - band_for(tolerance, L_min))
            assumptions.append(Assumption("L_total_attainable", "the given L_total(t) is a value of the composite "
                                          "loss: L_total >= min_x L_total(x) (eq:onn_unified_loss)", attainable,
                                          f"L_total = {inp.L_total:.6g}, min_x L_total = {L_min:.6g}",
                                          float(inp.L_total - L_min)))
        else:
            Lt_lo, Lt_hi, lt_source = L_min, math.inf, "quantified"
        # the probabilistic term under both readings of P^{-1}
        prob_missing = [n for n in ("eps_conf", "L_c", "sigma") if getattr(inp, n) is None]
        if inp.sigma == 0 or inp.L_c == 0:
            p_lo = p_hi = 0.0
            prob_missing = []
        elif prob_missing:
            p_lo, p_hi = 0.0, math.inf
        else:
            sub = inp.L_c * inp.sigma * math.sqrt(2.0) * _sub_gaussian_quantile(inp.eps_conf)
            gau = _gaussian_quantile(inp.eps_conf) * math.sqrt(2.0) * inp.L_c * inp.sigma
            p_lo, p_hi = min(sub, gau), max(sub, gau)
        bound_lo = Lc_lo * delta + math.sqrt(max(Lt_lo, 0.0)) + p_lo
        bound_hi = Lc_hi * delta + math.sqrt(max(Lt_hi, 0.0)) + p_hi
        band = band_for(tolerance, D, bound_lo)
        quantities = [
            Quantity("D_context", D, "1", "d_PH + ||C(t) - C(t+delta)||_F + ||tau(t) - tau(t+delta)||"),
            Quantity("d_PH", cd.d_ph, "1", "bottleneck distance of the two scenes' diagrams (max over H0, H1)"),
            Quantity("C_frobenius", cd.c_frobenius, "1", "||C(t) - C(t+delta)||_F (edges aligned)"),
            Quantity("tau_norm", cd.tau_norm, "1", "||tau(t) - tau(t+delta)||"),
            Quantity("delta", delta, "s", "time between the scenes"),
            Quantity("L_C_tightest", L_C, "1/s", "||dC||_F / delta"),
            Quantity("L_tau_tightest", L_tau, "1/s", "||dtau|| / delta"),
            Quantity("L_PH_difference_quotient", L_PH_quot, "1/s", "d_PH / delta (L_PH is never defined; reported)"),
            Quantity("L_total_t", None if lt_source == "quantified" else Lt_lo, "1",
                     "L_total(t) (eq:onn_unified_loss at x_t, or the user's)"),
            Quantity("L_total_min", L_min, "1", "min_x L_total(x) of scene t (composite loss, eq:onn_unified_loss)"),
            Quantity("term_probabilistic_low", p_lo, "1", "smallest admissible P^{-1}(1 - eps) sqrt(2 L_c^2 sigma^2)"),
            Quantity("term_probabilistic_high", p_hi, "1", "largest admissible probabilistic term"),
            Quantity("bound_strongest", bound_lo, "1", "the bound at the strongest admissible constants"),
            Quantity("bound_weakest", bound_hi, "1", "the bound at the weakest admissible constants (inf if free)"),
        ]

        def recheck() -> tuple[bool | None, Rigor]:
            import flint

            from certificates.exact import ball, compare
            from onnverify.topology.diagram_distance import bottleneck_exact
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
            rhs = flint.arb(inp.L_context) * flint.arb(delta)
            if inp.x_t is not None:
                loss = _exact_composite_loss(inp.scene_t, inp.x_t)
                rhs += flint.arb(flint.fmpq(loss.numerator, loss.denominator)).sqrt()
            else:
                rhs += flint.arb(inp.L_total).sqrt()
            if p_hi:
                eps = flint.arb(inp.eps_conf)
                scale = flint.arb(inp.L_c) * flint.arb(inp.sigma)
                sub_b = scale * (2 * (2 / eps).log()).sqrt()
                gau_b = 2 * (1 - 2 * eps).erfinv() * scale
                rhs += sub_b.max(gau_b)
            holds = compare(lhs, rhs, "<=")
            return holds is False, Rigor.VERIFIED_FLOAT  # straddling: ran, not confirmed (see T7.adaptation)

        decided = [a for a in assumptions if a.holds is not None]
        numeric = None
        if math.isfinite(bound_hi):
            weakest = decide(measured=D, bound=bound_hi, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                             assumptions=decided, recheck=recheck)
            if weakest.verdict is Verdict.REFUTED or weakest.verdict is Verdict.ASSUMPTIONS_UNMET:
                numeric = weakest if weakest.verdict is not Verdict.REFUTED else dataclasses.replace(
                    weakest, reason=f"fails for every admissible value of the constants: {weakest.reason}")
            elif weakest.verdict is Verdict.INCONCLUSIVE and weakest.slack is not None and weakest.slack < -band:
                numeric = weakest  # the float fails even the weakest bound, the ball recheck does not confirm it
        if numeric is None:
            strongest = decide(measured=D, bound=bound_lo, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                               assumptions=decided)
            if strongest.verdict is Verdict.HOLDS:
                numeric = dataclasses.replace(strongest, reason="holds for every admissible value of the constants: "
                                                                f"{strongest.reason}")
            elif strongest.verdict is Verdict.ASSUMPTIONS_UNMET:
                numeric = strongest
            else:
                numeric = Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL, strongest.slack,
                                   f"D_context = {D:.6g} exceeds the bound at the strongest admissible constants "
                                   f"({bound_lo:.6g}) but not at the weakest ({bound_hi:.6g}): the verdict depends on "
                                   "the free constants (see constants)")
        decision = _with_undecided(numeric, assumptions)
        gap = D - math.sqrt(max(Lt_lo, 0.0)) - p_lo  # what L_context delta must cover at the other lows
        constants = (
            FreeConstant("L_context", "user" if inp.L_context is not None else "quantified", Lc_lo, "1/s",
                         "max(L_C, L_tau, L_PH) >= max(L_C, L_tau) = {:.6g} (tightest L_C, L_tau); L_PH never "
                         "defined, so unbounded above".format(L_low),
                         f"HOLDS for L_context >= {max(gap, 0.0) / delta:.6g}, REFUTED below (at the other constants' "
                         "strongest values)", max(gap, 0.0) / delta),
            FreeConstant("L_total", lt_source, None if lt_source == "quantified" else Lt_lo, "1",
                         f"a value of the composite loss at t: >= min_x L_total = {L_min:.6g}",
                         f"HOLDS for L_total >= {max(D - Lc_lo * delta - p_lo, 0.0) ** 2:.6g}, REFUTED below",
                         max(D - Lc_lo * delta - p_lo, 0.0) ** 2),
            FreeConstant("probabilistic_term", "user" if not prob_missing else "quantified", p_lo, "1",
                         "P^{-1}(1 - eps_conf) sqrt(2 L_c^2 sigma^2): 0 when sigma or L_c is 0; P^{-1} read as the "
                         "sub-Gaussian threshold or the Gaussian quantile", ""),
        )
        return Evidence(decision, bound_lo, D, tuple(quantities), tuple(assumptions), constants=constants)


def _context_distance_sparse(a: Any, b: Any) -> Any:
    """:func:`onnverify.topology.context_distance` of two scenes with the constraint matrices kept
    sparse (``O(nnz(C))``; the library's densifies both ``q x m`` blocks): ``d_PH`` of the two
    filtrations, ``||C_a - C_b P S||_F`` with ``P`` the permutation and ``S`` the signs that take
    b's edges to a's order (exact), ``||tau_a - tau_b||``. Raises
    :class:`onnverify.errors.ShapeError` where the library does (other edge sets, shapes)."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from onnverify.errors import ShapeError
    from onnverify.topology.context import ContextDistance

    ea, eb = np.asarray(a.edges, dtype=np.int64).reshape(-1, 2), np.asarray(b.edges, dtype=np.int64).reshape(-1, 2)
    if ea.shape != eb.shape:
        raise ShapeError(f"scene_b.edges: {eb.shape[0]} edges, scene_a has {ea.shape[0]}; ||C1 - C2||_F needs the "
                         "same edge set", field="scene_b.edges")
    n = int(max(a.n_nodes, b.n_nodes))
    key_a = ea.min(axis=1) * n + ea.max(axis=1)
    key_b = eb.min(axis=1) * n + eb.max(axis=1)
    order = np.argsort(key_b, kind="stable")
    where = np.searchsorted(key_b[order], key_a)
    found = (where < key_b.size) & (key_b[order][np.minimum(where, key_b.size - 1)] == key_a)
    if not np.all(found):
        k = int(np.flatnonzero(~found)[0])
        raise ShapeError(f"scene_b.edges: no edge ({ea[k, 0]}, {ea[k, 1]}) (scene_a.edges[{k}]); ||C1 - C2||_F needs "
                         "the same edge set", field="scene_b.edges", index=k)
    perm = order[where]
    sign = np.where(eb[perm, 0] == ea[:, 0], 1.0, -1.0)
    Ca = sp.csr_array(a.C, shape=(a.n_constraints, a.n_edges))
    Cb = sp.csr_array(b.C, shape=(b.n_constraints, b.n_edges))
    if Cb.shape != Ca.shape:
        raise ShapeError(f"scene_b.C: shape {Cb.shape} differs from scene_a.C {Ca.shape}", field="scene_b.C")
    ta, tb = np.asarray(a.tau, dtype=float).ravel(), np.asarray(b.tau, dtype=float).ravel()
    if ta.shape != tb.shape:
        raise ShapeError(f"scene_b.tau: length {tb.size} differs from scene_a.tau {ta.size}", field="scene_b.tau")
    aligned = sp.csr_array(Cb[:, perm] @ sp.diags_array(sign))
    c_fro = float(spla.norm(Ca - aligned, "fro")) if Ca.shape[0] else 0.0
    tau_norm = float(np.linalg.norm(ta - tb))
    d_ph = _d_ph(a, b)
    return ContextDistance(total=d_ph + c_fro + tau_norm, d_ph=d_ph, c_frobenius=c_fro, tau_norm=tau_norm,
                           scene_a=a, scene_b=b)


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
