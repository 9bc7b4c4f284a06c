"""onnverify.diff: known answers, batching, undefined derivatives, bad input, and the same
gradients as cvxpy's own differentiation (diffcp) and cvxpylayers on CPL (issue 16)."""

from __future__ import annotations

import os

import numpy as np
import pytest
import scipy.sparse as sp

import onnverify.diff as od
from onnverify.errors import (
    GaugeError,
    InvalidValueError,
    NotDifferentiableError,
    ShapeError,
    StepSizeError,
)
from onnverify.scene import Scene

from _diff_scenes import path_plus_chords

_IN_CI = os.environ.get("CI") == "true"


def _scene(seed: int = 0, *, n: int = 7, extra: int = 5, d: int = 2, offsets: bool = False) -> Scene:
    """A connected random scene: a spanning path plus ``extra`` chords, random data."""
    rng = np.random.default_rng(seed)
    edges = path_plus_chords(rng, n, extra)
    m = len(edges)
    sc = Scene(node_ids=tuple(f"n{i}" for i in range(n)), edges=edges,
               states=rng.normal(size=(n, d)), edge_weights=rng.uniform(0.5, 2.0, m),
               x_hat=rng.normal(size=m), offsets=0.3 * rng.normal(size=(m, d)) if offsets else None)
    return sc.replace_tau(rng.normal(size=sc.n_constraints))


def _jacobian_by_jvp(state, slot: int, k: int) -> np.ndarray:
    """Columns ``J e_i`` of the derivative in datum ``slot`` (of ``k`` data) by JVPs."""
    shape = state.layer.data_shapes[state.layer.data_names[slot]]
    n = int(np.prod(shape))
    cols = []
    for i in range(n):
        t = [None] * k
        t[slot] = np.eye(n)[i].reshape(shape)
        cols.append(np.ravel(state.jvp(*t)))
    return np.array(cols).T


# ---------------------------------------------------------------------------- known answers
@pytest.mark.parametrize("route", ["fundamental", "cycle-basis", "schur"])
def test_cpl_jacobian_is_the_w_orthogonal_projector_onto_ker_c(route):
    sc = _scene(1)
    rng = np.random.default_rng(5)
    C = sc.C.toarray()
    if route == "cycle-basis":  # another basis of the cycle space: C = M C_f, M invertible
        M = np.eye(C.shape[0]) + 0.3 * rng.normal(size=(C.shape[0],) * 2)
        sc = sc.with_(C=sp.csr_array(M @ C), tau=rng.normal(size=C.shape[0]))
    elif route == "schur":  # rows that do not span the cycle space
        sc = sc.with_(C=sp.csr_array(rng.normal(size=(3, sc.n_edges))), tau=rng.normal(size=3))
    layer = od.projection(sc)
    assert (layer.affine.laplacian) is (route != "schur")
    w, xh, tau = sc.edge_weights, sc.x_hat, sc.tau
    st = layer.forward(xh, w, tau)
    C = sc.C.toarray()
    winv = 1.0 / w
    S = (C * winv) @ C.T
    J_closed = np.eye(sc.n_edges) - (winv[:, None] * C.T) @ np.linalg.solve(S, C)
    np.testing.assert_allclose(_jacobian_by_jvp(st, 0, 3), J_closed, atol=1e-12)
    # dx/dtau = W^-1 C'(C W^-1 C')^-1
    np.testing.assert_allclose(_jacobian_by_jvp(st, 2, 3), (winv[:, None] * C.T) @ np.linalg.inv(S),
                               atol=1e-12)
    # the forward solution is ProjectionProgram.closed_form
    from onnverify.programs import build_projection

    np.testing.assert_allclose(st.x, build_projection(sc).closed_form(), atol=1e-12)
    assert layer.differentiability(xh, w, tau).rigor == ("exact" if route == "fundamental" else "numerical")


