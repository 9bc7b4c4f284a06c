"""One QP interface over several backends, with residuals computed from the problem data.

``solve(QP(P, q, A, b, G, h, lb, ub), backend="osqp")`` returns a :class:`Solution` whose
status is decided by :mod:`solvers` from residuals it recomputes, never by the backend's flag.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from solvers import errors

# Lazy: ``import solvers`` (which ``onnverify.errors`` does for the error classes) must not pull in
# scipy.sparse, the registry and the comparison harness; each name is imported on first use.
_LAZY = {
    "Comparison": "solvers.comparison", "compare": "solvers.comparison", "solve": "solvers.interface",
    "QP": "solvers.problem", "BackendSpec": "solvers.registry", "Capabilities": "solvers.registry",
    "all_backends": "solvers.registry", "available_backends": "solvers.registry",
    "backend_aliases": "solvers.registry", "backend_table": "solvers.registry",
    "get_backend": "solvers.registry", "resolve_backend": "solvers.registry",
    "Residuals": "solvers.residuals", "compute_residuals": "solvers.residuals",
    "BackendPluginError": "solvers._internal.plugins", "Solution": "solvers.solution",
    "Status": "solvers.solution", "TIERS": "solvers.tolerance", "Tolerance": "solvers.tolerance",
}

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs
    from solvers._internal.plugins import BackendPluginError
    from solvers.comparison import Comparison, compare
    from solvers.interface import solve
    from solvers.problem import QP
    from solvers.registry import (
        BackendSpec,
        Capabilities,
        all_backends,
        available_backends,
        backend_aliases,
        backend_table,
        get_backend,
        resolve_backend,
    )
    from solvers.residuals import Residuals, compute_residuals
    from solvers.solution import Solution, Status
    from solvers.tolerance import TIERS, Tolerance

__all__ = [
    "BackendPluginError",
    "BackendSpec",
    "Capabilities",
    "Comparison",
    "QP",
    "Residuals",
    "Solution",
    "Status",
    "TIERS",
    "Tolerance",
    "all_backends",
    "available_backends",
    "backend_aliases",
    "backend_table",
    "compare",
    "compute_residuals",
    "direct",
    "errors",
    "get_backend",
    "resolve_backend",
    "solve",
]


def __getattr__(name: str):
    """The public names of :data:`__all__` and the submodules (``solvers.direct``...), imported on
    first use so that ``import solvers`` stays cheap."""
    import importlib

    module = _LAZY.get(name)
    if module is not None:
        value = getattr(importlib.import_module(module), name)
        globals()[name] = value
        return value
    try:
        return importlib.import_module(f"solvers.{name}")
    except ModuleNotFoundError as err:
        if err.name != f"solvers.{name}":
            raise
    raise AttributeError(f"module 'solvers' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
