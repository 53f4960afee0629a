"""Every reference in code and docs points to something in this repository.

Scanned: every ``*.py``, ``*.md``, ``*.toml`` and ``*.json5`` file of the checkout (generated
folders excepted). Checked:

- repository paths (``docs/...``, ``config/...``, ``scripts/...``, ``bench/...``, ``tests/...``,
  and ``*.py`` paths under ``planning/``, ``cell/``, ``drivers/``) exist; a ``*`` is a glob that
  must match, a ``<placeholder>`` stands for any name in an existing folder, ``bench/results/``
  is the benchmarks' output folder;
- Markdown links to local files resolve from the linking file's folder, and their ``#anchor`` is
  a heading of the target;
- ``jaka-tcp-protocol`` and ``library-notes`` are only ever cited as a path to their docs file,
  and a quoted section after a docs path (``docs/jaka-tcp-protocol.md, "Servo streaming"``) is a heading there;
- nothing points outside the repository (the developers' ``shared/`` folder);
- every "Table N", "Fig. N" / "Figs. N-M" and "method step N" has its section in
  docs/method.md, which carries the paper's citation.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
METHOD = ROOT / "docs" / "method.md"
CITATION = "Optimal Trajectory Planning for Manipulators with Efficiency and Smoothness Constraint"
SCANNED_SUFFIXES = {".py", ".md", ".toml", ".json5"}
SKIPPED_DIRS = {".git", "__pycache__", ".pytest_cache", ".hypothesis", "build", "dist", ".venv", "out"}
OUTPUT_DIRS = ("bench/results/",)
"""Folders the benchmarks create: references into them are to files they write."""

_TOKEN = r"[\w.*<>/-]*"
PATH_REF = re.compile(rf"(?<![\w./-])((?:docs|config|scripts|bench|tests)/{_TOKEN}|(?:planning|cell|drivers)/{_TOKEN}\.py)")
MD_LINK = re.compile(r"\]\(([^)\s]+)\)")
NAMED_DOC = re.compile(r"[\w./-]*(?:jaka-tcp-protocol|library-notes)[\w./-]*")
OUTSIDE = re.compile(r"(?:\.\./|/work/)shared/[\w./-]*")
"""The developers' shared folder outside the repository: never a reference users can follow."""
QUOTED_SECTION = re.compile(r"(docs/[\w-]+\.md)[,:;]? \"([^\"]+)\"")
PAPER_REFS = {
    "Table": re.compile(r"\bTables? (\d+)(?:/(\d+))?"),
    "Fig.": re.compile(r"\bFigs?\. ?(\d+)(?:-(\d+))?"),
    "Method step": re.compile(r"\b[Mm]ethod,? step (\d+)"),
}


@dataclass(frozen=True)
class Broken:
    """A reference that does not resolve: the file (relative), the reference, why."""

    file: str
    reference: str
    why: str


def scanned_files(root: Path = ROOT) -> Iterator[Path]:
    """The files whose references are checked (this checker itself excepted)."""
    for path in sorted(root.rglob("*")):
        parts = path.relative_to(root).parts
        if (path.suffix in SCANNED_SUFFIXES and path.is_file() and path != Path(__file__).resolve()
                and not SKIPPED_DIRS & set(parts) and not any(p.endswith(".egg-info") for p in parts)
                and not path.relative_to(root).as_posix().startswith(OUTPUT_DIRS)):
            yield path


def slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def headings(doc: Path) -> list[str]:
    """The text of every Markdown heading of ``doc``."""
    return [m.group(1).strip() for m in re.finditer(r"^#{1,6} (.+)$", doc.read_text(), re.M)]


def path_exists(ref: str, root: Path) -> bool:
    """Whether repository path ``ref`` (a file or folder; ``*`` globs, ``<name>`` placeholders) exists."""
    ref = ref.rstrip(".,:;")
    if ref.startswith(OUTPUT_DIRS) or ref.rstrip("/") + "/" in OUTPUT_DIRS:
        return True
    if "<" in ref:
        return (root / ref[: ref.index("<")]).is_dir()
    if "*" in ref:
        return any(root.glob(ref))
    return (root / ref).exists()


def broken_paths(text: str, rel: str, root: Path) -> list[Broken]:
    """Repository paths that do not exist, and references outside the repository."""
    found = [Broken(rel, m.group(1), "no such file or folder")
             for m in PATH_REF.finditer(text) if not path_exists(m.group(1), root)]
    return found + [Broken(rel, m.group(0), "outside the repository") for m in OUTSIDE.finditer(text)]


def broken_links(text: str, source: Path, rel: str) -> list[Broken]:
    """Markdown links to local files (and their anchors) that do not resolve."""
    out: list[Broken] = []
    for m in MD_LINK.finditer(text):
        target = m.group(1)
        if re.match(r"^[a-z]+:", target):
            continue
        file_part, _, anchor = target.partition("#")
        doc = (source.parent / file_part).resolve() if file_part else source
        if not doc.exists():
            out.append(Broken(rel, target, "link target does not exist"))
        elif anchor and doc.suffix == ".md" and anchor not in {slug(h) for h in headings(doc)}:
            out.append(Broken(rel, target, "no heading with this anchor"))
    return out


