"""The claims about scene sequences and rates: ``T3.tracking``, ``T7.context``,
``T7.adaptation``, ``PH.rate`` (claim ids of the paper).

T3 and T7.adaptation are computed from one run of the ONN layer along a
:class:`onnverify.SceneSequence` (time model in :mod:`certificates.catalog._dynamics_common`):
``e_k`` at each transition, ``L_phi = max_k ||phi_k||_2``, ``M = max ||c_dot||`` between
transitions, ``T = t_last - t_0``. T7.context compares two scenes through
:func:`onnverify.topology.context_distance`. PH.rate follows ``d_PH`` of the edge-signal
filtration along the projection-consensus iteration. A REFUTED verdict is re-checked in ball
arithmetic (python-flint) on the run's binary64 states, so it is exact for that run.

The code lives in one module per concept: :mod:`certificates.catalog.tracking` (T3.tracking),
:mod:`certificates.catalog.context` (T7.context, T7.adaptation), :mod:`certificates.catalog.ph_rate`
(PH.rate, PH.rate.corrected), their inputs in :mod:`certificates.catalog._dynamics_inputs`. This
module keeps the import path ``certificates.catalog.dynamics`` of the inputs working; it registers
no claim.
"""

from __future__ import annotations

from certificates.catalog.context import ContextInput, adaptation_sequence
from certificates.catalog.ph_rate import RateInput
from certificates.catalog.tracking import TrackingInput, canonical_sequence

__all__ = ["ContextInput", "RateInput", "TrackingInput", "adaptation_sequence", "canonical_sequence"]
