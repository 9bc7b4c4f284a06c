"""Backend plug-ins through the entry-point group ``onnverify.backends`` (issue 14).

Each test installs a real distribution (a ``*.dist-info`` directory with METADATA and
entry_points.txt, plus its package) into a temporary directory on ``sys.path``, so that
``importlib.metadata.entry_points`` finds it as it would find a pip-installed plug-in. A
plug-in is a backend like the built-in ones: listed, resolved by the one resolver, and its
answers re-judged by ``solvers.solve``; a broken or clashing one is refused by name without
touching the built-ins.
"""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import solvers
from solvers import QP, Status, solve
from solvers._internal import plugins
from solvers.errors import BackendFailed, BackendNotInstalled, UnknownBackend

ROOT = Path(__file__).resolve().parents[2]
SENSORS = str(ROOT / "examples" / "scenes" / "sensor_network.json")
PKG = "onnv_plugin_demo"
DIST = "onnv-plugin-demo"

QP_EQ = QP(np.eye(2), [1.0, -1.0], A=[[1.0, 1.0]], b=[1.0])  # x* = (-0.5, 1.5), y* = -0.5

SPEC_PY = '''
from solvers import BackendSpec, Capabilities

EQ_ONLY = Capabilities(inequalities=False, bounds=False, warm_start=False, sparse=False,
                       duals=True, infeasibility_detection=False,
                       rank_deficient_equalities=True, time_limit=False)
ANY = Capabilities(inequalities=True, bounds=True, warm_start=False, sparse=False, duals=True,
                   infeasibility_detection=True, rank_deficient_equalities=True,
                   time_limit=False)

def _spec(name, variant, caps=EQ_ONLY, module="{pkg}.backend", package=None):
    return BackendSpec(name=name, module=module, package=package, pip=package,
                       variant=variant, capabilities=caps,
                       description=f"test plug-in ({{variant}})")

HONEST = _spec("honest", "honest")
LIAR = _spec("liar", "wrong_x")
LIAR_INFEASIBLE = _spec("liar-infeasible", "infeasible", caps=ANY)
LIAR_UNBOUNDED = _spec("liar-unbounded", "unbounded", caps=ANY)
RAISER = _spec("raiser", "raise")
NOT_A_SOLUTION = _spec("not-a-solution", "dict")
NO_MODULE = _spec("no-module", "honest", module="{pkg}.does_not_exist")
BAD_SIGNATURE = _spec("bad-signature", "honest", module="{pkg}.bad_signature")
NOT_INSTALLED = _spec("not-installed", "honest", package="onnv_no_such_package_xyz")
CLASH = _spec("osqp", "honest")
WRONG_NAME = _spec("something-else", "honest")
BAD_CAPS = BackendSpec(name="bad-caps", module="{pkg}.backend", package=None, pip=None,
                       variant=None, description="",
                       capabilities=Capabilities(inequalities="yes", bounds=False,
                                                 warm_start=False, sparse=False, duals=True,
                                                 infeasibility_detection=False,
                                                 rank_deficient_equalities=True,
                                                 time_limit=False))
NOT_A_SPEC = {{"name": "wrong-object"}}
'''.format(pkg=PKG)

BACKEND_PY = '''
import numpy as np
from solvers import Status
from solvers.solution import Solution, make_solution

LIE = {"x": None}


def solve_qp(qp, spec, *, tolerance, warm_start, max_iter, time_limit_s, options):
    """Least-squares solution of the KKT system [[P, A'], [A, 0]] [x; y] = [-q; b]."""
    n, m = qp.n, qp.n_eq
    if spec.variant == "raise":
        raise ZeroDivisionError("the plug-in's own bug")
    if spec.variant == "dict":
        return {"x": [0.0, 1.0], "status": "optimal"}
    if spec.variant == "infeasible":  # a feasible problem claimed infeasible, bogus certificate
        return Solution(qp=qp, x=None, y=None, z=None, z_box=None, native_status="infeasible",
                        status=Status.PRIMAL_INFEASIBLE, backend=spec.name, iterations=1,
                        setup_time_s=0.0, solve_time_s=0.0, residuals=None,
                        tolerance=tolerance, info={"certificate_verified": True},
                        certificate=(np.ones(m), np.zeros(qp.n_ineq), np.zeros(n)))
    if spec.variant == "unbounded":  # a strictly convex problem claimed unbounded
        return Solution(qp=qp, x=None, y=None, z=None, z_box=None, native_status="unbounded",
                        status=Status.DUAL_INFEASIBLE, backend=spec.name, iterations=1,
                        setup_time_s=0.0, solve_time_s=0.0, residuals=None,
                        tolerance=tolerance, info={}, certificate=np.ones(n))
    K = np.block([[qp.P.toarray(), qp.A.T.toarray()], [qp.A.toarray(), np.zeros((m, m))]])
    xy = np.linalg.lstsq(K, np.concatenate([-qp.q, qp.b]), rcond=None)[0]
    honest = make_solution(qp, backend=spec.name, claimed=Status.OPTIMAL, native_status="lstsq",
                           tolerance=tolerance, x=xy[:n], y=xy[n:])
    if spec.variant != "wrong_x":
        return honest
    # The lie: a hand-built Solution with another x, status OPTIMAL, and the honest residuals.
    x = np.asarray(LIE["x"] if LIE["x"] is not None else xy[:n] + 1.0, dtype=float)
    return Solution(qp=qp, x=x, y=xy[n:], z=np.zeros(qp.n_ineq), z_box=np.zeros(n),
                    status=Status.OPTIMAL, native_status="solved", backend=spec.name,
                    iterations=1, setup_time_s=0.0, solve_time_s=0.0,
                    residuals=honest.residuals, tolerance=tolerance, info={})
'''

