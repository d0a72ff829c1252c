"""The README and docs/ stay true to the repository: links resolve, cited tests exist, diagrams match sources."""

from __future__ import annotations

import ast
import importlib.util
import re
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[2]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
FENCE = re.compile(r"^\s*(```|~~~)")
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
CITED_TEST = re.compile(r"(test/[\w/]+\.py)(?:::(\w+))?")


def prose_lines(text: str):
    """Yield (line number, line) outside fenced code blocks, with inline code removed."""
    fenced = False
    for number, line in enumerate(text.splitlines(), 1):
        if FENCE.match(line):
            fenced = not fenced
            continue
        if not fenced:
            yield number, re.sub(r"`[^`]*`", "", line)


def anchors(page: Path) -> set[str]:
    """Return the anchors GitHub derives from a page's headings (duplicates get -1, -2, ...)."""
    seen: dict[str, int] = {}
    out = set()
    fenced = False
    for line in page.read_text().splitlines():
        if FENCE.match(line):
            fenced = not fenced
            continue
        match = re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if fenced or not match:
            continue
        slug = re.sub(r"[^\w\- ]", "", match.group(1).strip().lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        out.add(slug if count == 0 else f"{slug}-{count}")
    return out


def relative_links(page: Path):
    """Yield (line number, target) of every link on a page that is not a URL."""
    for number, line in prose_lines(page.read_text()):
        for target in LINK.findall(line):
            if not re.match(r"^[a-z][a-z0-9+.-]*:", target):   # http:, https:, mailto:
                yield number, target


def test_the_pages_exist_and_are_linked_from_the_readme():
    readme = (REPO / "README.md").read_text()
    for name in ("architecture", "planning", "ros_interface", "benchmarks", "reliability", "file_formats",
                 "paper_experiment", "tuning"):
        assert (REPO / "docs" / f"{name}.md").is_file(), name
        assert f"(docs/{name}.md" in readme, f"README.md does not link docs/{name}.md"


def test_the_readme_stays_a_front_door():
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) < 250, f"README.md has {len(lines)} lines; move details into docs/"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_relative_link_resolves(page):
    broken = []
    for number, target in relative_links(page):
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.exists():
            broken.append(f"{page.name}:{number}: {target}: no such file")
        elif anchor and file.suffix == ".md" and anchor not in anchors(file):
            broken.append(f"{page.name}:{number}: {target}: no heading #{anchor} in {file.name}")
        elif REPO not in file.parents and file != REPO:
            broken.append(f"{page.name}:{number}: {target}: outside the repository")
    assert not broken, "\n".join(broken)


def test_the_link_checker_sees_a_broken_link_and_anchor(tmp_path):
    """Guard the guard: a missing file and a missing heading are both found."""
    (tmp_path / "a.md").write_text("# Title\n\n## Some `code` heading\n\n[x](b.md) [y](#some-code-heading) "
                                   "[z](#nothing) [w](https://example.org)\n```\n[not](a-link.md)\n```\n")
    page = tmp_path / "a.md"
    assert anchors(page) == {"title", "some-code-heading"}
    assert [t for _, t in relative_links(page)] == ["b.md", "#some-code-heading", "#nothing"]


def defined_tests(path: Path) -> set[str]:
    """Return the names of the functions and classes defined at the top of a test file."""
    tree = ast.parse(path.read_text())
    return {node.name for node in tree.body if isinstance(node, (ast.FunctionDef, ast.ClassDef))}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_every_cited_test_exists(page):
    missing = []
    for number, line in enumerate(page.read_text().splitlines(), 1):
        for path, name in CITED_TEST.findall(line):
            file = REPO / path
            if not file.is_file():
                missing.append(f"{page.name}:{number}: {path}: no such file")
            elif name and name not in defined_tests(file):
                missing.append(f"{page.name}:{number}: {path}::{name}: no such test")
    assert not missing, "\n".join(missing)


def test_diagrams_are_rendered_from_their_sources():
    spec = importlib.util.spec_from_file_location("draw_diagrams", REPO / "scripts" / "draw_diagrams.py")
    draw = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(draw)
    sources = draw.sources()
    assert sources, "no diagram source in docs/diagrams/"
    for source in sources:
        svg = source.with_suffix(".svg")
        assert svg.is_file(), f"{svg} missing: run scripts/draw_diagrams.py"
        assert svg.read_text() == draw.render(yaml.safe_load(source.read_text())), \
            f"{svg.name} differs from {source.name}: run scripts/draw_diagrams.py"
        page_links = [t for p in PAGES for _, t in relative_links(p)]
        assert any(t.endswith(f"diagrams/{svg.name}") for t in page_links), f"no page shows {svg.name}"


def test_the_code_links_into_docs_resolve():
    """Docstrings point at docs/ instead of quoting figures: every such reference must lead somewhere."""
    broken = []
    for path in sorted([*(REPO / "aastar_ros").rglob("*.py"), *(REPO / "scripts").glob("*.py")]):
        for number, line in enumerate(path.read_text().splitlines(), 1):
            for page, anchor in re.findall(r"\bdocs/([\w/]+\.md)(?:#([\w-]+))?", line):
                file = REPO / "docs" / page
                if not file.is_file() or (anchor and anchor not in anchors(file)):
                    broken.append(f"{path.relative_to(REPO)}:{number}: docs/{page}{'#' + anchor if anchor else ''}")
    assert not broken, "\n".join(broken)
