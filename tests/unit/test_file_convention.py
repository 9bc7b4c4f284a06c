"""One file-format convention (issue 15): every file carries ``"schema": "onnverify.<kind>/<major>"``,
every file type reads and writes through ``from_file``/``to_file``.

Files written by 0.1.0 (scenes, maps and sequences tagged ``"format"`` + ``"version"``) still
load, from a file and from a dict, and give the same object as the new tag; writers write the
new tag only; a wrong tag of either style is named; the old method names still work and warn.
"""

from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from onnverify import Scene
from onnverify._internal.schema import LEGACY_TAGS, SCHEMA_TAGS, schema_for, tag_problem, validate_document
from onnverify.errors import SceneFileError
from onnverify.fusion.semantic_map import SemanticMap
from onnverify.ortsf.design import LoopDesign
from onnverify.scene_io import scene_from_dict
from onnverify.sequence import SceneSequence

ROOT = Path(__file__).resolve().parents[2]
_SCENE = json.loads((ROOT / "examples/scenes/tabletop.json").read_text())
_MAP = json.loads((ROOT / "examples/maps/tabletop_pose_a.json").read_text())
_DESIGN = json.loads((ROOT / "examples/designs/servo_delay.json").read_text())


def _legacy(doc: dict, kind: str) -> dict:
    """``doc`` as 0.1.0 wrote it: ``format`` + ``version`` first, no ``schema``."""
    fmt, version = LEGACY_TAGS[kind]
    return {"format": fmt, "version": version, **{k: v for k, v in doc.items() if k != "schema"}}


def _sequence(scene_doc: dict) -> dict:
    return {"schema": SCHEMA_TAGS["sequence"], "times_s": [0.0, 1.0],
            "scenes": [copy.deepcopy(scene_doc), copy.deepcopy(scene_doc)]}


KINDS = {
    "scene": (Scene, lambda: copy.deepcopy(_SCENE), lambda d: scene_from_dict(d)),
    "semantic_map": (SemanticMap, lambda: copy.deepcopy(_MAP), lambda d: SemanticMap.from_dict(d)),
    "sequence": (SceneSequence, lambda: _sequence(_SCENE), lambda d: SceneSequence.from_dict(d)),
}


def _same(kind: str, a, b) -> bool:
    return a.to_dict() == b.to_dict()


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_files_written_by_0_1_0_still_load_and_equal_the_new_form(kind, tmp_path):
    cls, base, from_dict = KINDS[kind]
    new_doc = base()
    old_doc = _legacy(new_doc, kind)
    if kind == "sequence":  # 0.1.0 sequences held 0.1.0 scenes
        old_doc["scenes"] = [_legacy(s, "scene") for s in old_doc["scenes"]]
    validate_document(old_doc, kind)  # the JSON Schema accepts the old tags
    validate_document(new_doc, kind)  # and the new one
    old_file, new_file = tmp_path / "old.json", tmp_path / "new.json"
    old_file.write_text(json.dumps(old_doc))
    new_file.write_text(json.dumps(new_doc))
    from_old, from_new = cls.from_file(old_file), cls.from_file(new_file)
    assert _same(kind, from_old, from_new)
    assert _same(kind, from_dict(copy.deepcopy(old_doc)), from_new)


@pytest.mark.parametrize("kind", sorted(KINDS))
def test_writers_write_the_schema_tag_only(kind, tmp_path):
    cls, base, _ = KINDS[kind]
    obj = cls.from_file(_write(tmp_path / "in.json", _legacy(base(), kind)))
    written = json.loads(obj.to_file(tmp_path / "out.json").read_text())
    assert next(iter(written)) == "schema" and written["schema"] == SCHEMA_TAGS[kind]
    assert "format" not in written and "version" not in written
    if kind == "sequence":
        assert all(s["schema"] == SCHEMA_TAGS["scene"] and "format" not in s for s in written["scenes"])
    assert _same(kind, cls.from_file(tmp_path / "out.json"), obj)  # the round trip


def _write(path: Path, doc: dict) -> Path:
    path.write_text(json.dumps(doc))
    return path


