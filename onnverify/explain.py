"""The explainability map ``E : S -> (A, R)`` of the appendix ("Explainability Map").

For each frame, ``S`` is the observed scene, ``A`` the action set (the objects inferred to be
of the candidate class, ``CandidateForPickUp`` by default: the pick-up set that eq:ont_rule_2
feeds), and ``R`` the reasoning trace: which rules fired and how often, which did not, why
each object became a candidate (the rule and the body facts that held), the constraints of the
scene's ONN layer (``C x = tau`` cycle constraints and gauge anchors, all equalities and so
all active, with their residuals at the observed signal and, when given, at a solution), and,
when the scene came from a fusion, the fusion's outcome. ``to_dict()`` is plain JSON data and
``to_markdown()`` renders it for the reports.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp

from onnverify.errors import InvalidValueError, ShapeError
from onnverify.fusion import FusionResult
from onnverify.observations import ObservedScene
from onnverify.ontology import InferenceSet
from onnverify.scene import Scene

__all__ = ["CandidateReason", "ConstraintStatus", "FrameExplanation", "ReasoningTrace", "explain", "explain_frames"]


@dataclass(frozen=True)
class CandidateReason:
    """Why ``node`` was inferred to be of class ``of_class``: ``rule`` (from ``source``) fired
    in ``round`` on the facts ``because``."""

    node: str
    of_class: str
    rule: str
    source: str
    round: int
    because: tuple[str, ...]


@dataclass(frozen=True)
class ConstraintStatus:
    """One equality of the scene's program: a cycle constraint ``(C x)_k = tau_k`` or a gauge anchor.

    Attributes:
        kind: ``"cycle"`` or ``"anchor"``; index: its row; terms: the row in words.
        rhs: ``tau_k`` (or the anchor value).
        residual_observed: ``|(C x_hat)_k - tau_k|``; residual_solution: the same at ``x``.
        active: equality constraints are always active.

    Anchors that pin coordinates of one node are reported as one entry (``rhs`` is then the
    norm of the pinned values, ``index`` the first of their rows).
    """

    kind: str
    index: int
    terms: str
    rhs: float
    residual_observed: float | None
    residual_solution: float | None
    active: bool = True


@dataclass(frozen=True)
class FrameExplanation:
    """``E(S_t) = (A_t, R_t)`` for one frame.

    Attributes:
        frame, time_s, scene_name: which frame.
        candidate_class: the class that defines the action set; action: A, its members.
        fired: ``(rule, new facts)`` for rules that fired; silent: rules that did not.
        candidates: why each member of A is one; inferred: every inferred fact, as text.
        constraints: the equalities of the scene's layer with residuals.
        unknown_vocabulary: classes/relations rules name that the scene lacks.
        rounds: forward-chaining rounds to the fixed point.
        fusion: summary of the fusion that produced the scene, or ``None``.
    """

    frame: int
    time_s: float | None
    scene_name: str
    candidate_class: str
    action: tuple[str, ...]
    fired: tuple[tuple[str, int], ...]
    silent: tuple[str, ...]
    candidates: tuple[CandidateReason, ...]
    inferred: tuple[str, ...]
    constraints: tuple[ConstraintStatus, ...]
    unknown_vocabulary: tuple[str, ...]
    rounds: int
    fusion: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready data (stable keys)."""
        return {
            "frame": self.frame,
            "time_s": self.time_s,
            "scene": self.scene_name,
            "action": {"class": self.candidate_class, "objects": list(self.action)},
            "rules_fired": {name: count for name, count in self.fired},
            "rules_silent": list(self.silent),
            "rounds_to_fixed_point": self.rounds,
            "candidates": [
                {"node": c.node, "class": c.of_class, "rule": c.rule, "source": c.source, "round": c.round,
                 "because": list(c.because)}
                for c in self.candidates
            ],
            "inferred": list(self.inferred),
            "constraints": [
                {"kind": c.kind, "index": c.index, "terms": c.terms, "rhs": c.rhs, "active": c.active,
                 "residual_observed": c.residual_observed, "residual_solution": c.residual_solution}
                for c in self.constraints
            ],
            "unknown_vocabulary": list(self.unknown_vocabulary),
            "fusion": self.fusion,
        }

    def to_markdown(self) -> str:
        """A Markdown section for the reports."""
        t = f", t = {self.time_s:g} s" if self.time_s is not None else ""
        lines = [f"### Frame {self.frame}{t}: `{self.scene_name}`", ""]
        act = ", ".join(f"`{a}`" for a in self.action) or "none"
        lines += [f"**Action set A** ({self.candidate_class}): {act}", ""]
        if self.fusion:
            f = self.fusion
            lines += [
                f"**Fusion**: {f['matches']} correspondences, {len(f['label_conflicts'])} label conflicts, "
                f"objective {f['objective_initial']:.6g} -> {f['objective_final']:.6g} in {f['rounds']} rounds "
                f"({f['initialization']} start)",
                "",
            ]
            for c in f["label_conflicts"]:
                lines.append(f"- conflict: A `{c['label_a']}` vs B `{c['label_b']}` -> kept `{c['fused_label']}`")
            if f["label_conflicts"]:
                lines.append("")
        lines += ["**Reasoning trace R**", "", "| rule | new facts |", "|---|---|"]
        lines += [f"| `{name}` | {count} |" for name, count in self.fired]
        lines += [f"| `{name}` | 0 |" for name in self.silent]
        lines += ["", f"Fixed point after {self.rounds} rounds."]
        if self.unknown_vocabulary:
            lines.append(f"Rules name classes/relations absent from the scene: {', '.join(self.unknown_vocabulary)}.")
        lines.append("")
        for c in self.candidates:
            src = f" [{c.source}]" if c.source else ""
            lines.append(f"- `{c.node}` is {c.of_class}: rule `{c.rule}`{src} because {', '.join(c.because)}")
        others = [f for f in self.inferred if not f.startswith(self.candidate_class + "(")]
        if others:
            lines.append(f"- other inferred facts: {', '.join(others)}")
        if self.constraints:
            lines += ["", "**Active constraints**", "", "| kind | # | terms | rhs | residual at x_hat | residual at x |",
                      "|---|---|---|---|---|---|"]
            for c in self.constraints:
                rs = "" if c.residual_solution is None else f"{c.residual_solution:.3g}"
                ro = "" if c.residual_observed is None else f"{c.residual_observed:.3g}"
                rhs = f"norm {c.rhs:.6g}" if c.kind == "anchor" and "pinned" in c.terms else f"{c.rhs:.6g}"
                lines.append(f"| {c.kind} | {c.index} | {c.terms} | {rhs} | {ro} | {rs} |")
        return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class ReasoningTrace:
    """The explainability map over a sequence of frames."""

    frames: tuple[FrameExplanation, ...]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready data: ``{"frames": [...]}``."""
        return {"frames": [f.to_dict() for f in self.frames]}

    def to_markdown(self) -> str:
        """All frames as Markdown, with a summary of how the action set changed."""
        lines = ["## Explainability map E: S -> (A, R)", "", "| frame | action set A | rules fired |", "|---|---|---|"]
        for f in self.frames:
            fired = ", ".join(f"{n} x{c}" for n, c in f.fired) or "none"
            lines.append(f"| {f.frame} | {', '.join(f.action) or '-'} | {fired} |")
        return "\n".join(lines) + "\n\n" + "\n".join(f.to_markdown() for f in self.frames)


def _edge_name(scene: Scene, e: int) -> str:
    s, t = scene.edges[e]
    return f"{scene.node_ids[s]}-{scene.relations[e]}->{scene.node_ids[t]}"


def _constraints(scene: Scene, x: np.ndarray | None) -> list[ConstraintStatus]:
    C = sp.csr_array(scene.C)
    r_obs = C @ scene.x_hat - scene.tau
    r_sol = None if x is None else C @ x - scene.tau
    out = []
    for k in range(C.shape[0]):
        lo, hi = C.indptr[k], C.indptr[k + 1]
        terms = " ".join(f"{'+' if v > 0 else '-'}{'' if abs(v) == 1 else f'{abs(v):g} '}x[{_edge_name(scene, e)}]"
                         for e, v in zip(C.indices[lo:hi], C.data[lo:hi]))
        out.append(ConstraintStatus("cycle", k, terms, float(scene.tau[k]), float(abs(r_obs[k])),
                                    None if r_sol is None else float(abs(r_sol[k]))))
    A, a = scene.anchors
    A = sp.csr_array(A)
    d = scene.state_dim
    pinned: dict[int, list[int]] = {}
    for k in range(A.shape[0]):
        lo, hi = A.indptr[k], A.indptr[k + 1]
        if hi - lo == 1 and A.data[lo] == 1.0:
            # The usual anchor f_i[c] = a_k: summarized per node below, one row per pinned node.
            pinned.setdefault(int(A.indices[lo]) // d, []).append(k)
            continue
        terms = " ".join(f"{v:+g} f[{scene.node_ids[c // d]}][{c % d}]" for c, v in zip(A.indices[lo:hi], A.data[lo:hi]))
        out.append(ConstraintStatus("anchor", k, terms, float(a[k]), None, None))
    for node, rows in sorted(pinned.items()):
        coords = sorted(int(A.indices[A.indptr[k]]) % d for k in rows)
        what = "all coordinates" if coords == list(range(d)) else f"coordinates {coords}"
        out.append(ConstraintStatus("anchor", rows[0], f"f[{scene.node_ids[node]}] pinned ({what})",
                                    float(np.linalg.norm(a[rows])), None, None))
    return out


def _fusion_summary(f: FusionResult) -> dict[str, Any]:
    return {
        "matches": int(f.matches.shape[0]),
        "label_conflicts": [
            {"index_a": c.index_a, "index_b": c.index_b, "label_a": c.label_a, "label_b": c.label_b,
             "fused_label": c.fused_label}
            for c in f.label_conflicts
        ],
        "objective_initial": float(f.objective_history[0]),
        "objective_final": float(f.objective),
        "rounds": f.n_iter,
        "converged": f.converged,
        "initialization": f.initialization,
        "rotation": f.rotation.tolist(),
        "translation": f.translation.tolist(),
        "scale": f.scale,
    }


def explain(
    observed: ObservedScene | tuple[Scene, InferenceSet],
    *,
    frame: int = 0,
    time_s: float | None = None,
    candidate_class: str = "CandidateForPickUp",
    x: np.ndarray | None = None,
    fusion: FusionResult | None = None,
) -> FrameExplanation:
    """``E(S) = (A, R)`` for one frame: ``observed`` is an ObservedScene or ``(scene, inferences)``.

    ``frame`` and ``time_s`` label the frame; ``candidate_class`` defines the action set.
    ``x`` is an edge signal from a solved layer (e.g. the CPL projection) whose constraint
    residuals are reported beside those of the observed ``x_hat``; ``fusion`` adds the fusion's
    outcome to the trace.
    """
    if isinstance(observed, ObservedScene):
        scene, inf = observed.scene, observed.inferences
    elif isinstance(observed, tuple) and len(observed) == 2 and isinstance(observed[1], InferenceSet):
        scene, inf = observed
    else:
        raise InvalidValueError(
            f"observed: expected an ObservedScene or a (Scene, InferenceSet) pair, got {type(observed).__name__}",
            field="observed",
        )
    if x is not None:
        x = np.asarray(x, dtype=float)
        if x.shape != (scene.n_edges,):
            raise ShapeError(f"x: expected shape ({scene.n_edges},) (one value per edge), got {x.shape}", field="x")
        if not np.all(np.isfinite(x)):
            raise InvalidValueError("x: expected finite values, found NaN or inf", field="x")
    counts = inf.fired()
    fired = tuple((n, c) for n, c in counts.items() if c > 0)
    silent = tuple(n for n, c in counts.items() if c == 0)
    candidates = tuple(
        CandidateReason(i.fact[1], i.fact[0], i.rule, i.source, i.round,
                        tuple(f"{s[0]}({', '.join(s[1:])})" for s in i.support))
        for i in inf.inferences
        if len(i.fact) == 2 and i.fact[0] == candidate_class
    )
    inferred = tuple(sorted(f"{f[0]}({', '.join(f[1:])})" for f in inf.facts()))
    return FrameExplanation(
        frame=int(frame), time_s=None if time_s is None else float(time_s), scene_name=scene.name,
        candidate_class=candidate_class, action=inf.members(candidate_class), fired=fired, silent=silent,
        candidates=candidates, inferred=inferred, constraints=tuple(_constraints(scene, x)),
        unknown_vocabulary=inf.unknown, rounds=inf.rounds,
        fusion=None if fusion is None else _fusion_summary(fusion),
    )


def explain_frames(
    frames: Sequence[ObservedScene],
    *,
    times_s: Sequence[float] | None = None,
    candidate_class: str = "CandidateForPickUp",
    fusions: Sequence[FusionResult | None] | None = None,
) -> ReasoningTrace:
    """The explainability map over a sequence of observed ``frames``, with ``times_s`` and the
    ``fusions`` that produced them (optional, one per frame) and ``candidate_class`` as in :func:`explain`."""
    n = len(frames)
    if times_s is not None and len(times_s) != n:
        raise ShapeError(f"times_s: expected {n} times (one per frame), got {len(times_s)}", field="times_s")
    if fusions is not None and len(fusions) != n:
        raise ShapeError(f"fusions: expected {n} entries (one per frame, None allowed), got {len(fusions)}",
                         field="fusions")
    return ReasoningTrace(tuple(
        explain(f, frame=k, time_s=None if times_s is None else times_s[k], candidate_class=candidate_class,
                fusion=None if fusions is None else fusions[k])
        for k, f in enumerate(frames)
    ))
