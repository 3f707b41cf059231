"""Compressed bytes of a ROS bag expanded with a bound: zstd, lz4 and bz2, for mcap and ROS 1
chunks, file-compressed ROS 2 storage files and message-compressed ROS 2 messages.

rosbags expands whatever a bag compresses in one call, so a few kilobytes that expand to
gigabytes (a decompression bomb) would take all the memory, or all the disk of the folder a
file is expanded in, before anything could compare the result with what the bag declares.
Here the bound comes first: from the zstd and lz4 block headers alone where they give one
(:func:`expansion_bound`), else by expanding in pieces and stopping one byte past the limit
(:func:`expanded_size`, :func:`unzstd_file`, :func:`unzstd_message`), the limit being what the
bag declares, what the memory budget (:mod:`vcs.io.bag_budget`) allows, or the room on disk.
"""

from __future__ import annotations

import bz2
import shutil
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

from vcs.errors import FileFormatError
from vcs.io.bag_budget import MAX_MESSAGE, Budget
from vcs.io.untrusted import open_regular

__all__ = ["expanded_size", "expansion_bound", "unzstd_file", "unzstd_message"]

# -- how much compressed bytes may expand to -------------------------------------------------

#: The most bytes one zstd block regenerates (RFC 8878: Block_Maximum_Size is 128 KiB).
_ZSTD_BLOCK = 1 << 17
#: The most bytes one lz4 block holds, by the frame's block maximum size id.
_LZ4_BLOCKS = {4: 1 << 16, 5: 1 << 18, 6: 1 << 20, 7: 1 << 22}
#: The magic of a skippable frame (its low 4 bits free), which zstd and lz4 share: a 4-byte
#: size follows, then that many bytes that expand to nothing.
_SKIPPABLE = 0x184D2A50


def expansion_bound(codec: str, data: bytes) -> int | None:
    """An upper bound on what ``data``, compressed with ``codec``, expands to, read from the
    frames' block headers alone (a zstd or lz4 block has a maximum size); None for bz2, whose
    blocks cannot be found without decoding, or for bytes that are not such frames."""
    try:
        if codec == "zstd":
            return _zstd_bound(data)
        if codec == "lz4":
            return _lz4_bound(data)
    except (struct.error, IndexError):
        pass
    return None


def _zstd_bound(data: bytes) -> int | None:
    total = pos = 0
    while pos < len(data):
        (magic,) = struct.unpack_from("<I", data, pos)
        if magic & 0xFFFFFFF0 == _SKIPPABLE:  # a skippable frame
            (size,) = struct.unpack_from("<I", data, pos + 4)
            pos += 8 + size
            continue
        if magic != 0xFD2FB528:
            return None
        descriptor = data[pos + 4]
        single = descriptor >> 5 & 1
        fcs_bytes = (1 if single else 0, 2, 4, 8)[descriptor >> 6]
        pos += 5 + (0 if single else 1) + (0, 1, 2, 4)[descriptor & 3] + fcs_bytes
        while True:
            header = int.from_bytes(data[pos : pos + 3], "little")
            if len(data) < pos + 3:
                return None
            kind, size = header >> 1 & 3, header >> 3
            if kind == 3:
                return None
            total += size if kind < 2 else _ZSTD_BLOCK
            pos += 3 + (1 if kind == 1 else size)
            if header & 1:
                break
        pos += 4 if descriptor & 4 else 0  # the content checksum
    return total


def _lz4_bound(data: bytes) -> int | None:
    total = pos = 0
    while pos + 4 <= len(data):
        (magic,) = struct.unpack_from("<I", data, pos)
        if magic & 0xFFFFFFF0 == _SKIPPABLE:
            (size,) = struct.unpack_from("<I", data, pos + 4)
            pos += 8 + size
            continue
        if magic != 0x184D2204:
            break  # lz4.frame.decompress ignores what follows its frames
        flags, block_id = data[pos + 4], data[pos + 5] >> 4 & 7
        if block_id not in _LZ4_BLOCKS:
            return None
        pos += 4 + 2 + (8 if flags & 8 else 0) + (4 if flags & 1 else 0) + 1
        while True:
            (word,) = struct.unpack_from("<I", data, pos)
            pos += 4
            if word == 0:
                break
            size = word & 0x7FFFFFFF
            total += size if word >> 31 else _LZ4_BLOCKS[block_id]
            pos += size + (4 if flags & 0x10 else 0)
        pos += 4 if flags & 4 else 0
    return total


