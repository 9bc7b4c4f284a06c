"""Private helpers of :mod:`onnverify.ortsf` (polynomial algebra on the imaginary axis)."""
