"""Invariants of the reasoner: the fixed point is independent of rule order; scene -> RDF -> scene is the identity."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from onnverify import strategies as ost
from onnverify.ontology import PAPER_RULES, apply_rules, graph_to_scene, parse_rules, scene_to_graph
from onnverify.scene import Scene

# Random scenes often lack a class some rule needs; that warning is tested in the unit tests.
pytestmark = pytest.mark.filterwarnings("ignore::onnverify.errors.OntologyWarning")

CLASSES = ("Table", "Book", "Cup", "Shelf")
RELATIONS = ("On", "Near", "LeftOf")

EXTRA_RULES = parse_rules(
    """
    near_sym: Near(?a, ?b) -> Near(?b, ?a)
    on_trans: On(?a, ?b), On(?b, ?c) -> On(?a, ?c)
    stacked: Book(?b), On(?b, ?x), Book(?x) -> CandidateForPickUp(?b)
    reach: CandidateForPickUp(?x), Near(?x, ?y) -> Reachable(?y)
    grasp_reach: Graspable(?x), Reachable(?x) -> Target(?x)
    """
)


@st.composite
def scenes(draw, *, with_data: bool = False):
    n = draw(st.integers(2, 9))
    ids = tuple(f"n{k}" for k in range(n))
    labels = tuple(draw(st.lists(st.sampled_from(CLASSES), min_size=n, max_size=n)))
    pairs = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)).filter(lambda p: p[0] < p[1]),
                          max_size=3 * n, unique=True))
    # Orient each pair at random; the Scene forbids two edges on one node pair.
    flips = draw(st.lists(st.booleans(), min_size=len(pairs), max_size=len(pairs)))
    edges = [(ids[b], ids[a]) if f else (ids[a], ids[b]) for (a, b), f in zip(pairs, flips)]
    rels = tuple(draw(st.lists(st.sampled_from(RELATIONS), min_size=len(edges), max_size=len(edges))))
    kwargs = {}
    if with_data:
        floats = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)
        d = draw(st.integers(1, 3))
        kwargs["states"] = np.array(draw(st.lists(floats, min_size=n * d, max_size=n * d))).reshape(n, d)
        kwargs["x_hat"] = np.array(draw(st.lists(floats, min_size=len(edges), max_size=len(edges))))
        kwargs["edge_weights"] = np.array(
            draw(st.lists(st.floats(1e-3, 1e3), min_size=len(edges), max_size=len(edges)))
        )
        # Scene accepts name="" but Scene.from_dict rejects it (reported), so names are non-empty.
        kwargs["name"] = draw(st.text(min_size=1, max_size=8))
    return Scene(node_ids=ids, edges=edges, node_labels=labels, relations=rels, **kwargs)


@given(scenes(), st.permutations(list(PAPER_RULES + EXTRA_RULES)))
def test_fixed_point_does_not_depend_on_rule_order(scene, rules):
    _, ref = apply_rules(scene, PAPER_RULES + EXTRA_RULES)
    _, perm = apply_rules(scene, rules)
    assert perm.facts() == ref.facts()
    assert perm.inferences == ref.inferences  # same rounds, same rules credited
    # A fixed point: nothing more can be derived from the closed scene.
    closed, _ = apply_rules(scene, rules)
    assert len(apply_rules(closed, rules)[1]) == 0


@given(scenes(), st.permutations(list(PAPER_RULES + EXTRA_RULES)))
def test_engines_agree(scene, rules):
    g = scene_to_graph(scene, full=False)
    from onnverify.ontology import apply_rules_to_graph

    assert apply_rules_to_graph(g, rules)[1].inferences == apply_rules_to_graph(g, rules, engine="sparql")[1].inferences


@given(scenes(with_data=True))
def test_scene_rdf_scene_is_identity(scene):
    back = graph_to_scene(scene_to_graph(scene))
    assert back.to_dict() == scene.to_dict()
    np.testing.assert_array_equal(back.states, scene.states)
    np.testing.assert_array_equal(back.edges, scene.edges)


@given(st.one_of(ost.scenes(transforms="consistent", offsets=True), ost.scenes_with_cycle_constraints(consistent=False)))
def test_rich_scenes_survive_the_rdf_round_trip(scene):
    # The scene strategies of onnverify.strategies: transforms, offsets, explicit constraints, tau.
    assert graph_to_scene(scene_to_graph(scene)).to_dict() == scene.to_dict()
