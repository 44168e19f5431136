"""The documentation stands alone: the README is a short newcomer's page that starts with the two
commands for a fresh machine, the links between the docs resolve, and no tracked file outside
``.ci/`` cites documents from outside the repository (``docs/`` is where they belong).

Reads files only (``git ls-files`` names them); imports nothing of the project, so it checks
whatever checkout it runs in.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
README_MAX_BYTES = 10 * 1024
# The README's first two commands, byte for byte: the main job, then the tests.
FRESH_MACHINE = "python3 -m venv .venv && .venv/bin/pip install -q -e '.[dev]' && "
MAIN_JOB = FRESH_MACHINE + ".venv/bin/ppcdm run --config config/demo.yaml"
TESTS = FRESH_MACHINE + ".venv/bin/python -m pytest"
COMMANDS_WITHIN_BYTES = 2000  # "at the very top": after the title and one paragraph

# Outside documents that must not be cited. Spelt in pieces so that this file does not match.
SHARED = "../" + "shared/"
SHARED_ALLOWED = (SHARED + "tools/", SHARED + "eds/")
NAMES = ("MODEL", "ARCHITECTURE", "MEASUREMENTS", "STYLE")
FORBIDDEN = re.compile(
    r"\b(?:" + "|".join(NAMES) + r")(?:\.md\b|\s*§|\s+items?\s+\d)"
    r"|" + re.escape(SHARED) + r"(?!tools/|eds/)"
    r"|seed/0{3}_"
)
EXEMPT_DIRS = (".ci/",)

LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def tracked_files() -> list[str]:
    """Every file git tracks in this checkout (the test needs a git checkout, and says so)."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True, text=True
        ).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        pytest.fail(f"test_docs needs a git checkout to list the tracked files: {exc}")
    return [name for name in out.split("\0") if name]


def code_lines(markdown: str) -> list[str]:
    """The README's command lines: indented code blocks and fenced blocks, in order."""
    lines, fenced = [], False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif fenced or line.startswith("    "):
            lines.append(line.strip())
    return lines


def slug(heading: str) -> str:
    """The anchor GitHub gives a markdown heading."""
    text = heading.strip().lower().replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(markdown: str) -> set[str]:
    out, fenced = set(), False
    for line in markdown.splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and line.startswith("#"):
            out.add(slug(line.lstrip("#")))
    return out


def doc_files() -> list[Path]:
    return [README, *sorted((ROOT / "docs").glob("*.md"))]


def test_no_tracked_file_cites_documents_outside_the_repository() -> None:
    hits = []
    for name in tracked_files():
        path = ROOT / name
        if name.startswith(EXEMPT_DIRS) or not path.is_file():
            continue
        text = path.read_bytes().decode("utf-8", errors="replace")
        for number, line in enumerate(text.splitlines(), 1):
            if FORBIDDEN.search(line):
                hits.append(f"{name}:{number}: {line.strip()}")
    assert not hits, (
        "these lines cite documents outside the repository; cite the right docs/ file instead "
        f"(only {' and '.join(SHARED_ALLOWED)} may be referred to):\n" + "\n".join(hits)
    )


def test_the_pattern_catches_what_it_must_and_spares_the_allowed() -> None:
    cited = [
        "see " + "MODEL" + ".md §3",
        "(" + "MODEL" + " §9)",
        "STYLE" + " item 7",
        SHARED + "ARCHITECTURE" + ".md",
        SHARED + "seed/" + "000_9765f53e775be8b0.txt",
        "MEASUREMENTS" + ".md counts",
    ]
    spared = [
        SHARED + "tools/vcan-guest uml",
        SHARED + "eds/cia402_slave.eds",
        "MODEL = CableWinchModel.from_params(RIG.cable, RIG.winch)",
        "docs/model.md, crane geometry",
    ]
    assert [t for t in cited if not FORBIDDEN.search(t)] == []
    assert [t for t in spared if FORBIDDEN.search(t)] == []


def test_readme_is_a_short_page() -> None:
    size = len(README.read_bytes())
    assert size < README_MAX_BYTES, f"README.md is {size} bytes; keep it under {README_MAX_BYTES}"


def test_readme_starts_with_the_two_commands_for_a_fresh_machine() -> None:
    text = README.read_text(encoding="utf-8")
    assert code_lines(text)[:2] == [MAIN_JOB, TESTS], (
        "the README's first two code lines must be the main job and the test command, as they are"
    )
    end_of_tests = text.index(TESTS) + len(TESTS)
    assert len(text[:end_of_tests].encode()) < COMMANDS_WITHIN_BYTES, (
        f"the two commands must come within the README's first {COMMANDS_WITHIN_BYTES} bytes"
    )


@pytest.mark.parametrize("doc", doc_files(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_links_between_the_docs_resolve(doc: Path) -> None:
    broken = []
    for target in LINK.findall(doc.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+:", target):  # http:, https:, mailto:, file:
            continue
        file_part, _, anchor = target.partition("#")
        path = (doc.parent / file_part).resolve() if file_part else doc
        if not path.exists():
            broken.append(f"{target}: no such file")
        elif (
            anchor
            and path.suffix == ".md"
            and anchor not in anchors(path.read_text(encoding="utf-8"))
        ):
            broken.append(f"{target}: no heading with anchor #{anchor}")
    assert not broken, f"{doc.relative_to(ROOT)}: broken links:\n" + "\n".join(broken)


def test_the_readme_links_every_doc() -> None:
    text = README.read_text(encoding="utf-8")
    missing = [p.name for p in doc_files()[1:] if f"(docs/{p.name}" not in text]
    assert not missing, f"README.md does not link these docs: {missing}"
