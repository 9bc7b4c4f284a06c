"""A seeded counterexample search does not depend on the numbers written in loaded modules.

Hypothesis mixes literals collected from every loaded local module into generation; a search that
used them would change its answer whenever any code (a cost model, say) gained a literal, or when
another module happened to be imported first. ``certificates.counterexamples.search`` turns that
collection off for its run."""

from __future__ import annotations

import importlib.util
import sys

from certificates.counterexamples import search


def _drawn_inputs(monkeypatch) -> list:
    """Run a seeded search and return every input it certified (their encodings)."""
    import certificates.registry as registry

    seen = []
    real = registry.check

    def recording(claim_id, value, **kwargs):
        seen.append(repr(registry.claim(claim_id).encode(value)))
        return real(claim_id, value, **kwargs)

    monkeypatch.setattr(registry, "check", recording)
    search("NS.surgery", max_examples=12, seed=3, progress=False, shrink=False)
    monkeypatch.setattr(registry, "check", real)
    return seen


def test_a_new_module_full_of_literals_does_not_change_the_search(tmp_path, monkeypatch):
    before = _drawn_inputs(monkeypatch)
    source = "VALUES = [" + ", ".join(repr(v) for v in (0.1371, 0.7313, 1.2347, 1.7891, -0.6137, 0.3779, 2.7183, 3.1416, -0.2718, 0.9137, 11, 13, 17)) + "]\n"
    path = tmp_path / "literal_heavy_module.py"
    path.write_text(source)
    spec = importlib.util.spec_from_file_location("literal_heavy_module", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["literal_heavy_module"] = module
    try:
        spec.loader.exec_module(module)
        after = _drawn_inputs(monkeypatch)
    finally:
        del sys.modules["literal_heavy_module"]
    assert len(before) == 12 and after == before


def test_hypothesis_local_constants_are_restored_after_a_search():
    from hypothesis.internal.conjecture import providers

    original = providers._get_local_constants
    search("NS.surgery", max_examples=2, seed=0, progress=False, shrink=False)
    assert providers._get_local_constants is original
