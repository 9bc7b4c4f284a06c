"""Problem sets for backend comparisons, built from scene graphs (``onnverify bench``).

A problem set is a list of :class:`solvers.comparison.BenchProblem`: one ONN program on one
scene, with a reference solution from the sparse KKT factorization where the program is
equality-constrained, and our own structured solver
(``onnverify.solve(program, backend="structured")``) as a competitor judged by the same
residuals as every backend:

* ``cpl``, ``consensus``, ``ccl``, ``penalty_l1``: QPs, judged on the QP by
  :func:`solvers.compute_residuals`; every QP backend competes, plus the structured solver
  (Laplacian-based projection, gauge-anchored KKT) on the first three;
* ``penalty``: the exact l2 penalty ``min L(x) + rho ||Cx - tau||_2`` (thm:exact_penalty), a
  second-order cone program with no QP form: the structured dual root against the conic route
  through cvxpy (Clarabel), both judged by the program's own optimality residuals
  (stationarity and the subgradient condition, recomputed from the scene data);
* ``hierarchy``: the paper's lexicographic hierarchy (eq:onn_hierarchical: consensus, then
  connection, then context, with ``C x = tau`` and the anchors as base constraints), solved
  level by level with each backend solving the level QPs (dense: at most 3000 unknowns,
  so about 10^3 edges). It has no single QP: an answer is judged by its base-constraint
  violation and by the gap of every level value ``L_k(z)`` to the reference's (the closed-form
  levels at the high tier), which a lexicographic optimum matches level by level.

Scenes come from three generated graph families over a size sweep (``m`` from 10 to 10^5
edges) or from the user's own scene files:

* ``geometric``: a random geometric graph in the unit square (average degree about 6), its
  largest connected component: the spatial scene graphs of a robot's surroundings;
* ``grid``: a ``k x k`` grid, ``m = 2k(k-1)``: long cycles, large diameter;
* ``scale_free``: a Barabasi-Albert graph (3 edges per new node): hubs, where ``L1 = B1 B1'``
  fills in badly.

Every generated scene is a deterministic function of ``(kind, edges, seed)``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from onnverify.errors import InvalidValueError

__all__ = [
    "BenchSpec",
    "DEFAULT_PROGRAMS",
    "GRAPH_KINDS",
    "PROGRAMS",
    "build_benchset",
    "conic_runner",
    "generate_scene",
    "hierarchy_judge",
    "hierarchy_runner",
    "penalty_judge",
    "scene_problems",
    "structured_runner",
]

GRAPH_KINDS = ("geometric", "grid", "scale_free")
PROGRAMS = ("cpl", "consensus", "ccl", "penalty", "penalty_l1", "hierarchy")
DEFAULT_PROGRAMS = ("cpl", "consensus", "ccl", "penalty", "penalty_l1")
STRUCTURED = "structured"

# Programs whose structured method exists (README, "Programs and results"): the Laplacian-based
# projection (CPL, consensus), the gauge-anchored KKT system (CCL), the l2 penalty's dual root.
_STRUCTURED_PROGRAMS = frozenset({"cpl", "consensus", "ccl", "penalty"})

_STATE_DIM = 3


def _check_choice(value: Any, allowed: Sequence[str], field: str) -> str:
    if value not in allowed:
        import difflib

        near = difflib.get_close_matches(str(value), allowed, n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise InvalidValueError(
            f"{field}={value!r}: expected one of {list(allowed)}{hint}", field=field
        )
    return value


def _check_edges(edges: Any) -> int:
    if isinstance(edges, bool) or not isinstance(edges, (int, np.integer)) or not 10 <= edges <= 10**6:
        raise InvalidValueError(
            f"edges={edges!r}: expected an integer number of edges in [10, 1e6]", field="edges"
        )
    return int(edges)


def _geometric_edges(m: int, rng: np.random.Generator) -> np.ndarray:
    import networkx as nx

    n = max(5, m // 3)
    # E[edges] ~ n^2/2 * pi r^2 in the unit square; boundary effects lose a few, so rescale
    # the radius from the count actually obtained (twice is enough to land within ~5%).
    radius = math.sqrt(2.0 * m / (math.pi * n * n))
    for _ in range(3):
        G = nx.random_geometric_graph(n, radius, seed=int(rng.integers(2**31)))
        G = G.subgraph(max(nx.connected_components(G), key=len))
        got = G.number_of_edges()
        if abs(got - m) <= 0.05 * m:
            break
        radius *= math.sqrt(m / max(got, 1))
    index = {v: i for i, v in enumerate(sorted(G.nodes))}
    return np.array([(index[u], index[v]) for u, v in G.edges], dtype=np.int64).reshape(-1, 2)


def _grid_edges(m: int) -> np.ndarray:
    import networkx as nx

    k = max(2, round(0.5 + math.sqrt(0.25 + m / 2.0)))
    G = nx.grid_2d_graph(k, k)
    index = {v: i for i, v in enumerate(sorted(G.nodes))}
    return np.array([(index[u], index[v]) for u, v in G.edges], dtype=np.int64)


def _scale_free_edges(m: int, rng: np.random.Generator) -> np.ndarray:
    import networkx as nx

    per_node = 3
    n = max(per_node + 2, round(m / per_node) + per_node)
    G = nx.barabasi_albert_graph(n, per_node, seed=int(rng.integers(2**31)))
    return np.array(list(G.edges), dtype=np.int64)


def generate_scene(kind: str, edges: int, *, seed: int = 0, state_dim: int = _STATE_DIM):
    """A connected scene of about ``edges`` edges from graph family ``kind``.

    Data, all drawn from ``numpy.random.default_rng((seed, edges, kind index))``: edge signal
    ``x_hat ~ N(0, 1)``, edge weights ``w ~ U[0.5, 2]``, cycle targets ``tau ~ N(0, 0.1)`` on
    the fundamental cycles, states ``S_i ~ N(0, 1)`` in R^``state_dim``, random rotations
    ``T_ij`` and offsets ``r_ij ~ N(0, 0.1)`` for the connection program.

    Raises:
        InvalidValueError: ``kind`` is not one of :data:`GRAPH_KINDS` (nearest suggested) or
            ``edges`` is not an integer in [10, 1e6].
    """
    from scipy.spatial.transform import Rotation

    from onnverify.scene import Scene

    _check_choice(kind, GRAPH_KINDS, "kind")
    m_target = _check_edges(edges)
    rng = np.random.default_rng((int(seed), m_target, GRAPH_KINDS.index(kind)))
    if kind == "geometric":
        E = _geometric_edges(m_target, rng)
    elif kind == "grid":
        E = _grid_edges(m_target)
    else:
        E = _scale_free_edges(m_target, rng)
    n = int(E.max()) + 1
    m = E.shape[0]
    d = int(state_dim)
    base = Scene(node_ids=tuple(f"n{i}" for i in range(n)), edges=E)
    q = base.C.shape[0]
    rotations = Rotation.random(m, random_state=int(rng.integers(2**31))).as_matrix()
    return Scene(
        node_ids=base.node_ids,
        edges=E,
        states=rng.standard_normal((n, d)),
        edge_weights=rng.uniform(0.5, 2.0, m),
        x_hat=rng.standard_normal(m),
        tau=0.1 * rng.standard_normal(q),
        transforms=rotations[:, :d, :d] if d == 3 else None,
        offsets=0.1 * rng.standard_normal((m, d)),
        name=f"{kind}-{m}",
    )


@dataclass(frozen=True)
class BenchSpec:
    """What to benchmark: programs on generated graphs of given sizes, and scene files.

    Attributes:
        programs: program names from :data:`PROGRAMS`.
        sizes: target edge counts of the generated scenes (10 to 10^5 and beyond).
        graphs: graph families from :data:`GRAPH_KINDS`.
        scenes: paths of the user's JSON scene files (each benchmarked on every program).
        seed: seed of the generated data.
        penalty_rho_factor: the l1 penalty weight is this factor times ``rho*`` (above the
            exactness threshold of thm:exact_penalty, so the penalty solution is feasible).
        reference: compute a reference solution (sparse KKT, high tier) where possible.
    """

    programs: tuple[str, ...] = ("cpl",)
    sizes: tuple[int, ...] = (100,)
    graphs: tuple[str, ...] = ("geometric",)
    scenes: tuple[str, ...] = ()
    seed: int = 0
    penalty_rho_factor: float = 2.0
    reference: bool = True

    def __post_init__(self) -> None:
        for name in self.programs:
            _check_choice(name, PROGRAMS, "programs")
        for kind in self.graphs:
            _check_choice(kind, GRAPH_KINDS, "graphs")
        for size in self.sizes:
            _check_edges(size)
        if not (self.programs and (self.scenes or (self.sizes and self.graphs))):
            raise InvalidValueError(
                "BenchSpec: expected at least one program and at least one scene (a size and a "
                "graph family, or a scene file)",
                field="programs",
            )
        if not (math.isfinite(self.penalty_rho_factor) and self.penalty_rho_factor > 0):
            raise InvalidValueError(
                f"penalty_rho_factor={self.penalty_rho_factor!r}: expected a positive number",
                field="penalty_rho_factor",
            )


def _build_program(scene, program: str, rho_factor: float):
    from onnverify import programs as P

    if program == "cpl":
        return P.build_projection(scene)
    if program == "consensus":
        return P.build_consensus(scene)
    if program == "ccl":
        return P.build_connection(scene)
    if program == "hierarchy":
        return P.build_paper_hierarchy(scene)
    if program in ("penalty", "penalty_l1"):
        norm = "l2" if program == "penalty" else "l1"
        probe = P.build_penalty(scene, rho=1.0, norm=norm)
        rho_star = _rho_star(probe.constrained_qp, norm)
        return P.build_penalty(scene, rho=rho_factor * max(rho_star, 1e-3), norm=norm)
    raise AssertionError(program)  # pragma: no cover - checked by BenchSpec


def _rho_star(constrained_qp, norm: str) -> float:
    """Theorem 5's threshold ``||lambda*||`` (dual norm of the penalty's norm) from the
    multiplier of ``min L(x) s.t. Cx = tau``, by one sparse KKT solve (the program's own
    ``rho_star`` forms a dense ``q x q`` matrix, over budget on large scenes)."""
    import solvers

    solution = solvers.solve(constrained_qp, "direct", tolerance="high")
    return float(np.linalg.norm(solution.y, 2 if norm == "l2" else np.inf))


def _rebuild(problem):
    """``(qp, program)`` built again from ``problem.source``'s scene, as
    :func:`_build_program` built it (the penalty with the weight ``rho`` already chosen): the
    ``BenchProblem.build`` of every scene problem, timed in every run of every competitor, so
    that the QP backends' QP construction and our structured program's build are both in their
    time (``onnverify bench``, "what is timed")."""
    from onnverify import programs as P

    source = problem.source
    scene = source.scene
    builders = {
        "projection": lambda: P.build_projection(scene),
        "consensus": lambda: P.build_consensus(scene),
        "connection": lambda: P.build_connection(scene),
        "hierarchy": lambda: P.build_paper_hierarchy(scene),
        "penalty": lambda: P.build_penalty(scene, rho=source.rho, norm=source.norm),
    }
    built = builders[source.kind]()
    return getattr(built, "qp", None), built


def _fresh(program):
    """A shallow copy of ``program`` without its cached results (``functools.cached_property``).

    Programs cache what they factorize (the penalty's dual data); a repeat must not reuse the
    previous repeat's, or its time would not be a solve's. Scene data (``B1``, the spanning
    forest) is input, built before timing for every competitor alike, and stays shared.
    """
    import copy
    import functools

    clone = copy.copy(program)
    for klass in type(program).__mro__:
        for name, attr in vars(klass).items():
            if isinstance(attr, functools.cached_property):
                clone.__dict__.pop(name, None)
    return clone


def _reference(qp) -> np.ndarray | None:
    import solvers

    if not qp.is_equality_only:
        return None
    solution = solvers.solve(qp, "direct", tolerance="high")
    return np.array(solution.x) if solution.is_optimal else None


def structured_runner(problem, tolerance, time_limit_s):
    """Our structured solver of ``problem.source`` at ``tolerance`` as a
    :func:`solvers.comparison.compare` competitor (``time_limit_s``: not enforced inside).

    Returns a :class:`solvers.comparison.Answer` with the program's point (``x``, or the flattened
    ``f`` of the CCL) and multipliers, judged afterwards like every backend. Its solve time is
    the method's own (``ProgramResult.solve_time_s``); the program's build (``_rebuild``) and
    the residual check are timed by the harness around it, as for every backend.
    """
    from onnverify.programs import solve as solve_program

    result = solve_program(_fresh(problem.source), backend=STRUCTURED, tolerance=tolerance)
    answer = _answer(result, native_status="accurate" if result.accurate else "inaccurate",
                     claimed=bool(result.accurate))
    return _with_program_residuals(answer, result, problem)


def _with_program_residuals(answer, result, problem):
    """Keep the residuals the program computed with :func:`solvers.compute_residuals` on this
    very QP (``onnverify.programs`` does it for every answer, from the data, not the method),
    instead of computing them a second time; anything else is recomputed by the judge."""
    import dataclasses

    from solvers.residuals import Residuals

    names = {f.name for f in dataclasses.fields(Residuals)}
    if (answer.x is None or getattr(result.program, "qp", None) is not problem.qp
            or set(result.residuals) != names):
        return answer
    return dataclasses.replace(answer, residuals=Residuals(**result.residuals))


def conic_runner(problem, tolerance, time_limit_s):
    """The l2 penalty through cvxpy (Clarabel): ``onnverify.solve(program, backend="cvxpy")``.

    Same arguments as :func:`structured_runner` (``problem``, ``tolerance``, ``time_limit_s``).
    """
    from onnverify.programs import solve as solve_program

    result = solve_program(_fresh(problem.source), backend="cvxpy", tolerance=tolerance)
    native = str(result.details.get("native_status", ""))
    return _answer(result, native_status=native, claimed=native in ("optimal", "optimal_inaccurate"))


def _answer(result, *, native_status: str, claimed: bool):
    from solvers.comparison import Answer

    x = result.x if result.f is None else np.asarray(result.f, dtype=float).reshape(-1)
    ok = x is not None and bool(np.all(np.isfinite(x)))
    return Answer(
        x=np.asarray(x, dtype=float) if ok else None,
        found=ok and claimed,
        native_status=native_status, setup_time_s=0.0, solve_time_s=float(result.solve_time_s),
        y=None if result.multipliers is None else np.asarray(result.multipliers, dtype=float),
    )


def penalty_judge(problem, answer, tolerance):
    """Optimality of ``answer.x`` for the l2 penalty ``problem`` at ``tolerance``,
    ``min L(x) + rho ||Cx - tau||_2``, from the scene data.

    The program's own residuals with the multiplier implied by ``x`` (never the solver's):
    stationarity ``Qx + c + C'lambda`` and the subgradient condition on ``lambda``
    (``||lambda|| <= rho`` where ``Cx = tau``); ``primal`` is the violation of ``Cx = tau``
    when the answer claims feasibility. No duality gap (reported NaN).
    """
    from solvers.comparison import Judgement

    res = problem.source.penalty_residuals(answer.x, tolerance=tolerance)
    dual = max(res["stationarity_rel"], res["subgradient_rel"])
    finite = bool(np.all(np.isfinite(answer.x)))
    return Judgement(primal=res["primal_rel"], dual=dual, gap=math.nan,
                     accurate=finite and res["primal_rel"] <= tolerance.primal and dual <= tolerance.dual)


def hierarchy_runner(problem, tolerance, time_limit_s, *, backend: str):
    """The paper hierarchy of ``problem.source`` at ``tolerance``, with ``backend`` solving each
    level's QP (``"structured"``: closed form); the answer is the whole unknown ``z = (x, f)``.
    ``time_limit_s`` is not enforced inside (the harness marks a slow run)."""
    from onnverify.programs import solve as solve_program
    from solvers.comparison import Answer
    from solvers.solution import Status

    result = solve_program(_fresh(problem.source), backend=backend, tolerance=tolerance)
    z = np.asarray(result.details["z"], dtype=float)
    claims = [lv.solution.status in (Status.OPTIMAL, Status.INACCURATE)
              for lv in result.details["levels"] if lv.solution is not None]
    found = bool(np.all(np.isfinite(z))) and all(claims)
    native = ",".join(str(lv.solution.native_status) for lv in result.details["levels"]
                      if lv.solution is not None) or ("closed form" if backend == STRUCTURED else "")
    return Answer(x=z, found=found, native_status=native, setup_time_s=0.0,
                  solve_time_s=float(result.solve_time_s))


def hierarchy_judge(problem, answer, tolerance):
    """Judge ``answer.z`` for the hierarchy ``problem`` at ``tolerance``: base-constraint
    violation (``primal``) and the worst relative gap of a level value to the reference's,
    ``|L_k(z) - L_k(z_ref)| / max(1, |L_k(z_ref)|)`` (``gap``); no dual residual."""
    from solvers.comparison import Judgement

    program = problem.source
    z = np.asarray(answer.x, dtype=float)
    E, e = program.base
    primal = float(np.abs(E @ z - e).max(initial=0.0)) / (1.0 + float(np.abs(e).max(initial=0.0)))
    if problem.reference_x is None:
        return Judgement(primal=primal, dual=math.nan, gap=math.nan, accurate=False)
    mine = program.level_values(z)
    ref = program.level_values(problem.reference_x)
    gap = float(np.max(np.abs(mine - ref) / np.maximum(1.0, np.abs(ref)), initial=0.0))
    ok = bool(np.all(np.isfinite(z))) and primal <= tolerance.primal and gap <= tolerance.gap
    return Judgement(primal=primal, dual=math.nan, gap=gap, accurate=ok)


def _hierarchy_problem(scene, built, name: str, reference: bool):
    import functools

    import solvers
    from onnverify.programs import solve as solve_program
    from solvers.comparison import BenchProblem

    names = [STRUCTURED] + [b for b in solvers.available_backends()]
    runners = {b: functools.partial(hierarchy_runner, backend=b) for b in names}
    ref = None
    if reference:
        ref = np.asarray(solve_program(built, backend=STRUCTURED, tolerance="high").details["z"])
    return BenchProblem(name=name, qp=None, program="hierarchy", edges=scene.n_edges,
                        reference_x=ref, runners=runners, source=built, judge=hierarchy_judge,
                        build=_rebuild)


def scene_problems(scene, spec: BenchSpec, *, label: str | None = None,
                   skipped: list[tuple[str, str]] | None = None) -> list:
    """The :class:`solvers.comparison.BenchProblem` of each program of ``spec`` on ``scene``,
    named ``"<program>/<label>"`` (``label`` defaults to the scene's name).

    A program over its size budget (``OverBudgetError``: the dense hierarchy beyond 3000
    unknowns) raises, or, when ``skipped`` is a list, is appended to it as ``(name, reason)``.
    """
    from onnverify.errors import OverBudgetError
    from solvers.comparison import BenchProblem

    out = []
    for program in spec.programs:
        try:
            built = _build_program(scene, program, spec.penalty_rho_factor)
        except OverBudgetError as err:
            if skipped is None:
                raise
            skipped.append((f"{program}/{label or scene.name}", str(err)))
            continue
        if program == "hierarchy":
            out.append(_hierarchy_problem(scene, built, f"{program}/{label or scene.name}",
                                          spec.reference))
            continue
        qp = built.qp
        runners = {STRUCTURED: structured_runner} if program in _STRUCTURED_PROGRAMS else {}
        judge = None
        if qp is None:  # the l2 penalty: a cone program
            runners["cvxpy"] = conic_runner
            judge = penalty_judge
        reference = None
        if spec.reference and qp is not None:
            reference = _reference(qp)
        elif spec.reference and program == "penalty":
            # Above rho* the penalty's minimizer is the constrained one (thm:exact_penalty).
            reference = _reference(built.constrained_qp)
        out.append(
            BenchProblem(
                name=f"{program}/{label or scene.name}",
                qp=qp,
                program=program,
                edges=scene.n_edges,
                reference_x=reference,
                runners=runners,
                source=built,
                judge=judge,
                build=_rebuild,
            )
        )
    return out


def _generated(spec: BenchSpec) -> Iterable[tuple[Any, str]]:
    for kind in spec.graphs:
        for size in spec.sizes:
            scene = generate_scene(kind, size, seed=spec.seed)
            yield scene, f"{kind}-{size}"


def build_benchset(spec: BenchSpec, *, skipped: list[tuple[str, str]] | None = None) -> list:
    """Every :class:`solvers.comparison.BenchProblem` of ``spec``: generated scenes, then files.

    ``skipped``: see :func:`scene_problems` (programs over their size budget).

    Raises:
        SceneFileError: a scene file that fails validation (its path and the JSON field).
    """
    from onnverify.scene import Scene

    problems = []
    for scene, label in _generated(spec):
        problems.extend(scene_problems(scene, spec, label=label, skipped=skipped))
    for path in spec.scenes:
        scene = Scene.from_file(path)
        problems.extend(scene_problems(scene, spec, label=Path(path).stem, skipped=skipped))
    return problems