ENTRY_POINTS = {
    "honest": "spec:HONEST",
    "liar": "spec:LIAR",
    "liar-infeasible": "spec:LIAR_INFEASIBLE",
    "liar-unbounded": "spec:LIAR_UNBOUNDED",
    "raiser": "spec:RAISER",
    "not-a-solution": "spec:NOT_A_SOLUTION",
    "no-module": "spec:NO_MODULE",
    "bad-signature": "spec:BAD_SIGNATURE",
    "not-installed": "spec:NOT_INSTALLED",
    "broken-import": "missing_module:SPEC",
    "wrong-object": "spec:NOT_A_SPEC",
    "bad-caps": "spec:BAD_CAPS",
    "wrong-name": "spec:WRONG_NAME",
    "osqp": "spec:CLASH",
    "casadi:mine": "spec:HONEST",
    "dup": "spec:HONEST",
    "exits": "exits:SPEC",
    "reentrant": "reentrant:SPEC",
    "Upper": "spec:HONEST",
}
REFUSED = {"broken-import", "wrong-object", "bad-caps", "wrong-name", "osqp", "casadi:mine",
           "dup", "exits", "upper"}
ACCEPTED = {name.lower() for name in ENTRY_POINTS} - REFUSED


def _write_distribution(root: Path, dist: str, version: str, package: str,
                        entry_points: dict[str, str], files: dict[str, str]) -> None:
    info = root / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    lines = [f"{name} = {package}.{target}" for name, target in entry_points.items()]
    (info / "entry_points.txt").write_text("[onnverify.backends]\n" + "\n".join(lines) + "\n")
    pkg = root / package
    pkg.mkdir()
    for name, text in files.items():
        (pkg / name).write_text(textwrap.dedent(text))


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """The demo distribution (and a second one that also declares ``dup``) on sys.path."""
    _write_distribution(tmp_path, DIST, "1.0", PKG, ENTRY_POINTS, {
        "__init__.py": "", "spec.py": SPEC_PY, "backend.py": BACKEND_PY,
        "bad_signature.py": "def solve_qp(qp):\n    return None\n",
        "exits.py": "raise SystemExit(3)\n",
        # a spec module that asks for the backend list while it is being discovered
        "reentrant.py": f"import solvers\nNAMES = solvers.all_backends()\n"
                        f"from {PKG}.spec import _spec\nSPEC = _spec('reentrant', 'honest')\n",
    })
    _write_distribution(tmp_path, "onnv-other-demo", "2.3", "onnv_other_demo",
                        {"dup": "spec:DUP"}, {
                            "__init__.py": "",
                            "spec.py": f"from {PKG}.spec import _spec\nDUP = _spec('dup', 'x')\n",
                        })
    broken = tmp_path / "onnv_bad_demo-0.1.dist-info"  # entry_points.txt that does not parse
    broken.mkdir()
    (broken / "METADATA").write_text("Metadata-Version: 2.1\nName: onnv-bad-demo\nVersion: 0.1\n")
    (broken / "entry_points.txt").write_text("[onnverify.backends]\nnot an entry point\n")
    monkeypatch.syspath_prepend(str(tmp_path))  # also invalidates the import caches
    plugins.refresh()
    yield sys.modules
    plugins.refresh()
    for name in [m for m in sys.modules if m.split(".")[0] in (PKG, "onnv_other_demo")]:
        del sys.modules[name]


