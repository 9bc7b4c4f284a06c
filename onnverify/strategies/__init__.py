"""Public hypothesis strategies for property tests against your own scenes and designs.

Each submodule holds the strategies of one area; everything is re-exported here::

    from hypothesis import given
    from onnverify import strategies as ost

    @given(ost.scenes(min_nodes=4, max_nodes=12))
    def test_projection_is_feasible(scene): ...
"""

from __future__ import annotations

import importlib
from typing import Any

# name -> submodule of onnverify.strategies that defines it.
_EXPORTS: dict[str, str] = {}

_SUBMODULES = ("qp", "scene_strategies", "loops", "filtrations")


def _collect() -> None:
    for sub in _SUBMODULES:
        module_name = f"onnverify.strategies.{sub}"
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if err.name != module_name:
                raise
            continue
        for name in getattr(module, "__all__", ()):
            _EXPORTS[name] = module_name
            globals()[name] = getattr(module, name)


_collect()
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    raise AttributeError(f"module 'onnverify.strategies' has no attribute {name!r}")
