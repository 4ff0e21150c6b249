"""The README and docs/: the README stays short, and every relative link resolves.

The Sphinx build itself (warnings as errors) is ``tox -e docs``.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
README_MAX_BYTES = 12 * 1024

# [text](target) in Markdown, not an image's ![...](...) or code; a target without a scheme
_LINK = re.compile(r"(?<!!)\[[^\]\n]*\]\(([^)\s]+)\)")
_CODE = re.compile(r"```.*?```|`[^`\n]*`", flags=re.S)


def docs_pages() -> list[Path]:
    """The source pages of docs/ (Markdown and reST), not the build's output."""
    files = DOCS.rglob("*")
    return sorted(p for p in files if p.suffix in {".md", ".rst"} and "_build" not in p.parts)


def relative_links(path: Path) -> list[str]:
    """The relative link targets of a Markdown file, outside code, without their anchors."""
    text = _CODE.sub("", path.read_text())
    targets = [t.split("#", 1)[0] for t in _LINK.findall(text)]
    return [t for t in targets if t and not re.match(r"[a-z][a-z0-9+.-]*:", t)]


def test_relative_links_finds_the_links_of_a_file_and_only_those(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "See [the guide](docs/guide.md#part), [a site](https://example.org), ![fig](a.png),\n"
        "`[not](code.md)` and\n```\n[nor](block.md)\n```\n[the report](../r/report.md).\n"
    )
    assert relative_links(page) == ["docs/guide.md", "../r/report.md"]


def test_the_readme_fits_its_reader():
    size = len(README.read_bytes())
    assert size <= README_MAX_BYTES, f"README.md is {size} bytes, over {README_MAX_BYTES}"


def test_every_readme_link_resolves_and_every_guide_is_linked():
    links = relative_links(README)
    missing = [t for t in links if not (ROOT / t).exists()]
    assert not missing, f"README.md links to missing files: {missing}"
    linked = {(ROOT / t).resolve() for t in links}
    pages = {p.resolve() for p in DOCS.glob("*.md")} | {(DOCS / "api" / "index.md").resolve()}
    assert pages - linked == set(), "docs pages the README does not link to"


@pytest.mark.parametrize("page", [p.relative_to(DOCS) for p in docs_pages()], ids=str)
def test_every_docs_link_resolves(page):
    source = DOCS / page
    missing = [t for t in relative_links(source) if not (source.parent / t).exists()]
    assert not missing, f"docs/{page} links to missing files: {missing}"


def test_every_docs_page_is_in_a_toctree():
    """A page outside every toctree is a Sphinx warning, so an error in ``tox -e docs``."""
    listed = set()
    for index in DOCS.rglob("index.md"):
        for block in re.findall(r"```\{toctree\}\n(.*?)```", index.read_text(), flags=re.S):
            names = [n.strip() for n in block.splitlines() if n.strip() and ":" not in n]
            listed |= {(index.parent / n).resolve() for n in names}
    pages = {p.with_suffix("").resolve() for p in docs_pages()} - {(DOCS / "index").resolve()}
    assert pages - listed == set()


def test_the_readme_keeps_ci_s_test_command_and_the_reference_run_s_figures():
    readme = " ".join(README.read_text().split())
    assert "pip install tox && tox" in readme
    assert re.search(r"^python3 -m tox$", (ROOT / ".ci" / "run").read_text(), flags=re.M)
    report = (ROOT / "reports" / "reference" / "report.md").read_text()
    verdict = report.split("## Verdict", 1)[1].split("\n## ", 1)[0]
    quoted = re.findall(r"\d+(?:\.\d+)? µs per step", readme)
    assert len(quoted) >= 3
    assert set(quoted) <= set(re.findall(r"\d+(?:\.\d+)? µs per step", verdict))


@pytest.mark.parametrize("page", [README, DOCS / "report.md"], ids=lambda p: p.name)
def test_the_tier_legend_is_the_one_in_rmpbench_words(page):
    """The README and docs/report.md hold rmpbench.words.TIER_LEGEND as rendered, between its
    markers: a legend edited in one place and not the other fails here."""
    from rmpbench.words import LEGEND_MARKERS, tier_legend_markdown

    text = page.read_text()
    start, end = LEGEND_MARKERS
    assert text.count(start) == 1 and text.count(end) == 1, f"{page.name}: no legend markers"
    held = text[text.index(start) : text.index(end) + len(end)]
    assert held == tier_legend_markdown(), (
        f"{page.name}'s tier legend differs from rmpbench.words.TIER_LEGEND; paste "
        "`python -c 'from rmpbench.words import tier_legend_markdown as t; print(t())'`"
    )
