"""The explainability map E: S -> (A, R): contents of the trace, dict and Markdown renderings."""

from __future__ import annotations

import json

import numpy as np
import pytest

from onnverify.errors import InvalidValueError, ShapeError
from onnverify.explain import explain, explain_frames
from onnverify.fusion import RigidTransform, SemanticMap, fuse
from onnverify.observations import scene_from_map
from onnverify.ontology import PAPER_RULES, apply_rules, parse_rules


def _frame(book_on_table: bool):
    z = 0.76 if book_on_table else 0.2
    x = 0.05 if book_on_table else 1.5
    m = SemanticMap([[0, 0, 0.7], [x, 0.0, z], [0.2, 0.1, 0.75], [0.2, -0.2, 0.76]], ("Table", "Book", "Cup", "Plate"),
                    ids=("table", "book", "cup", "plate"))
    return scene_from_map(m, rules=PAPER_RULES)


def test_trace_names_rules_candidates_and_reasons():
    e = explain(_frame(True), frame=3, time_s=0.1)
    assert e.action == ("book",)
    assert dict(e.fired) == {"cup_graspable": 1, "book_on_table_candidate": 1} and e.silent == ()
    (c,) = e.candidates
    assert (c.node, c.rule, c.source) == ("book", "book_on_table_candidate", "eq:ont_rule_2")
    assert c.because == ("Table(table)", "On(book, table)", "Book(book)")
    assert "Graspable(cup)" in e.inferred


def test_trace_when_nothing_fires():
    e = explain(_frame(False))
    assert e.action == () and e.silent == ("book_on_table_candidate",)
    assert "none" in e.to_markdown()


def test_constraint_residuals_at_observed_signal_and_solution():
    obs = _frame(True)
    s = obs.scene
    assert s.n_constraints >= 1
    # The least-norm correction of x_hat onto Cx = tau zeroes every cycle residual.
    C = s.C.toarray()
    x = s.x_hat - C.T @ np.linalg.solve(C @ C.T, C @ s.x_hat - s.tau)
    e = explain(obs, x=x)
    cycles = [c for c in e.constraints if c.kind == "cycle"]
    assert len(cycles) == s.n_constraints
    np.testing.assert_allclose([c.residual_observed for c in cycles], np.abs(C @ s.x_hat - s.tau))
    assert max(c.residual_solution for c in cycles) < 1e-12
    assert all(c.active for c in e.constraints)
    anchors = [c for c in e.constraints if c.kind == "anchor"]
    assert anchors and "pinned" in anchors[0].terms


def test_dict_is_plain_json_and_markdown_has_sections():
    a = SemanticMap([[0, 0, 0.7], [0.05, 0, 0.76], [0.3, 0.1, 0.75]], ("Table", "Book", "Cup"))
    b = SemanticMap(RigidTransform(np.eye(3), [1.0, 0, 0]).apply(a.positions), ("Table", "Box", "Cup"))
    r = fuse(a, b, eps=0.05, lam=0.0001, init=RigidTransform(np.eye(3), [0.99, 0, 0]))
    obs = scene_from_map(a)
    d = explain(obs, fusion=r).to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["fusion"]["label_conflicts"][0]["label_b"] == "Box"
    assert d["action"] == {"class": "CandidateForPickUp", "objects": ["o1"]}
    md = explain(obs, fusion=r).to_markdown()
    for section in ("**Action set A**", "**Reasoning trace R**", "**Active constraints**", "**Fusion**"):
        assert section in md


def test_sequence_trace_shows_the_action_set_changing():
    trace = explain_frames([_frame(True), _frame(False)], times_s=[0.0, 0.5])
    assert [f.action for f in trace.frames] == [("book",), ()]
    md = trace.to_markdown()
    assert "| 0 | book |" in md and "| 1 | - |" in md
    assert json.loads(json.dumps(trace.to_dict()))["frames"][1]["time_s"] == 0.5


def test_custom_candidate_class_and_pair_input():
    obs = _frame(True)
    # The observed scene already carries Graspable(cup): re-applying derives nothing new.
    assert len(apply_rules(obs.scene, PAPER_RULES)[1]) == 0
    scene, inf = apply_rules(obs.scene.with_(metadata={}), parse_rules("g: Cup(?x) -> Graspable(?x)"))
    e = explain((scene, inf), candidate_class="Graspable")
    assert e.action == ("cup",) and e.candidates[0].because == ("Cup(cup)",)


@pytest.mark.parametrize(
    ("call", "error", "match"),
    [
        (lambda o: explain("scene"), InvalidValueError, "ObservedScene"),
        (lambda o: explain(o, x=np.zeros(99)), ShapeError, "one value per edge"),
        (lambda o: explain(o, x=np.full(o.scene.n_edges, np.nan)), InvalidValueError, "NaN"),
        (lambda o: explain_frames([o], times_s=[0.0, 1.0]), ShapeError, "times_s"),
    ],
)
def test_bad_inputs(call, error, match):
    with pytest.raises(error, match=match):
        call(_frame(True))


def test_observed_scene_feeds_the_projection_layer():
    import onnverify as ov

    obs = _frame(True)
    result = ov.solve(ov.build_projection(obs.scene), backend="structured")
    assert result.accurate
    e = explain(obs, x=result.x)
    cycles = [c for c in e.constraints if c.kind == "cycle"]
    assert cycles and max(c.residual_observed for c in cycles) > 1e-3  # distances are not cycle-consistent
    assert max(c.residual_solution for c in cycles) < 1e-9  # the CPL projection makes them so
