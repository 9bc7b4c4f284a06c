"""certify within time and memory budgets: claims over budget are INCONCLUSIVE by name (up front
from the cost model, or stopped in their own process), never a MemoryError or a missing claim."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _certificates_toys import ToyBound, ToyScene, install
from hypothesis import given
from hypothesis import strategies as st

import certificates
from certificates import Verdict
from certificates._internal import costs
from certificates._internal.tasks import _can_fork
from certificates.certification import certify
from certificates.registry import _REGISTRY
from certificates.registry import claims as registered_claims
from certificates.errors import CertificateError
from certificates.report import render_markdown
from onnverify._internal.markdown import md_escape

needs_fork = pytest.mark.skipif(not _can_fork(), reason="limits are enforced where os.fork and /proc exist")


class ToySleep(ToyBound):
    """Sleeps far past any test's time limit, after writing its pid where the test can read it."""

    id = "TOY.sleep"

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Any:
        Path(os.environ["TOY_PID_FILE"]).write_text(str(os.getpid()))
        time.sleep(120.0)
        return super().evaluate(x, backend=backend, tolerance=tolerance)


class ToyHog(ToyBound):
    """Allocates (and touches) 32 MB at a time, up to 2 GiB: a claim that outgrows any small budget."""

    id = "TOY.hog"

    def evaluate(self, x: Any, *, backend: str, tolerance: Any) -> Any:
        held = []
        for _ in range(64):
            held.append(np.ones(4 * 2**20))
            time.sleep(0.02)
        return super().evaluate(x, backend=backend, tolerance=tolerance)


class ToyNeverBuilt(ToyBound):
    """A claim whose input must never be built (its estimate is over every budget)."""

    id = "TOY.never_built"

    def from_user(self, scene: Any = None, design: Any = None) -> Any:
        raise AssertionError("from_user called for a claim refused up front")


@pytest.fixture
def toys(monkeypatch):
    found = install(monkeypatch)
    for cls in (ToySleep, ToyHog, ToyNeverBuilt):
        monkeypatch.setitem(_REGISTRY, cls.id, cls())
    return found


def _tiny_scene():
    from onnverify import Scene

    return Scene(node_ids=("a", "b", "c", "d"), edges=[("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")],
                 states=[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], name="square")


def test_every_registered_claim_appears_when_the_budget_refuses_all(monkeypatch):
    # 1 MB: below every estimate, so no claim is built or run; each is INCONCLUSIVE naming the
    # estimate, the budget and the scene's size, or (a design claim without a design) not applicable.
    from onnverify.ortsf import LoopDesign

    design = LoopDesign.from_file(Path(__file__).parents[2] / "examples" / "designs" / "servo_delay.json")
    cset = certify(_tiny_scene(), design=design, max_workers=1, progress=False, max_memory_gb=0.001)
    ids = {c.id for c in registered_claims()}
    assert set(cset.claim_ids) | set(cset.not_applicable) == ids
    assert not set(cset.claim_ids) & set(cset.not_applicable)
    assert cset.claim_ids  # the scene and the design make most claims apply
    for cert in cset:
        assert cert.verdict is Verdict.INCONCLUSIVE
        assert cert.claim in cert.reason and "not run" in cert.reason
        assert "4 nodes, 4 edges, 1 cycles" in cert.reason and "--max-memory-gb 0.001" in cert.reason
        assert cert.cost["stopped"] == "estimate" and cert.cost["estimate"]["memory_mb"] > 1.0
    text = render_markdown(cset)
    for claim_id in ids:
        assert md_escape(claim_id) in text
    assert os.environ.get("ONNVERIFY_MAX_MEMORY_GB") is None or os.environ["ONNVERIFY_MAX_MEMORY_GB"] != "0.001"


def test_over_budget_claim_is_refused_before_its_input_is_built(toys, monkeypatch):
    huge = costs.CostModel("a dense 10^6 x 10^6 matrix", lambda s: 1e6, dense_copies=1, applies=lambda s: True)
    monkeypatch.setitem(costs.MODELS, "TOY.never_built", huge)
    cset = certify(ToyScene(3.0), claims=["TOY.never_built", "TOY.bound"], max_workers=1, progress=False,
                   max_memory_gb=1.0)
    refused = cset.certificate("TOY.never_built")
    assert refused.verdict is Verdict.INCONCLUSIVE
    assert "7.45e+03 GiB" in refused.reason and "a dense 10^6 x 10^6 matrix" in refused.reason
    assert "over the 1 GiB a claim may use (--max-memory-gb 1)" in refused.reason
    assert cset.certificate("TOY.bound").verdict is Verdict.HOLDS


