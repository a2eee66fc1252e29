"""The MCAP record parser of the integrity check: every byte of an episode file verified.

:func:`check_mcap` walks an episode file's records over its bytes (both magics, the footer,
the summary-section CRC, the data-section CRC, every chunk's CRC) and counts its messages
(:class:`McapContents`); :func:`check_mcap_ends` is the quick check from the file's ends.
Both raise :class:`~patchdata.dataset.errors.IntegrityError` saying what failed.

Usage::

    contents = check_mcap(Path("DIR/episodes/episode_000000.mcap").read_bytes())
    contents.frames, contents.transitions, contents.summary
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from patchdata.dataset import schema
from patchdata.dataset.errors import IntegrityError

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


@dataclass
class McapContents:
    """What the verification pass learns from an episode file: message counts and the summary."""

    topics: Counter = field(default_factory=Counter)
    summary: dict | None = None
    transitions: int = 0
    unexpected: int = 0
    schema_version: str | None = None

    @property
    def frames(self) -> int:
        """Frames (one /robot/state message each)."""
        return int(self.topics.get(schema.TOPIC_STATE, 0))

    def frame_counts_agree(self) -> bool:
        """Whether every per-frame channel holds the same number of messages."""
        per_frame = [schema.TOPIC_ACTION, schema.TOPIC_SIM_STATE]
        counts = [self.topics.get(t, 0) for t in per_frame]
        counts += [n for t, n in self.topics.items() if t.startswith("/camera/") and n]
        return all(c == self.frames for c in counts)


def _parse_footer(tail: bytes) -> tuple[int, int, int]:
    """(summary_start, summary_offset_start, summary_crc) from the file's last 37 bytes."""
    if len(tail) < 8 + _FOOTER_SIZE:
        raise IntegrityError("too short to be an MCAP file")
    if tail[-8:] != MCAP_MAGIC:
        raise IntegrityError("no MCAP magic at the end (truncated)")
    opcode, length, summary_start, offset_start, crc = struct.unpack("<BQQQI", tail[-8 - _FOOTER_SIZE : -8])
    if opcode != 0x02 or length != 20:
        raise IntegrityError("no MCAP footer before the closing magic")
    return summary_start, offset_start, crc


def _footer(data: bytes | bytearray) -> tuple[int, int, int]:
    if len(data) < 2 * len(MCAP_MAGIC) + _FOOTER_SIZE:
        raise IntegrityError("too short to be an MCAP file")
    return _parse_footer(bytes(data[-8 - _FOOTER_SIZE :]))


def _check_summary_crc(data: bytes | bytearray, summary_start: int, crc: int) -> None:
    footer_at = len(data) - 8 - _FOOTER_SIZE
    start = summary_start or footer_at
    if not len(MCAP_MAGIC) <= start <= footer_at:
        raise IntegrityError("the footer points outside the file")
    if crc and zlib.crc32(memoryview(data)[start : footer_at + _FOOTER_SIZE - 4]) != crc:
        raise IntegrityError("summary CRC mismatch")


_OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA, _OP_DATA_END = 0x04, 0x05, 0x06, 0x0C, 0x0F
_RECORD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_MAX_CHUNK = 1 << 30
"""No chunk is larger uncompressed (writers use about 1 MiB): a bigger claim is damage, not a size to allocate."""


