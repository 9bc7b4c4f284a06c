"""Shared by the claim tests: what a seeded search sees before it shrinks."""

from __future__ import annotations

import certificates
from certificates import Verdict


def first_refuted(claim_id, max_examples):
    """The first REFUTED certificate among ``max_examples`` draws of the claim's strategy (generation
    only, derandomized: what a seeded search sees before it shrinks), or ``None``."""
    from hypothesis import Phase, given, settings

    from certificates.counterexamples import _only_global_constants

    found = []

    @settings(max_examples=max_examples, database=None, deadline=None, phases=[Phase.generate], derandomize=True)
    @given(certificates.claim(claim_id).strategy())
    def probe(inp):
        if not found:
            cert = certificates.check(claim_id, inp)
            if cert.verdict is Verdict.REFUTED:
                found.append(cert)

    # as certificates.counterexamples.search does: the draws must not depend on the literals of
    # whichever project modules earlier tests happened to import
    with _only_global_constants():
        probe()
    return found[0] if found else None
