"""Differentiable ONN layers: exact derivatives of the programs' solutions (issue 16).

Each layer maps its data to the solution of one program and differentiates it by implicit
differentiation of the optimality conditions, reusing the forward factorization:

* :func:`projection`: CPL, data ``(x_hat, weights, tau)``;
* :func:`consensus`: the consensus fixed point, data ``(x_hat, weights, eta)``;
* :func:`connection`: CCL, data ``(offsets, weights, anchors[, transforms])``;
* :func:`penalty`: the exact penalty (``"l2"`` or ``"l1"``), data ``(rho, x_hat, tau)``;
* :func:`hierarchy`: a least-squares lexicographic hierarchy, data ``(e, b1, ..., bK)``.

``layer.forward(*data)`` returns a state with ``x``, ``vjp(g_x)`` and ``jvp(*tangents)``;
``layer.differentiability(*data)`` returns a :class:`Differentiability`. Where the derivative does
not exist the layer raises :class:`onnverify.errors.NotDifferentiableError`.

Also: :mod:`onnverify.diff.losses` (the paper's losses with analytic gradients, :class:`LossGradient`)
and :mod:`onnverify.diff.loop` (:func:`lead_phase_margin`, the phase margin of the exact loop
analysis and its gradient in a lead compensator's parameters).
"""

from __future__ import annotations

from onnverify.diff._core import Differentiability, Layer, LayerState
from onnverify.diff.connection_layer import ConnectionLayer, ConnectionState, connection
from onnverify.diff.consensus_layer import ConsensusLayer, ConsensusState, consensus
from onnverify.diff.hierarchy_layer import HierarchyLayer, HierarchyState, hierarchy
from onnverify.diff.loop import PhaseMarginSensitivity, lead_phase_margin
from onnverify.diff.losses import LossGradient
from onnverify.diff.penalty_layer import PenaltyLayer, PenaltyState, penalty
from onnverify.diff.projection_layer import ProjectionLayer, ProjectionState, projection

__all__ = [
    "ConnectionLayer",
    "ConnectionState",
    "ConsensusLayer",
    "ConsensusState",
    "Differentiability",
    "HierarchyLayer",
    "HierarchyState",
    "Layer",
    "LayerState",
    "LossGradient",
    "PenaltyLayer",
    "PenaltyState",
    "PhaseMarginSensitivity",
    "ProjectionLayer",
    "ProjectionState",
    "connection",
    "consensus",
    "hierarchy",
    "lead_phase_margin",
    "penalty",
    "projection",
]
