"""Self-contained FMUs (``fmus.runtime``) run on a machine with no Python installed.

Each project FMU is built as usual (self-loading), given its own runtime by :func:`fmus.runtime.self_contained_fmu`
and unpacked. The C host of ``test_c_host.py`` (``c_host/fmu_host.c``) then runs it in a private user and mount
namespace (``unshare -rm``) in which every Python of this machine is covered: an empty tmpfs over each
installation folder (the build interpreter's prefix and its pyenv root, the virtual environment, every
``lib/python3*``), ``/dev/null`` over each ``libpython3*`` and ``python3*`` program; under ``env -i``. Its
outputs must equal fmpy's run of the same FMU in this process bit for bit. A default (self-loading) FMU in the
same namespace must fail to find a Python: the hiding is real.

Skipped, with the reason, where the machine cannot make such a namespace (no ``unshare``, user namespaces or
tmpfs mounts forbidden) or has no C compiler.
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from test_c_host import (  # the same cases, host command line and fmpy reference as the C host tests
    SAVE_STEP,
    STATE_CASES,
    HostRun,
    assert_clean_exit,
    fmu_host,  # noqa: F401 (the module fixture compiling the C host)
    host_command,
    make_case,
    run_fmpy,
)

from fmus import runtime
from fmus.build import FMUS

FMUS_TESTED = sorted(STATE_CASES)  # every project FMU the C host tests drive
NUMPY_FMUS = {"plant", "sensors"}  # whose models import numpy (sensors: numpy.random for the noise)
HIDE_DIRS = ("/usr/lib/python3*", "/usr/lib64/python3*", "/usr/local/lib/python3*")
HIDE_FILES = (
    "/usr/lib/*/libpython3*",
    "/usr/lib/libpython3*",
    "/usr/local/lib/libpython3*",
    "/usr/bin/python3*",
    "/usr/local/bin/python3*",
)


# ------------------------------------------------------------------------------------ the hidden Python


def python_installations() -> tuple[list[str], list[str]]:
    """(folders, files) through which this machine offers a Python: covered in the namespace."""
    prefixes = {Path(sys.base_prefix), Path(sys.prefix), Path(sysconfig.get_config_var("LIBDIR") or sys.prefix)}
    prefixes |= {p.parents[1] for p in list(prefixes) if p.parent.name == "versions"}  # pyenv: all its versions
    dirs = {str(p.resolve()) for p in prefixes if p.is_dir()}
    dirs |= {d for pattern in HIDE_DIRS for d in glob.glob(pattern) if os.path.isdir(d)}
    dirs = {d for d in dirs if not any(d.startswith(o + "/") for o in dirs)}  # an outer tmpfs hides the inner
    files = {f for pattern in HIDE_FILES for f in glob.glob(pattern) if os.path.isfile(f)}  # follows links
    files = {f for f in files if not any(os.path.realpath(f).startswith(d + "/") for d in dirs)}
    return sorted(dirs), sorted(files)


def hiding_script() -> str:
    dirs, files = python_installations()
    mounts = [f"mount --bind /dev/null '{f}'" for f in files] + [f"mount -t tmpfs none '{d}'" for d in dirs]
    return " && ".join([*mounts, 'exec env -i "$@"'])


@pytest.fixture(scope="module")
def without_python():
    """``without_python(cmd) -> CompletedProcess``: ``cmd`` under ``env -i`` with every Python hidden."""
    if shutil.which("unshare") is None:
        pytest.skip("unshare not found (util-linux): cannot hide the build interpreter")
    probe = subprocess.run(
        ["unshare", "-rm", "sh", "-c", hiding_script(), "sh", "true"], capture_output=True, text=True
    )
    if probe.returncode != 0:
        pytest.skip(f"cannot hide the Python installations in a mount namespace: {probe.stderr.strip()[-300:]}")

    def _run(cmd: list[str]) -> subprocess.CompletedProcess:
        return subprocess.run(
            ["unshare", "-rm", "sh", "-c", hiding_script(), "sh", *cmd], capture_output=True, text=True, timeout=300
        )

    return _run


# ------------------------------------------------------------------------------------------ the FMUs


def unpack(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return folder


@pytest.fixture(scope="module")
def self_contained(build_fmu, tmp_path_factory):
    """``self_contained(name) -> (folder, model description, report)``: built, made self-contained, unpacked."""
    cache: dict[str, tuple] = {}

    def _make(name: str):
        if name not in cache:
            out = tmp_path_factory.mktemp(f"{name}_sc")
            fmu = out / f"{FMUS[name].model_identifier}.fmu"
            report = runtime.self_contained_fmu(build_fmu(name), fmu)
            cache[name] = (unpack(fmu, out / "tree"), read_model_description(str(fmu)), report)
        return cache[name]

    return _make


def host_run(without_python, exe: Path, folder: Path, md, case, extra: tuple[str, ...] = ()):
    done = without_python(host_command(exe, folder, md, case, extra))
    return HostRun(done.returncode, done.stdout, done.stderr)


# ----------------------------------------------------------------------------------------------- tests


@pytest.mark.parametrize("name", FMUS_TESTED)
def test_runs_with_no_python_installed_as_fmpy_does(name, self_contained, without_python, fmu_host):  # noqa: F811
    folder, md, _ = self_contained(name)
    case = make_case(STATE_CASES[name], md)
    run = host_run(without_python, fmu_host, folder, md, case)
    assert_clean_exit(run, f"{name}, self-contained, no Python installed")
    host = run.table()
    expected = run_fmpy(folder, md, case)
    assert host.shape == expected.shape and np.ptp(host[:, 1:], axis=0).max() > 0, f"{name}: outputs do not move"
    np.testing.assert_array_equal(host, expected, err_msg=f"{name}: the carried runtime differs from fmpy")


@pytest.mark.parametrize("name", FMUS_TESTED)
def test_state_round_trip_with_no_python_installed(name, self_contained, without_python, fmu_host):  # noqa: F811
    """fmi2Get/SetFMUstate and their serialization (pickle, carried) reproduce the run bit for bit."""
    folder, md, _ = self_contained(name)
    case = make_case(STATE_CASES[name], md)
    run = host_run(without_python, fmu_host, folder, md, case, ("--state-check", str(SAVE_STEP)))
    assert run.returncode != 3, f"{name}: restored state does not reproduce the run:\n{run.stderr[-2000:]}"
    assert_clean_exit(run, f"{name} --state-check, no Python installed")
    assert run.stderr.count("identical") == 2, run.stderr


def test_a_default_fmu_finds_no_python_there(build_fmu, without_python, fmu_host, tmp_path):  # noqa: F811
    """The namespace hides every Python: the self-loading FMU (no runtime of its own) cannot start."""
    folder = unpack(build_fmu("eso"), tmp_path / "eso")
    md = read_model_description(str(build_fmu("eso")))
    run = host_run(without_python, fmu_host, folder, md, make_case(STATE_CASES["eso"], md))
    assert run.returncode == 1, run.stderr
    assert "no usable Python" in run.stderr, run.stderr


def test_numpy_is_carried_only_where_imported(self_contained):
    for name in FMUS_TESTED:
        folder, _, report = self_contained(name)
        numpy = folder / runtime.RUNTIME / runtime.SITE / "numpy"
        assert report.needs_numpy == numpy.is_dir() == (name in NUMPY_FMUS), name


def test_runtime_is_pruned_precompiled_and_stripped(self_contained):
    folder, _, report = self_contained("plant")
    root = folder / runtime.RUNTIME
    files = [p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file()]
    dev = ("tests", "test", "idlelib", "tkinter", "ensurepip", "lib2to3", "pydoc_data", "f2py", "typing", "random")
    assert not [f for f in files if set(f.split("/")[:-1]) & set(dev)], "test suites or tools carried"
    assert not [f for f in files if f.endswith((".pyi", ".h", ".a"))], "stubs, headers or static libraries carried"
    assert [f for f in files if f.endswith(".py")] == [f"{runtime.STDLIB}/os.py"], "sources carried (os.py: landmark)"
    caches = {f.rsplit("/", 1)[0] for f in files if "/__pycache__/" in f}
    assert caches == {f"{runtime.STDLIB}/__pycache__"}, caches
    pycs = [root / f for f in files if f.endswith(".pyc")]
    assert len(pycs) > 100
    flags = {int.from_bytes(p.read_bytes()[4:8], "little") for p in pycs}
    assert flags == {1}, f"pyc flags {flags}: every carried pyc must be an unchecked-hash pyc (flags 1)"
    libpython = (root / "lib" / runtime.LIBPYTHON).read_bytes()
    assert b".symtab" not in libpython and b".debug_info" not in libpython, "libpython is not stripped"
    assert "encodings.utf_8" in report.modules and "math" in report.modules
    assert "_bz2" not in report.modules and "unicodedata" not in report.modules


def test_carried_objects_need_only_the_runtime_and_glibc(self_contained):
    """Run paths point inside the FMU; what is not carried is in the system set (glibc, libstdc++)."""
    folder, _, report = self_contained("plant")
    root = folder / runtime.RUNTIME
    for path in root.rglob("*.so*"):
        info = runtime.read_elf(path.read_bytes())
        assert info.runpath is None or info.runpath.startswith("$ORIGIN"), f"{path}: run path {info.runpath}"
    assert set(report.system_libraries) <= runtime.SYSTEM_LIBRARIES, report.system_libraries
    assert "lib/libffi.so.8" in report.libraries, report.libraries
    assert report.glibc.startswith("GLIBC_2.") and report.glibcxx.startswith("GLIBCXX_3.4"), report


def test_self_contained_fmu_is_byte_reproducible(build_fmu, self_contained, tmp_path):
    again = tmp_path / "again.fmu"
    runtime.self_contained_fmu(build_fmu("eso"), again)
    first = self_contained("eso")[2].tree
    assert first.read_bytes() == again.read_bytes(), "the same FMU made self-contained twice differs"


def test_a_pythonfmu_layout_fmu_is_refused(build_fmu, tmp_path):
    tree = unpack(build_fmu("eso"), tmp_path / "eso")
    shutil.rmtree(tree / runtime.PYTHONFMU_BINARIES)
    with pytest.raises(runtime.RuntimeBundleError, match="not in the self-loading layout"):
        runtime.make_self_contained(tree)


# -------------------------------------------------------------------------------------- the ELF patch

LIBRARY = "int answer(void) { return 42; }\n"


@pytest.fixture(scope="module")
def library_with_run_path(tmp_path_factory) -> bytes:
    """A tiny shared library whose DT_RUNPATH is a long absolute path, as the build interpreter's modules are."""
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not found: the run path test compiles a small library")
    folder = tmp_path_factory.mktemp("runpath")
    (folder / "answer.c").write_text(LIBRARY)
    out = folder / "libanswer.so"
    rpath = "-Wl,--enable-new-dtags,-rpath,/opt/a/long/prefix/lib"
    cmd = [gcc, "-shared", "-fPIC", "-o", str(out), str(folder / "answer.c"), rpath]
    subprocess.run(cmd, check=True, capture_output=True)
    return out.read_bytes()


