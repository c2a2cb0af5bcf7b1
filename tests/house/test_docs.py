"""The docs stay a first page plus topic pages that hold together.

- README.md stays a first page (at most 220 lines; the rest belongs in docs/);
- every relative link in README.md and docs/*.md resolves: the file exists and, for a
  `page.md#anchor` link, the page has a heading with that anchor (GitHub's rule: lower case,
  punctuation dropped, spaces to hyphens, a repeated heading gets -1, -2, ...);
- every repository path the pages name (`tests/...`, `bench/...`, `core/...py`, ...) exists, so
  a moved or renamed file cannot leave the docs pointing at nothing;
- docs/development.md's layout names every module of the core, so the tree cannot drift from
  the code again.

Oracle: the files themselves; the anchor rule is checked against hand-made examples below.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import camsensor

ROOT = Path(__file__).resolve().parents[2]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
README_MAX_LINES = 220

LINK = re.compile(r"(?<!!)\[[^\]\n]*\]\(([^)\s]+)\)")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
HEADING = re.compile(r"^#{1,6}\s+(.+?)\s*#*\s*$", re.M)


def prose(text: str) -> str:
    """The text without code blocks and inline code, where brackets are not links."""
    return INLINE_CODE.sub("", FENCE.sub("", text))


def anchor(heading: str) -> str:
    """GitHub's anchor of a heading's text."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)   # a link in a heading keeps its text
    text = text.replace("`", "").strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for heading in HEADING.findall(FENCE.sub("", path.read_text(encoding="utf-8"))):
        base = anchor(heading)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def relative_links(path: Path) -> list[str]:
    return [t for t in LINK.findall(prose(path.read_text(encoding="utf-8")))
            if not re.match(r"[a-z][a-z0-9+.-]*:", t)]   # http:, https:, mailto: are not files here


def test_anchor_rule_on_known_headings():
    assert anchor("Can I trust this R?") == "can-i-trust-this-r"
    assert anchor("Known truth: the demo sessions") == "known-truth-the-demo-sessions"
    assert anchor("`camsensor analyze`") == "camsensor-analyze"
    assert anchor("Geary's test and the other normality tests") == "gearys-test-and-the-other-normality-tests"
    assert anchor("Henze-Zirkler") == "henze-zirkler"
    assert anchor("σ versus range") == "σ-versus-range"


def test_link_finder_skips_code_and_urls(tmp_path):
    page = tmp_path / "p.md"
    page.write_text("[a](x.md) `[b](y.md)` [c](https://e.org)\n```\n[d](z.md)\n```\n![i](img.png)\n")
    assert relative_links(page) == ["x.md"]


def test_readme_is_a_first_page():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines <= README_MAX_LINES, (
        f"README.md has {lines} lines (at most {README_MAX_LINES}): move the detail to a topic page in docs/ "
        "and link it from the README's list of pages")


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page):
    broken = []
    for target in relative_links(page):
        file_part, _, fragment = target.partition("#")
        dest = (page.parent / file_part).resolve() if file_part else page
        if not dest.exists():
            broken.append(f"{target}: no file {dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest}")
        elif fragment and dest.suffix == ".md" and fragment not in anchors(dest):
            broken.append(f"{target}: no heading with anchor #{fragment} in {dest.name}")
    assert not broken, f"{page.relative_to(ROOT)}: broken links:\n" + "\n".join(broken)


# A path as the pages write it: from the repository root (tests/..., bench/...), or a module
# from the package (core/..., store/...), the service (jobs/...) or its jobs (executors/...).
PATH = re.compile(r"(?<![\w/.-])((?:tests|bench|scripts|frontend|backend|docs)/[\w/.-]*\w"
                  r"|(?:core|store|service|api|cli|jobs|executors)/[\w/.-]*\.py)")
PACKAGE = ROOT / "backend" / "camsensor"
PATH_BASES = [ROOT, PACKAGE, PACKAGE / "service", PACKAGE / "service" / "jobs", ROOT / "frontend"]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_named_paths_exist(page):
    missing = sorted({m for m in PATH.findall(page.read_text(encoding="utf-8"))
                      if not any((base / m).exists() for base in PATH_BASES)})
    assert not missing, f"{page.relative_to(ROOT)} names paths that do not exist: {missing}"


def test_every_topic_page_is_linked_from_the_readme():
    linked = {(ROOT / t.partition("#")[0]).resolve() for t in relative_links(ROOT / "README.md")}
    unlinked = [p.name for p in PAGES[1:] if p.resolve() not in linked]
    assert not unlinked, f"docs pages missing from the README's list of pages: {unlinked}"


def test_development_tree_names_every_core_module():
    core = Path(camsensor.__file__).parent / "core"
    tree = (ROOT / "docs" / "development.md").read_text(encoding="utf-8")
    missing = sorted(p.relative_to(core).as_posix() for p in core.rglob("*.py")
                     if p.name != "__init__.py" and not re.search(rf"\b{re.escape(p.name)}\b", tree))
    assert not missing, f"docs/development.md's layout does not name these core modules: {missing}"
