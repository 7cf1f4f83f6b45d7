"""Every command in the front page and the user documentation runs, so no example goes stale.

Documents: ``README.md``, ``docs/user-guide.md``, ``docs/architecture.md`` and ``docs/index.md`` (``DOCS``);
links also in the pages of ``LINKED`` (``docs/performance.md``'s generated block: ``test_performance_doc.py``).
Elsewhere: ``docs/other-tools.md``'s C-host recipe is run by ``tests/integration/test_c_host.py`` and its block
in ``docs/testing-fmus.md`` by ``tests/fmu/test_docs_example.py``; the other pages' examples are not run here.

Conventions, for whoever writes these pages:

- A fenced block with language ``sh``, ``bash`` or ``console`` is an example. ``sh``/``bash``: the whole block is
  one bash script (``set -euo pipefail``). ``console``: the lines starting with ``$ `` (and their backslash
  continuations) are the script; the other lines are output shown to the reader and are not checked.
- The blocks of one document run in order in one scratch working copy (``ssp/``, ``build/fmus/`` and
  ``models.ssp`` built from the current sources by the session fixtures), so a file written by one block can be
  read by the next. The venv's ``bin`` is on ``PATH``; ``cosim`` is ``cosim_shim.py``, the real CLI with long
  runs shortened: stop times capped at ``STOP_TIME`` and Monte Carlo samples at ``SAMPLES``.
- An HTML comment on the line just above a block (invisible on GitHub) changes how it is tested:
  ``<!-- doctest: exit 1 -->`` the block must exit 1 (an error shown on purpose);
  ``<!-- doctest: sub "OLD" "NEW" -->`` replaces text before running (e.g. a smaller grid; several with ``;``);
  ``<!-- doctest: file PATH -->`` the block (of any language) is not run but written to ``PATH`` in the working
  copy, for the blocks after it; ``<!-- doctest: run -->`` runs a ``python`` block;
  ``<!-- doctest: cluster -->`` starts a Dask scheduler and one worker and replaces ``CLUSTER`` by its address.
  Every ``python`` or ``xml`` block must be a ``file`` or ``run`` block: no example is left unchecked. (The
  guide's ``cosim export`` block gets ``--fmus build/fmus`` by ``sub``: without it the command takes the
  repository's own ``build/fmus`` and rebuilds it when stale, which a test must not do to the checkout.)
- ``make TARGET`` runs TARGET's recipe from the Makefile (and its prerequisites'), with ``$(PY)`` the venv's
  python; the ``.venv`` stamp prerequisite is not made (the test already runs in that venv). The one exemption is
  ``make test``: it is the suite this test belongs to, and CI runs it (``.ci/run``). ``make run``'s recipe is run
  by ``test_make_targets_of_the_docs`` (the indented block at the top of the README is not fenced).
- Inline code: ``cosim ...`` spans must parse with the real argument parser; ``make X`` spans name a target.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DOCS = ("README.md", "docs/user-guide.md", "docs/architecture.md", "docs/index.md")
# pages whose links are checked too (no runnable examples): the repository's own notes and the benchmark page
LINKED = DOCS + ("docs/aircraft-data.md", "docs/fmi-notes.md", "docs/prototype.md", "docs/performance.md")
SHELL = {"sh", "bash", "console"}
STOP_TIME = "0.2"  # s: enough for every documented command to initialize, take 200 steps and write its outputs
SAMPLES = "2"
CLUSTER = "tcp://scheduler-host:8786"
BLOCK_TIMEOUT = 300  # s; a hung command fails the test instead of blocking CI
EXEMPT_MAKE = {"test": "the suite this test belongs to; CI runs it (.ci/run)"}
SHIM = Path(__file__).with_name("cosim_shim.py")


# ------------------------------------------------------------------------------------------- reading


@dataclass
class Block:
    doc: str
    line: int  # 1-based line of the opening fence
    lang: str
    text: str
    directives: list[list[str]] = field(default_factory=list)

    def directive(self, name: str) -> list[str] | None:
        return next((d[1:] for d in self.directives if d[0] == name), None)


def _directives(line: str) -> list[list[str]]:
    m = re.fullmatch(r"\s*<!--\s*doctest:(.*)-->\s*", line)
    if not m:
        return []
    lexer = shlex.shlex(m.group(1), posix=True, punctuation_chars=";")
    lexer.whitespace_split = True
    groups: list[list[str]] = [[]]
    for token in lexer:
        if token == ";":
            groups.append([])
        else:
            groups[-1].append(token)
    return [g for g in groups if g]


def read_blocks(doc: str) -> list[Block]:
    """The fenced code blocks of ``doc`` with the directives of the comment just above each."""
    lines = (REPO / doc).read_text(encoding="utf-8").splitlines()
    blocks, fence, start = [], None, 0
    for i, line in enumerate(lines):
        stripped = line.strip()
        if fence is None:
            m = re.match(r"(`{3,}|~{3,})\s*([\w+-]*)", stripped)
            if m:
                fence, start = m.group(1), i
                lang = m.group(2).lower()
        elif stripped.startswith(fence) and not stripped.strip(fence[0]):
            marker = _directives(lines[start - 1]) if start else []
            blocks.append(Block(doc, start + 1, lang, "\n".join(lines[start + 1 : i]) + "\n", marker))
            fence = None
    assert fence is None, f"{doc}:{start + 1}: unclosed code fence"
    return blocks


def console_script(text: str) -> str:
    """The commands of a ``console`` block: ``$ `` lines and their backslash continuations."""
    out, continued = [], False
    for line in text.splitlines():
        if continued or line.startswith("$ "):
            out.append(line[2:] if not continued else line)
            continued = line.endswith("\\")
    return "\n".join(out) + "\n"


def prose(doc: str) -> str:
    """The document without its fenced blocks (where inline code lives)."""
    text = (REPO / doc).read_text(encoding="utf-8")
    return re.sub(r"^\s*(`{3,}|~{3,}).*?^\s*\1\s*$", "", text, flags=re.S | re.M)


# ---------------------------------------------------------------------------------------- make targets


def makefile_rules() -> dict[str, tuple[list[str], list[str]]]:
    """target -> (prerequisites, recipe lines) of the project's Makefile."""
    rules: dict[str, tuple[list[str], list[str]]] = {}
    current = None
    for line in (REPO / "Makefile").read_text().splitlines():
        if line.startswith("\t") and current:
            rules[current][1].append(line[1:])
            continue
        m = re.match(r"([A-Za-z0-9_.$()/-]+)\s*:(?!=)\s*(.*)$", line)
        current = m.group(1) if m and not line.startswith(".") else None
        if current:
            rules[current] = (m.group(2).split(), [])
    return rules


