"""Theorem 1 (thm:fejer_monotonicity): the claims about the projection-consensus operator and
its iteration (T1.fixed_point, T1.averaged, T1.rate, T1.step_range and the corrected forms).

The operator, its exact constants and the shared inputs are defined once in
:mod:`certificates.catalog._onn_consensus_common`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

import certificates
from certificates.registry import Evidence, band_for, tolerance_value
from certificates.core import (
    Assumption,
    Decision,
    FreeConstant,
    Quantity,
    RecheckResult,
    Rigor,
    Verdict,
    decide,
)
from certificates.catalog import _onn_common as common
from certificates.catalog import _onn_consensus_common as cc
from certificates.catalog._onn_consensus_common import (
    _ETA_FRACTIONS,
    _upw,
    SPARSE_METHOD,
    ConsensusInput,
    _convergence_plot,
    _exact_alpha_at,
    _iteration_record,
    _solve_qp,
    _T1Base,
    T1_LITERAL,
    _unmet,
    canonical_scene,
    t1_constants,
    consensus_analysis,
    consensus_inputs,
)

__all__ = ["ConsensusInput", "canonical_scene", "consensus_analysis", "consensus_inputs"]


def _interval_decide(*, measured: tuple[float, float], bound: tuple[float, float], band: float, rigor: Rigor,
                     assumptions: list[Assumption], solutions: list[Any], what: str) -> Decision:
    """``measured <= bound`` decided on certified enclosures ``measured in [m_lo, m_hi]``,
    ``bound in [b_lo, b_hi]`` (the sparse path): HOLDS when ``b_lo - m_hi`` exceeds the band,
    REFUTED when ``m_lo - b_hi`` does, INCONCLUSIVE naming both intervals otherwise (never a guess).
    The assumption and solve rules of :func:`certificates.decide` apply first."""
    pre = decide(measured=0.0, bound=0.0, sense="==", band=0.0, rigor=rigor, assumptions=assumptions,
                 solutions=solutions)
    if pre.verdict is not Verdict.HOLDS:
        return pre
    (m_lo, m_hi), (b_lo, b_hi) = measured, bound
    shown = f"{what} in [{m_lo:.9g}, {m_hi:.9g}], bound in [{b_lo:.9g}, {b_hi:.9g}] ({SPARSE_METHOD})"
    if not all(math.isfinite(v) for v in (m_lo, m_hi, b_lo, b_hi)):
        return Decision(Verdict.INCONCLUSIVE, rigor, None, f"an enclosure is not certified: {shown}")
    if b_lo - m_hi > band:
        return Decision(Verdict.HOLDS, rigor, b_lo - m_hi, f"slack >= {b_lo - m_hi:.6g} > tolerance band {band:.3g}: "
                        + shown)
    if m_lo - b_hi > band:
        return Decision(Verdict.REFUTED, rigor, b_hi - m_lo, f"violated by >= {m_lo - b_hi:.6g} (> band {band:.3g}) on "
                        f"certified enclosures; no exact recheck at this size: " + shown)
    return Decision(Verdict.INCONCLUSIVE, rigor, b_lo - m_hi, f"the certified enclosures do not settle {what} <= bound "
                    f"outside the band ±{band:.3g}: " + shown)


# ---------------------------------------------------------------------------- T1.fixed_point


@certificates.register
class FixedPoint(_T1Base):
    id = "T1.fixed_point"
    for_all = True
    statement = ("T = P_C o (I - eta(grad L + L1)) has a unique fixed point x* = argmin_{Cx=tau} "
                 "L(x) + 1/2 <x, L1 x>, the limit of x_{k+1} = T(x_k).")
    reading = ("The QP solution x_qp of min_{Cx=tau} E(x) (solved through solvers with the chosen backend) "
               "equals the limit x_K of x_{k+1} = T(x_k) from x_0 = x_hat: measured "
               "||x_K - x_qp|| / max(1, ||x_qp||) == 0 within the band. The iteration stops when its "
               "a-posteriori bound rho_true/(1 - rho_true) ||x_{k+1} - x_k|| is below tol/10 (else "
               "INCONCLUSIVE). Uniqueness: the fixed points of the affine T are unique iff "
               "lambda_min(Z'HZ) > 0, reported.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        assumptions = an.assumptions(tol) + [an.eta_assumption()]
        if (unmet := _unmet(assumptions, an, 0.0)) is not None:
            return unmet
        x_qp, record = _solve_qp(an, backend=backend, tolerance=tolerance)
        solutions = [record] + ([an.spectral_record()] if an.sparse else [])
        quantities = an.constants()
        rho = an.rho_true()
        x_lim = None
        quantities.append(Quantity("rho_true", rho, "1", "contraction factor of T on C"))
        measured = None
        artifacts: dict[str, Any] = {}
        if x_qp is not None and an.can_iterate():
            run = an.iterate(an.x_hat, tolerance=tol)
            solutions.append(_iteration_record(run, an.rho_upper(), "iteration x_{k+1} = T(x_k) from x_hat"))
            scale = max(1.0, float(np.linalg.norm(x_qp)))
            x_lim = np.asarray(run.x)
            measured = float(np.linalg.norm(x_lim - x_qp)) / scale
            fp_res = float(np.linalg.norm(an.apply_T(x_qp) - x_qp)) / scale
            quantities += [
                Quantity("distance_limit_to_qp", measured, "1", "||x_K - x_qp|| / max(1, ||x_qp||)"),
                Quantity("fixed_point_residual_of_qp", fp_res, "1", "||T(x_qp) - x_qp|| / max(1, ||x_qp||)"),
                Quantity("iterations", float(run.iterations), "1", "iterations to the stopping rule"),
            ]
            errors = list(run.errors)
            artifacts["plots"] = [_convergence_plot(errors, math.sqrt(max(an.rho_claimed_sq(), 0.0)), rho,
                                                    "T1: ||x_k - x_qp|| from x_0 = x_hat")]
        band = band_for(tolerance, 1.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, solve, to_fractions

            if an.sparse or not common.exact_allowed(an.m):  # an exact KKT solve of side m + q is out of reach
                return None, Rigor.EXACT

            def compute() -> tuple[Any, Any]:
                q, m = an.C.shape[0], an.m
                K = np.zeros((m + q, m + q))
                K[:m, :m], K[:m, m:], K[m:, :m] = an.H, an.C.T, an.C
                Kf = to_fractions(K)
                rhs = np.concatenate([an.exact_minus_c(), to_fractions(an.tau)])
                x_star = solve(Kf, rhs)[:m]
                diff = to_fractions(x_lim) - x_star
                scale_f = max(1.0, float(np.linalg.norm(x_qp)))
                return common.frac_dot(diff, diff), to_fractions(band * scale_f) ** 2

            return common.carried_out(recheck_violation(compute, sense="<=")())

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=solutions, recheck=recheck,
                          no_recheck=_no_exact_recheck(an))
        constants = t1_constants(an, need=("eta", "L"), tightest=("L",), functions={
            "eta": "x* is a fixed point for every eta (Z' grad E(x*) = 0 does not involve eta); the iteration is run "
                   f"at eta = {an.eta:.6g}",
            "L": "L only bounds the step range; lambda_max(P) gives the widest range, so the claim at it covers every "
                 "admissible L"})
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(solutions), artifacts,
                        constants=tuple(constants))


def _no_exact_recheck(an: Any) -> str:
    """The reason a T1 violation found in floats is not rechecked exactly on this input."""
    if an.m > common.EXACT_MAX:
        return f"no exact recheck: {an.m} unknowns, over the exact budget of {common.EXACT_MAX}"
    return "the recheck was not possible on this input"  # ker C = {0} or the sparse path: decide's words


# ---------------------------------------------------------------------------- T1.averaged

_RIGOR_ORDER = (Rigor.EXACT, Rigor.VERIFIED_FLOAT, Rigor.NUMERICAL, Rigor.EMPIRICAL)


def _weaker(a: Rigor, b: Rigor) -> Rigor:
    return max(a, b, key=_RIGOR_ORDER.index)


def _both_conventions(bc: Decision, other: Decision) -> Decision:
    """One verdict over both averagedness conventions: REFUTED (HOLDS) only when both say so."""
    text = (f"Bauschke-Combettes convention T = (1 - alpha) I + alpha N: {bc.verdict} ({bc.reason}); "
            f"the other convention T = alpha I + (1 - alpha) N: {other.verdict} ({other.reason})")
    if bc.verdict is other.verdict:
        return Decision(bc.verdict, _weaker(bc.rigor, other.rigor), min(bc.slack, other.slack)
                        if bc.slack is not None and other.slack is not None else bc.slack, text)
    return Decision(Verdict.INCONCLUSIVE, _weaker(bc.rigor, other.rigor), bc.slack,
                    "the verdict depends on the averagedness convention: " + text)


def _unstated(decision: Decision, missing: list[str], at: str) -> Decision:
    """A verdict reached at constants the input does not state, where other admissible values
    could change it: INCONCLUSIVE, naming them (the verdict as a function is in ``constants``)."""
    if decision.verdict not in (Verdict.HOLDS, Verdict.REFUTED) or not missing:
        return decision
    return Decision(Verdict.INCONCLUSIVE, Rigor.NUMERICAL if decision.rigor is Rigor.EXACT else decision.rigor,
                    decision.slack, f"{decision.verdict} at {at}, but the input does not state "
                    f"{', '.join(missing)} and other admissible values change the verdict (see constants: the verdict "
                    f"as a function of them); state them for a verdict on this input. ({decision.reason})")


@certificates.register
class Averaged(_T1Base):
    """T1.averaged. The paper cites Bauschke-Combettes, whose convention is T = (1 - alpha) I + alpha N
    (N nonexpansive); some texts write T = alpha I + (1 - alpha) N. The verdict is REFUTED (HOLDS)
    only where both conventions say so, and only at an ``(eta, L)`` the input states (otherwise
    INCONCLUSIVE, with the verdict as a function of L in ``constants``)."""

    id = "T1.averaged"
    for_all = True
    _states_constants = True
    search_space = ("small connected scenes (3-6 nodes, weights in [0.25, 4]) and user programs (2-5 unknowns, "
                    "P = B'B + dI, L1 = G'G, random C), each stating its own L = lambda_max(P) and mu = lambda_min(P), "
                    "with eta = f 2/(L + ||L1||), f = 1/2 (the default step), f in [0.001, 0.1] or f in [0.01, 0.99]")
    statement = "T is alpha-averaged with alpha = (2 - eta(L + ||L1||))/2."
    reading = ("Bauschke-Combettes (Prop. 4.35): T = (1 - alpha) I + alpha N with N nonexpansive iff ||(I-T)x - (I-T)y||^2 "
               "<= 2 alpha <(I-T)x - (I-T)y, x - y> for all x, y. The tight constant of the affine T (linear part "
               "M = Pi(I - eta H), R = I - M) is alpha_tight = sup_v ||Rv||^2 / (2 <Rv, v>), a generalized eigenvalue on "
               "range((R+R')/2); averagedness is monotone in alpha, so under this convention the claim holds iff "
               "alpha_tight <= alpha_claimed = (2 - eta(L + ||L1||))/2, and under the other convention (T = alpha I + "
               "(1 - alpha) N, i.e. BC-averaged with 1 - alpha) iff alpha_tight <= 1 - alpha_claimed. At eta = 1/(L + "
               "||L1||) both read alpha = 1/2. Each violation is confirmed exactly (the Rayleigh ratio of the witness "
               "over Q, alpha_claimed in interval arithmetic) up to the exact budget (120 unknowns); above it, in "
               "verified floating point (the witness's ||Rv||^2 and 2<Rv, v> with the exact projector C'(CC')^-1 C "
               "enclosed through solve residuals and a certified lambda_min(CC'), ||L1|| by a certified Lanczos "
               "enclosure). Also reported: the max over 64 sampled pairs, and the "
               "class bound 2/(4 - eta(L + ||L1||)) (Combettes-Yamada).")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "L is L-smooth and mu-strongly convex",
                             "eta in (0, 2/(L + ||L1||))")

    def canonical_input(self) -> ConsensusInput:
        # At eta = 1/(L + ||L1||) the claimed alpha is 1/2 under both conventions; on the square with
        # unequal weights W does not commute with the projector and alpha_tight > 1/2, so the claim is
        # refuted under both. The input states its constants: L = lambda_max(W), the Lipschitz
        # constant of grad L itself (admissible under every reading of "L-Lipschitz").
        scene = averaged_scene()
        L = float(np.max(scene.edge_weights))
        return ConsensusInput(scene, eta=1.0 / (L + scene.norm_L1.value), L=L)

    def strategy(self) -> Any:
        return consensus_inputs(state_constants=True, programs=True)

    def _decisions(self, an: Any, alpha_tight: float, witness: Any, tolerance: Any,
                   assumptions: list[Assumption]) -> tuple[Decision, Decision]:
        band = band_for(tolerance, 1.0)
        alpha_claimed = an.alpha_claimed()

        def recheck_for(bound: Any) -> Any:
            def recheck() -> tuple[bool | None, Rigor]:
                from certificates.exact import recheck_violation

                if not common.exact_allowed(an.m):
                    return _verified_recheck(an, witness, bound)
                if witness is None or not math.isfinite(alpha_tight):
                    return None, Rigor.EXACT
                return common.carried_out(recheck_violation(
                    lambda: (_exact_alpha_at(an, witness), bound(an.ball_L_total())), sense="<=")())

            return recheck

        def bc_bound(L_total: Any) -> Any:
            from certificates.exact import ball

            return 1 - ball(an.eta) * L_total / 2

        def other_bound(L_total: Any) -> Any:
            from certificates.exact import ball

            return ball(an.eta) * L_total / 2

        bc = decide(measured=alpha_tight, bound=alpha_claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                    assumptions=assumptions, recheck=recheck_for(bc_bound))
        other = decide(measured=alpha_tight, bound=1.0 - alpha_claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                       assumptions=assumptions, recheck=recheck_for(other_bound))
        return bc, other

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        assumptions = an.assumptions(tol) + [an.eta_assumption()]
        if an.sparse:
            evidence = _averaged_sparse(an, assumptions, an.alpha_claimed(), tolerance=tolerance)
            missing = [name for name, v in (("eta", input.eta), ("L", input.L)) if v is None]
            return dataclasses.replace(evidence, decision=_unstated(evidence.decision, missing,
                                                                    f"eta = {an.eta:.6g}, L = {an.L:.6g}"))
        alpha_tight, witness = an.alpha_tight
        alpha_claimed = an.alpha_claimed()
        sampled = an.sampled_alpha()
        eL = an.eta * an.L_total
        quantities = an.constants() + [
            Quantity("alpha_claimed", alpha_claimed, "1", "(2 - eta(L + ||L1||))/2 (Bauschke-Combettes convention)"),
            Quantity("alpha_claimed_other_convention", 1.0 - alpha_claimed, "1",
                     "eta(L + ||L1||)/2: the claim read as T = alpha I + (1 - alpha) N, in BC terms"),
            Quantity("alpha_tight", alpha_tight, "1", "smallest alpha for which T is alpha-averaged (BC)"),
            Quantity("alpha_sampled_max", sampled, "1", "max of the averagedness ratio over 64 sampled pairs"),
            Quantity("alpha_class_bound", 2.0 / (4.0 - eL) if eL < 4 else None, "1",
                     "2/(4 - eta(L+||L1||)): averagedness of P_C o (I - eta G) for every G in the class"),
        ]
        a, n1, eta = alpha_tight, an.norm_L1, an.eta
        L_A, L_B, L_hi = 2 * (1 - a) / eta - n1, 2 * a / eta - n1, 2 / eta - n1
        lo, hi = max(L_A, an.L_true), min(L_B, L_hi)
        both = (f"REFUTED under both for L in ({lo:.6g}, {hi:.6g})" if lo < hi else "never REFUTED under both")
        function = (f"Bauschke-Combettes: holds iff L <= {L_A:.6g}; other convention: holds iff L >= {L_B:.6g}; "
                    f"admissible L in [{an.L_true:.6g}, {L_hi:.6g}): {both}")
        constants = t1_constants(an, need=("eta", "L"), functions={
            "L": function, "eta": f"alpha_tight and alpha_claimed are computed at eta = {eta:.6g}"},
            thresholds={"L": L_A})
        if any(x.holds is False for x in assumptions):
            unmet = _unmet(assumptions, an, alpha_claimed)
            return Evidence(unmet.decision, alpha_claimed, None, tuple(quantities), tuple(assumptions),
                            constants=tuple(constants))
        bc, other = self._decisions(an, alpha_tight, witness, tolerance, assumptions)
        decision = _both_conventions(bc, other)
        missing = [name for name, v in (("eta", input.eta), ("L", input.L)) if v is None]
        decision = _unstated(decision, missing, f"eta = {eta:.6g}, L = {an.L:.6g}")
        quantities += _verified_quantities(an, witness)
        return Evidence(decision, alpha_claimed, alpha_tight, tuple(quantities), tuple(assumptions),
                        constants=tuple(constants))


def _verified_recheck(an: Any, witness: Any, bound: Any) -> tuple[bool | None, Rigor]:
    """The recheck of an apparent violation ``alpha_tight > bound`` above the exact budget (dense path):
    the witness ``v`` violates ``||Rv||^2 <= 2 alpha <Rv, v>`` for every ``alpha`` in the certified
    enclosure of the bound, in verified floating point (:meth:`_Analysis.verified_alpha_at`; the bound
    from ``bound(L_total)`` on a ball enclosing ``L + ||L1||``, :attr:`_Analysis.verified_L_total`).

    ``(True, VERIFIED_FLOAT)``: ``||Rv||^2 - 2 alpha <Rv, v> > 0`` is proved (with ``<Rv, v> <= 0``
    this also covers a witness of a non-averaged T); ``(False, VERIFIED_FLOAT)``: it ran and the
    enclosures do not prove it; ``(None, VERIFIED_FLOAT)``: it cannot run on this input."""
    from fractions import Fraction

    from certificates.exact import certified_sign

    if witness is None:
        return None, Rigor.VERIFIED_FLOAT
    res = an.verified_alpha_at(witness)
    if not res["ran"]:
        return None, Rigor.VERIFIED_FLOAT
    lt_lo, lt_hi, _ = an.verified_L_total
    if res["num"] is None or not (math.isfinite(lt_lo) and math.isfinite(lt_hi)):
        return False, Rigor.VERIFIED_FLOAT
    (n_lo, n_hi), (d_lo, d_hi) = res["num"], res["den"]

    def margin() -> Any:  # ||Rv||^2 - alpha 2<Rv, v>, on balls
        iv = common.interval_ball
        L_total = iv(Fraction(lt_lo), Fraction(lt_hi))
        return iv(Fraction(n_lo), Fraction(n_hi)) - bound(L_total) * iv(Fraction(d_lo), Fraction(d_hi))

    return certified_sign(margin) == 1, Rigor.VERIFIED_FLOAT


def _verified_quantities(an: Any, witness: Any) -> list[Quantity]:
    """The verified-float enclosures of the witness's averagedness test, where that recheck ran."""
    if witness is None or common.exact_allowed(an.m):
        return []
    res = an.verified_alpha_computed(witness)
    if res is None or not res["ran"]:
        return []
    lt_lo, lt_hi, how = an.verified_L_total
    fin = (lambda x: x if math.isfinite(x) else None)
    return [
        Quantity("alpha_witness_verified_lo", fin(res["lower"]), "1", "certified lower end of the witness's "
                 "||Rv||^2 / (2 <Rv, v>) (exact projector, verified floating point)"),
        Quantity("alpha_witness_verified_hi", fin(res["upper"]), "1", "certified upper end of the same ratio"),
        Quantity("lambda_min_CCt_certified_lo", res["lambda_min_CCt"], "1",
                 "certified lower bound of lambda_min(CC') used by the projector's error bound"),
        Quantity("L_total_certified_lo", fin(lt_lo), "1", f"certified lower end of L + ||L1|| ({how})"),
        Quantity("L_total_certified_hi", fin(lt_hi), "1", "certified upper end of L + ||L1||"),
    ]


