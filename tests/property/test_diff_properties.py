"""Property tests of onnverify.diff (issue 16): every JVP against central finite differences
(relative error below 1e-6 on well-conditioned inputs) and ``<g, J u>`` computed both ways
(VJP/JVP consistency), for CPL, consensus, CCL, both exact penalties and the hierarchy."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import onnverify.diff as od
from onnverify import strategies as ost

_H = 1e-6  # central-difference step: truncation ~h^2, round-off ~eps/h, both far below 1e-6
_REL = 1e-6


def _directions(layer, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.normal(size=shape) for shape in layer.data_shapes.values()]


def _check(layer, data, seed: int, *, scale_tangents=None) -> None:
    """FD of ``x`` along a random direction of every datum at once, against the JVP; then
    ``<g, J u> = <J' g, u>`` with the VJP of a random ``g``."""
    u = _directions(layer, seed)
    if scale_tangents is not None:
        u = [t * s for t, s in zip(u, scale_tangents)]
    st_ = layer.forward(*data)
    jv = np.asarray(st_.jvp(*u))
    plus = layer.forward(*[d + _H * t for d, t in zip(data, u)]).x
    minus = layer.forward(*[d - _H * t for d, t in zip(data, u)]).x
    fd = (plus - minus) / (2 * _H)
    err = np.linalg.norm(fd - jv)
    assert err <= _REL * np.linalg.norm(jv) + 1e-9, (err, np.linalg.norm(jv))
    g = np.random.default_rng(seed + 1).normal(size=np.shape(st_.x))
    grads = st_.vjp(g)
    assert len(grads) == len(u)
    for gr, t in zip(grads, u):
        assert np.shape(gr) == np.shape(t)
    lhs = float(np.sum(g * jv))
    rhs = float(sum(np.sum(gr * t) for gr, t in zip(grads, u)))
    assert abs(lhs - rhs) <= 1e-10 * (1.0 + abs(lhs) + np.linalg.norm(g) * np.linalg.norm(jv))


_SEEDS = st.integers(0, 2**31 - 1)


@given(ost.scenes(min_nodes=3, max_nodes=9), _SEEDS)
def test_cpl_vjp_jvp_finite_differences(scene, seed):
    layer = od.projection(scene)
    _check(layer, (scene.x_hat, scene.edge_weights, scene.tau), seed, scale_tangents=(1.0, 0.3, 1.0))


@given(ost.scenes(min_nodes=3, max_nodes=8), st.floats(0.1, 1.9), _SEEDS)
def test_consensus_vjp_jvp_finite_differences(scene, fraction, seed):
    layer = od.consensus(scene)
    eta = fraction / 2.0 * float(layer.eta_max(scene.edge_weights * 1.1))  # stays admissible under FD
    _check(layer, (scene.x_hat, scene.edge_weights, np.float64(eta)), seed, scale_tangents=(1.0, 0.3, 1.0))


@settings(max_examples=20)
@given(ost.scenes(min_nodes=3, max_nodes=7, offsets=True, transforms="consistent"), st.booleans(), _SEEDS)
def test_ccl_vjp_jvp_finite_differences(scene, twist, seed):
    if twist and scene.state_dim >= 2:  # a non-trivial holonomy: ker L_conn shrinks, still anchored
        T = np.array(scene.transforms)
        e = int(scene.forest.nontree_edges[0])
        c, s = np.cos(0.7), np.sin(0.7)
        T[e, :2, :2] = np.array([[c, -s], [s, c]]) @ T[e, :2, :2]
        scene = scene.replace_transforms(T, scene.offsets)
    layer = od.connection(scene, transforms=True)
    A, a = scene.anchors
    data = (scene.offsets_or_zero, scene.edge_weights, np.asarray(a, dtype=float),
            np.array(scene.transforms_or_identity))
    assume(layer.differentiability(*data).margin > 1e-6)
    _check(layer, data, seed, scale_tangents=(1.0, 0.3, 1.0, 0.3))


@settings(max_examples=20)
@given(ost.scenes(min_nodes=4, max_nodes=8), st.sampled_from([0.3, 0.7, 1.6, 3.0]),
       st.sampled_from(["l2", "l1"]), _SEEDS)
def test_penalty_vjp_jvp_finite_differences(scene, factor, norm, seed):
    layer = od.penalty(scene, norm)
    y = od.projection(scene).forward(scene.x_hat, scene.edge_weights, scene.tau).y
    dual = float(np.linalg.norm(y, 2 if norm == "l2" else np.inf))
    assume(dual > 1e-3)
    data = (np.float64(factor * dual), scene.x_hat, scene.tau)
    verdict = layer.differentiability(*data)
    assert verdict.differentiable is not None, verdict
    # FD steps of 1e-6 must not cross a kink
    assume(verdict.margin > 1e-3)
    assert verdict.differentiable is True
    _check(layer, data, seed, scale_tangents=(0.1 * dual, 1.0, 1.0))


@settings(max_examples=15)
@given(ost.scenes(min_nodes=3, max_nodes=6, offsets=True), st.booleans(), _SEEDS)
def test_hierarchy_vjp_jvp_finite_differences(scene, constrained, seed):
    from onnverify.programs import build_paper_hierarchy

    prog = build_paper_hierarchy(scene, constrained=constrained)
    layer = od.hierarchy(prog)
    assert layer.verdict.differentiable is True
    data = [prog.base[1]] + [lv.b for lv in prog.levels]
    E = prog.base[0]
    u = _directions(layer, seed)
    u[0] = E @ np.random.default_rng(seed).normal(size=E.shape[1])  # keep E x = e consistent
    st_ = layer.forward(*data)
    jv = st_.jvp(*u)
    fd = (layer.forward(*[d + _H * t for d, t in zip(data, u)]).x
          - layer.forward(*[d - _H * t for d, t in zip(data, u)]).x) / (2 * _H)
    assert np.linalg.norm(fd - jv) <= _REL * np.linalg.norm(jv) + 1e-9
    g = np.random.default_rng(seed + 1).normal(size=layer.n_vars)
    grads = st_.vjp(g)
    assert abs(float(g @ jv) - sum(float(gr @ t) for gr, t in zip(grads, u))) <= 1e-9 * (1 + np.linalg.norm(jv))


@settings(max_examples=12)
@given(_SEEDS)
def test_inequality_hierarchy_vjp_jvp_finite_differences(seed):
    from onnverify.programs import HierarchyLevel
    from onnverify.scene import Scene

    rng = np.random.default_rng(seed)
    n = 4
    levels = [HierarchyLevel("track", rng.normal(size=(2, n)), rng.normal(size=2)),
              HierarchyLevel("box", G=np.vstack([np.eye(n), -np.eye(n)]), h=rng.uniform(0.1, 1.0, 2 * n)),
              HierarchyLevel("rest", np.eye(n), rng.normal(size=n))]
    scene = Scene(node_ids=("a", "b", "c"), edges=np.array([(0, 1), (1, 2), (0, 2)]), states=np.zeros((3, 1)))
    layer = od.hierarchy(scene, levels, inequalities=(np.ones((1, n)), np.array([rng.uniform(-0.5, 0.5)])))
    data = [levels[0].b, levels[1].h, levels[2].b, layer.program.base_inequalities[1]]
    verdict = layer.differentiability(*data)
    assert verdict.differentiable is not None, verdict
    assume(verdict.differentiable and verdict.margin > 1e-3)
    _check(layer, data, seed)