def test_cpl_weight_derivative_matches_the_closed_form_derivative():
    # d/dw of x = x_hat - W^-1 C' S^-1 (C x_hat - tau), S = C W^-1 C', differentiated by hand
    sc = _scene(2)
    w, xh, tau = sc.edge_weights, sc.x_hat, sc.tau
    C = sc.C.toarray()
    st = od.projection(sc).forward(xh, w, tau)
    winv = 1.0 / w
    S = (C * winv) @ C.T
    y = np.linalg.solve(S, C @ xh - tau)
    J = np.zeros((sc.n_edges, sc.n_edges))
    for k in range(sc.n_edges):
        dwinv = np.zeros(sc.n_edges)
        dwinv[k] = -winv[k] ** 2
        dS = (C * dwinv) @ C.T
        dy = -np.linalg.solve(S, dS @ y)
        J[:, k] = -(dwinv * (C.T @ y)) - winv * (C.T @ dy)
    np.testing.assert_allclose(_jacobian_by_jvp(st, 1, 3), J, atol=1e-12)


def test_consensus_derivative_is_the_kkt_solution_and_zero_in_eta():
    sc = _scene(3)
    layer = od.consensus(sc)
    w, xh = sc.edge_weights, sc.x_hat
    eta = 0.5 * layer.eta_max(w)
    st = layer.forward(xh, w, eta)
    C = sc.C.toarray()
    P = np.diag(w) + sc.L1.toarray()
    K = np.block([[P, C.T], [C, np.zeros((C.shape[0],) * 2)]])
    rhs = np.vstack([np.diag(w), np.zeros((C.shape[0], sc.n_edges))])
    J = np.linalg.solve(K, rhs)[: sc.n_edges]
    np.testing.assert_allclose(_jacobian_by_jvp(st, 0, 3), J, atol=1e-12)
    np.testing.assert_array_equal(st.jvp(None, None, 1.0), np.zeros(sc.n_edges))
    assert st.vjp(np.ones(sc.n_edges))[2] == 0.0
    # the fixed point is the limit of the iteration at this eta
    from onnverify.programs import consensus_iteration

    trace = consensus_iteration(sc, eta=float(eta), max_iter=20000, rtol=1e-14, store_iterates=False)
    np.testing.assert_allclose(st.x, trace.x, atol=1e-8)


def test_hierarchy_matches_the_program_and_is_linear_in_its_targets():
    from onnverify.programs import build_paper_hierarchy, solve

    sc = _scene(4, n=5, extra=3, offsets=True)
    prog = build_paper_hierarchy(sc)
    layer = od.hierarchy(prog)
    data = [prog.base[1]] + [lv.b for lv in prog.levels]
    st = layer.forward(*data)
    np.testing.assert_allclose(st.x, solve(prog, backend="structured").details["z"], atol=1e-10)
    # linear: x(theta + t) = x(theta) + J t exactly
    rng = np.random.default_rng(0)
    t = [rng.normal(size=np.shape(v)) for v in data]
    t[0] = np.zeros_like(data[0])  # the base rhs must stay consistent
    moved = layer.forward(*[v + dv for v, dv in zip(data, t)]).x
    np.testing.assert_allclose(moved - st.x, st.jvp(*t), atol=1e-10)


def test_penalty_l2_feasible_regime_has_the_cpl_derivative_and_none_in_rho():
    sc = _scene(5)
    w, xh, tau = sc.edge_weights, sc.x_hat, sc.tau
    pen = od.penalty(sc, "l2")
    dual = np.linalg.norm(od.projection(sc).forward(xh, w, tau).y)
    st = pen.forward(3.0 * dual, xh, tau)
    cpl = od.projection(sc).forward(xh, w, tau)
    np.testing.assert_allclose(st.x, cpl.x, atol=1e-14)
    g = np.random.default_rng(1).normal(size=sc.n_edges)
    grho, gx, gt = st.vjp(g)
    cg = cpl.vjp(g)
    assert grho == 0.0
    np.testing.assert_allclose(gx, cg[0], atol=1e-13)
    np.testing.assert_allclose(gt, cg[2], atol=1e-13)


