"""SemanticMap: construction, JSON round trip, and one table of bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from onnverify.errors import FusionError, InvalidValueError, SceneFileError, ShapeError
from onnverify.fusion import SemanticMap, fuse, fuse_posteriors


def _map() -> SemanticMap:
    return SemanticMap(
        [[0.0, 0.0, 0.7], [0.4, 0.1, 0.8]],
        ("Table", "Cup"),
        [[0.9, 0.1], [0.2, 0.8]],
        classes=("Table", "Cup"),
        ids=("t1", "c1"),
        name="a",
    )


def test_map_is_frozen_and_copies_input():
    pos = np.array([[0.0, 1.0], [2.0, 3.0]])
    m = SemanticMap(pos, ("A", "B"))
    pos[0, 0] = 99.0
    assert m.positions[0, 0] == 0.0
    with pytest.raises(ValueError):
        m.positions[0, 0] = 5.0
    assert m.ids == ("o0", "o1") and m.dim == 2 and len(m) == 2


def test_json_round_trip(tmp_path):
    m = _map()
    path = tmp_path / "m.json"
    m.to_file(path)
    back = SemanticMap.from_file(path)
    assert back.ids == m.ids and back.labels == m.labels and back.classes == m.classes
    np.testing.assert_array_equal(back.positions, m.positions)
    np.testing.assert_array_equal(back.posteriors, m.posteriors)


def test_from_arrays_default_classes_are_sorted_labels():
    m = SemanticMap.from_arrays(np.zeros((2, 2)) + [[0, 0], [1, 0]], ["Cup", "Book"], [[0.3, 0.7], [0.6, 0.4]])
    assert m.classes == ("Book", "Cup")


BAD_MAPS = [
    (lambda: SemanticMap(np.zeros((0, 3)), ()), FusionError, "empty map"),
    (lambda: SemanticMap([[0.0, np.nan, 1.0]], ("A",)), InvalidValueError, r"positions\[0\]"),
    (lambda: SemanticMap([[0.0, 1.0, 2.0, 3.0]], ("A",)), ShapeError, r"\(n, 2\) or \(n, 3\)"),
    (lambda: SemanticMap([[0.0, 1.0]], ("A", "B")), ShapeError, "labels: expected 1"),
    (lambda: SemanticMap([[0.0, 1.0]], ("",)), InvalidValueError, r"labels\[0\]"),
    (lambda: SemanticMap([[0.0, 1.0]], ("A",), [[0.5, 0.6]], classes=("A", "B")), InvalidValueError, "summing to 1"),
    (lambda: SemanticMap([[0.0, 1.0]], ("A",), [[1.0]], classes=("A", "B")), ShapeError, "posteriors"),
    (lambda: SemanticMap([[0.0, 1.0], [1, 1]], ("A", "A"), ids=("x", "x")), InvalidValueError, "appears twice"),
]


@pytest.mark.parametrize(("make", "error", "match"), BAD_MAPS)
def test_bad_maps(make, error, match):
    with pytest.raises(error, match=match):
        make()


BAD_FILES = [
    ("{not json", r"line 1"),
    ('{"objects": 3}', r"objects: expected a list"),
    ('{"format": "other", "objects": []}', r"format: expected"),
    ('{"objects": [{"label": "A", "position": [0, "x"]}]}', r"objects\[0\]\.position"),
    ('{"objects": [{"label": "A", "position": [0, 1]}, {"label": "B", "position": [0, 1, 2]}]}', r"objects\[1\]\.position"),
    ('{"objects": [{"label": 3, "position": [0, 1]}]}', r"objects\[0\]\.label"),
    ('{"objects": [{"label": "A", "position": [0, 1], "posterior": [1.0]}]}', r"needs the top-level 'classes'"),
    ('{"classes": ["A"], "objects": [{"label": "A", "position": [0, 1], "posterior": [0.5]}]}', r"summing to 1"),
]


@pytest.mark.parametrize(("text", "match"), BAD_FILES)
def test_bad_map_files(tmp_path, text, match):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(SceneFileError, match=match):
        SemanticMap.from_file(path)


def test_empty_map_file_is_a_fusion_error(tmp_path):
    path = tmp_path / "empty.json"
    path.write_text(json.dumps({"objects": []}))
    with pytest.raises(FusionError, match="empty map"):
        SemanticMap.from_file(path)


def test_missing_file():
    with pytest.raises(SceneFileError, match="cannot read"):
        SemanticMap.from_file("/nonexistent/map.json")


# -- posterior fusion: appendix "Semantic Fusion Probability" ------------------------------------


def test_geometric_mean_known_answer():
    P = np.array([[0.8, 0.2], [0.5, 0.5]])
    g = np.sqrt(P[0] * P[1])
    np.testing.assert_allclose(fuse_posteriors(P), g / g.sum(), rtol=1e-14)


def test_geometric_mean_of_identical_frames_is_the_frame():
    p = np.array([0.1, 0.3, 0.6])
    np.testing.assert_allclose(fuse_posteriors(np.stack([p, p, p])), p, rtol=1e-14)


def test_geometric_mean_does_not_underflow():
    p = np.array([1e-300, 1.0 - 1e-300])
    q = np.array([1e-300, 1.0 - 1e-300])
    out = fuse_posteriors(np.stack([p, q] * 50))
    assert np.all(np.isfinite(out)) and abs(out.sum() - 1) < 1e-15


def test_disjoint_supports_raise():
    with pytest.raises(FusionError, match="undefined"):
        fuse_posteriors(np.array([[1.0, 0.0], [0.0, 1.0]]))


def test_zero_weight_frame_is_ignored():
    P = np.array([[1.0, 0.0], [0.3, 0.7]])
    np.testing.assert_allclose(fuse_posteriors(P, weights=[0.0, 1.0]), [0.3, 0.7])


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"eps": 0.0, "lam": 1.0}, FusionError, "eps: expected a finite value > 0"),
        ({"eps": -1.0, "lam": 1.0}, FusionError, "eps"),
        ({"eps": float("nan"), "lam": 1.0}, FusionError, "eps"),
        ({"eps": 0.1, "lam": -1.0}, FusionError, "lam"),
        ({"eps": 0.1, "lam": "big"}, InvalidValueError, "lam: expected a number"),
        ({"eps": "small", "lam": 1.0}, InvalidValueError, "eps: expected a number"),
        ({"eps": 0.1, "lam": 1.0, "max_iter": 0}, InvalidValueError, "max_iter"),
        ({"eps": 0.1, "lam": 1.0, "scale_range": (2.0, 1.0)}, InvalidValueError, "scale_range"),
    ],
)
def test_bad_fuse_arguments(kwargs, error, match):
    m = SemanticMap([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], ("A", "B", "C"))
    with pytest.raises(error, match=match):
        fuse(m, m, **kwargs)


def test_different_dimensions_raise():
    a = SemanticMap([[0.0, 0.0]], ("A",))
    b = SemanticMap([[0.0, 0.0, 0.0]], ("A",))
    with pytest.raises(FusionError, match="dimension 2"):
        fuse(a, b, eps=0.1, lam=1.0)
