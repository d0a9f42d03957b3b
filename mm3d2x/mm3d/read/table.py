"""The MM3D header and offset table: version checks, section bounds, lookup rules."""

from __future__ import annotations

from dataclasses import dataclass

from ...report import BadMagicError, UnsupportedVersionError
from ...scene import RawSection, SectionInfo
from .. import layout as L
from .stream import U16, U32, ReadContext

#: Newest minor version this reader was written against.
KNOWN_MINOR = 7
#: Newest MM3D2020 minor version (2.0 and 2.1 exist; the fork rejects later ones).
KNOWN_MINOR_2020 = 1
#: Sections an MM3D2020 file of each minor version stores, beyond the 1.x ones; the
#: fork ignores the others (2.0 has no unified animations, 2.1 no legacy ones).
SECTIONS_2020 = {
    0: frozenset({L.TRIANGLE_COLORS}),
    1: frozenset(L.SECTION_NAMES_2020),
}
LEGACY_ANIMATION_CODES = frozenset({L.SKELETAL_ANIMS, L.FRAME_ANIMS, L.FRAME_ANIM_POINTS})


@dataclass(frozen=True)
class Entry:
    """One offset-table entry; ``end`` is the next entry's offset (or the file size)."""

    index: int
    type_word: int
    offset: int
    end: int

    @property
    def code(self) -> int:
        return self.type_word & L.CODE_MASK

    @property
    def uniform(self) -> bool:
        return bool(self.type_word & L.UNIFORM_BIT)

    @property
    def dirty(self) -> bool:
        return bool(self.type_word & L.DIRTY_BIT)

    @property
    def name(self) -> str:
        return L.section_name(self.code)


@dataclass
class Table:
    """The decoded header and table."""

    major: int
    minor: int
    model_flags: int
    #: ``MISFIT3D`` or ``MM3D2020``.
    magic: str
    entries: list[Entry]
    #: First entry of every known code (the only one the reader uses).
    sections: dict[int, Entry]
    unknown: list[Entry]

    @property
    def v2(self) -> bool:
        """An MM3D2020 file (2.0 or 2.1)."""
        return self.magic == L.MAGIC_2020.decode()

    @property
    def v21(self) -> bool:
        """An MM3D2020 2.1 file (unified animations, scale factors)."""
        return self.v2 and self.minor >= 1


def read_table(ctx: ReadContext) -> Table:
    """Check magic, version and the offset table (ordering, EOF entry, bounds)."""
    data = ctx.data
    size = len(data)
    ctx.section = "header"
    head = bytes(data[: min(8, size)])
    if size == 0 or (head != L.MAGIC[: len(head)] and head != L.MAGIC_2020[: len(head)]):
        raise BadMagicError("not an MM3D file (bad magic)", file=ctx.file,
                            section="header", offset=0)
    if size < 8 and head == L.MAGIC[: len(head)] and head != L.MAGIC_2020[: len(head)]:
        raise ctx.truncated(f"the 12-byte header is cut off after {size} bytes", 0)
    if size < L.HEADER_SIZE:
        raise ctx.truncated(f"the 12-byte header is cut off after {size} bytes", 0)
    magic = bytes(data[:8]).decode("ascii")
    major, minor, model_flags, count = data[8], data[9], data[10], data[11]
    if magic == L.MAGIC_2020.decode():
        _check_version_2020(ctx, major, minor)
    elif major != 1:
        raise UnsupportedVersionError(f"unsupported MM3D version {major}.{minor} "
                                      "(only major version 1 is known)",
                                      file=ctx.file, section="header", offset=8)
    elif minor > KNOWN_MINOR:
        ctx.warn("version-newer", f"file version 1.{minor} is newer than 1.{KNOWN_MINOR}; "
                 "reading it as 1.7", 9)
    known = dict(L.SECTION_NAMES)
    if magic == L.MAGIC_2020.decode():
        known.update({c: L.SECTION_NAMES_2020[c] for c in SECTIONS_2020[minor]})
    ctx.section = "offset table"
    table_end = L.HEADER_SIZE + L.TABLE_ENTRY_SIZE * count
    if table_end > size:
        raise ctx.truncated(f"offset table of {count} entries ends at {table_end}, "
                            f"past the end of the file ({size} bytes)", L.HEADER_SIZE)
    raw: list[tuple[int, int]] = []
    previous = table_end
    seen_eof = False
    for i in range(count):
        at = L.HEADER_SIZE + L.TABLE_ENTRY_SIZE * i
        type_word = U16.unpack_from(data, at)[0]
        offset = U32.unpack_from(data, at + 2)[0]
        name = L.section_name(type_word)
        if offset < previous:
            if i == 0 or offset < table_end:
                raise ctx.corrupt(f"{name} section offset {offset} lies inside the header "
                                  f"or offset table (which end at {table_end})", at)
            raise ctx.corrupt(f"{name} section offset {offset} is smaller than the "
                              f"previous entry's {previous} (offsets must not decrease)", at)
        if offset > size:
            raise ctx.truncated(f"{name} section offset {offset} is past the end of the "
                                f"file ({size} bytes)", at)
        if type_word & L.CODE_MASK == L.END_OF_FILE:
            seen_eof = True
            if offset != size:
                # offset > size was refused above: the file is longer than the table says.
                raise ctx.corrupt(f"end-of-file entry says {offset} bytes but the file "
                                  f"has {size}", at)
        raw.append((type_word, offset))
        previous = offset
    if not seen_eof:
        ctx.warn("eof-entry-missing", "the offset table has no end-of-file entry; "
                 "file size not checked", L.HEADER_SIZE)
    entries = [
        Entry(i, tw, off, raw[i + 1][1] if i + 1 < len(raw) else size)
        for i, (tw, off) in enumerate(raw)
    ]
    sections: dict[int, Entry] = {}
    unknown: list[Entry] = []
    for e in entries:
        if e.code == L.END_OF_FILE:
            continue
        if e.code not in known:
            unknown.append(e)
            continue
        if e.code in sections:
            ctx.warn("section-duplicate", f"second {e.name} section at offset {e.offset} "
                     "ignored (the first one wins)", L.HEADER_SIZE + 6 * e.index)
            continue
        sections[e.code] = e
        if e.dirty and e.code not in L.KNOWN_UNREAD:
            ctx.warn("section-dirty", f"{e.name} section carries the 'dirty' flag "
                     f"(type 0x{e.type_word:04X}); read as usual", L.HEADER_SIZE + 6 * e.index)
    return Table(major, minor, model_flags, magic, entries, sections, unknown)


