"""Per-problem cache of backend-ready data (``QP`` is immutable, so this is always valid).

A backend's conversion of a QP to its native form (the two-sided stack, ``triu(P)``,
casadi matrices) is computed once per QP object and reused by later solves of that
object, e.g. in comparisons and benchmarks. Entries die with the QP (weak keys).
"""

from __future__ import annotations

import threading
import weakref
from typing import Any, Callable, TypeVar

__all__ = ["derived", "forget"]

T = TypeVar("T")
_CACHE: "weakref.WeakKeyDictionary[Any, dict[str, Any]]" = weakref.WeakKeyDictionary()
_LOCK = threading.Lock()


def derived(qp: Any, key: str, build: Callable[[], T]) -> T:
    """``build()`` for ``(qp, key)``, computed on first use and cached while ``qp`` lives.

    Thread-safe; two threads may both build the same entry (the first one stored wins),
    which is harmless since the data are immutable functions of ``qp``.
    """
    with _LOCK:
        entry = _CACHE.setdefault(qp, {})
        if key in entry:
            return entry[key]
    value = build()
    with _LOCK:
        return entry.setdefault(key, value)


def forget(qp: Any) -> None:
    """Drop every cached entry of ``qp``, so that the next solve converts it again (a timed
    comparison run starts from the problem, as a user's first solve does)."""
    with _LOCK:
        _CACHE.pop(qp, None)
