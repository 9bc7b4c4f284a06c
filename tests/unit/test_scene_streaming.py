"""The streaming scene reader and writer (issue 17): ``read_scene(path, stream=True)`` accepts the
files ``stream=False`` accepts, builds equal scenes and raises the same error (class, message,
field) on the rest; ``write_scene`` writes the bytes ``json.dumps(scene_to_dict(s), indent=2)``
does. Random valid documents (text ids, states, transforms, offsets, explicit constraints and
anchors, metadata, optional keys left out, edges before nodes) and the loader fuzz test's
mutations (its ``_paths`` walker, ``_mutated`` and ``_REPLACEMENTS``) are read both ways.
"""

from __future__ import annotations

import copy
import json
import re

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onnverify import Scene
from onnverify._internal import jsonstream
from onnverify.errors import OnnverifyError, SceneFileError
from onnverify.scene_io import read_scene, scene_to_dict, write_scene

from test_loader_fuzz import _REPLACEMENTS, _SCENE, _mutated, _paths

# the profile's example count (dev 40, ci 25; HYPOTHESIS_PROFILE=thorough: 500)
_SETTINGS = settings(suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _outcome(path, stream: bool):
    """The scene read (as its document, arrays exact) or the error as (class, message, field)."""
    try:
        scene = read_scene(path, stream=stream)
    except OnnverifyError as err:
        return ("error", type(err).__name__, str(err), err.field)
    return ("scene", _fingerprint(scene))


def _fingerprint(scene: Scene):
    C = sp.csr_array(scene.C)
    A, a = scene.anchors
    A = sp.csr_array(A)
    return (json.dumps(scene_to_dict(scene)), scene.edges.tolist(), scene.states.tolist(),
            C.toarray().tolist(), scene.tau.tolist(), A.toarray().tolist(), a.tolist(),
            scene.constraints_kind, scene.anchors_kind, scene.node_ids, scene.relations)


class _Spy:
    """Counts the hand-offs of the streaming reader to the in-memory one."""

    def __init__(self, monkeypatch):
        self.calls = 0
        real = jsonstream._in_memory

        def spy(*args):
            self.calls += 1
            return real(*args)

        monkeypatch.setattr(jsonstream, "_in_memory", spy)


# Python's reader takes these; yajl does not, so the streaming reader hands the file over
_NOT_YAJL = re.compile(r"(?<![\w\"])(-?Infinity|NaN)(?![\w\"])|(?<![\d.eE])-?\d{19,}")


def _both(tmp_path, text: str, spy: _Spy | None = None):
    path = tmp_path / "s.json"
    path.write_text(text, encoding="utf-8")
    before = spy.calls if spy else 0
    got, want = _outcome(path, True), _outcome(path, False)
    assert got == want
    if spy is not None and not _NOT_YAJL.search(text):
        assert spy.calls == before, "a plain-JSON file was handed to the in-memory reader"
    return want


# -- random valid documents -----------------------------------------------------------------
_floats = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False) | st.sampled_from([0.0, -0.0, 5e-324, 1e300])
_ids = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1, max_size=4)


@st.composite
def _documents(draw):
    n = draw(st.integers(1, 7))
    ids = draw(st.lists(_ids, min_size=n, max_size=n, unique=True))
    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=10)) if pairs else []
    edges = np.array([(j, i) if draw(st.booleans()) else (i, j) for i, j in chosen], dtype=np.int64).reshape(-1, 2)
    m = edges.shape[0]
    d = draw(st.integers(1, 3))
    vec = lambda k: np.array(draw(st.lists(_floats, min_size=k, max_size=k)))  # noqa: E731
    fields = dict(node_ids=tuple(ids), edges=edges, states=vec(n * d).reshape(n, d), x_hat=vec(m),
                  edge_weights=np.array(draw(st.lists(st.floats(1e-3, 1e3), min_size=m, max_size=m))),
                  node_weights=np.array(draw(st.lists(st.floats(1e-3, 1e3), min_size=n, max_size=n))),
                  relations=tuple(draw(st.lists(st.sampled_from(["On", "Near", "related"]), min_size=m, max_size=m))),
                  node_labels=tuple(draw(st.lists(_ids, min_size=n, max_size=n))),
                  name=draw(_ids), levels=tuple(draw(st.lists(_ids, max_size=2))),
                  metadata=draw(st.dictionaries(st.text(max_size=3), st.integers() | st.text(max_size=3), max_size=2)))
    if m and draw(st.booleans()):
        fields["transforms"] = vec(m * d * d).reshape(m, d, d)
    if m and draw(st.booleans()):
        fields["offsets"] = vec(m * d).reshape(m, d)
    if draw(st.booleans()) and m:
        q = draw(st.integers(0, 3))
        fields["C"] = sp.csr_array(np.round(vec(q * m).reshape(q, m)) * (vec(q * m).reshape(q, m) > 0))
        fields["tau"] = vec(q)
    if draw(st.booleans()):
        r = draw(st.integers(1, 3))
        fields["anchors"] = (sp.csr_array(np.round(vec(r * n * d)).reshape(r, n * d)), vec(r))
    if d > 1 and draw(st.booleans()):
        fields["state_blocks"] = [("a", 1), ("b", d - 1)]
    doc = scene_to_dict(Scene(**fields))
    if fields.get("C") is None and draw(st.booleans()):
        doc["constraints"].pop("closing_edges")
    if draw(st.booleans()):  # defaults: no state_dim, no labels/weights (no states if d = 1)
        doc.pop("state_dim")
        for key in draw(st.sets(st.sampled_from(["label", "weight", "state"] if d == 1 else ["label", "weight"]))):
            for node in doc["nodes"]:
                node.pop(key)
    if draw(st.booleans()):  # another order of the top-level keys (edges before nodes)
        doc = dict(draw(st.permutations(list(doc.items()))))
    return doc


