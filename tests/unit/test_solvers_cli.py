"""The ``onnverify backends`` subcommand and the compare_backends example."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import pytest

import solvers

ROOT = Path(__file__).resolve().parents[2]


def test_backends_command_prints_every_backend(capsys):
    from onnverify._cli import backends

    assert backends.run(argparse.Namespace()) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:2] == ["backend", "installed"]
    names = [line.split()[0] for line in lines[2:]]
    assert names == solvers.all_backends()
    direct = next(line for line in lines if line.startswith("direct "))
    assert direct.split()[1:3] == ["yes", "no"]  # installed, no inequalities


@pytest.mark.backend("osqp")
def test_compare_backends_example_runs_every_backend(capsys):
    spec = importlib.util.spec_from_file_location("compare_backends",
                                                  ROOT / "examples" / "compare_backends.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--n", "60"]) == 0
    out = capsys.readouterr().out
    for name in solvers.available_backends():
        assert f"\n{name} " in out
    assert "0 backend(s) did not reach OPTIMAL" in out
