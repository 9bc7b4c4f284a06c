"""The catalog of claims: one module per area, each defining :class:`certificates.Claim`
subclasses decorated with :func:`certificates.register`.

:data:`CLAIM_MODULES` lists, in order, every module the registry imports the first time it is
asked for a claim (:func:`certificates.claims`, :func:`certificates.check`, ...); a new area's
module is added here, and ``tests/unit/test_claim_registration.py`` fails when a public module of
this package is missing from the list, when a claim class defined in the catalog is not
registered, or when two classes claim one id. Modules whose name starts with ``_`` hold shared
code (some define claims that a listed module imports).
"""

from __future__ import annotations

__all__ = ["CLAIM_MODULES"]

#: The claim modules, relative to this package, in the order the registry imports them.
CLAIM_MODULES: tuple[str, ...] = (
    "context",
    "control",
    "onn_connection",
    "onn_consensus",
    "onn_hierarchy",
    "onn_penalty",
    "ortsf_predictor",
    "ortsf_trace",
    "ph_rate",
    "topology",
    "topology_forman",
    "topology_spectral",
    "tracking",
)
