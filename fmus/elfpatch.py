"""ELF64 reading and patching at build time: what the dynamic loader reads of a shared object (needed libraries,
run path, symbol versions; used for self-contained FMUs), and a fix of a use-after-free at process exit in
pythonfmu 0.7.0's linux64 binary.

pythonfmu 0.7.0's linux64 binary keeps the embedded interpreter in a global std::shared_ptr<PyState> and also
lists an "onLibraryUnload" function in .fini_array that resets that same shared_ptr. glibc never unloads the
library (it defines STB_GNU_UNIQUE symbols, so dlclose leaves it mapped), so both run at process exit, in this
order: exit() runs the shared_ptr's destructor (Py_Finalize, frees the control block), then _dl_fini runs
onLibraryUnload, which decrements the use count inside the freed block. With numpy loaded that freed block sits
in glibc's unsorted bin, the decrement corrupts its list pointer and the host aborts with
"free(): corrupted unsorted chunks" (deterministic for BwbAircraft with GLIBC_TUNABLES=glibc.malloc.tcache_count=0;
valgrind shows "Invalid read ... finalizePythonInterpreter" for every FMU). The destructor alone finalizes
Python correctly, so the fix points the onLibraryUnload entry of .fini_array at the library's empty _fini.
Found and measured by tests/integration/test_c_host.py, which pins it.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterable
from dataclasses import dataclass

_UNLOAD_HOOK = "_ZN12_GLOBAL__N_115onLibraryUnloadEv"  # (anonymous namespace)::onLibraryUnload()
_R_X86_64_RELATIVE = 8


def _section_headers(elf: bytes) -> list[tuple[int, ...]]:
    """(sh_name, sh_type, sh_flags, sh_addr, sh_offset, sh_size, sh_link, sh_info) per section of a
    little-endian ELF64 file."""
    if elf[:4] != b"\x7fELF" or elf[4] != 2 or elf[5] != 1:
        raise ValueError("not a little-endian ELF64 file")
    (shoff,) = struct.unpack_from("<Q", elf, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", elf, 0x3A)
    return [struct.unpack_from("<IIQQQQII", elf, shoff + i * shentsize)[:8] for i in range(shnum)]


def _elf_sections(elf: bytes) -> dict:
    """Section name -> (sh_type, sh_addr, sh_offset, sh_size, sh_link) of a little-endian ELF64 file."""
    raw = _section_headers(elf)
    (shstrndx,) = struct.unpack_from("<H", elf, 0x3E)
    names_at = raw[shstrndx][4]
    return {_cstr(elf, names_at + r[0]): (r[1], r[3], r[4], r[5], r[6]) for r in raw}


def _symbol_values(elf: bytes, sections: dict) -> dict[str, int]:
    _, _, off, size, link = sections[".symtab"]
    strtab = list(sections.values())[link][2]
    out = {}
    for o in range(off, off + size, 24):
        st_name, _, _, _, st_value, _ = struct.unpack_from("<IBBHQQ", elf, o)
        out[_cstr(elf, strtab + st_name)] = st_value
    return out


def disable_pythonfmu_exit_hook(elf: bytes) -> bytes:
    """Return the pythonfmu linux64 binary with its use-after-free exit hook replaced by the empty ``_fini``.

    Unchanged when the binary has no such hook (another pythonfmu version, already patched).
    """
    sections = _elf_sections(elf)
    if ".symtab" not in sections or ".fini_array" not in sections:
        return elf
    symbols = _symbol_values(elf, sections)
    hook, empty = symbols.get(_UNLOAD_HOOK), symbols.get("_fini")
    if hook is None or empty is None:
        return elf
    out = bytearray(elf)
    _, fini_addr, fini_off, fini_size, _ = sections[".fini_array"]
    _, _, rela_off, rela_size, _ = sections[".rela.dyn"]
    for o in range(rela_off, rela_off + rela_size, 24):
        r_offset, r_info, r_addend = struct.unpack_from("<QQq", out, o)
        in_fini = fini_addr <= r_offset < fini_addr + fini_size
        if in_fini and r_info & 0xFFFFFFFF == _R_X86_64_RELATIVE and r_addend == hook:
            struct.pack_into("<q", out, o + 16, empty)  # what the loader uses
            struct.pack_into("<Q", out, fini_off + r_offset - fini_addr, empty)  # the in-file copy, for readers
    return bytes(out)


# ------------------------------------------------------------------------------- what the loader reads


@dataclass(frozen=True)
class Elf:
    """What the dynamic loader reads of one shared object."""

    needed: tuple[str, ...]
    runpath: str | None
    versions: tuple[str, ...]  # symbol versions needed: GLIBC_2.34, GLIBCXX_3.4.30, ...


def _sections(elf: bytes) -> list[tuple[int, ...]]:
    """(sh_type, sh_offset, sh_size, sh_link, sh_info) per section."""
    return [(t, offset, size, link, info) for _, t, _, _, offset, size, link, info in _section_headers(elf)]


_SHT_DYNSYM, _SHT_DYNAMIC, _SHT_VERNEED, _SHT_VERDEF = 11, 6, 0x6FFFFFFE, 0x6FFFFFFD
_DT_NEEDED, _DT_SONAME, _DT_RPATH, _DT_RUNPATH = 1, 14, 15, 29


def _dynamic(elf: bytes) -> tuple[list[tuple[int, int]], int, list[tuple[int, ...]]]:
    sections = _sections(elf)
    dyn = next((s for s in sections if s[0] == _SHT_DYNAMIC), None)
    if dyn is None:
        raise ValueError("no .dynamic section")
    entries = [struct.unpack_from("<qQ", elf, o) for o in range(dyn[1], dyn[1] + dyn[2], 16)]
    return entries, sections[dyn[3]][1], sections


def _cstr(elf: bytes, at: int) -> str:
    return elf[at : elf.index(b"\0", at)].decode()


def _string_refs(elf: bytes) -> list[int]:
    """Every offset into .dynstr the loader may read (dynamic tags, symbol names, version names)."""
    entries, _, sections = _dynamic(elf)
    refs = [val for tag, val in entries if tag in (_DT_NEEDED, _DT_SONAME, _DT_RPATH, _DT_RUNPATH)]
    for sh_type, off, size, _, info in sections:
        if sh_type == _SHT_DYNSYM:
            refs += [struct.unpack_from("<I", elf, o)[0] for o in range(off, off + size, 24)]
        elif sh_type == _SHT_VERNEED:
            for _ in range(info):
                _, cnt, file, aux, nxt = struct.unpack_from("<HHIII", elf, off)
                refs.append(file)
                a = off + aux
                for _ in range(cnt):
                    refs.append(struct.unpack_from("<I", elf, a + 8)[0])
                    a += struct.unpack_from("<I", elf, a + 12)[0]
                off += nxt
        elif sh_type == _SHT_VERDEF:
            for _ in range(info):
                _, _, _, cnt, _, aux, nxt = struct.unpack_from("<HHHHIII", elf, off)
                a = off + aux
                for _ in range(cnt):
                    name, anext = struct.unpack_from("<II", elf, a)
                    refs.append(name)
                    a += anext
                off += nxt
    return refs


def read_elf(elf: bytes) -> Elf:
    """The needed libraries, run path and needed symbol versions of a shared object."""
    entries, strtab, sections = _dynamic(elf)
    needed = tuple(_cstr(elf, strtab + v) for t, v in entries if t == _DT_NEEDED)
    paths = [_cstr(elf, strtab + v) for t, v in entries if t in (_DT_RUNPATH, _DT_RPATH)]
    versions = set()
    for sh_type, off, _, link, info in sections:
        if sh_type == _SHT_VERNEED:
            names_at = sections[link][1]
            for _ in range(info):
                _, cnt, _, aux, nxt = struct.unpack_from("<HHIII", elf, off)
                a = off + aux
                for _ in range(cnt):
                    versions.add(_cstr(elf, names_at + struct.unpack_from("<I", elf, a + 8)[0]))
                    a += struct.unpack_from("<I", elf, a + 12)[0]
                off += nxt
    return Elf(needed, paths[0] if paths else None, tuple(sorted(versions)))


def set_runpath(elf: bytes, value: str) -> bytes:
    """Overwrite the DT_RUNPATH/DT_RPATH string of ``elf`` in place with ``value`` (not longer than the old).

    Refuses (ValueError) when another name shares the old string's bytes (linkers merge string tails).
    """
    entries, strtab, _ = _dynamic(elf)
    out = bytearray(elf)
    for tag, val in entries:
        if tag not in (_DT_RUNPATH, _DT_RPATH):
            continue
        start = strtab + val
        old = _cstr(elf, start)
        if len(value.encode()) > len(old.encode()):
            raise ValueError(f"run path {value!r} is longer than the old {old!r}")
        if any(val < ref < val + len(old.encode()) for ref in _string_refs(elf)):
            raise ValueError(f"run path {old!r} shares its bytes with another name")
        new = value.encode().ljust(len(old.encode()), b"\0")
        out[start : start + len(new)] = new
    return bytes(out)


def newest(versions: Iterable[str], prefix: str) -> str:
    """``GLIBC_2.35`` from a set of symbol versions (the highest with exactly that prefix)."""
    found = [v for v in versions if re.fullmatch(re.escape(prefix) + r"_[\d.]+", v)]
    return max(found, key=lambda v: tuple(int(x) for x in v.split("_")[1].split(".")), default="")
