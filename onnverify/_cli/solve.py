"""``onnverify solve SCENE.json --program P``: build one ONN program from a scene file, solve it,
and print its status, residuals and objective. Exit code 0 iff the answer is accurate."""

from __future__ import annotations

import argparse

from onnverify._cli.program_names import PROGRAM_NAMES, names_help

PROGRAMS = tuple(entry.name for entry in PROGRAM_NAMES)


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "solve", help="solve one ONN program (CPL, consensus, CCL, penalty, hierarchy) on a scene file",
        description="Build an ONN program from a JSON scene file and solve it; exit 0 iff the "
        "residuals recomputed from the program's data meet the tolerance.",
    )
    parser.add_argument("scene", metavar="SCENE.json", help="a JSON scene file (see `onnverify example`)")
    parser.add_argument("--program", required=True, metavar="PROGRAM",
                        help=f"the program, with its accepted aliases: {names_help()} (the same "
                        "names as `onnverify bench --programs`)")
    parser.add_argument("--backend", default=None,
                        help="'structured' (our own method; the default, as in onnverify.solve, "
                        "except osqp for the l1 penalty, a QP) or a QP backend name or alias from "
                        "`onnverify backends` (direct, osqp, proxsuite, cvxpy, casadi:<plugin>)")
    parser.add_argument("--tolerance", default="default",
                        help="accuracy tier: low (1e-3), default (1e-6), high (1e-9), or a "
                        "positive number such as 1e-7 (read as onnverify.solve reads it)")
    parser.add_argument("--rho", type=float, default=None,
                        help="penalty weight for --program penalty (default: 2 rho*, or 10 when rho* is infinite)")
    parser.add_argument("--norm", choices=("l2", "l1"), default=None,
                        help="penalty norm (default l2; --program penalty_l1 is l1)")
    parser.add_argument("--json", metavar="OUT", default=None, help="also write the result as JSON to OUT")
    parser.set_defaults(func=run)


# programs whose variables are one per edge: an edgeless scene gives an empty QP
_NEEDS_EDGES = ("projection", "consensus", "penalty")


def _check_output(text: str):
    """``--json OUT`` checked before the solve: not empty, not a directory, parent an existing
    writable directory (the write itself can still fail: that error is named too)."""
    import os
    from pathlib import Path

    from onnverify.errors import OutputPathError

    if not text:
        raise OutputPathError("--json: expected a file path, got an empty string", field="json", path=text)
    p = Path(text)
    if p.is_dir():
        raise OutputPathError(f"--json {text}: is a directory; give a file path such as {p / 'result.json'}",
                              field="json", path=text)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise OutputPathError(f"--json {text}: the directory {parent} does not exist", field="json", path=text)
    if not os.access(parent, os.W_OK | os.X_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise OutputPathError(f"--json {text}: not writable (permission denied)", field="json", path=text)
    return p


def _build(scene, args, norm: str):
    import math

    import onnverify as ov

    if args.program == "projection":
        return ov.build_projection(scene)
    if args.program == "consensus":
        return ov.build_consensus(scene)
    if args.program == "connection":
        return ov.build_connection(scene)
    if args.program == "penalty":
        rho = args.rho
        if rho is None:
            star = ov.build_penalty(scene, 1.0, norm).rho_star
            rho = 10.0 if not math.isfinite(star) or star == 0 else 2.0 * star
        return ov.build_penalty(scene, rho, norm)
    return ov.build_paper_hierarchy(scene)


def run(args: argparse.Namespace) -> int:
    import json
    import sys
    from pathlib import Path

    import numpy as np

    import onnverify as ov
    from onnverify._cli.program_names import resolve_program
    from onnverify.errors import InvalidValueError
    from solvers.errors import InvalidOptionError
    from solvers.solution import NotAccurate
    from solvers.tolerance import TIERS, Tolerance

    try:
        tolerance = Tolerance.coerce(args.tolerance, field="--tolerance")
    except InvalidOptionError:
        tiers = list(TIERS)
        raise InvalidValueError(
            f"--tolerance: expected {', '.join(tiers[:-1])} or {tiers[-1]} (a tier) or a positive "
            f"number such as 1e-7, got {args.tolerance!r}", field="tolerance"
        ) from None
    entry = resolve_program(args.program, field="--program")
    norm = args.norm or "l2"
    if entry.name == "penalty_l1":
        if args.norm == "l2":
            raise InvalidValueError("--norm l2: --program penalty_l1 is the l1 penalty; use "
                                    "--program penalty --norm l2", field="norm")
        norm = "l1"
    args.program = "penalty" if entry.name == "penalty_l1" else entry.name
    if args.rho is not None and args.program != "penalty":
        raise InvalidValueError("--rho: only used with --program penalty", field="rho")
    out_path = _check_output(args.json) if args.json is not None else None
    scene = ov.Scene.from_file(args.scene)
    if args.program in _NEEDS_EDGES and scene.n_edges == 0:
        from onnverify.errors import SceneError

        raise SceneError(
            f"{args.scene}: edges: the scene has {scene.n_nodes} node(s) and no edges; --program "
            f"{args.program} has one variable per edge and needs at least one (connection and "
            "hierarchy accept an edgeless scene)",
            field="edges",
        )
    program = _build(scene, args, norm)
    backend = args.backend  # None: the program's default_backend, the API's default
    if backend is not None and backend != "structured":
        from solvers import resolve_backend

        backend = resolve_backend(backend)  # the one resolver every command shares
    result = ov.solve(program, backend=backend, tolerance=tolerance)
    print(f"scene:     {scene.name} ({scene.n_nodes} nodes, {scene.n_edges} edges, "
          f"{scene.n_constraints} constraints, d = {scene.state_dim})")
    print(f"program:   {args.program}" + (f" (rho = {program.rho:.6g}, norm {program.norm}, rho* = {program.rho_star:.6g})" if args.program == "penalty" else ""))
    print(f"backend:   {result.backend}")
    verdict = "accurate" if result.accurate else "inaccurate"
    print(f"status:    {verdict} ({result.status.name}) at tolerance {args.tolerance!r}")
    print(f"objective: {result.objective:.12g}")
    print("residuals:")
    for name, value in result.residuals.items():
        print(f"  {name:<22} {value:.3e}")
    if args.program == "hierarchy":
        for level in result.details["levels"]:
            print(f"  level {level.name:<12} objective {level.objective:.6g}, null space left {level.nullspace_dim}")
    if args.json:
        doc = {
            "scene": scene.name, "program": args.program, "backend": result.backend,
            "accurate": result.accurate, "status": result.status.name, "tolerance": args.tolerance,
            "objective": result.objective, "residuals": dict(result.residuals),
            "x": None if result.x is None else np.asarray(result.x).tolist(),
            "f": None if result.f is None else np.asarray(result.f).tolist(),
        }
        try:
            out_path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
        except OSError as err:
            from onnverify.errors import OutputPathError

            raise OutputPathError(f"--json {args.json}: cannot write the result ({err.strerror or err}); "
                                  "the result above is complete", field="json", path=args.json) from err
    try:
        result.check_accurate()
    except NotAccurate as err:  # the one accuracy check the API offers, not a hand-made one
        print(f"onnverify solve: not accurate: {err}", file=sys.stderr)
        return 1
    return 0
