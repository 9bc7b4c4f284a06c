"""A memory budget checked before large allocations, so a too-large input is a named error and
not a MemoryError (or the kernel's OOM killer) minutes later.

The budget is ``ONNVERIFY_MAX_MEMORY_GB`` (the CLI's ``--max-memory-gb`` sets it) or, by default,
half of the machine's physical memory.
"""

from __future__ import annotations

import os

from onnverify.errors import OverBudgetError

__all__ = ["check_memory", "format_bytes", "memory_budget_bytes"]

_ENV = "ONNVERIFY_MAX_MEMORY_GB"


def memory_budget_bytes() -> float:
    """The budget in bytes (see the module docstring)."""
    value = os.environ.get(_ENV)
    if value:
        try:
            gb = float(value)
        except ValueError:
            raise OverBudgetError(f"{_ENV}={value!r}: expected a number of GB", field=_ENV) from None
        if not gb > 0:
            raise OverBudgetError(f"{_ENV}={value!r}: expected a positive number of GB", field=_ENV)
        return gb * 2**30
    try:
        return 0.5 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # not POSIX: a fixed 8 GiB
        return 8.0 * 2**30


def check_memory(needed_bytes: float, *, field: str, what: str) -> None:
    """Raise :class:`OverBudgetError` naming ``field`` when ``needed_bytes`` exceeds the budget."""
    budget = memory_budget_bytes()
    if needed_bytes > budget:
        raise OverBudgetError(
            f"{field}: {what} needs about {format_bytes(needed_bytes)}, over the memory budget of "
            f"{format_bytes(budget)} (set {_ENV} or --max-memory-gb to change it)",
            field=field,
        )


def format_bytes(n: float) -> str:
    """``n`` bytes in the largest binary unit that keeps it >= 1 (``"74.5 GiB"``, ``"12.0 MiB"``)."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n:.0f} B"
