"""onnverify.diff.losses: the paper's losses and their analytic gradients, against finite
differences (hypothesis), closed forms and onnverify.topology's own values (issue 16)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hst

from onnverify.diff.losses import (
    connection_loss,
    consensus_loss,
    context_loss,
    forman_ricci_vjp,
    ricci_loss,
    total_loss,
)
from onnverify.errors import InvalidValueError, ShapeError
from onnverify.scene import Scene

from _diff_scenes import path_plus_chords
from onnverify.topology import forman_ricci
from onnverify.topology import ricci_internal_loss as topo_ricci_internal
from onnverify.topology import ricci_loss as topo_ricci


def _scene(seed: int, *, n: int = 6, extra: int = 3, d: int = 2, transforms: bool = False) -> Scene:
    rng = np.random.default_rng(seed)
    edges = path_plus_chords(rng, n, extra)
    m = len(edges)
    T = None
    if transforms:
        T = np.stack([np.linalg.qr(rng.normal(size=(d, d)))[0] for _ in range(m)])
    sc = Scene(node_ids=tuple(f"n{i}" for i in range(n)), edges=edges, states=rng.normal(size=(n, d)),
               edge_weights=rng.uniform(0.5, 2.0, m), node_weights=rng.uniform(0.5, 2.0, n),
               x_hat=rng.normal(size=m), transforms=T, offsets=0.2 * rng.normal(size=(m, d)) if transforms else None)
    return sc.replace_tau(rng.normal(size=sc.n_constraints))


def _fd(f, z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    g = np.zeros_like(z, dtype=float)
    for k in np.ndindex(z.shape):
        e = np.zeros_like(z, dtype=float)
        e[k] = h
        g[k] = (f(z + e) - f(z - e)) / (2 * h)
    return g


def _close(a: np.ndarray, b: np.ndarray, rel: float = 1e-6) -> bool:
    return float(np.linalg.norm(a - b)) <= rel * (1.0 + float(np.linalg.norm(b)))


# ------------------------------------------------------------------------- known answers
def test_unit_weights_curvature_is_four_minus_degrees_and_values_match_topology():
    sc = _scene(0)
    deg = np.bincount(sc.edges.ravel(), minlength=sc.n_nodes)
    ric, _, _ = forman_ricci_vjp(sc.edges, np.zeros(sc.n_edges), np.ones(sc.n_edges), np.ones(sc.n_nodes), n_nodes=sc.n_nodes)
    np.testing.assert_array_equal(ric, 4.0 - deg[sc.edges[:, 0]] - deg[sc.edges[:, 1]])
    we, wv = sc.edge_weights, sc.node_weights
    np.testing.assert_allclose(forman_ricci_vjp(sc.edges, np.zeros(sc.n_edges), we, wv, n_nodes=sc.n_nodes)[0],
                               forman_ricci(sc.edges, we, wv, n_nodes=sc.n_nodes), rtol=1e-14)
    assert ricci_loss(sc).value == pytest.approx(topo_ricci(sc.edges, we, wv, n_nodes=sc.n_nodes), rel=1e-14)
    assert ricci_loss(sc, centered=True).value == pytest.approx(topo_ricci_internal(sc.edges, we, wv, n_nodes=sc.n_nodes), rel=1e-14)


def test_ricci_gradient_of_a_single_edge_in_closed_form():
    # one edge, no neighbours: Ric = w_i + w_j (eq:forman_ricci), L = (w_i + w_j)^2
    r = ricci_loss(np.array([[0, 1]]), [3.0], [0.5, 2.0], n_nodes=2)
    assert r.value == pytest.approx(6.25)
    np.testing.assert_allclose(r.gradient["edge_weights"], [0.0], atol=1e-14)
    np.testing.assert_allclose(r.gradient["node_weights"], [5.0, 5.0], rtol=1e-14)


def test_context_loss_closed_form_and_zero_on_the_constraint_set():
    sc = _scene(1)
    rng = np.random.default_rng(2)
    x = rng.normal(size=sc.n_edges)
    r = context_loss(x, sc.C, sc.tau)
    res = sc.C @ x - sc.tau
    assert r.value == pytest.approx(float(res @ res), rel=1e-14)
    feasible = np.linalg.lstsq(sc.C.toarray(), sc.tau, rcond=None)[0]
    z = context_loss(feasible, sc.C, sc.tau)
    assert z.value <= 1e-20 and np.abs(z.gradient["x"]).max() <= 1e-9


def test_total_loss_is_the_weighted_sum_of_its_terms_with_the_paper_defaults():
    sc = _scene(3, transforms=True)
    x = np.random.default_rng(4).normal(size=sc.n_edges)
    t = total_loss(x, sc)
    assert t.value == pytest.approx(t.terms["consensus"] + t.terms["connection"] + t.terms["context"], rel=1e-14)
    t2 = total_loss(x, sc, lambda_consensus=0.5, lambda_connection=2.0, lambda_context=3.0, lambda_ricci=0.1)
    expected = 0.5 * t.terms["consensus"] + 2.0 * t.terms["connection"] + 3.0 * t.terms["context"] + 0.1 * t.terms["ricci"]
    assert t2.value == pytest.approx(expected, rel=1e-14)
    assert t.terms["consensus"] == pytest.approx(consensus_loss(x, sc).value, rel=1e-14)


# ------------------------------------------------------------- gradients vs finite differences
@settings(max_examples=15)
@given(seed=hst.integers(0, 10_000), centered=hst.booleans())
def test_ricci_gradient_matches_central_differences(seed, centered):
    sc = _scene(seed, n=5 + seed % 3, extra=1 + seed % 4)
    we, wv = sc.edge_weights, sc.node_weights
    r = ricci_loss(sc.edges, we, wv, n_nodes=sc.n_nodes, centered=centered)
    fe = _fd(lambda z: ricci_loss(sc.edges, z, wv, n_nodes=sc.n_nodes, centered=centered).value, we)
    fv = _fd(lambda z: ricci_loss(sc.edges, we, z, n_nodes=sc.n_nodes, centered=centered).value, wv)
    assert _close(r.gradient["edge_weights"], fe) and _close(r.gradient["node_weights"], fv)


@settings(max_examples=10)
@given(seed=hst.integers(0, 10_000))
def test_total_loss_gradients_match_central_differences(seed):
    sc = _scene(seed, transforms=True)
    rng = np.random.default_rng(seed + 1)
    data = {"states": sc.states, "x_hat": sc.x_hat, "edge_weights": sc.edge_weights,
            "node_weights": sc.node_weights, "tau": sc.tau}
    lam = dict(lambda_consensus=0.7, lambda_connection=1.3, lambda_context=0.9, lambda_ricci=0.2)
    x = rng.normal(size=sc.n_edges)
    t = total_loss(x, sc, **data, **lam)
    assert _close(t.gradient["x"], _fd(lambda z: total_loss(z, sc, **data, **lam).value, x))
    for name, value in data.items():
        fd = _fd(lambda z, name=name: total_loss(x, sc, **{**data, name: z}, **lam).value, np.asarray(value, dtype=float))
        assert _close(t.gradient[name], fd), name


def test_connection_loss_gradient_in_offsets_and_zero_on_a_consistent_connection():
    sc = _scene(5, transforms=True)
    S = sc.states
    c = connection_loss(S, sc)
    fd = _fd(lambda z: connection_loss(S, sc, offsets=z).value, np.asarray(sc.offsets, dtype=float))
    assert _close(c.gradient["offsets"], fd)
    # offsets chosen so that every residual T_ij S_j - S_i - r_ij is zero: the loss and its gradient vanish
    i, j = sc.edges[:, 0], sc.edges[:, 1]
    r = np.einsum("eab,eb->ea", sc.transforms, S[j]) - S[i]
    z = connection_loss(S, sc, offsets=r)
    assert z.value <= 1e-24 and np.abs(z.gradient["states"]).max() <= 1e-12


# ------------------------------------------------------------------------------ bad input
@pytest.mark.parametrize("call, error, match", [
    (lambda sc: ricci_loss(sc.edges, -np.ones(sc.n_edges), n_nodes=sc.n_nodes), InvalidValueError, "edge_weight"),
    (lambda sc: ricci_loss(sc.edges, np.ones(sc.n_edges + 1), n_nodes=sc.n_nodes), ShapeError, "edge_weight"),
    (lambda sc: context_loss(np.ones(sc.n_edges), sc.C, np.ones(sc.n_constraints + 1)), ShapeError, "tau"),
    (lambda sc: context_loss(np.ones(sc.n_edges + 2), sc.C, sc.tau), ShapeError, "C"),
    (lambda sc: context_loss(np.full(sc.n_edges, np.nan), sc.C, sc.tau), InvalidValueError, "x"),
    (lambda sc: consensus_loss(np.ones(sc.n_edges), sc, edge_weights=np.zeros(sc.n_edges)), InvalidValueError, "edge_weights"),
    (lambda sc: connection_loss(np.ones((sc.n_nodes, 5)), sc), ShapeError, "states"),
    (lambda sc: total_loss(np.ones(sc.n_edges), sc, lambda_ricci=-1.0), InvalidValueError, "lambda_ricci"),
    (lambda sc: total_loss(np.ones(sc.n_edges), sc, lambda_context=float("nan")), InvalidValueError, "lambda_context"),
])
def test_bad_input_is_a_named_error(call, error, match):
    with pytest.raises(error, match=match):
        call(_scene(6))
