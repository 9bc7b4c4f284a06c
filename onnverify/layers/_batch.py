"""Batch axes for the adapters: any number of leading axes on any datum, flattened for the core.

The numpy core (:mod:`onnverify.diff`) takes one optional leading batch axis per datum, with
unbatched data shared by every item (one factorization when the weights are shared). The
adapters may see several leading axes (nested ``vmap``) and axes of size 1 that stand for a
shared datum (``vmap_method="expand_dims"``). :func:`flatten` broadcasts the leading axes to one
batch shape, keeps a datum whose leading axes are all 1 unbatched (shared), flattens the others to
``(B, ...)``; :func:`unflatten_output` and :func:`cotangents_like` map the core's results back.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from onnverify.errors import ShapeError


@dataclass(frozen=True)
class Batch:
    """How the data of one call were flattened (``batch_shape`` ``()`` when nothing is batched)."""

    batch_shape: tuple[int, ...]
    shapes: tuple[tuple[int, ...], ...]  # the shapes as given
    shared: tuple[bool, ...]  # passed to the core unbatched
    batched: bool  # the core was called with a batch axis


def flatten(layer: Any, data: tuple[Any, ...]) -> tuple[list[np.ndarray], Batch]:
    """The data as float64 arrays in the core's convention (one batch axis at most)."""
    base = layer.data_shapes
    arrays = [np.asarray(d, dtype=np.float64) for d in data]
    leads = []
    for a, (name, shape) in zip(arrays, base.items()):
        k = a.ndim - len(shape)
        if k < 0 or tuple(a.shape[k:]) != tuple(shape):
            raise ShapeError(f"{name}: expected shape {shape} with optional leading batch axes, got {a.shape}",
                             field=name)
        leads.append(a.shape[:k])
    try:
        batch_shape = tuple(np.broadcast_shapes(*leads)) if leads else ()
    except ValueError as err:
        raise ShapeError(f"data: the batch axes {leads} do not broadcast", field="data") from err
    shared = tuple(all(s == 1 for s in lead) for lead in leads)
    nb = int(np.prod(batch_shape)) if batch_shape else 1
    out = []
    for a, lead, sh, shape in zip(arrays, leads, shared, base.values()):
        if sh or not batch_shape:
            out.append(a.reshape(shape))
        else:
            full = np.broadcast_to(a.reshape((1,) * (len(batch_shape) - len(lead)) + a.shape), batch_shape + tuple(shape))
            out.append(np.ascontiguousarray(full).reshape((nb,) + tuple(shape)))
    # every leading axis 1 (or none): one unbatched solve, the axes restored on output
    batched = bool(batch_shape) and not all(shared)
    return out, Batch(batch_shape, tuple(a.shape for a in arrays), shared, batched)


def unflatten_output(x: np.ndarray, batch: Batch, output_shape: tuple[int, ...]) -> np.ndarray:
    """The core's ``x`` with the batch axes of the call."""
    return np.asarray(x, dtype=np.float64).reshape(tuple(batch.batch_shape) + tuple(output_shape))


def flatten_cotangent(g: Any, batch: Batch, output_shape: tuple[int, ...]) -> np.ndarray:
    """A cotangent (or tangent) of ``x`` in the core's convention."""
    g = np.asarray(g, dtype=np.float64)
    return g.reshape((-1,) + tuple(output_shape)) if batch.batched else g.reshape(output_shape)


def cotangents_like(grads: tuple[np.ndarray, ...], batch: Batch, layer: Any) -> tuple[np.ndarray, ...]:
    """The core's cotangents summed over the axes each datum was broadcast along, in its given shape."""
    out = []
    nlead = len(batch.batch_shape)
    for g, shape, base in zip(grads, batch.shapes, layer.data_shapes.values()):
        g = np.asarray(g, dtype=np.float64)
        if batch.batched and g.ndim > len(base):
            g = g.reshape(batch.batch_shape + tuple(base))
            lead = shape[: len(shape) - len(base)]
            pad = nlead - len(lead)
            g = g.sum(axis=tuple(range(pad))) if pad else g
            axes = tuple(i for i, s in enumerate(lead) if s == 1 and g.shape[i] != 1)
            if axes:
                g = g.sum(axis=axes, keepdims=True)
        out.append(g.reshape(shape))
    return tuple(out)
