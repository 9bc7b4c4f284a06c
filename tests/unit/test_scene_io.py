"""JSON scene files: every schema violation names its JSON path; sequences and transition maps."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from onnverify.errors import SceneError, SceneFileError
from onnverify.scene import Scene
from onnverify.sequence import SceneSequence

ROOT = Path(__file__).resolve().parents[2]
DOC = {
    "format": "onnverify-scene", "version": 1, "name": "tri", "state_dim": 2,
    "nodes": [{"id": "a", "state": [0, 0]}, {"id": "b", "state": [1, 0]}, {"id": "c", "state": [0, 1]}],
    "edges": [
        {"source": "a", "target": "b", "signal": 1.0, "transform": [[1, 0], [0, 1]]},
        {"source": "b", "target": "c", "signal": 2.0, "transform": [[1, 0], [0, 1]]},
        {"source": "c", "target": "a", "signal": 3.0, "transform": [[1, 0], [0, 1]]},
    ],
    "constraints": {"kind": "fundamental", "tau": [0.5]},
}


def edit(path: str, value):
    doc = copy.deepcopy(DOC)
    keys = path.replace("]", "").replace("[", ".").split(".")
    target = doc
    for k in keys[:-1]:
        target = target[int(k)] if k.isdigit() else target[k]
    last = keys[-1]
    if value is KeyError:
        del target[int(last) if last.isdigit() else last]
    elif last.isdigit():
        target[int(last)] = value
    else:
        target[last] = value
    return doc


def with_offsets(bad: int, value):
    doc = copy.deepcopy(DOC)
    for k, e in enumerate(doc["edges"]):
        e["offset"] = value if k == bad else [0.0, 0.0]
    return doc


def test_document_loads():
    s = Scene.from_dict(DOC)
    assert s.n_edges == 3 and s.tau.tolist() == [0.5]
    np.testing.assert_array_equal(s.x_hat, [1.0, 2.0, 3.0])



BAD_DOCS = [
    (edit("edges.1.transform", [[1, 0, 0], [0, 1, 0]]), r"edges\[1\]\.transform: expected 2x2, got 2x3"),
    (edit("edges.2.transform", [[1, 0], [0]]), r"edges\[2\]\.transform: expected 2x2, got 2 rows of lengths \[1, 2\]"),
    (edit("edges.0.transform", KeyError), r"edges\[0\]\.transform: missing"),
    (edit("edges.2.offset", [1.0, 2.0]), r"edges\[0\]\.offset: missing: when one edge has an offset"),
    (with_offsets(2, [1.0, 2.0, 3.0]), r"edges\[2\]\.offset: expected 2 numbers, got 3"),
    (edit("edges.0.signal", "high"), r"edges\[0\]\.signal: expected a number, got the string 'high'"),
    (edit("edges.0.weight", -1), r"edges\[0\]\.weight: expected a number > 0"),
    (edit("edges.1.target", "zz"), r"edges\[1\]\.target: unknown node id 'zz'"),
    (edit("edges.1.target", "b"), r"edges\[1\]: self-loop"),
    (edit("edges.2", {"source": "b", "target": "a", "transform": [[1, 0], [0, 1]]}), r"edges\[2\]: duplicate of edges\[0\]"),
    (edit("edges.0.colour", "red"), r"edges\[0\]\.colour: unknown key"),
    (edit("nodes.1.state", [1.0]), r"nodes\[1\]\.state: expected 2 numbers, got 1"),
    (edit("nodes.2.id", "a"), r"nodes\[2\]\.id: duplicate id 'a'"),
    (edit("nodes.0.id", KeyError), r"nodes\[0\]\.id: missing required key"),
    (edit("nodes", []), r"nodes: expected at least one node"),
    (edit("edges", KeyError), r"edges: missing required key"),
    (edit("constraints.tau", [1, 2]), r"constraints\.tau: expected shape \(1,\), got \(2,\) \(one value per fundamental cycle\)"),
    (edit("constraints.kind", "loops"), r"constraints\.kind: expected 'fundamental' or 'explicit'"),
    (edit("constraints", {"kind": "explicit", "rows": [{"terms": [[7, 1.0]], "tau": 0}]}), r"constraints\.rows\[0\]\.terms\[0\]\[0\]: expected an index in \[0, 3\)"),
    (edit("anchors", {"kind": "nodes", "nodes": ["q"]}), r"anchors\.nodes\[0\]: unknown node id 'q'"),
    (edit("constraints.closing_edges", [0]), r"constraints\.closing_edges: expected \[1\] .* got \[0\]"),
    (edit("format", "other"), r"format: expected 'onnverify-scene'"),
    (edit("version", 7), r"version: expected 1"),
    (edit("state_dim", 0), r"state_dim: expected an integer >= 1"),
    ([1, 2], r"\$: expected a JSON object"),
]


@pytest.mark.parametrize("doc, pattern", BAD_DOCS)
def test_bad_documents_name_the_json_path(doc, pattern):
    with pytest.raises(SceneFileError, match=pattern) as info:
        Scene.from_dict(doc)
    assert info.value.field is not None


def test_malformed_and_truncated_files(tmp_path):
    good = json.dumps(DOC)
    (tmp_path / "t.json").write_text(good[: len(good) // 2])
    with pytest.raises(SceneFileError, match=r"t\.json: not valid JSON at line 1 column \d+.*truncated"):
        Scene.from_file(tmp_path / "t.json")
    (tmp_path / "m.json").write_text("{nodes: []}")
    with pytest.raises(SceneFileError, match=r"m\.json: not valid JSON at line 1 column 2"):
        Scene.from_file(tmp_path / "m.json")
    with pytest.raises(SceneFileError, match=r"no such scene file"):
        Scene.from_file(tmp_path / "absent.json")
    (tmp_path / "b.json").write_text(json.dumps(edit("edges.1.transform", [[1, 0, 0], [0, 1, 0]])))
    with pytest.raises(SceneFileError, match=r"b\.json: edges\[1\]\.transform: expected 2x2, got 2x3"):
        Scene.from_file(tmp_path / "b.json")


@pytest.mark.parametrize("name", ["tabletop", "sensor_network"])
def test_example_scenes_load_and_match_the_bundled_copies(name):
    s = Scene.from_file(ROOT / "examples" / "scenes" / f"{name}.json")
    assert s.is_connected and s.n_constraints >= 3
    bundled = (ROOT / "onnverify" / "data" / "scenes" / f"{name}.json").read_text()
    assert bundled == (ROOT / "examples" / "scenes" / f"{name}.json").read_text()


def test_tabletop_has_the_four_blocks():
    s = Scene.from_file(ROOT / "examples" / "scenes" / "tabletop.json")
    assert [b for b, *_ in s.state_blocks] == ["L", "B", "F", "I"]
    assert {"On", "Near", "LeftOf"} <= set(s.relations)


def _chain(ids, pairs, x):
    return Scene(node_ids=ids, edges=pairs, x_hat=x)


def test_transition_maps_keep_flip_drop_and_add():
    ids = ("a", "b", "c", "d")
    s0 = _chain(ids, [("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")], [1.0, 2.0, 3.0, 4.0])
    # b-c reversed, c-d removed, a-d added
    s1 = _chain(ids, [("a", "b"), ("c", "b"), ("c", "a"), ("a", "d")], [9.0, 9.0, 9.0, 7.0])
    seq = SceneSequence(scenes=(s0, s1), times_s=(0.0, 0.5))
    T = seq.transitions[0]
    np.testing.assert_array_equal(T.matrix.toarray(), [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 0]])
    np.testing.assert_array_equal(T.removed, [3])
    np.testing.assert_array_equal(T.added, [3])
    np.testing.assert_array_equal(T.apply(s0.x_hat), [1.0, -2.0, 3.0, 7.0])
    zero = SceneSequence(scenes=(s0, s1), times_s=(0.0, 0.5), added_edge_init="zero")
    np.testing.assert_array_equal(zero.transitions[0].apply(s0.x_hat), [1.0, -2.0, 3.0, 0.0])
    assert T.operator_norm == 1.0
    back = SceneSequence.from_dict(json.loads(json.dumps(seq.to_dict())))
    np.testing.assert_array_equal(back.transitions[0].matrix.toarray(), T.matrix.toarray())


def test_node_correspondences_rename():
    s0 = _chain(("a", "b", "c"), [("a", "b"), ("b", "c")], [1.0, 2.0])
    s1 = _chain(("x", "b", "c"), [("x", "b"), ("b", "c")], [0.0, 0.0])
    seq = SceneSequence(scenes=(s0, s1), times_s=(0.0, 1.0), node_correspondences=({"a": "x"},))
    np.testing.assert_array_equal(seq.transitions[0].apply(s0.x_hat), [1.0, 2.0])
    with pytest.raises(SceneError, match=r"node_correspondences\[0\]: unknown node id 'q'"):
        SceneSequence(scenes=(s0, s1), times_s=(0.0, 1.0), node_correspondences=({"q": "x"},))


@pytest.mark.parametrize("times, pattern", [
    ((0.0, 0.0), r"times_s\[1\]: times must increase strictly"),
    ((0.0,), r"times_s: expected 2 times"),
    ((0.0, float("nan")), r"times_s\[1\]: expected a finite time"),
])
def test_bad_sequences(times, pattern):
    s = _chain(("a", "b"), [("a", "b")], [1.0])
    with pytest.raises(ValueError, match=pattern):
        SceneSequence(scenes=(s, s), times_s=times)


def test_empty_name_is_refused_at_construction_so_every_scene_round_trips():
    # Regression: Scene(name="") used to be accepted, and its own to_dict() then failed
    # from_dict() with "name: expected a non-empty string".
    with pytest.raises(SceneError, match=r'^name: expected a non-empty string'):
        Scene(node_ids=("a", "b"), edges=[("a", "b")], name="")
    base = Scene(node_ids=("a", "b"), edges=[("a", "b")])
    with pytest.raises(SceneError, match=r'^name: expected a non-empty string'):
        base.with_(name="")
    doc = base.to_dict()
    doc["name"] = ""
    with pytest.raises(SceneFileError, match=r"name: expected a non-empty string"):
        Scene.from_dict(doc)
    for name in (" ", "0", "tabletop", "é"):
        scene = base.with_(name=name)
        assert Scene.from_dict(scene.to_dict()).name == name
