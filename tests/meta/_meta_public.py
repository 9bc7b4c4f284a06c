"""The public surface that the meta-tests walk: every module a user imports from."""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Iterator
from types import ModuleType
from typing import Any

PUBLIC_MODULES = (
    "onnverify",
    "onnverify.topology",
    "onnverify.ortsf",
    "onnverify.fusion",
    "onnverify.ontology",
    "onnverify.observations",
    "onnverify.explain",
    "onnverify.cochains",
    "onnverify.campaign",
    "onnverify.strategies",
    "solvers",
    "certificates",
)


def public_module(name: str) -> ModuleType:
    return importlib.import_module(name)


def public_callables() -> Iterator[tuple[str, Any]]:
    """(qualified name, object) for every function and class in a public module's ``__all__``."""
    seen: set[int] = set()
    for module_name in PUBLIC_MODULES:
        module = public_module(module_name)
        for name in getattr(module, "__all__", ()):
            obj = getattr(module, name)
            if inspect.ismodule(obj) or id(obj) in seen:
                continue
            if inspect.isfunction(obj) or inspect.isclass(obj):
                seen.add(id(obj))
                yield f"{module_name}.{name}", obj
