"""What rosbags does not check of a ROS bag's structure: mcap CRCs, and chunks that expand to
more than they declare.

rosbags checks an mcap chunk's own CRC but not the CRCs of the data section and the summary,
so a flipped byte in a record outside the chunks reads as data; and it expands a chunk (mcap
or ROS 1) whole before comparing its size with what the chunk declares, so a chunk that
declares 1 KiB and expands to 4 GiB is a decompression bomb. Here the CRCs are checked where
the writer filled them in, and each compressed chunk that rosbags would expand is bounded
(:mod:`vcs.io.bag_compression`) against its declared size and the memory budget
(:mod:`vcs.io.bag_budget`), before rosbags reads a message.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

from vcs.errors import FileFormatError
from vcs.io.bag_budget import Budget
from vcs.io.bag_compression import expanded_size, expansion_bound
from vcs.io.bag_files import MAGIC
from vcs.io.untrusted import open_regular

if TYPE_CHECKING:
    from rosbags.highlevel import AnyReader

__all__ = ["check_mcap", "check_ros1_chunks"]

# -- mcap: CRCs and chunks -------------------------------------------------------------------


def check_mcap(path: Path, budget: Budget) -> None:
    """What rosbags does not check of an mcap file: the CRCs of its data section and of its
    summary (where the writer filled them in: rosbag2's does for the summary, rosbags' does
    not), and that no chunk expands to more than it declares or the budget allows.

    A file whose structure is broken is left to rosbags to refuse; only what rosbags would
    read is looked at."""
    with open_regular(path, "mcap file") as fh:
        size = os.fstat(fh.fileno()).st_size
        if size < 8 + 37:
            return
        fh.seek(size - 37)
        footer = fh.read(37)
        if footer[:9] != b"\x02\x14" + bytes(7) or footer[-8:] != MAGIC["mcap"]:
            return
        summary_start, _, summary_crc = struct.unpack_from("<QQI", footer, 9)
        footer_start = size - 37
        if summary_start and not 8 <= summary_start <= footer_start:
            return
        data_end = summary_start or footer_start
        if summary_crc:
            begin = summary_start or footer_start
            if _crc32(fh, begin, size - 12 - begin) != summary_crc:
                raise FileFormatError(f"{path}: damaged (the CRC of its summary does not match)")
        if data_end >= 8 + 13:
            fh.seek(data_end - 13)
            op, length, data_crc = struct.unpack("<BQI", fh.read(13))
            if op == 0x0F and length == 4 and data_crc:
                if _crc32(fh, 0, data_end - 13) != data_crc:
                    raise FileFormatError(
                        f"{path}: damaged (the CRC of its data section does not match)"
                    )
        chunks = _mcap_chunks(fh, 8, data_end, size, index=False)
        if summary_start:
            chunks += _mcap_chunks(fh, summary_start, footer_start, size, index=True)
        for offset, codec, csize, declared in chunks:
            _check_chunk(fh, path, codec, offset, csize, declared, budget)


def _crc32(fh: BinaryIO, start: int, length: int) -> int:
    fh.seek(start)
    crc = 0
    while length > 0:
        block = fh.read(min(length, 1 << 22))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        length -= len(block)
    return crc


def _mcap_chunks(
    fh: BinaryIO, start: int, end: int, size: int, *, index: bool
) -> list[tuple[int, str, int, int]]:
    """``(offset, compression, compressed size, declared size)`` of the chunks rosbags
    would expand: the chunk records between ``start`` and ``end`` (``index=False``, read
    when a file has no summary), or the chunk index records there (``index=True``), with the
    offset where rosbags reads each chunk's bytes."""
    chunks = []
    pos = start
    while pos + 9 <= end:
        fh.seek(pos)
        op, length = struct.unpack("<BQ", fh.read(9))
        if pos + 9 + length > end:
            break  # broken: rosbags refuses it, or never reads here
        if op == (0x08 if index else 0x06):
            body = fh.read(min(length, 1 << 16))
            parsed = _chunk_fields(body, index)
            if parsed is not None:
                offset, codec, csize, declared = parsed
                offset = offset if index else pos + 9 + offset
                if codec and offset + csize <= size:
                    chunks.append((offset, codec, csize, declared))
        elif index and op in (0x02, 0x0E):
            break  # where rosbags stops reading the summary
        pos += 9 + length
    return chunks


