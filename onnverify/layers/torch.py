"""PyTorch adapters of the differentiable ONN layers (:mod:`onnverify.diff`): thin wrappers, float64.

``Projection(scene)`` is a ``torch.nn.Module`` with ``forward(x_hat, weights, tau) -> x`` (CPL);
``Consensus``, ``Connection``, ``Penalty`` and ``Hierarchy`` wrap the other layers, and
:class:`LayerModule` wraps any :class:`onnverify.diff.Layer`. One ``torch.autograd.Function``
(:class:`LayerFunction`) does the work:

- backward (``loss.backward()``, ``torch.autograd.grad``): the core's VJP on the state of the
  forward pass, so the forward factorization is reused (one more solve);
- forward-mode AD (``torch.autograd.forward_ad``, ``torch.func.jvp``): the core's JVP, also on
  the forward state.

Data may carry leading batch axes (one graph, many right-hand sides: a datum without them is
shared, and shared weights are factored once). The computation is in float64 on the CPU; the
result has the dtype and device of the first floating input (use float64 for gradients that
match finite differences). Undefined derivatives raise
:class:`onnverify.errors.NotDifferentiableError`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

import onnverify.diff as od
from onnverify.layers._batch import cotangents_like, flatten, flatten_cotangent, unflatten_output

__all__ = [
    "Connection",
    "Consensus",
    "Hierarchy",
    "LayerFunction",
    "LayerModule",
    "Penalty",
    "Projection",
    "RicciLoss",
]


def _np(t: Any) -> np.ndarray:
    if isinstance(t, torch.Tensor):
        return t.detach().to("cpu", torch.float64).numpy()
    return np.asarray(t, dtype=np.float64)


def _like(a: np.ndarray, ref: torch.Tensor | None) -> torch.Tensor:
    out = torch.from_numpy(np.array(a, dtype=np.float64, copy=True))  # writable, owned by torch
    if ref is not None:
        out = out.to(device=ref.device, dtype=ref.dtype if ref.dtype.is_floating_point else torch.float64)
    return out


class LayerFunction(torch.autograd.Function):
    """``x = core(*data)`` with the core's VJP as backward and its JVP as forward-mode rule.

    Call as ``LayerFunction.apply(core, *data)``; ``core`` is an :class:`onnverify.diff.Layer`.
    """

    @staticmethod
    def forward(ctx: Any, core: Any, *data: Any) -> torch.Tensor:  # type: ignore[override]
        """Solve the layer at ``data`` and keep its state for the derivatives."""
        arrays, batch = flatten(core, tuple(_np(d) for d in data))
        state = core.forward(*arrays)
        ref = next((d for d in data if isinstance(d, torch.Tensor) and d.dtype.is_floating_point), None)
        ctx.core, ctx.state, ctx.batch, ctx.ref = core, state, batch, ref
        ctx.refs = [d if isinstance(d, torch.Tensor) else None for d in data]
        return _like(unflatten_output(state.x, batch, core.output_shape), ref)

    @staticmethod
    def backward(ctx: Any, g_x: torch.Tensor) -> tuple:  # type: ignore[override]
        """``(None, dL/d data_1, ...)`` from the forward state (no refactorization)."""
        core, batch = ctx.core, ctx.batch
        grads = ctx.state.vjp(flatten_cotangent(_np(g_x), batch, core.output_shape))
        out = cotangents_like(grads, batch, core)
        return (None, *[None if r is None else _like(g, r) for g, r in zip(out, ctx.refs)])

    @staticmethod
    def jvp(ctx: Any, _core_tangent: Any, *tangents: Any) -> torch.Tensor:
        """``dx = J (d data_1, ...)`` from the forward state (``None`` tangents are zero)."""
        core, batch = ctx.core, ctx.batch
        flat = []
        for t, shape, shared in zip(tangents, core.data_shapes.values(), batch.shared):
            if t is None:
                flat.append(None)
                continue
            a = _np(t)
            if batch.batched and not shared:
                a = np.broadcast_to(a.reshape((1,) * (len(batch.batch_shape) + len(shape) - a.ndim) + a.shape),
                                    tuple(batch.batch_shape) + tuple(shape)).reshape((-1,) + tuple(shape))
            elif batch.batched:
                a = np.broadcast_to(a.reshape(shape), (int(np.prod(batch.batch_shape)),) + tuple(shape))
            else:
                a = a.reshape(shape)
            flat.append(a)
        dx = ctx.state.jvp(*flat)
        return _like(unflatten_output(dx, batch, core.output_shape), ctx.ref)


class LayerModule(torch.nn.Module):
    """A ``torch.nn.Module`` over a numpy layer ``core``: ``forward(*data) -> x``.

    Args:
        core: an :class:`onnverify.diff.Layer` (e.g. ``onnverify.diff.projection(scene)``).
    """

    def __init__(self, core: Any) -> None:
        super().__init__()
        self.core = core

    @property
    def data_names(self) -> tuple[str, ...]:
        """The names of the data, in ``forward``'s order."""
        return tuple(self.core.data_names)

    def forward(self, *data: Any) -> torch.Tensor:
        """The layer's solution ``x`` at ``data`` (tensors with optional leading batch axes)."""
        return LayerFunction.apply(self.core, *data)

    def extra_repr(self) -> str:
        return f"core={type(self.core).__name__}, data={self.data_names}"


