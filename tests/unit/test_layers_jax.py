"""onnverify.layers.jax: jax.grad / jax.vjp / jax.jvp through the layers match the numpy core and
central finite differences in float64; jit, vmap and batched inputs; named errors (issue 16)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

if os.environ.get("CI") == "true":  # CI installs the test extra: a missing jax must fail there
    import jax
else:
    jax = pytest.importorskip("jax", reason="jax is not installed: pip install 'onnverify[jax]'")
import jax.numpy as jnp  # noqa: E402

import onnverify.diff as od  # noqa: E402
import onnverify.layers.jax as lj  # noqa: E402
from onnverify.errors import InvalidValueError, NotDifferentiableError, ShapeError  # noqa: E402
from onnverify.scene import Scene  # noqa: E402
from _diff_scenes import path_plus_chords  # noqa: E402


def _scene(seed: int = 0, *, n: int = 6, extra: int = 4) -> Scene:
    rng = np.random.default_rng(seed)
    edges = path_plus_chords(rng, n, extra)
    sc = Scene(node_ids=tuple(f"n{i}" for i in range(n)), edges=edges, states=rng.normal(size=(n, 2)))
    return sc.replace_tau(rng.normal(size=sc.n_constraints))


def _data(sc: Scene, seed: int = 1):
    rng = np.random.default_rng(seed)
    return rng.normal(size=sc.n_edges), rng.uniform(0.5, 2.0, sc.n_edges), rng.normal(size=sc.n_constraints)


def _fd_grad(f, args, slot: int, h: float = 1e-6) -> np.ndarray:
    z = np.array(args[slot], dtype=float)
    g = np.zeros_like(z)
    for k in np.ndindex(z.shape):
        e = np.zeros_like(z)
        e[k] = h
        lo, hi = list(args), list(args)
        hi[slot], lo[slot] = z + e, z - e
        g[k] = (float(f(*hi)) - float(f(*lo))) / (2 * h)
    return g


def test_import_onnverify_layers_imports_neither_jax_nor_torch():
    code = "import sys, onnverify.layers; assert 'jax' not in sys.modules and 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_grad_matches_core_vjp_and_finite_differences_in_float64():
    sc = _scene(0)
    xh, w, t = _data(sc)
    f = lj.projection(sc)
    target = np.linspace(-1.0, 1.0, sc.n_edges)

    def loss(a, b, c):
        return jnp.sum((f(a, b, c) - target) ** 2)

    grads = jax.grad(loss, argnums=(0, 1, 2))(xh, w, t)
    assert all(g.dtype == jnp.float64 for g in grads)
    state = od.projection(sc).forward(xh, w, t)
    core = state.vjp(2.0 * (state.x - target))
    for g, c in zip(grads, core):
        np.testing.assert_allclose(np.asarray(g), c, rtol=1e-12, atol=1e-12)
    layer = od.projection(sc)

    def loss_np(a, b, c):
        return float(np.sum((layer.forward(a, b, c).x - target) ** 2))

    for slot in range(3):
        fd = _fd_grad(loss_np, (xh, w, t), slot)
        assert np.linalg.norm(np.asarray(grads[slot]) - fd) <= 1e-6 * (1 + np.linalg.norm(fd))


def test_jit_gives_the_same_values_and_gradients():
    sc = _scene(2)
    xh, w, t = _data(sc, 3)
    f = lj.projection(sc)
    loss = lambda a, b, c: jnp.sum(jnp.sin(f(a, b, c)))  # noqa: E731
    g0 = jax.grad(loss, argnums=(0, 1, 2))(xh, w, t)
    g1 = jax.jit(jax.grad(loss, argnums=(0, 1, 2)))(xh, w, t)
    for a, b in zip(g0, g1):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13)
    np.testing.assert_allclose(np.asarray(jax.jit(f)(xh, w, t)), od.projection(sc).forward(xh, w, t).x, rtol=1e-13)


def test_batched_axis_and_vmap_agree_with_per_item_calls():
    sc = _scene(4)
    xh, w, t = _data(sc, 5)
    rng = np.random.default_rng(6)
    X, W = rng.normal(size=(3, sc.n_edges)), rng.uniform(0.5, 2.0, (3, sc.n_edges))
    f = lj.projection(sc)
    per_item = np.stack([np.asarray(f(X[i], w, t)) for i in range(3)])
    np.testing.assert_allclose(np.asarray(f(X, w, t)), per_item, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(jax.vmap(f, in_axes=(0, None, None))(X, w, t)), per_item, rtol=1e-12, atol=1e-12)
    # gradients: the batch axis in the data (one factor) == vmap == the sum of per-item gradients
    loss_b = lambda a, b, c: jnp.sum(f(a, b, c) ** 2)  # noqa: E731
    gb = jax.grad(loss_b, argnums=(0, 1, 2))(X, w, t)
    gv = jax.grad(lambda a, b, c: jnp.sum(jax.vmap(f, in_axes=(0, None, None))(a, b, c) ** 2), argnums=(0, 1, 2))(X, w, t)
    gi = [jax.grad(loss_b, argnums=(0, 1, 2))(X[i], w, t) for i in range(3)]
    for k in range(3):
        np.testing.assert_allclose(np.asarray(gb[k]), np.asarray(gv[k]), rtol=1e-11, atol=1e-12)
    np.testing.assert_allclose(np.asarray(gb[1]), sum(np.asarray(g[1]) for g in gi), rtol=1e-11)
    # per-example gradients of shared weights (vmap of grad) and batched weights
    pe = jax.vmap(jax.grad(loss_b, argnums=1), in_axes=(0, None, None))(X, w, t)
    np.testing.assert_allclose(np.asarray(pe), np.stack([np.asarray(g[1]) for g in gi]), rtol=1e-11)
    gw = jax.grad(loss_b, argnums=1)(X, W, t)
    assert gw.shape == W.shape
    np.testing.assert_allclose(np.asarray(gw[1]), np.asarray(jax.grad(loss_b, argnums=1)(X[1], W[1], t)), rtol=1e-11)


def test_forward_mode_jvp_and_jacfwd_match_reverse_mode():
    sc = _scene(7)
    xh, w, t = _data(sc, 8)
    fr, ff = lj.projection(sc), lj.projection(sc, mode="forward")
    rng = np.random.default_rng(9)
    u = (rng.normal(size=xh.shape), rng.normal(size=w.shape), rng.normal(size=t.shape))
    v = rng.normal(size=sc.n_edges)
    x, dx = jax.jvp(ff, (xh, w, t), u)
    _, pull = jax.vjp(fr, xh, w, t)
    # <v, J u> both ways
    lhs = float(v @ np.asarray(dx))
    rhs = sum(float(np.asarray(a) @ b) for a, b in zip(pull(jnp.asarray(v)), u))
    assert abs(lhs - rhs) <= 1e-10 * (1 + abs(lhs))
    np.testing.assert_allclose(np.asarray(jax.jacfwd(ff, argnums=1)(xh, w, t)),
                               np.asarray(jax.jacrev(fr, argnums=1)(xh, w, t)), rtol=1e-10, atol=1e-12)
    with pytest.raises(TypeError):  # a custom_vjp has no forward mode: JAX says so, no silent zero
        jax.jvp(fr, (xh, w, t), u)


def test_consensus_layer_gradient_in_eta_is_zero_and_x_hat_matches_fd():
    sc = _scene(10)
    xh, w, _ = _data(sc, 11)
    f = lj.consensus(sc)
    loss = lambda a, b, e: jnp.sum(f(a, b, e) ** 2)  # noqa: E731
    g = jax.grad(loss, argnums=(0, 1, 2))(xh, w, 0.05)
    assert float(g[2]) == 0.0
    layer = od.consensus(sc)
    fd = _fd_grad(lambda a, b, e: float(np.sum(layer.forward(a, b, e).x ** 2)), (xh, w, 0.05), 0)
    assert np.linalg.norm(np.asarray(g[0]) - fd) <= 1e-6 * (1 + np.linalg.norm(fd))


def test_penalty_connection_hierarchy_layers_through_jax_match_core():
    sc = _scene(12)
    rng = np.random.default_rng(13)
    pen = od.penalty(sc)
    rho, xh, t = 50.0, rng.normal(size=sc.n_edges), rng.normal(size=sc.n_constraints)
    g = jax.grad(lambda *a: jnp.sum(lj.penalty(sc)(*a) ** 2), argnums=(0, 1, 2))(rho, xh, t)
    st = pen.forward(rho, xh, t)
    for a, b in zip(g, st.vjp(2.0 * st.x)):
        np.testing.assert_allclose(np.asarray(a), b, rtol=1e-10, atol=1e-12)
    con = od.connection(sc)
    data = [rng.normal(size=s) if name != "weights" else rng.uniform(0.5, 2.0, s)
            for name, s in con.data_shapes.items()]
    fc = lj.connection(sc)
    gc = jax.grad(lambda *a: jnp.sum(fc(*a) ** 2), argnums=tuple(range(len(data))))(*data)
    stc = con.forward(*data)
    for a, b in zip(gc, stc.vjp(2.0 * stc.x)):
        np.testing.assert_allclose(np.asarray(a), b, rtol=1e-10, atol=1e-12)
    from onnverify.programs import build_paper_hierarchy

    program = build_paper_hierarchy(sc)
    hier = od.hierarchy(program)
    data = [rng.normal(size=s) for s in hier.data_shapes.values()]
    gh = jax.grad(lambda *a: jnp.sum(lj.hierarchy(program)(*a) ** 2), argnums=tuple(range(len(data))))(*data)
    sth = hier.forward(*data)
    for a, b in zip(gh, sth.vjp(2.0 * sth.x)):
        np.testing.assert_allclose(np.asarray(a), b, rtol=1e-10, atol=1e-12)
    with pytest.raises(TypeError, match="rank_tol"):
        lj.hierarchy(sc, ("consensus",), rank_tol=1e-3)


def test_ricci_and_context_losses_match_the_numpy_gradients():
    from onnverify.diff.losses import context_loss, ricci_loss

    sc = _scene(14)
    rng = np.random.default_rng(15)
    we, wv = rng.uniform(0.5, 2.0, sc.n_edges), rng.uniform(0.5, 2.0, sc.n_nodes)
    fr = lj.ricci_loss(sc)
    ref = ricci_loss(sc.edges, we, wv, n_nodes=sc.n_nodes)
    assert abs(float(fr(we, wv)) - ref.value) <= 1e-12 * ref.value
    ge, gv = jax.grad(fr, argnums=(0, 1))(we, wv)
    np.testing.assert_allclose(np.asarray(ge), ref.gradient["edge_weights"], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(gv), ref.gradient["node_weights"], rtol=1e-12)
    x, t = rng.normal(size=sc.n_edges), rng.normal(size=sc.n_constraints)
    gx, gt = jax.grad(lj.context_loss(sc), argnums=(0, 1))(x, t)
    c = context_loss(x, sc.C, t)
    np.testing.assert_allclose(np.asarray(gx), c.gradient["x"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(gt), c.gradient["tau"], rtol=1e-12, atol=1e-12)


def test_undefined_derivative_and_bad_input_are_named_errors():
    sc = _scene(16)
    xh, w, t = _data(sc, 17)
    with pytest.raises(InvalidValueError, match="mode"):
        lj.projection(sc, mode="sideways")
    with pytest.raises(ShapeError, match="x_hat"):
        lj.projection(sc)(np.zeros(sc.n_edges + 1), w, t)
    # the l2 penalty at its kink rho = rho* = ||lambda*||: the core's named error comes back
    w0 = sc.edge_weights
    rho_star = float(np.linalg.norm(od.projection(sc).forward(xh, w0, t).y))
    with pytest.raises(NotDifferentiableError, match="rho"):
        od.penalty(sc).forward(rho_star, xh, t).vjp(np.ones(sc.n_edges))
    # JAX wraps a callback's exception; its message carries the named error, never a number
    with pytest.raises(Exception, match="NotDifferentiableError"):
        jax.grad(lambda *a: jnp.sum(lj.penalty(sc)(*a)), argnums=1)(rho_star, xh, t)
