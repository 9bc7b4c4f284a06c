"""A certificate's input is stored once: serialized in its claim's process, shared by digest in
the parent, written once in report.json's ``inputs`` table, read back (and replayed) inline, and
a report.json written before the table existed still reads."""

from __future__ import annotations

import copy
import hashlib
import json
import math
import pickle

import pytest
from hypothesis import given
from hypothesis import strategies as st

from certificates._internal import inputs
from certificates._internal.inputs import StoredInput, canonical_json, live_stored_inputs, store_input
from certificates.certification import certify
from certificates.errors import ReportError
from certificates.registry import replay
from certificates.report import read_report, render_html, render_json, render_markdown, report_dict, resolve_inputs, write_report
from onnverify._internal.schema import _checker, validate_document

#: T2.unique and T2.gauge_invariance take the same input (the scene as a connection problem);
#: SP.weyl another one.
SHARED = ("T2.unique", "T2.gauge_invariance")
CLAIMS = [*SHARED, "SP.weyl"]


def _square():
    from onnverify import Scene

    return Scene(node_ids=("a", "b", "c", "d"), edges=[("a", "b"), ("b", "c"), ("c", "d"), ("d", "a")],
                 states=[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], name="square")


@pytest.fixture(scope="module")
def cset():
    # two workers: the certificates come back through the pool (claim process -> pool worker -> here)
    return certify(_square(), claims=CLAIMS, max_workers=2, progress=False)


@pytest.fixture
def table_always(monkeypatch):
    """Every input goes to the inputs table (the square's are below the inline size)."""
    monkeypatch.setattr(inputs, "INLINE_INPUT_BYTES", 0)


def _sha256(entry) -> str:
    """The digest of an inputs-table entry, computed here from the JSON standard library alone."""
    text = json.dumps(entry, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    return "sha256:" + hashlib.sha256(text.encode("ascii")).hexdigest()


def test_certificates_sharing_an_input_share_one_stored_object(cset):
    by_claim = {c.claim: c for c in cset}
    assert all(isinstance(c.input, StoredInput) for c in cset)
    first, second = (by_claim[cid].input for cid in SHARED)
    assert first is second and first.digest == second.digest
    assert by_claim["SP.weyl"].input.digest != first.digest
    # one object per distinct digest among the certificates ...
    held = {c.input.digest: {id(d.input) for d in cset if d.input.digest == c.input.digest} for c in cset}
    assert all(len(ids) == 1 for ids in held.values())
    # ... and in the whole process: no duplicate left over from the pickled results
    live = live_stored_inputs()
    assert all(live[digest] == 1 for digest in held), live


def test_unpickling_a_stored_input_returns_the_object_already_held():
    stored = StoredInput.of("number", {"x": [1.0, 2.5, float("inf")]})
    again = pickle.loads(pickle.dumps(stored))
    assert again is stored
    assert pickle.loads(pickle.dumps([stored, stored]))[1] is stored


def test_round_trip_write_read_replay_with_shared_inputs(cset, tmp_path, table_always):
    paths = write_report(cset, tmp_path / "report", max_workers=1)
    raw = json.loads(paths["json"].read_text())
    validate_document(raw, "report", where=str(paths["json"]))
    assert _checker("report").ok(raw)
    entries = {c["claim"]: c for c in raw["certificates"]}
    digests = {c.claim: c.input.digest for c in cset}
    # one table entry per distinct input; the certificates carry its digest and size, not its data
    assert sorted(raw["inputs"]) == sorted(set(digests.values()))
    for cid, entry in entries.items():
        assert "data" not in entry["input"] and entry["input"]["digest"] == digests[cid]
        assert entry["input"]["bytes"] == len(canonical_json(entry["input"]["kind"], raw["inputs"][digests[cid]]["data"]))
    # the stored input's digest is the certificate's, recomputed here from the file
    for digest, entry in raw["inputs"].items():
        assert _sha256(entry) == digest
    back = read_report(paths["json"])
    by_claim = {c.claim: c for c in cset}
    for entry in back["certificates"]:
        cert = by_claim[entry["claim"]]
        assert entry["input"]["data"] == cert.input["data"] and entry["input"]["kind"] == cert.input["kind"]
        again = replay(entry)
        assert (again.verdict, again.rigor) == (cert.verdict, cert.rigor), entry["claim"]
        in_memory = replay(cert)
        assert (in_memory.verdict, in_memory.rigor) == (cert.verdict, cert.rigor), entry["claim"]
    shared = [c["input"]["data"] for c in back["certificates"] if c["claim"] in SHARED]
    assert shared[0] is shared[1]  # read back as one object too
    from onnverify.cli import main

    assert main(["replay", str(paths["json"])]) == 0


def test_a_report_written_before_the_inputs_table_still_reads_and_replays(cset, tmp_path):
    old = report_dict(cset)  # every input of the square is inline: rewrite it as the old format had it
    old.pop("inputs")
    for entry in old["certificates"]:
        entry["input"] = {"kind": entry["input"]["kind"], "data": entry["input"]["data"]}
        if entry["counterexample"] is not None:
            entry["counterexample"] = {"kind": entry["counterexample"]["kind"], "data": entry["counterexample"]["data"]}
    validate_document(old, "report")
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old, indent=2))
    back = read_report(path)
    assert back == old
    for entry in back["certificates"]:
        again = replay(entry)
        assert (again.verdict.value, again.rigor.value) == (entry["verdict"], entry["rigor"])
    from onnverify.cli import main

    assert main(["replay", str(path)]) == 0


