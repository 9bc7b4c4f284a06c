"""The JSON Schemas of the file formats (issue 14, "file loaders hardened with JSON Schema").

Checked here: each schema is a valid Draft 2020-12 schema that documents its fields; every
bundled file and every file the library writes validates; bad documents are a SceneFileError
(or the loader's own class) naming the JSON path; the schema is never stricter than the loader
(a document ``from_dict`` accepts validates, so a document the schema rejects is one the loader
rejects) and a rejected file is a named error, never a traceback; the compiled fast path
agrees with jsonschema; a freshly written report.json meets the report schema.
"""

from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from jsonschema import Draft202012Validator

from onnverify import Scene
from onnverify._internal.schema import KINDS, _checker, schema_for, validate_document
from onnverify.cli import main
from onnverify.errors import ControlDesignError, DelayError, InvalidValueError, OnnverifyError, SceneFileError
from onnverify.fusion.semantic_map import SemanticMap
from onnverify.ortsf.design import LoopDesign
from onnverify.scene_io import scene_from_dict, scene_to_dict
from onnverify.sequence import SceneSequence

from test_loader_fuzz import _paths  # every JSON path of a document (one walker for both fuzz files)

ROOT = Path(__file__).resolve().parents[2]
_SCENE = json.loads((ROOT / "examples/scenes/tabletop.json").read_text())
_SCENE2 = json.loads((ROOT / "examples/scenes/sensor_network.json").read_text())
_DESIGN = json.loads((ROOT / "examples/designs/servo_delay.json").read_text())
_MAP = json.loads((ROOT / "examples/maps/tabletop_pose_a.json").read_text())
_SEQUENCE = {"format": "onnverify-scene-sequence", "version": 1, "times_s": [0.0, 1.0],
             "scenes": [copy.deepcopy(_SCENE), copy.deepcopy(_SCENE)]}
BASES = {"scene": _SCENE, "design": _DESIGN, "semantic_map": _MAP, "sequence": _SEQUENCE}
LOADERS = {
    "scene": scene_from_dict,
    "design": LoopDesign.from_dict,
    "semantic_map": SemanticMap.from_dict,
    "sequence": SceneSequence.from_dict,
}
FILE_LOADERS = {"scene": Scene.from_file, "design": LoopDesign.from_file,
                "semantic_map": SemanticMap.from_file, "sequence": SceneSequence.from_file}


def _jsonschema_valid(kind: str, doc) -> bool:
    return Draft202012Validator(schema_for(kind)).is_valid(doc)


# -- the schemas themselves ---------------------------------------------------------------
@pytest.mark.parametrize("kind", KINDS)
def test_each_schema_is_a_valid_draft_2020_12_schema(kind):
    schema = schema_for(kind)
    Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["$id"] == f"urn:onnverify:schema:{kind}:1"
    assert schema["title"] and schema["description"]
    assert schema["type"] == "object" and schema["required"]


@pytest.mark.parametrize("kind", sorted(BASES))
def test_every_field_of_an_input_format_is_described(kind):
    undocumented = []

    def walk(node, where):
        if isinstance(node, dict):
            for key, sub in node.get("properties", {}).items():
                if isinstance(sub, dict) and "description" not in sub and "$ref" not in sub:
                    undocumented.append(f"{where}.{key}")
            for key, sub in node.items():
                if key not in ("if", "then", "else"):  # branches refine fields described above
                    walk(sub, f"{where}.{key}")
        elif isinstance(node, list):
            for i, sub in enumerate(node):
                walk(sub, f"{where}[{i}]")

    walk(schema_for(kind), "$")
    assert not undocumented


def test_schema_for_returns_a_copy_and_names_bad_kinds():
    schema_for("scene")["title"] = "changed"
    assert schema_for("scene")["title"].startswith("onnverify scene file")
    assert schema_for("map") == schema_for("semantic_map") == schema_for("semantic map")
    with pytest.raises(InvalidValueError, match=r"kind='scenes': no schema of that name; expected one of design"):
        schema_for("scenes")