# ---------------------------------------------------------------------------- batching
def test_batched_forward_vjp_jvp_equal_the_items():
    sc = _scene(6)
    layer = od.projection(sc)
    rng = np.random.default_rng(2)
    m, q, B = sc.n_edges, sc.n_constraints, 4
    XH = sc.x_hat + rng.normal(size=(B, m))
    for weights in (sc.edge_weights, sc.edge_weights * np.exp(0.2 * rng.normal(size=(B, m)))):
        st = layer.forward(XH, weights, sc.tau)
        G = rng.normal(size=(B, m))
        gx, gw, gt = st.vjp(G)
        assert gt.shape == (q,) and gx.shape == (B, m)
        assert gw.shape == np.shape(weights)
        items = [layer.forward(XH[i], weights if weights.ndim == 1 else weights[i], sc.tau) for i in range(B)]
        np.testing.assert_allclose(st.x, [it.x for it in items], atol=1e-13)
        per = [it.vjp(G[i]) for i, it in enumerate(items)]
        np.testing.assert_allclose(gt, sum(p[2] for p in per), atol=1e-12)  # adjoint of broadcasting
        np.testing.assert_allclose(gx, [p[0] for p in per], atol=1e-12)
        D = rng.normal(size=(B, m))
        np.testing.assert_allclose(st.jvp(D, None, None), [it.jvp(D[i]) for i, it in enumerate(items)],
                                   atol=1e-12)
    assert len(layer.forward(XH, sc.edge_weights, sc.tau)._factors) == 1  # one factor, B solves


