"""Semantic map fusion (paper section "Semantic Map Fusion": eq:maps, eq:correspondence,
eq:fusion_obj, eq:label_loss; appendix "Semantic Fusion Probability", "Pose Projection").

>>> from onnverify.fusion import SemanticMap, fuse
>>> result = fuse(map_a, map_b, eps=0.05, lam=1.0)          # doctest: +SKIP
>>> result.rotation, result.translation, result.matches     # doctest: +SKIP
"""

from __future__ import annotations

from onnverify.fusion.map_fusion import FusionResult, LabelConflict, fuse
from onnverify.fusion.posterior import fuse_posteriors
from onnverify.fusion.semantic_map import SemanticMap
from onnverify.fusion.transform import RigidTransform, estimate_transform

__all__ = [
    "FusionResult",
    "LabelConflict",
    "RigidTransform",
    "SemanticMap",
    "estimate_transform",
    "fuse",
    "fuse_posteriors",
]