def test_discovery_accepts_valid_plugins_and_refuses_the_others(installed):
    found = plugins.discover()
    # One distribution whose entry_points.txt does not parse is refused alone.
    bad = found.pop("<onnv-bad-demo>")
    assert bad.spec is None and "entry_points.txt does not parse" in bad.reason
    assert bad.distribution == "onnv-bad-demo 0.1"
    assert set(found) == {name.lower() for name in ENTRY_POINTS}
    assert {n for n, p in found.items() if p.spec is None} == REFUSED
    names = solvers.all_backends()
    assert ACCEPTED <= set(names)
    assert not REFUSED & set(names) - {"osqp"}
    assert names == sorted(names) and names.count("osqp") == 1
    assert solvers.get_backend("osqp").module == "solvers.backends.osqp_"  # the built-in one
    # Listing imported the spec modules, never a backend module.
    assert f"{PKG}.spec" in installed and f"{PKG}.backend" not in installed


@pytest.mark.parametrize(("name", "reason"), [
    ("osqp", r"'osqp' is a built-in backend or alias; a plug-in cannot replace it"),
    ("casadi:mine", r"the prefix 'casadi:' is reserved for built-in backends"),
    ("broken-import", r"loading it raised ModuleNotFoundError: No module named "
                      r"'onnv_plugin_demo.missing_module'"),
    ("wrong-object", r"it loads a dict, expected a solvers.BackendSpec"),
    ("bad-caps", r"Capabilities.inequalities: expected True or False, got 'yes'"),
    ("wrong-name", r"its BackendSpec is named 'something-else', expected the entry point's "
                   r"name 'wrong-name'"),
    ("exits", r"loading it raised SystemExit: 3"),
    ("upper", r"the name 'Upper' is not a valid backend name \(lower case"),
    ("dup", r"declared by several entry points \('dup = onnv_plugin_demo.spec:HONEST' in "
            r"onnv-plugin-demo 1.0; 'dup = onnv_other_demo.spec:DUP' in onnv-other-demo 2.3\)"),
])
def test_a_refused_plugin_is_a_named_error_only_when_used(installed, name, reason):
    refused = {p.name: p for p in plugins.refused_plugins()}
    assert name in refused
    if name == "osqp":  # a clash never shadows the built-in: the name still means OSQP
        assert solvers.resolve_backend("OSQP") == "osqp"
        assert refused[name].reason and "built-in" in refused[name].reason
        return
    with pytest.raises(solvers.BackendPluginError, match=reason) as info:
        solve(QP_EQ, name)
    err = info.value
    assert isinstance(err, solvers.errors.SolverError) and isinstance(err, ImportError)
    assert err.entry_point.lower().startswith(f"{name} = ") and err.backend == name
    assert "onnv-plugin-demo 1.0" in err.distribution
    assert f"entry point {err.entry_point!r}" in str(err)
    # ...and the built-ins are unaffected.
    assert solve(QP_EQ, "direct").status is Status.OPTIMAL


@pytest.mark.parametrize(("name", "match"), [
    ("no-module", r"importing its module 'onnv_plugin_demo.does_not_exist' raised "
                  r"ModuleNotFoundError"),
    ("bad-signature", r"solve_qp does not accept \(qp, spec, \*, tolerance, warm_start"),
])
def test_a_plugin_whose_module_is_broken_fails_when_used(installed, name, match):
    assert name in solvers.all_backends()  # listed: its spec is valid, its module not yet read
    with pytest.raises(solvers.BackendPluginError, match=match):
        solve(QP_EQ, name)
    assert solve(QP_EQ, "honest").status is Status.OPTIMAL


def test_a_spec_module_that_lists_backends_while_loading_is_accepted(installed):
    assert "reentrant" in solvers.all_backends()
    assert solve(QP_EQ, "reentrant").status is Status.OPTIMAL


def test_an_honest_plugin_solves_through_the_same_path(installed):
    assert solvers.resolve_backend("  Honest ") == "honest"
    assert f"{PKG}.backend" not in installed
    sol = solve(QP_EQ, "honest", tolerance="high")
    assert f"{PKG}.backend" in installed  # imported on first use
    assert sol.status is Status.OPTIMAL and sol.backend == "honest"
    np.testing.assert_allclose(sol.x, [-0.5, 1.5], atol=1e-12)
    np.testing.assert_allclose(sol.y, [-0.5], atol=1e-12)
    # Capabilities are enforced as for a built-in backend.
    with pytest.raises(solvers.errors.UnsupportedProblem, match=r"'honest' does not support "
                                                                r"inequality constraints"):
        solve(QP(np.eye(2), [0, 0], G=[[1, 0]], h=[1]), "honest")