def test_stateless_conveniences_equal_the_state_methods():
    sc = _scene(7)
    layer = od.projection(sc)
    args = (sc.x_hat, sc.edge_weights, sc.tau)
    g = np.arange(sc.n_edges, dtype=float)
    for a, b in zip(layer.vjp(*args, g), layer.forward(*args).vjp(g)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(layer.jvp(*args, g, None, None), layer.forward(*args).jvp(g))
    assert layer.data_shapes == {"x_hat": (sc.n_edges,), "weights": (sc.n_edges,), "tau": (sc.n_constraints,)}


# ---------------------------------------------------------------------------- undefined derivatives
def test_cpl_nonpositive_weight_is_not_differentiable():
    sc = _scene(8)
    w = sc.edge_weights.copy()
    w[3] = 0.0
    verdict = od.projection(sc).differentiability(sc.x_hat, w, sc.tau)
    assert verdict.differentiable is False and "weights[3]" in verdict.reason and verdict.rigor == "exact"
    with pytest.raises(InvalidValueError, match=r"weights\[3\]"):
        od.projection(sc).forward(sc.x_hat, w, sc.tau)


def test_consensus_step_outside_the_interval_is_refused():
    sc = _scene(9)
    layer = od.consensus(sc)
    bound = float(layer.eta_max(sc.edge_weights))
    with pytest.raises(StepSizeError, match="eta"):
        layer.forward(sc.x_hat, sc.edge_weights, 1.01 * bound)
    assert layer.differentiability(sc.x_hat, sc.edge_weights, 1.01 * bound).differentiable is False


def test_l2_penalty_kink_at_rho_star_raises():
    sc = _scene(10)
    xh, tau = sc.x_hat, sc.tau
    pen = od.penalty(sc, "l2")
    rho_star = float(np.linalg.norm(od.projection(sc).forward(xh, sc.edge_weights, tau).y))
    for rho in (rho_star, rho_star * (1 - 1e-12)):
        verdict = pen.differentiability(rho, xh, tau)
        assert verdict.differentiable is False and verdict.margin <= 1e-8, verdict
        st = pen.forward(rho, xh, tau)
        with pytest.raises(NotDifferentiableError, match="rho") as info:
            st.vjp(np.ones(sc.n_edges))
        assert info.value.details["margin"] <= 1e-8
        with pytest.raises(NotDifferentiableError):
            st.jvp(1.0, None, None)
    assert pen.differentiability(0.5 * rho_star, xh, tau).differentiable is True


def test_l1_penalty_without_strict_complementarity_raises_naming_the_constraint():
    sc = _scene(11)
    xh, tau = sc.x_hat, sc.tau
    lam = od.projection(sc).forward(xh, sc.edge_weights, tau).y
    k = int(np.argmax(np.abs(lam)))
    pen = od.penalty(sc, "l1")
    rho = float(np.abs(lam[k]))  # |lambda_k| = rho: constraint k is weakly active
    verdict = pen.differentiability(rho, xh, tau)
    assert verdict.differentiable is False and f"constraint {k}" in verdict.reason
    with pytest.raises(NotDifferentiableError, match=f"constraint {k}"):
        pen.forward(rho, xh, tau).vjp(np.ones(sc.n_edges))


def test_l1_penalty_inactive_row_at_zero_residual_is_not_differentiable():
    # one cycle, rho < |lambda|: the constraint is released; choose tau so that C x = tau at the
    # released solution (r = 0 with sigma undetermined): a kink from the other side
    sc = Scene(node_ids=("a", "b", "c"), edges=np.array([(0, 1), (1, 2), (0, 2)]),
               states=np.zeros((3, 1)), x_hat=np.array([1.0, 0.0, 0.0])).replace_tau(np.array([0.0]))
    pen = od.penalty(sc, "l1")
    lam = od.projection(sc).forward(sc.x_hat, sc.edge_weights, sc.tau).y
    verdict = pen.differentiability(float(abs(lam[0])), sc.x_hat, sc.tau)
    assert verdict.differentiable is False
    assert pen.differentiability(0.5 * float(abs(lam[0])), sc.x_hat, sc.tau).differentiable is True


def test_connection_with_a_free_gauge_is_not_differentiable():
    sc = _scene(12, n=5, extra=2, d=2, offsets=True)
    A = sp.csr_array(([1.0], ([0], [0])), shape=(1, sc.n_nodes * 2))  # pins one coordinate of d = 2
    sc = sc.replace_anchors(A, np.zeros(1))
    layer = od.connection(sc)
    verdict = layer.differentiability(sc.offsets_or_zero, sc.edge_weights, np.zeros(1))
    assert verdict.differentiable is False and "gauge" in verdict.reason
    with pytest.raises(GaugeError):
        layer.forward(sc.offsets_or_zero, sc.edge_weights, np.zeros(1))


def test_hierarchy_rank_change_raises():
    sc = _scene(13)
    levels = [("first", np.array([[1.0, 0.0, 0.0]]), np.ones(1)),
              ("second", np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 1e-8]]), np.ones(2))]
    layer = od.hierarchy(sc, levels)
    assert layer.verdict.differentiable is False and "'second'" in layer.verdict.reason
    with pytest.raises(NotDifferentiableError, match="rank change"):
        layer.forward(np.ones(1), np.ones(2)).vjp(np.ones(3))
    robust = od.hierarchy(sc, [levels[0], ("second", np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 1.0]]), np.ones(2))])
    assert robust.verdict.differentiable is True
    with pytest.raises(InvalidValueError, match="levels"):
        od.hierarchy(sc)


def _box_then_goal():
    """Level 1: soft ``x1 <= h`` (``1/2 max(0, x1 - h)^2``); level 2: ``x -> b``."""
    from onnverify.programs import HierarchyLevel

    e1 = np.array([[1.0, 0.0]])
    return od.hierarchy(_scene(18), [HierarchyLevel("box", G=e1, h=np.ones(1)),
                                     HierarchyLevel("goal", np.eye(2), np.zeros(2))])


