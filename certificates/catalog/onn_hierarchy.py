"""Theorem 6 (thm:hierarchical_optimization, def:pareto_hierarchy, eq:hierarchical_continuity,
eq:onn_hierarchical).

Theorem 6 on least-squares levels ``L_k = 1/2 ||A_k x - b_k||^2`` over ``S_0 = {E x = e}``: the
directions left after level ``k`` are ``ker E ∩ ker A_1 ∩ ... ∩ ker A_k`` (each level's optimal
residual ``A_k x`` is unique), so the lexicographic solution is unique iff that intersection is
``{0}``. Levels are solved by onnverify.build_hierarchy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

import certificates
from certificates.registry import Claim, Evidence, band_for, tolerance_value
from certificates.core import (
    Assumption,
    Decision,
    FreeConstant,
    LiteralAssumption,
    Quantity,
    RecheckResult,
    Rigor,
    SolveRecord,
    Verdict,
    decide,
)
from certificates.errors import ClaimInputError
from certificates.catalog import _onn_common as common
from certificates.catalog._onn_exact import _exact_lstsq

__all__ = ["HierarchyInput", "exact_lexicographic", "level1_derivative", "level_uniqueness", "literal_hierarchy",
           "rank_change_hierarchy"]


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
        return _levels_strategy(full_first=True)

    def from_program(self, *, levels: Any, constraints: Any = None, perturbation: Any = None,
                     delta: float = 0.1, constants: Any = None, name: str = "user hierarchy") -> HierarchyInput:
        """A user's own hierarchy: ``levels`` = ``[(name, A_k, b_k), ...]`` in priority order
        (``L_k = 1/2 ||A_k x - b_k||^2``), base constraints ``constraints = (E, e)`` (``S_0``),
        and for T6.continuity ``perturbation = [(dA_k, db_k), ...]`` with the largest step
        ``delta`` and optionally the O() constants ``constants = (K1, K2)``. Every field is
        validated (:class:`ClaimInputError` names it); the result encodes to JSON and replays."""
        return HierarchyInput(tuple(tuple(lv) for lv in levels),
                              None if constraints is None else tuple(constraints),
                              None if perturbation is None else tuple(tuple(p) for p in perturbation),
                              delta=delta, constants=None if constants is None else tuple(constants), name=name)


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


# ---------------------------------------------------------------------------- literal assumptions

#: thm:hierarchical_optimization, as stated (every T6 certificate checks both).
T6_LITERAL = (
    LiteralAssumption("unique_level_solutions", "Each level problem has a unique solution",
                      "thm:hierarchical_optimization"),
    LiteralAssumption("smooth_bounded_gradients", "the objective functions L_i are continuously differentiable "
                      "with bounded gradients", "thm:hierarchical_optimization"),
)


def level_uniqueness(inp: HierarchyInput) -> tuple[bool | None, str, list[int]]:
    """Whether every level problem ``min_{x in S_{k-1}} L_k`` has a unique solution.

    For a least-squares level the solution set over ``S_{k-1} = x_p + range(Z_{k-1})`` is
    ``x_k + range(Z_{k-1} ker(A_k Z_{k-1}))``, so level ``k`` is unique iff ``A_k Z_{k-1}`` has full
    column rank. Returns ``(holds, witness, dims)``: ``holds`` is ``None`` when a rank decision is
    not clear; ``dims[k]`` is the dimension of level ``k+1``'s solution set (0: unique).
    """
    N = inp.n_vars
    if inp.constraints is not None and inp.constraints[0].shape[0]:
        Z, info = common.orthonormal_null_basis(inp.constraints[0], N)
        if not info["clear"]:
            return None, "rank of E not clear", []
    else:
        Z = np.eye(N)
    dims: list[int] = []
    for _, A, _ in inp.levels:
        if Z.shape[1] == 0:
            dims.append(0)
            continue
        R = A @ Z
        info = common.numerical_rank(R)
        if not info["clear"]:
            return None, f"rank of A_{len(dims) + 1} Z not clear (sigma near the cut {info['tol']:.3g})", dims
        dims.append(Z.shape[1] - info["rank"])
        _, _, Vt = np.linalg.svd(R, full_matrices=True)
        Z = Z @ Vt[info["rank"]:].T
    bad = [k + 1 for k, d in enumerate(dims) if d > 0]
    if bad:
        k = bad[0]
        return False, (f"level {k} ({inp.levels[k - 1][0]}) has a {dims[k - 1]}-dimensional set of minimizers "
                       f"over S_{k - 1}"), dims
    return True, "every level's minimizer over S_{k-1} is unique (A_k Z_{k-1} has full column rank)", dims


def _uniqueness_assumption(inputs: Sequence[tuple[str, HierarchyInput]], reading_id: str) -> Assumption:
    """``unique_level_solutions`` on the data at t (and at each t + delta_j for T6.continuity)."""
    undecided = None
    for label, inp in inputs:
        holds, witness, _ = level_uniqueness(inp)
        if holds is False:
            return Assumption("unique_level_solutions", T6_LITERAL[0].statement, False,
                              f"{label}: {witness}; the relaxed reading {reading_id} checks such inputs", None,
                              source=T6_LITERAL[0].source)
        if holds is None:
            undecided = f"{label}: {witness}"
    if undecided is not None:
        return Assumption("unique_level_solutions", T6_LITERAL[0].statement, None, undecided, None,
                          source=T6_LITERAL[0].source)
    where = ", ".join(label for label, _ in inputs)
    return Assumption("unique_level_solutions", T6_LITERAL[0].statement, True,
                      f"{where}: every level has a unique minimizer over S_(k-1)", None, source=T6_LITERAL[0].source)


def _gradient_assumption(inp: HierarchyInput, radius: float) -> Assumption:
    """``smooth_bounded_gradients`` for least-squares levels: C^infinity, and the gradient
    ``A'(Ax - b)`` is bounded on every bounded set (on all of R^n it is unbounded unless A = 0,
    which no level with a unique minimizer allows; the proof's compactness argument works on a
    bounded set, so the bound is read there: the ball holding every solution computed)."""
    sup = max(float(np.linalg.norm(A.T @ A, 2)) * radius + float(np.linalg.norm(A.T @ b)) for _, A, b in inp.levels)
    return Assumption("smooth_bounded_gradients", T6_LITERAL[1].statement, True,
                      f"least-squares levels are C^inf; sup ||grad L_k|| <= {sup:.6g} on the ball ||x|| <= "
                      f"{radius:.6g} holding every solution computed (read on bounded sets, as the proof's "
                      "compactness argument does)", None, source=T6_LITERAL[1].source)


def _base_assumption(inp: HierarchyInput, tol: float) -> Assumption | None:
    if inp.constraints is None:
        return None
    E, e = inp.constraints
    xe = np.linalg.lstsq(E, e, rcond=None)[0]
    gap = float(np.linalg.norm(E @ xe - e))
    return Assumption("base_nonempty", "S_0 = C = {E x = e} is not empty (def:pareto_hierarchy)",
                      gap <= 10 * tol * max(1.0, float(np.linalg.norm(e))), f"||E x_ls - e|| = {gap:.3g}", -gap,
                      source="def:pareto_hierarchy")


def _unmet_evidence(assumptions: list[Assumption], bound: float | None, rigor: Rigor = Rigor.NUMERICAL) -> Evidence:
    return Evidence(decide(measured=None, bound=bound, sense="==", band=0.5, rigor=rigor, assumptions=assumptions),
                    bound, None, (), tuple(assumptions))


def _lexicographic_uniqueness(input: HierarchyInput, assumptions: list[Assumption], *, backend: str,
                              tolerance: Any, decide_on: list[Assumption]) -> Evidence:
    """The lexicographic solve, the per-level KKT and the null space left after the last level."""
    N = input.n_vars
    tol = tolerance_value(tolerance)
    result, record = _solve_hierarchy(input, backend=backend, tolerance=tolerance, label="lexicographic solve")
    records = [record]
    stack = _stack(input)
    info = common.numerical_rank(stack)
    records.append(common.rank_record("rank of [E; A_1; ...; A_k]", info))
    nullity = N - info["rank"]
    layer_dims = list(result.details.get("nullspace_dims", []))
    x = np.asarray(result.details.get("z", result.x))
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
    _, _, dims = level_uniqueness(input)
    quantities = [
        Quantity("final_nullspace_dim", float(nullity), "1", "dim(ker E ∩ ker A_1 ∩ ... ∩ ker A_k)"),
        Quantity("layer_final_nullspace_dim", float(layer_dims[-1]) if layer_dims else None, "1",
                 "the layer's null-space dimension after the last level"),
        Quantity("max_reduced_gradient_rel", max(reduced), "1", "max_k ||Z_{k-1}' grad L_k(x*)|| (relative)"),
        Quantity("level1_solution_set_dim", float(dims[0]) if dims else None, "1",
                 "dimension of level 1's set of minimizers over S_0 (0: unique, the literal assumption)"),
    ]
    for k, dim in enumerate(layer_dims):
        quantities.append(Quantity(f"nullspace_dim_after_level_{k + 1}", float(dim), "1", f"after {input.levels[k][0]}"))
    if layer_dims and layer_dims[-1] != nullity:
        records.append(common.own_record("null space: layer vs stacked rank", "cross-check", accurate=False,
                                         residuals={"layer": float(layer_dims[-1]), "stacked": float(nullity)}))

    exact: dict[str, int] = {}

    def recheck() -> RecheckResult:
        from certificates.exact import rank, recheck_violation

        if not common.exact_allowed(max(stack.shape)):
            return (None, Rigor.EXACT, f"no exact recheck: [E; A_1; ...; A_k] is {stack.shape[0]} x {N}, over the "
                    f"exact budget of {common.EXACT_MAX}")

        def compute() -> tuple[int, int]:
            exact["nullity"] = N - rank(stack)
            return exact["nullity"], 0

        # carried out: an exact step that fails decided nothing and does not confirm (False)
        return common.carried_out(recheck_violation(compute, sense="==")())

    decision = decide(measured=float(nullity), bound=0.0, sense="==", band=0.5, rigor=Rigor.NUMERICAL,
                      assumptions=decide_on, solutions=records, recheck=recheck)
    measured = float(nullity)
    if "nullity" in exact:
        # the exact rank decided: its nullity is the measured value (the float rank's tolerance can
        # count a tiny but nonzero row as zero, e.g. a subnormal entry)
        quantities.append(Quantity("exact_final_nullspace_dim", float(exact["nullity"]), "1",
                                   "N - rank of [E; A_1; ...; A_k] in exact rational arithmetic"))
        if exact["nullity"] != nullity:
            e = exact["nullity"]
            measured = float(e)
            float_words = f"the float rank said {nullity}: its tolerance counts a tiny nonzero row as zero"
            if e:  # the recheck confirmed: REFUTED at rigor exact, slack -|e - 0|
                decision = Decision(decision.verdict, decision.rigor, -measured,
                                    f"nullity {e} != 0 in exact rational arithmetic ({float_words})")
            else:  # unique for the data, but the layer solved with the float rank's null space
                decision = Decision(decision.verdict, decision.rigor, 0.0,
                                    f"{decision.reason}: the exact nullity is {e} ({float_words})")
    return Evidence(decision, 0.0, measured, tuple(quantities), tuple(assumptions), tuple(records))


def literal_hierarchy() -> HierarchyInput:
    """Three unknowns on the plane ``S_0 = {x_1 + x_2 + x_3 = 1}``; level 1 ``A_1 = [[1, 0, 0], [0, 1, -1]]``
    has full column rank on the plane's directions (a unique minimizer: the literal assumption of
    thm:hierarchical_optimization), level 2 pulls towards ``(1, 2, 3)``; every level is perturbed."""
    A1, b1 = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -1.0]]), np.array([0.5, 0.25])
    A2, b2 = np.eye(3), np.array([1.0, 2.0, 3.0])
    pert = ((np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.5]]), np.array([1.0, -1.0])),
            (np.array([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -0.5]]), np.array([0.0, 1.0, 0.0])))
    return HierarchyInput((("task", A1, b1), ("regularizer", A2, b2)), (np.array([[1.0, 1.0, 1.0]]), np.array([1.0])),
                          pert, name="T6 literal hierarchy")


@certificates.register
class Hierarchy(_T6Base):
    """T6.hierarchy, the paper's statement under its literal assumptions.

    Input: a :class:`HierarchyInput` (a user's own levels ``(name, A_k, b_k)`` and base
    constraints ``(E, e)``: ``certificates.claim("T6.hierarchy").from_program(levels=..., constraints=...)``),
    or ``from_user(scene=...)`` for the paper's hierarchy of a scene (eq:onn_hierarchical).
    """

    id = "T6.hierarchy"
    for_all = True
    literal_assumptions = T6_LITERAL
    search_space = ("1 to 3 least-squares levels on 2 to 4 unknowns with entries in [-2, 2], level 1 drawn with "
                    "as many rows as unknowns half of the time (so that it meets the literal assumption)")
    statement = "The hierarchical (lexicographic) solution x* in S_k exists and is unique."
    reading = ("Under the paper's literal assumption each level problem min_{x in S_(k-1)} L_k has a unique solution "
               "(for least-squares levels: A_k Z_(k-1) has full column rank; it suffices that level 1 is unique, as "
               "S_1 is then a point). On such an input: measured dim(ker E ∩ ker A_1 ∩ ... ∩ ker A_k) == 0, with "
               "per-level KKT checked at the layer's solution. Where a level has several minimizers the literal "
               "assumption fails (ASSUMPTIONS_UNMET); the relaxed reading T6.hierarchy.attained ('each level "
               "attains its minimum') checks those inputs.")
    assumption_statements = ("each level problem has a unique solution", "L_i C^1 with bounded gradients",
                             "S_0 = {E x = e} is not empty")

    def canonical_input(self) -> HierarchyInput:
        # The paper's own hierarchy of a scene (eq:onn_hierarchical, from_user) fails the literal
        # assumption (its level 1, the consensus energy, leaves the connection block free), so the
        # canonical input is a hierarchy that meets it: level 1 unique over the plane S_0, level 2
        # would pick another point (so the order of the levels matters).
        return literal_hierarchy()

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, HierarchyInput):
            raise ClaimInputError(f"input: expected a HierarchyInput, got {type(input).__name__}", field="input")
        common.check_size(input.n_vars, "levels")
        tol = tolerance_value(tolerance)
        base = _base_assumption(input, tol)
        unique = _uniqueness_assumption([("t", input)], "T6.hierarchy.attained")
        x_ls = np.linalg.lstsq(_stack(input), np.concatenate(
            ([] if input.constraints is None else [input.constraints[1]]) + [b for _, _, b in input.levels]),
            rcond=None)[0]
        grads = _gradient_assumption(input, max(1.0, float(np.linalg.norm(x_ls))))
        assumptions = [a for a in (unique, grads, base) if a is not None]
        if any(a.holds is False for a in assumptions):
            return _unmet_evidence(assumptions, 0.0)
        return _lexicographic_uniqueness(input, assumptions, backend=backend, tolerance=tolerance,
                                         decide_on=assumptions)


@certificates.register
class HierarchyAttained(Hierarchy):
    """T6.hierarchy.attained: the uniqueness statement when a level may have several minimizers."""

    id = "T6.hierarchy.attained"
    reading_of = "T6.hierarchy"
    relaxes = ("unique_level_solutions",)
    relaxation = ("'each level problem has a unique solution' is replaced by 'each level attains its minimum' "
                  "(always true for least-squares levels over a non-empty S_0): taken literally the assumption "
                  "makes level 1 decide x* alone and every level below vacuous; the relaxed statement asks "
                  "whether the last level leaves a unique point")
    search_space = "1 to 3 random least-squares levels on 2 to 4 unknowns with entries in [-2, 2]"
    statement = ("(reading of T6.hierarchy) With levels that attain their minima, not necessarily uniquely, the "
                 "lexicographic solution x* in S_k exists and is unique.")
    reading = ("Existence always holds for least-squares levels over a consistent S_0. Uniqueness: measured "
               "dim(ker E ∩ ker A_1 ∩ ... ∩ ker A_k) == 0 (the directions left after the last level; numerical rank "
               "with a clear gap, exact rank for a refutation), cross-checked with the layer's per-level null-space "
               "dimensions; per-level optimality Z_(k-1)' grad L_k(x*) = 0 at the layer's solution. The literal "
               "unique_level_solutions is reported, not required; a REFUTED here never refutes T6.hierarchy.")

    def canonical_input(self) -> HierarchyInput:
        # Level 1 constrains one combination of three unknowns, level 2 one more: a line of
        # lexicographic solutions is left (the paper's uniqueness fails without its assumption).
        return HierarchyInput((("L1", np.array([[1.0, 1.0, 0.0]]), np.array([1.0])),
                               ("L2", np.array([[0.0, 1.0, -1.0]]), np.array([0.5]))), name="T6 line left")

    def strategy(self) -> Any:
        return _levels_strategy(full_first=False)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        if not isinstance(input, HierarchyInput):
            raise ClaimInputError(f"input: expected a HierarchyInput, got {type(input).__name__}", field="input")
        common.check_size(input.n_vars, "levels")
        tol = tolerance_value(tolerance)
        base = _base_assumption(input, tol)
        unique = _uniqueness_assumption([("t", input)], self.id)
        if unique.holds is False:
            unique = Assumption(unique.name, unique.statement, False, unique.witness.split(";")[0] +
                                " (relaxed by this reading: reported, not required)", None, source=unique.source)
        attained = Assumption("levels_attain_minimum", "each level attains its minimum over S_(k-1) (least squares "
                              "over a non-empty affine set always does)", True, "least-squares levels", None,
                              literal=False)
        grads = _gradient_assumption(input, 1.0)
        assumptions = [a for a in (unique, grads, attained, base) if a is not None]
        decide_on = [a for a in assumptions if a.name not in self.relaxes]
        if any(a.holds is False for a in decide_on):
            return _unmet_evidence(assumptions, 0.0)
        return _lexicographic_uniqueness(input, assumptions, backend=backend, tolerance=tolerance,
                                         decide_on=decide_on)


def _continuity_core(input: HierarchyInput, assumptions: list[Assumption], decide_on: list[Assumption], *,
                     backend: str, tolerance: Any, user_constants_decide: bool, add_k2: bool = True) -> Evidence:
    """The solution change at delta_j = delta 10^-j, j = 0..4, and the decision (see the readings)."""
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
        Quantity("K1_needed_on_samples", max(q), "1", "max_j ||dx_j|| / delta_j: the smallest K1 (K2 = 0) that bounds "
                 "every sampled change"),
    ]
    artifacts = {"plots": [{"type": "series", "title": "T6.continuity: solution change vs delta", "x": deltas,
                            "ys": {"||x*(t+delta) - x*(t)||": diffs, "delta": deltas},
                            "xlabel": "delta", "ylabel": "change", "logx": True, "logy": True}]}
    k1_needed = max(q)
    constants = [FreeConstant("K1", "quantified", None, "1", "K1 >= 0: the O(delta) constant, existential (the "
                              "statement asks for some K1)", f"the sampled changes are bounded by K1 delta for "
                              f"K1 >= {k1_needed:.6g} (K2 = 0)", k1_needed),
                 FreeConstant("K2", "quantified", None, "1", "K2 >= 0: the O(||grad L_i||) constant, existential",
                              f"g = {g:.3g}: " + ("the K2 term vanishes" if g_zero else
                                                  "any jump is bounded by K2 g for a large enough K2"), None)]
    if input.constants is not None:
        K1, K2 = input.constants
        constants = [FreeConstant("K1", "user", K1, "1", "K1 >= 0", f"K1 >= {k1_needed:.6g} suffices with K2 = 0",
                                  k1_needed), FreeConstant("K2", "user", K2, "1", "K2 >= 0")]
    use_constants = input.constants is not None and user_constants_decide
    if use_constants:
        K1, K2 = input.constants
        ratios = [d / (K1 * dl + K2 * g) if K1 * dl + K2 * g > 0 else math.inf for d, dl in zip(diffs, deltas)]
        measured, bound = max(ratios), 1.0
        j_worst = int(np.argmax(ratios))
    else:
        measured = q[-1] / q[0] if q[0] > 0 else (0.0 if q[-1] == 0 else math.inf)
        bound = 10.0
        j_worst = len(deltas) - 1
    quantities.append(Quantity("measured", measured, "1", "see the reading"))
    band = band_for(tolerance, bound)
    if add_k2 and not use_constants and not g_zero and not measured <= bound + band:
        decide_on = decide_on + [Assumption(
            "constant_K2_given", "the O(||grad L_i||) constant K2 is supplied (the paper leaves it undefined)",
            None, f"g = {g:.3g} > 0, the solution jumps, and no constants were given", None, literal=False)]
        assumptions = assumptions + [decide_on[-1]]

    def recheck() -> tuple[bool | None, Rigor]:
        from certificates.exact import recheck_violation, to_fraction

        if not common.exact_allowed(input.n_vars):
            return None, Rigor.EXACT  # over the exact budget (exact_lexicographic): no recheck at this size

        def dist_sq(dlt: float) -> Any:
            x0e, _ = exact_lexicographic(input)
            x1e, _ = exact_lexicographic(input.perturbed(dlt))
            d = x1e - x0e
            return common.frac_dot(d, d)

        def compute() -> tuple[Any, Any]:
            if use_constants:
                K1, K2 = input.constants
                dl = deltas[j_worst]
                # ||dx||^2 <= (K1 dl + K2 g)^2 with g recomputed exactly: g^2 = max_k ||A_k'(A_k x*(0) - b_k)||^2
                # over Q, and g replaced by a rational upper bound of its square root (so a confirmed
                # violation is one against a bound at least as large as the true one).
                return dist_sq(dl), (to_fraction(K1) * to_fraction(dl) + to_fraction(K2) * _exact_g_upper(input)) ** 2
            d_min, d_max = to_fraction(deltas[-1]), to_fraction(deltas[0])
            return dist_sq(deltas[-1]) * d_max**2, to_fraction(bound) ** 2 * dist_sq(deltas[0]) * d_min**2

        # carried out: an exact step that fails decided nothing and does not confirm (False)
        return common.carried_out(recheck_violation(compute, sense="<=")())

    decision = decide(measured=measured, bound=bound, sense="<=", band=band, rigor=Rigor.EMPIRICAL,
                      assumptions=decide_on, solutions=records, recheck=recheck,
                      no_recheck=f"no exact recheck: {input.n_vars} unknowns, over the exact budget of "
                                 f"{common.EXACT_MAX}")
    return Evidence(decision, bound, measured, tuple(quantities), tuple(assumptions), tuple(records), artifacts,
                    constants=tuple(constants))


def level1_derivative(input: HierarchyInput) -> tuple[np.ndarray, np.ndarray, float]:
    """``x*(0)``, ``dx*/d delta`` at 0 and ``sigma_min(A_1 Z_0)`` when level 1 has a unique minimizer
    over ``S_0 = x_p + range(Z_0)``: ``x*(delta) = x_p + Z_0 u(delta)`` with the normal equations
    ``N u = r``, ``N = R'R``, ``r = R'beta``, ``R = (A_1 + delta dA_1) Z_0``, ``beta = b_1 + delta db_1 -
    (A_1 + delta dA_1) x_p``; differentiating, ``N u' = R_d' beta + R'(db_1 - dA_1 x_p) - (R_d'R + R'R_d) u``
    with ``R_d = dA_1 Z_0`` (the implicit function theorem on the level-1 KKT system)."""
    N_vars = input.n_vars
    if input.constraints is not None and input.constraints[0].shape[0]:
        E, e = input.constraints
        x_p = np.linalg.lstsq(E, e, rcond=None)[0]
        Z, _ = common.orthonormal_null_basis(E, N_vars)
    else:
        x_p, Z = np.zeros(N_vars), np.eye(N_vars)
    _, A, b = input.levels[0]
    dA, db = input.perturbation[0]
    R, Rd = A @ Z, dA @ Z
    beta = b - A @ x_p
    Nm = R.T @ R
    u = np.linalg.solve(Nm, R.T @ beta)
    du = np.linalg.solve(Nm, Rd.T @ beta + R.T @ (db - dA @ x_p) - (Rd.T @ R + R.T @ Rd) @ u)
    sigma = float(np.linalg.svd(R, compute_uv=False)[-1]) if R.size else math.inf
    return x_p + Z @ u, Z @ du, sigma


class _ContinuityBase(_T6Base):
    source = "eq:hierarchical_continuity, thm:hierarchical_optimization"
    for_all = True
    literal_assumptions = T6_LITERAL
    statement = "||x*(t) - x*(t + delta)|| = O(delta) + O(||grad L_i(x*(t))||) for temporal perturbations."
    assumption_statements = ("each level problem has a unique solution (at t and t + delta)",
                             "L_i C^1 with bounded gradients", "a perturbation (dA_k, db_k) is given")

    def _assumptions(self, input: HierarchyInput, reading_id: str) -> list[Assumption]:
        labels = [("t", input)] + [(f"t + {input.delta * 10.0**-j:.0e}", input.perturbed(input.delta * 10.0**-j))
                                   for j in range(5)]
        unique = _uniqueness_assumption(labels, reading_id)
        x_ls = [np.linalg.lstsq(_stack(inp), np.concatenate(
            ([] if inp.constraints is None else [inp.constraints[1]]) + [b for _, _, b in inp.levels]),
            rcond=None)[0] for _, inp in labels]
        grads = _gradient_assumption(input, max(1.0, max(float(np.linalg.norm(x)) for x in x_ls)))
        return [unique, grads]



def _perturbed_input(input: Any) -> tuple[Assumption, Evidence | None]:
    """The continuity claims' common start: the input type, the (non-literal) assumption that a
    perturbation is given, and the early INCONCLUSIVE (every literal assumption reported
    unchecked) when it is not."""
    if not isinstance(input, HierarchyInput):
        raise ClaimInputError(f"input: expected a HierarchyInput, got {type(input).__name__}", field="input")
    given = Assumption("perturbation_given", "a data perturbation (dA_k, db_k) per level",
                       input.perturbation is not None, "", None, literal=False)
    if input.perturbation is None:
        assumptions = [Assumption(a.name, a.statement, None, "not checked: no perturbation", source=a.source)
                       for a in T6_LITERAL] + [given]
        return given, Evidence(decide(measured=None, bound=1.0, sense="<=", band=0.0, rigor=Rigor.EMPIRICAL,
                                      assumptions=assumptions), None, None, (), tuple(assumptions))
    common.check_size(input.n_vars, "levels")
    return given, None

@certificates.register
class Continuity(_ContinuityBase):
    """T6.continuity, eq:hierarchical_continuity under the paper's literal assumptions.

    Input: a :class:`HierarchyInput` with a perturbation ``(dA_k, db_k)`` per level (a user's own
    levels: ``certificates.claim("T6.continuity").from_program(levels=..., perturbation=...)``).
    """

    id = "T6.continuity"
    search_space = ("1 to 3 least-squares levels on 2 to 4 unknowns with entries in [-2, 2] and a random "
                    "perturbation of every level, level 1 with as many rows as unknowns half of the time")
    reading = ("Under the literal assumption (each level problem has a unique solution, at t and at every t + delta_j "
               "checked) x*(t + delta) is the unique level-1 minimizer, a smooth function of delta, and O(delta) "
               "holds by the implicit function theorem. The levels at t + delta are (A_k + delta dA_k, b_k + delta "
               "db_k), delta_j = delta 10^-j, j = 0..4. The O() constants K1, K2 are existential: reported as "
               "quantified (the smallest K1 bounding every sampled change), and user constants that fail reject "
               "the constants, not the statement (INCONCLUSIVE). The certificate checks that the difference "
               "quotient q(delta) = ||x*(delta) - x*(0)||/delta stays bounded as delta -> 0: q(delta_min)/q(delta_max) "
               "<= 10. Inputs where a level has several minimizers (a rank change) fail the literal assumption "
               "(ASSUMPTIONS_UNMET) and belong to the reading T6.continuity.rank_change.")

    def canonical_input(self) -> HierarchyInput:
        # A hierarchy that meets the literal assumption, with level 1's data perturbed (so the
        # solution moves: ||x*'(0)|| > 0) and level 2's as well (which must not matter).
        return literal_hierarchy()

    def strategy(self) -> Any:
        return _levels_strategy(full_first=True)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        given, early = _perturbed_input(input)
        if early is not None:
            return early
        assumptions = self._assumptions(input, "T6.continuity.rank_change") + [given]
        if any(a.holds is False for a in assumptions):
            return _unmet_evidence(assumptions, 10.0, Rigor.EMPIRICAL)
        evidence = _continuity_core(input, assumptions, assumptions, backend=backend, tolerance=tolerance,
                                    user_constants_decide=False, add_k2=False)
        return _literal_continuity_decision(evidence, input, tolerance)


def _literal_continuity_decision(evidence: Evidence, input: HierarchyInput, tolerance: Any) -> Evidence:
    """Under the literal assumption x*(delta) is the unique level-1 minimizer, smooth in delta: the
    claim holds with K1 -> ||x*'(0)||. Decided by comparing the difference quotient at the smallest
    step with the implicit-function derivative (the two are independent computations: solves of the
    perturbed hierarchy vs the differentiated normal equations). A mismatch is INCONCLUSIVE, never
    REFUTED: a refutation would need a jump, which a unique level-1 minimizer excludes."""
    import dataclasses

    if any(not r.accurate for r in evidence.solutions) or any(a.holds is not True for a in evidence.assumptions):
        return evidence
    x0, dx, sigma = level1_derivative(input)
    deriv = float(np.linalg.norm(dx))
    changes = _changes(evidence, input)
    d_min, dl_min = changes[-1]
    q_min = d_min / dl_min
    mismatch = abs(q_min - deriv) / max(1.0, deriv)
    quantities = evidence.quantities + (
        Quantity("ift_derivative_norm", deriv, "1", "||dx*/d delta|| at 0 from the differentiated level-1 normal "
                 "equations: the asymptotic K1"),
        Quantity("level1_sigma_min", sigma, "1", "sigma_min(A_1 Z_0) > 0: level 1's minimizer is unique"),
        Quantity("quotient_vs_derivative_rel", mismatch, "1", "|q(delta_min) - ||x*'(0)||| / max(1, ||x*'(0)||)"),
    )
    # The quotient's error against the derivative is O(delta_min * curvature); 1e-3 relative
    # leaves room for it at delta_min = 1e-5 delta (a first-order agreement, not a tolerance).
    ok = mismatch <= 1e-3
    constants = tuple(dataclasses.replace(c, verdict_as_function=c.verdict_as_function + (
        f"; asymptotically K1 = ||x*'(0)|| = {deriv:.6g}" if c.name == "K1" else "")) for c in evidence.constants)
    if input.constants is not None:
        K1, K2 = input.constants
        g = evidence_value(evidence, "max_level_gradient")
        worst = max(d / (K1 * dl + K2 * g) if K1 * dl + K2 * g > 0 else math.inf for d, dl in changes)
        if worst > 1.0 + band_for(tolerance, 1.0):
            decision = Decision(Verdict.INCONCLUSIVE, Rigor.EMPIRICAL, 1.0 - worst,
                                f"the supplied (K1, K2) = ({K1:g}, {K2:g}) do not bound the sampled changes "
                                f"(max ratio {worst:.6g} > 1): this rejects the constants, not O(delta) (the "
                                f"statement asks for some K1, K2; K1 = {evidence_value(evidence, 'K1_needed_on_samples'):.6g} "
                                "bounds every sampled change); T6.continuity.rank_change judges a bound with given "
                                "constants")
            return dataclasses.replace(evidence, decision=decision, quantities=quantities, constants=constants)
    if ok:
        decision = Decision(Verdict.HOLDS, Rigor.EMPIRICAL, 1e-3 - mismatch,
                            f"level 1's minimizer is unique (sigma_min(A_1 Z_0) = {sigma:.3g}), so x*(delta) is smooth: "
                            f"q(delta_min) = {q_min:.6g} matches the implicit-function derivative ||x*'(0)|| = "
                            f"{deriv:.6g} (relative {mismatch:.2g}); O(delta) with K1 -> {deriv:.6g}")
    else:
        decision = Decision(Verdict.INCONCLUSIVE, Rigor.EMPIRICAL, 1e-3 - mismatch,
                            f"q(delta_min) = {q_min:.6g} does not match the implicit-function derivative "
                            f"{deriv:.6g} (relative {mismatch:.2g} > 1e-3): the sampled steps are not yet in the "
                            "first-order regime (or the solves are inaccurate); no refutation is possible under the "
                            "literal assumption")
    return dataclasses.replace(evidence, decision=decision, measured=mismatch, bound=1e-3, quantities=quantities,
                               constants=constants)


def _exact_g_upper(input: HierarchyInput) -> Any:
    """A rational upper bound of g = max_k ||grad L_k(x*(t))||, x*(t) the exact lexicographic point."""
    from fractions import Fraction

    from certificates.exact import to_fractions

    x0, _ = exact_lexicographic(input)
    g_sq = Fraction(0)
    for _, A, b in input.levels:
        Af = to_fractions(A)
        r = common.fmat_mul(Af, x0) - to_fractions(b)
        grad = common.fmat_mul(Af.T, r)
        g_sq = max(g_sq, common.frac_dot(grad, grad))
    ub = Fraction(math.sqrt(float(g_sq))) * (1 + Fraction(1, 2**40))
    while ub * ub < g_sq:
        ub *= 1 + Fraction(1, 2**20)
    return ub


def evidence_value(evidence: Evidence, name: str) -> float:
    return next(float(q.value) for q in evidence.quantities if q.name == name)


def _changes(evidence: Evidence, input: HierarchyInput) -> list[tuple[float, float]]:
    plot = evidence.artifacts["plots"][0]
    return list(zip(plot["ys"]["||x*(t+delta) - x*(t)||"], plot["x"]))


@certificates.register
class ContinuityRankChange(_ContinuityBase):
    """T6.continuity.rank_change: eq:hierarchical_continuity where a level may have several minimizers."""

    id = "T6.continuity.rank_change"
    reading_of = "T6.continuity"
    relaxes = ("unique_level_solutions",)
    relaxation = ("'each level problem has a unique solution' is replaced by 'the lexicographic solution is unique "
                  "at t and at t + delta' (each level attains its minimum, possibly on a set); a level whose rank "
                  "changes under the perturbation is then allowed, which the literal assumption excludes")
    search_space = "1 to 3 random least-squares levels on 2 to 4 unknowns with entries in [-2, 2], random perturbations"
    statement = ("(reading of T6.continuity) ||x*(t) - x*(t + delta)|| = O(delta) + O(||grad L_i(x*(t))||) when a "
                 "level may have several minimizers (so its rank may change under the perturbation).")
    reading = ("The levels at t + delta are (A_k + delta dA_k, b_k + delta db_k); x*(delta) is the lexicographic "
               "solution (onnverify.build_hierarchy). With user constants (K1, K2): measured max_j ||x*(delta_j) - "
               "x*(0)|| / (K1 delta_j + K2 g) <= 1 over delta_j = delta 10^-j, j = 0..4, g = max_k ||grad L_k(x*(0))|| "
               "(a REFUTED then rejects those constants). Without them the certificate checks that the difference "
               "quotient q(delta) = ||x*(delta) - x*(0)||/delta stays bounded as delta -> 0: q(delta_min) / "
               "q(delta_max) <= 10. A jump at a rank change of a level makes q grow like 1/delta: REFUTED when g = 0; "
               "when g > 0 the O(g) term allows a bounded jump for a large enough K2, and the verdict is "
               "INCONCLUSIVE naming the missing constant. Refutations are confirmed by exact rational solves. The "
               "literal unique_level_solutions is reported, not required; a REFUTED here never refutes T6.continuity.")

    def canonical_input(self) -> HierarchyInput:
        return rank_change_hierarchy()

    def strategy(self) -> Any:
        return _levels_strategy(full_first=False)

    def evaluate(self, input: Any, *, backend: str, tolerance: Any) -> Evidence:
        given, early = _perturbed_input(input)
        if early is not None:
            return early
        literal = self._assumptions(input, self.id)
        if literal[0].holds is False:
            literal[0] = Assumption(literal[0].name, literal[0].statement, False, literal[0].witness.split(";")[0] +
                                    " (relaxed by this reading: reported, not required)", None,
                                    source=literal[0].source)
        assumptions = literal + [given]
        decide_on = [a for a in assumptions if a.name not in self.relaxes]
        return _continuity_core(input, assumptions, decide_on, backend=backend, tolerance=tolerance,
                                user_constants_decide=True)


def _levels_strategy(*, full_first: bool) -> Any:
    """Least-squares levels on 2-4 unknowns with random perturbations; with ``full_first`` level 1
    has as many rows as unknowns half of the time (full column rank almost surely: the literal
    assumption of Theorem 6)."""
    from hypothesis import strategies as st

    num = st.floats(-2, 2, allow_nan=False, width=32)

    @st.composite
    def build(draw: Any) -> HierarchyInput:
        n = draw(st.integers(2, 4))
        k = draw(st.integers(1, 3))
        levels, pert = [], []
        for i in range(k):
            if i == 0 and full_first and draw(st.booleans()):
                r = n
            else:
                r = draw(st.integers(1, n))
            A = np.array(draw(st.lists(st.lists(num, min_size=n, max_size=n), min_size=r, max_size=r)))
            b = np.array(draw(st.lists(num, min_size=r, max_size=r)))
            levels.append((f"L{i + 1}", A, b))
            dA = np.array(draw(st.lists(st.lists(num, min_size=n, max_size=n), min_size=r, max_size=r)))
            pert.append((dA, np.array(draw(st.lists(num, min_size=r, max_size=r)))))
        return HierarchyInput(tuple(levels), None, tuple(pert))

    return build()
