"""Exceptions raised by :mod:`onnverify`.

One root, :class:`OnnverifyError`; every leaf also subclasses the matching builtin so
that ``except ValueError`` keeps working for callers who do not know this package.
Messages name the offending field, say what was expected and what was found
(``edges[3].transform: expected 3x3, got 3x2``), and where possible how to fix it.

Modules add leaves here (never elsewhere) so that a user has one place to look.
"""

from __future__ import annotations

from typing import Any

import solvers.errors

__all__ = [
    "ConnectivityError",
    "ConstraintError",
    "ControlDesignError",
    "DelayError",
    "FusionError",
    "GaugeError",
    "ImproperSystemError",
    "InvalidValueError",
    "MIMOError",
    "NotDifferentiableError",
    "OnnverifyError",
    "OntologyError",
    "OntologyWarning",
    "OutputPathError",
    "OverBudgetError",
    "RuleSyntaxError",
    "SceneError",
    "SceneFileError",
    "SchedulerError",
    "ShapeError",
    "SingularSystemError",
    "StepSizeError",
    "TaskFailedError",
    "UnstableLoopError",
]


class OnnverifyError(Exception):
    """Root of every exception raised on purpose by :mod:`onnverify`."""

    def __init__(self, message: str, *, field: str | None = None, **details: Any) -> None:
        super().__init__(message)
        self.field = field
        self.details = details


class InvalidValueError(OnnverifyError, ValueError):
    """A value is NaN, infinite, out of its range, or of the wrong kind."""


class ShapeError(OnnverifyError, ValueError):
    """An array has the wrong shape or length."""


class SceneError(OnnverifyError, ValueError):
    """A scene is malformed: self-loops, duplicate edges, unknown node ids, ..."""


class SceneFileError(SceneError):
    """A scene (or design, map, rule) file cannot be parsed or fails its schema.

    ``field`` holds the JSON path of the bad value (``edges[3].transform``) and
    ``path`` the file.
    """


class OutputPathError(OnnverifyError, OSError):
    """An output path given on the command line (``--json OUT``) cannot be written: a directory,
    a missing parent, no permission. ``field`` is the option, ``details['path']`` the path."""


class ConnectivityError(OnnverifyError, ValueError):
    """A program needs a connected graph and the graph has several components."""


class ConstraintError(OnnverifyError, ValueError):
    """Constraints ``C x = tau`` (or others) are rank-deficient or inconsistent."""


class GaugeError(OnnverifyError, ValueError):
    """Gauge anchors ``A f = a`` do not remove the gauge freedom of ``L_conn``."""


class SingularSystemError(OnnverifyError, ArithmeticError):
    """A linear system that must be nonsingular is singular to working precision."""


class NotDifferentiableError(OnnverifyError, ArithmeticError):
    """The solution map of a layer (:mod:`onnverify.diff`) has no derivative at the input: no
    strict complementarity, a rank change, a singular KKT matrix. ``details['reason']`` says
    which, ``details['where']`` names the constraint, edge or level, ``details['margin']`` the
    margin that failed."""


class StepSizeError(OnnverifyError, ValueError):
    """A step size ``eta`` is outside ``(0, 2/(L + ||L1||))``."""


class OverBudgetError(OnnverifyError, MemoryError):
    """A computation (a clique expansion, a grid) would exceed its size budget."""


class ControlDesignError(OnnverifyError, ValueError):
    """A plant, controller or compensator is not acceptable (bad coefficients, time constants)."""


class MIMOError(ControlDesignError):
    """A system with several inputs or outputs where a SISO system is required."""


class ImproperSystemError(ControlDesignError):
    """A transfer function that must be proper is improper."""


class DelayError(ControlDesignError):
    """A delay is negative, NaN or infinite."""


class UnstableLoopError(ControlDesignError):
    """The closed loop is unstable at zero delay, so margins are meaningless."""


class FusionError(OnnverifyError, ValueError):
    """Semantic maps that cannot be fused (dimensions differ, empty map, eps <= 0)."""


class OntologyError(OnnverifyError, ValueError):
    """An ontology graph or rule set cannot be used."""


class RuleSyntaxError(OntologyError):
    """A rule file is malformed; ``details['line']`` gives the line number."""


class OntologyWarning(UserWarning):
    """A rule names a class or relation that no scene node has and no rule derives (it never fires)."""


class SchedulerError(solvers.errors.SchedulerError, OnnverifyError):
    """A Dask scheduler address is malformed or cannot be reached within the timeout.

    ``details['address']`` is the address tried and ``details['timeout_s']`` the wait. A
    :class:`solvers.errors.SchedulerError` (what :func:`solvers.compare` raises) as well.
    """


class TaskFailedError(solvers.errors.TaskFailedError, OnnverifyError):
    """One task of a campaign (:func:`onnverify.campaign.map_tasks`) raised.

    ``index`` is the task's position in the input, ``item`` the input itself, and the task's
    own exception is chained as ``__cause__`` (and kept as ``error``). A
    :class:`solvers.errors.TaskFailedError` (what :func:`solvers.compare` raises) as well.
    """