def _check_version_2020(ctx: ReadContext, major: int, minor: int) -> None:
    if major != 2 or minor > KNOWN_MINOR_2020:
        raise UnsupportedVersionError(
            f"unsupported MM3D2020 version {major}.{minor} (2.0 and 2.1 are known; "
            "the program that writes this format rejects later ones too)",
            file=ctx.file, section="header", offset=8)


def raw_sections(ctx: ReadContext, table: Table) -> list[RawSection]:
    """Unknown sections, kept byte for byte (an unknown last entry keeps 0 bytes)."""
    out = []
    for e in table.unknown:
        last = e.index == len(table.entries) - 1
        out.append(RawSection(e.type_word, b"" if last else bytes(ctx.data[e.offset : e.end])))
    return out


def section_infos(ctx: ReadContext, table: Table) -> list[SectionInfo]:
    """Every table entry with the counts its header states, for ``mm3d2x info``."""
    data = ctx.data
    infos = []
    known_codes = set(table.sections) | set(L.SECTION_NAMES)
    for e in table.entries:
        info = SectionInfo(name=e.name, type_word=e.type_word, code=e.code,
                           offset=e.offset, size=e.end - e.offset)
        if e.code != L.END_OF_FILE and e.code in known_codes:
            if e.offset + 6 <= e.end:
                info.count = U32.unpack_from(data, e.offset + 2)[0]
            if e.uniform and e.offset + 10 <= e.end:
                info.element_size = U32.unpack_from(data, e.offset + 6)[0]
        infos.append(info)
    return infos


#: declared_counts key → section code.
DECLARED_COUNT_CODES = {
    "vertices": L.VERTICES,
    "triangles": L.TRIANGLES,
    "groups": L.GROUPS,
    "materials": L.MATERIALS,
    "textures": L.EXTERNAL_TEXTURES,
    "joints": L.JOINTS,
    "points": L.POINTS,
    "skeletal_clips": L.SKELETAL_ANIMS,
    "frame_clips": L.FRAME_ANIMS,
}


def declared_counts(ctx: ReadContext, table: Table) -> dict[str, int]:
    """The count word of each main section's header as stored (0 when absent)."""
    out = {}
    for key, code in DECLARED_COUNT_CODES.items():
        e = table.sections.get(code)
        ok = e is not None and e.offset + 6 <= e.end
        out[key] = U32.unpack_from(ctx.data, e.offset + 2)[0] if ok else 0  # type: ignore[union-attr]
    return out
