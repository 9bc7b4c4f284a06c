"""Framework adapters of the differentiable ONN layers (:mod:`onnverify.diff`).

- :mod:`onnverify.layers.jax`: ``projection(scene)`` (and ``consensus``, ``connection``,
  ``penalty``, ``hierarchy``) return JAX functions with a ``custom_vjp`` (or ``custom_jvp``);
  ``pip install 'onnverify[jax]'``.
- :mod:`onnverify.layers.torch`: ``Projection(scene)`` (and ``Consensus``, ``Connection``,
  ``Penalty``, ``Hierarchy``) are ``torch.nn.Module`` classes over a ``torch.autograd.Function``;
  ``pip install 'onnverify[torch]'``.

Importing this package imports neither JAX nor PyTorch; ``onnverify.layers.jax`` and
``onnverify.layers.torch`` are loaded on first attribute access (or imported directly).
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["jax", "torch"]

_EXTRA = {"jax": "jax", "torch": "torch"}


def __getattr__(name: str) -> Any:
    if name in _EXTRA:
        try:
            return importlib.import_module(f"onnverify.layers.{name}")
        except ModuleNotFoundError as err:
            if err.name != _EXTRA[name]:
                raise
            raise ModuleNotFoundError(
                f"onnverify.layers.{name} needs {_EXTRA[name]}, which is not installed: "
                f"pip install 'onnverify[{name}]'", name=err.name) from err
    raise AttributeError(f"module 'onnverify.layers' has no attribute {name!r}")
