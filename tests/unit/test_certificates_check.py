"""Registry, check, replay and injected solver failures, on toy claims registered per test."""

from __future__ import annotations

import json

import numpy as np
import pytest
from _certificates_toys import HOSTILE, ToyBound, install

import certificates
from certificates import Rigor, Verdict
from certificates.auditing import audit
from certificates.certification import certify
from certificates.registry import claims as registered_claims
from certificates.errors import ClaimInputError, ReplayError, UnknownClaim

REQUIRED_KEYS = {
    "claim", "verdict", "rigor", "reading", "bound", "measured", "slack", "units",
    "assumptions", "input", "solutions", "elapsed_s",
}


@pytest.fixture
def toys(monkeypatch):
    return install(monkeypatch)


def test_public_claims_function_survives_loading(toys):
    # Loading the registry imports the subpackage certificates.claims, which must not shadow
    # the public function of the same name.
    assert callable(certificates.claims)
    assert [c.id for c in certificates.claims()] == [c.id for c in registered_claims()]


def test_registry_lists_and_finds(toys):
    ids = [c.id for c in registered_claims()]
    assert ids == sorted(ids)
    assert "TOY.bound" in ids
    assert certificates.claim("TOY.bound") is toys["TOY.bound"]


def test_unknown_claim_suggests_nearest(toys):
    with pytest.raises(UnknownClaim, match=r"'TOY\.bund' is not a registered claim; did you mean 'TOY\.bound'"):
        certificates.claim("TOY.bund")
    with pytest.raises(KeyError):  # UnknownClaim is also a KeyError
        certificates.check("no.such.claim", 1.0)


def test_registering_an_id_twice_raises(toys, monkeypatch):
    class Other(ToyBound):
        pass

    with pytest.raises(ValueError, match="registered twice"):
        certificates.register(Other)


@pytest.mark.parametrize(
    ("claim_id", "value", "kwargs", "error", "match"),
    [
        ("TOY.bound", "three", {}, ClaimInputError, "takes a number, got str"),
        ("TOY.bound", None, {}, ClaimInputError, "takes a number, got NoneType"),
        ("TOY.bound", 1.0, {"tolerance": "tight"}, ClaimInputError, "tolerance='tight'"),
        ("TOY.bound", 1.0, {"tolerance": -1.0}, ClaimInputError, "finite number > 0"),
        ("TOY.crash", 1.0, {}, RuntimeError, "bug in the toy claim"),
    ],
)
def test_check_rejects(toys, claim_id, value, kwargs, error, match):
    with pytest.raises(error, match=match):
        certificates.check(claim_id, value, **kwargs)


@pytest.mark.parametrize(
    ("x", "verdict", "rigor"),
    [
        (3.0, Verdict.HOLDS, Rigor.NUMERICAL),
        (10.0, Verdict.INCONCLUSIVE, Rigor.NUMERICAL),  # on the bound: inside the band
        (10.5, Verdict.REFUTED, Rigor.EXACT),  # violated, confirmed by the exact recheck
        (-45.0, Verdict.ASSUMPTIONS_UNMET, Rigor.NUMERICAL),
    ],
)
def test_check_toy_bound(toys, x, verdict, rigor):
    cert = certificates.check("TOY.bound", x)
    assert (cert.verdict, cert.rigor) == (verdict, rigor)
    assert cert.measured == x and cert.bound == 10.0
    assert cert.input == {"kind": "number", "data": {"x": x}}
    assert (cert.counterexample is not None) == (verdict is Verdict.REFUTED)
    assert cert.quantity("x").value == x
    assert cert.versions["python"]
    with pytest.raises(KeyError, match="this certificate has"):
        cert.quantity("nope")


def test_arithmetic_failure_is_inconclusive(toys):
    cert = certificates.check("TOY.arith", 1.0)
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert "ZeroDivisionError" in cert.reason


def test_certificate_dict_has_the_report_keys(toys):
    data = certificates.check("TOY.bound", 10.5).to_dict()
    assert REQUIRED_KEYS <= set(data)
    assert data["verdict"] == "REFUTED" and data["rigor"] == "exact"
    assert json.loads(json.dumps(data)) == data
    assert data["assumptions"][0]["holds"] is True


