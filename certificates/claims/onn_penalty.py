"""Theorem 5 (thm:exact_penalty, def:constraint_violation, eq:penalty_function).

Theorem 5 on a scene: ``L(x) = 1/2 ||x - x_hat||_W^2`` (strongly convex), ``v(x) = ||Cx - tau||_2``,
``E_rho = L + rho v``. For linear constraints with full row rank (LICQ) the tight threshold is
``rho* = ||lambda*||_2`` (the dual norm of the multiplier of ``min_{Cx=tau} L``): for
``rho > rho*`` the unique minimizer of ``E_rho`` is the constrained one, for ``rho < rho*`` it is
infeasible. Penalty problems are solved by onnverify.build_penalty (exact dual root, or cvxpy).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

import certificates
from certificates.claim import Claim, Evidence, band_for, tolerance_value
from certificates.core import Assumption, Quantity, Rigor, SolveRecord, decide
from certificates.errors import ClaimInputError
from certificates.claims import _onn_common as common
from certificates.claims._onn_exact import _exact_lstsq, _pivot_rows

__all__ = ["PenaltyInput", "inconsistent_scene"]


# ============================================================================ Theorem 5


@dataclass(frozen=True, eq=False)
class PenaltyInput:
    """Theorem 5's input: a scene (its ``C``, ``tau``, ``x_hat``, weights), optionally the
    user's threshold ``rho_star`` (checked instead of the tight one), and the relative
    ``margin`` of the penalty weights just above and below the tight threshold."""

    scene: Any
    rho_star: float | None = None
    margin: float = 1e-2

    def __post_init__(self) -> None:
        common.check_scene(self.scene)
        if self.rho_star is not None:
            r = float(self.rho_star)
            if not (math.isfinite(r) and r > 0):
                raise ClaimInputError(f"rho_star={self.rho_star!r}: expected a finite number > 0", field="rho_star")
            object.__setattr__(self, "rho_star", r)
        if not (isinstance(self.margin, (int, float)) and 0 < float(self.margin) < 1):
            raise ClaimInputError(f"margin={self.margin!r}: expected a number in (0, 1)", field="margin")


def _penalty_solve(scene: Any, rho: float, *, backend: str, tolerance: Any, label: str) -> tuple[Any, SolveRecord]:
    """Solve min L + rho ||Cx - tau||_2 with the layer: exact dual root, or cvxpy when asked."""
    from onnverify.programs import build_penalty, solve

    program = build_penalty(scene, rho)
    method = "cvxpy" if backend.startswith("cvxpy") else "structured"
    result = solve(program, backend=method, tolerance=common.solver_tolerance(tolerance))
    record = common.own_record(label, f"onnverify.build_penalty/{method}", accurate=bool(result.accurate),
                               residuals={k: v for k, v in result.residuals.items() if isinstance(v, float)})
    return result, record


def _exact_multiplier_norm_sq(scene: Any) -> Fraction:
    """||lambda*||^2 exactly: the KKT system [[W, C'], [C, 0]] [x; y] = [W x_hat; tau] over Q."""
    from certificates.exact import solve, to_fractions

    C = common.dense(scene.C)
    m, q = C.shape[1], C.shape[0]
    K = np.zeros((m + q, m + q))
    K[:m, :m] = np.diag(scene.edge_weights)
    K[:m, m:], K[m:, :m] = C.T, C
    rhs = np.concatenate([np.asarray(scene.edge_weights) * 0, np.asarray(scene.tau)])
    Wf = to_fractions(np.asarray(scene.edge_weights))
    rhs = to_fractions(rhs)
    rhs[:m] = Wf * to_fractions(scene.x_hat)
    y = solve(to_fractions(K), rhs)[m:]
    return common.frac_dot(y, y)


class _T5Base(Claim):
    input_kind = "penalty"
    units = "1"
    source = "thm:exact_penalty, def:constraint_violation, eq:penalty_function"

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, PenaltyInput):
            raise TypeError(f"expected a PenaltyInput, got {type(input).__name__}")
        return {"scene": common.encode_scene(input.scene), "rho_star": input.rho_star, "margin": input.margin}

    def decode(self, data: Mapping[str, Any]) -> PenaltyInput:
        return PenaltyInput(common.decode_scene(data["scene"]), rho_star=data.get("rho_star"),
                            margin=data.get("margin", 1e-2))

    def from_user(self, scene: Any = None, design: Any = None) -> PenaltyInput | None:
        if scene is None or getattr(scene, "n_constraints", 0) == 0:
            return None
        return PenaltyInput(scene)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from certificates.claims.onn_consensus import consensus_inputs

        # The theorem's threshold is the tight one (rho_star=None): a user's guess below it would
        # "refute" the guess, not the theorem.
        return consensus_inputs(with_eta=False, min_cycles=1).map(lambda c: PenaltyInput(c.scene))


@certificates.register
class ExactPenalty(_T5Base):
    id = "T5.exact_penalty"
    statement = ("For rho >= rho*, every (local) minimizer of L(x) + rho ||Cx - tau||_2 is feasible and solves "
                 "min_{Cx=tau} L (rank C = q, LICQ).")
    reading = ("The paper leaves rho* undefined; the tightest valid threshold is rho*_tight = ||lambda*||_2, lambda* the "
               "multiplier of min_{Cx=tau} L (solved through solvers with the chosen backend). At rho = the user's "
               "rho* if given, else rho*_tight (1 + margin), the minimizer x_rho of E_rho (onnverify.build_penalty) "
               "equals the constrained minimizer x_c: measured ||x_rho - x_c|| / max(1, ||x_c||) == 0. Also reported: "
               "at rho*_tight (1 - margin) the minimizer is infeasible (the threshold is tight). A refutation (user "
               "rho* < ||lambda*||) is confirmed exactly: ||lambda*||^2 > rho*^2 over the rationals means x_c is not a "
               "minimizer of the strictly convex E_rho, so its minimizer is infeasible.")
    assumption_statements = ("rank(C) = q (LICQ)", "tau in range(C) (the constrained problem is feasible)")

    def canonical_input(self) -> PenaltyInput:
        from certificates.claims.onn_consensus import canonical_scene

        return PenaltyInput(canonical_scene())

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        import solvers
        from onnverify.programs import build_penalty

        if not isinstance(input, PenaltyInput):
            raise ClaimInputError(f"input: expected a PenaltyInput, got {type(input).__name__}", field="input")
        scene = input.scene
        C = common.dense(scene.C)
        info = common.numerical_rank(C)
        q = C.shape[0]
        layer = build_penalty(scene, 1.0)
        lv = layer.least_violation()
        assumptions = [
            Assumption("licq", "rank(C) = q", info["rank"] == q if info["clear"] else None,
                       f"rank(C) = {info['rank']}, q = {q}", float(info["rank"] - q)),
            Assumption("feasible", "tau in range(C)", bool(lv.consistent),
                       f"least violation ||Cx - tau|| = {lv.violation:.3g}", -lv.violation),
        ]
        if not all(a.holds for a in assumptions):
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), 0.0, None, (), tuple(assumptions))
        stol = common.solver_tolerance(tolerance)
        sol_c = solvers.solve(layer.constrained_qp, backend=backend, tolerance=stol)
        records = [SolveRecord.from_solution("constrained min_{Cx=tau} L", sol_c, tolerance=stol)]
        if sol_c.x is None or sol_c.y is None:
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions, solutions=records), 0.0, None, (), tuple(assumptions),
                            tuple(records))
        x_c = np.asarray(sol_c.x)
        rho_tight = float(np.linalg.norm(sol_c.y))
        rho_check = input.rho_star if input.rho_star is not None else rho_tight * (1 + input.margin)
        res_above, rec_above = _penalty_solve(scene, max(rho_check, 1e-300), backend=backend, tolerance=tolerance,
                                              label=f"penalty at rho = {rho_check:.6g}")
        records.append(rec_above)
        quantities = [
            Quantity("rho_star_tight", rho_tight, "1", "||lambda*||_2 from the constrained solve"),
            Quantity("rho_star_layer", float(layer.rho_star), "1", "onnverify's rho* (min-norm multiplier)"),
            Quantity("rho_checked", rho_check, "1", "the penalty weight the claim is checked at"),
            Quantity("violation_at_rho_checked", layer.violation(res_above.x), "1", "||C x_rho - tau||_2"),
        ]
        if rho_tight > 0:
            rho_below = rho_tight * (1 - input.margin)
            res_below, rec_below = _penalty_solve(scene, rho_below, backend=backend, tolerance=tolerance,
                                                  label=f"penalty just below rho* ({rho_below:.6g})")
            records.append(rec_below)
            quantities += [
                Quantity("rho_below", rho_below, "1", "rho*_tight (1 - margin)"),
                Quantity("violation_below", layer.violation(res_below.x), "1",
                         "||C x_rho - tau||_2 just below the threshold (> 0: the threshold is tight)"),
            ]
        scale = max(1.0, float(np.linalg.norm(x_c)))
        measured = float(np.linalg.norm(np.asarray(res_above.x) - x_c)) / scale
        quantities.append(Quantity("distance_to_constrained", measured, "1", "||x_rho - x_c|| / max(1, ||x_c||)"))
        band = band_for(tolerance, 1.0, factor=100.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, to_fraction

            return recheck_violation(lambda: (to_fraction(rho_check) ** 2, _exact_multiplier_norm_sq(scene)),
                                     sense=">=")()

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=records, recheck=recheck)
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(records))