def _averaged_sparse(an: Any, assumptions: list[Assumption], bound: float, *, corrected: bool = False,
                     tolerance: Any = None) -> Evidence:
    """T1.averaged(.corrected) above :data:`SPARSE_ABOVE` edges, on a certified lower bound of alpha_tight.

    alpha_tight is a generalized eigenvalue of ``(R'R, 2 sym(R))`` on ``range(sym(R))``,
    ``R = I - Pi(I - eta H)``: its dense computation needs ``m x m`` matrices. Here a witness
    direction (LOBPCG through the sparse ``Pi``) gives a certified *lower* bound ``alpha_lo <=
    alpha_tight`` (:attr:`_Analysis.alpha_witness`). A claimed constant below ``alpha_lo`` (beyond the
    band, under both conventions for T1.averaged) is REFUTED at verified-float rigor; otherwise
    the verdict is INCONCLUSIVE (no certified *upper* bound of alpha_tight at this size), never HOLDS."""
    band = band_for(tolerance, 1.0)
    wit = an.alpha_witness
    alpha_lo = wit["lower"]
    eL = an.eta * an.L_total
    lt_lo, lt_hi = an.L_total_interval()
    quantities = an.constants() + [
        Quantity("alpha_claimed", an.alpha_claimed(), "1", "(2 - eta(L + ||L1||))/2 (Bauschke-Combettes convention)"),
        Quantity("alpha_claimed_other_convention", 1.0 - an.alpha_claimed(), "1",
                 "eta(L + ||L1||)/2: the claim read as T = alpha I + (1 - alpha) N, in BC terms"),
        Quantity("alpha_tight_certified_lo", alpha_lo if math.isfinite(alpha_lo) else None, "1",
                 "certified lower bound of alpha_tight: the averagedness ratio of a LOBPCG witness, enclosed with "
                 "rounding and solve-residual bounds"),
        Quantity("alpha_tight_estimate", wit["estimate"] if math.isfinite(wit["estimate"]) else None, "1",
                 f"LOBPCG estimate of alpha_tight ({wit['iterations']} iterations; not certified as the supremum)"),
        Quantity("alpha_class_bound", 2.0 / (4.0 - eL) if eL < 4 else None, "1",
                 "2/(4 - eta(L+||L1||)): averagedness of P_C o (I - eta G) for every G in the class"),
    ]
    gib = 3 * 8.0 * an.m * an.m / 2**30
    why = (f"no certified upper bound of alpha_tight at m = {an.m:,} edges > {cc.SPARSE_ABOVE:,} (its dense computation "
           f"needs about {gib:.1f} GiB)")
    if corrected:
        thresholds = {"2/(4 - eta(L + ||L1||))": _upw(2.0 / (4.0 - an.eta * lt_hi)) if an.eta * lt_hi < 4 else math.inf}
    else:
        thresholds = {"alpha_claimed (Bauschke-Combettes)": _upw((2.0 - an.eta * lt_lo) / 2.0),
                      "1 - alpha_claimed (other convention)": _upw(an.eta * lt_hi / 2.0)}
    decision = decide(measured=0.0, bound=0.0, sense="==", band=0.0, rigor=Rigor.VERIFIED_FLOAT, assumptions=assumptions,
                      solutions=[an.spectral_record()])
    if decision.verdict is Verdict.HOLDS:
        top = max(thresholds.values())
        shown = ", ".join(f"{k} <= {v:.9g}" for k, v in thresholds.items())
        if math.isfinite(alpha_lo) and alpha_lo - top > band:
            decision = Decision(Verdict.REFUTED, Rigor.VERIFIED_FLOAT, top - alpha_lo, (
                f"violated by >= {alpha_lo - top:.6g} (> band {band:.3g}): alpha_tight >= {alpha_lo:.9g} (certified witness) "
                f"> {shown}; no exact recheck at this size ({SPARSE_METHOD})"))
        elif corrected and _combettes_yamada_applies(an, assumptions):
            decision = Decision(Verdict.HOLDS, Rigor.VERIFIED_FLOAT, bound - alpha_lo if math.isfinite(alpha_lo) else None, (
                "holds by Combettes-Yamada on certified hypotheses: P_C is 1/2-averaged (C nonempty), 0 <= H = W + B1 B1' "
                "<= (max(w) + ||L1||) I <= (L + ||L1||) I (w > 0 and L >= max(w) exact; L1 = B1 B1' >= 0 by construction) "
                "and eta (L + ||L1||) < 2 (certified), so I - eta H is eta(L + ||L1||)/2-averaged and T is "
                f"2/(4 - eta(L + ||L1||))-averaged; the certified witness alpha_tight >= {alpha_lo:.9g} is consistent "
                f"({SPARSE_METHOD})"))
        else:
            decision = Decision(Verdict.INCONCLUSIVE, Rigor.VERIFIED_FLOAT, None, (
                f"alpha_tight >= {alpha_lo:.9g} (certified witness; LOBPCG estimate {wit['estimate']:.9g}) does not exceed "
                f"{shown} beyond the band, and there is {why}" + (f" ({wit['reason']})" if wit["reason"] else "")))
    constants = t1_constants(an, need=("eta", "L"), functions={
        "L": f"decided on a certified lower bound of alpha_tight only (m = {an.m:,} edges)",
        "eta": f"alpha_tight and alpha_claimed are computed at eta = {an.eta:.6g}"})
    return Evidence(decision, bound, alpha_lo if math.isfinite(alpha_lo) else None, tuple(quantities),
                    tuple(assumptions), (an.spectral_record(),), constants=tuple(constants))


