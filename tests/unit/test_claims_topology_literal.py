"""Every topology claim reports each of the paper's assumptions (its literal_assumptions) on every path
of evaluate, canonical input and unmet ones alike, and its canonical input exercises the claim."""

from __future__ import annotations

import numpy as np
import pytest

import certificates
from certificates import Verdict, check
from certificates.catalog._topology_inputs import (
    FiltrationPairInput,
    GraphInput,
    LossBoundInput,
    MultiscaleInput,
    PerturbationInput,
    SurgeryInput,
)
from certificates.catalog.topology import canonical_graph

IDS = ["FR.unit_weights", "FR.loss_formula", "NS.surgery", "NS.surgery.cut_only", "SP.weyl", "SP.weyl.absolute",
       "SP.weyl.corrected", "PH.bottleneck", "PH.multiscale", "PH.multiscale.heat", "PH.loss_bound",
       "PH.probabilistic", "PH.probabilistic.labelled", "PH.probabilistic.corrected", "PH.confidence_constants",
       "PH.confidence_constants.corrected"]


def unmet_inputs():
    edges, states = canonical_graph()
    tri = np.array([[0, 1], [1, 2], [2, 0]])
    ring = certificates.claim("PH.loss_bound").canonical_input()
    return {
        "FR.unit_weights": GraphInput(tri, 3, [1.0, 2.0, 1.0]),
        "FR.loss_formula": GraphInput(tri, 3, [1.0, -2.0, 1.0]),
        "NS.surgery": SurgeryInput(edges, 6, states, 1.0, beta=0.25, reweight=False),
        "NS.surgery.cut_only": SurgeryInput(edges, 6, states, -1.0, beta=0.25),
        "SP.weyl": PerturbationInput(tri, 3, [1.0, 1.0, 1.0], [1.0, -1.0, 1.0]),
        "SP.weyl.absolute": PerturbationInput(tri, 3, [1.0, 1.0, 1.0], [1.0, -1.0, 1.0]),
        "SP.weyl.corrected": PerturbationInput(tri, 3, [1.0, 1.0, 1.0], [1.0, -1.0, 1.0]),
        "PH.bottleneck": FiltrationPairInput(tri, 3, [1.0, -2.0, 3.0], [1.0, 2.0, 3.0]),
        "PH.multiscale": MultiscaleInput(FiltrationPairInput(tri, 3, [1.0, 2.0, 3.0], [1.0, 2.0, 3.5]), (0.0, 1.0),
                                         "heat"),
        "PH.multiscale.heat": MultiscaleInput(FiltrationPairInput(tri, 3, [1.0, 2.0, 3.0], [1.0, 2.0, 3.5]), (1.0,),
                                              "dilate"),
        "PH.loss_bound": LossBoundInput(tri, 3, np.zeros((3, 1)), np.ones((3, 1)), np.ones((1, 3)), [0.0],
                                        np.zeros(3)),
        "PH.confidence_constants": certificates.claim("PH.confidence_constants").canonical_input().__class__(
            (1.5,), ("40",), ("2.45",)),
        "PH.confidence_constants.corrected": certificates.claim("PH.confidence_constants").canonical_input().__class__(
            (1.5,), ("40",), ("2.45",)),
        "PH.probabilistic.corrected": certificates.claim("PH.probabilistic.labelled").canonical_input(),
        "_ring": ring,
    }


def assert_literals_reported(claim_id, cert):
    claim = certificates.claim(claim_id)
    assert claim.literal_assumptions, claim_id
    reported = {a.name: a for a in cert.assumptions}
    for la in claim.literal_assumptions:
        assert la.name in reported, (claim_id, la.name)
        assert reported[la.name].source == la.source and reported[la.name].literal
        assert reported[la.name].holds in (True, False, None)


@pytest.mark.parametrize("claim_id", IDS)
def test_literal_assumptions_on_the_canonical_input(claim_id):
    claim = certificates.claim(claim_id)
    cert = check(claim_id, claim.canonical_input())
    assert_literals_reported(claim_id, cert)
    assert claim.search_space
    if claim.reading_of is not None:
        assert claim.relaxation and certificates.claim(claim.reading_of)


@pytest.mark.parametrize("claim_id", sorted(k for k in unmet_inputs() if not k.startswith("_")))
def test_literal_assumptions_when_one_fails(claim_id):
    cert = check(claim_id, unmet_inputs()[claim_id])
    assert_literals_reported(claim_id, cert)
    assert cert.verdict in (Verdict.ASSUMPTIONS_UNMET, Verdict.INCONCLUSIVE)


def test_canonical_inputs_exercise_their_claims():
    # PH.bottleneck / PH.multiscale: the diagrams move (d_B > 0), the smoothing changes the distance
    pair = check("PH.bottleneck", certificates.claim("PH.bottleneck").canonical_input())
    assert 0 < pair.measured < pair.bound
    ms = check("PH.multiscale", certificates.claim("PH.multiscale").canonical_input())
    per_scale = [q.value for q in ms.quantities if q.name.startswith("d_B at sigma=")]
    assert len(set(per_scale)) > 1 and max(per_scale) > 0
    # SP.weyl: the readings disagree on it (that is its finding), and the named readings decide
    sp = check("SP.weyl", certificates.claim("SP.weyl").canonical_input())
    assert set(sp.artifacts["readings"].values()) == {"HOLDS", "REFUTED"}
    # FR: every edge counts (no empty graph)
    assert len(certificates.claim("FR.unit_weights").canonical_input().edges) == 9
    # NS.surgery: a neck is cut on the canonical input (the properties are not trivially equalities)
    ns = check("NS.surgery", certificates.claim("NS.surgery").canonical_input())
    assert {q.name: q.value for q in ns.quantities}["edges cut"] >= 1