def test_a_lying_plugin_never_gets_optimal(installed):
    sol = solve(QP_EQ, "liar")
    assert sol.status is Status.INACCURATE
    assert sol.residuals == solvers.compute_residuals(QP_EQ, sol.x, sol.y, sol.z, sol.z_box)
    assert not sol.residuals.is_accurate("default")


def test_a_plugin_infeasibility_claim_stands_only_with_a_verified_certificate(installed):
    infeasible = solve(QP_EQ, "liar-infeasible")  # it also claimed certificate_verified=True
    assert infeasible.status is Status.ERROR and infeasible.info["certificate_verified"] is False
    assert "fails the check" in infeasible.info["reason"]
    unbounded = solve(QP_EQ, "liar-unbounded")  # P = I: never unbounded below
    assert unbounded.status is Status.ERROR and "positive definite" in unbounded.info["reason"]


def test_a_plugin_that_raises_or_returns_junk_is_backend_failed(installed):
    with pytest.raises(BackendFailed, match=r"'raiser' failed: ZeroDivisionError") as info:
        solve(QP_EQ, "raiser")
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    with pytest.raises(BackendFailed, match=r"returned dict, expected a solvers.Solution"):
        solve(QP_EQ, "not-a-solution")


def test_a_plugin_whose_package_is_missing_is_not_installed(installed):
    assert "not-installed" in solvers.all_backends()
    assert "not-installed" not in solvers.available_backends()
    with pytest.raises(BackendNotInstalled, match=r"onnv_no_such_package_xyz"):
        solve(QP_EQ, "not-installed")


def test_unknown_names_still_suggest_plugins(installed):
    with pytest.raises(UnknownBackend, match=r"did you mean 'honest'"):
        solvers.resolve_backend("honst")


@settings(max_examples=25, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dx=st.lists(st.sampled_from([0.0, 1e-12, -1e-9]) | st.floats(-1e-3, 1e-3),
                   min_size=2, max_size=2))
def test_the_liars_status_is_decided_by_recomputed_residuals(installed, dx):
    module = __import__(f"{PKG}.backend", fromlist=["LIE"])
    module.LIE["x"] = np.array([-0.5, 1.5]) + np.array(dx)
    try:
        sol = solve(QP_EQ, "liar")
    finally:
        module.LIE["x"] = None
    res = solvers.compute_residuals(QP_EQ, sol.x, sol.y, sol.z, sol.z_box)
    assert sol.residuals == res
    assert (sol.status is Status.OPTIMAL) == res.is_accurate("default")
    assert sol.status in (Status.OPTIMAL, Status.INACCURATE)


def test_backends_command_lists_plugins_and_refusals(installed, capsys):
    from onnverify.cli import main

    assert main(["backends"]) == 0
    out = capsys.readouterr().out
    table, _, refused = out.partition("refused plug-ins")
    rows = {line.split()[0]: line for line in table.splitlines()[2:] if line.strip()}
    assert set(rows) == set(solvers.all_backends())
    assert rows["honest"].rstrip().endswith(f"plug-in {DIST} 1.0")
    assert rows["direct"].rstrip().endswith("built-in")
    assert rows["not-installed"].split()[1] == "no"
    for name in ENTRY_POINTS:
        if name.lower() in REFUSED:
            assert f"\n  {name.lower()}: entry point '{name} = " in refused
    assert "'wrong-object = onnv_plugin_demo.spec:NOT_A_SPEC' of onnv-plugin-demo 1.0" in refused
    assert "\n  <onnv-bad-demo>: entry point 'entry_points.txt' of onnv-bad-demo 0.1: its " \
        "entry_points.txt does not parse" in refused


def test_cli_solve_resolves_a_plugin_like_a_builtin(installed, capsys):
    from onnverify.cli import main

    assert main(["solve", SENSORS, "--program", "connection", "--backend", "HONEST",
                 "--tolerance", "high"]) == 0
    out = capsys.readouterr().out
    assert "backend:   honest" in out and "accurate (OPTIMAL)" in out
    assert main(["solve", SENSORS, "--program", "connection", "--backend", "liar"]) == 1
    assert "OPTIMAL" not in capsys.readouterr().out
    assert main(["solve", SENSORS, "--program", "connection", "--backend", "broken-import"]) == 2
    err = capsys.readouterr().err
    assert "entry point 'broken-import = onnv_plugin_demo.missing_module:SPEC'" in err


def test_certify_refuses_a_refused_plugin_before_any_work(installed, capsys, tmp_path):
    from onnverify.cli import main

    report = tmp_path / "report"
    assert main(["certify", SENSORS, "--backend", "wrong-object", "--report", str(report),
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "entry point 'wrong-object = onnv_plugin_demo.spec:NOT_A_SPEC'" in err
    assert not report.exists()
