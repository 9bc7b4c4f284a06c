"""``solve(program, backend=...)``: one entry point for every program."""

from __future__ import annotations

from typing import Any

from onnverify.programs._base import Program, ProgramResult

__all__ = ["solve"]


def solve(
    program: Program,
    backend: str | None = None,
    *,
    tolerance: Any = "default",
    max_iter: int | None = None,
    time_limit_s: float | None = None,
    options: dict[str, Any] | None = None,
) -> ProgramResult:
    """Solve a built program and return a :class:`ProgramResult`.

    Dispatches through the :class:`onnverify.programs.Program` protocol:
    ``program.solve(backend, tolerance=..., ...)``.

    Args:
        program: from ``build_projection``, ``build_consensus``, ``build_connection``,
            ``build_penalty``, ``build_hierarchy`` or ``build_paper_hierarchy`` (any object
            implementing :class:`onnverify.programs.Program`).
        backend: ``None`` (the default): the program's ``default_backend``, which is
            ``"structured"`` (:data:`onnverify.programs.DEFAULT_BACKEND`, the same as
            ``onnverify solve``) wherever the program has its own method, ``"osqp"`` for the
            l1 penalty. ``"structured"`` is our own method (Laplacian-based projection, exact
            dual root for the l2 penalty, gauge-anchored KKT for the CCL, closed-form levels
            for the hierarchy); any :func:`solvers.available_backends` name solves the
            program's QP. For the l2 penalty, ``"cvxpy"`` is the conic route.
        tolerance: anything :meth:`solvers.Tolerance.coerce` reads: ``"low"``, ``"default"``,
            ``"high"``, a positive number, or a :class:`solvers.Tolerance`; ``accurate`` is
            decided against it from recomputed residuals.
        max_iter, time_limit_s, options: passed to :func:`solvers.solve`.

    Returns:
        A :class:`ProgramResult`; ``.check_accurate()`` raises :class:`onnverify.programs.NotAccurate`
        when it is not accurate.

    Raises:
        InvalidValueError: ``program`` does not implement the protocol.
        InvalidOptionError: a tolerance :meth:`solvers.Tolerance.coerce` refuses.
    """
    from onnverify.programs._base import resolve_tolerance

    if not isinstance(program, Program):
        from onnverify.errors import InvalidValueError

        raise InvalidValueError(
            f"program: expected a program from onnverify.build_*, got {type(program).__name__}",
            field="program",
        )
    tol = resolve_tolerance(tolerance)  # refused before any work, whatever the program
    return program.solve(backend, tolerance=tol, max_iter=max_iter, time_limit_s=time_limit_s,
                         options=options)