def _string(buf, pos: int) -> tuple[str, int]:
    """A length-prefixed UTF-8 string of an MCAP record, and the position after it."""
    (n,) = struct.unpack_from("<I", buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise IntegrityError("a string runs past its record")
    return str(buf[pos + 4 : end], "utf-8"), end


def _string_map(buf, pos: int) -> dict[str, str]:
    (n,) = struct.unpack_from("<I", buf, pos)
    pos, end, out = pos + 4, pos + 4 + n, {}
    while pos < end:
        key, pos = _string(buf, pos)
        out[key], pos = _string(buf, pos)
    return out


def _decompress(compression: str, data, size: int) -> bytes:
    if compression == "":
        return bytes(data)
    if compression == "zstd":
        import zstandard

        return zstandard.decompress(data, max_output_size=size)
    if compression == "lz4":
        import lz4.frame

        return lz4.frame.decompress(data)
    raise IntegrityError(f"unknown chunk compression {compression!r}")


def check_mcap(data: bytes | bytearray) -> McapContents:
    """Verify an MCAP file's bytes and count its messages.

    The checks ``mcap``'s reader makes with ``validate_crcs=True`` (the data-section CRC over
    every byte before the DataEnd record; each chunk's CRC over its decompressed records) plus
    both magics, the footer and the summary-section CRC, so that every byte is covered. Records
    are walked with ``struct`` over the buffer, not parsed into objects: the mcap reader's
    per-record Python cost is ten times the hashing's. Raises IntegrityError saying what failed.
    """
    mv = memoryview(data)
    size = len(mv)
    if bytes(mv[:8]) != MCAP_MAGIC:
        raise IntegrityError("no MCAP magic at the start")
    summary_start, _, crc = _footer(data)
    _check_summary_crc(data, summary_start, crc)
    out = McapContents()
    topics: dict[int, str] = {}
    wanted: dict[int, str] = {}

    def channel(buf, body: int) -> None:
        cid = struct.unpack_from("<H", buf, body)[0]
        topic, _ = _string(buf, body + 4)
        topics[cid] = topic
        if topic in (schema.TOPIC_TRANSITION, schema.TOPIC_SUMMARY):
            wanted[cid] = topic

    def message(buf, body: int, end: int) -> None:
        cid = struct.unpack_from("<H", buf, body)[0]
        topic = topics.get(cid)
        if topic is None:
            raise IntegrityError(f"a message on unknown channel {cid}")
        out.topics[topic] += 1
        if cid in wanted:
            payload = json.loads(bytes(buf[body + 22 : end]))
            if topic == schema.TOPIC_TRANSITION:
                out.transitions += 1
                out.unexpected += payload["transition"]["label"] == "unexpected"
            else:
                out.summary = payload

    pos = 8
    try:
        while True:
            if pos + 9 > size:
                raise IntegrityError("the data section ends without a DataEnd record (truncated)")
            opcode, length = _RECORD.unpack_from(mv, pos)
            body, end = pos + 9, pos + 9 + length
            if end > size:
                raise IntegrityError(f"a record at byte {pos} runs past the end of the file (truncated)")
            if opcode == _OP_DATA_END:
                (expected,) = struct.unpack_from("<I", mv, body)
                if expected and zlib.crc32(mv[:pos]) != expected:
                    raise IntegrityError("data section CRC mismatch")
                break
            if opcode == _OP_CHUNK:
                _start, _end, usize, ucrc = _CHUNK_HEAD.unpack_from(mv, body)
                compression, p = _string(mv, body + _CHUNK_HEAD.size)
                (rlen,) = struct.unpack_from("<Q", mv, p)
                if p + 8 + rlen > end:
                    raise IntegrityError(f"the chunk at byte {pos} runs past its record")
                if usize > _MAX_CHUNK:
                    raise IntegrityError(f"the chunk at byte {pos} claims {usize} bytes uncompressed")
                inner = _decompress(compression, mv[p + 8 : p + 8 + rlen], usize)
                if len(inner) != usize:
                    raise IntegrityError(f"the chunk at byte {pos} decompresses to {len(inner)} bytes, not {usize}")
                if ucrc and zlib.crc32(inner) != ucrc:
                    raise IntegrityError(f"chunk CRC mismatch in the chunk at byte {pos}")
                q = 0
                while q < usize:
                    iop, ilen = _RECORD.unpack_from(inner, q)
                    ibody, iend = q + 9, q + 9 + ilen
                    if iend > usize:
                        raise IntegrityError(f"a record runs past the chunk at byte {pos}")
                    if iop == _OP_MESSAGE:
                        message(inner, ibody, iend)
                    elif iop == _OP_CHANNEL:
                        channel(inner, ibody)
                    q = iend
            elif opcode == _OP_CHANNEL:
                channel(mv, body)
            elif opcode == _OP_MESSAGE:
                message(mv, body, end)
            elif opcode == _OP_METADATA:
                name, p = _string(mv, body)
                if name == "schema":
                    out.schema_version = _string_map(mv, p).get("version")
            pos = end
    except IntegrityError:
        raise
    except Exception as exc:  # struct.error, UnicodeDecodeError, JSON errors, zstandard.ZstdError...
        first = str(exc).splitlines()[0] if str(exc) else "unreadable"
        raise IntegrityError(f"{type(exc).__name__}: {first}") from None
    return out


def check_mcap_ends(path: Path) -> McapContents:
    """The quick check of an MCAP file: both magics, footer, summary CRC and message counts.

    Reads the first 8 bytes and the summary section only; the transition labels and the
    episode summary are not read (they are inside the chunks).
    """
    from mcap.records import Channel, Statistics
    from mcap.stream_reader import StreamReader

    size = path.stat().st_size
    if size < 2 * len(MCAP_MAGIC) + _FOOTER_SIZE:
        raise IntegrityError("too short to be an MCAP file")
    with open(path, "rb") as f:
        if f.read(8) != MCAP_MAGIC:
            raise IntegrityError("no MCAP magic at the start")
        f.seek(size - 8 - _FOOTER_SIZE)
        summary_start, _, crc = _parse_footer(f.read())
        if not 8 <= summary_start < size - 8 - _FOOTER_SIZE:
            raise IntegrityError("the footer's summary offset points outside the file")
        f.seek(summary_start)
        section = f.read()
    footer_at = len(section) - 8 - _FOOTER_SIZE
    if crc and zlib.crc32(section[: footer_at + _FOOTER_SIZE - 4]) != crc:
        raise IntegrityError("summary CRC mismatch")
    out = McapContents()
    topics: dict[int, str] = {}
    stats = None
    try:
        for record in StreamReader(io.BytesIO(section), skip_magic=True, record_size_limit=len(section)).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Statistics):
                stats = record
    except Exception as exc:
        raise IntegrityError(f"summary section unreadable ({type(exc).__name__})") from None
    if stats is None:
        raise IntegrityError("no statistics record in the summary")
    for cid, n in stats.channel_message_counts.items():
        out.topics[topics.get(cid, f"channel {cid}")] += n
    out.transitions = int(out.topics.get(schema.TOPIC_TRANSITION, 0))
    return out
