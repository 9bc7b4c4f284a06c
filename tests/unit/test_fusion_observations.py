"""Scenes from observations: relations from positions, the scene, and the example end to end."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import numpy as np
import pytest

from onnverify.errors import InvalidValueError
from onnverify.fusion import SemanticMap, fuse
from onnverify.observations import (
    RelationThresholds,
    compute_relations,
    scene_from_fusion,
    scene_from_map,
    split_components,
)
from onnverify.ontology import PAPER_RULES, parse_rules

ROOT = Path(__file__).resolve().parents[2]


def _rels(m, th=RelationThresholds()):
    return {(m.ids[r.source], r.relation, m.ids[r.target]) for r in compute_relations(m, thresholds=th)}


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
    a = SemanticMap.from_file(ROOT / "examples" / "maps" / "tabletop_pose_a.json")
    b = SemanticMap.from_file(ROOT / "examples" / "maps" / "tabletop_pose_b.json")
    r = fuse(a, b, eps=0.05, lam=0.00025)
    # The maps were made with yaw 35 deg (A) and -120 deg (B): A -> B rotates by 155 deg.
    assert np.degrees(np.arctan2(r.rotation[1, 0], r.rotation[0, 0])) == pytest.approx(155.0, abs=1.0)
    obs = scene_from_fusion(r, rules=PAPER_RULES)
    assert obs.inferences.members("CandidateForPickUp") == ("b_book1",)
    assert json.loads(json.dumps(obs.scene.to_dict()))["metadata"]["ontology"]["facts"]


# -- sequences of observation frames ----------------------------------------------------------

from scipy.spatial.transform import Rotation  # noqa: E402

from onnverify.fusion import RigidTransform  # noqa: E402
from onnverify.observations import sequence_from_frames  # noqa: E402

WORLD = {
    "table": ("Table", [0, 0, 0.7]), "book": ("Book", [0.25, 0.1, 0.75]), "cup": ("Cup", [-0.22, 0.18, 0.76]),
    "remote": ("Remote", [0.05, -0.25, 0.735]), "box": ("Box", [0.1, -0.9, 0.2]), "chair": ("Chair", [-0.8, -0.5, 0.45]),
}


def _frames(drop_book_at=None, same_ids=False, posteriors=None):
    rng = np.random.default_rng(0)
    frames, truth = [], []
    for k, yaw in enumerate([0, 40, 80]):
        pose = RigidTransform(Rotation.from_euler("z", yaw, degrees=True).as_matrix(), [0.5 * k, 0, 0])
        names = [n for n in WORLD if not (n == "book" and drop_book_at is not None and k >= drop_book_at)]
        P = np.array([WORLD[n][1] for n in names])
        ids = tuple(f"o{j}" for j in range(len(names))) if same_ids else tuple(f"f{k}_{n}" for n in names)
        post = None if posteriors is None else np.array([posteriors(k, n) for n in names])
        frames.append(SemanticMap(pose.inverse().apply(P) + rng.normal(0, 0.003, P.shape),
                                  tuple(WORLD[n][0] for n in names), post,
                                  classes=None if posteriors is None else ("Book", "Box", "Chair", "Cup", "Remote", "Table"),
                                  ids=ids, name=f"frame{k}"))
        truth.append(pose)
    return frames, truth


def test_sequence_tracks_objects_and_their_edges():
    frames, truth = _frames(drop_book_at=2)
    obs = sequence_from_frames(frames, [0.0, 0.1, 0.2], eps=0.05, lam=0.001)
    seq = obs.sequence
    # Tracks keep frame 0's ids; the book's track ends when it is picked up.
    assert seq.scenes[0].node_ids == tuple(f"f0_{n}" for n in WORLD)
    assert seq.scenes[1].node_ids == seq.scenes[0].node_ids
    assert "f0_book" not in seq.scenes[2].node_ids
    # Every edge survives frame 0 -> 1 with its orientation; the book's edges drop at 1 -> 2.
    phi0, phi1 = seq.transitions
    assert phi0.removed.size == 0 and phi0.added.size == 0 and np.all(phi0.signs == 1)
    book = seq.scenes[1].node_index("f0_book")
    book_edges = {e for e, (s, t) in enumerate(seq.scenes[1].edges) if book in (s, t)}
    assert set(phi1.removed.tolist()) == book_edges
    for pose, est in zip(truth, obs.poses):  # T_k maps frame k to the world (frame 0)
        np.testing.assert_allclose(est.rotation, pose.rotation, atol=0.02)
    trace = obs.explain()
    assert [f.action for f in trace.frames] == [("f0_book",), ("f0_book",), ()]


def test_sequence_gives_reused_ids_new_tracks():
    frames, _ = _frames(same_ids=True, drop_book_at=1)
    obs = sequence_from_frames(frames, [0.0, 1.0, 2.0], eps=0.05, lam=0.001)
    ids1 = obs.sequence.scenes[1].node_ids
    # Without the book, frame 1's "o1" is the cup, tracked as frame 0's cup "o2", not as "o1" (the book).
    labels = dict(zip(ids1, obs.sequence.scenes[1].node_labels))
    assert labels["o2"] == "Cup" and "o1" not in labels


def test_sequence_fuses_posteriors_over_time():
    def post(k, name):
        p = np.full(6, 0.02)
        if name == "book" and k == 1:
            p[[0, 1]] = [0.40, 0.50]  # seen edge-on in frame 1: more Box than Book
        else:
            p[("Book", "Box", "Chair", "Cup", "Remote", "Table").index(WORLD[name][0])] = 0.9
        return p / p.sum()

    frames, _ = _frames(posteriors=post)
    obs = sequence_from_frames(frames, [0.0, 0.1, 0.2], eps=0.05, lam=0.001)
    s1 = obs.sequence.scenes[1]
    assert s1.node_labels[s1.node_index("f0_book")] == "Book"  # geometric mean of frames 0 and 1
    assert obs.frames[1].inferences.members("CandidateForPickUp") == ("f0_book",)


def test_sequence_warm_start_and_bad_input():
    frames, _ = _frames()
    obs = sequence_from_frames(frames, [0.0, 0.1, 0.2], eps=0.05, lam=0.001, warm_start=True)
    assert [f.initialization for f in obs.fusions[1:]] == ["given", "given"]
    with pytest.raises(InvalidValueError, match="at least one"):
        sequence_from_frames([], [], eps=0.05, lam=0.0)
    with pytest.raises(InvalidValueError, match=r"frames\[1\]"):
        sequence_from_frames([frames[0], "x"], [0.0, 1.0], eps=0.05, lam=0.0)


def test_split_components_gives_connected_scenes_for_the_layers():
    import warnings

    import onnverify as ov
    from onnverify.errors import ConnectivityError

    m = SemanticMap([[0, 0, 0.7], [0.05, 0, 0.76], [0.3, 0.1, 0.75], [5, 5, 0], [5.2, 5, 0], [9, 9, 9]],
                    ("Table", "Book", "Cup", "Box", "Box", "Lamp"), ids=("t", "b", "c", "x1", "x2", "lamp"))
    obs = scene_from_map(m)
    with pytest.raises(ConnectivityError):
        ov.build_projection(obs.scene)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # relations of the whole scene are not "unknown" in a part
        parts = split_components(obs)
    assert [p.scene.node_ids for p in parts] == [("t", "b", "c"), ("x1", "x2"), ("lamp",)]
    assert parts[0].inferences.members("CandidateForPickUp") == ("b",)
    assert all(p.scene.is_connected for p in parts)
    assert ov.solve(ov.build_projection(parts[0].scene), backend="structured").accurate