def expanded_size(codec: str, data: bytes, limit: int) -> int:
    """What ``data``, compressed with ``codec``, expands to, found by expanding it without
    keeping the result, and no further than ``limit + 1`` bytes."""
    total = 0
    try:
        if codec == "zstd":
            for piece in _zstd_pieces([data], "chunk"):
                total += len(piece)
                if total > limit:
                    break
        elif codec == "lz4":
            import lz4.frame  # type: ignore[import-untyped]

            with lz4.frame.LZ4FrameDecompressor() as decompressor:
                piece = decompressor.decompress(data, max_length=limit + 1)
                total = len(piece)
        elif codec == "bz2":
            while data and total <= limit:
                decompressor = bz2.BZ2Decompressor()
                total += len(decompressor.decompress(data, max_length=limit + 1 - total))
                while not decompressor.eof and not decompressor.needs_input and total <= limit:
                    total += len(decompressor.decompress(b"", max_length=limit + 1 - total))
                data = decompressor.unused_data if decompressor.eof else b""
    except (OSError, RuntimeError, EOFError, FileFormatError):
        return 0  # undecodable: rosbags refuses it when it reads it
    return total


# -- expanding a file-compressed bag's files and a message-compressed bag's messages ---------


def _disk_room(folder: Path, budget: Budget) -> int:
    """Bytes a file expanded into ``folder`` may take: what is free there, what
    ``RLIMIT_FSIZE`` allows one file, and the memory budget, since the temporary folder is
    often a RAM-backed tmpfs."""
    room = min(shutil.disk_usage(folder).free, budget.total)
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
        if soft != resource.RLIM_INFINITY:
            room = min(room, soft)
    except (ImportError, OSError, ValueError):
        pass
    return room


def unzstd_file(packed: Path, out: Path, storage_id: str, budget: Budget) -> None:
    """``packed`` (zstd) expanded into ``out``, refused beyond the disk room, or for a
    database beyond the size its own header declares (padding is how a 131 KB file expands
    to 4 GiB and still opens)."""
    limit = _disk_room(out.parent, budget)
    head = b""
    written = 0
    with open_regular(packed, "zstd file") as fin, out.open("wb") as fout:
        pieces = _zstd_pieces(iter(lambda: fin.read(1 << 20), b""), packed)
        for piece in pieces:
            if len(head) < 100:
                head += piece[: 100 - len(head)]
                if len(head) == 100 and storage_id == "sqlite3":
                    declared = _sqlite_size(head)
                    if declared and declared < limit:
                        limit = declared
            written += len(piece)
            if written > limit:
                raise FileFormatError(
                    f"{packed}: expands to more than {limit} bytes, "
                    + (
                        "the size of the database its header declares: padded, a decompression bomb"
                        if storage_id == "sqlite3" and limit == _sqlite_size(head)
                        else f"the room there is to expand it in {out.parent}"
                    )
                    + "; expand it yourself (zstd -d) and give vcs the expanded file"
                )
            fout.write(piece)


def _sqlite_size(head: bytes) -> int | None:
    """The bytes a sqlite database says it holds (its page size times its page count),
    where its header's count is valid (written by sqlite 3.7 or later)."""
    (page_size,) = struct.unpack_from(">H", head, 16)
    (pages,) = struct.unpack_from(">I", head, 28)
    valid = head[24:28] == head[92:96]
    return (65536 if page_size == 1 else page_size) * pages if valid and pages else None


def _zstd_pieces(chunks: Iterable[bytes], what: object) -> Iterator[bytes]:
    """A zstd stream (frames one after another, as ``zstd.decompress`` reads them) expanded
    in pieces of at most 4 MiB, so that a caller bounds the total before it is held."""
    from backports import zstd

    decompressor = zstd.ZstdDecompressor()
    fresh = True
    try:
        for data in chunks:
            pending = data
            while True:
                if decompressor.eof:
                    pending = decompressor.unused_data + pending
                    decompressor = zstd.ZstdDecompressor()
                    fresh = True
                if not pending and decompressor.needs_input:
                    break
                fresh = fresh and not pending
                piece = decompressor.decompress(pending, max_length=1 << 22)
                pending = b""
                if piece:
                    yield piece
    except zstd.ZstdError as exc:
        raise FileFormatError(f"{what}: damaged zstd data ({exc})") from None
    if not (decompressor.eof or fresh):
        raise FileFormatError(f"{what}: zstd data cut short")


def unzstd_message(raw: bytes, budget: Budget, topic: str) -> bytes:
    """One message of a message-compressed bag, expanded: refused past what one frame may
    take or the memory budget allows, before that much is held."""
    limit = min(MAX_MESSAGE, budget.one)
    bound = _zstd_bound(bytes(raw))  # from the block headers: refused before expanding
    if bound is not None and bound > limit:
        raise FileFormatError(
            f"a message on {topic} expands to up to {bound} bytes ({len(raw)} compressed), "
            f"more than the {limit} one message may take: a decompression bomb"
        )
    pieces: list[bytes] = []
    size = 0
    for piece in _zstd_pieces([bytes(raw)], f"a message on {topic}"):
        size += len(piece)
        if size > limit:
            raise FileFormatError(
                f"a message on {topic} expands to more than {limit} bytes "
                f"({len(raw)} compressed): a decompression bomb"
            )
        pieces.append(piece)
    return b"".join(pieces)
