"""Scenes as RDF graphs (rdflib) and back: the scene graph ``G = (V, E)`` with
``E = {(v_i, r_ij, v_j)}`` of the appendix ("Scene Graph Definition") over the vocabulary of
:mod:`onnverify.ontology.namespace`.

Triples written for a scene (``full=False`` writes only the first group, which is what the
rules read):

* semantic view: ``node:i rdf:type onn:Node``, ``node:i rdf:type onn:<label>``, one
  ``node:i onn:<relation> node:j`` per edge, and the facts inferred earlier by
  :func:`onnverify.ontology.apply_rules` (kept in ``scene.metadata["ontology"]``);
* node data: ``onn:nodeIndex``, ``onn:nodeId``, ``onn:label`` (the node's own label, so that
  inferred types are not mistaken for it), ``onn:weight`` (the double's repr as text, exact), ``onn:state`` (JSON);
* edge data, on a reified ``edge:k a onn:Edge``: ``onn:edgeIndex``, ``onn:source``,
  ``onn:target``, ``onn:relation``, ``onn:weight``, ``onn:signal``, ``onn:transform`` and
  ``onn:offset`` (JSON, when the scene has them);
* the rest of the scene document (name, constraints, anchors, levels, blocks, metadata) as one
  JSON literal ``onn:document`` on ``onn:thisScene``.

``graph_to_scene(scene_to_graph(s))`` rebuilds ``s`` exactly (``to_dict()`` is equal).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rdflib import RDF, Graph, Literal, URIRef

from onnverify.errors import OntologyError
from onnverify.ontology.namespace import EDGE, ONN, class_iri, node_iri
from onnverify.scene import Scene

__all__ = ["SCENE_IRI", "graph_to_scene", "inferred_facts", "read_rdf", "scene_to_graph", "write_rdf"]

SCENE_IRI = ONN.thisScene


def _dbl(x: float) -> Literal:
    # repr() is the shortest string that round-trips a double exactly. A typed xsd:double would
    # be reformatted (rounded) by rdflib's Turtle serializer, so the number is kept as text.
    return Literal(repr(float(x)))


def _json(value: Any) -> Literal:
    return Literal(json.dumps(value, separators=(",", ":")))


def inferred_facts(scene: Scene) -> tuple[tuple[str, ...], ...]:
    """Facts added to ``scene`` by earlier rule applications (``metadata["ontology"]["facts"]``)."""
    onto = scene.metadata.get("ontology", {}) if isinstance(scene.metadata, dict) else {}
    return tuple(tuple(f) for f in onto.get("facts", ()))


def scene_to_graph(scene: Scene, *, full: bool = True) -> Graph:
    """The RDF graph of ``scene`` (triples listed in the module docstring); ``scene`` is not changed.

    ``full=False`` writes only the semantic view (types and relations) that rules read.
    """
    if not isinstance(scene, Scene):
        raise OntologyError(f"scene: expected an onnverify Scene, got {type(scene).__name__}", field="scene")
    g = Graph(store="SimpleMemory")  # no named graphs needed; faster to fill than "Memory"
    g.bind("onn", ONN)
    g.bind("node", str(node_iri("")))
    g.bind("edge", EDGE)
    nodes = [node_iri(i) for i in scene.node_ids]
    for k, (n, label) in enumerate(zip(nodes, scene.node_labels)):
        g.add((n, RDF.type, ONN.Node))
        g.add((n, RDF.type, class_iri(label)))
        if full:
            g.add((n, ONN.nodeIndex, Literal(k)))
            g.add((n, ONN.nodeId, Literal(scene.node_ids[k])))
            g.add((n, ONN.label, Literal(label)))
            g.add((n, ONN.weight, _dbl(scene.node_weights[k])))
            g.add((n, ONN.state, _json([float(v) for v in scene.states[k]])))
    for e, ((s, t), rel) in enumerate(zip(scene.edges.tolist(), scene.relations)):
        g.add((nodes[s], class_iri(rel), nodes[t]))
        if full:
            ed = EDGE[str(e)]
            g.add((ed, RDF.type, ONN.Edge))
            g.add((ed, ONN.edgeIndex, Literal(e)))
            g.add((ed, ONN.source, nodes[s]))
            g.add((ed, ONN.target, nodes[t]))
            g.add((ed, ONN.relation, Literal(rel)))
            g.add((ed, ONN.weight, _dbl(scene.edge_weights[e])))
            g.add((ed, ONN.signal, _dbl(scene.x_hat[e])))
            if scene.transforms is not None:
                g.add((ed, ONN.transform, _json(scene.transforms[e].tolist())))
            if scene.offsets is not None:
                g.add((ed, ONN.offset, _json(scene.offsets[e].tolist())))
    for fact in inferred_facts(scene):
        if len(fact) == 2:
            g.add((node_iri(fact[1]), RDF.type, class_iri(fact[0])))
        else:
            g.add((node_iri(fact[1]), class_iri(fact[0]), node_iri(fact[2])))
    if full:
        doc = scene.to_dict()
        rest = {k: v for k, v in doc.items() if k not in ("nodes", "edges")}
        g.add((SCENE_IRI, RDF.type, ONN.Scene))
        g.add((SCENE_IRI, ONN.document, _json(rest)))
    return g


def _one(g: Graph, s: URIRef, p: URIRef, what: str) -> Any:
    values = list(g.objects(s, p))
    if len(values) != 1:
        raise OntologyError(f"{what}: expected exactly one {p.n3(g.namespace_manager)} of {s}, found {len(values)}",
                            field=what)
    return values[0]


def graph_to_scene(graph: Graph) -> Scene:
    """Rebuild the scene written by ``scene_to_graph(scene, full=True)``; raises ``OntologyError``."""
    doc_lit = list(graph.objects(SCENE_IRI, ONN.document))
    if len(doc_lit) != 1:
        raise OntologyError(
            f"graph: expected one onn:document on {SCENE_IRI} (written by scene_to_graph(full=True)), "
            f"found {len(doc_lit)}",
            field="onn:document",
        )
    try:
        doc = json.loads(str(doc_lit[0]))
        nodes = []
        for n in graph.subjects(ONN.nodeIndex, None):
            k = int(_one(graph, n, ONN.nodeIndex, "nodeIndex").toPython())
            nodes.append((k, {
                "id": str(_one(graph, n, ONN.nodeId, "nodeId")),
                "label": str(_one(graph, n, ONN.label, "label")),
                "state": json.loads(str(_one(graph, n, ONN.state, "state"))),
                "weight": float(_one(graph, n, ONN.weight, "weight")),
            }))
        nodes.sort(key=lambda kv: kv[0])
        index_of = {node_iri(item["id"]): item["id"] for _, item in nodes}
        edges = []
        for ed in graph.subjects(RDF.type, ONN.Edge):
            k = int(_one(graph, ed, ONN.edgeIndex, "edgeIndex").toPython())
            item = {
                "source": index_of[_one(graph, ed, ONN.source, "source")],
                "target": index_of[_one(graph, ed, ONN.target, "target")],
                "relation": str(_one(graph, ed, ONN.relation, "relation")),
                "weight": float(_one(graph, ed, ONN.weight, "weight")),
                "signal": float(_one(graph, ed, ONN.signal, "signal")),
            }
            for key, pred in (("transform", ONN.transform), ("offset", ONN.offset)):
                vals = list(graph.objects(ed, pred))
                if vals:
                    item[key] = json.loads(str(vals[0]))
            edges.append((k, item))
        edges.sort(key=lambda kv: kv[0])
    except (ValueError, KeyError) as err:
        raise OntologyError(f"graph: malformed onnverify scene triples ({err})", field="graph") from err
    if [k for k, _ in nodes] != list(range(len(nodes))) or [k for k, _ in edges] != list(range(len(edges))):
        raise OntologyError("graph: node or edge indices are not 0..n-1 (triples missing)", field="nodeIndex")
    doc["nodes"] = [item for _, item in nodes]
    doc["edges"] = [item for _, item in edges]
    return Scene.from_dict(doc, source="<rdf graph>")


def write_rdf(scene: Scene, path: str | Path, *, format: str = "turtle") -> Path:
    """Serialize ``scene_to_graph(scene)`` to ``path`` (any rdflib format: turtle, xml, nt, json-ld)."""
    p = Path(path)
    scene_to_graph(scene).serialize(destination=str(p), format=format, encoding="utf-8")
    return p


def read_rdf(path: str | Path, *, format: str | None = None) -> Scene:
    """Parse the RDF file at ``path`` (written by :func:`write_rdf`) and rebuild its scene.

    ``format`` is an rdflib parser name; default: guessed from the file extension.

    Raises ``OntologyError`` naming the file and the parser's reason when it is not parseable.
    """
    g = Graph()
    try:
        g.parse(str(path), format=format or _guess_format(str(path)))
    except FileNotFoundError as err:
        raise OntologyError(f"{path}: no such RDF file", field="path") from err
    except Exception as err:  # rdflib raises parser-specific exception types (BadSyntax, SAXParseException, ...)
        raise OntologyError(f"{path}: not parseable as RDF ({type(err).__name__}: {err})", field="path") from err
    return graph_to_scene(g)


def _guess_format(path: str) -> str:
    from rdflib.util import guess_format

    return guess_format(path) or "turtle"
