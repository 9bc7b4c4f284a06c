"""Benchmark: fusion of two 1,000-object maps, and rules to a fixed point on a 10,000-triple scene.

Goals (issue 7): fusion <= 1 s; rules to fixed point <= 1 s. Each timing is reported beside a
reference measured in the same run: for fusion, one dense ``linear_sum_assignment`` on the
1000 x 1000 squared-distance matrix (a single correspondence step of a naive solver); for the
rules, rdflib's SPARQL engine evaluating the same compiled rules (``engine="sparql"``).

Run from the repository root:  python benchmarks/bench_fusion.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time
import warnings

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.distance import cdist
from scipy.spatial.transform import Rotation

from onnverify.errors import OntologyWarning
from onnverify.fusion import RigidTransform, SemanticMap, fuse
from onnverify.ontology import PAPER_RULES, apply_rules, apply_rules_to_graph, parse_rules, scene_to_graph
from onnverify.scene import Scene

CHAINED = parse_rules(
    """
    near_sym: Near(?a, ?b) -> Near(?b, ?a)
    stacked: Book(?b), On(?b, ?x), Book(?x) -> CandidateForPickUp(?b)
    reach: CandidateForPickUp(?x), Near(?x, ?y) -> Reachable(?y)
    grasp_reach: Graspable(?x), Reachable(?x) -> Target(?x)
    """
)


def timed(fn, repeat: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def fusion_case(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    P = rng.uniform(0, 20, (n, 3))
    labels = np.array([f"C{k}" for k in rng.integers(0, 8, n)])
    T = RigidTransform(Rotation.random(random_state=seed).as_matrix(), rng.normal(0, 10, 3))
    keep = int(0.85 * n)
    ia, ib = rng.permutation(n)[:keep], rng.permutation(n)[:keep]
    # Each map sees 85% of the objects; pad with clutter so both hold n objects.
    clutter_a = rng.uniform(0, 20, (n - keep, 3))
    clutter_b = T.apply(rng.uniform(0, 20, (n - keep, 3)))
    a = SemanticMap(np.vstack([P[ia] + rng.normal(0, 0.01, (keep, 3)), clutter_a]),
                    tuple(labels[ia]) + ("Clutter",) * (n - keep))
    b = SemanticMap(np.vstack([T.apply(P[ib]) + rng.normal(0, 0.01, (keep, 3)), clutter_b]),
                    tuple(labels[ib]) + ("Clutter",) * (n - keep))
    return a, b, T


def rules_scene(n_nodes: int, n_edges: int, seed: int = 0) -> Scene:
    rng = np.random.default_rng(seed)
    labels = tuple(rng.choice(["Table", "Book", "Cup", "Shelf", "Box"], n_nodes))
    pairs = set()
    while len(pairs) < n_edges:
        a, b = (int(v) for v in rng.integers(0, n_nodes, 2))
        if a != b and (b, a) not in pairs:
            pairs.add((a, b))
    edges = sorted(pairs)
    rels = tuple(rng.choice(["On", "Near", "LeftOf"], len(edges)))
    return Scene(node_ids=tuple(f"n{k}" for k in range(n_nodes)), edges=edges, node_labels=labels, relations=rels)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    print(f"python {platform.python_version()}, {platform.machine()}, {platform.processor() or 'cpu'}")

    rows = []
    a, b, T = fusion_case(1000)
    t_fuse, res = timed(lambda: fuse(a, b, eps=0.1, lam=1.0), args.repeat)
    err = np.abs(res.transform.apply(a.positions) - T.apply(a.positions)).max()
    D = cdist(a.positions, b.positions, "sqeuclidean")
    t_lsa, _ = timed(lambda: linear_sum_assignment(D), args.repeat)
    rows.append(("fuse 1,000 + 1,000 objects (RANSAC start, rigid)", t_fuse, "dense LSA 1000x1000 (one step)", t_lsa,
                 f"{len(res.matches)} matches, {res.n_iter} rounds, max point error {err:.3f} (noise 0.01, eps 0.1)"))

    scene = rules_scene(2500, 5000)
    g = scene_to_graph(scene, full=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OntologyWarning)
        for name, rules in (("paper rules (2)", PAPER_RULES), ("paper + 4 chained rules", PAPER_RULES + CHAINED)):
            t_join, (closed, inf) = timed(lambda: apply_rules_to_graph(g, rules), args.repeat)
            t_sparql, (_, inf_s) = timed(lambda: apply_rules_to_graph(g, rules, engine="sparql"), 1)
            assert inf_s.inferences == inf.inferences
            rows.append((f"{name} to fixed point, {len(g):,} triples", t_join, "rdflib SPARQL engine, same rules", t_sparql,
                         f"{len(inf)} new facts, {inf.rounds} rounds"))
        t_scene, (_, inf) = timed(lambda: apply_rules(scene, PAPER_RULES), args.repeat)
        t_scene_s, _ = timed(lambda: apply_rules(scene, PAPER_RULES, engine="sparql"), 1)
        rows.append(("apply_rules(scene), paper rules, end to end (RDF export + chaining + new scene)", t_scene,
                     "the same with engine='sparql'", t_scene_s, f"{len(inf)} new facts"))

    print("\n| task | time (s) | reference | reference (s) | ratio | notes |")
    print("|---|---|---|---|---|---|")
    for task, t, ref, t_ref, note in rows:
        print(f"| {task} | {t:.3f} | {ref} | {t_ref:.3f} | {t / t_ref:.3g} | {note} |")


if __name__ == "__main__":
    main()
