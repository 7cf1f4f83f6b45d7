"""The repository stands on its own: no file it tracks cites a path outside it.

A reader of the repository has only the repository. Code, docs and tests used to cite notes by a machine path
(``/work/...``) or a sibling folder (``../shared/...``); those facts now live in ``docs/aircraft-data.md``,
``docs/fmi-notes.md`` and ``docs/prototype.md``, and citations are repo-relative. This test reads every text
file git knows about (tracked, or new and not ignored) and fails on an absolute path into a home, a work area or
a temporary folder, or on a reference to the notes folder outside the repository.

The only exceptions are hostile *inputs* of the reliability tests (an archive entry that is an absolute path, and
the documentation of its refusal), listed in :data:`ALLOWED` with the file they may appear in.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# an absolute path into someone's machine, or the notes folder beside the repository
FORBIDDEN = re.compile(r"(/work/|/home/|/root/|/Users/|/tmp/|\.\./shared\b)")
# the notes once cited by bare name: the facts are in docs/prototype.md now
RETIRED = re.compile(r"\bfeasibility\.md\b")

ALLOWED: dict[str, set[str]] = {
    # hostile test inputs: an SSP whose archive entry is the absolute path /tmp/evil.txt must be refused
    "tests/integration/test_reliability_cli.py": {"/tmp/evil.txt"},
    "tests/integration/test_orchestrator_input.py": {"/tmp/evil.txt"},
    "docs/reliability.md": {"/tmp/evil.txt"},
    # this file states the patterns it looks for
    "tests/docs/test_self_contained.py": {
        "/work/", "/home/", "/root/", "/Users/", "/tmp/", "../shared", "feasibility.md",
    },  # fmt: skip
}
HISTORY = {"CHANGELOG.md"}  # what changed, per issue: it may name files as they were called then


def repository_files() -> list[str]:
    """Paths (relative, POSIX) of the files git tracks plus new files it does not ignore."""
    if shutil.which("git") is None or not (REPO / ".git").exists():
        pytest.skip("not a git checkout: the file list comes from git")
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=REPO,
        capture_output=True,
        check=True,
    ).stdout
    return sorted({p for p in out.decode().split("\0") if p})


def read_text(path: Path) -> str | None:
    """The file's text, or None for a binary file (a NUL byte, or not UTF-8) or a file gone from the tree."""
    try:
        data = path.read_bytes()
    except (FileNotFoundError, IsADirectoryError):
        return None
    if b"\0" in data[:8192]:
        return None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return None


def offending_lines(name: str, text: str) -> list[str]:
    """``name:line: match`` for every forbidden path in ``text`` that :data:`ALLOWED` does not list for ``name``."""
    allowed = ALLOWED.get(name, set())
    hits = []
    for number, line in enumerate(text.splitlines(), 1):
        rest = line
        for token in sorted(allowed, key=len, reverse=True):
            rest = rest.replace(token, "")
        for m in FORBIDDEN.finditer(rest):
            hits.append(f"{name}:{number}: {m.group(0)!r} in {line.strip()[:100]!r}")
        if name not in HISTORY:
            hits += [f"{name}:{number}: cites {m.group(0)} (now docs/prototype.md)" for m in RETIRED.finditer(rest)]
    return hits


def test_no_file_cites_a_path_outside_the_repository():
    files = repository_files()
    assert len(files) > 100  # the whole tree, not an empty listing
    hits = []
    for name in files:
        text = read_text(REPO / name)
        if text is not None:
            hits += offending_lines(name, text)
    assert not hits, "paths outside the repository (cite a repo-relative docs/ page instead):\n" + "\n".join(hits)


def test_every_allowed_exception_is_still_used():
    """An entry of ALLOWED whose string left its file is stale: remove it so it cannot hide a new citation."""
    stale = []
    for name, tokens in ALLOWED.items():
        text = read_text(REPO / name) or ""
        stale += [f"{name}: {t!r}" for t in tokens if t not in text]
    assert not stale, "stale ALLOWED entries:\n" + "\n".join(stale)


@pytest.mark.parametrize(
    "line",
    [
        "see ``/work/shared/fmi-notes.md``",
        "the numbers agree with `../shared/feasibility.md`",
        "data in /home/alice/aircraft.csv",
        "a copy in /Users/bob/notes",
        "cosim build --dest /tmp/fmus plant",
        "as in feasibility.md",
    ],
)
def test_a_new_citation_outside_the_repository_fails(line):
    assert offending_lines("fmus/plant/example.py", f"header\n{line}\n")


def test_the_allow_list_is_per_file_and_per_string():
    assert not offending_lines("docs/reliability.md", "nothing extracted: '/tmp/evil.txt' is an absolute path")
    assert offending_lines("docs/user-guide.md", "nothing extracted: '/tmp/evil.txt' is an absolute path")
    assert offending_lines("docs/reliability.md", "results in /tmp/run.csv")
