"""Private helpers of onnverify; nothing here is public API."""
