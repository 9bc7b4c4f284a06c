"""The claims about the rate of the persistence diagrams: ``PH.rate``, ``PH.rate.corrected``
(claim ids of the paper).

PH.rate follows ``d_PH`` of the edge-signal filtration along the projection-consensus
iteration. A REFUTED verdict is re-checked in ball arithmetic (python-flint) on the run's
binary64 states, so it is exact for that run.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

import certificates
from certificates.registry import Claim, Evidence, band_for, tolerance_value
from certificates.catalog import _dynamics_common as dc
from certificates.catalog import _onn_common as onn
from certificates.catalog._dynamics_inputs import RateInput, _square
from certificates.core import Assumption, FreeConstant, LiteralAssumption, Quantity, Rigor, decide
from certificates.errors import ClaimInputError

__all__ = ["RateInput"]

LIT_GD = LiteralAssumption(
    "gradient_descent_eta_positive",
    "gradient descent optimization with learning rate eta > 0 on the composite loss L_total",
    "cor:convergence_rate")


def _gd_assumption(eta: float) -> Assumption:
    # On {Cx = tau} the composite loss L_total = L_consensus + L_connection + L_context (eq:onn_unified_loss) has
    # L_context = 0 and L_connection constant in x, so the ONN iteration (a projected gradient step on
    # L_consensus = E) is gradient descent on L_total restricted to the constraint set.
    return Assumption(LIT_GD.name, LIT_GD.statement, bool(eta > 0),
                      f"eta = {eta:.6g}; the ONN iteration is projected gradient descent on L_consensus over "
                      "{Cx = tau}, where L_context = 0 and L_connection does not depend on x", float(eta),
                      source=LIT_GD.source)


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
    for_all = True
    assumption_statements = ("gradient descent with eta > 0 (cor:convergence_rate)",
                             "checked here only for eta in (0, 2/(L + ||L1||)) with rho < 1")
    literal_assumptions = (LIT_GD,)
    search_space = "the consensus-claim scenes and steps of certificates.catalog.onn_consensus, 60 iterations"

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

        from certificates.catalog.onn_consensus import consensus_inputs

        return consensus_inputs().map(lambda c: RateInput(c.scene, eta=c.eta, iterations=60))

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.programs.consensus import build_consensus, consensus_iteration
        from onnverify.topology.diagram_distance import ph_distance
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
        rho = consensus_iteration(program, eta=eta, max_iter=1, rtol=0.0, store_iterates=False).exact_rate \
            if eta_ok else None
        assumptions = [_gd_assumption(eta)]
        # The paper claims the rate for every eta > 0; a finite run cannot show that d_PH fails to be
        # O(k^-1/2) when the iteration diverges, so outside the contraction range the paper's id is
        # undecided here (INCONCLUSIVE); the corrected reading makes the range its own assumption.
        undecided = None if not self._linear else False
        assumptions += [
            Assumption("eta_in_range", "eta in (0, 2/(L + ||L1||)) (where this certificate can bound d_PH)",
                       True if eta_ok else undecided, f"eta = {eta:.6g}, 2/(L + ||L1||) = {program.eta_max:.6g}",
                       literal=not self._linear),
            Assumption("contraction", "T contracts on C (rho < 1: E strongly convex on ker C)",
                       None if rho is None else (True if rho < 1 else undecided), f"rho = {rho!r}",
                       literal=not self._linear),
        ]
        if not eta_ok or rho is None or rho >= 1:
            d = decide(measured=None, bound=None, band=0.0, rigor=Rigor.NUMERICAL, assumptions=assumptions)
            return Evidence(d, None, None, (), tuple(assumptions))
        x_star, record = dc.fixed_point(program, tolerance=tol)
        trace = consensus_iteration(program, eta=eta, x0=input.x0, max_iter=input.iterations, rtol=0.0)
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
            from onnverify.topology.diagram_distance import bottleneck_exact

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
            # a straddling enclosure ran and decided nothing: not confirmed (False, INCONCLUSIVE), never
            # "no recheck exists" (None, REFUTED at the float rigor in core.decide)
            return holds is False, Rigor.VERIFIED_FLOAT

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
                from onnverify.topology.diagram_distance import bottleneck_exact

                k = int(ks[worst])
                Dk = diagrams(from_values(edges, its[k], n, convention="min_incident"))
                dk = ball(0)
                for a, b in zip(Dk, D_star):
                    dk = dk.max(ball(bottleneck_exact(a, b)))
                rhs = dc.arb_diff_norm(its[1].tolist(), x_star.tolist()) * flint.arb(rho) ** (k - 1)
                holds = compare(dk, rhs, "<=")
                return holds is False, Rigor.VERIFIED_FLOAT  # straddling: ran, not confirmed

            decision = decide(measured=measured, bound=bound, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                              assumptions=assumptions, solutions=[record], recheck=recheck)
            constants = (FreeConstant("rho", "paper", rho, "1", "the exact contraction factor of T on C "
                                      "(thm:fejer_monotonicity's rate, computed from the scene and eta)"),)
            return Evidence(decision, bound, measured, tuple(quantities), tuple(assumptions), (record,), artifacts,
                            constants=constants)
        decision = decide(measured=measured, bound=c_rate, sense="<=", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=[record], recheck=recheck)
        constants = (FreeConstant("c", "quantified", c_rate, "1",
                                  "any c > 0: O(k^-1/2) says some c works for every k >= 1",
                                  f"the run needs c >= {measured:.6g}; c = {c_rate:.6g} is valid for every k >= 1 "
                                  "(certified from rho), so the existential statement holds on this input when "
                                  "measured <= c_certified", measured),)
        return Evidence(decision, c_rate, measured, tuple(quantities), tuple(assumptions), (record,), artifacts,
                        constants=constants)


@certificates.register
class RateCorrected(Rate):
    id = "PH.rate.corrected"
    _linear = True
    reading_of = "PH.rate"
    relaxes = ("gradient_descent_eta_positive",)
    relaxation = ("replaces 'gradient descent with any eta > 0' by the projection-consensus iteration with eta in "
                  "(0, 2/(L + ||L1||)) and rho < 1 (where it contracts), and the conclusion O(k^-1/2) by the linear "
                  "rate d_PH(k) <= ||x_1 - x*|| rho^{k-1} that the iteration actually has")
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