def test_a_missing_or_altered_stored_input_is_named(cset, table_always):
    raw = json.loads(render_json(cset))
    digest = next(iter(raw["inputs"]))
    altered = copy.deepcopy(raw)
    altered["inputs"][digest]["data"]["extra"] = 1
    with pytest.raises(ReportError, match=r"inputs\['sha256:[0-9a-f]{64}'\]: its data hashes to sha256:"):
        resolve_inputs(altered)
    assert resolve_inputs(altered, verify=False)  # a reader may skip the check
    missing = copy.deepcopy(raw)
    del missing["inputs"][digest]
    with pytest.raises(ReportError, match=r"certificates\[\d\]\.input\.digest='sha256:.*': no such input"):
        resolve_inputs(missing)


def test_an_altered_inline_input_is_named(cset):
    inline = json.loads(render_json(cset))  # the square's inputs are small: inline, with their digests
    assert inline["inputs"] == {}
    inline["certificates"][0]["input"]["data"]["extra"] = 1
    with pytest.raises(ReportError, match=r"certificates\[0\]\.input: its data hashes to sha256:.*not to its digest"):
        resolve_inputs(inline)


def test_the_streamed_report_is_the_whole_document(cset, table_always):
    text = render_json(cset)
    assert json.loads(text) == report_dict(cset)
    assert text.endswith("}\n") and text.count("\n    \"sha256:") == len(json.loads(text)["inputs"])


def test_small_inputs_stay_inline_with_the_same_text_as_one_json_dump(cset):
    document = report_dict(cset)
    assert document["inputs"] == {}
    assert render_json(cset) == json.dumps(document, indent=2, allow_nan=False) + "\n"
    for entry in document["certificates"]:
        assert entry["input"]["digest"] == _sha256({"data": entry["input"]["data"], "kind": entry["input"]["kind"]})


def test_pages_name_a_large_input_by_digest_and_never_copy_it(cset, table_always):
    import dataclasses

    cert = next(c for c in cset if c.claim == "SP.weyl")
    # a REFUTED certificate's counterexample is its input: the pages summarize it, report.json stores it once
    refuted = dataclasses.replace(cert, counterexample=cert.input)
    data_text = json.dumps(cert.input["data"])[:200]
    for page in (render_markdown([refuted]), render_html([refuted], max_workers=1)):
        assert cert.input.digest[:19] in page and f"{cert.input.size_bytes} bytes" in page
        assert data_text not in page
    raw = json.loads(render_json([refuted]))
    (entry,) = raw["certificates"]
    assert entry["counterexample"] == entry["input"] and list(raw["inputs"]) == [cert.input.digest]
    assert resolve_inputs(raw)["certificates"][0]["counterexample"]["data"] == cert.input["data"]


_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-2**40, 2**40) | st.floats(width=64) | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner, max_size=4),
    max_leaves=12,
)


@given(data=st.dictionaries(st.text(max_size=6), _VALUES, max_size=5), kind=st.sampled_from(["scene", "graph", "ü"]))
def test_a_stored_input_reads_as_its_strict_json_and_hashes_its_canonical_text(data, kind):
    stored = store_input({"kind": kind, "data": data})
    assert isinstance(stored, StoredInput)
    expected = inputs.jsonable(data)  # non-finite numbers as strings, as report.json holds them
    assert stored["data"] == expected and stored["kind"] == kind
    assert stored == {"kind": kind, "data": expected}
    assert stored.digest == _sha256({"data": expected, "kind": kind})
    assert stored.size_bytes == len(stored.text()) and stored.text().isascii()
    assert pickle.loads(pickle.dumps(stored)) is stored
    assert not any(isinstance(v, float) and not math.isfinite(v) for v in _leaves(stored["data"]))


def _leaves(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from _leaves(v)
    elif isinstance(value, list):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


def test_inputs_without_data_are_left_as_they_are():
    assert store_input(None) is None
    empty = {"kind": "scene", "data": None}
    assert store_input(empty) is empty
    assert inputs.input_entry(empty, {}) == empty


@pytest.mark.parametrize("text, message", [(None, "cannot read it"), ("[1]", "expected a JSON object, got list"),
                                           ("nope", "not JSON (Expecting value at line 1)")])
def test_replay_names_a_file_it_cannot_read_as_read_report_does(tmp_path, capsys, text, message):
    from onnverify.cli import main

    path = tmp_path / "cert.json"
    if text is not None:
        path.write_text(text, encoding="utf-8")
    with pytest.raises(ReportError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_report(path)
    assert main(["replay", str(path)]) == 2
    assert f"path={str(path)!r}: {message}" in capsys.readouterr().err


def test_counting_live_inputs_survives_a_dead_weak_proxy():
    """gc.get_objects() can hand back a weakref proxy whose object is gone (another test's, in
    the same worker): reading its class raises ReferenceError, which failed CI once."""
    import weakref

    class Gone:
        pass

    obj = Gone()
    proxy = weakref.proxy(obj)
    del obj
    stored = StoredInput.of("number", {"x": [3.0]})
    assert live_stored_inputs()[stored.digest] == 1
    assert proxy is not None
