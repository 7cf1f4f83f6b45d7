"""Build-time fix of a use-after-free at process exit in pythonfmu 0.7.0's linux64 binary.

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

import struct

_UNLOAD_HOOK = "_ZN12_GLOBAL__N_115onLibraryUnloadEv"  # (anonymous namespace)::onLibraryUnload()
_R_X86_64_RELATIVE = 8


def _elf_sections(elf: bytes) -> dict:
    """Section name -> (sh_type, sh_addr, sh_offset, sh_size, sh_link) of a little-endian ELF64 file."""
    if elf[:4] != b"\x7fELF" or elf[4] != 2 or elf[5] != 1:
        raise ValueError("not a little-endian ELF64 shared library")
    (shoff,) = struct.unpack_from("<Q", elf, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", elf, 0x3A)
    raw = [struct.unpack_from("<IIQQQQI", elf, shoff + i * shentsize) for i in range(shnum)]
    names_at = raw[shstrndx][4]

    def name(off: int) -> str:
        start = names_at + off
        return elf[start : elf.index(b"\0", start)].decode()

    return {name(r[0]): (r[1], r[3], r[4], r[5], r[6]) for r in raw}


def _symbol_values(elf: bytes, sections: dict) -> dict[str, int]:
    _, _, off, size, link = sections[".symtab"]
    strtab = list(sections.values())[link][2]
    out = {}
    for o in range(off, off + size, 24):
        st_name, _, _, _, st_value, _ = struct.unpack_from("<IBBHQQ", elf, o)
        start = strtab + st_name
        out[elf[start : elf.index(b"\0", start)].decode()] = st_value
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


