"""``solve(program, backend=...)``: one entry point for every program."""

from __future__ import annotations

from typing import Any

from onnverify.programs._base import ProgramResult

__all__ = ["solve"]


def solve(
    program: Any,
    backend: str = "direct",
    *,
    tolerance: Any = "default",
    max_iter: int | None = None,
    time_limit_s: float | None = None,
    options: dict[str, Any] | None = None,
) -> ProgramResult:
    """Solve a built program and return a :class:`ProgramResult`.

    Args:
        program: from ``build_projection``, ``build_consensus``, ``build_connection``,
            ``build_penalty``, ``build_hierarchy`` or ``build_paper_hierarchy``.
        backend: ``"structured"`` for our own method (Laplacian-based projection, exact dual
            root for the l2 penalty, gauge-anchored KKT for the CCL, closed-form levels for the
            hierarchy), or any :func:`solvers.available_backends` name. For the l2 penalty,
            ``"cvxpy"`` is the conic route.
        tolerance: ``"low"``, ``"default"``, ``"high"`` or a :class:`solvers.Tolerance`;
            ``accurate`` is decided against it from recomputed residuals.
        max_iter, time_limit_s, options: passed to :func:`solvers.solve`.
    """
    from onnverify.programs._base import resolve_tolerance

    tol = resolve_tolerance(tolerance)
    kw: dict[str, Any] = {}
    if max_iter is not None:
        kw["max_iter"] = max_iter
    if time_limit_s is not None:
        kw["time_limit_s"] = time_limit_s
    if options is not None:
        kw["options"] = options
    kind = getattr(program, "kind", None)
    if kind not in ("projection", "consensus", "connection", "penalty", "hierarchy"):
        from onnverify.errors import InvalidValueError

        raise InvalidValueError(
            f"program: expected a program from onnverify.build_*, got {type(program).__name__}",
            field="program",
        )
    if kind == "hierarchy":
        return program._solve(backend, tol, kw)
    if backend == "structured":
        return program._structured(tol)
    if kind == "penalty" and program.norm == "l2":
        if backend == "cvxpy":
            return program._conic(tol)
        from onnverify.errors import InvalidValueError

        raise InvalidValueError(
            f"backend: {backend!r} cannot solve the l2 exact penalty (a second-order cone "
            "program, not a QP); use 'structured' (exact) or 'cvxpy' (conic), or norm='l1'",
            field="backend",
        )
    from solvers import solve as qp_solve

    solution = qp_solve(program.qp, backend, tolerance=tol, **kw)
    return program._invert(solution, tol)
