"""Forward chaining of Horn rules (eq:ont_rule_1, eq:ont_rule_2) over the RDF view of a scene.

Every round matches every rule's body against the facts known at the start of the round and
adds all new head facts at its end; rounds repeat until one adds nothing (the least fixed
point). Because facts are added between rounds, not inside one, the facts, the round in which
each first appears and the rules credited for it do not depend on the order of the rules.

Two engines match bodies: ``"join"`` (default) walks rdflib's triple indexes atom by atom,
most selective atom first; ``"sparql"`` runs each rule's compiled query through rdflib's SPARQL
engine (:meth:`Rule.to_sparql_select`, the WHERE clause of :meth:`Rule.to_sparql`). Both give
the same fixed point (tested); ``"sparql"`` is ~100x slower on 10^4 triples (see the README).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

from rdflib import RDF, Graph, URIRef, Variable

from onnverify.errors import OntologyError, OntologyWarning
from onnverify.ontology.namespace import ONN, class_iri, local_name, node_id, node_iri
from onnverify.ontology.rdf import scene_to_graph
from onnverify.ontology.rules import PAPER_RULES, Atom, Rule
from onnverify.scene import Scene

__all__ = ["Inference", "InferenceSet", "apply_rules", "apply_rules_to_graph"]

Fact = tuple[str, ...]  # ("Graspable", "cup1") or ("On", "book1", "table1")


@dataclass(frozen=True, order=True)
class Inference:
    """One derivation: ``fact`` added by ``rule`` in ``round`` because its body held for ``bindings``.

    Attributes:
        round: forward-chaining round (1 = derived from the scene's own facts).
        fact: ``("Graspable", "cup1")`` or ``("On", "book1", "table1")``.
        rule: name of the rule; source: the rule's ``[source]`` (``"eq:ont_rule_2"``).
        bindings: ``(("?x", "table1"), ("?y", "book1"))``, sorted by variable.
        support: the body atoms instantiated with ``bindings`` (the facts that held).
    """

    round: int
    fact: Fact
    rule: str
    source: str = ""
    bindings: tuple[tuple[str, str], ...] = ()
    support: tuple[Fact, ...] = ()

    def explain(self) -> str:
        """``CandidateForPickUp(book1) by book_on_table [eq:ont_rule_2] because Table(t1), On(book1, t1), Book(book1)``."""
        src = f" [{self.source}]" if self.source else ""
        because = ", ".join(_fmt(f) for f in self.support)
        return f"{_fmt(self.fact)} by {self.rule}{src} because {because}"


def _fmt(fact: Fact) -> str:
    return f"{fact[0]}({', '.join(fact[1:])})"


@dataclass(frozen=True)
class InferenceSet:
    """The inferences of one forward-chaining run to its least fixed point.

    Attributes:
        inferences: every derivation of a new fact, sorted (round, fact, rule); a fact derived
            by two rules in the same round appears once per rule.
        rules: the rules applied, in the order given.
        rounds: rounds run (the last one adds nothing).
        engine: ``"join"`` or ``"sparql"``.
        unknown: classes and relations the rules name that the graph lacks (warned about).
    """

    inferences: tuple[Inference, ...]
    rules: tuple[Rule, ...]
    rounds: int
    engine: str
    unknown: tuple[str, ...] = field(default=())

    def __iter__(self) -> Iterator[Inference]:
        return iter(self.inferences)

    def __len__(self) -> int:
        return len(self.inferences)

    def facts(self) -> frozenset[Fact]:
        """The distinct new facts."""
        return frozenset(inf.fact for inf in self.inferences)

    def fired(self) -> dict[str, int]:
        """Rule name -> number of new facts it derived (0 for rules that never fired)."""
        counts = {r.name: 0 for r in self.rules}
        for inf in self.inferences:
            counts[inf.rule] += 1
        return counts

    def members(self, class_name: str) -> tuple[str, ...]:
        """Node ids inferred to be of class ``class_name`` (``"CandidateForPickUp"``), sorted."""
        return tuple(sorted({inf.fact[1] for inf in self.inferences if len(inf.fact) == 2 and inf.fact[0] == class_name}))

    def why(self, node: str) -> tuple[Inference, ...]:
        """Every derivation of a fact about ``node`` (as its first argument)."""
        return tuple(inf for inf in self.inferences if inf.fact[1] == node)


def _pattern(atom: Atom, binding: dict[str, URIRef]):
    def term(t: str):
        if t.startswith("?"):
            return binding.get(t)
        return node_iri(t)

    if atom.is_class:
        return (term(atom.terms[0]), RDF.type, class_iri(atom.predicate))
    return (term(atom.terms[0]), class_iri(atom.predicate), term(atom.terms[1]))


def _order(rule: Rule, graph: Graph) -> list[Atom]:
    # Greedy join order: bound-variable atoms first, then the atom with the fewest triples.
    sizes = {}
    for a in rule.body:
        pat = _pattern(a, {})
        sizes[a] = sum(1 for _ in graph.triples(pat)) if pat[0] is None or pat[2] is None else 1
    todo, order, bound = list(rule.body), [], set()
    while todo:
        best = min(todo, key=lambda a: (-len(set(a.variables()) & bound), sizes[a]))
        todo.remove(best)
        order.append(best)
        bound |= set(best.variables())
    return order


def _join(graph: Graph, atoms: Sequence[Atom], binding: dict[str, URIRef]) -> Iterator[dict[str, URIRef]]:
    if not atoms:
        yield binding
        return
    atom, rest = atoms[0], atoms[1:]
    s, p, o = _pattern(atom, binding)
    if s is not None and o is not None:
        if (s, p, o) in graph:
            yield from _join(graph, rest, binding)
        return
    for s2, _, o2 in graph.triples((s, p, o)):
        new = dict(binding)
        ok = True
        for t, val in zip(atom.terms, (s2, o2) if not atom.is_class else (s2,)):
            if t.startswith("?"):
                if new.setdefault(t, val) != val:
                    ok = False  # repeated variable, e.g. On(?x, ?x)
                    break
        if ok:
            yield from _join(graph, rest, new)


def _match_join(graph: Graph, rule: Rule) -> Iterator[dict[str, URIRef]]:
    return _join(graph, _order(rule, graph), {})


def _match_sparql(graph: Graph, rule: Rule) -> Iterator[dict[str, URIRef]]:
    names = rule.variables()
    if not names:
        if graph.query(rule.to_sparql_select()).askAnswer:
            yield {}
        return
    for row in graph.query(rule.to_sparql_select()):
        yield {v: row[Variable(v[1:])] for v in names}


_ENGINES = {"join": _match_join, "sparql": _match_sparql}


_NODE_PREFIX = str(node_iri(""))


def _is_node(term) -> bool:
    return isinstance(term, URIRef) and str(term).startswith(_NODE_PREFIX)


def _instantiate(atom: Atom, binding: dict[str, URIRef]) -> tuple[tuple, Fact]:
    triple = _pattern(atom, binding)
    ids = (node_id(triple[0]),) if atom.is_class else (node_id(triple[0]), node_id(triple[2]))
    return triple, (atom.predicate, *ids)


def _check_vocabulary(graph: Graph, rules: Sequence[Rule], known: Iterable[str]) -> tuple[str, ...]:
    classes, relations = set(), set()
    onn = str(ONN)
    for _, p, o in graph:  # one pass over the triples: the vocabulary in use
        if p == RDF.type:
            if str(o).startswith(onn):
                classes.add(local_name(o))
        elif str(p).startswith(onn):
            relations.add(local_name(p))
    known = set(known)
    derived_c = {a.predicate for r in rules for a in r.head if a.is_class} | known
    derived_r = {a.predicate for r in rules for a in r.head if not a.is_class} | known
    unknown = []
    for rule in rules:
        where = f"{rule.path}:{rule.line}" if rule.path else f"line {rule.line}"
        for c in sorted(rule.classes() - classes - derived_c):
            unknown.append(c)
            warnings.warn(
                f"rule {rule.name!r} ({where}) references class {c!r}, which no node of the scene has and "
                f"no rule derives: the rule cannot fire (known classes: {sorted(classes - {'Node', 'Edge', 'Scene'})})",
                OntologyWarning,
                stacklevel=4,
            )
        for r in sorted(rule.relations() - relations - derived_r):
            unknown.append(r)
            warnings.warn(
                f"rule {rule.name!r} ({where}) references relation {r!r}, which no edge of the scene has and "
                "no rule derives: the rule cannot fire",
                OntologyWarning,
                stacklevel=4,
            )
    return tuple(sorted(set(unknown)))


def apply_rules_to_graph(
    graph: Graph,
    rules: Iterable[Rule] = PAPER_RULES,
    *,
    engine: str = "join",
    known_classes: Iterable[str] = (),
    max_rounds: int = 10_000,
) -> tuple[Graph, InferenceSet]:
    """Forward-chain ``rules`` over a copy of ``graph`` to the least fixed point.

    ``engine`` picks the matcher (``"join"`` or ``"sparql"``, module docstring);
    ``max_rounds`` guards the loop (a range-restricted rule set always stops earlier).

    Returns the closed graph and the :class:`InferenceSet` (every new fact with the rule, the
    variable bindings and the body facts that produced it). ``graph`` is not changed. Rules
    naming classes or relations absent from the graph and from every rule head trigger an
    :class:`~onnverify.errors.OntologyWarning` that names them; ``known_classes`` names classes
    and relations of your ontology that are legitimately absent from this graph (no warning).
    """
    rules = tuple(rules)
    if not all(isinstance(r, Rule) for r in rules):
        raise OntologyError("rules: expected Rule objects (parse_rules / load_rules make them)", field="rules")
    if len({r.name for r in rules}) != len(rules):
        raise OntologyError("rules: rule names must be distinct", field="rules")
    try:
        match = _ENGINES[engine]
    except KeyError:
        raise OntologyError(f"engine: expected one of {sorted(_ENGINES)}, got {engine!r}", field="engine") from None
    # "SimpleMemory": an indexed store without named-graph bookkeeping, twice as fast to fill.
    g = Graph(store="SimpleMemory")
    for prefix, ns in graph.namespaces():
        g.bind(prefix, ns)
    g.addN((s, p, o, g) for s, p, o in graph)
    unknown = _check_vocabulary(g, rules, known_classes)
    found: list[Inference] = []
    for rnd in range(1, max_rounds + 1):
        new: dict[tuple, list[Inference]] = {}
        for rule in rules:
            for binding in match(g, rule):
                if not all(_is_node(b) for b in binding.values()):
                    continue  # only facts about scene nodes (not edge resources or literals)
                support = None
                for atom in rule.head:
                    inst = _instantiate(atom, binding)
                    if inst[0] in g:
                        continue
                    if support is None:
                        support = tuple(_instantiate(a, binding)[1] for a in rule.body)
                    inf = Inference(
                        rnd, inst[1], rule.name, rule.source,
                        tuple(sorted((v, node_id(b)) for v, b in binding.items())), support,
                    )
                    new.setdefault(inst[0], []).append(inf)
        if not new:
            return g, InferenceSet(tuple(sorted(set(found))), rules, rnd, engine, unknown)
        for triple, infs in new.items():
            g.add(triple)
            found.extend(infs)
    raise OntologyError(f"max_rounds: no fixed point after {max_rounds} rounds", field="max_rounds")


def apply_rules(
    scene: Scene, rules: Iterable[Rule] = PAPER_RULES, *, engine: str = "join", known_classes: Iterable[str] = ()
) -> tuple[Scene, InferenceSet]:
    """Apply ``rules`` to ``scene`` to a fixed point; the inferred facts come back onto a new scene.

    The returned scene equals ``scene`` except ``metadata["ontology"]``: ``"types"`` maps each
    node id to its inferred classes, ``"facts"`` lists every inferred fact
    (``["CandidateForPickUp", "book1"]``) and ``"inferences"`` each derivation as
    ``{"fact", "rule", "source", "round", "bindings", "support"}``. Rules see the facts of
    earlier applications, so applying twice adds nothing new. ``engine`` and
    ``known_classes``: as in :func:`apply_rules_to_graph`.
    """
    graph = scene_to_graph(scene, full=False)
    _, result = apply_rules_to_graph(graph, rules, engine=engine, known_classes=known_classes)
    prior = dict(scene.metadata.get("ontology", {})) if isinstance(scene.metadata, dict) else {}
    facts = [list(f) for f in prior.get("facts", [])]
    seen = {tuple(f) for f in facts}
    for f in sorted(result.facts()):
        if f not in seen:
            facts.append(list(f))
            seen.add(f)
    types: dict[str, list[str]] = {}
    for f in facts:
        if len(f) == 2:
            types.setdefault(f[1], [])
            if f[0] not in types[f[1]]:
                types[f[1]].append(f[0])
    records = list(prior.get("inferences", [])) + [
        {
            "fact": list(inf.fact), "rule": inf.rule, "source": inf.source, "round": inf.round,
            "bindings": dict(inf.bindings), "support": [list(s) for s in inf.support],
        }
        for inf in result.inferences
    ]
    meta = dict(scene.metadata)
    meta["ontology"] = {"types": types, "facts": facts, "inferences": records}
    return scene.with_(metadata=meta), result
