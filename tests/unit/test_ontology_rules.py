"""Rule files, RDF export/import, and forward chaining of eq:ont_rule_1 and eq:ont_rule_2."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from rdflib import RDF, Graph

from onnverify.errors import OntologyError, OntologyWarning, RuleSyntaxError
from onnverify.ontology import (
    ONN,
    PAPER_RULES,
    apply_rules,
    apply_rules_to_graph,
    graph_to_scene,
    load_rules,
    parse_rules,
    read_rdf,
    scene_to_graph,
    write_rdf,
)
from onnverify.ontology.namespace import class_iri, node_iri
from onnverify.scene import Scene


def tabletop() -> Scene:
    return Scene(
        node_ids=("table1", "book1", "book2", "cup1", "shelf1", "table2"),
        edges=[("book1", "table1"), ("cup1", "table1"), ("book2", "shelf1"), ("shelf1", "table1"), ("cup1", "table2")],
        node_labels=("Table", "Book", "Book", "Cup", "Shelf", "Table"),
        relations=("On", "On", "On", "Near", "Near"),
        states=np.arange(12.0).reshape(6, 2),
    )


def test_paper_rules_are_the_two_equations():
    assert [r.source for r in PAPER_RULES] == ["eq:ont_rule_1", "eq:ont_rule_2"]
    assert str(PAPER_RULES[0]).endswith("Cup(?x) -> Graspable(?x)")
    assert str(PAPER_RULES[1]).endswith("Table(?x), On(?y, ?x), Book(?y) -> CandidateForPickUp(?y)")


def test_paper_rules_on_tabletop():
    scene = tabletop()
    out, inf = apply_rules(scene, PAPER_RULES)
    # book2 is on the shelf, not on a table: only book1 is a candidate (eq:ont_rule_2).
    assert inf.members("CandidateForPickUp") == ("book1",)
    assert inf.members("Graspable") == ("cup1",)
    assert inf.rounds == 2  # one round adds facts, the next confirms the fixed point
    (why,) = inf.why("book1")
    assert why.rule == "book_on_table_candidate" and why.source == "eq:ont_rule_2"
    assert why.support == (("Table", "table1"), ("On", "book1", "table1"), ("Book", "book1"))
    assert out.metadata["ontology"]["types"] == {"book1": ["CandidateForPickUp"], "cup1": ["Graspable"]}
    assert scene.metadata == {}  # the input is not changed
    # Applying again adds nothing: the new scene carries its facts into the RDF view.
    assert len(apply_rules(out, PAPER_RULES)[1]) == 0


def test_chained_rules_reach_later_rounds():
    rules = parse_rules(
        """
        a: Book(?x) -> Readable(?x)
        b: Readable(?x), On(?x, ?t), Table(?t) -> Reachable(?x)
        c: Reachable(?x) -> CandidateForPickUp(?x)
        """
    )
    _, inf = apply_rules(tabletop(), rules)
    rounds = {inf_.fact: inf_.round for inf_ in inf}
    assert rounds[("Readable", "book1")] == 1 and rounds[("Reachable", "book1")] == 2
    assert rounds[("CandidateForPickUp", "book1")] == 3 and inf.rounds == 4


def test_binary_heads_and_constants():
    rules = parse_rules("sym: Near(?a, ?b) -> Near(?b, ?a)\nfixed: On(?x, table1) -> Supported(?x)")
    _, inf = apply_rules(tabletop(), rules)
    assert ("Near", "table1", "shelf1") in inf.facts() and ("Near", "table2", "cup1") in inf.facts()
    assert inf.members("Supported") == ("book1", "cup1")


def test_repeated_variable_means_equality():
    g = Graph()
    g.add((node_iri("a"), class_iri("On"), node_iri("a")))
    g.add((node_iri("a"), class_iri("On"), node_iri("b")))
    _, inf = apply_rules_to_graph(g, parse_rules("loop: On(?x, ?x) -> SelfSupported(?x)"))
    assert inf.facts() == {("SelfSupported", "a")}


def test_sparql_engine_agrees_and_construct_matches():
    rules = PAPER_RULES + parse_rules("sym: Near(?a, ?b) -> Near(?b, ?a)")
    scene = tabletop()
    g = scene_to_graph(scene, full=False)
    _, a = apply_rules_to_graph(g, rules, engine="join")
    _, b = apply_rules_to_graph(g, rules, engine="sparql")
    assert a.inferences == b.inferences
    # rdflib's own CONSTRUCT of each compiled rule gives exactly the round-1 facts of that rule.
    for rule in rules:
        constructed = set(g.query(rule.to_sparql()).graph) - set(g)
        ours = {inf.fact for inf in a.inferences if inf.rule == rule.name and inf.round == 1}
        as_facts = set()
        for s, p, o in constructed:
            as_facts.add((o.split("#")[-1], s.split("/")[-1]) if p == RDF.type else
                         (p.split("#")[-1], s.split("/")[-1], o.split("/")[-1]))
        assert as_facts == ours


def test_unknown_class_warns_with_its_name():
    rules = parse_rules("r: Mug(?x), On(?x, ?y), Floats(?x, ?y) -> Graspable(?x)")
    with pytest.warns(OntologyWarning) as rec:
        _, inf = apply_rules(tabletop(), rules)
    messages = sorted(str(w.message) for w in rec)
    assert len(messages) == 2
    assert "class 'Mug'" in messages[0] and "relation 'Floats'" in messages[1]
    assert len(inf) == 0 and inf.unknown == ("Floats", "Mug")


def test_derived_classes_are_not_unknown():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, inf = apply_rules(tabletop(), parse_rules("a: Cup(?x) -> Graspable(?x)\nb: Graspable(?x) -> Movable(?x)"))
    assert inf.unknown == ()  # Graspable is produced by rule a, so rule b does not name an unknown class
    assert {i.rule for i in inf} == {"a", "b"}  # and both rules fired


def test_input_graph_is_not_mutated():
    g = scene_to_graph(tabletop(), full=False)
    n = len(g)
    closed, _ = apply_rules_to_graph(g, PAPER_RULES)
    assert len(g) == n and len(closed) == n + 2


BAD_RULES = [
    ("Cup(?x) -> Graspable(?x)", 1, "':' after the rule name"),
    ("r: Cup(?x) Graspable(?x)", 1, "expected ',' or '->'"),
    ("r: Cup(?x) ->", 1, "expected an atom"),
    ("r: -> Graspable(?x)", 1, "expected an atom"),
    ("r: Cup(?x -> Graspable(?x)", 1, "',' or '\\)' after a term"),
    ("r: Cup() -> Graspable(?x)", 1, "expected a variable"),
    ("r: Cup(?x) -> Graspable(?y)", 1, "head variable \\?y"),
    ("r: Cup(?x, ?y, ?z) -> Graspable(?x)", 1, "3 arguments"),
    ("r: Cup(?x) -> Graspable(?x) extra", 1, "unexpected"),
    ("# ok\nr: Cup(?x) -> A(?x)\nr: Cup(?x) -> B(?x)", 3, "already used on line 2"),
    ("\n\n  9r: Cup(?x) -> A(?x)", 3, "expected a rule name"),
]


@pytest.mark.parametrize(("text", "line", "match"), BAD_RULES)
def test_malformed_rules_name_line_and_reason(text, line, match):
    with pytest.raises(RuleSyntaxError, match=match) as err:
        parse_rules(text, path="my.rules")
    assert err.value.details["line"] == line
    assert str(err.value).startswith(f"my.rules:{line}:")


def test_rule_file_round_trip(tmp_path):
    p = tmp_path / "user.rules"
    p.write_text("# mine\nmug [lab notebook]: Mug(?x) -> Graspable(?x)  # trailing comment\n")
    (rule,) = load_rules(p)
    assert rule.name == "mug" and rule.source == "lab notebook" and rule.line == 2 and rule.path == str(p)
    with pytest.raises(RuleSyntaxError, match="cannot read"):
        load_rules(tmp_path / "missing.rules")


def test_bad_arguments():
    with pytest.raises(OntologyError, match="engine"):
        apply_rules(tabletop(), PAPER_RULES, engine="prolog")
    with pytest.raises(OntologyError, match="distinct"):
        apply_rules(tabletop(), PAPER_RULES + PAPER_RULES)
    with pytest.raises(OntologyError, match="Scene"):
        scene_to_graph("not a scene")


# -- RDF ---------------------------------------------------------------------------------------


def test_rdf_vocabulary():
    g = scene_to_graph(tabletop())
    assert (node_iri("book1"), ONN.On, node_iri("table1")) in g
    assert (node_iri("book1"), RDF.type, ONN.Book) in g
    assert (node_iri("book1"), RDF.type, ONN.Node) in g


@pytest.mark.parametrize("fmt", ["turtle", "xml", "nt"])
def test_rdf_file_round_trip(tmp_path, fmt):
    scene = tabletop().with_(transforms=np.tile(np.eye(2), (5, 1, 1)), x_hat=np.linspace(0.1, 0.7, 5))
    scene, _ = apply_rules(scene, PAPER_RULES)
    path = write_rdf(scene, tmp_path / f"scene.{fmt}", format=fmt)
    back = read_rdf(path, format=fmt)
    assert back.to_dict() == scene.to_dict()


def test_names_with_spaces_survive(tmp_path):
    scene = Scene(node_ids=("coffee mug", "a/b"), edges=[("coffee mug", "a/b")], node_labels=("Coffee Mug", "x#y"),
                  relations=("sits on",))
    assert graph_to_scene(scene_to_graph(scene)).to_dict() == scene.to_dict()


def test_unparseable_rdf(tmp_path):
    p = tmp_path / "bad.ttl"
    p.write_text("@prefix onn: <x> .\n this is not turtle")
    with pytest.raises(OntologyError, match="not parseable as RDF"):
        read_rdf(p)
    with pytest.raises(OntologyError, match="no such RDF file"):
        read_rdf(tmp_path / "none.ttl")
    q = tmp_path / "foreign.ttl"
    q.write_text("<http://a> <http://b> <http://c> .\n")
    with pytest.raises(OntologyError, match="onn:document"):
        read_rdf(q)


def test_paper_rules_on_the_bundled_tabletop_scene():
    from pathlib import Path

    scene = Scene.from_file(Path(__file__).resolve().parents[2] / "examples" / "scenes" / "tabletop.json")
    out, inf = apply_rules(scene, PAPER_RULES)
    assert inf.members("CandidateForPickUp") == ("book",) and inf.members("Graspable") == ("cup",)
    assert out.to_dict()["edges"] == scene.to_dict()["edges"]  # rules add facts, never edges


def test_rules_built_in_code_are_checked():
    from onnverify.ontology import Atom, Rule

    rule = Rule("mine", (Atom("Cup", ("?x",)),), (Atom("Graspable", ("?x",)),))
    assert rule.to_sparql().endswith("WHERE { ?x a onn:Cup . }")
    with pytest.raises(OntologyError, match="head variables"):
        Rule("bad", (Atom("Cup", ("?x",)),), (Atom("Graspable", ("?y",)),))
    with pytest.raises(OntologyError, match="non-empty"):
        Rule("bad", (), (Atom("Graspable", ("?y",)),))
    with pytest.raises(OntologyError, match="identifier"):
        Rule("bad", (Atom("Coffee Mug", ("?x",)),), (Atom("Graspable", ("?x",)),))


@pytest.mark.parametrize("engine", ["join", "sparql"])
def test_ground_rules(engine):
    rules = parse_rules("g: On(book1, table1) -> Near(table1, book1)\nh: On(book2, table1) -> Near(table1, book2)")
    _, inf = apply_rules(tabletop(), rules, engine=engine)
    assert inf.facts() == {("Near", "table1", "book1")}
