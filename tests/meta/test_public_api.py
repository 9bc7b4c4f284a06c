"""The public import paths are part of the contract (after google/jaxopt tests/import_test.py).

A name promised by an issue or the README must stay importable from the path users write;
every ``__all__`` is sorted and every name in it resolves.
"""

from __future__ import annotations

import importlib

import pytest

from _meta_public import PUBLIC_MODULES

# module -> names users are promised (issues 2-8, README). More may exist; these must.
PROMISED: dict[str, tuple[str, ...]] = {
    "onnverify": (
        "Scene", "SceneSequence", "build_connection", "build_consensus", "build_hierarchy",
        "build_paper_hierarchy", "build_penalty", "build_projection", "cochains",
        "consensus_iteration", "errors", "fusion", "ontology", "ortsf", "solve", "strategies",
        "topology",
    ),
    "solvers": (
        "QP", "Residuals", "Solution", "Status", "Tolerance", "available_backends",
        "backend_table", "compare", "Comparison", "direct", "errors", "solve",
    ),
    "certificates": (
        "Certificate", "CertificateSet", "Claim", "Rigor", "Verdict", "audit", "certify",
        "check", "claim", "claims", "render_html", "render_json", "render_markdown",
        "replay", "search", "write_report",
    ),
    "onnverify.topology": (
        "bottleneck", "context_distance", "diagrams", "edge_filtration", "forman_ricci",
        "neck_surgery",
    ),
    "onnverify.ortsf": (
        "FiniteDifferencePredictor", "LoopAnalysis", "LoopDesign", "SmithPredictor",
        "analyze_loop", "phase_margin_map", "simulate_loop",
    ),
    "onnverify.fusion": ("FusionResult", "SemanticMap", "fuse"),
    "onnverify.ontology": ("PAPER_RULES", "apply_rules"),
    "onnverify.campaign": ("map_tasks",),
}

SOLUTION_FIELDS = (
    "qp", "x", "y", "z", "z_box", "status", "native_status", "backend", "iterations",
    "setup_time_s", "solve_time_s", "residuals",
)
STATUS_NAMES = (
    "OPTIMAL", "INACCURATE", "PRIMAL_INFEASIBLE", "DUAL_INFEASIBLE", "MAX_ITER", "TIME_LIMIT", "ERROR",
)


@pytest.mark.parametrize("module_name", sorted(PROMISED))
def test_promised_names_are_importable(module_name: str) -> None:
    module = importlib.import_module(module_name)
    missing = [name for name in PROMISED[module_name] if not hasattr(module, name)]
    assert not missing, f"{module_name} lost public names {missing}"
    not_listed = [name for name in PROMISED[module_name] if name not in module.__all__]
    assert not not_listed, f"{module_name}.__all__ does not list {not_listed}"


@pytest.mark.parametrize("module_name", PUBLIC_MODULES)
def test_all_is_sorted_and_resolves(module_name: str) -> None:
    module = importlib.import_module(module_name)
    names = list(module.__all__)
    assert names == sorted(names), f"{module_name}.__all__ is not sorted"
    assert len(names) == len(set(names)), f"{module_name}.__all__ has duplicates"
    unresolved = [name for name in names if not hasattr(module, name)]
    assert not unresolved, f"{module_name}.__all__ names {unresolved} that do not exist"


def test_solution_and_status_contract() -> None:
    import dataclasses

    import solvers

    fields = {f.name for f in dataclasses.fields(solvers.Solution)}
    assert set(SOLUTION_FIELDS) <= fields
    assert {s.name for s in solvers.Status} >= set(STATUS_NAMES)
    assert solvers.Solution.__dataclass_params__.frozen


def test_every_claim_id_of_the_paper_is_registered() -> None:
    import certificates

    # CLAIMS.md ids; the product promises a certificate for each.
    ids = {
        "T1.fixed_point", "T1.averaged", "T1.rate", "T1.step_range", "T2.kernel_dim",
        "T2.unique", "T2.sensitivity", "T2.gauge_invariance", "T3.tracking", "T4.delay_bound",
        "T4.robustness_radius", "T5.exact_penalty", "T5.infeasible", "T6.hierarchy",
        "T6.continuity", "T7.context", "T7.adaptation", "PH.bottleneck", "PH.multiscale",
        "PH.loss_bound", "PH.probabilistic", "PH.confidence_constants", "PH.rate",
        "FR.unit_weights", "PM.delay", "PM.compensated", "PM.lead_sign", "ORTSF.causal",
        "ORTSF.predictor_lipschitz", "ORTSF.prediction_error", "ORTSF.continuity",
        "NS.surgery", "SP.weyl", "P.delay_example",
    }
    registered = {c.id for c in certificates.claims()}
    assert ids <= registered, f"missing certificates for {sorted(ids - registered)}"
    # Statements of the paper that CLAIMS.md does not list but a certificate checks: the labelled
    # theorem beside the unlabelled one, and an inconsistency between two of its equations.
    more_statements = {"PH.probabilistic.labelled", "FR.loss_formula"}
    for the_claim in certificates.claims():
        assert the_claim.statement and the_claim.reading and the_claim.source, the_claim.id
        reading = the_claim.reading_of is not None and the_claim.reading_of in registered
        assert reading or the_claim.id in ids | more_statements, (
            f"unexpected claim id {the_claim.id!r}: a reading must name the id it reads (reading_of)")


def test_import_onnverify_is_light() -> None:
    import subprocess
    import sys

    code = "import sys, onnverify; print(','.join(m for m in ('cvxpy','casadi','gudhi','control') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"import onnverify pulled in {out.stdout.strip()}"
