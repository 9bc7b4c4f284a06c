"""The ONN layers as explicit constrained programs: build, inspect, then solve.

Each ``build_*`` returns a frozen program that knows its :class:`solvers.QP` (``.qp``), its
scene and its kind; :func:`solve` returns a :class:`ProgramResult` whose ``accurate`` flag is
decided from residuals recomputed from the program's data.
"""

from __future__ import annotations

from onnverify.programs._base import ProgramResult, QuadraticTask
from onnverify.programs.connection import (
    ConnectionDiagnostics,
    ConnectionProgram,
    apply_gauge,
    build_connection,
    connection_diagnostics,
)
from onnverify.programs.consensus import (
    ConsensusProgram,
    IterationTrace,
    build_consensus,
    consensus_iteration,
)
from onnverify.programs.hierarchy import (
    HierarchyLevel,
    HierarchyProgram,
    LevelResult,
    build_hierarchy,
    build_paper_hierarchy,
)
from onnverify.programs.penalty import LeastViolation, PenaltyProgram, build_penalty
from onnverify.programs.projection import ProjectionProgram, build_projection
from onnverify.programs.solve import solve

__all__ = [
    "ConnectionDiagnostics",
    "ConnectionProgram",
    "ConsensusProgram",
    "HierarchyLevel",
    "HierarchyProgram",
    "IterationTrace",
    "LeastViolation",
    "LevelResult",
    "PenaltyProgram",
    "ProgramResult",
    "ProjectionProgram",
    "QuadraticTask",
    "apply_gauge",
    "build_connection",
    "build_consensus",
    "build_hierarchy",
    "build_paper_hierarchy",
    "build_penalty",
    "build_projection",
    "connection_diagnostics",
    "consensus_iteration",
    "solve",
]