def test_set_runpath_rewrites_in_place(library_with_run_path, tmp_path):
    assert runtime.read_elf(library_with_run_path).runpath == "/opt/a/long/prefix/lib"
    patched = runtime.set_runpath(library_with_run_path, "$ORIGIN/../..")
    assert len(patched) == len(library_with_run_path)
    assert runtime.read_elf(patched).runpath == "$ORIGIN/../.."
    path = tmp_path / "libanswer.so"
    path.write_bytes(patched)
    import ctypes

    assert ctypes.CDLL(str(path)).answer() == 42  # still a loadable library


def test_set_runpath_refuses_a_longer_path(library_with_run_path):
    with pytest.raises(ValueError, match="longer"):
        runtime.set_runpath(library_with_run_path, "$ORIGIN/" + "x" * 40)


def test_self_contained_fmu_stays_valid(self_contained):
    from fmpy.validation import validate_fmu

    for name in ("plant", "eso"):
        fmu = self_contained(name)[2].tree
        assert validate_fmu(str(fmu)) == [], fmu.name


# ------------------------------------------------------------------------------------------ cosim export


@pytest.fixture(scope="module")
def built(build_fmu) -> Path:
    (folder,) = {build_fmu(name).parent for name in FMUS}
    return folder


def test_export_self_contained_gives_every_fmu_a_runtime(built, tmp_path, monkeypatch, capsys):
    """The option's wiring (the runtime itself is tested above): each exported FMU, before models.ssp packs it."""
    from orchestrator.cli import main

    calls = []

    def fake(source: Path, dest: Path, needs_numpy=None):
        calls.append((source, dest))
        dest.write_bytes(dest.read_bytes())  # unchanged: the packing order is what is tested
        return None

    monkeypatch.setattr(runtime, "self_contained_fmu", fake)
    out = tmp_path / "dist"
    assert main(["export", str(out), "--fmus", str(built), "--self-contained"]) == 0
    assert "(self-contained)" in capsys.readouterr().out
    assert sorted(c[1].name for c in calls) == sorted(f"{s.model_identifier}.fmu" for s in FMUS.values())
    assert all(src == dst and dst.parent == out for src, dst in calls), calls
    assert "self-contained" in (out / "README.txt").read_text()


def test_export_self_contained_refuses_the_build_folder(built, capsys):
    from orchestrator.cli import main

    assert main(["export", str(built), "--fmus", str(built), "--self-contained"]) == 1
    assert "give another folder for --self-contained" in capsys.readouterr().err
