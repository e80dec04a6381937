"""The README and the pages under docs/: every relative link resolves (file and #anchor, by
GitHub's anchor rules), the README stays short, and each docs page has a contents list that
names and reaches every one of its sections."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
README_MAX_LINES = 300

# docs/architecture.md is kept by its own owner in its own shape (no contents list); its links
# are still checked with every other page's.
PAGES_WITHOUT_CONTENTS = {"architecture.md"}

_FENCE = re.compile(r"^\s*(```|~~~)")
_HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$")
_INLINE_CODE = re.compile(r"`+[^`]*`+")
_LINK = re.compile(r"!?\[([^\]]*)\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:|^//")


def prose_lines(text: str) -> list[tuple[int, str]]:
    """(line number, line) of the lines outside fenced code blocks."""
    out, fence = [], False
    for number, line in enumerate(text.splitlines(), 1):
        if _FENCE.match(line):
            fence = not fence
            continue
        if not fence:
            out.append((number, line))
    return out


def github_anchor(heading: str) -> str:
    """The anchor GitHub gives a heading: links reduced to their text, markup and punctuation
    dropped, lowercase, each space a hyphen."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)
    text = text.replace("`", "").strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def headings(text: str) -> list[tuple[int, str]]:
    """(level, text) of every heading outside fenced code."""
    out = []
    for _, line in prose_lines(text):
        m = _HEADING.match(line)
        if m:
            out.append((len(m.group(1)), m.group(2)))
    return out


def anchors(text: str) -> set[str]:
    """Every heading's anchor, a repeated one numbered -1, -2, ... as GitHub does."""
    seen: dict[str, int] = {}
    out = set()
    for _, heading in headings(text):
        base = github_anchor(heading)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def links(text: str) -> list[tuple[int, str]]:
    """(line number, target) of every Markdown link and image outside code."""
    out = []
    for number, line in prose_lines(text):
        for m in _LINK.finditer(_INLINE_CODE.sub("", line)):
            out.append((number, m.group(2)))
    return out


def broken_links(md_file: Path) -> list[str]:
    """One line per relative link of md_file whose file, or #anchor, does not exist."""
    problems = []
    for number, target in links(md_file.read_text(encoding="utf-8")):
        if _SCHEME.match(target):
            continue
        path_part, _, anchor = target.partition("#")
        dest = (md_file.parent / path_part).resolve() if path_part else md_file
        where = f"{md_file.name}:{number}: {target}"
        if not dest.exists():
            problems.append(f"{where}: no such file")
            continue
        if anchor:
            if dest.suffix != ".md":
                problems.append(f"{where}: an anchor into a file that is not Markdown")
            elif anchor not in anchors(dest.read_text(encoding="utf-8")):
                problems.append(f"{where}: no heading with anchor #{anchor} in {dest.name}")
    return problems


def contents_list(text: str) -> list[str] | None:
    """The link targets of the list under the page's '## Contents' heading, or None."""
    lines = prose_lines(text)
    for i, (_, line) in enumerate(lines):
        if line.strip() == "## Contents":
            targets = []
            for _, item in lines[i + 1:]:
                if _HEADING.match(item):
                    break
                if item.strip().startswith("- "):
                    targets += [t for _, t in links(item)]
            return targets
    return None


def markdown_files() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


def docs_pages() -> list[Path]:
    return [p for p in sorted(DOCS.glob("*.md")) if p.name not in PAGES_WITHOUT_CONTENTS]


@pytest.mark.parametrize("md_file", markdown_files(), ids=lambda p: p.name)
def test_every_relative_link_resolves(md_file: Path) -> None:
    assert broken_links(md_file) == []


def test_readme_is_short() -> None:
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n < README_MAX_LINES, f"README.md has {n} lines"


def test_docs_pages_exist() -> None:
    names = {p.name for p in docs_pages()}
    assert {"commands.md", "formats.md", "missions.md", "geography.md", "method.md",
            "study.md", "performance.md"} <= names


@pytest.mark.parametrize("page", docs_pages(), ids=lambda p: p.name)
def test_docs_page_has_title_summary_and_contents(page: Path) -> None:
    text = page.read_text(encoding="utf-8")
    lines = text.splitlines()
    assert lines[0].startswith("# "), "the page starts with its title"
    first_heading_after_title = next(i for i, line in enumerate(lines[1:], 1)
                                     if _HEADING.match(line))
    summary = [line for line in lines[1:first_heading_after_title] if line.strip()]
    assert summary, "a summary paragraph follows the title"
    targets = contents_list(text)
    assert targets, "a '## Contents' list of links follows the summary"
    page_anchors = anchors(text)
    for target in targets:
        assert target.startswith("#"), f"contents entry {target} is not a link into the page"
        assert target[1:] in page_anchors, f"contents entry {target} names no heading"
    sections = {github_anchor(h) for level, h in headings(text)
                if level in (2, 3) and h != "Contents"}
    assert sections <= {t[1:] for t in targets}, "every section is in the contents list"


def test_checker_finds_a_broken_link_and_anchor(tmp_path: Path) -> None:
    (tmp_path / "other.md").write_text("# Other\n\n## A heading, with: punctuation\n")
    page = tmp_path / "page.md"
    page.write_text(
        "# Page\n\n## Same heading\n\n## Same heading\n\n"
        "[ok](other.md#a-heading-with-punctuation) [ok](#same-heading-1) "
        "[web](https://example.org/x.md#nowhere) `[code](missing.md)`\n\n"
        "[gone](missing.md) [bad anchor](other.md#a-heading) ![img](nowhere.png)\n"
        "[self](#nothing-here)\n\n```\n[in code](missing.md)\n## not a heading\n```\n")
    problems = broken_links(page)
    assert [p.split(": ")[1] for p in problems] == [
        "missing.md", "other.md#a-heading", "nowhere.png", "#nothing-here"]
    assert "#same-heading" in {"#" + a for a in anchors(page.read_text())}
    assert "not-a-heading" not in anchors(page.read_text())


def test_github_anchor_rules() -> None:
    assert github_anchor("Results: the paper's study, reproduced") == (
        "results-the-papers-study-reproduced")
    assert github_anchor("Performance (2 cores)") == "performance-2-cores"
    assert github_anchor("Resolution on the ground (`--max-gsd`)") == (
        "resolution-on-the-ground---max-gsd")
    assert github_anchor("Lost-person prior") == "lost-person-prior"