class Projection(LayerModule):
    """CPL: ``x = argmin 1/2 ||x - x_hat||_W^2 s.t. Cx = tau`` (eq:contextual_constraint).

    Args:
        scene: the scene (graph and ``C``).
    """

    def __init__(self, scene: Any) -> None:
        super().__init__(od.projection(scene))

    def forward(self, x_hat: Any, weights: Any, tau: Any) -> torch.Tensor:  # type: ignore[override]
        """``x(x_hat, weights, tau)``: shapes ``(..., m)``, ``(..., m)``, ``(..., q)``."""
        return LayerFunction.apply(self.core, x_hat, weights, tau)


class Consensus(LayerModule):
    """Theorem 1's consensus fixed point ``x(x_hat, weights, eta)``.

    Args:
        scene: the scene (graph, ``C``, ``tau``).
    """

    def __init__(self, scene: Any) -> None:
        super().__init__(od.consensus(scene))

    def forward(self, x_hat: Any, weights: Any, eta: Any) -> torch.Tensor:  # type: ignore[override]
        """``x(x_hat, weights, eta)``; the derivative in ``eta`` is exactly zero (the fixed point does not move)."""
        return LayerFunction.apply(self.core, x_hat, weights, eta)


class Connection(LayerModule):
    """CCL, gauge-anchored (:func:`onnverify.diff.connection`), over that layer's data.

    Args:
        scene: the scene (graph, transforms, anchors).
        transforms: also differentiate in the transforms ``T_ij`` (a fourth datum).
    """

    def __init__(self, scene: Any, *, transforms: bool = False) -> None:
        super().__init__(od.connection(scene, transforms=transforms))


class Penalty(LayerModule):
    """The exact penalty (:func:`onnverify.diff.penalty`), data ``(rho, x_hat, tau)``.

    Args:
        scene: the scene.
        norm: ``"l2"`` (the paper's) or ``"l1"``.
    """

    def __init__(self, scene: Any, *, norm: str = "l2") -> None:
        super().__init__(od.penalty(scene, norm))


class Hierarchy(LayerModule):
    """The least-squares lexicographic hierarchy (:func:`onnverify.diff.hierarchy`).

    Args:
        *args: passed to :func:`onnverify.diff.hierarchy` (a program, or a scene and levels).
        **options: the keywords of :func:`onnverify.diff.hierarchy` (an unknown one raises TypeError there).
    """

    def __init__(self, *args: Any, **options: Any) -> None:
        super().__init__(od.hierarchy(*args, **options))


class _RicciFunction(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, edges: np.ndarray, n_nodes: int, centered: bool, we: torch.Tensor, wv: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        from onnverify.diff.losses import ricci_loss

        r = ricci_loss(edges, _np(we), _np(wv), n_nodes=n_nodes, centered=centered)
        ctx.grads = (_like(r.gradient["edge_weights"], we), _like(r.gradient["node_weights"], wv))
        return _like(np.asarray(r.value), we)

    @staticmethod
    def backward(ctx: Any, g: torch.Tensor) -> tuple:  # type: ignore[override]
        ge, gv = ctx.grads
        return None, None, None, g * ge, g * gv


class RicciLoss(torch.nn.Module):
    """``L_ricci(w(e), w(v)) = sum_e Ric_F(e)^2`` (eq:onn_ricci_loss) with its analytic gradient.

    Args:
        edges: an ``(m, 2)`` edge array or a scene.
        n_nodes: number of vertices (default from the scene or ``edges.max() + 1``).
        centered: the variance form ``L_ricci-internal``.
    """

    def __init__(self, edges: Any, *, n_nodes: int | None = None, centered: bool = False) -> None:
        super().__init__()
        self.edges = np.asarray(edges.edges if hasattr(edges, "edges") else edges)
        self.n_nodes = int(edges.n_nodes) if (n_nodes is None and hasattr(edges, "n_nodes")) else n_nodes
        self.centered = bool(centered)

    def forward(self, edge_weights: torch.Tensor, node_weights: torch.Tensor) -> torch.Tensor:
        """The loss, a 0-d tensor."""
        return _RicciFunction.apply(self.edges, self.n_nodes, self.centered, edge_weights, node_weights)