def _combettes_yamada_applies(an: Any, assumptions: list[Assumption]) -> bool:
    """Whether the hypotheses of the composition bound hold, proved on the input (a scene):
    every weight positive, ``L >= max(w)`` (exact float comparisons), ``C`` nonempty and
    ``eta (L + ||L1||) < 2`` (assumptions decided True)."""
    w = np.asarray(an.w)
    named = {a.name: a.holds for a in assumptions}
    return (an.w is not None and bool(np.all(w > 0)) and an.L >= float(w.max())
            and named.get("constraint_set_nonempty") is True and named.get("eta_in_range") is True)


def averaged_scene() -> Any:
    """The T1 square (:func:`canonical_scene`) with unequal weights (1/4, 4, 4, 1/4, 1/4): W no longer
    commutes with the projector onto ker C, so T's tight averagedness constant exceeds 1/2 at the
    default step."""
    from onnverify.scene import Scene

    return Scene(
        node_ids=("table", "book", "cup", "shelf"),
        edges=[("table", "book"), ("book", "cup"), ("cup", "shelf"), ("shelf", "table"), ("table", "cup")],
        edge_weights=[0.25, 4.0, 4.0, 0.25, 0.25], x_hat=[1.0, 0.5, -0.25, 0.75, 2.0], tau=[0.5, -1.0],
        name="T1 square, unequal weights",
    )


