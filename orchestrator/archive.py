"""Safe handling of zip archives (``.ssp`` and ``.fmu``) and of the temporary directory they unpack into.

Refused, with a clear message and before anything is written: entries whose path is absolute, has a drive letter,
a ``..`` component or a NUL byte; symbolic links and other non-regular entries; archives that would unpack to
more than :attr:`ArchiveLimits.max_total_bytes` or hold an entry compressed more than
:attr:`ArchiveLimits.max_ratio` times (a zip bomb); archives whose end record declares more entries than
:attr:`ArchiveLimits.max_entries`, before the central directory is parsed. Extraction also counts the bytes
actually written, so a header that lies about sizes cannot get past the limits. The size limit is one budget for
everything a :class:`Workspace` unpacks (an SSP and the FMUs inside it together).

Every workspace lives under a folder whose path is plain ASCII (:func:`temp_root`): FMU runtimes turn the
extraction path into a ``file:`` URI and some decode it badly (pythonfmu decodes only ``%20``), so a ``+``, ``#``,
``%``, ``^``, a space or a non-ASCII character in ``$TMPDIR`` would make them look for their resources elsewhere.
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import struct
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

from .errors import CosimError, SspError

TEMP_PREFIX = "cosim-"
TEMP_ENV = "COSIM_TMPDIR"  # the folder for workspaces, if set (the supervisor sets it for its child)
FALLBACK_TEMP_DIRS = ("/tmp", "/var/tmp")  # when the temporary folder's path is not plain ASCII
_SAFE_PATH = re.compile(r"[A-Za-z0-9_./-]+")
_DRIVE = re.compile(r"^[A-Za-z]:")
_CHUNK = 1 << 16


@dataclass(frozen=True)
class ArchiveLimits:
    """Limits against zip bombs, per archive.

    Attributes
    ----------
    max_total_bytes : int
        Largest total unpacked size [bytes] (default 2 GiB).
    max_ratio : float
        Largest compression ratio (unpacked / packed size) of one entry larger than ``ratio_min_bytes``.
    ratio_min_bytes : int
        Entries up to this size [bytes] are not ratio-checked (small text files compress very well; deflate's
        best is about 1030, so a genuine entry is never refused at the default ratio).
    max_entries : int
        Largest number of entries; also bounds the central directory's size (``max_entries`` KiB).
    """

    max_total_bytes: int = 2 * 1024**3
    max_ratio: float = 1000.0
    ratio_min_bytes: int = 1 << 20
    max_entries: int = 50_000


DEFAULT_LIMITS = ArchiveLimits()


def _entry_problem(info: zipfile.ZipInfo) -> str | None:
    """Why an entry must not be extracted, or None when it is a plain, relative, in-tree path."""
    name = info.orig_filename
    if "\x00" in name:
        return "contains a NUL byte"
    if name.startswith(("/", "\\")):
        return "is an absolute path"
    parts = re.split(r"[/\\]", name)
    if _DRIVE.match(name) or ":" in parts[0]:
        return "has a drive letter or device name"
    if ".." in parts:
        return "contains '..'"
    mode = info.external_attr >> 16
    if info.create_system == 3 and mode:  # Unix permissions are only meaningful from Unix tools
        kind = stat.S_IFMT(mode)
        if kind == stat.S_IFLNK:
            return "is a symbolic link"
        if kind not in (0, stat.S_IFREG, stat.S_IFDIR):
            return "is not a regular file or directory"
    return None


_EOCD = struct.Struct("<4s4H2LH")  # end of central directory record (22 bytes + comment)
_ZIP64_LOCATOR = struct.Struct("<4sLQL")  # 20 bytes, just before the end record
_ZIP64_EOCD = struct.Struct("<4sQ2H2L4Q")


def declared_entries(f) -> tuple[int, int] | None:
    """``(entries, central directory size [bytes])`` from a zip file's end record, or None when it has none.

    Reads at most the last 64 KiB (+ the ZIP64 record): a cheap look before :class:`zipfile.ZipFile` parses the
    whole central directory (a million entries cost seconds and hundreds of MiB).
    """
    size = f.seek(0, os.SEEK_END)
    tail_len = min(size, _EOCD.size + 0xFFFF)
    f.seek(size - tail_len)
    tail = f.read(tail_len)
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < _EOCD.size:
        return None
    _, _, _, _, entries, cd_size, _, _ = _EOCD.unpack_from(tail, at)
    if entries == 0xFFFF or cd_size == 0xFFFFFFFF:  # ZIP64: the counts are in the ZIP64 end record
        loc = at - _ZIP64_LOCATOR.size
        if loc >= 0 and tail[loc : loc + 4] == b"PK\x06\x07":
            _, _, offset, _ = _ZIP64_LOCATOR.unpack_from(tail, loc)
            f.seek(offset)
            record = f.read(_ZIP64_EOCD.size)
            if len(record) == _ZIP64_EOCD.size and record[:4] == b"PK\x06\x06":
                fields = _ZIP64_EOCD.unpack(record)
                entries, cd_size = fields[7], fields[8]
    return entries, cd_size


def open_archive(path: Path, label: str, limits: ArchiveLimits = DEFAULT_LIMITS) -> zipfile.ZipFile:
    """Open ``path`` as a zip file or raise :class:`SspError` saying it is not one (or declares too many entries)."""
    try:
        with open(path, "rb") as f:
            declared = declared_entries(f)
        if declared is not None:
            entries, cd_size = declared
            if entries > limits.max_entries or cd_size > limits.max_entries * 1024:
                raise SspError(
                    f"{label}: the archive declares {entries} entries ({cd_size / 2**20:.1f} MiB of directory), "
                    f"more than the limit of {limits.max_entries}; refused before reading them"
                )
        return zipfile.ZipFile(path)
    except FileNotFoundError:
        raise SspError(f"{label}: file not found") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise SspError(f"{label}: not a zip archive ({exc})") from None


class UnpackBudget:
    """Bytes unpacked so far by one :class:`Workspace` (the SSP and every FMU in it): one size limit for all."""

    def __init__(self) -> None:
        self.used = 0

    def remaining(self, limits: ArchiveLimits) -> int:
        return max(0, limits.max_total_bytes - self.used)


def check_archive(
    zf: zipfile.ZipFile, label: str, limits: ArchiveLimits = DEFAULT_LIMITS, budget: UnpackBudget | None = None
) -> list[zipfile.ZipInfo]:
    """Validate every entry of an open archive against the path rules and ``limits``; return the entries.

    With a ``budget``, the archive must fit in what the workspace has left of ``limits.max_total_bytes``.
    """
    infos = zf.infolist()
    if len(infos) > limits.max_entries:
        raise SspError(f"{label}: {len(infos)} entries, more than the limit of {limits.max_entries}; refused")
    bad = [f"'{i.orig_filename}' {why}" for i in infos if (why := _entry_problem(i))]
    if bad:
        raise SspError(f"{label}: unsafe archive entries refused, nothing extracted: " + "; ".join(bad))
    total = sum(i.file_size for i in infos)
    used = budget.used if budget is not None else 0
    if used + total > limits.max_total_bytes:
        before = f" after {used / 2**20:.1f} MiB already unpacked for this run" if used else ""
        raise SspError(
            f"{label}: would unpack to {total / 2**20:.1f} MiB{before}, over the limit of "
            f"{limits.max_total_bytes / 2**20:.1f} MiB; refused (possible zip bomb; raise the limit if it is genuine)"
        )
    for i in infos:
        if i.file_size > limits.ratio_min_bytes and i.file_size > limits.max_ratio * max(i.compress_size, 1):
            raise SspError(
                f"{label}: entry '{i.filename}' is compressed {i.file_size / max(i.compress_size, 1):.0f} times "
                f"(limit {limits.max_ratio:g}); refused as a possible zip bomb"
            )
    return infos


def extract_archive(
    path: Path, dest: Path, label: str, limits: ArchiveLimits = DEFAULT_LIMITS, budget: UnpackBudget | None = None
) -> None:
    """Extract the archive ``path`` into the existing directory ``dest`` after :func:`check_archive`.

    ``budget`` (the workspace's, :attr:`Workspace.budget`) is charged with the bytes written.
    """
    dest = dest.resolve()
    budget = budget if budget is not None else UnpackBudget()
    with open_archive(path, label, limits) as zf:
        infos = check_archive(zf, label, limits, budget)
        written = budget.used
        for info in infos:
            target = (dest / info.filename.replace("\\", "/")).resolve()
            if target != dest and dest not in target.parents:
                raise SspError(f"{label}: entry '{info.filename}' would land outside the extraction folder")
            try:
                (target if info.is_dir() else target.parent).mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise SspError(f"{label}: cannot extract '{info.filename}': {exc.strerror}") from None
            if not info.is_dir():
                written += _copy_entry(zf, info, target, label, limits.max_total_bytes - written)
                budget.used = written


def _copy_entry(zf: zipfile.ZipFile, info: zipfile.ZipInfo, target: Path, label: str, budget: int) -> int:
    n = 0
    try:
        with zf.open(info) as src, open(target, "wb") as out:
            while chunk := src.read(_CHUNK):
                n += len(chunk)
                if n > info.file_size or n > budget:
                    raise SspError(f"{label}: entry '{info.filename}' unpacks to more than it declares; refused")
                out.write(chunk)
    except (
        zipfile.BadZipFile,
        zipfile.LargeZipFile,
        zlib.error,
        EOFError,
        RuntimeError,
        NotImplementedError,
    ) as exc:
        raise SspError(f"{label}: corrupt or unsupported archive entry '{info.filename}': {exc}") from None
    except OSError as exc:
        raise SspError(f"{label}: cannot extract '{info.filename}': {exc}") from None
    return n


def read_member(path: Path, member: str, label: str, limits: ArchiveLimits = DEFAULT_LIMITS) -> bytes | None:
    """Bytes of one archive member (None when absent), after checking the whole archive."""
    with open_archive(path, label, limits) as zf:
        check_archive(zf, label, limits)
        try:
            info = zf.getinfo(member)
        except KeyError:
            return None
        try:
            with zf.open(info) as src:
                data = src.read(info.file_size + 1)
        except (zipfile.BadZipFile, zlib.error, EOFError, RuntimeError, NotImplementedError) as exc:
            raise SspError(f"{label}: corrupt archive entry '{member}': {exc}") from None
        if len(data) > info.file_size:
            raise SspError(f"{label}: entry '{member}' unpacks to more than it declares; refused")
        return data


def is_safe_path(path: str | Path) -> bool:
    """Is ``path`` plain ASCII letters, digits, ``_ . - /`` only (what every FMU runtime finds again)?"""
    return _SAFE_PATH.fullmatch(str(path)) is not None


def temp_root() -> Path:
    """The folder that holds the ``cosim-*`` workspaces: a path every FMU runtime can use.

    ``$COSIM_TMPDIR`` if set (it must be safe), else the temporary folder (``tempfile.gettempdir()``, i.e.
    ``$TMPDIR``) if its path is plain ASCII (:func:`is_safe_path`), else the first of
    :data:`FALLBACK_TEMP_DIRS` that is safe and writable.
    """
    chosen = os.environ.get(TEMP_ENV)
    if chosen:
        if not is_safe_path(chosen):
            raise CosimError(
                f"{TEMP_ENV}={chosen!r}: the folder for unpacked FMUs must have a plain ASCII path "
                "(letters, digits, _ . - /); choose another"
            )
        return Path(chosen)
    default = tempfile.gettempdir()
    if is_safe_path(default):
        return Path(default)
    for cand in FALLBACK_TEMP_DIRS:
        if is_safe_path(cand) and os.path.isdir(cand) and os.access(cand, os.W_OK | os.X_OK):
            return Path(cand)
    raise CosimError(
        f"the temporary folder {default!r} has characters some FMU runtimes cannot handle (+ # % ^, spaces or "
        f"non-ASCII) and none of {', '.join(FALLBACK_TEMP_DIRS)} is usable; set {TEMP_ENV} to a plain ASCII folder"
    )


class Workspace:
    """One temporary directory (``cosim-*``) holding everything a loaded SSP unpacks; removed by :meth:`close`.

    Created under :func:`temp_root`. :attr:`budget` counts the bytes unpacked into it (one size limit for the
    SSP and its FMUs). Also removed at interpreter exit if :meth:`close` was never called
    (``tempfile.TemporaryDirectory``).
    """

    def __init__(self) -> None:
        root = temp_root()
        try:
            self._tmp = tempfile.TemporaryDirectory(prefix=TEMP_PREFIX, dir=root)
        except OSError as exc:
            raise CosimError(f"{root}: cannot create a temporary folder ({exc.strerror})") from None
        self.path = Path(self._tmp.name)
        self.budget = UnpackBudget()
        self._count = 0

    def new_dir(self, hint: str) -> Path:
        """A fresh, uniquely named sub-directory."""
        self._count += 1
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", hint)[:60]
        d = self.path / f"{self._count:03d}_{safe}"
        d.mkdir()
        return d

    def close(self) -> None:
        if self._tmp is not None:
            try:
                self._tmp.cleanup()
            except OSError:
                shutil.rmtree(self.path, ignore_errors=True)
            self._tmp = None

    @property
    def closed(self) -> bool:
        return self._tmp is None
