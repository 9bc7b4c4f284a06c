"""The HTML report in headless Chromium: no console message (so no script error, no blocked
resource), and a screenshot that is not blank. Fails, never skips, when Chromium is missing."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from certificates import Assumption, Certificate, Quantity, Rigor, SolveRecord, Verdict
from certificates.certification import CertificateSet
from certificates.report import write_report

pytestmark = pytest.mark.browser

HOSTILE = '<script>console.error("escaped?")</script><img src=x onerror=alert(1)>'
_BROWSERS = ("chromium", "chromium-browser", "google-chrome")
_CONSOLE = re.compile(r":CONSOLE(?::\d+|\(\d+\))?\]")


def _browser() -> str:
    for name in _BROWSERS:
        path = shutil.which(name)
        if path:
            return path
    pytest.fail(f"headless Chromium not found (tried {', '.join(_BROWSERS)}); install it: apt-get install -y chromium")


def _open(page: Path, tmp_path: Path) -> tuple[list[str], np.ndarray]:
    """Load ``page`` in headless Chromium; return its console lines and the screenshot pixels."""
    shot = tmp_path / f"{page.stem}.png"
    cmd = [
        _browser(),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-quic",
        "--no-first-run",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp_path / ('profile-' + page.stem)}",
        "--enable-logging=stderr",
        "--v=0",
        f"--screenshot={shot}",
        "--window-size=1200,2000",
        page.resolve().as_uri(),
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert shot.exists(), f"no screenshot written; stderr: {done.stderr[-2000:]}"
    import matplotlib.image

    console = [line for line in done.stderr.splitlines() if _CONSOLE.search(line)]
    return console, matplotlib.image.imread(shot)


def _report_set() -> CertificateSet:
    plots = [
        {"type": "convergence", "errors": [0.6**k for k in range(25)], "claimed_rate": 0.8, "measured_rate": 0.6,
         "title": "convergence " + HOSTILE},
        {"type": "bode", "omega_rad_s": [10 ** (k / 20) for k in range(-40, 40)],
         "mag_db": [20 - k / 2 for k in range(-40, 40)], "phase_deg": [-100 - k for k in range(-40, 40)],
         "crossovers_rad_s": [10.0]},
        {"type": "diagrams", "panels": [{"title": "before", "dims": {"0": [[0, 1], [0, "inf"]], "1": [[0.2, 0.9]]}},
                                        {"title": "after", "dims": {"0": [[0, 1.1]]}}]},
    ]
    certs = []
    for index, verdict in enumerate(Verdict):
        certs.append(Certificate(
            claim=f"T{index}.{verdict.value.lower()}" + (HOSTILE if index == 0 else ""),
            source="thm:toy",
            statement="statement " + HOSTILE,
            reading="reading " + HOSTILE,
            verdict=verdict,
            rigor=Rigor.EXACT if verdict is Verdict.REFUTED else Rigor.NUMERICAL,
            bound=1.0,
            measured=0.5,
            units="s",
            slack=0.5,
            reason="reason " + HOSTILE,
            assumptions=(Assumption("a", "a " + HOSTILE, verdict is not Verdict.ASSUMPTIONS_UNMET, HOSTILE),),
            quantities=(Quantity("q" + HOSTILE, 0.5, "s"),),
            solutions=(SolveRecord("qp", "osqp", "OPTIMAL", "solved", True, {"primal": 1e-9}),),
            input={"kind": "number", "data": {"x": 0.5, "label": HOSTILE}},
            counterexample={"kind": "number", "data": {"label": HOSTILE}} if verdict is Verdict.REFUTED else None,
            artifacts={"plots": plots if index == 0 else []},
        ))
    return CertificateSet(certificates=tuple(certs), provenance={"scene_file": "s.json", "scene_name": HOSTILE},
                          explanation={"rules": [{"rule": HOSTILE, "fired": True}]})


def test_report_html_opens_without_console_errors_and_is_not_blank(tmp_path):
    paths = write_report(_report_set(), tmp_path / "report")
    console, pixels = _open(paths["html"], tmp_path)
    assert console == [], "console messages:\n" + "\n".join(console)
    assert pixels.ndim == 3 and pixels.shape[0] >= 1000 and pixels.shape[1] >= 1000
    rgb = pixels[..., :3]
    assert float(rgb.std()) > 0.05  # text, badges and plots, not a blank page
    # The verdict colours are on the page: some strongly green and some strongly red pixels.
    red = (rgb[..., 0] > 0.6) & (rgb[..., 1] < 0.3) & (rgb[..., 2] < 0.3)
    green = (rgb[..., 1] > 0.35) & (rgb[..., 0] < 0.2) & (rgb[..., 2] < 0.3)
    assert red.sum() > 50 and green.sum() > 50


def test_the_console_check_does_detect_errors(tmp_path):
    # A control page with a script error (and no CSP): the same check must see it.
    page = tmp_path / "control.html"
    page.write_text("<!DOCTYPE html><html><body><p>control</p><script>undefinedFunction();</script></body></html>")
    console, pixels = _open(page, tmp_path)
    assert any("undefinedFunction" in line for line in console), console
    assert pixels.shape[0] > 0
