"""Certificates: every claim of the ONN+ORTSF paper checked on the user's own input.

``check(claim_id, input)`` returns a :class:`Certificate` whose verdict (HOLDS, REFUTED,
ASSUMPTIONS_UNMET, INCONCLUSIVE) comes from computation on that input, never from a table.
"""

from __future__ import annotations

import importlib
from typing import Any

# No module of this package is named like a function it exports (certify lives in
# certification, search in counterexamples, audit in auditing, claim/claims in registry, the claim
# modules in catalog), so the import order below does not matter (tests/meta/test_layering.py).
from certificates.registry import Claim, Evidence, band_for, check, claim, claims, register, replay
from certificates.auditing import audit
from certificates.certification import CertificateSet, certify
from certificates.counterexamples import search
from certificates.core import (
    Assumption,
    Certificate,
    Decision,
    FreeConstant,
    LiteralAssumption,
    Quantity,
    Rigor,
    SolveRecord,
    Verdict,
    decide,
)

# Names defined by modules that import heavier dependencies; loaded on first use.
_LAZY: dict[str, str] = {
    "write_report": "certificates.report",
    "render_json": "certificates.report",
    "render_markdown": "certificates.report",
    "render_html": "certificates.report",
}

__all__ = sorted(
    [
        "Assumption",
        "CertificateSet",
        "audit",
        "certify",
        "search",
        "Certificate",
        "Claim",
        "Decision",
        "Evidence",
        "FreeConstant",
        "LiteralAssumption",
        "Quantity",
        "Rigor",
        "SolveRecord",
        "Verdict",
        "band_for",
        "check",
        "claim",
        "claims",
        "decide",
        "register",
        "replay",
        *_LAZY,
    ]
)


def __getattr__(name: str) -> Any:
    try:
        module_name = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'certificates' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module_name), name)
    globals()[name] = value
    return value
