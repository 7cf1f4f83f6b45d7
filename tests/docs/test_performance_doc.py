"""docs/performance.md quotes what the benchmarks print, and its prose quotes only that.

The page's ``bench`` and ``instructions`` blocks are written by ``python -m benchmarks.bench --markdown
docs/performance.md`` and ``python -m benchmarks.instructions --markdown docs/performance.md``
(:mod:`benchmarks.docblock`); the benchmarks take minutes, so this test does not rerun them. It checks that each
block has the structure the benchmark prints (its section headings in order, its configuration lines, its ratio
lines) and that every decimal number of the section that discusses the run, "Reading the run above", appears in
the ``bench`` block: an edited block with stale prose fails here.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from benchmarks import bench, instructions
from benchmarks.docblock import DocBlockError, read_block, render_block, replace_block

REPO = Path(__file__).resolve().parents[2]
PAGE = REPO / "docs" / "performance.md"
NUMBER = re.compile(r"(?<![\d.])\d+\.\d+(?![\d.])")


@pytest.fixture(scope="module")
def page() -> str:
    return PAGE.read_text(encoding="utf-8")


def section(text: str, heading: str) -> str:
    """The prose of ``## heading`` up to the next heading of the same level (code blocks removed)."""
    body = text.split(f"\n## {heading}\n", 1)[1].split("\n## ", 1)[0]
    return re.sub(r"```.*?```", "", body, flags=re.S)


def test_bench_block_has_the_sections_and_configurations_bench_prints(page):
    lines = read_block(page, "bench")
    headings = [line for line in lines if line.startswith("#")]
    assert len(headings) == len(bench.SECTIONS)
    for line, start in zip(headings, bench.SECTIONS, strict=True):
        assert line.startswith(start), f"{line!r} should start with {start!r} (the order bench.py prints)"
    starts = [line[: len(label)] for line in lines for label in bench.CONFIGURATIONS.values()]
    for label in bench.CONFIGURATIONS.values():
        assert label in starts, f"configuration line {label!r} missing from the bench block"
    assert any(line.startswith("ratios: 1/2 = ") for line in lines)
    assert any(line.startswith("wall target: 1 = ") for line in lines)
    assert lines[-1].startswith("(benchmark took ")


def test_instructions_block_has_one_line_per_configuration(page):
    lines = read_block(page, "instructions")
    assert lines[0].startswith("instructions per step, ")
    configs = [re.fullmatch(r"(\w+)\s+\d+\.\d k", line).group(1) for line in lines[1:]]
    assert configs == list(instructions.CONFIGS)


def test_numbers_quoted_about_the_run_are_in_the_block(page):
    block = "\n".join(read_block(page, "bench"))
    quoted = NUMBER.findall(section(page, "Reading the run above"))
    assert len(quoted) >= 10  # the section does quote the run
    in_block = set(NUMBER.findall(block))
    missing = sorted({x for x in quoted if x not in in_block})
    assert not missing, f"docs/performance.md quotes numbers that the bench block does not print: {missing}"


def test_instruction_counts_quoted_are_in_the_block(page):
    block = set(NUMBER.findall("\n".join(read_block(page, "instructions"))))
    prose = section(page, "Instructions per step")
    first = prose.split("The same command on the code before")[0]  # the later sentence quotes an older run
    quoted = [x for x in NUMBER.findall(first) if not x.startswith("1.0")]  # 1.02x: a ratio, not a count
    assert quoted and set(quoted) <= block, quoted


def test_replace_block_rewrites_only_the_block(tmp_path):
    path = tmp_path / "page.md"
    path.write_text("intro\n\n<!-- bench:begin -->\n```text\nold\n```\n<!-- bench:end -->\n\nafter: 1.5 s\n")
    replace_block(path, "bench", ["# new run   ", "x  1.000", "", ""])
    text = path.read_text()
    assert text.startswith("intro\n\n<!-- bench:begin -->\n") and text.endswith("<!-- bench:end -->\n\nafter: 1.5 s\n")
    assert read_block(text, "bench") == ["# new run", "x  1.000"]
    assert render_block(["a "]) == "```text\na\n```\n"


def test_a_page_without_the_block_is_refused_untouched(tmp_path):
    path = tmp_path / "page.md"
    path.write_text("no block here\n")
    with pytest.raises(DocBlockError, match="found 0"):
        replace_block(path, "bench", ["x"])
    assert path.read_text() == "no block here\n"
