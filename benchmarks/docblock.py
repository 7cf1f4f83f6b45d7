"""Generated blocks in Markdown pages: a benchmark's printed output between two HTML comment markers.

``docs/performance.md`` quotes what ``benchmarks.bench`` and ``benchmarks.instructions`` print. The quote sits
between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->`` (invisible on GitHub) as a ``text`` code block, so a
benchmark run with ``--markdown docs/performance.md`` replaces it in place and leaves the prose around it alone;
``tests/docs/test_performance_doc.py`` reads the block back with :func:`read_block`.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path


class DocBlockError(ValueError):
    """A page has no block of that name, or more than one."""


def _pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"(<!-- {re.escape(name)}:begin -->\n)(.*?)(<!-- {re.escape(name)}:end -->)", re.S)


def render_block(lines: Sequence[str]) -> str:
    """The fenced ``text`` block holding ``lines`` (trailing blanks dropped), as it stands between the markers."""
    body = list(lines)
    while body and not body[-1].strip():
        body.pop()
    return "```text\n" + "\n".join(line.rstrip() for line in body) + "\n```\n"


def read_block(text: str, name: str) -> list[str]:
    """The lines inside block ``name`` of the page ``text``, without the fence."""
    found = _pattern(name).findall(text)
    if len(found) != 1:
        raise DocBlockError(f"expected one '<!-- {name}:begin -->' ... '<!-- {name}:end -->' block, found {len(found)}")
    inner = found[0][1].strip("\n").splitlines()
    if len(inner) < 2 or inner[0] != "```text" or inner[-1] != "```":
        raise DocBlockError(f"block {name!r} must hold exactly one ```text fenced block")
    return inner[1:-1]


def replace_block(path: Path, name: str, lines: Sequence[str]) -> None:
    """Rewrite block ``name`` of the Markdown file ``path`` with ``lines``; the rest of the file is unchanged."""
    text = Path(path).read_text(encoding="utf-8")
    read_block(text, name)  # exactly one well-formed block, or a clear error before anything is written
    new = _pattern(name).sub(lambda m: m.group(1) + render_block(lines) + m.group(3), text)
    Path(path).write_text(new, encoding="utf-8")
