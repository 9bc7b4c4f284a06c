"""JAX adapters of the differentiable ONN layers (:mod:`onnverify.diff`): thin wrappers, float64.

``projection(scene)`` returns ``f(x_hat, weights, tau) -> x`` (CPL); ``consensus``, ``connection``,
``penalty`` and ``hierarchy`` return the same kind of function over their layer's data, and
:func:`layer` wraps any :class:`onnverify.diff.Layer`. The numpy core runs through
:func:`jax.pure_callback`, so the functions work under ``jax.jit`` and ``jax.vmap`` (the callback
is called once with the whole batch: ``vmap_method="expand_dims"``; a datum the ``vmap`` does not
map over stays shared, so the graph is factored once).

What is supported:

- ``mode="reverse"`` (default): a :func:`jax.custom_vjp`; ``jax.grad``, ``jax.vjp``,
  ``jax.jacrev`` work; ``jax.jvp`` does not (JAX cannot push tangents through a custom VJP). The
  backward pass calls the core once more with the data (one factorization and two solves): the
  factor of the forward pass cannot cross a ``jit`` boundary. :class:`onnverify.layers.torch`
  keeps it.
- ``mode="forward"``: a :func:`jax.custom_jvp` whose tangent rule is the core's JVP; ``jax.jvp``,
  ``jax.jacfwd`` work, ``jax.grad`` does not (a callback cannot be transposed). The primal and
  the tangent come from two callbacks (two forward solves).

float64: importing this module sets ``jax_enable_x64`` (the core computes in float64 and a float32
result would lose the derivative's accuracy). Inputs are cast to float64.

Bad shapes raise :class:`onnverify.errors.ShapeError` when the function is traced. Errors found by
the core at run time (a weight <= 0, :class:`onnverify.errors.NotDifferentiableError` where the
derivative does not exist) come back from the callback as JAX's ``JaxRuntimeError`` (JAX wraps
every callback exception), whose message carries the named error and its reason; call the core's
``layer.differentiability(...)`` first to test a point without an exception.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

import onnverify.diff as od
from onnverify.errors import InvalidValueError, ShapeError
from onnverify.layers._batch import cotangents_like, flatten, flatten_cotangent, unflatten_output

jax.config.update("jax_enable_x64", True)

__all__ = [
    "connection",
    "consensus",
    "context_loss",
    "hierarchy",
    "layer",
    "penalty",
    "projection",
    "ricci_loss",
]

_MODES = ("reverse", "forward")


def _f64(a: Any) -> jax.Array:
    return jnp.asarray(a, dtype=jnp.float64)


def _out_struct(core: Any, data: tuple) -> jax.ShapeDtypeStruct:
    # shapes are static: a wrong one is a named error at trace time, not inside the callback
    for d, (name, s) in zip(data, core.data_shapes.items()):
        shape = tuple(jnp.shape(d))
        if len(shape) < len(s) or shape[len(shape) - len(s):] != tuple(s):
            raise ShapeError(f"{name}: expected shape {tuple(s)} with optional leading batch axes, got {shape}", field=name)
    if len(data) != len(core.data_names):
        raise InvalidValueError(f"data: expected {len(core.data_names)} arrays {core.data_names}, got {len(data)}", field="data")
    lead = [tuple(jnp.shape(d))[: jnp.ndim(d) - len(s)] for d, s in zip(data, core.data_shapes.values())]
    batch_shape = tuple(np.broadcast_shapes(*lead)) if lead else ()
    return jax.ShapeDtypeStruct(batch_shape + tuple(core.output_shape), jnp.float64)


def _forward_np(core: Any, *data: np.ndarray) -> np.ndarray:
    arrays, b = flatten(core, data)
    return unflatten_output(core.forward(*arrays).x, b, core.output_shape)


def _vjp_np(core: Any, g_ndim: int, g: np.ndarray, *data: np.ndarray) -> tuple[np.ndarray, ...]:
    added = np.ndim(g) - g_ndim
    if added:
        # under vmap every cotangent is per item: a datum the vmap shares (size-1 axis) is
        # broadcast along the vmapped axes so that the core returns one cotangent per item
        lead = tuple(np.broadcast_shapes(np.shape(g)[:added], *[np.shape(d)[:added] for d in data]))
        data = tuple(np.broadcast_to(d, lead + np.shape(d)[added:]) for d in data)
    arrays, b = flatten(core, data)
    state = core.forward(*arrays)
    # the cotangent may carry size-1 axes where the output has none (expand_dims): broadcast it
    g = np.broadcast_to(np.asarray(g, dtype=np.float64), tuple(b.batch_shape) + tuple(core.output_shape))
    grads = state.vjp(flatten_cotangent(g, b, core.output_shape))
    return cotangents_like(grads, b, core)


def _jvp_np(core: Any, *args: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k = len(core.data_names)
    data, tangents = args[:k], args[k:]
    arrays, b = flatten(core, data)
    state = core.forward(*arrays)
    full = tuple(np.broadcast_shapes(b.batch_shape, *[np.shape(t)[: np.ndim(t) - len(s)]
                                                      for t, s in zip(tangents, core.data_shapes.values())]))
    nb = int(np.prod(full)) if full else 1
    flat_t = []
    for t, s in zip(tangents, core.data_shapes.values()):
        t = np.asarray(t, dtype=np.float64)
        flat_t.append(np.broadcast_to(t.reshape((1,) * (len(full) + len(s) - t.ndim) + t.shape), full + tuple(s)).reshape((nb,) + tuple(s)))
    x = np.broadcast_to(unflatten_output(state.x, b, core.output_shape), full + tuple(core.output_shape))
    if b.batched and tuple(b.batch_shape) == full:
        dx = state.jvp(*flat_t)
    else:
        # an unbatched forward solve (or one broadcast further by the tangents): one JVP per
        # tangent item, each reusing the forward factor
        if b.batched:  # pragma: no cover - only under vmaps that map the tangents alone
            arrays = [np.broadcast_to(a if sh else a.reshape(tuple(b.batch_shape) + a.shape[1:]),
                                      full + tuple(s)).reshape((nb,) + tuple(s))
                      for a, sh, s in zip(arrays, b.shared, core.data_shapes.values())]
            state = core.forward(*arrays)
            dx = state.jvp(*flat_t)
        else:
            dx = np.stack([state.jvp(*[t[i] for t in flat_t]) for i in range(nb)])
    return np.ascontiguousarray(x), np.asarray(dx, dtype=np.float64).reshape(full + tuple(core.output_shape))


def layer(core: Any, *, mode: str = "reverse") -> Callable[..., jax.Array]:
    """A JAX function ``f(*data) -> x`` over the data of ``core`` (an :class:`onnverify.diff.Layer`).

    Args:
        core: the numpy layer, e.g. ``onnverify.diff.projection(scene)``.
        mode: ``"reverse"`` (``jax.grad``/``jax.vjp``) or ``"forward"`` (``jax.jvp``/``jax.jacfwd``).

    Returns:
        ``f``, taking the data in ``core.data_names`` order, each with optional leading batch axes.
    """
    if mode not in _MODES:
        raise InvalidValueError(f"mode={mode!r}: expected one of {_MODES}", field="mode")

    def call(*data: Any) -> jax.Array:
        return jax.pure_callback(lambda *d: _forward_np(core, *d), _out_struct(core, data), *data,
                                 vmap_method="expand_dims")

    if mode == "reverse":
        @jax.custom_vjp
        def f(*data: Any) -> jax.Array:
            return call(*map(_f64, data))

        def f_fwd(*data: Any) -> tuple[jax.Array, tuple]:
            data = tuple(map(_f64, data))
            return call(*data), data

        def f_bwd(data: tuple, g: jax.Array) -> tuple:
            structs = tuple(jax.ShapeDtypeStruct(jnp.shape(d), jnp.float64) for d in data)
            g_ndim = jnp.ndim(g)
            return jax.pure_callback(lambda g_, *d: _vjp_np(core, g_ndim, g_, *d), structs, g, *data,
                                     vmap_method="expand_dims")

        f.defvjp(f_fwd, f_bwd)
    else:
        @jax.custom_jvp
        def f(*data: Any) -> jax.Array:
            return call(*map(_f64, data))

        @f.defjvp
        def f_jvp(primals: tuple, tangents: tuple) -> tuple[jax.Array, jax.Array]:
            primals = tuple(map(_f64, primals))
            tangents = tuple(map(_f64, tangents))
            lead = [tuple(jnp.shape(a))[: jnp.ndim(a) - len(s)] for a, s in zip(primals + tangents, list(core.data_shapes.values()) * 2)]
            full = tuple(np.broadcast_shapes(*lead))
            struct = jax.ShapeDtypeStruct(full + tuple(core.output_shape), jnp.float64)
            # the primal output by its own callback: under jacfwd (tangents mapped, primals not)
            # it must stay unbatched
            dx = jax.pure_callback(lambda *a: _jvp_np(core, *a)[1], struct, *primals, *tangents,
                                   vmap_method="expand_dims")
            return call(*primals), dx

    f.__doc__ = f"{type(core).__name__} as a JAX function of {core.data_names} (mode={mode!r})."
    f.core = core  # type: ignore[attr-defined]
    return f


def projection(scene: Any, *, mode: str = "reverse") -> Callable[..., jax.Array]:
    """CPL as ``f(x_hat, weights, tau) -> x``, ``x = argmin 1/2 ||x - x_hat||_W^2 s.t. Cx = tau``.

    Args:
        scene: the scene (graph and ``C``).
        mode: ``"reverse"`` or ``"forward"`` (see the module docstring).
    """
    return layer(od.projection(scene), mode=mode)


def consensus(scene: Any, *, mode: str = "reverse") -> Callable[..., jax.Array]:
    """Theorem 1's consensus fixed point as ``f(x_hat, weights, eta) -> x``.

    Args:
        scene: the scene (graph, ``C``, ``tau``).
        mode: ``"reverse"`` or ``"forward"``.
    """
    return layer(od.consensus(scene), mode=mode)


def connection(scene: Any, *, transforms: bool = False, mode: str = "reverse") -> Callable[..., jax.Array]:
    """CCL (gauge-anchored) as ``f(offsets, weights, anchors[, transforms]) -> f_nodes``.

    Args:
        scene: the scene (graph, transforms, anchors).
        transforms: also differentiate in the transforms ``T_ij`` (:func:`onnverify.diff.connection`).
        mode: ``"reverse"`` or ``"forward"``.
    """
    return layer(od.connection(scene, transforms=transforms), mode=mode)


def penalty(scene: Any, *, norm: str = "l2", mode: str = "reverse") -> Callable[..., jax.Array]:
    """The exact penalty as ``f(rho, x_hat, tau) -> x`` (:func:`onnverify.diff.penalty`).

    Args:
        scene: the scene.
        norm: ``"l2"`` (the paper's) or ``"l1"``.
        mode: ``"reverse"`` or ``"forward"``.
    """
    return layer(od.penalty(scene, norm), mode=mode)


def hierarchy(*args: Any, mode: str = "reverse", **options: Any) -> Callable[..., jax.Array]:
    """The least-squares lexicographic hierarchy (:func:`onnverify.diff.hierarchy`) as a JAX function.

    Args:
        *args: passed to :func:`onnverify.diff.hierarchy` (a program, or a scene and levels).
        mode: ``"reverse"`` or ``"forward"``.
        **options: the keywords of :func:`onnverify.diff.hierarchy` (an unknown one raises TypeError there).
    """
    return layer(od.hierarchy(*args, **options), mode=mode)


def ricci_loss(edges: Any, *, n_nodes: int | None = None, centered: bool = False) -> Callable[..., jax.Array]:
    """``L_ricci(w(e), w(v))`` (:func:`onnverify.diff.losses.ricci_loss`) as a differentiable JAX scalar.

    Args:
        edges: an ``(m, 2)`` edge array or a scene.
        n_nodes: number of vertices (default from the scene or ``edges.max() + 1``).
        centered: the variance form ``L_ricci-internal``.

    Returns:
        ``f(edge_weights, node_weights) -> L`` (a 0-d array), with ``jax.grad`` from the analytic gradient.
    """
    from onnverify.diff.losses import ricci_loss as np_ricci

    e = np.asarray(edges.edges if hasattr(edges, "edges") else edges)
    n = int(edges.n_nodes) if (n_nodes is None and hasattr(edges, "n_nodes")) else n_nodes

    def value_grad(we: np.ndarray, wv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = np_ricci(e, we, wv, n_nodes=n, centered=centered)
        return np.float64(r.value), r.gradient["edge_weights"], r.gradient["node_weights"]

    def call(we: jax.Array, wv: jax.Array) -> tuple:
        structs = (jax.ShapeDtypeStruct((), jnp.float64), jax.ShapeDtypeStruct(jnp.shape(we), jnp.float64),
                   jax.ShapeDtypeStruct(jnp.shape(wv), jnp.float64))
        return jax.pure_callback(value_grad, structs, we, wv, vmap_method="sequential")

    @jax.custom_vjp
    def f(we: Any, wv: Any) -> jax.Array:
        return call(_f64(we), _f64(wv))[0]

    def f_fwd(we: Any, wv: Any) -> tuple:
        v, ge, gv = call(_f64(we), _f64(wv))
        return v, (ge, gv)

    def f_bwd(res: tuple, g: jax.Array) -> tuple:
        return g * res[0], g * res[1]

    f.defvjp(f_fwd, f_bwd)
    return f


def context_loss(C: Any) -> Callable[..., jax.Array]:
    """``L_context(x, tau) = ||C x - tau||^2`` (eq:onn_context_loss) as a JAX function (``C`` fixed).

    Args:
        C: ``(q, m)`` constraint matrix (dense or scipy sparse), or a scene (its ``C``).

    Returns:
        ``f(x, tau) -> L``, differentiable by JAX's own rules (a linear map and a square).
    """
    M = C.C if hasattr(C, "C") else C
    M = jnp.asarray(M.toarray() if hasattr(M, "toarray") else np.asarray(M, dtype=float), dtype=jnp.float64)

    def f(x: Any, tau: Any) -> jax.Array:
        r = M @ _f64(x) - _f64(tau)
        return jnp.sum(r * r)

    return f
