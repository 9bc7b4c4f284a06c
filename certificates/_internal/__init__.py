"""Private helpers of :mod:`certificates` (no public API here)."""
