"""Fuzz test of the file loaders (issue 14): arbitrary JSON values and mutations of the bundled
examples fed to the scene, design, sequence and semantic-map loaders.

Property: each outcome is a valid object or an :class:`~onnverify.errors.OnnverifyError` whose
message names a JSON path (``$`` or a key of the document) -- never KeyError, TypeError,
IndexError, a numpy ValueError, RecursionError, or a warning. Found cases are kept as regression
tests at the end of the file. Budget: ``CI=true`` uses the derandomized ``ci`` profile; the
example counts below keep this file to a few seconds.
"""

from __future__ import annotations

import copy
import json
import re
import warnings
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onnverify import Scene
from onnverify.ortsf.design import LoopDesign
from onnverify.errors import OnnverifyError
from onnverify.fusion.semantic_map import SemanticMap
from onnverify.scene_io import scene_from_dict
from onnverify.sequence import SceneSequence

ROOT = Path(__file__).resolve().parents[2]
_SCENE = json.loads((ROOT / "examples/scenes/tabletop.json").read_text())
_SCENE2 = json.loads((ROOT / "examples/scenes/sensor_network.json").read_text())
_DESIGN = json.loads((ROOT / "examples/designs/servo_delay.json").read_text())
_MAP = json.loads((ROOT / "examples/maps/tabletop_pose_a.json").read_text())
_SEQUENCE = {"format": "onnverify-scene-sequence", "version": 1, "times_s": [0.0, 1.0],
             "scenes": [copy.deepcopy(_SCENE), copy.deepcopy(_SCENE)]}


def _sequence(doc):
    return SceneSequence.from_dict(doc)


LOADERS = {
    "scene": scene_from_dict,
    "design": LoopDesign.from_dict,
    "sequence": _sequence,
    "map": SemanticMap.from_dict,
}
BASES = {"scene": _SCENE, "design": _DESIGN, "sequence": _SEQUENCE, "map": _MAP}

_KEY = re.compile(r"[A-Za-z_$]")


def _check(kind: str, doc) -> None:
    """Run one loader on ``doc`` with every warning an error; assert the property."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            LOADERS[kind](doc)
        except OnnverifyError as err:
            msg = str(err)
            assert msg, "empty message"
            # the message names a JSON path: '$' or a key/field name before a colon
            head = msg.split(": ", 1)[0] if ": " in msg else msg
            assert err.field is not None or _KEY.search(head), msg


# -- arbitrary JSON values ------------------------------------------------------------------
_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**12, max_value=10**12),
    st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=8),
)
_json = st.recursive(
    _scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)),
    max_leaves=20,
)


@pytest.mark.parametrize("kind", sorted(LOADERS))
@settings(max_examples=60)
@given(doc=_json)
def test_arbitrary_json_values(kind, doc):
    _check(kind, doc)


def _keyed(kind: str):
    """Arbitrary values under the real top-level keys, so the loader gets past the first check."""
    keys = sorted(BASES[kind])
    return st.dictionaries(st.sampled_from(keys), _json, max_size=len(keys)).map(
        lambda d: {**{k: v for k, v in BASES[kind].items() if k in ("format", "schema", "version")}, **d}
    )


@pytest.mark.parametrize("kind", sorted(LOADERS))
@settings(max_examples=60)
@given(data=st.data())
def test_arbitrary_values_under_real_keys(kind, data):
    _check(kind, data.draw(_keyed(kind)))


# -- mutations of the bundled examples ------------------------------------------------------
def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, (*prefix, i))


_REPLACEMENTS = st.sampled_from([
    None, True, False, "1", "x", "", 0, -1, -1e300, 1e300, 10**30, 1e-320, [], {}, [[]], [1.0], {"a": 1},
    "NaN", "Infinity", 2.5, -0.0,
])


@st.composite
def _mutated(draw, kind: str):
    doc = copy.deepcopy(BASES[kind])
    for _ in range(draw(st.integers(1, 3))):
        paths = [p for p in _paths(doc) if p]
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        parent = doc
        for step in path[:-1]:
            parent = parent[step]
        last = path[-1]
        op = draw(st.sampled_from(["drop", "replace", "duplicate", "negate"]))
        if op == "drop":
            del parent[last]
        elif op == "replace":
            parent[last] = copy.deepcopy(draw(_REPLACEMENTS))
        elif op == "duplicate" and isinstance(parent, list):
            parent.insert(last, copy.deepcopy(parent[last]))
        elif op == "negate" and isinstance(parent[last], (int, float)) and not isinstance(parent[last], bool):
            parent[last] = -parent[last] * draw(st.sampled_from([1, 1e6, 1e300]))
        else:
            parent[last] = copy.deepcopy(draw(_REPLACEMENTS))
    return doc


@pytest.mark.parametrize("kind", sorted(LOADERS))
@settings(max_examples=120)
@given(data=st.data())
def test_mutated_examples(kind, data):
    _check(kind, data.draw(_mutated(kind)))


def test_examples_load_unchanged():
    for kind, doc in BASES.items():
        LOADERS[kind](copy.deepcopy(doc))
    scene_from_dict(copy.deepcopy(_SCENE2))


# -- the file readers themselves: bytes that are not what they claim ------------------------
@pytest.mark.parametrize("kind", ["scene", "design", "sequence", "map"])
@settings(max_examples=30)
@given(raw=st.binary(max_size=64))
def test_arbitrary_bytes_from_file(kind, raw, tmp_path_factory):
    path = tmp_path_factory.mktemp("fz") / "f.json"
    path.write_bytes(raw)
    reader = {"scene": Scene.from_file, "design": LoopDesign.from_file,
              "sequence": SceneSequence.from_file, "map": SemanticMap.from_file}[kind]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            reader(path)
        except OnnverifyError as err:
            assert err.field is not None, str(err)


# -- regressions found by the fuzz test (each a plain test) ---------------------------------
def _raises_named(kind, doc, field_part):
    with pytest.raises(OnnverifyError) as info:
        _check_strict(kind, doc)
    assert field_part in str(info.value), str(info.value)
    return info.value


def _check_strict(kind, doc):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        LOADERS[kind](doc)


def _number_paths(kind):
    """Paths of the numeric leaves of an example, outside free-form metadata."""
    base = BASES[kind]
    out = []
    for path in _paths(base):
        if not path or "metadata" in path:
            continue
        leaf = base
        for step in path:
            leaf = leaf[step]
        if isinstance(leaf, (int, float)) and not isinstance(leaf, bool):
            out.append(path)
    return out


@pytest.mark.parametrize("kind", sorted(LOADERS))
@settings(max_examples=80)
@given(data=st.data())
def test_a_bool_string_or_null_is_never_a_number(kind, data):
    """Strict types: ``true``, ``"1"``, ``"1.5"`` or ``null`` where a number stands is rejected,
    naming that number's path (``version: true`` used to load, as True == 1)."""
    path = data.draw(st.sampled_from(_number_paths(kind)))
    doc = copy.deepcopy(BASES[kind])
    parent = doc
    for step in path[:-1]:
        parent = parent[step]
    parent[path[-1]] = data.draw(st.sampled_from([True, False, "1", "1.5", None]))
    with pytest.raises(OnnverifyError) as info:
        _check_strict(kind, doc)
    last = [p for p in path if isinstance(p, str)][-1]
    assert last in str(info.value) or last in (info.value.field or ""), str(info.value)