def make_recipe(target: str, rules: dict, done: set[str] | None = None) -> list[str]:
    """Shell lines that ``make TARGET`` runs, prerequisites first (each once), for the working copy's shell.

    ``done``: targets already made (and updated with those made now), as within one ``make`` invocation.
    """
    done = set() if done is None else done
    if target in EXEMPT_MAKE:
        return [f": 'make {target}' is not run here: {EXEMPT_MAKE[target]}"]
    assert target in rules, f"make {target}: no such target in the Makefile (targets: {', '.join(sorted(rules))})"
    deps, recipe = rules[target]
    out = []
    for dep in deps:
        if not dep.startswith("$(") and dep not in done:  # $(STAMP): the venv, which this test runs in
            out += make_recipe(dep, rules, done)
    for line in recipe:
        line = line.lstrip("@-").replace("$(PY) -m orchestrator", "cosim").replace("$(PY)", "python")
        out.append(line.replace("$$", "$"))
    done.add(target)
    return out


def expand_make(script: str, rules: dict) -> str:
    def one(m: re.Match) -> str:
        return "\n".join(m.group(1) + line for line in make_recipe(m.group(2), rules))

    return re.sub(r"^([ \t]*)make[ \t]+([\w-]+)[ \t]*(?:#.*)?$", one, script, flags=re.M)


# ------------------------------------------------------------------------------------- working copy


@pytest.fixture
def work(tmp_path, built_fmus, built_ssp) -> Path:
    """A scratch copy of what the documented commands use, with the shortened ``cosim`` first on PATH."""
    work = tmp_path / "work"
    shutil.copytree(REPO / "ssp", work / "ssp")
    (work / "build" / "fmus").mkdir(parents=True)
    for path in built_fmus.values():
        shutil.copy2(path, work / "build" / "fmus" / path.name)
    shutil.copy2(built_ssp, work / "models.ssp")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    shim = bin_dir / "cosim"
    shim.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} {shlex.quote(str(SHIM))} "$@"\n')
    shim.chmod(0o755)
    return work


