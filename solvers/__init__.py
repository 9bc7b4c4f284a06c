"""One QP interface over several backends, with residuals computed from the problem data.

``solve(QP(P, q, A, b, G, h, lb, ub), backend="osqp")`` returns a :class:`Solution` whose
status is decided by :mod:`solvers` from residuals it recomputes, never by the backend's flag.
"""

from __future__ import annotations

from solvers import errors

# Eager: a function named like its module must be bound after the submodule import.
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
from solvers._internal.plugins import BackendPluginError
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
    # ``solvers.direct`` is imported on first use so that ``import solvers`` stays cheap.
    if name == "direct":
        import importlib

        return importlib.import_module("solvers.direct")
    raise AttributeError(f"module 'solvers' has no attribute {name!r}")