@pytest.mark.parametrize("b, x, dx_dh, dx_db1", [
    ((2.0, 0.5), (1.0, 0.5), (1.0, 0.0), (0.0, 0.0)),  # the bound holds x1 (multiplier 1 > 0)
    ((0.5, 0.5), (0.5, 0.5), (0.0, 0.0), (1.0, 0.0)),  # the bound is slack
])
def test_inequality_hierarchy_known_answers(b, x, dx_dh, dx_db1):
    layer = _box_then_goal()
    assert layer.data_names == ("h1", "b2")
    st = layer.forward(np.ones(1), np.array(b))
    np.testing.assert_allclose(st.x, x, atol=1e-7)
    np.testing.assert_allclose(st.jvp(np.ones(1), None), dx_dh, atol=1e-9)
    np.testing.assert_allclose(st.jvp(None, np.array([1.0, 0.0])), dx_db1, atol=1e-9)
    assert layer.differentiability(np.ones(1), np.array(b)).differentiable is True


def test_inequality_hierarchy_without_strict_complementarity_raises():
    from onnverify.programs import HierarchyLevel

    layer = _box_then_goal()
    # b1 = h: the bound is active at the goal level with multiplier 0 (weakly active)
    verdict = layer.differentiability(np.ones(1), np.array([1.0, 0.5]))
    assert verdict.differentiable is False and "row 0 of level 0" in verdict.reason
    with pytest.raises(NotDifferentiableError, match="row 0 of level 0"):
        layer.forward(np.ones(1), np.array([1.0, 0.5])).vjp(np.ones(2))
    # a soft row at the kink of max(0, x1 - h)^2 inside its own level
    e1 = np.array([[1.0, 0.0]])
    kink = od.hierarchy(_scene(18), [HierarchyLevel("both", e1, np.ones(1), e1, np.ones(1)),
                                     HierarchyLevel("goal", np.eye(2), np.zeros(2))])
    assert kink.differentiability(np.ones(1), np.ones(1), np.zeros(2)).differentiable is False
    assert kink.differentiability(np.ones(1), np.array([0.5]), np.zeros(2)).differentiable is True


def test_differentiability_is_a_frozen_verdict():
    v = od.projection(_scene(14)).differentiability(_scene(14).x_hat, _scene(14).edge_weights, _scene(14).tau)
    assert v.differentiable is True and bool(v) and np.isfinite(v.margin)
    with pytest.raises(AttributeError):
        v.differentiable = False  # type: ignore[misc]
    with pytest.raises(InvalidValueError, match="rigor"):
        od.Differentiability(True, "x", "sure", 1.0)


# ---------------------------------------------------------------------------- bad input
_SC = _scene(15)
_M, _Q = _SC.n_edges, _SC.n_constraints
_BAD = [
    ((np.ones(_M + 1), _SC.edge_weights, _SC.tau), ShapeError, r"x_hat: expected shape"),
    ((_SC.x_hat, _SC.edge_weights, np.ones(_Q + 2)), ShapeError, r"tau: expected shape"),
    ((np.full(_M, np.nan), _SC.edge_weights, _SC.tau), InvalidValueError, r"x_hat\[0\]: expected a finite"),
    ((_SC.x_hat, -_SC.edge_weights, _SC.tau), InvalidValueError, r"weights\[0\]: expected a weight > 0"),
    ((np.ones((3, _M)), np.ones((2, _M)), _SC.tau), ShapeError, r"batch size"),
    ((_SC.x_hat, "heavy", _SC.tau), InvalidValueError, r"weights"),
]


@pytest.mark.parametrize("data, error, pattern", _BAD)
def test_bad_data_raise_named_errors(data, error, pattern):
    with pytest.raises(error, match=pattern):
        od.projection(_SC).forward(*data)


