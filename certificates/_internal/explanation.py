"""The explainability trace of a report (``onnverify.explain``: ``E(S) = (A, R)``) as blocks
that both the Markdown and the HTML renderer draw: a title, and either a table or text.

A trace is ``ReasoningTrace.to_dict()`` (``{"frames": [...]}``), one
``FrameExplanation.to_dict()``, or any other mapping (drawn generically: lists of records as
tables, everything else as JSON).
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

__all__ = ["explanation_blocks"]


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else str(value)
    if isinstance(value, (list, tuple)):
        return ", ".join(_cell(v) for v in value)
    if isinstance(value, Mapping):
        return json.dumps(value, default=str)
    return str(value)


def _block(title: str, *, columns: list[str] | None = None, rows: list[list[str]] | None = None,
           text: str | None = None) -> dict[str, Any]:
    return {"title": title, "columns": columns, "rows": rows, "text": text}


def _frame_blocks(frame: Mapping[str, Any]) -> list[dict[str, Any]]:
    when = f", t = {frame['time_s']:g} s" if isinstance(frame.get("time_s"), (int, float)) else ""
    action = frame.get("action") or {}
    objects = ", ".join(map(str, action.get("objects", []))) or "none"
    head = f"Frame {frame.get('frame', 0)}{when}: {frame.get('scene', '')}"
    text = f"Action set A ({action.get('class', '')}): {objects}. "
    text += f"Fixed point after {frame.get('rounds_to_fixed_point', '?')} rounds."
    if frame.get("unknown_vocabulary"):
        text += " Rules name classes/relations absent from the scene: " + _cell(frame["unknown_vocabulary"]) + "."
    blocks = [_block(head, text=text)]
    rules = [[str(name), _cell(count)] for name, count in (frame.get("rules_fired") or {}).items()]
    rules += [[str(name), "0"] for name in frame.get("rules_silent") or []]
    if rules:
        blocks.append(_block("Reasoning trace R: rules", columns=["rule", "new facts"], rows=rules))
    candidates = frame.get("candidates") or []
    if candidates:
        columns = ["node", "class", "rule", "source", "round", "because"]
        blocks.append(_block("Why each object is in A", columns=columns,
                             rows=[[_cell(c.get(k)) for k in columns] for c in candidates]))
    constraints = frame.get("constraints") or []
    if constraints:
        columns = ["kind", "index", "terms", "rhs", "residual_observed", "residual_solution"]
        blocks.append(_block("Constraints of the layer (all equalities, all active)", columns=columns,
                             rows=[[_cell(c.get(k)) for k in columns] for c in constraints]))
    if frame.get("inferred"):
        blocks.append(_block("Inferred facts", text=_cell(frame["inferred"])))
    if frame.get("fusion"):
        blocks.append(_block("Fusion", text=json.dumps(frame["fusion"], indent=1, default=str)))
    return blocks


def explanation_blocks(explanation: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The trace as a list of ``{"title", "columns", "rows", "text"}`` blocks (empty for ``None``)."""
    if explanation is None:
        return []
    if isinstance(explanation.get("frames"), list):
        return [block for frame in explanation["frames"] if isinstance(frame, Mapping) for block in _frame_blocks(frame)]
    if "rules_fired" in explanation:
        return _frame_blocks(explanation)
    blocks = []
    for key, value in explanation.items():
        if isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
            columns = list(dict.fromkeys(str(k) for row in value for k in row))
            blocks.append(_block(str(key), columns=columns, rows=[[_cell(row.get(c)) for c in columns] for row in value]))
        else:
            blocks.append(_block(str(key), text=value if isinstance(value, str) else json.dumps(value, indent=1, default=str)))
    return blocks