def test_design_and_report_kept_their_0_1_0_tag():
    assert SCHEMA_TAGS["design"] == _DESIGN["schema"] == "onnverify.design/1"
    assert SCHEMA_TAGS["report"] == "onnverify.report/1"
    assert set(LEGACY_TAGS) == {"scene", "semantic_map", "sequence"}
    for kind in SCHEMA_TAGS:
        assert schema_for(kind)["properties"]["schema"]["const"] == SCHEMA_TAGS[kind]


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize(
    "edit, field, message",
    [
        ({"schema": "onnverify.scene/2"}, "schema", "expected 'onnverify.{kind}/1', got the string 'onnverify.scene/2'"),
        ({"format": "onnverify.design/1"}, "format", "expected {legacy!r}, got the string 'onnverify.design/1'"),
        ({"version": 2}, "version", "expected 1, got the number 2"),
        ({"version": True}, "version", "expected 1, got a boolean"),
    ],
)
def test_a_wrong_tag_of_either_style_is_named(kind, edit, field, message, tmp_path):
    cls, base, from_dict = KINDS[kind]
    doc = {**base(), **edit}
    expected = message.format(kind=kind, legacy=LEGACY_TAGS[kind][0])
    assert tag_problem(doc, kind) == (field, expected)
    with pytest.raises(SceneFileError) as from_dict_error:
        from_dict(doc)
    assert from_dict_error.value.field == field and expected in str(from_dict_error.value)
    with pytest.raises(SceneFileError) as file_error:  # the JSON Schema names it first
        cls.from_file(_write(tmp_path / "bad.json", doc))
    assert file_error.value.field == field


def test_both_tags_together_must_agree():
    doc = _legacy(copy.deepcopy(_SCENE), "scene")
    doc["schema"] = SCHEMA_TAGS["scene"]
    validate_document(doc, "scene")
    assert scene_from_dict(doc).to_dict() == scene_from_dict(copy.deepcopy(_SCENE)).to_dict()
    doc["format"] = "onnverify-scene-sequence"
    with pytest.raises(SceneFileError, match=r"format: expected 'onnverify-scene'"):
        scene_from_dict(doc)


def test_the_bundled_files_use_the_new_tag():
    files = [*ROOT.glob("examples/**/*.json"), *(ROOT / "onnverify" / "data").glob("[!s]*/*.json"),
             *(ROOT / "onnverify" / "data" / "scenes").glob("*.json")]
    assert len(files) >= 10
    for path in files:
        doc = json.loads(path.read_text())
        assert "format" not in doc and "version" not in doc, path
        assert doc["schema"] in SCHEMA_TAGS.values(), path


@pytest.mark.parametrize(
    "call, new_name",
    [
        (lambda tmp: LoopDesign.from_dict(copy.deepcopy(_DESIGN)).save(tmp / "d.json"), "LoopDesign.to_file"),
        (lambda tmp: SemanticMap.from_dict(copy.deepcopy(_MAP)).to_json(tmp / "m.json"), "SemanticMap.to_file"),
        (lambda tmp: SemanticMap.from_json(ROOT / "examples/maps/tabletop_pose_a.json"), "SemanticMap.from_file"),
    ],
)
def test_old_method_names_still_work_and_warn(call, new_name, tmp_path):
    with pytest.warns(DeprecationWarning, match=rf"deprecated; use {new_name}$"):
        result = call(tmp_path)
    assert result is not None


def test_every_file_type_has_from_file_and_to_file(tmp_path):
    design = LoopDesign.from_dict(copy.deepcopy(_DESIGN))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        path = design.to_file(tmp_path / "d.json")
        assert LoopDesign.from_file(path) == design
        smap = SemanticMap.from_file(ROOT / "examples/maps/tabletop_pose_a.json")
        back = SemanticMap.from_file(smap.to_file(tmp_path / "m.json"))
        np.testing.assert_array_equal(back.positions, smap.positions)
    for cls in (Scene, SceneSequence, SemanticMap, LoopDesign):
        assert callable(getattr(cls, "from_file")) and callable(getattr(cls, "to_file")), cls
