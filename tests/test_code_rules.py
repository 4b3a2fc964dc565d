"""Rules for every shipped file: it speaks of the project only, and no function is too long.

Shipped files are the package, the tests, the study scripts, the examples, the docs and the
README. They state facts a user can act on; how the project was written lives in git and
``CHANGELOG.md``. So no shipped file names a development session, round or issue by number,
a run folder that only a developer had (``runs/s`` followed by digits), a design brief
outside the repository, or an absolute path of a development machine.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ["footstep_opt", "tests", "footstep_studies", "examples", "docs", "README.md",
           "mkdocs.yml", "pyproject.toml", "dev.py", ".ci"]  # fmt: skip
TEXT_SUFFIXES = {".py", ".md", ".toml", ".json", ".yml", ".yaml", ".txt", ".xml", ".sh",
                 ".cff", ".csv", ""}  # fmt: skip

# Written so that the patterns do not match their own source text.
PROCESS_WORDS = re.compile(
    "|".join([
        r"\bsessions? \d+",
        r"\bsession \d+'s",
        r"\brounds? \d+",
        r"\bround-\d+",
        r"\bissues? #?\d+",
        r"\bruns/s\d+",
        r"\bDESIGN\.md\b",
        r"(?<![\w.])/(?:work|root|home/\w+)/",
    ]),
    re.IGNORECASE,
)  # fmt: skip
MAX_FUNCTION_LINES = 120


def shipped_files(root: Path = ROOT) -> list[Path]:
    """Every text file under the shipped paths (caches and build output left out)."""
    out: list[Path] = []
    for name in SHIPPED:
        p = root / name
        files = [p] if p.is_file() else sorted(p.rglob("*")) if p.is_dir() else []
        for f in files:
            parts = set(f.relative_to(root).parts)
            if not f.is_file() or parts & {"__pycache__", ".pytest_cache", "site", "img"}:
                continue
            if f.suffix in TEXT_SUFFIXES or f.name == "run":
                out.append(f)
    return out


def process_word_lines(files: list[Path]) -> list[str]:
    """``path:line: text`` for every line of ``files`` with a process word."""
    hits = []
    for f in files:
        try:
            text = f.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        for i, line in enumerate(text.splitlines(), 1):
            if PROCESS_WORDS.search(line):
                hits.append(f"{f}:{i}: {line.strip()[:120]}")
    return hits


def long_functions(package: Path) -> list[str]:
    """``path:line name (N lines)`` for every function of ``package`` over the limit."""
    out = []
    for f in sorted(package.rglob("*.py")):
        tree = ast.parse(f.read_text(), filename=str(f))
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    out.append(f"{f}:{node.lineno} {node.name} ({n} lines)")
    return out


def test_shipped_files_speak_of_the_project_only() -> None:
    files = shipped_files()
    assert len(files) > 50  # the package, tests and docs were found
    hits = process_word_lines(files)
    assert not hits, f"{len(hits)} lines with process words:\n" + "\n".join(hits[:40])


@pytest.mark.parametrize(
    "line",
    [
        "measured in session " + "16's final run",
        "# Round " + "12: the arms",
        "see issue " + "9 for the criteria",
        "the figure of runs/" + "s15/mj/II",
        "The JSON schema is fixed by DESIGN" + ".md",
        "loaded from /" + "work/main/footstep_opt/data",
        "written by /" + "root/.pyenv/bin/python",
    ],
)
def test_a_planted_process_word_is_found(tmp_path: Path, line: str) -> None:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "page.md").write_text(f"# A page\n\nFine text.\n{line}\n")
    (tmp_path / "README.md").write_text("rounded to 1 mm; two sessions of 3 seeds\n")
    hits = process_word_lines(shipped_files(tmp_path))
    assert len(hits) == 1 and hits[0].endswith(line.strip()[:120]), hits


def test_no_function_in_the_package_is_over_the_limit() -> None:
    long = long_functions(ROOT / "footstep_opt")
    assert not long, "functions over {} lines:\n{}".format(MAX_FUNCTION_LINES, "\n".join(long))


def test_a_long_function_is_found(tmp_path: Path) -> None:
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (tmp_path / "m.py").write_text(f"def short():\n    return 1\n\n\ndef long():\n{body}\n")
    assert [s.split()[1] for s in long_functions(tmp_path)] == ["long"]


DOC_REF = re.compile(r"docs/([a-z0-9_/-]+\.md)(?:#([\w-]+)|,? +\"([^\"]+)\")?")


def _headings(page: Path) -> list[str]:
    return [ln.lstrip("#").strip().lower() for ln in page.read_text().splitlines()
            if ln.startswith("#")]  # fmt: skip


def _anchor(heading: str) -> str:
    """mkdocs' default anchor of a heading: lower case, words joined by '-'."""
    kept = re.sub(r"[^\w\s-]", "", heading.lower())
    return re.sub(r"[\s]+", "-", kept.strip())


def test_every_cited_docs_page_and_section_exists() -> None:
    """A file that points a reader at ``docs/PAGE.md`` (with ``#anchor`` or a quoted
    section title) points at a page and section that exist."""
    stale = []
    for f in shipped_files():
        if f.suffix not in {".py", ".md", ".toml", ".sh", ".xml", ""}:
            continue
        for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            for m in DOC_REF.finditer(line):
                page = ROOT / "docs" / m.group(1)
                if not page.exists():
                    stale.append(f"{f}:{i}: no page docs/{m.group(1)}")
                    continue
                heads = _headings(page)
                if m.group(2) and m.group(2) not in {_anchor(h) for h in heads}:
                    stale.append(f"{f}:{i}: no section #{m.group(2)} in docs/{m.group(1)}")
                if m.group(3) and not any(m.group(3).lower() in h for h in heads):
                    stale.append(f"{f}:{i}: no section {m.group(3)!r} in docs/{m.group(1)}")
    assert not stale, "\n".join(stale)


STUDY_REF = re.compile(r"python -m (footstep_(?:studies|opt)(?:\.[a-z_][a-z0-9_]*)*)\b")


def test_every_cited_module_command_exists() -> None:
    """``python -m MODULE`` in a shipped file names a module that exists."""
    import importlib.util

    missing = []
    for f in shipped_files():
        for i, line in enumerate(f.read_text(encoding="utf-8").splitlines(), 1):
            for m in STUDY_REF.finditer(line):
                if importlib.util.find_spec(m.group(1)) is None:
                    missing.append(f"{f}:{i}: {m.group(1)}")
    assert not missing, "\n".join(missing)


def test_every_name_the_docs_cite_exists() -> None:
    """Each ``footstep_opt.x.y`` written in code style in the docs or README resolves to a
    module or an attribute of one."""
    import importlib

    missing = []
    pages = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    for page in pages:
        for m in re.finditer(r"`(footstep_opt(?:\.\w+)+)[(`]", page.read_text()):
            parts = m.group(1).split(".")
            for i in range(len(parts), 0, -1):
                try:
                    obj = importlib.import_module(".".join(parts[:i]))
                except ImportError:
                    continue
                try:
                    for attr in parts[i:]:
                        obj = getattr(obj, attr)
                except AttributeError:
                    missing.append(f"{page.name}: {m.group(1)}")
                break
    assert not missing, "\n".join(missing)