def shell_env(work: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONHOME", "MPLBACKEND")}
    venv_bin = str(Path(sys.executable).parent)
    env["PATH"] = os.pathsep.join([str(work.parent / "bin"), venv_bin, env.get("PATH", "")])
    env.update(MPLBACKEND="Agg", COSIM_DOCTEST_STOP_TIME=STOP_TIME, COSIM_DOCTEST_SAMPLES=SAMPLES)
    return env


@contextlib.contextmanager
def dask_cluster(work: Path, env: dict) -> Iterator[str]:
    """A Dask scheduler and one single-threaded worker on localhost, as docs/user-guide.md tells users to start."""
    info = work.parent / "scheduler.json"
    common = dict(cwd=work, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    procs = [
        subprocess.Popen(
            ["dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--scheduler-file", str(info)]
            + ["--no-dashboard"],
            **common,
        )
    ]
    try:
        deadline = time.monotonic() + 60
        while not (info.is_file() and info.stat().st_size) and time.monotonic() < deadline:
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        worker = ["dask", "worker", address, "--nthreads", "1", "--nworkers", "1", "--no-dashboard"]
        procs.append(subprocess.Popen(worker, **common))
        yield address
    finally:
        for p in reversed(procs):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)  # its own session: the nanny and worker processes go too
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def run_script(block: Block, script: str, work: Path, env: dict) -> None:
    expected = int((block.directive("exit") or ["0"])[0])
    t0 = time.perf_counter()
    proc = subprocess.run(
        ["bash", "-c", "set -euxo pipefail\n" + script],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=BLOCK_TIMEOUT,
    )
    print(f"{block.doc}:{block.line}: {time.perf_counter() - t0:.1f} s")  # shown by pytest -s or on failure
    if proc.returncode != expected:
        tail = "\n".join(proc.stderr.splitlines()[-40:])
        pytest.fail(
            f"{block.doc}:{block.line}: the block exited {proc.returncode}, expected {expected}\n"
            f"--- script\n{script}--- stdout (end)\n{proc.stdout[-2000:]}\n--- stderr (end; '+' lines are "
            f"the commands)\n{tail}",
            pytrace=False,
        )


def run_block(block: Block, work: Path, env: dict, rules: dict) -> None:
    where = f"{block.doc}:{block.line}"
    target = block.directive("file")
    if target is not None:
        path = work / target[0]
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(block.text, encoding="utf-8")
        return
    if block.lang == "python":
        assert block.directive("run") is not None, f"{where}: a python block must be marked 'file PATH' or 'run'"
        script = work.parent / f"block_{block.line}.py"
        script.write_text(block.text, encoding="utf-8")
        run_script(block, f"python {shlex.quote(str(script))}\n", work, env)
        return
    if block.lang not in SHELL:
        assert block.lang in ("", "text"), f"{where}: a {block.lang} block must be marked 'file PATH'"
        return  # output or a diagram shown to the reader
    script = console_script(block.text) if block.lang == "console" else block.text
    for directive in block.directives:
        if directive[0] == "sub":
            assert directive[1] in script, f"{where}: sub {directive[1]!r}: not in the block"
            script = script.replace(directive[1], directive[2])
    script = expand_make(script, rules)
    if block.directive("cluster") is not None:
        assert CLUSTER in script, f"{where}: 'cluster' but no {CLUSTER} in the block"
        if importlib.util.find_spec("distributed") is None:  # the 'cluster' extra, not part of 'dev'
            warnings.warn(
                f"{where}: not run: Dask distributed is not installed (pip install '.[cluster]')", stacklevel=2
            )
            return
        with dask_cluster(work, env) as address:
            run_script(block, script.replace(CLUSTER, address), work, env)
    else:
        run_script(block, script, work, env)


# ------------------------------------------------------------------------------------------------ tests


@pytest.mark.parametrize("doc", DOCS)
def test_shell_blocks_run(doc, work):
    """Every block of ``doc``, in order; each must exit 0 (or its ``exit N``)."""
    env, rules = shell_env(work), makefile_rules()
    for block in read_blocks(doc):
        run_block(block, work, env, rules)


def _make_targets(doc: str) -> set[str]:
    """Targets of ``make X`` in inline code, fenced blocks and indented code lines of ``doc``."""
    text = (REPO / doc).read_text(encoding="utf-8")
    code = "\n".join(b.text for b in read_blocks(doc)) + "\n" + "\n".join(re.findall(r"^ {4,}(.*)$", text, re.M))
    return set(re.findall(r"`make ([\w-]+)`", text)) | set(re.findall(r"^\s*make ([\w-]+)", code, re.M))


def test_make_targets_of_the_docs(work):
    """Every ``make X`` the documents show exists; run's, figure's and docs' recipes run (build: the fixtures)."""
    rules = makefile_rules()
    mentioned = set().union(*(_make_targets(doc) for doc in DOCS))
    missing = sorted(t for t in mentioned if t not in rules)
    assert not missing, f"the docs mention make targets the Makefile lacks: {missing}"
    assert {"run", "test", "docs", "figure"} <= mentioned
    done = {"build"}  # the session fixtures built the FMUs and models.ssp from the same sources
    lines = [line for target in ("run", "figure", "docs") for line in make_recipe(target, rules, done)]
    run_script(Block("Makefile", 0, "sh", ""), "\n".join(lines) + "\n", work, shell_env(work))
    assert (work / "results" / "default_attitude.png").is_file()
    assert (work / "docs" / "figures" / "run_attitude.png").is_file()
    for page in (REPO / "docs" / "reference").glob("*.md"):
        assert (work / "docs" / "reference" / page.name).read_text() == page.read_text(), f"make docs: {page.name}"


@pytest.mark.parametrize("doc", DOCS)
def test_inline_cosim_commands_parse(doc, capsys):
    """Inline ``cosim ...`` examples (the README's table) use subcommands and options that exist."""
    from orchestrator.cli import build_parser

    parser = build_parser()
    commands = next(a.choices for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for span in re.findall(r"`(cosim [^`]+)`", prose(doc)):
        words = shlex.split(span)
        if "..." in words:
            continue
        assert words[1] in commands, f"{doc}: `{span}`: no subcommand {words[1]!r}"
        if len(words) > 2:
            try:
                parser.parse_args(words[1:])
            except SystemExit:
                pytest.fail(f"{doc}: `{span}` does not parse: {capsys.readouterr().err.strip()}", pytrace=False)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"[`*_]|\[([^\]]*)\]\([^)]*\)", r"\1", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(path: Path) -> set[str]:
    text = re.sub(r"^\s*(`{3,}).*?^\s*\1\s*$", "", path.read_text(encoding="utf-8"), flags=re.S | re.M)
    return {_slug(h) for h in re.findall(r"^#{1,6} (.+)$", text, flags=re.M)}


@pytest.mark.parametrize("doc", LINKED)
def test_links_resolve(doc):
    """Every relative link and image of ``doc`` points at a file that exists, and at a heading that exists."""
    base = (REPO / doc).parent
    for target in re.findall(r"\]\(([^)\s]+)\)", prose(doc)):
        if re.match(r"[a-z]+://|mailto:", target):
            continue
        file, _, anchor = target.partition("#")
        path = (base / file).resolve() if file else REPO / doc
        assert path.exists(), f"{doc}: link {target}: {path.relative_to(REPO)} does not exist"
        if anchor and path.suffix == ".md":
            assert anchor in _anchors(path), f"{doc}: link {target}: no heading with anchor #{anchor}"


def test_readme_results_are_quoted_from_the_reproduction_report():
    """The README's Results tables copy generated reports cell by cell: the claims table docs/reproduction.md
    (``cosim reproduce``), the table between the robustness markers docs/robustness.md (``cosim robustness``)."""
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("\n## Results\n", 1)[1].split("\n## ", 1)[0]
    claims, _, rest = section.partition("<!-- robustness:begin")
    robustness = rest.split("<!-- robustness:end", 1)[0]
    for part, page in ((claims, "reproduction.md"), (robustness, "robustness.md")):
        report = (REPO / "docs" / page).read_text(encoding="utf-8")
        rows = [ln for ln in part.splitlines() if ln.startswith("| ") and not ln.startswith(("| claim", "| law"))]
        assert len(rows) >= 4, page
        for row in rows:
            for cell in (c.strip() for c in row.strip("|").split(" | ")):
                assert cell in report, f"README Results: {cell!r} is not in docs/{page}; copy it from there"


# ------------------------------------------------------------------------------- the harness itself


def test_the_harness_fails_a_broken_example_and_honours_exit(work):
    env, rules = shell_env(work), makefile_rules()
    broken = Block("x.md", 1, "sh", "cosim info models.ssp\ncosim run models.ssp --no-such-option\n")
    with pytest.raises(pytest.fail.Exception, match="exited 2, expected 0"):
        run_block(broken, work, env, rules)
    run_block(
        Block("x.md", 1, "sh", "cosim run models.ssp --param controller.nosuch=1\n", [["exit", "1"]]), work, env, rules
    )
    with pytest.raises(AssertionError, match="must be marked"):
        run_block(Block("x.md", 1, "python", "print(1)\n"), work, env, rules)
    with pytest.raises(AssertionError, match="no such target"):
        expand_make("make nosuch\n", rules)


def test_the_shim_only_shortens(monkeypatch):
    monkeypatch.syspath_prepend(str(SHIM.parent))
    from cosim_shim import shorten

    monkeypatch.setenv("COSIM_DOCTEST_STOP_TIME", "0.2")
    monkeypatch.setenv("COSIM_DOCTEST_SAMPLES", "2")
    assert shorten(["scenario"]) == ["scenario", "--stop-time", "0.2"]
    assert shorten(["run", "m.ssp", "--stop-time", "0.1"]) == ["run", "m.ssp", "--stop-time", "0.1"]
    assert shorten(["run", "m.ssp", "--stop-time=10", "-q"]) == ["run", "m.ssp", "--stop-time", "0.2", "-q"]
    assert shorten(["montecarlo", "m.ssp", "-n", "1000"]) == ["montecarlo", "m.ssp", "-n", "2", "--stop-time", "0.2"]
    assert shorten(["scenario", "--list"]) == ["scenario", "--list"]
    assert shorten(["info", "m.ssp"]) == ["info", "m.ssp"]


def test_the_architecture_names_functions_that_exist():
    """``path``: ``name`` pairs of docs/architecture.md's equation table are defined in that file."""
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    pairs = 0
    for part in re.findall(r"`([\w/]+\.py)`: ((?:`\w+`(?: \([^)]*\))?(?:, )?)+)", text):
        source = (REPO / part[0]).read_text(encoding="utf-8")
        for name in re.findall(r"`(\w+)`", re.sub(r"\([^)]*\)", "", part[1])):  # (`use_eso` true) is no name
            pairs += 1
            assert re.search(rf"^(def|class) {name}\b", source, re.M), f"architecture.md: {part[0]} has no {name}"
    assert pairs >= 25


def _equation_rows() -> list[list[str]]:
    text = (REPO / "docs" / "architecture.md").read_text(encoding="utf-8")
    section = text.split("## Where the paper's equations live", 1)[1].split("\n## ", 1)[0]
    rows = [re.split(r"(?<!\\)\|", line)[1:-1] for line in section.splitlines() if line.startswith("| eq")]
    return [[cell.strip() for cell in row] for row in rows]


def test_the_equation_table_points_at_what_the_fmus_run():
    """Every ``fmus/`` file in the "FMU runs" column is bundled into an FMU (``fmus.build.FMUS``); every file in
    the reference column is in tests/reference/ (test-only code never ships)."""
    from fmus.build import FMUS, bundled_sources

    shipped = {p.resolve() for spec in FMUS.values() for p in bundled_sources(spec).values()}
    rows = _equation_rows()
    assert len(rows) >= 12, "docs/architecture.md: the equation table was not found"
    for _paper, _what, runs, reference in rows:
        for path in re.findall(r"`(fmus/[\w/]+\.py)`", runs):
            assert (REPO / path).resolve() in shipped, f"architecture.md: {path} is not in any FMU (fmus.build.FMUS)"
        for path in re.findall(r"`([\w/]+\.py)`", reference):
            assert path.startswith("tests/reference/"), f"architecture.md: reference {path} is not in tests/reference"
            assert (REPO / path).resolve() not in shipped