# ---------------------------------------------------------------------------- T1.rate


@certificates.register
class Rate(_T1Base):
    """T1.rate; the verdict is REFUTED or HOLDS only at constants ``(eta, L, mu)`` the input states,
    or where the tightest constants make it hold for every admissible value (otherwise INCONCLUSIVE
    with the verdict as a function of mu and L in ``constants``)."""

    id = "T1.rate"
    _states_constants = True
    search_space = Averaged.search_space
    source = "thm:fejer_monotonicity, eq:onn_convergence_rate, eq:perf_convergence"
    for_all = True
    statement = ("||x_k - x*|| <= rho^k ||x_0 - x*|| with rho = sqrt(1 - 2 alpha mu/(L + ||L1||)), "
                 "alpha = (2 - eta(L + ||L1||))/2 (eq:onn_convergence_rate and eq:perf_convergence drop alpha).")
    reading = ("For every x_0 in C, ||x_k - x*|| <= rho^k ||x_0 - x*||. On C the affine T contracts by exactly "
               "rho_true = ||Z'(I - eta H)Z||_2 = max_i |1 - eta lambda_i(Z'HZ)| (attained from x_0 = x* + Z v_max), "
               "so the claim holds iff rho_true <= rho_claimed = sqrt(1 - 2 alpha mu/(L + ||L1||)), with "
               "mu = lambda_min(W + L1) and L = lambda_max(W) (tight valid constants) unless supplied. Reported "
               "too: the variant without alpha (eq:onn_convergence_rate), and the tight rate of projected "
               "gradient over the class of mu-strongly convex, (L+||L1||)-smooth energies, "
               "max(|1 - eta mu|, |1 - eta(L + ||L1||)|). The claimed rate tends to sqrt(1 - 2mu/(L+||L1||)) "
               "as eta -> 0 while the true one tends to 1: the claim fails for small steps.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))",
                             "the claimed rate is real: 1 - 2 alpha mu/(L + ||L1||) >= 0")

    def canonical_input(self) -> ConsensusInput:
        # The claim is over every eta in the range; at eta = 0.1/(L + ||L1||) the true rate is
        # close to 1 while the claimed one stays near sqrt(1 - 2 mu/(L + ||L1||)). The input states
        # its constants: L = lambda_max(W) and mu = lambda_min(W), the Lipschitz constant and the
        # modulus of its own task energy (admissible under every reading of the hypotheses).
        scene = canonical_scene()
        w = np.asarray(scene.edge_weights, dtype=float)
        L = float(w.max())
        return ConsensusInput(scene, eta=0.1 / (L + scene.norm_L1.value), L=L, mu=float(w.min()))

    def strategy(self) -> Any:
        return consensus_inputs(state_constants=True, programs=True)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        radicand = an.rho_claimed_sq()
        defined: bool | None = radicand >= 0
        if an.sparse:
            r_lo, r_hi = an.rho_claimed_sq_interval()
            defined = True if r_lo >= 0 else False if r_hi < 0 else None
        assumptions = an.assumptions(tol) + [an.eta_assumption(), Assumption(
            "claimed_rate_defined", "1 - 2 alpha mu/(L + ||L1||) >= 0 (else the claimed rho is not real)",
            defined, f"1 - 2 alpha mu/(L + ||L1||) = {radicand:.6g}", radicand, literal=False)]
        rho_true = an.rho_true()
        rho_claimed = math.sqrt(radicand) if radicand >= 0 else None
        onn_rad = 1.0 - 2.0 * an.mu / an.L_total
        constants = self._constants(an, rho_true)
        if (unmet := _unmet(assumptions, an, rho_claimed)) is not None:
            import dataclasses

            return dataclasses.replace(unmet, constants=tuple(constants))
        x_qp, record = _solve_qp(an, backend=backend, tolerance=tolerance)
        solutions = [record] + ([an.spectral_record()] if an.sparse else [])
        quantities = an.constants() + _rate_intervals(an) + [
            Quantity("rho_true", rho_true, "1", "exact contraction factor of T on C"),
            Quantity("rho_claimed", rho_claimed, "1", "sqrt(1 - 2 alpha mu/(L + ||L1||))"),
            Quantity("rho_claimed_without_alpha", math.sqrt(onn_rad) if onn_rad >= 0 else None, "1",
                     "sqrt(1 - 2 mu/(L + ||L1||)) (eq:onn_convergence_rate, eq:perf_convergence)"),
            Quantity("rho_class_tight", max(abs(1 - an.eta * an.mu), abs(1 - an.eta * an.L_total)), "1",
                     "max(|1 - eta mu|, |1 - eta(L+||L1||)|): tight worst case over the class"),
            Quantity("alpha_claimed", an.alpha_claimed(), "1", "(2 - eta(L + ||L1||))/2"),
            Quantity("rho_claimed_with_energy_mu", math.sqrt(max(0.0, 1 - 2 * an.alpha_claimed() * an.mu_true
                                                                 / an.L_total)), "1",
                     "the claimed rho with mu = lambda_min(P + L1), the modulus of E (not of the task L)"),
        ]
        artifacts: dict[str, Any] = {}
        if x_qp is not None and an.can_iterate() and an.ker_dim:
            v = an.worst_direction()
            start = max(1.0, float(np.linalg.norm(an.x_hat - x_qp)))
            steps = int(min(300, max(20, math.ceil(math.log(1e-10) / math.log(max(rho_true, 1e-3))))))
            run = an.iterate(x_qp + start * v, steps=steps, tolerance=tol)
            errs = [float(e) for e in run.errors if e > 1e-12 * start]
            empirical = (errs[-1] / errs[0]) ** (1.0 / (len(errs) - 1)) if len(errs) > 1 else 0.0
            run_hat = an.iterate(an.x_hat, steps=steps, tolerance=tol)
            e = np.asarray(run_hat.errors)
            # Ratios only where the error is well above rounding (k >= 1: x_k is feasible).
            ok = e[1:-1] > 1e-9 * start if e.size > 2 else np.zeros(0, bool)
            ratios = np.zeros(ok.size)
            ratios[ok] = e[2:][ok] / e[1:-1][ok]
            quantities += [
                Quantity("rho_empirical_worst_start", empirical, "1",
                         "geometric-mean contraction from x_0 = x* + ||x_hat - x*|| z_worst"),
                Quantity("rho_empirical_from_x_hat", float(ratios[ok].max()) if ok.any() else None, "1",
                         "largest per-step ratio ||x_{k+1}-x*||/||x_k-x*|| (k >= 1) from x_0 = x_hat"),
            ]
            artifacts["plots"] = [_convergence_plot(list(run.errors), rho_claimed, rho_true,
                                                    "T1.rate: worst-case start vs the claimed rate")]
        band = band_for(tolerance, 1.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation, to_fractions

            if an.ker_dim == 0 or not common.exact_allowed(an.m):
                return None, Rigor.EXACT
            direction = an.worst_direction()

            def compute() -> tuple[Any, Any]:
                M = an.exact_linear_part(an.eta)
                Pi = common.exact_projector(an.C)
                x = Pi @ common.frac_vec(direction)  # exactly in ker C
                Mx = M @ x
                ratio_sq = common.frac_dot(Mx, Mx) / common.frac_dot(x, x)
                eta_b, Lt = ball(an.eta), an.ball_L_total()
                rho_sq = 1 - (2 - eta_b * Lt) * an.ball_mu() / Lt
                return ratio_sq, rho_sq

            return common.carried_out(recheck_violation(compute, sense="<=")())

        if an.sparse:
            sq_lo, sq_hi = an.rho_claimed_sq_interval()
            decision = _interval_decide(
                measured=an.rho_true_interval(), bound=(math.sqrt(max(sq_lo, 0.0)) * (1 - 4 * cc._U),
                                                        math.sqrt(max(sq_hi, 0.0)) * (1 + 4 * cc._U)),
                band=band, rigor=Rigor.VERIFIED_FLOAT, assumptions=assumptions, solutions=solutions, what="rho_true")
        else:
            decision = decide(measured=rho_true, bound=rho_claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                              assumptions=assumptions, solutions=solutions, recheck=recheck,
                              no_recheck=_no_exact_recheck(an))
        decision = self._over_unstated(decision, an, input)
        return Evidence(decision, rho_claimed, rho_true, tuple(quantities), tuple(assumptions), tuple(solutions),
                        artifacts, constants=tuple(constants))

    def _robust_holds(self, input: Any) -> bool:
        # The claimed rho grows as L grows and as mu shrinks (a weaker claim): a HOLDS at the
        # tightest L = lambda_max(P), mu = lambda_min(P) holds for every admissible value.
        return input.eta is not None

    def _over_unstated(self, decision: Decision, an: Any, input: Any) -> Decision:
        missing = [name for name, v in (("eta", input.eta), ("L", input.L), ("mu", input.mu)) if v is None]
        if decision.verdict is Verdict.HOLDS and self._robust_holds(input):
            return decision
        return _unstated(decision, missing, f"eta = {an.eta:.6g}, L = {an.L:.6g}, mu = {an.mu:.6g}")

    def _constants(self, an: Any, rho_true: float) -> list[FreeConstant]:
        s_tot, eta = an.L_total, an.eta
        denom = 2.0 / s_tot - eta
        mu_thr = (1.0 - rho_true**2) / denom if denom > 0 else math.inf
        if mu_thr >= an.mu_task:
            mu_text = f"with L = {an.L:.6g}: HOLDS for every admissible mu (threshold {mu_thr:.6g} >= lambda_min(P))"
        else:
            mu_text = (f"with L = {an.L:.6g}: HOLDS for mu <= {mu_thr:.6g}, REFUTED for mu in ({mu_thr:.6g}, "
                       f"{an.mu_task:.6g}]")
        gap = 1.0 + eta * an.mu - rho_true**2
        s_thr = 2.0 * an.mu / gap if gap > 0 else math.inf
        L_text = (f"with mu = {an.mu:.6g}: HOLDS iff L + ||L1|| >= {s_thr:.6g} (the claimed rho grows with L); "
                  f"admissible L + ||L1|| in [{an.L_true + an.norm_L1:.6g}, {2.0 / eta:.6g})")
        robust = ("L", "mu") if self._robust_holds(an.inp) and rho_true <= math.sqrt(max(an.rho_claimed_sq(), 0)) else ()
        return t1_constants(an, need=("eta", "L", "mu"), tightest=robust, functions={
            "mu": mu_text, "L": L_text, "eta": "the claim fails for every small enough eta: rho_true -> 1 while "
            "rho_claimed -> sqrt(1 - 2 mu/(L + ||L1||)) as eta -> 0"},
            thresholds={"mu": mu_thr, "L": s_thr - an.norm_L1})


def _rate_intervals(an: Any) -> list[Quantity]:
    """The certified enclosures of rho_true and rho_claimed (sparse path only)."""
    if not an.sparse:
        return []
    lo, hi = an.rho_true_interval()
    sq_lo, sq_hi = an.rho_claimed_sq_interval()
    return [Quantity("rho_true_certified_lo", lo, "1", f"lower end of rho_true ({SPARSE_METHOD})"),
            Quantity("rho_true_certified_hi", hi if math.isfinite(hi) else None, "1",
                     f"upper end of rho_true ({SPARSE_METHOD})"),
            Quantity("rho_claimed_sq_certified_lo", sq_lo if math.isfinite(sq_lo) else None, "1",
                     "lower end of 1 - 2 alpha mu/(L + ||L1||) with the certified ||L1||"),
            Quantity("rho_claimed_sq_certified_hi", sq_hi if math.isfinite(sq_hi) else None, "1",
                     "upper end of 1 - 2 alpha mu/(L + ||L1||) with the certified ||L1||")]


# ---------------------------------------------------------------------------- T1.step_range


@certificates.register
class StepRange(_T1Base):
    id = "T1.step_range"
    literal_assumptions = T1_LITERAL[:3]  # the claim quantifies eta over the range itself
    source = "def:energy_operator, thm:fejer_monotonicity"
    for_all = True
    statement = "The iteration converges for every eta in (0, 2/(L + ||L1||))."
    reading = ("For each sampled eta_j = f_j 2/(L + ||L1||), f_j in (0.05, 0.25, 0.5, 0.75, 0.9, 0.99, 0.999), "
               "the exact contraction factor rho_true(eta_j) = max_i |1 - eta_j lambda_i(Z'HZ)| of T on C is "
               "< 1 (measured: its max over the samples, bound 1). The whole open range converges iff "
               "lambda_max(Z'HZ) <= L + ||L1|| and lambda_min(Z'HZ) > 0; both are reported, with the "
               "iteration run for 100 steps at each eta_j from x_hat. Sampled, hence empirical rigor.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex")

    def canonical_input(self) -> ConsensusInput:
        return ConsensusInput(canonical_scene())

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        assumptions = an.assumptions(tol)
        upper = 2.0 / an.L_total
        etas = [f * upper for f in _ETA_FRACTIONS]
        rhos = [an.rho_true(e) for e in etas]
        measured = max(rhos)
        if (unmet := _unmet(assumptions, an, 1.0)) is not None:
            import dataclasses

            return dataclasses.replace(unmet, constants=tuple(self._constants(an)))
        x_qp, record = _solve_qp(an, backend=backend, tolerance=tolerance)
        solutions = [record] + ([an.spectral_record()] if an.sparse else [])
        quantities = an.constants() + [
            Quantity("eta_upper", upper, "1", "2/(L + ||L1||)"),
            Quantity("eta_critical", 2.0 / float(an.reduced_eigs[-1]) if an.reduced_eigs.size else None, "1",
                     "2/lambda_max(Z'HZ): the iteration diverges beyond it"),
        ]
        for f, e, r in zip(_ETA_FRACTIONS, etas, rhos):
            quantities.append(Quantity(f"rho_true_at_{f:g}", r, "1", f"rho_true at eta = {e:.6g}"))
        if x_qp is not None:
            for f, e in zip(_ETA_FRACTIONS, etas):
                if not an.can_iterate(e):
                    continue
                errs = an.iterate(an.x_hat, eta=e, steps=100, tolerance=tol).errors
                quantities.append(Quantity(
                    f"error_ratio_100_steps_at_{f:g}", errs[-1] / errs[0] if errs[0] > 0 else 0.0, "1",
                    "||x_100 - x*|| / ||x_0 - x*|| from x_hat"))
        grid = np.linspace(upper / 60, upper * (1 - 1e-9), 60)
        artifacts = {"plots": [{
            "type": "series", "title": "T1.step_range: contraction factor of T on C vs eta",
            "x": [float(g) for g in grid],
            "ys": {"rho_true(eta)": [an.rho_true(float(g)) for g in grid],
                   "rho_claimed(eta)": [math.sqrt(max(an.rho_claimed_sq(float(g)), 0.0)) for g in grid],
                   "1": [1.0] * grid.size},
            "xlabel": "eta", "ylabel": "contraction factor"}]}
        band = band_for(tolerance, 1.0)
        worst = etas[int(np.argmax(rhos))]

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation

            if an.ker_dim == 0 or not common.exact_allowed(an.m):
                return None, Rigor.EXACT
            direction = an.worst_direction(worst)

            def compute() -> tuple[Any, Any]:
                M = an.exact_linear_part(worst)
                Pi = common.exact_projector(an.C)
                x = Pi @ common.frac_vec(direction)
                Mx = M @ x
                return common.frac_dot(Mx, Mx) / common.frac_dot(x, x), 1

            return common.carried_out(recheck_violation(compute, sense="<=")())

        if an.sparse:
            ivs = [an.rho_true_interval(e) for e in etas]
            measured_iv = (max(iv[0] for iv in ivs), max(iv[1] for iv in ivs))
            quantities += [Quantity("max_rho_true_certified_lo", measured_iv[0], "1",
                                    f"lower end of max_j rho_true(eta_j) ({SPARSE_METHOD})"),
                           Quantity("max_rho_true_certified_hi", measured_iv[1] if math.isfinite(measured_iv[1]) else None,
                                    "1", f"upper end of max_j rho_true(eta_j) ({SPARSE_METHOD})")]
            decision = _interval_decide(measured=measured_iv, bound=(1.0, 1.0), band=band, rigor=Rigor.EMPIRICAL,
                                        assumptions=assumptions, solutions=solutions, what="max_j rho_true(eta_j)")
        else:
            decision = decide(measured=measured, bound=1.0, sense="<=", band=band, rigor=Rigor.EMPIRICAL,
                              assumptions=assumptions, solutions=solutions, recheck=recheck,
                              no_recheck=_no_exact_recheck(an))
        return Evidence(decision, 1.0, measured, tuple(quantities), tuple(assumptions), tuple(solutions), artifacts,
                        constants=tuple(self._constants(an)))

    def _constants(self, an: Any) -> list[FreeConstant]:
        lam_max = float(an.reduced_eigs[-1]) if an.reduced_eigs.size else 0.0
        return [c for c in t1_constants(an, need=("L",), tightest=("L",), functions={
            "L": "L = lambda_max(P) gives the widest step range (0, 2/(L + ||L1||)), the strongest form of the claim: "
                 "a HOLDS there covers every admissible L; the whole open range converges iff "
                 f"lambda_max(Z'HZ) = {lam_max:.6g} <= L + ||L1|| = {an.L_total:.6g}"})] + [FreeConstant(
            "eta", "quantified", None, "1", f"(0, {2.0 / an.L_total:.6g})",
            "sampled at eta_j = f_j 2/(L + ||L1||), f_j in " + ", ".join(f"{f:g}" for f in _ETA_FRACTIONS),
            2.0 / lam_max if lam_max > 0 else None)]


# ---------------------------------------------------------------------------- corrected forms


@certificates.register
class RateCorrected(Rate):
    id = "T1.rate.corrected"
    reading_of = "T1.rate"
    relaxation = ("keeps every assumption and replaces the claimed rate by the tight rate of projected gradient over "
                  "the class (Cauchy interlacing): a corrected conclusion, not a relaxed hypothesis")
    statement = ("Corrected T1.rate: ||x_k - x*|| <= rho^k ||x_0 - x*|| for x_0 in C with "
                 "rho = max(|1 - eta mu|, |1 - eta(L + ||L1||)|), the tight rate of projected gradient over the "
                 "class of mu-strongly convex, (L + ||L1||)-smooth energies.")
    reading = ("rho_true = max_i |1 - eta lambda_i(Z'HZ)| <= max(|1 - eta mu|, |1 - eta(L + ||L1||)|), since every "
               "lambda_i(Z'HZ) lies in [lambda_min(H), lambda_max(H)] (Cauchy interlacing) and "
               "mu <= lambda_min(H), lambda_max(H) <= L + ||L1||. Decided exactly on every input: mu I <= P, P <= L I and "
               "L1 >= 0 checked over Q (exact LDL') prove it; otherwise a violation is confirmed on the worst "
               "direction.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        with cc.shared_analysis():  # the parent's analysis is reused, not recomputed
            return self._evaluate(input, backend=backend, tolerance=tolerance)

    def _evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import dataclasses

        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        an = consensus_analysis(input)
        bound = max(abs(1 - an.eta * an.mu), abs(1 - an.eta * an.L_total))
        assumptions = [a for a in evidence.assumptions if a.name != "claimed_rate_defined"]

        def recheck() -> RecheckResult:
            from certificates.exact import ball, recheck_violation

            if an.ker_dim == 0:
                return None, Rigor.EXACT, "ker C = {0}: no direction to recheck"
            if not common.exact_allowed(an.m):
                return None, Rigor.EXACT, _no_exact_recheck(an)
            direction = an.worst_direction()

            def compute() -> tuple[Any, Any]:
                M = an.exact_linear_part(an.eta)
                x = common.exact_projector(an.C) @ common.frac_vec(direction)
                Mx = M @ x
                eta_b = ball(an.eta)
                a, b = abs(1 - eta_b * an.ball_mu()), abs(1 - eta_b * an.ball_L_total())
                return common.frac_dot(Mx, Mx) / common.frac_dot(x, x), a.max(b) ** 2

            if common.exact_allowed(an.m) and _interlacing_exact(an):
                return False, Rigor.EXACT  # every lambda_i(Z'HZ) lies in [mu, L + ||L1||]: holds exactly
            violated, rigor = recheck_violation(compute, sense="<=")()
            # One direction not violating proves nothing about the others: only a confirmed
            # violation decides.
            if violated is True:
                return True, rigor
            return (None, rigor, f"the {rigor} recheck of the worst direction found does not confirm a violation, "
                    "and one direction proves nothing about the others")

        if an.sparse:
            decision = _corrected_rate_sparse(an, assumptions, evidence.solutions, band_for(tolerance, 1.0))
        else:
            # Decisive: a bound met with equality (e.g. Z'HZ = mu I) is decided exactly, not left in the band.
            decision = decide(measured=an.rho_true(), bound=bound, sense="<=", band=band_for(tolerance, 1.0),
                              rigor=Rigor.NUMERICAL, assumptions=assumptions, solutions=evidence.solutions,
                              recheck=recheck, decisive_recheck=True)
        decision = _corrected_unstated(decision, an, input, ("L", "mu"))
        constants = t1_constants(an, need=("eta", "L", "mu"), tightest=("L", "mu"), functions={
            "L": "the bound max(|1 - eta mu|, |1 - eta(L + ||L1||)|) does not decrease as L grows: a HOLDS at "
                 "L = lambda_max(P) covers every admissible L",
            "mu": "the bound does not decrease as mu shrinks: a HOLDS at mu = lambda_min(P) covers every admissible mu"})
        return dataclasses.replace(evidence, decision=decision, bound=bound, measured=an.rho_true(),
                                   assumptions=tuple(assumptions), constants=tuple(constants))


@certificates.register
class AveragedCorrected(Averaged):
    id = "T1.averaged.corrected"
    reading_of = "T1.averaged"
    relaxation = ("keeps every assumption and replaces the claimed constant by 2/(4 - eta(L + ||L1||)) "
                  "(Combettes-Yamada), in the Bauschke-Combettes convention the paper cites")
    statement = ("Corrected T1.averaged: T = P_C o (I - eta G) is alpha-averaged with alpha = 2/(4 - eta(L + ||L1||)) "
                 "(P_C is 1/2-averaged, I - eta G is eta(L + ||L1||)/2-averaged, and averaged maps compose: "
                 "Combettes-Yamada 2015).")
    reading = "alpha_tight <= 2/(4 - eta(L + ||L1||)), alpha_tight as in T1.averaged."

    def canonical_input(self) -> ConsensusInput:
        return Averaged.canonical_input(self)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        with cc.shared_analysis():  # the parent's analysis is reused, not recomputed
            return self._evaluate(input, backend=backend, tolerance=tolerance)

    def _evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import dataclasses

        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        an = consensus_analysis(input)
        eL = an.eta * an.L_total
        bound = 2.0 / (4.0 - eL)
        constants = t1_constants(an, need=("eta", "L"), tightest=("L",), functions={
            "L": "2/(4 - eta(L + ||L1||)) grows with L (a weaker bound): a HOLDS at L = lambda_max(P) covers every "
                 "admissible L"})
        if an.sparse:
            sparse = _averaged_sparse(an, list(evidence.assumptions), bound, corrected=True, tolerance=tolerance)
            decision = _corrected_unstated(sparse.decision, an, input, ("L",))
            return dataclasses.replace(sparse, decision=decision, constants=tuple(constants))
        alpha_tight, witness = an.alpha_tight

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation

            if not common.exact_allowed(an.m):
                return _verified_recheck(an, witness, lambda L_total: 2 / (4 - ball(an.eta) * L_total))
            if witness is None or not math.isfinite(alpha_tight):
                return None, Rigor.EXACT

            def compute() -> tuple[Any, Any]:
                return _exact_alpha_at(an, witness), 2 / (4 - ball(an.eta) * an.ball_L_total())

            return common.carried_out(recheck_violation(compute, sense="<=")())

        decision = decide(measured=alpha_tight, bound=bound, sense="<=", band=band_for(tolerance, 1.0),
                          rigor=Rigor.NUMERICAL, assumptions=evidence.assumptions, recheck=recheck)
        decision = _corrected_unstated(decision, an, input, ("L",))
        have = {x.name for x in evidence.quantities}
        extra = tuple(x for x in _verified_quantities(an, witness) if x.name not in have)
        return dataclasses.replace(evidence, decision=decision, bound=bound, constants=tuple(constants),
                                   quantities=evidence.quantities + extra)


def _corrected_rate_sparse(an: Any, assumptions: list[Assumption], solutions: Any, band: float) -> Decision:
    """T1.rate.corrected on the sparse path: the certified enclosures decide; where they cannot
    (the margin inside the band), the interlacing argument decides exactly on a scene:
    ``mu <= min(w)`` and ``L >= max(w)`` are exact float comparisons, ``L1 = B1 B1'`` is positive
    semidefinite by construction, so every ``lambda_i(Z'HZ)`` lies in ``[mu, L + ||L1||]``."""
    lt_lo, lt_hi = an.L_total_interval()
    eta = an.eta
    a = abs(1.0 - eta * an.mu)
    b_lo, b_hi = cc._abs_one_minus(eta, lt_lo, lt_hi)
    slop = 4 * cc._U * (1.0 + eta * an.mu)
    bound_iv = (max(a - slop, b_lo), max(a + slop, b_hi))
    decision = _interval_decide(measured=an.rho_true_interval(), bound=bound_iv, band=band, rigor=Rigor.VERIFIED_FLOAT,
                                assumptions=assumptions, solutions=solutions, what="rho_true")
    if decision.verdict is Verdict.INCONCLUSIVE and decision.slack is not None:
        w = np.asarray(an.w)
        if an.mu <= float(w.min()) and an.L >= float(w.max()):
            return Decision(Verdict.HOLDS, Rigor.EXACT, decision.slack, "holds exactly by Cauchy interlacing: mu <= "
                            "min(w), L >= max(w) (exact float comparisons) and L1 = B1 B1' >= 0, so every "
                            f"lambda_i(Z'HZ) lies in [mu, L + ||L1||] ({decision.reason})")
    return decision


def _interlacing_exact(an: Any) -> bool:
    """Exact proof that rho_true <= max(|1 - eta mu|, |1 - eta(L + ||L1||)|) on this input: P - mu I,
    L I - P and L1 are positive semidefinite over Q, so mu I <= P + L1 <= (L + ||L1||) I, every eigenvalue
    of Z'(P + L1)Z lies in [mu, L + ||L1||] (Cauchy interlacing), and |1 - eta lambda| is convex in lambda."""
    from certificates.exact import to_fraction, to_fractions

    P = to_fractions(an.P)
    eye = np.eye(an.m, dtype=object)
    mu, L = to_fraction(an.mu), to_fraction(an.L)
    return (common.is_psd_exact(P - mu * eye) and common.is_psd_exact(L * eye - P)
            and common.is_psd_exact(to_fractions(an.L1)))


def _corrected_unstated(decision: Decision, an: Any, input: Any, monotone: tuple[str, ...]) -> Decision:
    """A corrected form's verdict without stated constants: a HOLDS at the tightest ``monotone``
    constants covers every admissible value (the bound only weakens); an unstated eta, or a
    REFUTED at constants the input does not state, leaves the verdict open."""
    missing = ["eta"] if input.eta is None else []
    if decision.verdict is Verdict.REFUTED:
        missing += [name for name in monotone if getattr(input, name) is None]
    return _unstated(decision, missing, f"eta = {an.eta:.6g}, L = {an.L:.6g}, mu = {an.mu:.6g}")