@pytest.mark.parametrize("x", [3.0, 10.0, 10.5, -45.0])
def test_replay_reproduces_verdict_and_numbers(toys, x):
    cert = certificates.check("TOY.bound", x, tolerance="low")
    for source in (cert, json.loads(json.dumps(cert.to_dict()))):
        again = certificates.replay(source)
        assert (again.verdict, again.rigor, again.measured, again.bound, again.slack) == (
            cert.verdict, cert.rigor, cert.measured, cert.bound, cert.slack
        )
        assert again.tolerances["tolerance"] == "low"


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"claim": "TOY.bound"}, "missing field 'input'"),
        ({"claim": "TOY.bound", "input": {"kind": "number", "data": {"y": 1}}}, "cannot decode a number"),
        ({"input": {"data": {}}}, "missing field 'claim'"),
    ],
)
def test_replay_errors(toys, data, match):
    with pytest.raises(ReplayError, match=match):
        certificates.replay(data)


def test_hostile_id_registers_and_checks(toys):
    cert = certificates.check(HOSTILE, 3.0)
    assert cert.claim == HOSTILE and cert.verdict is Verdict.HOLDS


# ---------------------------------------------------------------- injected solver failures


def _broken_solve(status_name):
    """A solvers.solve that returns a solution judged ``status_name`` by solvers itself."""
    import solvers
    from solvers.solution import make_solution

    def solve(qp, backend="direct", *, tolerance="default", **kwargs):
        if status_name == "ERROR":
            return make_solution(qp, backend=backend, claimed=solvers.Status.ERROR, native_status="crashed",
                                 tolerance=tolerance)
        # Claims OPTIMAL but x is far from the minimizer: solvers' own residuals say INACCURATE.
        return make_solution(qp, backend=backend, claimed=solvers.Status.OPTIMAL, native_status="solved",
                             tolerance=tolerance, x=np.array([-1e3]))

    return solve


@pytest.mark.backend("direct")
def test_toy_solve_holds_with_a_working_backend(toys):
    cert = certificates.check("TOY.solve", 2.0)
    assert cert.verdict is Verdict.HOLDS
    assert cert.solutions[0].accurate and cert.solutions[0].status == "OPTIMAL"
    assert cert.measured == pytest.approx(2.0)


@pytest.mark.parametrize("status", ["INACCURATE", "ERROR"])
def test_failed_solve_is_inconclusive_never_holds(toys, monkeypatch, status):
    import solvers

    monkeypatch.setattr(solvers, "solve", _broken_solve(status))
    # x = -1e3 would satisfy x <= c + 1 by a wide margin: only the solve record stops a HOLDS.
    cert = certificates.check("TOY.solve", 2.0)
    assert cert.verdict is Verdict.INCONCLUSIVE
    assert cert.solutions[0].status == status and not cert.solutions[0].accurate
    assert "failed or inaccurate solve" in cert.reason


def test_solver_exception_is_inconclusive(toys, monkeypatch):
    import solvers
    from solvers.errors import SolverError

    def raising(*args, **kwargs):
        raise SolverError("backend exploded")

    monkeypatch.setattr(solvers, "solve", raising)
    cert = certificates.check("TOY.solve", 2.0)
    assert cert.verdict is Verdict.INCONCLUSIVE and "backend exploded" in cert.reason


@pytest.mark.parametrize("status", ["INACCURATE", "ERROR"])
def test_failed_solve_is_inconclusive_through_certify_and_audit(toys, monkeypatch, status):
    import solvers
    from _certificates_toys import ToyScene

    monkeypatch.setattr(solvers, "solve", _broken_solve(status))
    certified = certify(ToyScene(2.0), claims=["TOY.solve"], max_workers=1, progress=False)
    audited = audit(claims=["TOY.solve"], max_workers=1, progress=False)
    for cset in (certified, audited):
        (cert,) = cset.certificates
        assert cert.verdict is Verdict.INCONCLUSIVE