def _chunk_fields(body: bytes, index: bool) -> tuple[int, str, int, int] | None:
    """From a chunk record (offset of its bytes within it) or a chunk index record (offset
    in the file), as rosbags reads them."""
    try:
        if not index:
            (declared,) = struct.unpack_from("<Q", body, 16)
            (name_len,) = struct.unpack_from("<I", body, 28)
            codec = body[32 : 32 + name_len].decode()
            (csize,) = struct.unpack_from("<Q", body, 32 + name_len)
            return 40 + name_len, codec, csize, declared
        (chunk_start,) = struct.unpack_from("<Q", body, 16)
        (offsets_len,) = struct.unpack_from("<I", body, 32)
        at = 36 + offsets_len + 8
        (name_len,) = struct.unpack_from("<I", body, at)
        codec = body[at + 4 : at + 4 + name_len].decode()
        csize, declared = struct.unpack_from("<QQ", body, at + 4 + name_len)
        return chunk_start + 9 + 40 + name_len, codec, csize, declared
    except (struct.error, UnicodeDecodeError):
        return None


def _check_chunk(
    fh: BinaryIO, path: Path, codec: str, offset: int, csize: int, declared: int, budget: Budget
) -> None:
    """Refuse a chunk that declares more than the budget allows, or whose bytes may expand
    to more than it declares (rosbags expands them all before comparing)."""
    what = f"{path}: the {codec} chunk at byte {offset}"
    budget.check(f"{what} (as it declares)", declared)
    fh.seek(offset)
    data = fh.read(csize)  # read once, for the bound and, where it says nothing, the expansion
    bound = expansion_bound(codec, data)
    if bound is not None and bound <= declared + (4 << 20):
        return  # the last block may be short of its maximum size
    if expanded_size(codec, data, declared) > declared:
        raise FileFormatError(
            f"{what} expands to more than the {declared} bytes it declares: "
            "a decompression bomb, or a damaged file"
        )


# -- ROS 1: chunks ---------------------------------------------------------------------------


def check_ros1_chunks(reader: AnyReader, budget: Budget) -> None:
    """No ROS 1 chunk may expand to more than its header's ``size`` (rosbags does not
    compare) or than the budget allows. The chunks are those rosbags found in the bag's
    index, read where it will read them."""
    from rosbags.rosbag1 import reader as ros1

    codecs = {id(f): name for name, f in ros1.decompressors.items()}
    for sub in reader.readers:
        chunks = getattr(sub, "chunks", None) or {}
        path = Path(str(sub.path))
        with open_regular(path, "ROS 1 bag") as fh:
            for pos, chunk in chunks.items():
                codec = codecs.get(id(chunk.decompressor), "none")
                if codec == "none":
                    continue
                declared = _ros1_chunk_size(fh, pos)
                if declared is None:
                    continue  # rosbags read it: it is there
                _check_chunk(fh, path, codec, chunk.datapos, chunk.datasize, declared, budget)


def _ros1_chunk_size(fh: BinaryIO, pos: int) -> int | None:
    """The ``size`` field of the ROS 1 chunk record header at ``pos``."""
    fh.seek(pos)
    (header_len,) = struct.unpack("<I", fh.read(4))
    header = fh.read(min(header_len, 1 << 16))
    at = 0
    while at + 4 <= len(header):
        (field_len,) = struct.unpack_from("<I", header, at)
        field = header[at + 4 : at + 4 + field_len]
        if field.startswith(b"size=") and len(field) == 9:
            return int(struct.unpack_from("<I", field, 5)[0])
        at += 4 + field_len
    return None