def test_bad_cotangents_and_tangents_raise_named_errors():
    st = od.projection(_SC).forward(_SC.x_hat, _SC.edge_weights, _SC.tau)
    with pytest.raises(ShapeError, match=r"g_x: expected shape"):
        st.vjp(np.ones(_M + 1))
    with pytest.raises(InvalidValueError, match="g_x"):
        st.vjp(np.full(_M, np.inf))
    with pytest.raises(ShapeError, match=r"dx_hat: batched tangent"):
        st.jvp(np.ones((2, _M)), None, None)
    with pytest.raises(InvalidValueError, match="rho"):
        od.penalty(_SC).forward(-1.0, _SC.x_hat, _SC.tau)
    with pytest.raises(InvalidValueError, match="norm"):
        od.penalty(_SC, "linf")
    with pytest.raises(InvalidValueError, match="transforms=False"):
        od.connection(_SC).forward(_SC.offsets_or_zero, _SC.edge_weights, np.zeros(_SC.anchors[0].shape[0]),
                                   np.ones((_M, 2, 2)))


# ---------------------------------------------------------------------------- generic tools
def _cvxpy_cpl(sc):
    """CPL as a DPP problem in ``s = sqrt(w)`` and ``v = s * x_hat``: ``1/2 ||s*x - v||^2``."""
    import cvxpy as cp

    m, q = sc.n_edges, sc.n_constraints
    x = cp.Variable(m)
    s, v, tau = cp.Parameter(m, pos=True), cp.Parameter(m), cp.Parameter(q)
    prob = cp.Problem(cp.Minimize(0.5 * cp.sum_squares(cp.multiply(s, x) - v)), [sc.C.toarray() @ x == tau])
    assert prob.is_dpp()
    return prob, x, s, v, tau


def _to_sv(sc, g):
    """Our ``(g_x_hat, g_w, g_tau)`` as the cotangents of ``(s, v, tau)``: ``w = s^2``, ``x_hat = v/s``."""
    gx, gw, gt = g
    s = np.sqrt(sc.edge_weights)
    v = s * sc.x_hat
    return gx * (-v / s**2) + gw * 2 * s, gx / s, gt


def test_cpl_gradients_match_cvxpy_diffcp():
    import cvxpy as cp

    sc = _scene(16, n=5, extra=3)
    g = np.random.default_rng(3).normal(size=sc.n_edges)
    ours = _to_sv(sc, od.projection(sc).vjp(sc.x_hat, sc.edge_weights, sc.tau, g))
    prob, x, s, v, tau = _cvxpy_cpl(sc)
    s.value, v.value, tau.value = np.sqrt(sc.edge_weights), np.sqrt(sc.edge_weights) * sc.x_hat, sc.tau
    prob.solve(solver=cp.SCS, requires_grad=True, eps=1e-10, max_iters=20000)
    x.gradient = g
    prob.backward()
    for a, b in zip(ours, (s.gradient, v.gradient, tau.gradient)):
        np.testing.assert_allclose(a, b, atol=1e-6 * (1 + np.abs(a).max()))


@pytest.mark.slow  # building a CvxpyLayer and its first jax.grad take ~10 s on a loaded 2-core machine
def test_cpl_gradients_match_cvxpylayers():
    try:
        import jax
        from cvxpylayers.jax import CvxpyLayer
    except ImportError as err:  # CI installs both: a skip there would hide a missing dependency
        if _IN_CI:
            raise
        pytest.skip(f"cvxpylayers.jax not importable: {err}")
    jax.config.update("jax_enable_x64", True)
    sc = _scene(17, n=5, extra=3)
    g = np.random.default_rng(4).normal(size=sc.n_edges)
    ours = _to_sv(sc, od.projection(sc).vjp(sc.x_hat, sc.edge_weights, sc.tau, g))
    prob, x, s, v, tau = _cvxpy_cpl(sc)
    layer = CvxpyLayer(prob, parameters=[s, v, tau], variables=[x])
    sv = np.sqrt(sc.edge_weights)

    def loss(s_, v_, t_):
        (sol,) = layer(s_, v_, t_, solver_args={"eps": 1e-10, "max_iters": 20000})
        return sol @ g

    theirs = jax.grad(loss, argnums=(0, 1, 2))(sv, sv * sc.x_hat, sc.tau)
    for a, b in zip(ours, theirs):
        np.testing.assert_allclose(a, np.asarray(b), atol=1e-6 * (1 + np.abs(a).max()))


