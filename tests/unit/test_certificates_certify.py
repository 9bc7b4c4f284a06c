"""certify, audit and search on toy claims whose verdicts follow from their own arithmetic."""

from __future__ import annotations

import dataclasses
import json

import pytest
from _certificates_toys import ToyNeverRefuted, ToyScene, install

import certificates
from certificates import Verdict
from certificates.auditing import audit
from certificates.certification import REPORT_SCHEMA, CertificateSet, certify
from certificates.counterexamples import search
from certificates.registry import claims as registered_claims
from certificates.errors import CertificateError, ClaimInputError, SearchError, UnknownClaim


@pytest.fixture
def toys(monkeypatch):
    return install(monkeypatch)


def test_public_functions_are_callable():
    import importlib

    modules = {"certify": "certification", "search": "counterexamples", "audit": "auditing"}
    for name, module_name in modules.items():
        module = importlib.import_module(f"certificates.{module_name}")  # what a user import does first
        assert callable(getattr(certificates, name)), name
        assert getattr(certificates, module_name) is module  # the module is not shadowed
        assert getattr(module, name) is getattr(certificates, name)
    assert certificates.CertificateSet is CertificateSet


TOY_IDS = ["TOY.bound", "TOY.int", "TOY.arith", "TOY.crash", "TOY.baduser"]


def test_certify_runs_every_applicable_claim(toys):
    cset = certify(ToyScene(3.0), claims=TOY_IDS, max_workers=1, progress=False)
    assert isinstance(cset, CertificateSet) and cset.kind == "certify"
    assert cset.claim_ids == tuple(sorted(TOY_IDS))
    verdicts = {c.claim: c.verdict for c in cset}
    assert verdicts["TOY.bound"] is Verdict.HOLDS  # 3 <= 10
    assert verdicts["TOY.int"] is Verdict.HOLDS  # 3 <= 1000
    # An arithmetic failure, a crashing claim and a from_user that raises: INCONCLUSIVE, saying why.
    assert verdicts["TOY.arith"] is Verdict.INCONCLUSIVE
    assert "RuntimeError: bug in the toy claim" in cset.certificate("TOY.crash").reason
    assert "could not be built from this scene/design" in cset.certificate("TOY.baduser").reason
    assert cset.summary == {"HOLDS": 2, "REFUTED": 0, "ASSUMPTIONS_UNMET": 0, "INCONCLUSIVE": 3}
    assert len(cset) == 5


def test_certify_skips_claims_that_do_not_apply(toys):
    cset = certify(ToyScene(None), claims=["TOY.bound", "TOY.int"], max_workers=1, progress=False)
    assert cset.certificates == ()
    assert cset.not_applicable == ("TOY.bound", "TOY.int")


def test_certify_parallel_equals_serial(toys):
    ids = ["TOY.bound", "TOY.int", "TOY.crash"]
    serial = certify(ToyScene(12.0), claims=ids, max_workers=1, progress=False)
    pooled = certify(ToyScene(12.0), claims=ids, max_workers=2, progress=False)
    strip = [(c.claim, c.verdict, c.rigor, c.measured, c.slack, c.reason) for c in serial]
    assert strip == [(c.claim, c.verdict, c.rigor, c.measured, c.slack, c.reason) for c in pooled]
    assert serial.certificate("TOY.bound").verdict is Verdict.REFUTED  # 12 > 10, exactly


def test_certify_records_the_scene_file(toys, tmp_path):
    scene_file = tmp_path / "two.json"
    scene_file.write_text(json.dumps({
        "name": "two nodes",
        "nodes": [{"id": "a", "state": [0.0]}, {"id": "b", "state": [1.0]}],
        "edges": [{"source": "a", "target": "b", "signal": 1.0}],
    }))
    cset = certify(scene_file, claims=["TOY.bound"], max_workers=1, progress=False)
    assert cset.provenance["scene_file"] == str(scene_file)
    assert len(cset.provenance["scene_sha256"]) == 64
    assert cset.provenance["scene_name"] == "two nodes"
    assert cset.provenance["design_file"] is None
    assert cset.not_applicable == ("TOY.bound",)  # a real Scene has no toy_x


@pytest.mark.parametrize(
    ("args", "kwargs", "error", "match"),
    [
        ((None,), {}, ClaimInputError, "give a scene, a loop design, or both"),
        ((ToyScene(1.0),), {"claims": "TOY.bound"}, ClaimInputError, "a single string"),
        ((ToyScene(1.0),), {"claims": ["TOY.nope"]}, UnknownClaim, "TOY.nope"),
        ((ToyScene(1.0),), {"tolerance": "tight"}, ClaimInputError, "tolerance='tight'"),
    ],
)
def test_certify_rejects(toys, args, kwargs, error, match):
    with pytest.raises(error, match=match):
        certify(*args, max_workers=1, progress=False, **kwargs)


def test_set_to_dict_and_fail_on(toys):
    cset = certify(ToyScene(12.0), claims=["TOY.bound", "TOY.int", "TOY.arith"], max_workers=1,
                                progress=False)
    data = cset.to_dict()
    assert data["schema"] == REPORT_SCHEMA
    assert [c["claim"] for c in data["certificates"]] == ["TOY.arith", "TOY.bound", "TOY.int"]
    assert data["summary"]["REFUTED"] == 1 and data["summary"]["INCONCLUSIVE"] == 1
    assert [c.claim for c in cset.failing("refuted")] == ["TOY.bound"]
    assert [c.claim for c in cset.failing("inconclusive")] == ["TOY.arith", "TOY.bound"]
    assert cset.failing(None) == ()
    with pytest.raises(CertificateError, match="fail_on='holds'"):
        cset.failing("holds")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cset.kind = "audit"


