"""Ontology ``O = (C, P, R)`` over the RDF view of a scene, and rules applied to a fixed point.

Paper: "Ontology Rule Example" (eq:ont_rule_1, eq:ont_rule_2), appendix "Ontology" and
"Scene Graph Definition". The vocabulary is documented in :mod:`onnverify.ontology.namespace`,
the rule file format in :mod:`onnverify.ontology.rules`.

>>> from onnverify.ontology import PAPER_RULES, apply_rules
>>> scene2, inferences = apply_rules(scene, PAPER_RULES)          # doctest: +SKIP
>>> inferences.members("CandidateForPickUp")                      # doctest: +SKIP
"""

from __future__ import annotations

from onnverify.ontology.namespace import EDGE, NODE, ONN
from onnverify.ontology.rdf import graph_to_scene, inferred_facts, read_rdf, scene_to_graph, write_rdf
from onnverify.ontology.reasoner import Inference, InferenceSet, apply_rules, apply_rules_to_graph
from onnverify.ontology.rules import PAPER_RULES, Atom, Rule, load_rules, parse_rules

__all__ = [
    "Atom",
    "EDGE",
    "Inference",
    "InferenceSet",
    "NODE",
    "ONN",
    "PAPER_RULES",
    "Rule",
    "apply_rules",
    "apply_rules_to_graph",
    "graph_to_scene",
    "inferred_facts",
    "load_rules",
    "parse_rules",
    "read_rdf",
    "scene_to_graph",
    "write_rdf",
]