def test_one_constraint_l1_and_l2_penalties_agree_with_their_gradients():
    # q = 1: ||r||_1 = ||r||_2, so both layers solve the same program in every regime
    sc = _scene(19, n=4, extra=1)
    assert sc.n_constraints == 1
    lam = od.projection(sc).forward(sc.x_hat, sc.edge_weights, sc.tau).y
    g = np.random.default_rng(6).normal(size=sc.n_edges)
    for rho in (0.4 * abs(lam[0]), 2.5 * abs(lam[0])):
        s1, s2 = (od.penalty(sc, norm).forward(rho, sc.x_hat, sc.tau) for norm in ("l1", "l2"))
        np.testing.assert_allclose(s1.x, s2.x, atol=1e-9)
        for a, b in zip(s1.vjp(g), s2.vjp(g)):
            np.testing.assert_allclose(a, b, atol=1e-8)


def test_batched_penalty_connection_and_hierarchy_equal_their_items():
    rng = np.random.default_rng(7)
    sc = _scene(20, offsets=True)
    pen = od.penalty(sc)
    rhos = np.array([0.5, 1.0, 50.0])
    st = pen.forward(rhos, sc.x_hat, sc.tau)
    G = rng.normal(size=(3, sc.n_edges))
    grho, gx, gt = st.vjp(G)
    assert grho.shape == (3,) and gx.shape == (sc.n_edges,) and gt.shape == (sc.n_constraints,)
    items = [pen.forward(r, sc.x_hat, sc.tau) for r in rhos]
    np.testing.assert_allclose(st.x, [it.x for it in items], atol=1e-12)
    np.testing.assert_allclose(gx, sum(it.vjp(G[i])[1] for i, it in enumerate(items)), atol=1e-10)
    ccl = od.connection(sc)
    a = np.asarray(sc.anchors[1], dtype=float)
    R = sc.offsets_or_zero + 0.1 * rng.normal(size=(3,) + sc.offsets_or_zero.shape)
    stc = ccl.forward(R, sc.edge_weights, a)
    assert stc.x.shape == (3, sc.n_nodes, sc.state_dim) and len(stc._factors) == 1
    np.testing.assert_allclose(stc.x[2], ccl.forward(R[2], sc.edge_weights, a).x, atol=1e-12)
    from onnverify.programs import build_paper_hierarchy

    prog = build_paper_hierarchy(_scene(21, n=4, extra=2, offsets=True))
    hl = od.hierarchy(prog)
    data = [prog.base[1]] + [lv.b for lv in prog.levels]
    B1 = data[1] + rng.normal(size=(2,) + data[1].shape)
    sth = hl.forward(data[0], B1, *data[2:])
    np.testing.assert_allclose(sth.x[1], hl.forward(data[0], B1[1], *data[2:]).x, atol=1e-12)


def test_an_inaccurate_forward_solve_is_undecided_and_refuses_a_gradient(monkeypatch):
    from onnverify.diff._kkt import EqualityKKT

    sc = _scene(22)
    args = (sc.x_hat, sc.edge_weights, sc.tau)
    real = EqualityKKT.solve

    def sloppy(self, a, b=None):  # a solver that claims success 1e-4 away from the answer
        u, v = real(self, a, b)
        return u + 1e-4, v

    monkeypatch.setattr(EqualityKKT, "solve", sloppy)
    layer = od.projection(sc)
    verdict = layer.differentiability(*args)
    assert verdict.differentiable is None and verdict.rigor == "none" and "inaccurate" in verdict.reason
    with pytest.raises(NotDifferentiableError, match="inaccurate"):
        layer.forward(*args).vjp(np.ones(sc.n_edges))
    with pytest.raises(NotDifferentiableError, match="inaccurate"):
        od.consensus(sc).forward(sc.x_hat, sc.edge_weights, 1e-3).jvp(np.ones(sc.n_edges), None, None)
