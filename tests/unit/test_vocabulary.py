"""One vocabulary across API and CLI (issue 15): a tolerance is read by one ``Tolerance.coerce``
everywhere, float stopping rules are ``rtol=`` (the old names warn), one default backend, one
program-name registry for ``solve --program`` and ``bench --programs``."""

from __future__ import annotations

import inspect
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from _certificates_toys import install
from hypothesis import given
from hypothesis import strategies as st

import certificates
import onnverify as ov
import solvers
from certificates.registry import tolerance_value
from certificates.errors import ClaimInputError
from onnverify._cli import bench as bench_cli
from onnverify._cli import solve as solve_cli
from onnverify._cli.program_names import PROGRAM_NAMES, bench_key, resolve_program
from onnverify.cli import main
from onnverify.errors import InvalidValueError
from onnverify.programs import DEFAULT_BACKEND
from solvers import TIERS, Tolerance
from solvers.errors import InvalidOptionError

ROOT = Path(__file__).resolve().parents[2]
TABLETOP = str(ROOT / "examples" / "scenes" / "tabletop.json")

# (spelling, the Tolerance it means)
SPELLINGS = [
    ("low", Tolerance(1e-3, 1e-3, 1e-3)),
    ("default", Tolerance(1e-6, 1e-6, 1e-6)),
    ("high", Tolerance(1e-9, 1e-9, 1e-9)),
    (1e-7, Tolerance(1e-7, 1e-7, 1e-7)),
    (1, Tolerance(1.0, 1.0, 1.0)),
    ("2.5e-5", Tolerance(2.5e-5, 2.5e-5, 2.5e-5)),
    (Tolerance(1e-5, 1e-7, 1e-6), Tolerance(1e-5, 1e-7, 1e-6)),
]
BAD = ["medium", "", 0, -1e-6, math.nan, math.inf, "nan", True, None, [1e-6]]


@pytest.fixture(scope="module")
def tabletop():
    return ov.Scene.from_file(TABLETOP)


def test_the_tier_table_exists_once():
    assert {name: t.primal for name, t in TIERS.items()} == {"low": 1e-3, "default": 1e-6, "high": 1e-9}
    assert all(t.primal == t.dual == t.gap and t.name == name for name, t in TIERS.items())
    assert solvers.tolerance.TIER_BOUNDS == {name: t.primal for name, t in TIERS.items()}
    import importlib

    registry = importlib.import_module("certificates.registry")  # the module (certificates.claim is the function)
    assert not any(name.endswith("TIERS") for name in vars(registry))


@pytest.mark.parametrize(("spelling", "meant"), SPELLINGS, ids=repr)
def test_every_spelling_means_the_same_everywhere(spelling, meant, tabletop, monkeypatch):
    assert Tolerance.coerce(spelling) == meant
    program = ov.build_projection(tabletop)
    assert solvers.solve(program.qp, "direct", tolerance=spelling).tolerance == meant
    assert ov.solve(program, tolerance=spelling).tolerance == meant
    assert program.solve("direct", tolerance=spelling).tolerance == meant
    assert tolerance_value(spelling) == max(meant.primal, meant.dual, meant.gap)
    install(monkeypatch)
    cert = certificates.check("TOY.bound", 1.0, tolerance=spelling)
    # TOY.bound: slack 9 against the band 10 * tol * 10, so the verdict follows the tolerance
    band = 100 * max(meant.primal, meant.dual, meant.gap)
    assert cert.verdict is (certificates.Verdict.HOLDS if band < 9 else certificates.Verdict.INCONCLUSIVE)


@pytest.mark.parametrize("spelling", ["low", "default", "high", "1e-7", "0.01"])
def test_cli_reads_a_tolerance_as_the_api_does(spelling, tabletop, capsys):
    assert main(["solve", TABLETOP, "--program", "projection", "--tolerance", spelling]) == 0
    out = capsys.readouterr().out
    api = ov.solve(ov.build_projection(tabletop), tolerance=spelling)
    assert f"objective: {api.objective:.12g}" in out and api.accurate


