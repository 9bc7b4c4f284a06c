"""onnverify.layers.torch: torch.autograd.gradcheck (backward and forward mode) in float64 against
finite differences, the same cotangents as the numpy core, batched inputs, named errors (issue 16)."""

from __future__ import annotations

import os

import numpy as np
import pytest

if os.environ.get("CI") == "true":  # CI installs the test extra: a missing torch must fail there
    import torch
else:
    torch = pytest.importorskip("torch", reason="torch is not installed: pip install 'onnverify[torch]'")

import onnverify.diff as od  # noqa: E402
import onnverify.layers.torch as lt  # noqa: E402
from onnverify.errors import NotDifferentiableError, ShapeError  # noqa: E402
from onnverify.scene import Scene  # noqa: E402
from _diff_scenes import path_plus_chords  # noqa: E402


def _scene(seed: int = 0, *, n: int = 6, extra: int = 3) -> Scene:
    rng = np.random.default_rng(seed)
    edges = path_plus_chords(rng, n, extra)
    sc = Scene(node_ids=tuple(f"n{i}" for i in range(n)), edges=edges, states=rng.normal(size=(n, 2)))
    return sc.replace_tau(rng.normal(size=sc.n_constraints))


def _t(a, grad: bool = True) -> torch.Tensor:
    return torch.tensor(np.asarray(a, dtype=float), dtype=torch.float64, requires_grad=grad)


def test_projection_gradcheck_backward_and_forward_mode():
    sc = _scene(0)
    rng = np.random.default_rng(1)
    P = lt.Projection(sc)
    xh, w, t = _t(rng.normal(size=sc.n_edges)), _t(rng.uniform(0.5, 2.0, sc.n_edges)), _t(rng.normal(size=sc.n_constraints))
    assert torch.autograd.gradcheck(P, (xh, w, t), check_forward_ad=True)


def test_batched_inputs_gradcheck_and_share_one_graph():
    sc = _scene(2)
    rng = np.random.default_rng(3)
    P = lt.Projection(sc)
    X = _t(rng.normal(size=(2, sc.n_edges)))
    w = _t(rng.uniform(0.5, 2.0, sc.n_edges))
    W = _t(rng.uniform(0.5, 2.0, (2, sc.n_edges)))
    t = _t(rng.normal(size=sc.n_constraints))
    assert torch.autograd.gradcheck(P, (X, w, t), check_forward_ad=True)
    assert torch.autograd.gradcheck(P, (X, W, t))
    x = P(X, w, t)
    assert x.shape == (2, sc.n_edges) and x.dtype == torch.float64
    for i in range(2):
        torch.testing.assert_close(x[i], P(X[i], w, t), rtol=1e-12, atol=1e-12)


def test_backward_equals_the_core_vjp_and_autograd_of_a_training_loss():
    sc = _scene(4)
    rng = np.random.default_rng(5)
    xh, w, t = rng.normal(size=sc.n_edges), rng.uniform(0.5, 2.0, sc.n_edges), rng.normal(size=sc.n_constraints)
    target = rng.normal(size=sc.n_edges)
    wt = _t(w)
    x = lt.Projection(sc)(_t(xh, False), wt, _t(t, False))
    loss = torch.sum((x - torch.from_numpy(target)) ** 2)
    loss.backward()
    state = od.projection(sc).forward(xh, w, t)
    np.testing.assert_allclose(wt.grad.numpy(), state.vjp(2.0 * (state.x - target))[1], rtol=1e-12, atol=1e-13)


def test_consensus_penalty_connection_hierarchy_modules_gradcheck():
    sc = _scene(6)
    rng = np.random.default_rng(7)
    C = lt.Consensus(sc)
    assert torch.autograd.gradcheck(C, (_t(rng.normal(size=sc.n_edges)), _t(rng.uniform(0.5, 2.0, sc.n_edges)),
                                        _t(0.05)), check_forward_ad=True)
    Pn = lt.Penalty(sc)
    assert torch.autograd.gradcheck(Pn, (_t(80.0), _t(rng.normal(size=sc.n_edges)), _t(rng.normal(size=sc.n_constraints))))
    Cn = lt.Connection(sc)
    data = tuple(_t(rng.uniform(0.5, 2.0, s) if name == "weights" else rng.normal(size=s))
                 for name, s in Cn.core.data_shapes.items())
    assert torch.autograd.gradcheck(Cn, data, check_forward_ad=True)
    from onnverify.programs import build_paper_hierarchy

    H = lt.Hierarchy(build_paper_hierarchy(sc))
    data = tuple(_t(rng.normal(size=s)) for s in H.core.data_shapes.values())
    assert torch.autograd.gradcheck(H, data, check_forward_ad=True)


def test_ricci_loss_module_gradcheck():
    sc = _scene(8)
    rng = np.random.default_rng(9)
    for centered in (False, True):
        R = lt.RicciLoss(sc, centered=centered)
        assert torch.autograd.gradcheck(R, (_t(rng.uniform(0.5, 2.0, sc.n_edges)), _t(rng.uniform(0.5, 2.0, sc.n_nodes))))


def test_named_errors_through_torch():
    sc = _scene(10)
    rng = np.random.default_rng(11)
    P = lt.Projection(sc)
    w, t = _t(rng.uniform(0.5, 2.0, sc.n_edges)), _t(rng.normal(size=sc.n_constraints))
    with pytest.raises(ShapeError, match="x_hat"):
        P(_t(np.zeros(sc.n_edges + 1)), w, t)
    xh = rng.normal(size=sc.n_edges)
    rho_star = float(np.linalg.norm(od.projection(sc).forward(xh, sc.edge_weights, t.detach().numpy()).y))
    x = lt.Penalty(sc)(_t(rho_star), _t(xh), t)
    with pytest.raises(NotDifferentiableError, match="rho"):
        x.sum().backward()
