"""Private helpers of :mod:`solvers`; nothing here is public API."""