@pytest.mark.parametrize("bad", BAD, ids=repr)
def test_every_bad_spelling_is_refused_everywhere_by_name(bad, tabletop, monkeypatch):
    with pytest.raises(InvalidOptionError, match=r"tolerance"):
        Tolerance.coerce(bad)
    program = ov.build_projection(tabletop)
    with pytest.raises(InvalidOptionError, match=r"tolerance"):
        solvers.solve(program.qp, "direct", tolerance=bad)
    with pytest.raises(InvalidOptionError, match=r"tolerance"):
        ov.solve(program, tolerance=bad)
    install(monkeypatch)
    with pytest.raises(ClaimInputError, match=r"tolerance"):
        certificates.check("TOY.bound", 1.0, tolerance=bad)


@pytest.mark.parametrize("bad", ["medium", "0", "-1", "nan", "inf"])
def test_cli_refuses_a_bad_tolerance_with_the_tiers_named(bad, capsys):
    assert main(["solve", TABLETOP, "--program", "projection", "--tolerance", bad]) == 2
    assert "--tolerance: expected low, default or high" in capsys.readouterr().err


@given(st.floats(min_value=1e-300, max_value=1e3, allow_nan=False, allow_infinity=False))
def test_a_number_and_its_text_are_one_uniform_tolerance(t):
    tol = Tolerance.coerce(t)
    assert (tol.primal, tol.dual, tol.gap) == (t, t, t) and tol.name is None
    assert Tolerance.coerce(repr(t)) == tol and tol.largest == tol.tightest == t


# ------------------------------------------------------------------ rtol and its deprecated aliases


def test_consensus_iteration_rtol_and_its_deprecated_tol(tabletop):
    program = ov.build_consensus(tabletop)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        new = ov.consensus_iteration(program, max_iter=300, rtol=1e-8)
    with pytest.warns(DeprecationWarning, match=r"consensus_iteration\(tol=\.\.\.\) is deprecated.*rtol="):
        old = ov.consensus_iteration(program, max_iter=300, tol=1e-8)
    assert old.iterations == new.iterations and np.array_equal(old.x, new.x)
    with pytest.raises(InvalidValueError, match=r"tol=1e-05 and rtol=1e-08"):
        ov.consensus_iteration(program, max_iter=3, tol=1e-5, rtol=1e-8)
    with pytest.raises(InvalidValueError, match=r"rtol: expected a finite number >= 0"):
        ov.consensus_iteration(program, max_iter=3, rtol=-1.0)


def test_norm_L1_rtol_and_its_deprecated_tolerance(tabletop):
    from onnverify.cochains import norm_L1

    B1 = tabletop.B1
    new = norm_L1(B1, method="lanczos", rtol=1e-12)
    with pytest.warns(DeprecationWarning, match=r"norm_L1\(tolerance=\.\.\.\) is deprecated.*rtol="):
        old = norm_L1(B1, method="lanczos", tolerance=1e-12)
    assert old.value == pytest.approx(new.value, rel=1e-10) and old.tolerance == new.tolerance == 1e-12
    assert new.value == pytest.approx(norm_L1(B1, method="dense").value, rel=1e-9)


def test_fuse_rtol_and_its_deprecated_tolerance():
    from onnverify.fusion import RigidTransform, SemanticMap, fuse

    a = SemanticMap([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [5.0, 5.0]], ("A", "B", "C", "D"))
    b = SemanticMap([[0.1, 0.0], [1.1, 0.0], [0.1, 1.0], [-3.0, 2.0]], ("A", "B", "C", "E"))
    kw = dict(eps=0.5, lam=1.0, init=RigidTransform.identity(2))
    new = fuse(a, b, rtol=1e-10, **kw)
    with pytest.warns(DeprecationWarning, match=r"fuse\(tolerance=\.\.\.\) is deprecated.*rtol="):
        old = fuse(a, b, tolerance=1e-10, **kw)
    assert old.objective == new.objective and old.sources == new.sources