@needs_fork
def test_claim_past_the_time_limit_is_stopped_and_the_others_finish(toys, tmp_path, monkeypatch):
    monkeypatch.setenv("TOY_PID_FILE", str(tmp_path / "pid"))
    cset = certify(ToyScene(3.0), claims=["TOY.sleep", "TOY.bound", "TOY.int"], max_workers=2, progress=False,
                   time_limit_s=1.0)
    stopped = cset.certificate("TOY.sleep")
    assert stopped.verdict is Verdict.INCONCLUSIVE
    assert "TOY.sleep stopped at the time limit" in stopped.reason and "--time-limit-s 1" in stopped.reason
    assert stopped.cost["stopped"] == "time" and 1.0 <= stopped.cost["wall_s"] < 120.0  # it sleeps 120 s
    assert cset.certificate("TOY.bound").verdict is Verdict.HOLDS
    assert cset.certificate("TOY.int").verdict is Verdict.HOLDS
    pid = int((tmp_path / "pid").read_text())
    assert not Path(f"/proc/{pid}").exists()  # killed and reaped, not left running


@needs_fork
def test_claim_that_outgrows_its_memory_share_is_stopped(toys):
    cset = certify(ToyScene(3.0), claims=["TOY.hog", "TOY.bound"], max_workers=1, progress=False,
                   max_memory_gb=0.25)
    hog = cset.certificate("TOY.hog")
    assert hog.verdict is Verdict.INCONCLUSIVE
    assert "TOY.hog stopped at the memory budget" in hog.reason and "--max-memory-gb 0.25" in hog.reason
    assert hog.cost["stopped"] == "memory"
    assert 200.0 < hog.cost["peak_private_mb"] < 2048.0
    assert cset.certificate("TOY.bound").verdict is Verdict.HOLDS


def test_cost_fields_are_present_and_non_negative():
    cset = certify(_tiny_scene(), claims=["FR.unit_weights", "SP.weyl", "T5.infeasible"], max_workers=1,
                   progress=False, max_memory_gb=2.0)
    assert set(cset.claim_ids) | set(cset.not_applicable) == {"FR.unit_weights", "SP.weyl", "T5.infeasible"}
    for cert in cset:
        cost = cert.to_dict()["cost"]
        assert cost["wall_s"] >= 0.0 and cost["stopped"] is None
        assert cost["cpu_s"] is None or 0.0 <= cost["cpu_s"]
        assert cost["estimate"]["memory_mb"] > 0 and cost["estimate"]["time_s"] > 0
        assert cost["limits"] == {"time_limit_s": 300.0, "memory_limit_mb": 2048.0, "max_memory_gb": 2.0, "workers": 1}
        if cost["isolated"]:
            assert cost["peak_rss_mb"] > 0 and cost["peak_private_mb"] >= 0
        assert "Cost:" in render_markdown(cset)
    assert cset.provenance["size"] == {"nodes": 4, "edges": 4, "cycles": 1, "state_dim": 2}


@pytest.mark.parametrize("field, value", [("time_limit_s", -1.0), ("time_limit_s", math.nan),
                                          ("max_memory_gb", 0.0), ("max_memory_gb", True)])
def test_bad_budgets_are_named_errors(field, value):
    with pytest.raises(CertificateError, match=field):
        certify(_tiny_scene(), claims=["SP.weyl"], max_workers=1, progress=False, **{field: value})


def test_cli_passes_the_budgets(tmp_path, monkeypatch):
    from onnverify.cli import main

    scene = _tiny_scene().to_file(tmp_path / "square.json")
    # set, then removed: monkeypatch records it and undoes what the CLI's option writes to os.environ
    monkeypatch.setenv("ONNVERIFY_MAX_MEMORY_GB", "1")
    monkeypatch.delenv("ONNVERIFY_MAX_MEMORY_GB")
    code = main(["certify", str(scene), "--claims", "SP.weyl", "--max-memory-gb", "0.001", "--time-limit-s", "5",
                 "--workers", "1", "--no-progress", "--report", str(tmp_path / "out")])
    assert code == 0
    import json

    report = json.loads((tmp_path / "out" / "report.json").read_text())
    (cert,) = report["certificates"]
    assert cert["verdict"] == "INCONCLUSIVE" and cert["cost"]["limits"]["time_limit_s"] == 5.0
    assert "--max-memory-gb 0.001" in cert["reason"]
    with pytest.raises(SystemExit):
        main(["certify", str(scene), "--time-limit-s", "-3"])


def test_every_registered_claim_has_a_cost_model():
    assert {c.id for c in registered_claims()} <= set(costs.MODELS)


sizes = st.builds(costs.InputSize, nodes=st.integers(0, 10**6), edges=st.integers(0, 3 * 10**6),
                  cycles=st.integers(0, 2 * 10**6), state_dim=st.integers(1, 6), nnz_c=st.integers(0, 10**7))


@given(size=sizes, grow=st.integers(1, 10))
def test_estimates_are_finite_positive_and_grow_with_the_scene(size, grow):
    bigger = costs.InputSize(size.nodes * grow, size.edges * grow, size.cycles * grow, size.state_dim,
                             size.nnz_c * grow)
    for claim_id, model in costs.MODELS.items():
        small, large = costs.estimate(claim_id, size), costs.estimate(claim_id, bigger)
        assert 0 < small.memory_bytes < math.inf and 0 < small.time_s < math.inf
        # estimates grow along one route; a claim whose dense route ends at a size limit (its dense side
        # drops to 0 there: a sparse route or a refusal naming the size) may need less above the limit
        if not (model.side(size) > 0 and model.side(bigger) == 0):
            assert large.memory_bytes >= small.memory_bytes, claim_id
            assert large.time_s >= small.time_s, claim_id
        assert small.time_class in ("seconds", "minutes", "hours", "days")