@_SETTINGS
@given(doc=_documents(), indent=st.sampled_from([None, 2]))
def test_random_valid_documents_read_equal(tmp_path, doc, indent):
    assert _both(tmp_path, json.dumps(doc, indent=indent, ensure_ascii=False))[0] == "scene"


@_SETTINGS
@given(doc=_documents())
def test_write_scene_bytes_and_round_trip(tmp_path, doc):
    scene = Scene.from_dict(doc)
    path = write_scene(scene, tmp_path / "w.json")
    assert path.read_text(encoding="utf-8") == json.dumps(scene_to_dict(scene), indent=2) + "\n"
    for stream in (True, False):
        assert _fingerprint(read_scene(path, stream=stream)) == _fingerprint(scene)


# -- mutations: the loader fuzz test's, on its example and on random documents ---------------
@_SETTINGS
@given(doc=_mutated("scene"))
def test_fuzz_mutations_of_the_example_same_outcome(tmp_path, monkeypatch, doc):
    _both(tmp_path, json.dumps(doc), _Spy(monkeypatch))


@_SETTINGS
@given(data=st.data())
def test_mutations_of_random_documents_same_outcome(tmp_path, monkeypatch, data):
    doc = data.draw(_documents())
    for _ in range(data.draw(st.integers(1, 2))):
        paths = [p for p in _paths(doc) if p]
        path = data.draw(st.sampled_from(paths))
        parent = doc
        for step in path[:-1]:
            parent = parent[step]
        if data.draw(st.booleans()):
            del parent[path[-1]]
        else:
            parent[path[-1]] = copy.deepcopy(data.draw(_REPLACEMENTS))
    _both(tmp_path, json.dumps(doc), _Spy(monkeypatch))


# -- files that are not strict JSON ---------------------------------------------------------
_TEXT = json.dumps(_SCENE, indent=2)


