"""Every file loader refuses what JSON readers disagree on, with a named error and no traceback."""

from __future__ import annotations

from pathlib import Path

import pytest

from onnverify.errors import SceneFileError

ROOT = Path(__file__).resolve().parents[2]


def _loaders():
    from onnverify import Scene, SceneSequence
    from onnverify.fusion.semantic_map import SemanticMap
    from onnverify.ortsf import LoopDesign

    return {"scene": Scene.from_file, "design": LoopDesign.from_file, "sequence": SceneSequence.from_file,
            "map": SemanticMap.from_file}


BAD = [
    (b'{"a": 1, "a": 2}', "duplicate key 'a'"),
    (b'{"x": NaN}', "NaN is not JSON"),
    (b'{"x": -Infinity}', "-Infinity is not JSON"),
    (b'{"x": ' + b"9" * 400 + b"}", "an integer of 400 digits"),
    (b"[" * 100_000 + b"]" * 100_000, "nested deeper|levels deep"),
    (b"[" * 80 + b"]" * 80, "nested 65\\+ levels deep"),
    (b'{"name": "caf\xe9"}', "not UTF-8 text \\(byte 13, line 1"),
    (b'{"nodes": [1, 2', "looks truncated"),
]


@pytest.mark.parametrize("kind", ["scene", "design", "sequence", "map"])
@pytest.mark.parametrize(("content", "message"), BAD, ids=[m.split()[0] for _, m in BAD])
def test_each_loader_names_the_problem(tmp_path, kind, content, message):
    path = tmp_path / f"bad-{kind}.json"
    path.write_bytes(content)
    with pytest.raises(SceneFileError, match=message):
        _loaders()[kind](path)


@pytest.mark.parametrize("kind", ["scene", "design"])
def test_the_bundled_examples_still_load(kind):
    path = {"scene": ROOT / "examples/scenes/tabletop.json", "design": ROOT / "examples/designs/servo_delay.json"}[kind]
    assert _loaders()[kind](path) is not None


def test_a_missing_file_is_named():
    with pytest.raises(SceneFileError, match="no such scene file"):
        _loaders()["scene"]("/nonexistent/s.json")


def test_a_scene_too_large_for_memory_is_refused_before_allocating(tmp_path, monkeypatch):
    import json

    from onnverify import Scene
    from onnverify.errors import OverBudgetError

    monkeypatch.setenv("ONNVERIFY_MAX_MEMORY_GB", "1")
    path = tmp_path / "huge.json"
    nodes = [{"id": f"n{i}"} for i in range(1000)]
    path.write_text(json.dumps({"format": "onnverify-scene", "version": 1, "state_dim": 100_000, "nodes": nodes,
                                "edges": [{"source": "n0", "target": "n1"}]}))
    with pytest.raises(OverBudgetError, match="state_dim: 1000 node states .* dimension 100000 needs about 3.7 GiB"):
        Scene.from_file(path)
