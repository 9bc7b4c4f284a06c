"""The prepared CPL frame's fast path (issue 17, the per-frame goal at 1e3 edges): two fused
products, one subtraction for both residual vectors, a faster scaling and a result built from a
template. Each piece is checked against a second computation written another way: the residuals
against the step-by-step kernel's judgement of the same answer (exact where no sum is
reordered), the scaling against a plain ``max`` formulation on NaN, infinities and zeros, the
result against the dataclass constructor, bad frames against the named errors of the general
path."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onnverify.errors import InvalidValueError, ShapeError
from onnverify.programs import ProgramResult
from onnverify.programs._base import ProgramResiduals
from onnverify.programs.prepared import _result_record, _residuals_record, prepare_projection
from onnverify.strategies.scene_strategies import scenes

EPS = np.finfo(float).eps


@pytest.fixture(autouse=True, params=["compiled", "numpy"])
def _qdldl(monkeypatch, request):
    # the fused frame holds QDLDL's factor (CI's second pass forces CHOLMOD for whole files);
    # every test runs on the compiled frame and on the fused numpy calls
    from onnverify._internal import frame_kernel
    from onnverify._internal.program_factor import FACTORIZATION_ENV

    if request.param == "compiled" and frame_kernel._CompiledFrame is None:
        pytest.skip("the compiled frame was not built (no C compiler at install)")
    monkeypatch.setenv(FACTORIZATION_ENV, "qdldl")
    monkeypatch.setenv(frame_kernel._compiled.KERNELS_ENV, request.param)


def _compiled() -> bool:
    import os

    from onnverify._internal.compiled import KERNELS_ENV

    return os.environ[KERNELS_ENV] == "compiled"


def _frames(scene, seed: int, count: int):
    rng = np.random.default_rng(seed)
    return (rng.uniform(-3, 3, size=(count, scene.n_edges)),
            rng.uniform(-3, 3, size=(count, scene.C.shape[0])))


def _geometric(edges: int, seed: int):
    from onnverify.benchsets import generate_scene

    return generate_scene("geometric", edges, seed=seed)


@settings(max_examples=15)
@given(scene=scenes(min_nodes=3, max_nodes=12), seed=st.integers(0, 2**31 - 1))
def test_fused_residuals_are_the_step_by_step_judgement_of_the_same_answer(scene, seed):
    prepared = prepare_projection(scene)
    kernel = prepared._kernel
    assert kernel.fused
    assert kernel.implementation == ("compiled" if _compiled() else "fused")
    w, C = prepared.weights, scene.C.toarray()
    for x_hat, tau in zip(*_frames(scene, seed, 3)):
        frame = prepared.solve(x_hat, tau)
        x, y = frame.x, frame.multipliers
        # y is -(Px + c) at the closing edges (M = I, P = W), exactly as the products compute it
        np.testing.assert_array_equal(y, (w * x_hat - w * x)[kernel.closing])
        # the judge runs the separate products and one matrix product for the dot products:
        # the residual vectors and norms are the same numbers, the sums of the gap to rounding
        other = kernel.judge(x, y, x_hat, tau)
        for key in ("primal_abs", "primal_rel", "stationarity_abs", "stationarity_rel"):
            assert frame.residuals[key] == other[key], key
        terms = np.array([x @ (w * x), (w * x_hat) @ x, tau @ y])
        scale = np.abs(terms).sum()
        assert abs(frame.residuals["gap_abs"] - other["gap_abs"]) <= 8 * EPS * scale
        assert abs(frame.residuals["gap_rel"] - other["gap_rel"]) <= 8 * EPS * scale
        # and the textbook residuals, dense, from the problem data
        assert frame.residuals["stationarity_abs"] == pytest.approx(
            np.abs(w * x - w * x_hat + C.T @ y).max(), rel=0, abs=64 * EPS * (1 + scale))
        assert frame.residuals["primal_abs"] <= 64 * EPS * (1 + np.abs(tau).max() + np.abs(x).max())
        r = x - x_hat
        assert frame.objective == pytest.approx(0.5 * np.sum(w * r * r), rel=1e-13, abs=1e-15)
        assert frame.accurate == frame.residuals.is_accurate("default")


def _reference_scaled(prim_abs, stat_abs, xpx, ax, ty, n_x, n_cx, n_tau, n_px, n_c, n_cty):
    """compute_residuals' rule written the plain way: ``value / max(1, terms)``; NaN for a NaN
    value, inf for an infinite one, NaN when a term is NaN or the scale is infinite."""
    def rel(value, terms):
        if not math.isfinite(value):
            return math.nan if math.isnan(value) else math.inf
        if any(math.isnan(t) for t in terms):
            return math.nan
        scale = max([1.0, *terms])
        return value / scale if math.isfinite(scale) else math.nan

    gap_abs = abs(xpx - ax + ty)
    return {"primal_abs": prim_abs, "primal_rel": rel(prim_abs, (n_x, n_cx, n_tau)),
            "stationarity_abs": stat_abs, "stationarity_rel": rel(stat_abs, (n_px, n_c, n_cty)),
            "dual_sign_abs": 0.0, "dual_sign_rel": 0.0,
            "complementarity_abs": 0.0, "complementarity_rel": 0.0,
            "gap_abs": gap_abs, "gap_rel": rel(gap_abs, (abs(xpx), abs(ax), abs(ty)))}


_NORM = st.one_of(st.sampled_from([0.0, 0.5, 1.0, 1e300, math.inf, math.nan]),
                  st.floats(0.0, 1e6))
_DOT = st.one_of(st.sampled_from([0.0, -1.0, 1e300, -1e300, math.inf, -math.inf, math.nan]),
                 st.floats(-1e6, 1e6))


@settings(max_examples=300)
@given(norms=st.lists(_NORM, min_size=8, max_size=8), dots=st.lists(_DOT, min_size=3, max_size=3))
def test_the_written_out_scaling_is_the_max_rule(norms, dots):
    from onnverify._internal.frame_kernel import _scaled

    prim_abs, stat_abs, n_x, n_cx, n_tau, n_px, n_c, n_cty = norms
    args = (prim_abs, stat_abs, *dots, n_x, n_cx, n_tau, n_px, n_c, n_cty)
    got, want = _scaled(*args), _reference_scaled(*args)
    assert list(got) == list(want)
    for key, value in want.items():
        assert (math.isnan(value) and math.isnan(got[key])) or got[key] == value, key


def test_a_frame_is_the_result_the_dataclass_builds():
    scene = _geometric(120, 3)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 4, 2)
    a, b = prepared.solve(X[0], T[0]), prepared.solve(X[1], T[1], tolerance="high")
    assert type(a) is ProgramResult and type(a.residuals) is ProgramResiduals
    built = ProgramResult(**{f.name: getattr(a, f.name) for f in dataclasses.fields(ProgramResult)})
    assert list(vars(a)) == list(vars(built)) == [f.name for f in dataclasses.fields(ProgramResult)]
    for f in dataclasses.fields(ProgramResult):
        assert getattr(a, f.name) is getattr(built, f.name), f.name
    keyword = _result_record(**{**vars(a), "residuals": _residuals_record(dict(a.residuals))})
    assert vars(keyword).keys() == vars(a).keys() and dict(keyword.residuals) == dict(a.residuals)
    assert a.residuals.bounds == built.residuals.bounds and a.residuals.qp is None
    assert a.program is prepared and a.backend == "prepared" and a.f is None and a.solution is None
    assert a.details == {**prepared._details, "frame": 0}
    assert a.details is not b.details and a.details is not prepared._frame_details
    a.details["mine"] = 1  # a caller's edit of one frame's details reaches no other frame
    assert "mine" not in prepared.solve(X[0], T[0]).details
    assert b.tolerance.primal < a.tolerance.primal  # each frame keeps its own tolerance
    with pytest.raises(dataclasses.FrozenInstanceError):
        a.accurate = False
    assert dataclasses.replace(a, accurate=False).accurate is False
    assert a.solve_time_s > 0.0 and a.x.flags.owndata and a.multipliers.flags.owndata


@pytest.mark.parametrize("where, field, error", [
    ("x_hat", r"x_hat\[0, 5\]", InvalidValueError),
    ("tau", r"tau\[0, 2\]", InvalidValueError),
    ("x_hat_shape", "x_hat", ShapeError),
    ("tau_shape", "tau", ShapeError),
])
def test_a_bad_single_frame_on_the_fused_path_is_named(where, field, error):
    scene = _geometric(100, 1)
    prepared = prepare_projection(scene)
    assert prepared._kernel.fused
    X, T = _frames(scene, 2, 1)
    x_hat, tau = X[0].copy(), T[0].copy()
    if where == "x_hat":
        x_hat[5] = np.nan
    elif where == "tau":
        tau[2] = -np.inf
    elif where == "x_hat_shape":
        x_hat = x_hat[:-1]
    else:
        tau = np.append(tau, 0.0)
    with pytest.raises(error, match=field):
        prepared.solve(x_hat, tau)
    # and the next frame is unharmed by what the refused one left in the work buffer
    good = prepared.solve(X[0], T[0])
    assert good.accurate and np.isfinite(good.x).all()


def test_frames_of_other_dtypes_and_layouts_take_the_general_path_and_agree():
    scene = _geometric(100, 6)
    prepared = prepare_projection(scene)
    X, T = _frames(scene, 7, 1)
    fast = prepared.solve(X[0], T[0])
    strided = np.repeat(X[0], 2)[::2]  # a non-contiguous float64 view: still the fast path
    assert not strided.flags.c_contiguous
    np.testing.assert_array_equal(prepared.solve(strided, T[0]).x, fast.x)
    for x_hat in (X[0].astype(np.float32), list(X[0])):
        other = prepared.solve(x_hat, T[0])
        assert other.accurate
        np.testing.assert_allclose(other.x, prepared.solve(np.asarray(x_hat, dtype=float), T[0]).x,
                                   rtol=0, atol=1e-12 * (1 + np.abs(fast.x).max()))
