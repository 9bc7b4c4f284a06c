"""The RDF vocabulary of onnverify scenes (paper appendix "Ontology": ``O = (C, P, R)``).

=================  ==========================================  ==================================
namespace          IRI                                          used for
=================  ==========================================  ==================================
``onn:``           ``https://w3id.org/onnverify/ns#``           classes (``onn:Cup``), relations
                                                                (``onn:On``), data properties
``node:``          ``https://w3id.org/onnverify/node/``         scene nodes (``node:book1``)
``edge:``          ``https://w3id.org/onnverify/edge/``         reified edges (``edge:3``)
=================  ==========================================  ==================================

A node's class label ``c`` is the triple ``node:i rdf:type onn:c``; an edge labelled ``r``
from ``i`` to ``j`` is the triple ``node:i onn:r node:j`` (so ``On(y, x)``, "y is on x", is an
edge from y to x). Names are percent-encoded into IRIs, so any label survives the round trip.
"""

from __future__ import annotations

from functools import lru_cache
from urllib.parse import quote, unquote

from rdflib import Namespace, URIRef

__all__ = ["EDGE", "NODE", "ONN", "class_iri", "local_name", "node_iri", "node_id"]

ONN = Namespace("https://w3id.org/onnverify/ns#")
NODE = Namespace("https://w3id.org/onnverify/node/")
EDGE = Namespace("https://w3id.org/onnverify/edge/")


@lru_cache(maxsize=65536)
def class_iri(name: str) -> URIRef:
    """``onn:<name>`` for a class or relation name (percent-encoded)."""
    return URIRef(str(ONN) + quote(name, safe=""))


@lru_cache(maxsize=65536)
def node_iri(node_id: str) -> URIRef:
    """``node:<id>`` for a scene node id (percent-encoded)."""
    return URIRef(str(NODE) + quote(node_id, safe=""))


@lru_cache(maxsize=65536)
def local_name(iri: URIRef) -> str:
    """The class or relation name of an ``onn:`` IRI."""
    text = str(iri)
    if not text.startswith(str(ONN)):
        raise ValueError(f"{text!r} is not in the onn: namespace {str(ONN)!r}")
    return unquote(text[len(str(ONN)) :])


@lru_cache(maxsize=65536)
def node_id(iri: URIRef) -> str:
    """The scene node id of a ``node:`` IRI."""
    text = str(iri)
    if not text.startswith(str(NODE)):
        raise ValueError(f"{text!r} is not in the node: namespace {str(NODE)!r}")
    return unquote(text[len(str(NODE)) :])
