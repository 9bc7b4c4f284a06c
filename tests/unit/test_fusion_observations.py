"""Scenes from observations: relations from positions, the scene, and the example end to end."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

from onnverify.errors import InvalidValueError
from onnverify.fusion import SemanticMap, fuse
from onnverify.observations import RelationThresholds, compute_relations, scene_from_fusion, scene_from_map
from onnverify.ontology import PAPER_RULES, parse_rules

ROOT = Path(__file__).resolve().parents[2]


def _rels(m, th=RelationThresholds()):
    return {(m.ids[r.source], r.relation, m.ids[r.target]) for r in compute_relations(m, th)}


def test_relation_thresholds_known_answers():
    m = SemanticMap(
        [[0, 0, 0.70], [0.1, 0.0, 0.75], [0.1, 0.35, 0.71], [3, 3, 0], [3.4, 3.0, 0], [3.0, 3.02, 0.01]],
        ("Table", "Book", "Cup", "Box", "Box", "Ball"),
        ids=("table", "book", "cup", "box1", "box2", "ball"),
    )
    rels = _rels(m)
    # book: 5 cm above the table, 10 cm across -> On. cup: 1 cm above (< on_min_height_m) -> not On.
    assert ("book", "On", "table") in rels
    assert not any(r[1] == "On" and "cup" in (r[0], r[2]) for r in rels)
    # box1 is 0.4 left of box2 (x smaller by more than the margin) and near it.
    assert ("box1", "LeftOf", "box2") in rels
    # ball: 1 cm above box1 and 2 cm across (< margin): Near, oriented low -> high index.
    assert ("box1", "Near", "ball") in rels
    # cup is 0.1 m to the right of the table centre along x: LeftOf(table, cup).
    assert ("table", "LeftOf", "cup") in rels
    assert len(rels) == len({frozenset((a, b)) for a, _, b in rels})  # one relation per pair


def test_thresholds_change_relations():
    m = SemanticMap([[0, 0, 0], [0.6, 0, 0]], ("A", "B"))
    assert _rels(m) == set()
    assert _rels(m, RelationThresholds(near_m=0.7)) == {("o0", "LeftOf", "o1")}
    assert _rels(m, RelationThresholds(near_m=0.7, left_margin_m=1.0)) == {("o0", "Near", "o1")}


def test_two_dimensional_maps_have_no_on():
    m = SemanticMap([[0, 0], [0.0, 0.1]], ("A", "B"))
    assert _rels(m) == {("o0", "Near", "o1")}


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"near_m": 0.0}, "near_m"),
        ({"on_height_m": float("nan")}, "on_height_m"),
        ({"on_min_height_m": 0.5}, "on_min_height_m"),
        ({"left_margin_m": -1.0}, "left_margin_m"),
        ({"up_axis": 3}, "up_axis"),
        ({"lateral_axis": 2}, "lateral_axis"),
    ],
)
def test_bad_thresholds(kwargs, match):
    with pytest.raises(InvalidValueError, match=match):
        RelationThresholds(**kwargs)


def test_scene_from_map_states_signal_and_rules():
    m = SemanticMap(
        [[0, 0, 0.7], [0.05, 0.0, 0.76], [0.3, 0.0, 0.7]],
        ("Table", "Book", "Cup"),
        [[0.8, 0.1, 0.1], [0.1, 0.8, 0.1], [0.1, 0.1, 0.8]],
        classes=("Table", "Book", "Cup"),
        ids=("t", "b", "c"),
        name="obs",
    )
    obs = scene_from_map(m, signal="height")
    s = obs.scene
    assert s.node_ids == ("t", "b", "c") and s.node_labels == ("Table", "Book", "Cup")
    assert s.state_blocks == (("position", 0, 3), ("class_posterior", 3, 6))
    np.testing.assert_array_equal(s.states[:, :3], m.positions)
    on = s.relations.index("On")
    src, tgt = s.edges[on]
    assert (s.node_ids[src], s.node_ids[tgt]) == ("b", "t")
    assert s.x_hat[on] == pytest.approx(0.7 - 0.76)  # height difference target - source
    # The height signal is a potential difference: consistent on every cycle.
    np.testing.assert_allclose(s.C @ s.x_hat, 0.0, atol=1e-12)
    assert obs.inferences.members("CandidateForPickUp") == ("b",)
    assert s.metadata["ontology"]["types"]["b"] == ["CandidateForPickUp"]


def test_scene_from_map_bad_arguments():
    m = SemanticMap([[0, 0], [0.1, 0]], ("A", "B"))
    with pytest.raises(InvalidValueError, match="signal"):
        scene_from_map(m, signal="angle")
    with pytest.raises(InvalidValueError, match="3-D"):
        scene_from_map(m, signal="height")
    with pytest.raises(InvalidValueError, match="SemanticMap"):
        scene_from_map("map.json")


def test_user_rules_on_observed_scene():
    m = SemanticMap([[0, 0, 0], [0.2, 0, 0]], ("Cup", "Cup"), ids=("c1", "c2"))
    obs = scene_from_map(m, rules=parse_rules("pair: Cup(?a), LeftOf(?a, ?b), Cup(?b) -> Paired(?a)"))
    assert obs.inferences.members("Paired") == ("c1",)


def test_example_fuses_and_finds_the_book(capsys):
    runpy.run_path(str(ROOT / "examples" / "fusion_and_rules.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "candidates for pick-up, fused map : ('b_book1',)" in out
    assert "candidates for pick-up, map B only: ()" in out
    assert "A says Book, B says Box; fused posterior keeps Book" in out


def test_example_maps_fuse_to_the_true_pose():
    a = SemanticMap.from_json(ROOT / "examples" / "maps" / "tabletop_pose_a.json")
    b = SemanticMap.from_json(ROOT / "examples" / "maps" / "tabletop_pose_b.json")
    r = fuse(a, b, eps=0.05, lam=0.00025)
    # The maps were made with yaw 35 deg (A) and -120 deg (B): A -> B rotates by 155 deg.
    assert np.degrees(np.arctan2(r.rotation[1, 0], r.rotation[0, 0])) == pytest.approx(155.0, abs=1.0)
    obs = scene_from_fusion(r, rules=PAPER_RULES)
    assert obs.inferences.members("CandidateForPickUp") == ("b_book1",)
    assert json.loads(json.dumps(obs.scene.to_dict()))["metadata"]["ontology"]["facts"]
