"""The reliability corpus (issue 14)."""