def _exact_least_violation(scene: Any) -> tuple[np.ndarray, np.ndarray]:
    """x_LV = argmin {L(x) : x in argmin ||Cx - tau||} and grad L(x_LV), exactly over Q."""
    from certificates.exact import solve, to_fractions

    C = common.dense(scene.C)
    m = C.shape[1]
    Cf, tau = to_fractions(C), to_fractions(scene.tau)
    x_ls = _exact_lstsq(Cf, tau)
    pivots = _pivot_rows(C)
    Cp = Cf[pivots]
    t = Cp @ x_ls  # the reachable part of tau on independent rows
    p = len(pivots)
    w = to_fractions(np.asarray(scene.edge_weights))
    K = np.empty((m + p, m + p), dtype=object)
    K[:, :] = Fraction(0)
    for i in range(m):
        K[i, i] = w[i]
    K[:m, m:], K[m:, :m] = Cp.T, Cp
    rhs = np.concatenate([w * to_fractions(scene.x_hat), t])
    x = solve(K, rhs)[:m]
    return x, w * (x - to_fractions(scene.x_hat))


@certificates.register
class Infeasible(_T5Base):
    id = "T5.infeasible"
    source = "thm:exact_penalty (interpretation), def:constraint_violation"
    statement = "When Cx = tau is inconsistent, the exact penalty method handles the infeasibility gracefully."
    reading = ("Read as: exactness carries over, i.e. for all large rho the minimizer x_rho of L + rho ||Cx - tau||_2 is "
               "the least-violation solution x_LV = argmin {L(x) : C'Cx = C'tau} (onnverify's least_violation). "
               "Since v is differentiable at x_LV (v(x_LV) > 0) with C'(C x_LV - tau) = 0, grad E_rho(x_LV) = "
               "grad L(x_LV) for every rho, so x_LV minimizes E_rho for some (then every) rho iff grad L(x_LV) = 0: "
               "measured ||grad L(x_LV)|| / max(1, ||W x_hat||) == 0, confirmed exactly over the rationals for a "
               "refutation. The penalty solves at rho_j = s 10^j, j = 0..3, s = max(1, ||grad L(x_LV)||), show "
               "x_rho -> x_LV only as O(1/rho) (distances and fitted slope reported). The l1 penalty, "
               "being polyhedral, is exact for the l1 least-violation problem; the paper's l2 one is not.")
    assumption_statements = ("tau is not in range(C) (the constraints are inconsistent)",)

    def canonical_input(self) -> PenaltyInput:
        return PenaltyInput(inconsistent_scene())

    def strategy(self) -> Any:
        """Small scenes whose first fundamental cycle is constrained twice, to tau_0 and
        tau_0 + offset (inconsistent unless offset = 0)."""
        from hypothesis import strategies as st

        from certificates.claims.onn_consensus import consensus_inputs

        def duplicate(c: Any, offset: float) -> PenaltyInput:
            scene = c.scene
            C = common.dense(scene.C)
            tau = np.asarray(scene.tau, dtype=float)
            import scipy.sparse as sp

            return PenaltyInput(scene.replace_constraints(sp.csr_array(np.vstack([C, C[:1]])),
                                                          np.concatenate([tau, tau[:1] + offset])))

        return st.builds(duplicate, consensus_inputs(with_eta=False, min_cycles=1),
                         st.floats(0.1, 3.0) | st.floats(-3.0, -0.1))

    def from_user(self, scene: Any = None, design: Any = None) -> PenaltyInput | None:
        if scene is None or getattr(scene, "n_constraints", 0) == 0:
            return None
        return PenaltyInput(scene)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        from onnverify.programs import build_penalty

        if not isinstance(input, PenaltyInput):
            raise ClaimInputError(f"input: expected a PenaltyInput, got {type(input).__name__}", field="input")
        scene = input.scene
        layer = build_penalty(scene, 1.0)
        lv = layer.least_violation()
        assumptions = [Assumption("inconsistent", "tau is not in range(C)", not lv.consistent,
                                  f"least violation ||C x_LV - tau|| = {lv.violation:.3g}", lv.violation)]
        if lv.consistent:
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.0, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), 0.0, None, (), tuple(assumptions))
        C = common.dense(scene.C)
        x_lv = np.asarray(lv.x)
        grad = np.asarray(layer.task.gradient(x_lv))
        normal = C.T @ (C @ x_lv - scene.tau)
        tol = tolerance_value(tolerance)
        gscale = max(1.0, float(np.abs(C).max()) * float(np.abs(scene.tau).max(initial=1.0)))
        # x_LV must satisfy the normal equations C'(Cx - tau) = 0 and minimize L on that set:
        # grad L(x_LV) orthogonal to ker C.
        Z, _ = common.orthonormal_null_basis(C, C.shape[1])
        reduced = float(np.abs(Z.T @ grad).max(initial=0.0))
        lv_ok = (float(np.abs(normal).max(initial=0.0)) <= 10 * tol * gscale
                 and reduced <= 10 * tol * max(1.0, float(np.abs(layer.task.c).max(initial=0.0))))
        records = [common.own_record("least-violation solution", "onnverify least_violation", accurate=lv_ok,
                                     residuals={"normal_equations_abs": float(np.abs(normal).max(initial=0.0)),
                                                "reduced_gradient_abs": reduced})]
        s = max(1.0, float(np.linalg.norm(grad)))
        rhos = [s * 10.0**j for j in range(4)]
        dists, viols = [], []
        for rho in rhos:
            res, rec = _penalty_solve(scene, rho, backend=backend, tolerance=tolerance, label=f"penalty at rho = {rho:.4g}")
            records.append(rec)
            dists.append(float(np.linalg.norm(np.asarray(res.x) - x_lv)))
            viols.append(layer.violation(res.x))
        scale = max(1.0, float(np.linalg.norm(x_lv)))
        # x_LV minimizes E_rho for some (then every) rho iff grad L(x_LV) = 0: see the reading.
        measured = float(np.linalg.norm(grad)) / max(1.0, float(np.linalg.norm(layer.task.c)))
        pos = [(r, d) for r, d in zip(rhos, dists) if d > 0]
        slope = (float(np.polyfit(np.log([p[0] for p in pos]), np.log([p[1] for p in pos]), 1)[0])
                 if len(pos) >= 2 else None)
        quantities = [
            Quantity("least_violation", lv.violation, "1", "min_x ||Cx - tau||_2"),
            Quantity("grad_L_at_x_LV", float(np.linalg.norm(grad)), "1", "||grad L(x_LV)|| (0 iff the penalty is exact)"),
            Quantity("distance_at_largest_rho", dists[-1] / scale, "1", "||x_rho - x_LV|| / max(1, ||x_LV||)"),
            Quantity("distance_at_smallest_rho", dists[0] / scale, "1", "||x_rho - x_LV|| / max(1, ||x_LV||)"),
            Quantity("excess_violation_at_largest_rho", viols[-1] - lv.violation, "1", "v(x_rho) - min v"),
            Quantity("fitted_slope_log_distance_vs_log_rho", slope, "1", "-1 for an O(1/rho) approach"),
        ]
        artifacts = {"plots": [{"type": "series", "title": "T5.infeasible: ||x_rho - x_LV|| vs rho",
                                "x": rhos, "ys": {"||x_rho - x_LV||": dists, "v(x_rho) - min v":
                                                  [v - lv.violation for v in viols]},
                                "xlabel": "rho", "ylabel": "distance", "logx": True, "logy": True}]}
        band = band_for(tolerance, 1.0, factor=100.0)

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, to_fractions

            def compute() -> tuple[Any, Any]:
                x, g = _exact_least_violation(scene)
                r = to_fractions(common.dense(scene.C)) @ x - to_fractions(scene.tau)
                if common.frac_dot(r, r) == 0:
                    from certificates.errors import ExactArithmeticError

                    raise ExactArithmeticError("tau: exactly in range(C)", field="tau")
                return common.frac_dot(g, g), 0

            return recheck_violation(compute, sense="==")()

        decision = decide(measured=measured, bound=0.0, sense="==", band=band, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=records, recheck=recheck)
        return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(records), artifacts)


def inconsistent_scene(*, offset: float = 1.0, x_hat: Sequence[float] = (1.0, -0.5, 0.25)) -> Any:
    """A triangle whose one cycle is constrained twice, to ``tau = 0.5`` and ``0.5 + offset``
    (inconsistent for ``offset != 0``)."""
    import scipy.sparse as sp

    from onnverify.scene import Scene

    row = [1.0, 1.0, -1.0]
    return Scene(node_ids=("a", "b", "c"), edges=[("a", "b"), ("b", "c"), ("a", "c")],
                 x_hat=list(x_hat), C=sp.csr_array(np.array([row, row])), tau=[0.5, 0.5 + offset],
                 name="T5 inconsistent triangle")
