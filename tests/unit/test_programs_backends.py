"""Every program on every QP backend agrees with ``direct`` (and with our structured method).

One test per (program, backend); each carries ``@pytest.mark.backend(name)`` so that CI fails
when a backend is missing instead of skipping it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import onnverify as ov
import solvers
from onnverify.programs import HierarchyLevel

ROOT = Path(__file__).resolve().parents[2]
BACKENDS = solvers.available_backends()
INEQUALITY_BACKENDS = [b for b in BACKENDS if solvers.get_backend(b).capabilities.inequalities]


# Backend limitations seen on these programs, reported by the backend as a failed or inaccurate
# solve (which is what we require: an honest failure, never a wrong "accurate" answer):
# daqp needs a positive definite P (the CCL Hessian is singular along the holonomy-free gauge
# directions; the l1 slack QP has a zero block); HiGHS stops with a duality gap near 2e-6.
KNOWN_LIMITED = {
    "connection": {"casadi:daqp", "casadi:highs"},
    "l1": {"casadi:daqp"},
    # the inequality level's QP has a zero Hessian on x and an unbounded optimal set in x
    # (only the slack is unique): the active-set solvers stop with ERROR / DUAL_INFEASIBLE.
    "hierarchy_inequality": {"casadi:daqp", "casadi:qpoases", "casadi:qrqp"},
}


def _params(names):
    return [pytest.param(b, marks=pytest.mark.backend(b), id=b) for b in names]


def _close(a, b, *, scale=1.0, rtol=1e-4):
    assert np.abs(np.asarray(a) - np.asarray(b)).max() <= rtol * (1.0 + scale)


@pytest.fixture(scope="module")
def tabletop():
    return ov.Scene.from_file(ROOT / "examples" / "scenes" / "tabletop.json")


@pytest.fixture(scope="module")
def sensors():
    return ov.Scene.from_file(ROOT / "examples" / "scenes" / "sensor_network.json")


@pytest.fixture(scope="module")
def references(tabletop, sensors):
    out = {}
    for name, build, scene in (("projection", ov.build_projection, tabletop),
                               ("consensus", ov.build_consensus, tabletop),
                               ("connection", ov.build_connection, sensors)):
        p = build(scene)
        ref = ov.solve(p, backend="direct", tolerance="high")
        ours = ov.solve(p, backend="structured", tolerance="high")
        assert ref.accurate and ours.accurate
        value = ref.x if ref.x is not None else ref.f
        other = ours.x if ours.x is not None else ours.f
        np.testing.assert_allclose(other, value, atol=1e-10)
        out[name] = (p, value)
    return out


@pytest.mark.parametrize("backend", _params(BACKENDS))
@pytest.mark.parametrize("kind", ["projection", "consensus", "connection"])
def test_equality_programs_agree_with_direct(kind, backend, references):
    program, ref = references[kind]
    r = ov.solve(program, backend=backend, tolerance="default")
    if backend in KNOWN_LIMITED.get(kind, ()) and not r.accurate:
        return  # reported as a failure, as it must be
    assert r.accurate, (backend, r.residuals, r.solution)
    value = r.x if r.x is not None else r.f
    _close(value, ref, scale=float(np.abs(ref).max()))
    assert r.objective == pytest.approx(program.objective(ref), rel=1e-5, abs=1e-8)


@pytest.mark.parametrize("backend", _params(BACKENDS))
def test_paper_hierarchy_agrees_with_structured(backend, tabletop):
    program = ov.build_paper_hierarchy(tabletop)
    ref = ov.solve(program, backend="structured")
    r = ov.solve(program, backend=backend)
    assert r.accurate and ref.accurate
    _close(r.x, ref.x)
    _close(r.f, ref.f, scale=float(np.abs(ref.f).max()))
    for got, want in zip(r.details["levels"], ref.details["levels"]):
        assert got.objective == pytest.approx(want.objective, rel=1e-5, abs=1e-8)


@pytest.mark.parametrize("backend", _params(INEQUALITY_BACKENDS))
def test_l1_penalty_agrees_across_backends(backend, tabletop):
    star = ov.build_penalty(tabletop, 1.0, "l1").rho_star
    for factor in (0.5, 2.0):
        program = ov.build_penalty(tabletop, factor * star, "l1")
        ref = ov.solve(program, backend="cvxpy", tolerance="high")
        r = ov.solve(program, backend=backend, tolerance="default")
        if backend in KNOWN_LIMITED["l1"] and not r.accurate:
            continue  # reported as a failure, as it must be
        assert r.accurate, (backend, r.residuals)
        assert r.objective == pytest.approx(ref.objective, rel=1e-5, abs=1e-7)
        if factor > 1:  # above rho*_l1 the answer is the constrained one: unique
            _close(r.x, ov.solve(ov.build_projection(tabletop), backend="direct").x)


@pytest.mark.parametrize("backend", _params(INEQUALITY_BACKENDS))
def test_hierarchy_with_an_inequality_level(backend):
    # level 1: x <= 1 componentwise (as a task); level 2: x close to (2, 0.5); level 3: x1 + x2 = 0
    levels = [HierarchyLevel("box", G=np.eye(2), h=np.ones(2)),
              HierarchyLevel("target", np.eye(2), np.array([2.0, 0.5])),
              HierarchyLevel("sum", [[1.0, 1.0]], [0.0])]
    r = ov.solve(ov.build_hierarchy(None, levels), backend=backend, tolerance="default")
    if backend in KNOWN_LIMITED["hierarchy_inequality"]:
        assert not r.accurate or np.allclose(r.x, [1.0, 0.5], atol=1e-5)
        return
    assert r.accurate
    _close(r.x, [1.0, 0.5], rtol=1e-5)


@pytest.mark.parametrize("backend", _params(["cvxpy"] if "cvxpy" in BACKENDS else []))
def test_l2_penalty_conic_route_agrees_with_the_exact_dual_root(backend, tabletop):
    star = ov.build_penalty(tabletop, 1.0).rho_star
    for factor in (0.3, 0.9, 1.5):
        program = ov.build_penalty(tabletop, factor * star)
        exact = ov.solve(program, backend="structured", tolerance="high")
        conic = ov.solve(program, backend=backend, tolerance="low")
        assert exact.accurate and conic.accurate
        _close(conic.x, exact.x, rtol=1e-4)
