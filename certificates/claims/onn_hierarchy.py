"""Theorem 6 (thm:hierarchical_optimization, def:pareto_hierarchy, eq:hierarchical_continuity,
eq:onn_hierarchical).

Theorem 6 on least-squares levels ``L_k = 1/2 ||A_k x - b_k||^2`` over ``S_0 = {E x = e}``: the
directions left after level ``k`` are ``ker E ∩ ker A_1 ∩ ... ∩ ker A_k`` (each level's optimal
residual ``A_k x`` is unique), so the lexicographic solution is unique iff that intersection is
``{0}``. Levels are solved by onnverify.build_hierarchy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

import certificates
from certificates.claim import Claim, Evidence, band_for, tolerance_value
from certificates.core import Assumption, Quantity, Rigor, SolveRecord, decide
from certificates.errors import ClaimInputError
from certificates.claims import _onn_common as common
from certificates.claims._onn_exact import _exact_lstsq

__all__ = ["HierarchyInput", "exact_lexicographic", "rank_change_hierarchy"]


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
