"""The ONN layers as explicit constrained programs: build, inspect, then solve.

Each ``build_*`` returns a frozen program that knows its :class:`solvers.QP` (``.qp``), its
scene and its kind and implements the :class:`Program` protocol (``program.solve(...)``);
:func:`solve` dispatches through it and returns a :class:`ProgramResult` whose ``accurate`` flag
is decided from residuals recomputed from the program's data (``check_accurate()`` raises
:class:`NotAccurate` when it is not).
"""

from __future__ import annotations

from solvers.solution import NotAccurate

from onnverify.programs._base import (
    DEFAULT_BACKEND,
    Program,
    ProgramResiduals,
    ProgramResult,
    QuadraticTask,
)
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
from onnverify.programs.prepared import (
    PreparedBatch,
    PreparedConsensus,
    PreparedProjection,
    prepare_consensus,
    prepare_projection,
)
from onnverify.programs.projection import ProjectionProgram, build_projection
from onnverify.programs.solving import solve

__all__ = [
    "DEFAULT_BACKEND",
    "ConnectionDiagnostics",
    "ConnectionProgram",
    "ConsensusProgram",
    "HierarchyLevel",
    "HierarchyProgram",
    "IterationTrace",
    "LeastViolation",
    "LevelResult",
    "NotAccurate",
    "PenaltyProgram",
    "PreparedBatch",
    "PreparedConsensus",
    "PreparedProjection",
    "Program",
    "ProgramResiduals",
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
    "prepare_consensus",
    "prepare_projection",
    "solve",
]
