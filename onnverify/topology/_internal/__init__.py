"""Private helpers of :mod:`onnverify.topology` (input validation, exact matchers)."""
