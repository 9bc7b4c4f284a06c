"""The package structure a reader can rely on (issue 15).

* No public module is shadowed by an attribute of its package: ``import certificates.certification
  as m`` binds the module, and ``certificates.certify`` stays the function.
* The layers import downwards only: ``solvers`` (QPs) <- ``onnverify`` (the model and the ONN
  layers) <- ``certificates`` (claims and reports), as in the architecture's flow (a Program
  reduces to a ``solvers.QP``; a certificate checks a claim on an ``onnverify`` input). The one
  exception is the CLI (``onnverify.cli``, ``onnverify.__main__``, ``onnverify._cli``), a thin
  layer over all three that may import ``certificates``.

The import checks are static (``ast``, every ``import`` statement, those inside functions
included), so a lazy import cannot hide a crossing.
"""

from __future__ import annotations

import ast
import importlib
import pkgutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("solvers", "onnverify", "certificates")
#: modules of ``onnverify`` that may import ``certificates``: the command line
CLI = ("onnverify.cli", "onnverify.__main__", "onnverify._cli")
#: optional dependencies whose absence makes a module unimportable (checked where installed)
OPTIONAL = ("torch", "jax", "jaxlib")
#: modules whose import costs seconds (PyTorch, JAX): their package is read statically instead
HEAVY = ("onnverify.layers.torch", "onnverify.layers.jax")


def _public_submodules(package: str) -> list[str]:
    root = importlib.import_module(package)
    names = []
    for info in pkgutil.walk_packages(root.__path__, f"{package}.", onerror=lambda name: None):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute dotted name) of every module ``path`` imports, relative imports resolved."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            found.append((node.lineno, target))
        elif (isinstance(node, ast.Call) and isinstance(node.func, (ast.Attribute, ast.Name))
              and getattr(node.func, "attr", getattr(node.func, "id", None)) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            found.append((node.lineno, node.args[0].value))
    return found


def _files(package: str) -> list[Path]:
    return sorted(p for p in (ROOT / package).rglob("*.py") if "__pycache__" not in p.parts)


def _crossings(package: str, forbidden: tuple[str, ...], allowed_in: tuple[str, ...] = ()) -> list[str]:
    bad = []
    for path in _files(package):
        module = _module_name(path)
        if any(module == a or module.startswith(a + ".") for a in allowed_in):
            continue
        for line, target in _imports(path):
            if any(target == f or target.startswith(f + ".") for f in forbidden):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {target}")
    return bad


def _bound_at_top_level(init: Path, leaf: str) -> list[int]:
    """Lines of ``init`` that bind ``leaf`` at module level to something other than the submodule."""
    lines = []
    for node in ast.parse(init.read_text(encoding="utf-8")).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) and node.name == leaf:
            lines.append(node.lineno)
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            if any(isinstance(t, ast.Name) and t.id == leaf for t in targets):
                lines.append(node.lineno)
        elif isinstance(node, ast.ImportFrom):
            # ``from <this package> import leaf`` binds the submodule itself
            if any((a.asname or a.name) == leaf for a in node.names) and not (
                    node.level == 1 and node.module is None or node.module == _module_name(init)):
                lines.append(node.lineno)
        elif isinstance(node, ast.Import):
            if any(a.asname == leaf for a in node.names):
                lines.append(node.lineno)
    return lines


@pytest.mark.parametrize("package", PACKAGES)
def test_no_public_module_is_shadowed_by_its_package(package):
    shadowed = []
    for name in _public_submodules(package):
        parent, _, leaf = name.rpartition(".")
        if name in HEAVY:
            init = ROOT / Path(*parent.split(".")) / "__init__.py"
            shadowed += [f"{init.relative_to(ROOT)}:{line} binds {leaf}, shadowing the module {name}"
                         for line in _bound_at_top_level(init, leaf)]
            continue
        try:
            module = importlib.import_module(name)
        except ImportError as err:
            if getattr(err, "name", None) in OPTIONAL or str(getattr(err, "name", "")).split(".")[0] in OPTIONAL:
                continue
            raise
        value = getattr(importlib.import_module(parent), leaf, None)
        if value is not module:
            shadowed.append(f"{parent}.{leaf} is {type(value).__name__} {value!r:.60}, not the module {name}")
    assert not shadowed, "\n".join(shadowed)


def test_solvers_imports_neither_onnverify_nor_certificates():
    bad = _crossings("solvers", ("onnverify", "certificates"))
    assert not bad, "\n".join(bad)


def test_onnverify_imports_certificates_only_in_the_cli():
    bad = _crossings("onnverify", ("certificates",), allowed_in=CLI)
    assert not bad, "\n".join(bad)


def test_the_checks_see_lazy_and_relative_imports(tmp_path, monkeypatch):
    # The static reader must catch an import inside a function and a relative one, or the tests
    # above would pass vacuously.
    pkg = tmp_path / "solvers" / "sub"
    pkg.mkdir(parents=True)
    (tmp_path / "solvers" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("from ..other import thing\n")
    (pkg / "lazy.py").write_text("def f():\n    from onnverify.campaign import map_tasks\n"
                                 "    import importlib\n    importlib.import_module('certificates.core')\n")
    monkeypatch.setitem(globals(), "ROOT", tmp_path)
    assert _imports(pkg / "__init__.py") == [(1, "solvers.other")]
    assert [t for _, t in _imports(pkg / "lazy.py")] == ["onnverify.campaign", "importlib", "certificates.core"]
    assert len(_crossings("solvers", ("onnverify", "certificates"))) == 2
    (pkg / "__init__.py").write_text("from solvers.sub.lazy import lazy\nfrom solvers.sub import other\n"
                                     "def other2(): ...\n")
    assert _bound_at_top_level(pkg / "__init__.py", "lazy") == [1]
    assert _bound_at_top_level(pkg / "__init__.py", "other") == []
    assert _bound_at_top_level(pkg / "__init__.py", "other2") == [3]


#: Imports of another package's private modules that remain (importer -> imported), each one a
#: helper shared inside this distribution; a new crossing fails below until it is exposed
#: publicly or moved to the lower layer. ``onnverify.ortsf._internal`` is no longer on it.
KNOWN_PRIVATE_CROSSINGS = {
    ("onnverify.campaign", "solvers._internal.executor"),  # the engine moved down from here
    ("onnverify._cli.backends", "solvers._internal.plugins"),
    ("onnverify._cli.certificate_common", "certificates._internal.display"),
    ("onnverify._cli.certify", "certificates._internal.tasks"),
    ("certificates._internal.display", "onnverify._internal.markdown"),
    ("certificates.report", "onnverify._internal.markdown"),
    ("certificates.certification", "onnverify._internal.budget"),
    ("certificates.catalog.onn_connection", "onnverify._internal.program_connection"),
}


def test_private_modules_of_another_package_are_imported_only_where_listed():
    found = set()
    for package in PACKAGES:
        for path in _files(package):
            for _, target in _imports(path):
                parts = target.split(".")
                if parts[0] in PACKAGES and parts[0] != package and any(p.startswith("_") for p in parts[1:]):
                    found.add((_module_name(path), target))
    assert found <= KNOWN_PRIVATE_CROSSINGS, sorted(found - KNOWN_PRIVATE_CROSSINGS)
    assert not any(target.startswith("onnverify.ortsf._internal") for _, target in found)
