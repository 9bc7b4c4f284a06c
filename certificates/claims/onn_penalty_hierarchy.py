"""Theorem 5 (thm:exact_penalty, def:constraint_violation, eq:penalty_function) and Theorem 6
(thm:hierarchical_optimization, def:pareto_hierarchy, eq:hierarchical_continuity,
eq:onn_hierarchical).

Theorem 5 on a scene: ``L(x) = 1/2 ||x - x_hat||_W^2`` (strongly convex), ``v(x) = ||Cx - tau||_2``,
``E_rho = L + rho v``. For linear constraints with full row rank (LICQ) the tight threshold is
``rho* = ||lambda*||_2`` (the dual norm of the multiplier of ``min_{Cx=tau} L``): for
``rho > rho*`` the unique minimizer of ``E_rho`` is the constrained one, for ``rho < rho*`` it is
infeasible. Penalty problems are solved by onnverify.build_penalty (exact dual root, or cvxpy).

Theorem 6 on least-squares levels ``L_k = 1/2 ||A_k x - b_k||^2`` over ``S_0 = {E x = e}``: the
directions left after level ``k`` are ``ker E ∩ ker A_1 ∩ ... ∩ ker A_k`` (each level's optimal
residual ``A_k x`` is unique), so the lexicographic solution is unique iff that intersection is
``{0}``. Levels are solved by onnverify.build_hierarchy.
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

__all__ = ["HierarchyInput", "PenaltyInput", "exact_lexicographic"]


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


# ============================================================================ Theorem 6


@dataclass(frozen=True, eq=False)
class HierarchyInput:
    """Theorem 6's input: least-squares levels ``(name, A_k, b_k)`` in priority order, base
    constraints ``(E, e)`` (``S_0``), and for T6.continuity a data perturbation ``(dA_k, db_k)``
    per level with the largest step ``delta``, and optionally the O() constants ``(K1, K2)``."""

    levels: tuple
    constraints: tuple | None = None
    perturbation: tuple | None = None
    delta: float = 0.1
    constants: tuple | None = None
    name: str = "hierarchy"

    def __post_init__(self) -> None:
        levels = []
        N = None
        for k, item in enumerate(self.levels):
            try:
                name, A, b = item
            except (TypeError, ValueError) as err:
                raise ClaimInputError(f"levels[{k}]: expected (name, A, b)", field=f"levels[{k}]") from err
            A = common.as_matrix(A, f"levels[{k}].A")
            N = A.shape[1] if N is None else N
            if A.shape[1] != N:
                raise ClaimInputError(f"levels[{k}].A: expected {N} columns, got {A.shape[1]}", field=f"levels[{k}].A")
            levels.append((str(name), A, common.as_vector(b, f"levels[{k}].b", A.shape[0])))
        if not levels:
            raise ClaimInputError("levels: expected at least one level", field="levels")
        object.__setattr__(self, "levels", tuple(levels))
        if self.constraints is not None:
            E = common.as_matrix(self.constraints[0], "constraints.E", shape=(None, N))
            object.__setattr__(self, "constraints", (E, common.as_vector(self.constraints[1], "constraints.e", E.shape[0])))
        if self.perturbation is not None:
            if len(self.perturbation) != len(levels):
                raise ClaimInputError(f"perturbation: expected {len(levels)} (dA, db) pairs", field="perturbation")
            pert = []
            for k, ((_, A, b), (dA, db)) in enumerate(zip(levels, self.perturbation)):
                pert.append((common.as_matrix(dA, f"perturbation[{k}].dA", shape=A.shape),
                             common.as_vector(db, f"perturbation[{k}].db", b.size)))
            object.__setattr__(self, "perturbation", tuple(pert))
        if not (isinstance(self.delta, (int, float)) and 0 < float(self.delta) <= 1):
            raise ClaimInputError(f"delta={self.delta!r}: expected a number in (0, 1]", field="delta")
        if self.constants is not None:
            K1, K2 = (float(c) for c in self.constants)
            if not (K1 >= 0 and K2 >= 0 and math.isfinite(K1) and math.isfinite(K2)):
                raise ClaimInputError("constants: expected (K1, K2) finite and >= 0", field="constants")
            object.__setattr__(self, "constants", (K1, K2))

    @property
    def n_vars(self) -> int:
        return self.levels[0][1].shape[1]

    def perturbed(self, delta: float) -> HierarchyInput:
        """The levels at t + delta: A_k + delta dA_k, b_k + delta db_k."""
        assert self.perturbation is not None
        levels = tuple((name, A + delta * dA, b + delta * db)
                       for (name, A, b), (dA, db) in zip(self.levels, self.perturbation))
        return HierarchyInput(levels, self.constraints, name=self.name)


def _solve_hierarchy(inp: HierarchyInput, *, backend: str, tolerance: Any, label: str) -> tuple[Any, SolveRecord]:
    from onnverify.programs import build_hierarchy, solve

    program = build_hierarchy(None, list(inp.levels), constraints=inp.constraints)
    method = "structured" if backend == "direct" else backend
    result = solve(program, backend=method, tolerance=common.solver_tolerance(tolerance))
    record = common.own_record(label, f"onnverify.build_hierarchy/{method}", accurate=bool(result.accurate),
                               residuals={k: v for k, v in result.residuals.items() if isinstance(v, float)})
    return result, record


def _pivot_rows(M: np.ndarray) -> list[int]:
    """Indices of a maximal set of linearly independent rows of ``M``, decided exactly."""
    from certificates.exact import rank

    rows: list[int] = []
    for i in range(M.shape[0]):
        if rank(M[rows + [i]]) > len(rows):
            rows.append(i)
    return rows


def _exact_lstsq(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """An exact least-squares solution of ``R u ~ v`` (Fraction arrays): on a basis of
    independent columns, the normal equations are nonsingular."""
    from certificates.exact import solve

    n = R.shape[1]
    cols = _pivot_rows(np.asarray(R.T))
    u = np.empty(n, dtype=object)
    u[:] = Fraction(0)
    if cols:
        Rp = R[:, cols]
        u[cols] = solve(common.fmat_mul(Rp.T, Rp), common.fmat_mul(Rp.T, v))
    return u


def exact_lexicographic(inp: HierarchyInput) -> tuple[np.ndarray, int]:
    """The lexicographic least-squares point and the final null-space dimension, exactly over Q
    (x = x_p + Z u; each level fixes A_k Z u at its least-squares value; Z <- Z ker(A_k Z)).
    Where the final null space is not trivial, the point returned is one member of S_k."""
    from certificates.exact import nullspace, to_fractions

    N = inp.n_vars
    if not common.exact_allowed(N):
        from certificates.errors import ExactArithmeticError

        raise ExactArithmeticError(f"levels: {N} unknowns exceed the exact-recheck budget", field="levels")
    if inp.constraints is not None and inp.constraints[0].shape[0]:
        E, e = to_fractions(inp.constraints[0]), to_fractions(inp.constraints[1])
        x = _exact_lstsq(E, e)
        Z = nullspace(E)
    else:
        x = to_fractions(np.zeros(N))
        Z = nullspace(np.zeros((0, N)))
    for _, A, b in inp.levels:
        if Z.shape[1] == 0:
            break
        Af = to_fractions(A)
        R = common.fmat_mul(Af, Z)
        u = _exact_lstsq(R, to_fractions(b) - common.fmat_mul(Af, x))
        x = x + common.fmat_mul(Z, u)
        K = nullspace(R)
        Z = common.fmat_mul(Z, K) if K.shape[1] else np.empty((N, 0), dtype=object)
    return x, int(Z.shape[1])


def _stack(inp: HierarchyInput) -> np.ndarray:
    blocks = [A for _, A, _ in inp.levels]
    if inp.constraints is not None:
        blocks.insert(0, inp.constraints[0])
    return np.vstack(blocks)


class _T6Base(Claim):
    input_kind = "hierarchy"
    units = "1"
    source = "thm:hierarchical_optimization, def:pareto_hierarchy, eq:onn_hierarchical"

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, HierarchyInput):
            raise TypeError(f"expected a HierarchyInput, got {type(input).__name__}")
        return {
            "levels": [[n, A.tolist(), b.tolist()] for n, A, b in input.levels],
            "constraints": None if input.constraints is None else [input.constraints[0].tolist(),
                                                                   input.constraints[1].tolist()],
            "perturbation": None if input.perturbation is None else [[dA.tolist(), db.tolist()]
                                                                     for dA, db in input.perturbation],
            "delta": input.delta, "constants": None if input.constants is None else list(input.constants),
            "name": input.name,
        }

    def decode(self, data: Mapping[str, Any]) -> HierarchyInput:
        return HierarchyInput(tuple(tuple(lv) for lv in data["levels"]),
                              None if data.get("constraints") is None else tuple(data["constraints"]),
                              None if data.get("perturbation") is None else tuple(tuple(p) for p in data["perturbation"]),
                              delta=data.get("delta", 0.1),
                              constants=None if data.get("constants") is None else tuple(data["constants"]),
                              name=data.get("name", "hierarchy"))

    def from_user(self, scene: Any = None, design: Any = None) -> HierarchyInput | None:
        # The paper's hierarchy (onnverify.build_paper_hierarchy) is defined on connected scenes.
        if scene is None or getattr(scene, "n_edges", 0) == 0 or not scene.is_connected:
            return None
        from onnverify.programs import build_paper_hierarchy

        program = build_paper_hierarchy(scene)
        levels = tuple((lv.name, lv.A, lv.b) for lv in program.levels)
        rng = np.random.default_rng(0)
        pert = tuple((np.zeros_like(A), rng.standard_normal(b.size)) for _, A, b in levels)
        return HierarchyInput(levels, program.base, pert, name=f"paper hierarchy of {scene.name}")

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        num = st.floats(-2, 2, allow_nan=False, width=32)

        @st.composite
        def build(draw: Any) -> HierarchyInput:
            n = draw(st.integers(2, 4))
            k = draw(st.integers(1, 3))
            levels, pert = [], []
            for i in range(k):
                r = draw(st.integers(1, n))
                A = np.array(draw(st.lists(st.lists(num, min_size=n, max_size=n), min_size=r, max_size=r)))
                b = np.array(draw(st.lists(num, min_size=r, max_size=r)))
                levels.append((f"L{i + 1}", A, b))
                dA = np.array(draw(st.lists(st.lists(num, min_size=n, max_size=n), min_size=r, max_size=r)))
                pert.append((dA, np.array(draw(st.lists(num, min_size=r, max_size=r)))))
            return HierarchyInput(tuple(levels), None, tuple(pert))

        return build()


def rank_change_hierarchy(*, jump: float = 1.0, rank_change: bool = True) -> HierarchyInput:
    """Level 1: ||[[1, 0], [0, 0]] x - (1, 0)||^2, level 2: ||x - (1, 0)||^2; x*(t) = (1, 0) and
    every level gradient vanishes there. The perturbation adds ``delta`` to A_1[1, 1] and
    ``delta * jump`` to b_1[1] (a rank change: x*(t + delta) = (1, jump) for every delta > 0),
    or, with ``rank_change=False``, ``delta`` to b_1[0] (x*(t + delta) = (1 + delta, 0))."""
    A1, b1 = np.array([[1.0, 0.0], [0.0, 0.0]]), np.array([1.0, 0.0])
    A2, b2 = np.eye(2), np.array([1.0, 0.0])
    if rank_change:
        dA1, db1 = np.array([[0.0, 0.0], [0.0, 1.0]]), np.array([0.0, jump])
    else:
        dA1, db1 = np.zeros((2, 2)), np.array([1.0, 0.0])
    return HierarchyInput((("task", A1, b1), ("regularizer", A2, b2)), None,
                          ((dA1, db1), (np.zeros((2, 2)), np.zeros(2))), name="T6 rank change")


@certificates.register
class Hierarchy(_T6Base):
    id = "T6.hierarchy"
    statement = "The hierarchical (lexicographic) solution x* in S_k exists and is unique."
    reading = ("Existence always holds for least-squares levels over a consistent S_0. Uniqueness: measured "
               "dim(ker E ∩ ker A_1 ∩ ... ∩ ker A_k) == 0 (the directions left after the last level; numerical rank "
               "with a clear gap, exact rank for a refutation), cross-checked with the layer's per-level null-space "
               "dimensions. Per-level optimality is checked at the layer's solution: Z_{k-1}' grad L_k(x*) = 0 for "
               "every k (Z_{k-1} an orthonormal basis of the directions left above level k) and E x* = e. The "
               "paper's assumption 'each level has a unique solution' would make every level below the first "
               "vacuous; it is reported (literal_assumption) but read as 'each level attains its minimum'.")
    assumption_statements = ("S_0 = {E x = e} is not empty",)

    def canonical_input(self) -> HierarchyInput:
        from certificates.claims.onn_consensus import canonical_scene

        return self.from_user(canonical_scene())

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, HierarchyInput):
            raise ClaimInputError(f"input: expected a HierarchyInput, got {type(input).__name__}", field="input")
        N = input.n_vars
        common.check_size(N, "levels")
        tol = tolerance_value(tolerance)
        assumptions = []
        if input.constraints is not None:
            E, e = input.constraints
            xe = np.linalg.lstsq(E, e, rcond=None)[0]
            gap = float(np.linalg.norm(E @ xe - e))
            assumptions.append(Assumption("base_nonempty", "S_0 = {E x = e} is not empty",
                                          gap <= 10 * tol * max(1.0, float(np.linalg.norm(e))),
                                          f"||E x_ls - e|| = {gap:.3g}", -gap))
        if assumptions and assumptions[0].holds is False:
            return Evidence(decide(measured=None, bound=0.0, sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                                   assumptions=assumptions), 0.0, None, (), tuple(assumptions))
        result, record = _solve_hierarchy(input, backend=backend, tolerance=tolerance, label="lexicographic solve")
        records = [record]
        stack = _stack(input)
        info = common.numerical_rank(stack)
        records.append(common.rank_record("rank of [E; A_1; ...; A_k]", info))
        nullity = N - info["rank"]
        layer_dims = list(result.details.get("nullspace_dims", []))
        x = np.asarray(result.details.get("z", result.x))
        # Per-level KKT: the reduced gradient of each level on the directions left above it.
        reduced = []
        rows = [] if input.constraints is None else [input.constraints[0]]
        for _, A, b in input.levels:
            above = np.vstack(rows) if rows else np.zeros((0, N))
            Z, _ = common.orthonormal_null_basis(above, N)
            g = A.T @ (A @ x - b)
            reduced.append(float(np.linalg.norm(Z.T @ g)) / max(1.0, float(np.linalg.norm(A.T @ b))))
            rows.append(A)
        kkt_ok = max(reduced) <= 10 * tol
        records.append(common.own_record("per-level KKT (reduced gradients)", "numpy", accurate=kkt_ok,
                                         residuals={"max_reduced_gradient_rel": max(reduced)}))
        first_null = N - common.numerical_rank(np.vstack(([] if input.constraints is None else [input.constraints[0]])
                                                         + [input.levels[0][1]]))["rank"]
        quantities = [
            Quantity("final_nullspace_dim", float(nullity), "1", "dim(ker E ∩ ker A_1 ∩ ... ∩ ker A_k)"),
            Quantity("layer_final_nullspace_dim", float(layer_dims[-1]) if layer_dims else None, "1",
                     "the layer's null-space dimension after the last level"),
            Quantity("max_reduced_gradient_rel", max(reduced), "1", "max_k ||Z_{k-1}' grad L_k(x*)|| (relative)"),
            Quantity("literal_assumption", 1.0 if first_null == 0 else 0.0, "1",
                     "1 iff level 1 alone already has a unique solution over S_0"),
        ]
        for k, dim in enumerate(layer_dims):
            quantities.append(Quantity(f"nullspace_dim_after_level_{k + 1}", float(dim), "1",
                                       f"after {input.levels[k][0]}"))
        if layer_dims and layer_dims[-1] != nullity:
            records.append(common.own_record("null space: layer vs stacked rank", "cross-check", accurate=False,
                                             residuals={"layer": float(layer_dims[-1]), "stacked": float(nullity)}))

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import rank, recheck_violation

            return recheck_violation(lambda: (N - rank(stack), 0), sense="==")()

        decision = decide(measured=float(nullity), bound=0.0, sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                          assumptions=assumptions, solutions=records, recheck=recheck)
        return Evidence(decision, 0.0, float(nullity), tuple(quantities), tuple(assumptions), tuple(records))


@certificates.register
class Continuity(_T6Base):
    id = "T6.continuity"
    source = "eq:hierarchical_continuity, thm:hierarchical_optimization"
    for_all = True
    statement = "||x*(t) - x*(t + delta)|| = O(delta) + O(||grad L_i(x*(t))||) for temporal perturbations."
    reading = ("The levels at t + delta are (A_k + delta dA_k, b_k + delta db_k); x*(delta) is the lexicographic "
               "solution (onnverify.build_hierarchy). With user constants (K1, K2): measured max_j ||x*(delta_j) - "
               "x*(0)|| / (K1 delta_j + K2 g) <= 1 over delta_j = delta 10^-j, j = 0..4, g = max_k ||grad L_k(x*(0))||. "
               "Without them the O() constants are undefined, and the certificate checks that the difference "
               "quotient q(delta) = ||x*(delta) - x*(0)||/delta stays bounded as delta -> 0: q(delta_min) / "
               "q(delta_max) <= 10 (one decade of growth over four decades of delta), which gives O(delta) and "
               "so the claim whatever g is. A jump at a rank change of a level makes q grow like 1/delta: REFUTED "
               "when g = 0; when g > 0 the O(g) term allows a bounded jump for a large enough K2, and the verdict "
               "is INCONCLUSIVE naming the missing constant. Refutations are confirmed by exact rational solves.")
    assumption_statements = ("a perturbation (dA_k, db_k) is given",)

    def canonical_input(self) -> HierarchyInput:
        return rank_change_hierarchy()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, HierarchyInput):
            raise ClaimInputError(f"input: expected a HierarchyInput, got {type(input).__name__}", field="input")
        assumptions = [Assumption("perturbation_given", "a data perturbation (dA_k, db_k) per level",
                                  input.perturbation is not None, "", None)]
        if input.perturbation is None:
            return Evidence(decide(measured=None, bound=1.0, sense="<=", band=0.0, rigor=Rigor.EMPIRICAL,
                                   assumptions=assumptions), None, None, (), tuple(assumptions))
        common.check_size(input.n_vars, "levels")
        base, rec0 = _solve_hierarchy(input, backend=backend, tolerance=tolerance, label="x*(t)")
        records = [rec0]
        x0 = np.asarray(base.x)
        g = max(float(np.linalg.norm(A.T @ (A @ x0 - b))) for _, A, b in input.levels)
        deltas = [input.delta * 10.0**-j for j in range(5)]
        diffs = []
        for dlt in deltas:
            res, rec = _solve_hierarchy(input.perturbed(dlt), backend=backend, tolerance=tolerance,
                                        label=f"x*(t + {dlt:.0e})")
            records.append(rec)
            diffs.append(float(np.linalg.norm(np.asarray(res.x) - x0)))
        q = [d / dl for d, dl in zip(diffs, deltas)]
        tol = tolerance_value(tolerance)
        g_zero = g <= 10 * tol * max(1.0, max(float(np.linalg.norm(A.T @ b)) for _, A, b in input.levels))
        quantities = [
            Quantity("max_level_gradient", g, "1", "g = max_k ||grad L_k(x*(t))||"),
            Quantity("jump_at_smallest_delta", diffs[-1], "1", "||x*(t + delta_min) - x*(t)||"),
            Quantity("quotient_at_largest_delta", q[0], "1", "||dx|| / delta at delta_max"),
            Quantity("quotient_at_smallest_delta", q[-1], "1", "||dx|| / delta at delta_min"),
        ]
        artifacts = {"plots": [{"type": "series", "title": "T6.continuity: solution change vs delta", "x": deltas,
                                "ys": {"||x*(t+delta) - x*(t)||": diffs, "delta": deltas},
                                "xlabel": "delta", "ylabel": "change", "logx": True, "logy": True}]}
        if input.constants is not None:
            K1, K2 = input.constants
            ratios = [d / (K1 * dl + K2 * g) if K1 * dl + K2 * g > 0 else math.inf for d, dl in zip(diffs, deltas)]
            measured, bound, sense = max(ratios), 1.0, "<="
            j_worst = int(np.argmax(ratios))
        else:
            measured = q[-1] / q[0] if q[0] > 0 else (0.0 if q[-1] == 0 else math.inf)
            bound, sense = 10.0, "<="
            j_worst = len(deltas) - 1
        quantities.append(Quantity("measured", measured, "1", "see the reading"))
        band = band_for(tolerance, bound)
        if input.constants is None and not g_zero and not measured <= bound + band:
            # A jump is allowed by the O(||grad L_i||) term for a large enough K2: undecidable.
            assumptions.append(Assumption(
                "constant_K2_given", "the O(||grad L_i||) constant K2 is supplied (the paper leaves it undefined)",
                None, f"g = {g:.3g} > 0, the solution jumps, and no constants were given", None))

        def recheck() -> tuple[bool | None, Rigor]:
            from certificates.exact import recheck_violation, to_fraction, to_fractions

            def dist_sq(dlt: float) -> Any:
                x0e, _ = exact_lexicographic(input)
                x1e, _ = exact_lexicographic(input.perturbed(dlt))
                d = x1e - x0e
                return common.frac_dot(d, d)

            def compute() -> tuple[Any, Any]:
                if input.constants is not None:
                    K1, K2 = input.constants
                    dl = deltas[j_worst]
                    # ||dx||^2 <= (K1 dl + K2 g)^2 with g from floats: bound it above by g (1 + 1e-12)
                    rhs = (to_fraction(K1) * to_fraction(dl) + to_fraction(K2) * to_fraction(g * (1 + 1e-12))) ** 2
                    return dist_sq(dl), rhs
                d_min, d_max = to_fraction(deltas[-1]), to_fraction(deltas[0])
                return dist_sq(deltas[-1]) * d_max**2, to_fraction(bound) ** 2 * dist_sq(deltas[0]) * d_min**2

            return recheck_violation(compute, sense="<=")()

        decision = decide(measured=measured, bound=bound, sense=sense, band=band, rigor=Rigor.EMPIRICAL,
                          assumptions=assumptions, solutions=records, recheck=recheck)
        return Evidence(decision, bound, measured, tuple(quantities), tuple(assumptions), tuple(records), artifacts)
