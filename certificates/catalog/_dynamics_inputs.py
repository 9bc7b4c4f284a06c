"""Inputs of the scene-sequence and rate claims (``T3.tracking``, ``T7.adaptation``,
``T7.context``, ``PH.rate``), their canonical instances, and the encoding shared by the two
claims that run the layer along a :class:`onnverify.SceneSequence` (``_TrackingBase``).

The claims themselves live in :mod:`certificates.catalog.tracking`,
:mod:`certificates.catalog.context` and :mod:`certificates.catalog.ph_rate`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from certificates.registry import Claim
from certificates.catalog import _dynamics_common as dc
from certificates.catalog import _onn_common as onn
from certificates.errors import ClaimInputError

__all__ = [
    "ENVELOPE_KEYS",
    "ContextInput",
    "RateInput",
    "TrackingInput",
    "adaptation_sequence",
    "canonical_sequence",
    "check_envelope",
    "converged_start",
    "envelope_assumption",
]


# ---------------------------------------------------------------------------- inputs

#: The numbers of thm:contextual_stability's robustness envelope ||Delta G||_inf < r_robust and
#: sigma_max < sigma*; the paper defines r_robust = ln(gamma)/(K_c dt ||G||) (a loop design) and
#: sigma* = eps_safe/(L_c L_y) (eps_safe, L_y never given), so only a user can supply them.
ENVELOPE_KEYS = ("delta_G_inf", "r_robust", "sigma_max", "sigma_star")


def check_envelope(envelope: Any) -> dict[str, float] | None:
    """``envelope`` as a dict of finite numbers >= 0 over a subset of :data:`ENVELOPE_KEYS`."""
    if envelope is None:
        return None
    if not isinstance(envelope, Mapping):
        raise ClaimInputError(f"envelope={envelope!r}: expected a mapping over {ENVELOPE_KEYS}", field="envelope")
    unknown = sorted(set(envelope) - set(ENVELOPE_KEYS))
    if unknown:
        raise ClaimInputError(f"envelope: unknown key(s) {unknown}; expected some of {ENVELOPE_KEYS}",
                              field="envelope")
    return {k: dc.check_number(v, f"envelope.{k}", nonnegative=True, allow_none=False) for k, v in envelope.items()}


def envelope_assumption(envelope: Mapping[str, float] | None, source: str) -> Any:
    """thm:contextual_stability's robustness envelope, decided when the user gives its four numbers,
    else undecidable (``holds=None``), naming what is missing."""
    from certificates.core import Assumption

    statement = "the system operates within the robustness envelope ||Delta G||_inf < r_robust and sigma_max < sigma*"
    env = dict(envelope or {})
    missing = [k for k in ENVELOPE_KEYS if k not in env]
    if missing:
        return Assumption("robustness_envelope", statement, None,
                          f"undecidable: {', '.join(missing)} not given; the paper defines r_robust = ln(gamma)/(K_c "
                          "dt ||G||_Hinf) (eq:ortsf_control_robustness, a loop this input does not have) and sigma* = "
                          "eps_safe/(L_c L_y) (eq:ortsf_operational_envelope, eps_safe and L_y never given)",
                          source=source)
    ok = env["delta_G_inf"] < env["r_robust"] and env["sigma_max"] < env["sigma_star"]
    return Assumption("robustness_envelope", statement, bool(ok),
                      f"||Delta G|| = {env['delta_G_inf']:.6g} vs r_robust = {env['r_robust']:.6g}; sigma_max = "
                      f"{env['sigma_max']:.6g} vs sigma* = {env['sigma_star']:.6g} (user)",
                      float(min(env["r_robust"] - env["delta_G_inf"], env["sigma_star"] - env["sigma_max"])),
                      source=source)


@dataclass(frozen=True, eq=False)
class TrackingInput:
    """A scene sequence and the run's parameters: ``steps_per_interval`` iterations of the layer
    per interval, the start ``x0`` (default scene 0's ``x_hat``), and the constants the paper
    leaves open: ``mu`` (a number, ``"onn"`` for the layer's own decay rate, or ``None``: the
    tightest valid mu is computed) and ``L_context`` (T7.adaptation; ``None``: tightest valid)."""

    sequence: Any
    steps_per_interval: int = 10
    x0: Any = None
    mu: float | str | None = None
    L_context: float | None = None
    envelope: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        dc.check_sequence(self.sequence)
        object.__setattr__(self, "envelope", check_envelope(self.envelope))
        n = self.steps_per_interval
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= int(n) <= 10000:
            raise ClaimInputError(f"steps_per_interval={n!r}: expected an integer in [1, 10000]",
                                  field="steps_per_interval")
        object.__setattr__(self, "steps_per_interval", int(n))
        if isinstance(self.mu, str):
            if self.mu != "onn":
                raise ClaimInputError(f"mu={self.mu!r}: expected a number > 0, 'onn' or None", field="mu")
        else:
            object.__setattr__(self, "mu", dc.check_number(self.mu, "mu", positive=True))
        object.__setattr__(self, "L_context", dc.check_number(self.L_context, "L_context", nonnegative=True))
        if self.x0 is not None:
            x0 = np.asarray(self.x0, dtype=float)
            if x0.shape != (self.sequence.scenes[0].n_edges,) or not np.all(np.isfinite(x0)):
                raise ClaimInputError(f"x0: expected {self.sequence.scenes[0].n_edges} finite numbers, "
                                      f"got shape {x0.shape}", field="x0")
            object.__setattr__(self, "x0", x0)


@dataclass(frozen=True, eq=False)
class ContextInput:
    """Two scenes at ``t`` and ``t + delta_s`` (same edge set) and the constants of
    eq:contextual_stability_bound the paper leaves to the user: ``L_context``, ``L_total``
    (the composite loss at ``t``; it must be attainable, at least the minimum of the loss),
    ``eps_conf``, ``L_c``, ``sigma``; ``x_t`` the edge signal at ``t`` (then ``L_total(t)`` is
    computed from eq:onn_unified_loss); ``envelope`` the robustness envelope's numbers
    (:data:`ENVELOPE_KEYS`), which the paper never gives."""

    scene_t: Any
    scene_t_delta: Any
    delta_s: float = 1.0
    L_context: float | None = None
    L_total: float | None = None
    eps_conf: float | None = None
    L_c: float | None = None
    sigma: float | None = None
    x_t: Any = None
    envelope: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        onn.check_scene(self.scene_t, "scene_t")
        onn.check_scene(self.scene_t_delta, "scene_t_delta")
        object.__setattr__(self, "envelope", check_envelope(self.envelope))
        if self.x_t is not None:
            x = np.asarray(self.x_t, dtype=float)
            if x.shape != (self.scene_t.n_edges,) or not np.all(np.isfinite(x)):
                raise ClaimInputError(f"x_t: expected {self.scene_t.n_edges} finite numbers, got shape {x.shape}",
                                      field="x_t")
            object.__setattr__(self, "x_t", x)
        object.__setattr__(self, "delta_s", dc.check_number(self.delta_s, "delta_s", positive=True, allow_none=False))
        for name in ("L_context", "L_total", "L_c", "sigma"):
            object.__setattr__(self, name, dc.check_number(getattr(self, name), name, nonnegative=True))
        eps = dc.check_number(self.eps_conf, "eps_conf")
        if eps is not None and not 0 < eps < 1:
            raise ClaimInputError(f"eps_conf={eps!r}: expected a probability in (0, 1)", field="eps_conf")
        object.__setattr__(self, "eps_conf", eps)


@dataclass(frozen=True, eq=False)
class RateInput:
    """A scene, the step ``eta`` (default ``1/(L + ||L1||)``), the iteration count ``iterations``
    and the start ``x0`` (default ``x_hat``) of the projection-consensus iteration (PH.rate)."""

    scene: Any
    eta: float | None = None
    iterations: int = 200
    x0: Any = None

    def __post_init__(self) -> None:
        onn.check_scene(self.scene)
        object.__setattr__(self, "eta", dc.check_number(self.eta, "eta", positive=True))
        n = self.iterations
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 2 <= int(n) <= 5000:
            raise ClaimInputError(f"iterations={n!r}: expected an integer in [2, 5000]", field="iterations")
        object.__setattr__(self, "iterations", int(n))
        if self.x0 is not None:
            x0 = np.asarray(self.x0, dtype=float)
            if x0.shape != (self.scene.n_edges,) or not np.all(np.isfinite(x0)):
                raise ClaimInputError(f"x0: expected {self.scene.n_edges} finite numbers, got shape {x0.shape}",
                                      field="x0")
            object.__setattr__(self, "x0", x0)


# ---------------------------------------------------------------------------- canonical inputs


def _square(x_hat: Any, tau: Any, *, diagonal: bool = True, name: str = "square") -> Any:
    from onnverify.scene import Scene

    edges = [("table", "book"), ("book", "cup"), ("cup", "shelf"), ("shelf", "table")]
    if diagonal:
        edges.append(("table", "cup"))
    return Scene(node_ids=("table", "book", "cup", "shelf"), edges=edges, x_hat=x_hat, tau=tau, name=name)


def canonical_sequence(n_scenes: int = 6, duration_s: float = 0.5) -> Any:
    """The T1 square with its diagonal, alternately removed and restored (``n_scenes`` scenes,
    ``duration_s`` each), the observed signal drifting by 0.1 per scene."""
    from onnverify.sequence import SceneSequence

    base = np.array([1.0, 0.5, -0.25, 0.75, 2.0])
    scenes = []
    for k in range(n_scenes):
        x = base + 0.1 * k
        if k % 2 == 0:
            scenes.append(_square(x, [0.5, -1.0], name=f"square {k}"))
        else:
            scenes.append(_square(x[:4], [0.5], diagonal=False, name=f"square {k} (no diagonal)"))
    return SceneSequence(scenes=tuple(scenes), times_s=tuple(duration_s * k for k in range(n_scenes)))


def adaptation_sequence(n_scenes: int = 4, duration_s: float = 0.5, growth: float = 0.1,
                        tau: Any = (2.0, -3.0)) -> Any:
    """The T1 square with its diagonal, its cycle constraints reweighted ``C_k = (1 + growth k) C``
    (a constraint whose confidence grows) and ``tau`` fixed: a feasible ``x`` for scene ``k``
    has ``||C_{k+1} x - tau|| = growth/(1 + growth k) ||tau||`` while the tightest
    ``L_context d = growth ||C||_F``; the claim holds iff ``||tau|| <= (1 + growth k) ||C||_F``."""
    from onnverify.sequence import SceneSequence

    base = _square([1.0, 0.5, -0.25, 0.75, 2.0], list(tau))
    C = onn.dense(base.C)
    scenes = tuple(base.replace_constraints(C * (1.0 + growth * k), list(tau)).with_(name=f"square {k}")
                   for k in range(n_scenes))
    return SceneSequence(scenes=scenes, times_s=tuple(duration_s * k for k in range(n_scenes)))


def converged_start(sequence: Any) -> np.ndarray:
    """The fixed point of the layer on the sequence's first scene (a run that starts converged)."""
    from onnverify.programs.consensus import build_consensus

    x_star, _ = dc.fixed_point(build_consensus(sequence.scenes[0]), tolerance=1e-9)
    return np.asarray(x_star, dtype=float)


# ---------------------------------------------------------------------------- shared


class _TrackingBase(Claim):
    input_kind = "scene_sequence"

    def encode(self, input: Any) -> dict[str, Any]:
        if not isinstance(input, TrackingInput):
            raise TypeError(f"expected a TrackingInput, got {type(input).__name__}")
        return {"sequence": dc.encode_sequence(input.sequence), "steps_per_interval": input.steps_per_interval,
                "x0": None if input.x0 is None else [float(v) for v in input.x0], "mu": input.mu,
                "L_context": input.L_context, "envelope": None if input.envelope is None else dict(input.envelope)}

    def decode(self, data: Mapping[str, Any]) -> TrackingInput:
        return TrackingInput(dc.decode_sequence(data["sequence"]), steps_per_interval=int(data["steps_per_interval"]),
                             x0=data.get("x0"), mu=data.get("mu"), L_context=data.get("L_context"),
                             envelope=data.get("envelope"))

    def canonical_input(self) -> TrackingInput:
        # The layer has converged on scene 0 before the sequence starts (x0 = its fixed point, stored in the
        # input); mu is left to the certificate, which quantifies over it (the paper does not fix it).
        seq = canonical_sequence()
        return TrackingInput(seq, x0=converged_start(seq))

    def from_user(self, scene: Any = None, design: Any = None) -> TrackingInput | None:
        seq = dc.perturbed_sequence(scene)
        return None if seq is None else TrackingInput(seq)

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        from onnverify import strategies as ost

        @st.composite
        def build(draw: Any) -> TrackingInput:
            seq = draw(ost.scene_sequences(max_scenes=4, max_nodes=6))
            x0 = converged_start(seq) if draw(st.booleans()) else None
            return TrackingInput(seq, steps_per_interval=draw(st.integers(1, 8)), x0=x0,
                                 mu=draw(st.one_of(st.none(), st.floats(0.05, 5.0))),
                                 L_context=draw(st.one_of(st.none(), st.floats(0.0, 10.0))))

        return build()

    @staticmethod
    def _check(input: Any) -> TrackingInput:
        if not isinstance(input, TrackingInput):
            raise ClaimInputError(f"input: expected a TrackingInput, got {type(input).__name__}", field="input")
        return input
