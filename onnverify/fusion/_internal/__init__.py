"""Private helpers of :mod:`onnverify.fusion` (no stable API)."""
