"""The documentation site's structure, checked without building it (CI builds it with
``mkdocs build --strict``): the README's links resolve, mkdocs.yml's nav lists every page and
only existing ones, the API reference lists every public module, and the file-format page
includes every shipped JSON Schema."""

from __future__ import annotations

import importlib.util
import json
import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
LINK = re.compile(r"\]\(([^)\s]+)\)")


def _relative_links(text: str) -> list[str]:
    """Targets of the Markdown links of ``text`` that point into the repository (no scheme, no
    bare anchor), without their anchors; links inside fenced code are skipped."""
    text = re.sub(r"^(`{3,}).*?^\1", "", text, flags=re.M | re.S)
    out = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z]+:", target) or target.startswith("#"):
            continue
        out.append(target.split("#", 1)[0])
    return out


def _nav_files(nav) -> list[str]:
    files = []
    for entry in nav:
        value = next(iter(entry.values())) if isinstance(entry, dict) else entry
        files += _nav_files(value) if isinstance(value, list) else [value]
    return files


def _gen_api():
    spec = importlib.util.spec_from_file_location("_gen_api", DOCS / "_gen_api.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_link_of_the_readme_resolves_and_each_guide_is_linked():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    links = _relative_links(readme)
    missing = [t for t in links if not (ROOT / t).exists()]
    assert not missing, f"README.md links to missing files: {missing}"
    guides = sorted(p.relative_to(ROOT).as_posix() for p in (DOCS / "guides").glob("*.md"))
    assert len(guides) == 4, guides
    assert set(guides) <= set(links), f"README.md does not link every guide: {sorted(set(guides) - set(links))}"
    for page in ("docs/findings.md", "docs/formats.md", "docs/benchmarks.md", "docs/getting-started.md"):
        assert page in links, f"README.md does not link {page}"


def test_the_readme_is_short_and_keeps_its_quickstart_blocks():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines; the rest belongs in docs/"
    for marker in ("<!-- quickstart:main -->", "<!-- quickstart:test -->"):
        i = lines.index(marker)  # .ci/run reads the test command from the block after its marker
        assert lines[i + 1] == "```bash" and lines[i + 3] == "```", marker
        assert lines[i + 2].startswith("python3 -m venv .venv && . .venv/bin/activate && pip install ")


def test_the_nav_lists_every_page_and_only_existing_ones():
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text(encoding="utf-8"))
    nav = _nav_files(config["nav"])
    pages = sorted(p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md"))
    assert sorted(set(nav) - set(pages)) == [], "mkdocs.yml nav names pages that do not exist"
    assert sorted(set(pages) - set(nav)) == [], "pages of docs/ missing from mkdocs.yml nav"
    assert len(nav) == len(set(nav)), "a page is listed twice in the nav"


def test_links_between_pages_resolve():
    for page in DOCS.rglob("*.md"):
        for target in _relative_links(page.read_text(encoding="utf-8")):
            assert (page.parent / target).resolve().exists(), f"{page.relative_to(ROOT)} links to missing {target}"


def test_the_api_reference_lists_every_public_module():
    gen = _gen_api()
    for package in gen.PACKAGES:
        modules = gen.public_modules(package)
        assert package in modules and len(modules) > 1
        text = (DOCS / "api" / f"{package}.md").read_text(encoding="utf-8")
        assert text == gen.page(package), (
            f"docs/api/{package}.md is not what the public modules give; run python docs/_gen_api.py")
        listed = re.findall(r"^::: ([\w.]+)$", text, flags=re.M)
        assert set(modules) <= set(listed)


def test_public_modules_are_read_from_the_tree(tmp_path):
    # a module or package whose path has a part starting with "_" is private; others are listed
    for rel in ("pkg/__init__.py", "pkg/a.py", "pkg/_b.py", "pkg/sub/__init__.py", "pkg/sub/c.py",
                "pkg/_priv/__init__.py", "pkg/_priv/d.py", "pkg/__main__.py"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("")
    assert _gen_api().public_modules("pkg", root=tmp_path) == ["pkg", "pkg.a", "pkg.sub", "pkg.sub.c"]


def test_the_formats_page_includes_every_shipped_schema():
    text = (DOCS / "formats.md").read_text(encoding="utf-8")
    included = set(re.findall(r'--8<-- "([^"]+)"', text))
    schemas = {p.relative_to(ROOT).as_posix() for p in (ROOT / "onnverify" / "data" / "schemas").glob("*.schema.json")}
    assert schemas and schemas <= included, f"schemas not on docs/formats.md: {sorted(schemas - included)}"
    assert all((ROOT / path).is_file() for path in included)


def _blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"^```{language}\n(.*?)^```", text, flags=re.M | re.S)


def test_every_python_example_of_the_docs_and_readme_compiles():
    pages = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]
    count = 0
    for page in pages:
        for k, block in enumerate(_blocks(page.read_text(encoding="utf-8"), "python")):
            if block.lstrip().startswith("solve_qp(qp, spec, *"):  # a signature, not code
                continue
            compile(block, f"{page.relative_to(ROOT)}[python block {k}]", "exec")
            count += 1
    assert count >= 20


def test_the_scene_file_of_guide_1_loads():
    from onnverify import Scene

    text = (DOCS / "guides" / "solve.md").read_text(encoding="utf-8")
    doc = json.loads(_blocks(text, "json")[0])
    scene = Scene.from_dict(doc)
    assert (scene.n_nodes, len(scene.edges), scene.cycle_space_dim) == (3, 3, 1)