def test_the_sequence_schema_carries_the_scene_schema():
    schema = schema_for("sequence")
    assert schema["$defs"]["scene"]["$id"] == "urn:onnverify:schema:scene:1"
    bad = copy.deepcopy(_SEQUENCE)
    bad["scenes"][1]["nodes"][0]["weight"] = 0
    errors = list(Draft202012Validator(schema).iter_errors(bad))
    assert [list(e.absolute_path) for e in errors] == [["scenes", 1, "nodes", 0, "weight"]]


# -- what validates -----------------------------------------------------------------------
_BUNDLED = sorted(
    [*ROOT.glob("examples/**/*.json"), *(ROOT / "onnverify" / "data").glob("*/*.json")],
)
_KIND_OF_FOLDER = {"scenes": "scene", "designs": "design", "maps": "semantic_map", "schemas": None, "rules": None}


@pytest.mark.parametrize("path", [p for p in _BUNDLED if _KIND_OF_FOLDER.get(p.parent.name)],
                         ids=lambda p: str(p.relative_to(ROOT)))
def test_every_bundled_file_validates(path):
    kind = _KIND_OF_FOLDER[path.parent.name]
    validate_document(json.loads(path.read_text()), kind, where=str(path))
    assert FILE_LOADERS[kind](path) is not None


def test_every_file_the_library_writes_validates(tmp_path):
    for doc in (_SCENE, _SCENE2):
        scene = scene_from_dict(copy.deepcopy(doc))
        validate_document(json.loads(scene.to_file(tmp_path / "s.json").read_text()), "scene")
    design = LoopDesign.from_dict(copy.deepcopy(_DESIGN))
    design.to_file(tmp_path / "d.json")
    validate_document(json.loads((tmp_path / "d.json").read_text()), "design")
    smap = SemanticMap.from_dict(copy.deepcopy(_MAP))
    smap.to_file(tmp_path / "m.json")
    validate_document(json.loads((tmp_path / "m.json").read_text()), "semantic_map")
    seq = SceneSequence.from_dict(copy.deepcopy(_SEQUENCE))
    seq.to_file(tmp_path / "q.json")
    validate_document(json.loads((tmp_path / "q.json").read_text()), "sequence")


