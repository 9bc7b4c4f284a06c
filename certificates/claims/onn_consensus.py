"""Theorem 1 (thm:fejer_monotonicity): the claims about the projection-consensus operator and
its iteration (T1.fixed_point, T1.averaged, T1.rate, T1.step_range and the corrected forms).

The operator, its exact constants and the shared inputs are defined once in
:mod:`certificates.claims._onn_consensus_common`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import certificates
from certificates.claim import Evidence, band_for, tolerance_value
from certificates.core import Assumption, Quantity, Rigor, decide
from certificates.claims import _onn_common as common
from certificates.claims._onn_consensus_common import (
    _ETA_FRACTIONS,
    ConsensusInput,
    _convergence_plot,
    _exact_alpha_at,
    _iteration_record,
    _solve_qp,
    _T1Base,
    _unmet,
    canonical_scene,
    consensus_analysis,
    consensus_inputs,
)

__all__ = ["ConsensusInput", "canonical_scene", "consensus_analysis", "consensus_inputs"]


# ---------------------------------------------------------------------------- T1.fixed_point


@certificates.register
class FixedPoint(_T1Base):
    id = "T1.fixed_point"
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
        solutions = [record]
        quantities = an.constants()
        rho = an.rho_true()
        quantities.append(Quantity("rho_true", rho, "1", "contraction factor of T on C"))
        measured = None
        artifacts: dict[str, Any] = {}
        if x_qp is not None and an.can_iterate():
            run = an.iterate(an.x_hat, tolerance=tol)
            solutions.append(_iteration_record(run, rho, "iteration x_{k+1} = T(x_k) from x_hat"))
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

            def compute() -> tuple[Any, Any]:
                q, m = an.C.shape[0], an.m
                K = np.zeros((m + q, m + q))
                K[:m, :m], K[:m, m:], K[m:, :m] = an.H, an.C.T, an.C
                Kf = to_fractions(K)
                rhs = np.concatenate([to_fractions(an.W) @ to_fractions(an.x_hat), to_fractions(an.tau)])
                x_star = solve(Kf, rhs)[:m]
                diff = to_fractions(x_lim) - x_star
                scale_f = max(1.0, float(np.linalg.norm(x_qp)))
                return common.frac_dot(diff, diff), to_fractions(band * scale_f) ** 2

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=solutions, recheck=recheck)
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(solutions), artifacts)


# ---------------------------------------------------------------------------- T1.averaged


@certificates.register
class Averaged(_T1Base):
    id = "T1.averaged"
    for_all = True
    statement = "T is alpha-averaged with alpha = (2 - eta(L + ||L1||))/2."
    reading = ("T is alpha-averaged iff ||(I-T)x - (I-T)y||^2 <= 2 alpha <(I-T)x - (I-T)y, x - y> for all "
               "x, y in X. The tight constant of the affine T (linear part M = Pi(I - eta H), R = I - M) is "
               "alpha_tight = sup_v ||Rv||^2 / (2 <Rv, v>), a generalized eigenvalue on range((R+R')/2); "
               "averagedness is monotone in alpha, so the claim holds iff alpha_tight <= alpha_claimed = "
               "(2 - eta(L + ||L1||))/2. Also reported: the max over 64 sampled pairs, and the class bound "
               "2/(4 - eta(L + ||L1||)) from composing the 1/2-averaged P_C with the eta(L+||L1||)/2-averaged "
               "gradient step (Combettes-Yamada), valid for every input of the class.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))")

    def canonical_input(self) -> ConsensusInput:
        # At the default eta = 1/(L + ||L1||) the claimed alpha is 1/2, which P_C alone attains;
        # audit checks a larger step, where the claimed alpha shrinks below the true one.
        scene = canonical_scene()
        return ConsensusInput(scene, eta=1.5 / (float(np.max(scene.edge_weights)) + scene.norm_L1.value))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        assumptions = an.assumptions(tol) + [an.eta_assumption()]
        alpha_tight, witness = an.alpha_tight
        alpha_claimed = an.alpha_claimed()
        sampled = an.sampled_alpha()
        eL = an.eta * an.L_total
        quantities = an.constants() + [
            Quantity("alpha_claimed", alpha_claimed, "1", "(2 - eta(L + ||L1||))/2"),
            Quantity("alpha_tight", alpha_tight, "1", "smallest alpha for which T is alpha-averaged"),
            Quantity("alpha_sampled_max", sampled, "1", "max of the averagedness ratio over 64 sampled pairs"),
            Quantity("alpha_class_bound", 2.0 / (4.0 - eL) if eL < 4 else None, "1",
                     "2/(4 - eta(L+||L1||)): averagedness of P_C o (I - eta G) for every G in the class"),
        ]
        band = band_for(tolerance, 1.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation, to_fractions

            if witness is None or not math.isfinite(alpha_tight):
                return None, Rigor.EXACT

            def compute() -> tuple[Any, Any]:
                return _exact_alpha_at(an, witness), 1 - ball(an.eta) * an.ball_L_total() / 2

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=alpha_tight, bound=alpha_claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, recheck=recheck)
        return Evidence(decision, alpha_claimed, alpha_tight, tuple(quantities), tuple(assumptions))


# ---------------------------------------------------------------------------- T1.rate


@certificates.register
class Rate(_T1Base):
    id = "T1.rate"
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
        # close to 1 while the claimed one stays near sqrt(1 - 2 mu/(L + ||L1||)).
        scene = canonical_scene()
        return ConsensusInput(scene, eta=0.1 / (float(np.max(scene.edge_weights)) + scene.norm_L1.value))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        an = consensus_analysis(input)
        tol = tolerance_value(tolerance)
        radicand = an.rho_claimed_sq()
        assumptions = an.assumptions(tol) + [an.eta_assumption(), Assumption(
            "claimed_rate_defined", "1 - 2 alpha mu/(L + ||L1||) >= 0 (else the claimed rho is not real)",
            radicand >= 0, f"1 - 2 alpha mu/(L + ||L1||) = {radicand:.6g}", radicand)]
        rho_true = an.rho_true()
        rho_claimed = math.sqrt(radicand) if radicand >= 0 else None
        onn_rad = 1.0 - 2.0 * an.mu / an.L_total
        if (unmet := _unmet(assumptions, an, rho_claimed)) is not None:
            return unmet
        x_qp, record = _solve_qp(an, backend=backend, tolerance=tolerance)
        solutions = [record]
        quantities = an.constants() + [
            Quantity("rho_true", rho_true, "1", "exact contraction factor of T on C"),
            Quantity("rho_claimed", rho_claimed, "1", "sqrt(1 - 2 alpha mu/(L + ||L1||))"),
            Quantity("rho_claimed_without_alpha", math.sqrt(onn_rad) if onn_rad >= 0 else None, "1",
                     "sqrt(1 - 2 mu/(L + ||L1||)) (eq:onn_convergence_rate, eq:perf_convergence)"),
            Quantity("rho_class_tight", max(abs(1 - an.eta * an.mu), abs(1 - an.eta * an.L_total)), "1",
                     "max(|1 - eta mu|, |1 - eta(L+||L1||)|): tight worst case over the class"),
            Quantity("alpha_claimed", an.alpha_claimed(), "1", "(2 - eta(L + ||L1||))/2"),
            Quantity("rho_claimed_with_task_mu", math.sqrt(max(0.0, 1 - 2 * an.alpha_claimed() * float(an.w.min())
                                                               / an.L_total)), "1",
                     "the claimed rho with mu = lambda_min(W), the modulus of the task energy L alone"),
        ]
        artifacts: dict[str, Any] = {}
        if x_qp is not None and an.can_iterate() and an.Z.shape[1]:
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

            if an.Z.shape[1] == 0:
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

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=rho_true, bound=rho_claimed, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=solutions, recheck=recheck)
        return Evidence(decision, rho_claimed, rho_true, tuple(quantities), tuple(assumptions), tuple(solutions),
                        artifacts)


# ---------------------------------------------------------------------------- T1.step_range


@certificates.register
class StepRange(_T1Base):
    id = "T1.step_range"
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
            return unmet
        x_qp, record = _solve_qp(an, backend=backend, tolerance=tolerance)
        solutions = [record]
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

            if an.Z.shape[1] == 0:
                return None, Rigor.EXACT
            direction = an.worst_direction(worst)

            def compute() -> tuple[Any, Any]:
                M = an.exact_linear_part(worst)
                Pi = common.exact_projector(an.C)
                x = Pi @ common.frac_vec(direction)
                Mx = M @ x
                return common.frac_dot(Mx, Mx) / common.frac_dot(x, x), 1

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=measured, bound=1.0, sense="<=", band=band, rigor=Rigor.EMPIRICAL,
                          assumptions=assumptions, solutions=solutions, recheck=recheck)
        return Evidence(decision, 1.0, measured, tuple(quantities), tuple(assumptions), tuple(solutions), artifacts)


# ---------------------------------------------------------------------------- corrected forms


@certificates.register
class RateCorrected(Rate):
    id = "T1.rate.corrected"
    statement = ("Corrected T1.rate: ||x_k - x*|| <= rho^k ||x_0 - x*|| for x_0 in C with "
                 "rho = max(|1 - eta mu|, |1 - eta(L + ||L1||)|), the tight rate of projected gradient over the "
                 "class of mu-strongly convex, (L + ||L1||)-smooth energies.")
    reading = ("rho_true = max_i |1 - eta lambda_i(Z'HZ)| <= max(|1 - eta mu|, |1 - eta(L + ||L1||)|), since every "
               "lambda_i(Z'HZ) lies in [lambda_min(H), lambda_max(H)] (Cauchy interlacing) and "
               "mu <= lambda_min(H), lambda_max(H) <= L + ||L1||. Equality (within the band) is INCONCLUSIVE.")
    assumption_statements = ("C is not empty", "E is mu-strongly convex", "eta in (0, 2/(L + ||L1||))")

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import dataclasses

        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        an = consensus_analysis(input)
        bound = max(abs(1 - an.eta * an.mu), abs(1 - an.eta * an.L_total))
        assumptions = [a for a in evidence.assumptions if a.name != "claimed_rate_defined"]

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation

            if an.Z.shape[1] == 0:
                return None, Rigor.EXACT
            direction = an.worst_direction()

            def compute() -> tuple[Any, Any]:
                M = an.exact_linear_part(an.eta)
                x = common.exact_projector(an.C) @ common.frac_vec(direction)
                Mx = M @ x
                eta_b = ball(an.eta)
                a, b = abs(1 - eta_b * an.ball_mu()), abs(1 - eta_b * an.ball_L_total())
                return common.frac_dot(Mx, Mx) / common.frac_dot(x, x), a.max(b) ** 2

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=an.rho_true(), bound=bound, sense="<=", band=band_for(tolerance, 1.0),
                          rigor=Rigor.NUMERICAL, assumptions=assumptions, solutions=evidence.solutions,
                          recheck=recheck)
        return dataclasses.replace(evidence, decision=decision, bound=bound, assumptions=tuple(assumptions))


@certificates.register
class AveragedCorrected(Averaged):
    id = "T1.averaged.corrected"
    statement = ("Corrected T1.averaged: T = P_C o (I - eta G) is alpha-averaged with alpha = 2/(4 - eta(L + ||L1||)) "
                 "(P_C is 1/2-averaged, I - eta G is eta(L + ||L1||)/2-averaged, and averaged maps compose: "
                 "Combettes-Yamada 2015).")
    reading = "alpha_tight <= 2/(4 - eta(L + ||L1||)), alpha_tight as in T1.averaged."

    def canonical_input(self) -> ConsensusInput:
        return Averaged.canonical_input(self)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import dataclasses

        evidence = super().evaluate(input, backend=backend, tolerance=tolerance)
        an = consensus_analysis(input)
        eL = an.eta * an.L_total
        bound = 2.0 / (4.0 - eL)
        alpha_tight, witness = an.alpha_tight

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import ball, recheck_violation

            if witness is None or not math.isfinite(alpha_tight):
                return None, Rigor.EXACT

            def compute() -> tuple[Any, Any]:
                return _exact_alpha_at(an, witness), 2 / (4 - ball(an.eta) * an.ball_L_total())

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=alpha_tight, bound=bound, sense="<=", band=band_for(tolerance, 1.0),
                          rigor=Rigor.NUMERICAL, assumptions=evidence.assumptions, recheck=recheck)
        return dataclasses.replace(evidence, decision=decision, bound=bound)