def test_stopping_rules_are_named_rtol():
    from onnverify.cochains import norm_L1
    from onnverify.fusion import fuse

    for function in (ov.consensus_iteration, norm_L1, fuse):
        names = list(inspect.signature(function).parameters)
        assert "rtol" in names, function.__name__
        assert names[-1] in ("tol", "tolerance"), function.__name__  # the alias comes last


# ------------------------------------------------------------------ one default backend


def _programs(scene):
    return {
        "projection": ov.build_projection(scene),
        "consensus": ov.build_consensus(scene),
        "connection": ov.build_connection(scene),
        "penalty": ov.build_penalty(scene, 10.0, "l2"),
        "penalty_l1": ov.build_penalty(scene, 10.0, "l1"),
        "hierarchy": ov.build_paper_hierarchy(scene),
    }


def test_one_default_backend_for_the_api_and_the_cli(tabletop, capsys):
    assert DEFAULT_BACKEND == "structured"
    assert inspect.signature(ov.solve).parameters["backend"].default is None
    for name, program in _programs(tabletop).items():
        expected = "osqp" if name == "penalty_l1" else DEFAULT_BACKEND
        assert program.default_backend == expected
        result = ov.solve(program)
        assert result.backend == expected and result.accurate, name
        argv = ["solve", TABLETOP, "--program", name]
        if name.startswith("penalty"):
            argv += ["--rho", "10"]
        assert main(argv) == 0
        assert f"backend:   {expected}\n" in capsys.readouterr().out, name


# ------------------------------------------------------------------ one program-name registry


def test_program_names_resolve_the_same_in_solve_and_bench():
    from onnverify import benchsets

    assert solve_cli.PROGRAMS == tuple(entry.name for entry in PROGRAM_NAMES)
    assert {entry.bench for entry in PROGRAM_NAMES} == set(bench_cli.PROGRAMS) == set(benchsets.PROGRAMS)
    for entry in PROGRAM_NAMES:
        for spelling in (entry.name, *entry.aliases, entry.name.upper()):
            assert resolve_program(spelling) is entry
            assert bench_key(spelling) == entry.bench
    assert resolve_program("cpl").name == "projection" and resolve_program("ccl").name == "connection"
    assert bench_key("cpll") == "cpll"  # left for the bench set to refuse with its suggestion
    with pytest.raises(InvalidValueError, match=r"program='cpll': not a program; did you mean 'cpl'"):
        resolve_program("cpll")


def test_an_alias_builds_the_same_bench_problem(tabletop):
    from onnverify.benchsets import BenchSpec, build_benchset

    by_alias = build_benchset(BenchSpec(programs=(bench_key("connection"), bench_key("projection")),
                                        sizes=(20,), graphs=("geometric",), scenes=(), seed=0, reference=False))
    by_key = build_benchset(BenchSpec(programs=("ccl", "cpl"), sizes=(20,), graphs=("geometric",),
                                      scenes=(), seed=0, reference=False))
    assert [p.name for p in by_alias] == [p.name for p in by_key]


def test_solve_accepts_the_bench_names_and_both_helps_list_the_aliases(tabletop, capsys):
    assert main(["solve", TABLETOP, "--program", "cpl"]) == 0
    by_alias = capsys.readouterr().out
    assert main(["solve", TABLETOP, "--program", "projection"]) == 0
    assert capsys.readouterr().out == by_alias
    assert main(["solve", TABLETOP, "--program", "penalty_l1", "--rho", "10"]) == 0
    assert "norm l1" in capsys.readouterr().out
    assert main(["solve", TABLETOP, "--program", "cpll"]) == 2
    assert "did you mean 'cpl'" in capsys.readouterr().err
    for command in ("solve", "bench"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        assert "projection (cpl)" in text and "connection (ccl)" in text, command