@settings(max_examples=25, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_generated_scenes_validate_after_a_round_trip(data):
    from onnverify.strategies import scenes

    scene = data.draw(scenes())
    doc = scene_to_dict(scene)
    validate_document(doc, "scene")
    assert _checker("scene").ok(json.loads(json.dumps(doc)))


# -- bad documents --------------------------------------------------------------------------
def _edit(kind, path, value):
    doc = copy.deepcopy(BASES[kind])
    node = doc
    for step in path[:-1]:
        node = node[step]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


BAD = [
    ("scene", ("version",), True, SceneFileError, r"\$\.version: expected 1, got a boolean$"),
    ("scene", ("format",), "onnverify.design/1", SceneFileError, r"\$\.format: expected 'onnverify-scene'"),
    ("scene", ("state_dim",), 0, SceneFileError, r"\$\.state_dim: expected an integer >= 1, got the number 0$"),
    ("scene", ("state_dim",), "8", SceneFileError, r"\$\.state_dim: expected an integer >= 1, got the string '8'$"),
    ("scene", ("edges", 3, "weight"), -1, SceneFileError, r"\$\.edges\[3\]\.weight: expected a number > 0, got the number -1$"),
    ("scene", ("edges", 3, "signal"), None, SceneFileError, r"\$\.edges\[3\]\.signal: expected a number, got null$"),
    ("scene", ("edges", 0, "colour"), "red", SceneFileError, r"\$\.edges\[0\]\.colour: unknown key; allowed keys: id, offset"),
    ("scene", ("edges", 1, "source"), KeyError, SceneFileError, r"\$\.edges\[1\]\.source: missing required key \(an object with 'source' and 'target'\)"),
    ("scene", ("nodes", 2, "state", 4), True, SceneFileError, r"\$\.nodes\[2\]\.state\[4\]: expected a number, got a boolean$"),
    ("scene", ("nodes", 0, "label"), "", SceneFileError, r"\$\.nodes\[0\]\.label: expected a non-empty string, got the string ''$"),
    ("scene", ("nodes",), [], SceneFileError, r"\$\.nodes: expected at least 1 entry, got an empty list$"),
    ("scene", ("metadata",), "notes", SceneFileError, r"\$\.metadata: expected an object, got the string 'notes'$"),
    ("scene", ("state_blocks", 1, "size"), 2.5, SceneFileError, r"\$\.state_blocks\[1\]\.size: expected an integer >= 1"),
    ("scene", ("constraints", "kind"), "loops", SceneFileError, r"\$\.constraints\.kind: expected one of 'fundamental', 'explicit'"),
    ("scene", ("constraints", "rows"), [], SceneFileError, r"\$\.constraints\.rows: not allowed with kind 'fundamental'; rows need kind 'explicit'$"),
    ("scene", ("constraints",), {"kind": "explicit", "rows": [{"terms": [[0, 1.0]], "tau": 0.0}], "tau": [1.0]},
     SceneFileError, r"\$\.constraints\.tau: not allowed with kind 'explicit'; each row carries its own tau$"),
    ("scene", ("constraints",), {"kind": "explicit", "rows": [{"terms": [[-1, 1.0]], "tau": 0.0}]},
     SceneFileError, r"\$\.constraints\.rows\[0\]\.terms\[0\]\[0\]: expected an integer >= 0, got the number -1$"),
    ("scene", ("anchors",), {"kind": "nodes"}, SceneFileError, r"\$\.anchors\.nodes: missing required key$"),
    ("scene", ("levels", 0), 3, SceneFileError, r"\$\.levels\[0\]: expected a non-empty string, got the number 3$"),
    ("design", ("schema",), "onnverify.design/2", SceneFileError, r"\$\.schema: expected 'onnverify.design/1', got the string"),
    ("design", ("plant",), KeyError, SceneFileError, r"\$\.plant: missing required key$"),
    ("design", ("plant", "den"), KeyError, SceneFileError, r"\$\.plant\.den: missing required key \(an object with 'num' and 'den'\)$"),
    ("design", ("plant", "num", 0), True, ControlDesignError, r"\$\.plant\.num\[0\]: expected a number, got a boolean$"),
    ("design", ("controller", "den"), [], ControlDesignError, r"\$\.controller\.den: expected at least 1 entry, got an empty list$"),
    ("design", ("compensator",), "lead", SceneFileError, r"\$\.compensator: expected an object or null, got the string 'lead'$"),
    ("design", ("delay_s",), -0.02, DelayError, r"\$\.delay_s: expected a number >= 0, got the number -0.02$"),
    ("design", ("delay_s",), True, SceneFileError, r"\$\.delay_s: expected a number >= 0, got a boolean$"),
    ("design", ("gain",), 3, SceneFileError, r"\$\.gain: unknown field; allowed fields: compensator, controller"),
    ("design", ("metadata",), "notes", SceneFileError, r"\$\.metadata: expected an object or null, got the string 'notes'$"),
    ("semantic_map", ("version",), "1", SceneFileError, r"\$\.version: expected 1, got the string '1'$"),
    ("semantic_map", ("objects", 2, "position"), [1.0], SceneFileError, r"\$\.objects\[2\]\.position: expected at least 2 entries, got 1$"),
    ("semantic_map", ("objects", 2, "position"), [1.0, 2.0, 3.0, 4.0], SceneFileError, r"\$\.objects\[2\]\.position: expected at most 3 entries, got 4$"),
    ("semantic_map", ("objects", 1, "posterior", 0), -0.1, SceneFileError, r"\$\.objects\[1\]\.posterior\[0\]: expected a number >= 0, got the number -0.1$"),
    ("semantic_map", ("classes", 1), "Book", SceneFileError, r"\$\.classes: expected distinct entries, 'Book' appears twice$"),
    ("sequence", ("times_s", 1), "1.5", SceneFileError, r"\$\.times_s\[1\]: expected a number, got the string '1.5'$"),
    ("sequence", ("added_edge_init",), "carry", SceneFileError, r"\$\.added_edge_init: expected one of 'signal', 'zero'"),
    ("sequence", ("scenes", 1, "edges", 0, "weight"), 0, SceneFileError, r"\$\.scenes\[1\]\.edges\[0\]\.weight: expected a number > 0, got the number 0$"),
    ("sequence", ("node_correspondences",), [{"a": 1}], SceneFileError, r"\$\.node_correspondences\[0\]\.a: expected a string, got the number 1$"),
]


@pytest.mark.parametrize(("kind", "path", "value", "error", "pattern"), BAD,
                         ids=[f"{k}:{'.'.join(map(str, p))}" for k, p, *_ in BAD])
def test_a_bad_file_names_the_file_the_json_path_and_the_rule(tmp_path, kind, path, value, error, pattern):
    doc = _edit(kind, path, value)
    file = tmp_path / f"bad_{kind}.json"
    file.write_text(json.dumps(doc))
    with pytest.raises(error, match=rf"^{file}: {pattern}") as info:
        FILE_LOADERS[kind](file)
    steps = "".join(f"[{s}]" if isinstance(s, int) else f".{s}" for s in path).lstrip(".")
    assert info.value.field.startswith(steps.rsplit("[", 1)[0].rsplit(".", 1)[0])
    assert info.value.details["schema"] == kind and info.value.details["path"] == str(file)
    assert not _jsonschema_valid(kind, doc)


def test_a_file_of_another_kind_is_named_by_its_tag(tmp_path):
    file = tmp_path / "design_as_scene.json"
    file.write_text(json.dumps({**_SCENE, "format": "onnverify.semantic_map", "nodes": []}))
    with pytest.raises(SceneFileError, match=r"\$\.format: expected 'onnverify-scene', got the string 'onnverify.semantic_map'$"):
        Scene.from_file(file)


def test_the_top_level_must_be_an_object(tmp_path):
    file = tmp_path / "list.json"
    file.write_text("[1, 2]")
    for kind in FILE_LOADERS:
        with pytest.raises(SceneFileError, match=r": \$: expected an object, got a list of length 2$") as info:
            FILE_LOADERS[kind](file)
        assert info.value.field == "$"


def test_the_loaders_refuse_what_they_used_to_ignore():
    """Keys a kind does not use were silently dropped; the schema and from_dict now refuse them."""
    cases = [
        ({"kind": "explicit", "rows": [{"terms": [[0, 1.0]], "tau": 0.0}], "closing_edges": [2]}, "constraints",
         r"constraints\.closing_edges: not allowed with kind 'explicit'"),
        ({"kind": "nodes", "nodes": ["table"], "rows": []}, "anchors", r"anchors\.rows: not allowed with kind 'nodes'"),
        ({"kind": "explicit", "nodes": ["table"], "rows": []}, "anchors", r"anchors\.nodes: not allowed with kind 'explicit'"),
    ]
    for value, key, pattern in cases:
        doc = {**copy.deepcopy(_SCENE), key: value}
        with pytest.raises(SceneFileError, match=pattern):
            scene_from_dict(doc)
        with pytest.raises(SceneFileError, match=r"\$\." + pattern):
            validate_document(doc, "scene")
    doc = copy.deepcopy(_SCENE)
    doc["edges"][0]["id"] = 7
    with pytest.raises(SceneFileError, match=r"^edges\[0\]\.id: expected a non-empty string, got the number 7$"):
        scene_from_dict(doc)


def test_a_large_invalid_document_is_explained_at_its_node():
    doc = copy.deepcopy(_SCENE)
    doc["edges"] = [copy.deepcopy(doc["edges"][0]) for _ in range(3000)]
    doc["edges"][2500]["offset"][3] = "x"
    with pytest.raises(SceneFileError, match=r"^\$\.edges\[2500\]\.offset\[3\]: expected a number, got the string 'x'$"):
        validate_document(doc, "scene")


# -- the schema against the loaders, and the fast path against jsonschema --------------------
_REPLACEMENTS = st.sampled_from([
    None, True, False, "1", "x", "", 0, -1, 1, 2, 2.0, 0.5, -0.0, 1e300, [], {}, [[]], [1.0], [1.0, 2.0],
    ["a"], {"a": 1}, {"kind": "explicit"}, {"kind": "nodes", "nodes": ["table"]}, "explicit", "signal",
])


@st.composite
def _mutated(draw, kind: str):
    doc = copy.deepcopy(BASES[kind])
    for _ in range(draw(st.integers(1, 2))):
        paths = [p for p in _paths(doc) if p and "metadata" not in p]
        path = draw(st.sampled_from(paths))
        parent = doc
        for step in path[:-1]:
            parent = parent[step]
        op = draw(st.sampled_from(["drop", "replace", "add"]))
        if op == "drop":
            del parent[path[-1]]
        elif op == "add" and isinstance(parent, dict):
            parent[draw(st.sampled_from(["id", "tau", "rows", "nodes", "kind", "extra", "closing_edges"]))] = \
                copy.deepcopy(draw(_REPLACEMENTS))
        else:
            parent[path[-1]] = copy.deepcopy(draw(_REPLACEMENTS))
    return doc


def _loader_accepts(kind, doc) -> bool:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            LOADERS[kind](copy.deepcopy(doc))
        except OnnverifyError:
            return False
    return True


@pytest.mark.parametrize("kind", sorted(BASES))
@settings(max_examples=60, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_the_schema_is_never_stricter_than_the_loader(kind, data, tmp_path):
    """A document from_dict accepts meets the schema; so one the schema rejects is rejected by
    the file loader too, as a named error with its JSON path (never a traceback)."""
    doc = data.draw(_mutated(kind))
    schema_ok = _jsonschema_valid(kind, doc)
    assert _checker(kind).ok(doc) == schema_ok  # the fast path decides as jsonschema does
    if _loader_accepts(kind, doc):
        assert schema_ok, f"the loader accepts a document its schema rejects: {doc!r:.300}"
    if not schema_ok:
        file = tmp_path / "doc.json"
        file.write_text(json.dumps(doc))
        with pytest.raises(OnnverifyError) as info:
            FILE_LOADERS[kind](file)
        assert info.value.field is not None and f"{file}: $" in str(info.value), str(info.value)


# -- report.json ----------------------------------------------------------------------------
def test_a_freshly_written_report_meets_the_report_schema(tmp_path):
    from certificates import certify
    from certificates.report import write_report

    cset = certify(ROOT / "examples/scenes/tabletop.json", design=ROOT / "examples/designs/servo_delay.json",
                   claims=["FR.loss_formula", "T2.gauge_invariance", "PM.delay", "T5.infeasible"],
                   max_workers=1, progress=False)
    paths = write_report(cset, tmp_path / "rep")
    report = json.loads(paths["json"].read_text())
    validate_document(report, "report", where=str(paths["json"]))
    assert len(report["certificates"]) == 4 and _checker("report").ok(report)
    bad = copy.deepcopy(report)
    bad["certificates"][0]["verdict"] = "TRUE"
    with pytest.raises(SceneFileError, match=r"\$\.certificates\[0\]\.verdict: expected one of 'HOLDS'"):
        validate_document(bad, "report")
    bad = copy.deepcopy(report)
    bad["certificates"][1].update(verdict="REFUTED", counterexample=None)
    with pytest.raises(SceneFileError, match=r"\$\.certificates\[1\]\.counterexample: expected an object, got null$"):
        validate_document(bad, "report")
    bad = copy.deepcopy(report)
    bad["summary"]["HOLDS"] = -1
    with pytest.raises(SceneFileError, match=r"\$\.summary\.HOLDS: expected an integer >= 0"):
        validate_document(bad, "report")


# -- the CLI ------------------------------------------------------------------------------------
def test_cli_prints_and_writes_each_schema(tmp_path, capsys):
    assert main(["schema", "scene"]) == 0
    assert json.loads(capsys.readouterr().out) == schema_for("scene")
    out = tmp_path / "sequence.schema.json"
    assert main(["schema", "sequence", "--out", str(out)]) == 0
    assert json.loads(out.read_text()) == schema_for("sequence")
    capsys.readouterr()
    assert main(["schema", "design", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"--out {tmp_path}: is a directory" in err


def test_where_the_fast_path_is_stricter_jsonschema_decides():
    """numpy scalars are numbers to jsonschema but not to the compiled predicates (which only
    see parsed JSON): the predicates fail, jsonschema finds nothing wrong, the document passes."""
    import numpy as np

    doc = {"plant": {"num": [np.float64(1.0)], "den": [np.int64(1), 2.0]}, "delay_s": np.float64(0.1)}
    assert not _checker("design").ok(doc) and _jsonschema_valid("design", doc)
    validate_document(doc, "design")
    doc["delay_s"] = np.float64(-0.1)
    with pytest.raises(DelayError, match=r"^\$\.delay_s: expected a number >= 0, got the number -0.1$"):
        validate_document(doc, "design")
