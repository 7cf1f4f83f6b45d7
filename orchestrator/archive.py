"""Safe handling of zip archives (``.ssp`` and ``.fmu``) and of the temporary directory they unpack into.

Refused, with a clear message and before anything is written: entries whose path is absolute, has a drive letter,
a ``..`` component or a NUL byte; symbolic links and other non-regular entries; archives that would unpack to
more than :attr:`ArchiveLimits.max_total_bytes` or hold an entry compressed more than
:attr:`ArchiveLimits.max_ratio` times (a zip bomb). Extraction also counts the bytes actually written, so a
header that lies about sizes cannot get past the limits.
"""

from __future__ import annotations

import re
import shutil
import stat
import tempfile
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

from .errors import SspError

TEMP_PREFIX = "cosim-"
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
        Entries up to this size [bytes] are not ratio-checked (small text files compress very well).
    max_entries : int
        Largest number of entries.
    """

    max_total_bytes: int = 2 * 1024**3
    max_ratio: float = 1000.0
    ratio_min_bytes: int = 64 << 20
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


def open_archive(path: Path, label: str) -> zipfile.ZipFile:
    """Open ``path`` as a zip file or raise :class:`SspError` saying it is not one."""
    try:
        return zipfile.ZipFile(path)
    except FileNotFoundError:
        raise SspError(f"{label}: file not found") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise SspError(f"{label}: not a zip archive ({exc})") from None


def check_archive(zf: zipfile.ZipFile, label: str, limits: ArchiveLimits = DEFAULT_LIMITS) -> list[zipfile.ZipInfo]:
    """Validate every entry of an open archive against the path rules and ``limits``; return the entries."""
    infos = zf.infolist()
    if len(infos) > limits.max_entries:
        raise SspError(f"{label}: {len(infos)} entries, more than the limit of {limits.max_entries}; refused")
    bad = [f"'{i.orig_filename}' {why}" for i in infos if (why := _entry_problem(i))]
    if bad:
        raise SspError(f"{label}: unsafe archive entries refused, nothing extracted: " + "; ".join(bad))
    total = sum(i.file_size for i in infos)
    if total > limits.max_total_bytes:
        raise SspError(
            f"{label}: would unpack to {total / 2**20:.1f} MiB, over the limit of "
            f"{limits.max_total_bytes / 2**20:.1f} MiB; refused (possible zip bomb; raise the limit if it is genuine)"
        )
    for i in infos:
        if i.file_size > limits.ratio_min_bytes and i.file_size > limits.max_ratio * max(i.compress_size, 1):
            raise SspError(
                f"{label}: entry '{i.filename}' is compressed {i.file_size / max(i.compress_size, 1):.0f} times "
                f"(limit {limits.max_ratio:g}); refused as a possible zip bomb"
            )
    return infos


def extract_archive(path: Path, dest: Path, label: str, limits: ArchiveLimits = DEFAULT_LIMITS) -> None:
    """Extract the archive ``path`` into the existing directory ``dest`` after :func:`check_archive`."""
    dest = dest.resolve()
    with open_archive(path, label) as zf:
        infos = check_archive(zf, label, limits)
        written = 0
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
    with open_archive(path, label) as zf:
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


class Workspace:
    """One temporary directory (``cosim-*``) holding everything a loaded SSP unpacks; removed by :meth:`close`.

    Also removed at interpreter exit if :meth:`close` was never called (``tempfile.TemporaryDirectory``).
    """

    def __init__(self) -> None:
        self._tmp = tempfile.TemporaryDirectory(prefix=TEMP_PREFIX)
        self.path = Path(self._tmp.name)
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
