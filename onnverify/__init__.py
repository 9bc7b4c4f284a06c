"""onnverify: the ONN + ORTSF paper as software that can be trusted.

Every ONN layer is an explicit constrained program solved by pluggable QP backends
(:mod:`solvers`), every ORTSF loop is analysed exactly (:mod:`onnverify.ortsf`), and every
claim of the paper is checked on the user's own input by a certificate
(:mod:`certificates`).

Public names are imported lazily so that ``import onnverify`` stays fast and a user who
only needs the topology never imports cvxpy or casadi.
"""

from __future__ import annotations

import importlib
from typing import Any

from onnverify._version import __version__

# name -> module that defines it. Every entry is pinned by tests/meta/test_public_api.py.
_EXPORTS: dict[str, str] = {
    "Scene": "onnverify.scene",
    "SceneSequence": "onnverify.sequence",
    "build_projection": "onnverify.programs",
    "build_consensus": "onnverify.programs",
    "build_connection": "onnverify.programs",
    "build_penalty": "onnverify.programs",
    "build_hierarchy": "onnverify.programs",
    "build_paper_hierarchy": "onnverify.programs",
    "consensus_iteration": "onnverify.programs",
    "solve": "onnverify.programs",
    "errors": "onnverify.errors",
    "topology": "onnverify.topology",
    "ortsf": "onnverify.ortsf",
    "fusion": "onnverify.fusion",
    "ontology": "onnverify.ontology",
    "strategies": "onnverify.strategies",
    "cochains": "onnverify.cochains",
}

__all__ = sorted([*_EXPORTS, "__version__"])


def __getattr__(name: str) -> Any:
    try:
        module_name = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'onnverify' has no attribute {name!r}") from None
    module = importlib.import_module(module_name)
    value = module if module_name.rsplit(".", 1)[-1] == name else getattr(module, name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return __all__