def test_regression_map_posterior_string_entry():
    """Found by the fuzz test: a string in a posterior reached numpy (ValueError, no field)."""
    doc = copy.deepcopy(_MAP)
    doc["objects"][0]["posterior"][0] = "x"
    err = _raises_named("map", doc, "objects[0].posterior[0]")
    assert "expected a number" in str(err)


def test_regression_map_posterior_object_entry():
    """Found by the fuzz test: an object in a posterior was a TypeError from float()."""
    doc = copy.deepcopy(_MAP)
    doc["objects"][1]["posterior"][2] = {"a": 1}
    _raises_named("map", doc, "objects[1].posterior[2]")


def test_regression_map_position_bool():
    doc = copy.deepcopy(_MAP)
    doc["objects"][0]["position"][1] = True
    _raises_named("map", doc, "objects[0].position")


def test_regression_scene_version_true():
    doc = copy.deepcopy(_SCENE)
    doc["version"] = True
    err = _raises_named("scene", doc, "version")
    assert str(err) == "version: expected 1, got a boolean"


def test_regression_scene_state_dim_null():
    doc = copy.deepcopy(_SCENE)
    doc["state_dim"] = None
    _raises_named("scene", doc, "state_dim: expected an integer >= 1, got null")


def test_regression_sequence_time_string():
    doc = copy.deepcopy(_SEQUENCE)
    doc["times_s"][1] = "1.5"
    _raises_named("sequence", doc, "times_s[1]: expected a number of seconds")


def test_regression_sequence_correspondence_not_object():
    doc = copy.deepcopy(_SEQUENCE)
    doc["node_correspondences"] = ["x"]
    _raises_named("sequence", doc, "node_correspondences[0]")


def test_regression_design_metadata_string_with_description():
    doc = copy.deepcopy(_DESIGN)
    doc["metadata"] = "notes"
    doc["description"] = "a loop"
    _raises_named("design", doc, "metadata: expected an object")


def test_regression_design_bool_coefficient_and_delay():
    doc = copy.deepcopy(_DESIGN)
    doc["plant"]["num"][0] = True
    _raises_named("design", doc, "plant.num")
    doc = copy.deepcopy(_DESIGN)
    doc["delay_s"] = True
    _raises_named("design", doc, "delay_s")
