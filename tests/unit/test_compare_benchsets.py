"""Problem sets from generated scenes: sizes, determinism, the programs, and the structured
competitors judged by the same residuals as the backends."""

from __future__ import annotations

import numpy as np
import pytest

from onnverify.benchsets import (
    GRAPH_KINDS,
    PROGRAMS,
    BenchSpec,
    build_benchset,
    generate_scene,
)
from onnverify.errors import InvalidValueError, SceneFileError
from solvers.comparison import compare


@pytest.mark.parametrize("kind", GRAPH_KINDS)
@pytest.mark.parametrize("edges", [10, 300])
def test_generated_scenes_are_connected_and_near_the_requested_size(kind, edges):
    scene = generate_scene(kind, edges, seed=1)
    assert scene.is_connected
    assert 0.5 * edges <= scene.n_edges <= 2.2 * edges
    assert scene.cycle_space_dim == scene.C.shape[0] > 0
    assert scene.transforms.shape == (scene.n_edges, 3, 3)
    # Rotations: T T' = I.
    np.testing.assert_allclose(np.einsum("eij,ekj->eik", scene.transforms, scene.transforms),
                               np.broadcast_to(np.eye(3), scene.transforms.shape), atol=1e-12)


def test_generated_scenes_are_deterministic_and_seeded():
    a, b = generate_scene("geometric", 200, seed=3), generate_scene("geometric", 200, seed=3)
    c = generate_scene("geometric", 200, seed=4)
    np.testing.assert_array_equal(a.edges, b.edges)
    np.testing.assert_array_equal(a.x_hat, b.x_hat)
    assert not np.array_equal(a.x_hat[: min(a.n_edges, c.n_edges)], c.x_hat[: min(a.n_edges, c.n_edges)])


def test_scale_free_graphs_have_hubs():
    scene = generate_scene("scale_free", 3000)
    degree = np.bincount(scene.edges.ravel())
    assert degree.max() >= 10 * np.median(degree)


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda: generate_scene("gird", 100), InvalidValueError, r"kind='gird': expected one of .* did you mean 'grid'"),
        (lambda: generate_scene("grid", 5), InvalidValueError, r"edges=5: expected an integer number of edges in \[10, 1e6\]"),
        (lambda: generate_scene("grid", 100.5), InvalidValueError, r"edges=100.5"),
        (lambda: BenchSpec(programs=("cpll",)), InvalidValueError, r"programs='cpll'.*did you mean 'cpl'"),
        (lambda: BenchSpec(graphs=("torus",)), InvalidValueError, r"graphs='torus'"),
        (lambda: BenchSpec(programs=()), InvalidValueError, r"at least one program"),
        (lambda: BenchSpec(sizes=(), scenes=()), InvalidValueError, r"at least one scene"),
        (lambda: BenchSpec(penalty_rho_factor=0.0), InvalidValueError, r"penalty_rho_factor=0.0"),
    ],
)
def test_bad_input(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_a_bad_scene_file_names_the_file_and_the_field(tmp_path):
    path = tmp_path / "broken.json"
    path.write_text('{"nodes": [{"id": "a"}, {"id": "b"}], "edges": [{"source": "a", "target": "c"}]}')
    with pytest.raises(SceneFileError, match=r"broken.json.*edges\[0\]\.target"):
        build_benchset(BenchSpec(programs=("cpl",), sizes=(), graphs=(), scenes=(str(path),)))


def test_problem_set_structure():
    problems = build_benchset(BenchSpec(programs=PROGRAMS, sizes=(40,), graphs=("grid",)))
    by_program = {p.program: p for p in problems}
    assert sorted(by_program) == sorted(PROGRAMS)
    assert all(p.name == f"{p.program}/grid-40" for p in problems)
    assert by_program["penalty"].qp is None and set(by_program["penalty"].runners) == {"structured", "cvxpy"}
    assert set(by_program["penalty_l1"].runners) == set()
    hierarchy = by_program["hierarchy"]
    assert hierarchy.qp is None and hierarchy.judge is not None
    assert {"structured", "direct", "osqp"} <= set(hierarchy.runners)
    for name in ("cpl", "consensus", "ccl"):
        assert by_program[name].qp.is_equality_only and "structured" in by_program[name].runners
        assert by_program[name].reference_x is not None


@pytest.mark.backend("osqp")
def test_structured_and_backends_agree_and_are_judged_alike():
    problems = build_benchset(BenchSpec(programs=("cpl", "consensus", "ccl", "penalty"),
                                        sizes=(60,), graphs=("geometric",)))
    result = compare(problems, backends=["structured", "direct", "osqp", "cvxpy"],
                     tolerance=["default", "high"])
    rows = {(r.program, r.backend, r.tolerance): r for r in result.runs}
    for program in ("cpl", "consensus", "ccl", "penalty"):
        for tier in ("default", "high"):
            ours = rows[(program, "structured", tier)]
            assert ours.success, ours
            # Reference: the sparse KKT solve (for the penalty: the constrained problem, which
            # has the same minimizer above rho*, thm:exact_penalty).
            assert ours.error_vs_reference < 1e-7
    # The l2 penalty is a cone program: QP backends cannot run it and say so.
    assert rows[("penalty", "osqp", "default")].status == "unsupported"
    assert rows[("penalty", "cvxpy", "default")].success
    assert rows[("cpl", "direct", "high")].success


def test_hierarchy_judge_accepts_the_reference_and_rejects_a_perturbed_answer():
    from onnverify.benchsets import hierarchy_judge
    from solvers.comparison import Answer
    from solvers.tolerance import TIERS

    (problem,) = build_benchset(BenchSpec(programs=("hierarchy",), sizes=(30,), graphs=("grid",)))
    ref = problem.reference_x
    good = hierarchy_judge(problem, Answer(ref, True, "", 0.0, 0.0), TIERS["high"])
    assert good.accurate and good.gap == 0.0
    # Moving x along the feasible set (a gradient-flow direction of the incidence) keeps the
    # base constraints but raises the consensus level above its optimum.
    scene = problem.source.scene
    z = ref.copy()
    z[: scene.n_edges] += 1e-3 * (scene.B1 @ np.arange(scene.n_nodes, dtype=float))
    bad = hierarchy_judge(problem, Answer(z, True, "", 0.0, 0.0), TIERS["default"])
    assert bad.primal <= 1e-9 and bad.gap > 1e-6 and not bad.accurate