def broken_named_docs(text: str, source: Path, rel: str, root: Path) -> list[Broken]:
    """``jaka-tcp-protocol`` / ``library-notes`` cited other than as a resolvable docs path."""
    out: list[Broken] = []
    for m in NAMED_DOC.finditer(text):
        token = m.group(0).rstrip(".,:;")
        if not token.endswith(".md"):
            out.append(Broken(rel, token, "cite it as a path to its file, e.g. docs/library-notes.md"))
        elif not ((root / token).is_file() or (source.parent / token).is_file()):
            out.append(Broken(rel, token, "no such file"))
    for m in QUOTED_SECTION.finditer(text):
        doc, section = root / m.group(1), m.group(2)
        if doc.is_file() and not any(section.lower() in h.lower() for h in headings(doc)):
            out.append(Broken(rel, f'{m.group(1)}, "{section}"', "no such section"))
    return out


def paper_references(text: str) -> set[str]:
    """The paper's tables, figures and method steps cited in ``text``, as section names."""
    out: set[str] = set()
    for kind, pattern in PAPER_REFS.items():
        for m in pattern.finditer(text):
            first = int(m.group(1))
            last = int(m.group(2)) if pattern.groups > 1 and m.group(2) else first
            numbers = range(first, last + 1) if kind == "Fig." else {first, last}
            out |= {f"{kind} {n}" for n in numbers}
    return out


def broken_paper_references(text: str, rel: str, method: Path) -> list[Broken]:
    sections = {h.split(" — ")[0] for h in headings(method)} if method.is_file() else set()
    return [Broken(rel, ref, f"no section '{ref} — ...' in docs/method.md")
            for ref in sorted(paper_references(text)) if ref not in sections]


def broken_in(text: str, path: Path, root: Path = ROOT) -> list[Broken]:
    """Every broken reference of ``text``, the content of file ``path`` of the checkout ``root``."""
    rel = path.relative_to(root).as_posix()
    found = broken_paths(text, rel, root) + broken_named_docs(text, path, rel, root)
    found += broken_paper_references(text, rel, root / "docs" / "method.md")
    if path.suffix == ".md":
        found += broken_links(text, path, rel)
    return found


# -- tests ---------------------------------------------------------------------------------------


def test_every_reference_in_code_and_docs_resolves() -> None:
    files = list(scanned_files())
    assert len(files) > 100 and METHOD in files
    broken = [b for path in files for b in broken_in(path.read_text(errors="replace"), path)]
    assert not broken, "\n".join(f"{b.file}: {b.reference} ({b.why})" for b in broken)


def test_method_doc_carries_the_citation_and_a_section_per_step() -> None:
    text = METHOD.read_text()
    assert CITATION in text
    sections = {h.split(" — ")[0] for h in headings(METHOD)}
    assert {f"Method step {n}" for n in range(1, 7)} <= sections
    assert "Where tracecell departs from the method, and why" in headings(METHOD)


def test_the_code_does_cite_the_paper_this_way() -> None:
    """The scan is not vacuous: the code cites tables, figures and steps the doc must hold."""
    cited = set().union(*(paper_references(p.read_text()) for p in scanned_files() if p.suffix == ".py"))
    assert {"Table 1", "Table 2", "Table 4", "Fig. 8", "Fig. 9", "Fig. 11", "Method step 4"} <= cited


def test_readme_indexes_the_docs() -> None:
    readme = (ROOT / "README.md").read_text()
    for doc in sorted((ROOT / "docs").glob("*.md")):
        assert f"(docs/{doc.name})" in readme, doc.name


MISSING_DOC = "docs/" + "nowhere.md"
"""A docs path that does not exist (built, so this file itself cites no missing doc)."""


@pytest.mark.parametrize(
    ("text", "reference"),
    [
        (f"see {MISSING_DOC}", MISSING_DOC),
        ("run scripts/missing.py first", "scripts/missing.py"),
        ("facts (see library-notes)", "library-notes"),
        ("the protocol (jaka-tcp-protocol.md)", "jaka-tcp-protocol.md"),
        ('docs/method.md, "No such heading"', 'docs/method.md, "No such heading"'),
        ("as in the paper's Table 9", "Table 9"),
        ("plotted like Figs. 8-10", "Fig. 10"),
        ("tests/support_nothing_*.py", "tests/support_nothing_*.py"),
        ("the method (../shared/docs/method.md)", "../shared/docs/method.md"),
    ],
)
def test_the_checker_finds_broken_references(text: str, reference: str) -> None:
    found = broken_in(text, ROOT / "planning" / "example.py")  # as if in a module of this repository
    assert [b.reference for b in found] == [reference]


def test_the_checker_finds_broken_links_in_docs() -> None:
    text = "[the API](zenoh-api.md#no-such-key), [gone](nowhere.md), [ok](zenoh-api.md#publications)"
    found = broken_in(text, ROOT / "docs" / "example.md")
    assert [(b.reference, b.why) for b in found] == [
        ("zenoh-api.md#no-such-key", "no heading with this anchor"), ("nowhere.md", "link target does not exist")]


def test_the_checker_accepts_what_exists() -> None:
    text = ("docs/method.md, \"Table 4\"; docs/jaka-tcp-protocol.md; [notes](library-notes.md#ruckig-community-edition); "
            "tests/support_*.py; bench/<name>.py; bench/results/cli.json; planning/pipeline.py; Table 4, Figs. 8-9")
    assert broken_in(text, ROOT / "docs" / "example.md") == []
