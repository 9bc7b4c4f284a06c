"""Test-wide configuration: hypothesis profiles and the rule that CI never skips a backend.

``CI=true`` loads the ``ci`` hypothesis profile (derandomized, no deadline) so that a CI run is
deterministic; locally the ``dev`` profile is used unless ``HYPOTHESIS_PROFILE`` names another.
"""

from __future__ import annotations

import os

import matplotlib
import pytest
from hypothesis import HealthCheck, settings

matplotlib.use("Agg")

settings.register_profile(
    "ci",
    derandomize=True,
    database=None,  # a local example database would change which inputs a CI run replays
    deadline=None,
    max_examples=25,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.register_profile(
    "dev",
    deadline=None,
    max_examples=40,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("thorough", deadline=None, max_examples=500)
settings.load_profile(
    "ci" if os.environ.get("CI") == "true" else os.environ.get("HYPOTHESIS_PROFILE", "dev")
)

_IN_CI = os.environ.get("CI") == "true"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """In CI a skipped backend test is a failure: a green run must have tested every backend."""
    outcome = yield
    report = outcome.get_result()
    if _IN_CI and report.skipped and item.get_closest_marker("backend") is not None:
        report.outcome = "failed"
        reason = report.longrepr[-1] if isinstance(report.longrepr, tuple) else report.longrepr
        report.longrepr = f"backend test skipped in CI (every backend must be installed): {reason}"