def test_audit_has_every_selected_id_even_without_canonical_input(toys):
    ids = ["TOY.bound", "TOY.nocanonical", "TOY.crash"]
    cset = audit(claims=ids, max_workers=1, progress=False)
    assert cset.kind == "audit" and cset.claim_ids == tuple(sorted(ids))
    bad = cset.certificate("TOY.nocanonical")
    assert bad.verdict is Verdict.INCONCLUSIVE
    assert "canonical input could not be built" in bad.reason and "the paper gives no numbers" in bad.reason
    assert cset.certificate("TOY.bound").verdict is Verdict.HOLDS  # canonical 3.0 <= 10
    assert cset.certificate("TOY.crash").verdict is Verdict.INCONCLUSIVE


def test_audit_default_covers_the_whole_registry(toys, monkeypatch):
    # Only the toys, so that the real claims' cost stays out of a unit test.
    from certificates.registry import _REGISTRY

    for claim_id in list(_REGISTRY):
        if not claim_id.startswith("TOY."):
            monkeypatch.delitem(_REGISTRY, claim_id)
    cset = audit(max_workers=1, progress=False)
    assert set(cset.claim_ids) == {c.id for c in registered_claims()}


# ---------------------------------------------------------------- search


def test_search_shrinks_to_the_simplest_counterexample(toys):
    cert = search("TOY.int", max_examples=50, seed=3)
    assert cert.verdict is Verdict.REFUTED
    assert cert.counterexample == {"kind": "number", "data": {"n": 1001}}
    record = cert.artifacts["search"]
    assert record["found_counterexample"] and record["seed"] == 3
    assert 1 <= record["examples_tried"] <= record["evaluations"]
    assert certificates.replay(cert).verdict is Verdict.REFUTED


@pytest.mark.parametrize("claim_id", ["TOY.bound", "TOY.never"])
def test_search_is_deterministic_for_a_seed(toys, claim_id):
    first = search(claim_id, max_examples=30, seed=11)
    again = search(claim_id, max_examples=30, seed=11)
    keys = ("evaluations", "examples_tried", "verdicts", "best_slack")
    assert first.input == again.input and first.verdict is again.verdict
    assert [first.artifacts["search"][k] for k in keys] == [again.artifacts["search"][k] for k in keys]


def test_search_without_counterexample_returns_the_smallest_slack(toys):
    ToyNeverRefuted.seen = []
    cert = search("TOY.never", max_examples=40, seed=0)
    assert cert.verdict is Verdict.HOLDS
    assert not cert.artifacts["search"]["found_counterexample"]
    assert cert.slack == pytest.approx(10.0 - max(ToyNeverRefuted.seen))
    assert cert.artifacts["search"]["evaluations"] == len(ToyNeverRefuted.seen)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"claim_id": "TOY.bound", "max_examples": 0}, SearchError, "max_examples=0"),
        ({"claim_id": "TOY.bound", "seed": -1}, SearchError, "seed=-1"),
        ({"claim_id": "TOY.bound", "seed": 1.5}, SearchError, "seed=1.5"),
        ({"claim_id": "TOY.bond"}, UnknownClaim, "did you mean"),
        ({"claim_id": "TOY.bound", "tolerance": "tight"}, ClaimInputError, "tolerance"),
    ],
)
def test_search_rejects(toys, kwargs, error, match):
    with pytest.raises(error, match=match):
        search(**kwargs)


def test_search_with_an_unsatisfiable_strategy(toys, monkeypatch):
    from hypothesis import strategies as st

    monkeypatch.setattr(type(toys["TOY.bound"]), "strategy", lambda self: st.floats(0, 1).filter(lambda x: False))
    with pytest.raises(SearchError, match="generated no valid input"):
        search("TOY.bound", max_examples=5)


def test_search_progress_does_not_change_the_answer(toys):
    quiet = search("TOY.int", max_examples=20, seed=5)
    shown = search("TOY.int", max_examples=20, seed=5, progress=True)
    assert shown.input == quiet.input
    assert shown.artifacts["search"]["evaluations"] == quiet.artifacts["search"]["evaluations"]


def test_certify_on_a_dask_client_equals_serial(toys):
    distributed = pytest.importorskip("distributed")
    ids = ["TOY.bound", "TOY.int", "TOY.crash"]
    serial = certify(ToyScene(12.0), claims=ids, max_workers=1, progress=False)
    # Threads in this process, so that the toys registered here are registered on the workers too.
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=2, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster, set_as_default=False) as client:
        on_dask = certify(ToyScene(12.0), claims=ids, client=client, progress=False)
    assert [(c.claim, c.verdict, c.measured, c.reason) for c in on_dask] == [
        (c.claim, c.verdict, c.measured, c.reason) for c in serial
    ]


def test_search_a_claim_without_a_strategy(toys, monkeypatch):
    def no_strategy(self):
        raise NotImplementedError("not yet")

    monkeypatch.setattr(type(toys["TOY.bound"]), "strategy", no_strategy)
    with pytest.raises(SearchError, match="has no input strategy to search with \\(not yet\\)"):
        search("TOY.bound", max_examples=5)