def test_consensus_model_is_quadratic_up_to_1500_edges_and_linear_above():
    # T1.* hold dense m x m matrices up to 1,500 edges and run a sparse route above (certified
    # Lanczos + Cholesky enclosures), whose memory grows with the serialized scene only.
    a = costs.estimate("T1.rate", costs.InputSize(nodes=100, edges=300, cycles=201))
    b = costs.estimate("T1.rate", costs.InputSize(nodes=500, edges=1500, cycles=1001))
    dense = costs.MODELS["T1.rate"].dense_copies * 8.0
    assert b.memory_bytes - a.memory_bytes >= dense * (1500**2 - 300**2)
    c = costs.estimate("T1.rate", costs.InputSize(nodes=1000, edges=3000, cycles=2001))
    d = costs.estimate("T1.rate", costs.InputSize(nodes=10000, edges=30000, cycles=20001))
    numbers = (costs.InputSize(nodes=10000, edges=30000, cycles=20001).scene_numbers
               - costs.InputSize(nodes=1000, edges=3000, cycles=2001).scene_numbers)
    assert 0 < d.memory_bytes - c.memory_bytes <= 2 * 60.0 * numbers
    assert d.memory_bytes < 2**30 and d.time_s < 10 * c.time_s


def test_certificates_api_exports_the_default_time_limit():
    from certificates.certification import DEFAULT_TIME_LIMIT_S

    assert DEFAULT_TIME_LIMIT_S > 0 and callable(certificates.certify)


def test_scene_zero_states_are_checked_against_the_budget_before_allocation(monkeypatch):
    # one 10,000-dimensional offset on 20,000 nodes would allocate 1.5 GiB of zero states
    from onnverify import Scene
    from onnverify.errors import OverBudgetError

    monkeypatch.setenv("ONNVERIFY_MAX_MEMORY_GB", "0.5")
    with pytest.raises(OverBudgetError, match=r"states: 20000 zero states of dimension 10000 needs about 1\.5 GiB"):
        Scene(node_ids=tuple(f"n{i}" for i in range(20_000)), edges=[("n0", "n1")], offsets=np.zeros((1, 10_000)))


def test_scene_file_state_dim_is_checked_before_allocation(tmp_path, monkeypatch):
    import json

    from onnverify import Scene
    from onnverify.errors import OverBudgetError

    monkeypatch.setenv("ONNVERIFY_MAX_MEMORY_GB", "1")
    doc = {"format": "onnverify-scene", "version": 1, "state_dim": 100_000,
           "nodes": [{"id": f"n{i}"} for i in range(20_000)], "edges": [{"source": "n0", "target": "n1"}]}
    path = tmp_path / "wide.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(OverBudgetError, match=r"state_dim: 20000 node states .* needs about 74\.5 GiB"):
        Scene.from_file(path)


def test_claims_are_handed_to_the_pool_longest_first(monkeypatch):
    import importlib

    certify_module = importlib.import_module("certificates.certification")  # the module, not the function
    seen: list[str] = []

    def capture(worker, tasks, **kwargs):
        seen.extend(t.claim_id for t in tasks)
        return []

    monkeypatch.setattr(certify_module, "run_tasks", capture)
    ids = ["SP.weyl", "T1.averaged", "FR.unit_weights", "T6.continuity.rank_change", "PM.delay"]
    cset = certify(_tiny_scene(), claims=ids, max_workers=2, progress=False, max_memory_gb=2.0)
    size = costs.InputSize.of(_tiny_scene())
    expected = sorted(ids[:4], key=lambda cid: -costs.estimate(cid, size).time_s)
    assert seen == expected and seen[0] == "T1.averaged"
    assert "PM.delay" in cset.not_applicable  # a design claim without a design is never sent the scene


def test_a_pool_worker_killed_from_outside_does_not_lose_the_report(monkeypatch):
    import importlib

    from onnverify.errors import TaskFailedError

    certify_module = importlib.import_module("certificates.certification")

    def broken_pool(worker, tasks, **kwargs):
        raise TaskFailedError(0, tasks[0], RuntimeError("A process in the process pool was terminated abruptly"))

    monkeypatch.setattr(certify_module, "run_tasks", broken_pool)
    cset = certify(_tiny_scene(), claims=["SP.weyl", "FR.unit_weights"], max_workers=2, progress=False,
                   max_memory_gb=2.0)
    assert set(cset.claim_ids) == {"SP.weyl", "FR.unit_weights"}
    assert all(c.verdict is not Verdict.INCONCLUSIVE for c in cset)
