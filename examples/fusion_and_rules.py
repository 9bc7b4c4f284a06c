"""Fuse two partial tabletop maps seen from two poses, apply the paper's rules, print the candidates.

Map A (pose A) and map B (pose B, rotated by about 155 degrees and shifted by metres with respect
to A) share five objects. Pose B sees the book edge-on and labels it "Box" (posterior Box 0.45,
Book 0.40); pose A is sure it is a book. The fusion (eq:fusion_obj) starts from label-consistent
RANSAC over point triplets, so the large misalignment is recovered, then alternates optimal
correspondences with closed-form rigid fits. The book's posteriors fuse by the normalized
geometric mean (appendix "Semantic Fusion Probability"): Book wins, so eq:ont_rule_2
(Table(x), On(y, x), Book(y) -> CandidateForPickUp(y)) fires on the fused book. Map B alone
never proposes it. The fused scene then goes through the cycle-constraint projection (CPL),
and the explainability trace E: S -> (A, R) lists the rules that fired, why the book is a
candidate, and the constraint residuals before and after the projection.

Run:  python examples/fusion_and_rules.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import onnverify as ov
from onnverify.explain import explain
from onnverify.fusion import SemanticMap, fuse
from onnverify.observations import RelationThresholds, scene_from_fusion, scene_from_map, split_components
from onnverify.ontology import PAPER_RULES

HERE = Path(__file__).resolve().parent
EPS_M = 0.05  # gate of eq:correspondence: 5 cm, about ten times the map noise


def main() -> None:
    map_a = SemanticMap.from_file(HERE / "maps" / "tabletop_pose_a.json")
    map_b = SemanticMap.from_file(HERE / "maps" / "tabletop_pose_b.json")
    print(f"map A: {len(map_a)} objects {sorted(set(map_a.labels))}")
    print(f"map B: {len(map_b)} objects {sorted(set(map_b.labels))}")

    # lam < eps^2 - d^2 lets a label conflict be matched when the geometry is unambiguous.
    result = fuse(map_a, map_b, eps=EPS_M, lam=0.1 * EPS_M**2)
    angle_deg = np.degrees(np.arctan2(result.rotation[1, 0], result.rotation[0, 0]))
    print(f"\nT*: rotation about z {angle_deg:.2f} deg, translation {np.round(result.translation, 3).tolist()} m")
    print(f"start: {result.initialization} ({result.n_hypotheses} triplet hypotheses scored)")
    print("objective per round:", [f"{j:.3e}" for j in result.objective_history])
    for i, j in result.matches.tolist():
        print(f"  A {map_a.ids[i]:>11} ({map_a.labels[i]:>6}) <-> B {map_b.ids[j]:>11} ({map_b.labels[j]})")
    for c in result.label_conflicts:
        print(f"label conflict: A says {c.label_a}, B says {c.label_b}; fused posterior keeps {c.fused_label}")

    thresholds = RelationThresholds(near_m=0.5, on_height_m=0.3, on_radius_m=0.3)
    fused = scene_from_fusion(result, thresholds=thresholds, rules=PAPER_RULES)
    alone = scene_from_map(map_b, thresholds=thresholds, rules=PAPER_RULES)
    print("\nrelations of the fused scene:")
    for r in fused.relations:
        print(f"  {r.relation}({fused.scene.node_ids[r.source]}, {fused.scene.node_ids[r.target]})")
    print("\ncandidates for pick-up, fused map :", fused.inferences.members("CandidateForPickUp"))
    print("candidates for pick-up, map B only:", alone.inferences.members("CandidateForPickUp"))
    print("graspable, fused map              :", fused.inferences.members("Graspable"))

    strict = fuse(map_a, map_b, eps=EPS_M, lam=EPS_M**2)
    print(f"\nwith lam = eps^2 a label conflict is never matched: {len(strict.matches)} matches, "
          f"{len(strict.fused)} fused objects (instead of {len(result.fused)})")

    # The ONN layers need a connected scene: take the tabletop (the largest component) and
    # project its observed distances onto C x = tau (CPL).
    table = split_components(fused)[0]
    cpl = ov.solve(ov.build_projection(table.scene), backend="structured")
    print(f"\nCPL projection of the tabletop component {table.scene.node_ids}: accurate={cpl.accurate}")

    print()
    print(explain(table, fusion=result, x=cpl.x).to_markdown())


if __name__ == "__main__":
    main()
