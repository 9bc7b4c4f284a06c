"""``onnverify bench`` end to end on a small sweep, and its bad-input messages."""

from __future__ import annotations

import csv
import importlib.util
import re
import socket

import pytest

from onnverify import benchsets
from onnverify._cli import bench as bench_cli
from onnverify.benchsets import generate_scene
from onnverify.cli import main
from solvers.comparison import Comparison

REQUIRED_COLUMNS = ("problem", "program", "edges", "backend", "tolerance", "status",
                    "native_status", "setup_time_s", "solve_time_s", "primal_residual",
                    "dual_residual", "error_vs_reference")


def test_cli_lists_match_the_library():
    assert bench_cli.PROGRAMS == benchsets.PROGRAMS
    assert bench_cli.DEFAULT_PROGRAMS == benchsets.DEFAULT_PROGRAMS
    assert bench_cli.GRAPH_KINDS == benchsets.GRAPH_KINDS


@pytest.mark.backend("osqp")
def test_bench_writes_csv_markdown_and_a_self_contained_html(tmp_path, capsys):
    scene_file = generate_scene("grid", 30, seed=2).to_file(tmp_path / "my_scene.json")
    out = tmp_path / "report"
    code = main(["bench", "--programs", "cpl", "penalty", "--sizes", "20", "60",
                 "--graphs", "geometric,scale_free", "--scenes", str(scene_file),
                 "--backends", "direct", "osqp", "structured", "--tolerance", "default", "high",
                 "--repeats", "1", "--workers", "1", "--report", str(out)])
    assert code == 0
    stdout = capsys.readouterr().out
    assert "| default | structured |" in stdout

    with (out / "results.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert set(REQUIRED_COLUMNS) <= set(rows[0])
    problems = {r["problem"] for r in rows}
    # 2 programs x (2 sizes x 2 graphs + 1 file), each x 3 backends x 2 tiers.
    assert len(problems) == 10 and len(rows) == 10 * 3 * 2
    assert {"cpl/my_scene", "penalty/my_scene", "cpl/scale_free-60"} <= problems
    structured = [r for r in rows if r["backend"] == "structured"]
    assert all(r["status"] == "optimal" for r in structured)
    assert all(r["status"] == "unsupported" for r in rows
               if r["program"] == "penalty" and r["backend"] != "structured")

    # The CSV round-trips into the same statistics.
    back = Comparison.from_csv(out / "results.csv")
    assert len(back.runs) == len(rows)
    assert {s.backend for s in back.summary()} == {"direct", "osqp", "structured"}

    summary = (out / "summary.md").read_text()
    assert "onnverify bench --programs cpl penalty --sizes 20 60" in summary
    assert "## By program and size" in summary and "| penalty | 1e1 | structured |" in summary

    html = (out / "bench.html").read_text()
    assert html.count("data:image/png;base64,") == 4  # profile + size plot per tier
    assert not re.search(r"(src|href)=\"https?://", html)
    assert "Content-Security-Policy" in html


def _closed_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--backends", "osqpp"], r"backend='osqpp' is not a known backend; did you mean 'osqp'"),
        (["--backends", "structurd"], r"did you mean 'structured'"),
        (["--tolerance", "medium"], r"tolerance='medium': expected one of \['default', 'high', 'low'\]"),
        (["--programs", "cpll"], r"programs='cpll'.*did you mean 'cpl'"),
        (["--graphs", "torus"], r"graphs='torus'"),
        (["--sizes", "abc"], r"--sizes: expected edge counts such as 100 or 1e4, got 'abc'"),
        (["--sizes", "5"], r"edges=5: expected an integer number of edges"),
        (["--scheduler", "localhost:8786"], r"scheduler='localhost:8786': expected an address 'tcp://HOST:PORT'"),
    ],
)
def test_bad_input_is_a_clean_error(tmp_path, capsys, argv, match):
    code = main(["bench", "--programs", "cpl", "--sizes", "20", "--repeats", "1",
                 "--report", str(tmp_path / "r"), *argv])
    assert code == 2
    assert re.search(match, capsys.readouterr().err)


def test_bad_scene_file_names_file_and_field(tmp_path, capsys):
    path = tmp_path / "bad_scene.json"
    path.write_text('{"nodes": [{"id": "a", "state": [1, "x"]}], "edges": []}')
    code = main(["bench", "--no-generated", "--scenes", str(path), "--programs", "cpl",
                 "--report", str(tmp_path / "r")])
    assert code == 2
    err = capsys.readouterr().err
    assert "bad_scene.json" in err and "nodes[0].state" in err


def test_unreachable_scheduler_fails_within_the_timeout(tmp_path, capsys):
    address = f"tcp://127.0.0.1:{_closed_port()}"
    code = main(["bench", "--programs", "cpl", "--sizes", "20", "--backends", "direct",
                 "--scheduler", address, "--connect-timeout-s", "1", "--report", str(tmp_path / "r")])
    assert code == 2
    assert f"scheduler='{address}': could not connect within 1 s" in capsys.readouterr().err


def test_backend_not_installed_gives_the_pip_command(tmp_path, capsys, monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "proxsuite" else real(name, *a))
    code = main(["bench", "--programs", "cpl", "--sizes", "20", "--backends", "proxsuite",
                 "--report", str(tmp_path / "r")])
    assert code == 2
    assert "pip install proxsuite" in capsys.readouterr().err