@pytest.mark.parametrize("text", [
    _TEXT.replace('"name"', '"name": "x", "name"', 1),            # duplicate top-level key
    _TEXT.replace('"label"', '"id": "z", "label"', 1),            # duplicate key in a node
    _TEXT.replace('"weight": 1.0', '"weight": NaN', 1),           # NaN
    _TEXT.replace('"weight": 1.0', '"weight": -Infinity', 1),
    _TEXT.replace('"weight": 1.0', '"weight": ' + "1" * 309, 1),  # too long an integer
    _TEXT.replace('"weight": 1.0', '"weight": ' + "1" * 30, 1),   # long but allowed: a valid weight
    _TEXT.replace('"weight": 1.0', '"weight": 1e400', 1),         # inf in Python: not finite
    _TEXT[: len(_TEXT) // 2],                                      # truncated
    _TEXT + " x",                                                  # trailing data
    _TEXT.replace("{", "{ /* */", 1),
    "\ufeff" + _TEXT,                                              # a byte-order mark is skipped
    _TEXT.replace('"metadata": {', '"metadata": {"deep": ' + "[" * 70 + "]" * 70 + ",", 1),
    _TEXT.replace('"metadata": {', '"metadata": {"deep": ' + "[" * 62 + "]" * 62 + ",", 1),
    _TEXT.replace('"name": "', '"name": "\\ud800', 1),            # a lone surrogate escape
    "[]", "null", "{}", "",
])
def test_not_strict_json_same_outcome(tmp_path, text):
    _both(tmp_path, text)


def test_invalid_utf8_same_message(tmp_path):
    path = tmp_path / "s.json"
    raw = _TEXT.encode()
    path.write_bytes(raw[:400] + b"\xff" + raw[400:])
    assert _outcome(path, True) == _outcome(path, False)
    assert "not UTF-8 text (byte 400" in _outcome(path, True)[2]


def test_json_errors_take_precedence_over_schema_errors(tmp_path):
    """A bad weight in the first edge and a duplicate key in the last: the duplicate key is
    reported, as the in-memory reader parses the whole file before the schema."""
    doc = copy.deepcopy(_SCENE)
    doc["edges"][0]["weight"] = -1
    text = json.dumps(doc, indent=2)
    cut = text.rindex('"source"')
    text = text[:cut] + '"source": "x", ' + text[cut:]
    outcome = _both(tmp_path, text)
    assert "duplicate key 'source'" in outcome[2]


def test_a_large_file_names_the_deep_path(tmp_path, monkeypatch):
    """The JSON path of one bad weight among 12,000 edges (a path graph, written streaming)."""
    n = 12001
    scene = Scene(node_ids=tuple(f"n{i}" for i in range(n)), edges=np.c_[np.arange(n - 1), np.arange(1, n)])
    path = write_scene(scene, tmp_path / "big.json")
    text = path.read_text()
    at = text.index('"weight"', text.index('"source": "n11000"'))
    path.write_text(text[:at] + '"weight": -1' + text[text.index(",", at):])
    spy = _Spy(monkeypatch)
    got = _outcome(path, True)
    assert got == _outcome(path, False) and spy.calls == 0
    assert got[1:] == ("SceneFileError", f"{path}: $.edges[11000].weight: expected a number > 0, got the number -1",
                       "edges[11000].weight")


def test_cross_field_errors_are_the_in_memory_ones(tmp_path, monkeypatch):
    """What only scene_from_dict and Scene check (no schema rule), without the in-memory reader."""
    spy = _Spy(monkeypatch)
    cases = []
    doc = copy.deepcopy(_SCENE)
    doc["edges"][1]["target"] = "nowhere"
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["edges"][2]["target"] = doc["edges"][2]["source"]
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["nodes"][2]["id"] = doc["nodes"][0]["id"]
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["edges"].append(dict(doc["edges"][0]))
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["nodes"][1]["state"] = doc["nodes"][1]["state"][:-1]
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["state_dim"] = float(doc.get("state_dim", 1))
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["constraints"] = {"kind": "explicit", "rows": [{"terms": [[0, 1.0], [99, 1.0]], "tau": 0.0}]}
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["constraints"] = {"kind": "explicit",
                          "rows": [{"terms": [[0, 1.0]], "tau": 0.0}, {"terms": [[1.0, 1.0]], "tau": 0}]}
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["anchors"] = {"kind": "nodes", "nodes": ["nobody"]}
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["constraints"] = {"kind": "fundamental", "tau": [0.0] * 7}
    cases.append(doc)
    doc = copy.deepcopy(_SCENE)
    doc["edges"] = list(reversed(doc["edges"]))  # closing_edges no longer match
    cases.append(doc)
    messages = set()
    for doc in cases:
        outcome = _both(tmp_path, json.dumps(doc), spy)
        assert outcome[0] == "error", doc
        messages.add(outcome[3])
    assert spy.calls == 0
    assert len(messages) == len(cases)  # each case fails on its own field


def test_read_scene_streams_above_the_threshold(tmp_path, monkeypatch):
    path = tmp_path / "s.json"
    path.write_text(_TEXT)
    calls = []
    real = jsonstream.read_scene_stream
    monkeypatch.setattr(jsonstream, "read_scene_stream", lambda p: calls.append(p) or real(p))
    Scene.from_file(path)
    assert calls == []
    monkeypatch.setattr(jsonstream, "STREAM_THRESHOLD_BYTES", 10)
    Scene.from_file(path)
    assert calls == [path]


def test_the_streaming_size_cap(tmp_path, monkeypatch):
    path = tmp_path / "s.json"
    path.write_text(_TEXT)
    monkeypatch.setattr(jsonstream, "STREAM_MAX_FILE_BYTES", 100)
    with pytest.raises(SceneFileError, match="over the 0 MiB a scene file may have"):
        read_scene(path, stream=True)
    with pytest.raises(SceneFileError, match="no such scene file"):
        read_scene(tmp_path / "missing.json", stream=True)


def test_bad_constraint_rows_explained_as_in_memory(tmp_path, monkeypatch):
    """Several failing rows: jsonschema's best match over all of them (the shallower path, rows[3].tau,
    though rows[1] fails first), found from the stand-in document without the in-memory reader."""
    spy = _Spy(monkeypatch)
    doc = copy.deepcopy(_SCENE)
    rows = [{"terms": [[0, 1.0]], "tau": 0.0} for _ in range(5)]
    rows[1]["terms"][0][1] = "x"
    rows[3]["tau"] = None
    doc["constraints"] = {"kind": "explicit", "rows": rows}
    outcome = _both(tmp_path, json.dumps(doc), spy)
    assert outcome[3] == "constraints.rows[3].tau" and spy.calls == 0
    doc["constraints"] = {"rows": rows}  # rows without kind explicit: not allowed, whatever they hold
    outcome = _both(tmp_path, json.dumps(doc), spy)
    assert outcome[3] == "constraints.rows" and spy.calls == 0


def test_over_the_in_memory_cap_yajl_words_the_error(tmp_path, monkeypatch):
    path = tmp_path / "s.json"
    path.write_text(_TEXT[:-40])
    monkeypatch.setattr(jsonstream, "MAX_FILE_BYTES", 100)
    with pytest.raises(SceneFileError, match=r"not plain JSON \(parse error: premature EOF\)") as info:
        read_scene(path, stream=True)
    assert info.value.field == "$"
