"""Every byte of a session verified: checksums recorded when files are finished, checked on read.

The manifest records the size and SHA-256 of every file it describes: each episode's MCAP
file (hashed when the episode is finished), the transition table and every file of the LeRobot
dataset (hashed when they are built), and a SHA-256 of the manifest itself
(:func:`seal_manifest`). :func:`verify_session` checks them, reading each file once in 1 MiB
blocks: its size, its hash, and what the format itself can check in the same bytes — MCAP
magic, data-section CRC, chunk CRCs and summary CRC (:func:`check_mcap`); Parquet page
checksums (:func:`check_parquet`; the transition table is written with them, lerobot writes its
own files without). ``deep=False`` (``patchdata info --quick``) checks sizes and the files'
structure from their ends only (MCAP footer and summary, Parquet footers), reading a few KiB
per file.

Each damaged file becomes one :class:`Finding`: the file, what is wrong, and the command that
repairs it (``patchdata recover DIR`` rebuilds derived files and sets damaged episodes aside;
``patchdata record --out DIR ... --resume`` records set-aside episodes again).

Usage::

    digest = hash_file(Path("DIR/transitions.parquet"))        # FileDigest(size, sha256)
    text = seal_manifest(payload)                               # JSON with its own SHA-256
    report = verify_session(Session(Path("DIR")), manifest)
    for finding in report.findings:
        print(finding.line())
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import struct
import zlib
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

from patchdata.dataset import schema
from patchdata.dataset.versions import check_readable

BLOCK_SIZE = 1 << 20
"""Files are read and hashed in 1 MiB blocks."""

MANIFEST_CHECKSUM_KEY = "manifest_sha256"
"""The manifest's own SHA-256: of the file's bytes with this value replaced by 64 zeros. Every
schema version keeps this key and this rule, so any patchdata can tell damage from a newer schema."""
MANIFEST_CHECKSUMS_KEY = "checksums"
"""Second marker of a sealed manifest (``"sha256"``): one flipped bit cannot remove both."""
_ZEROS = "0" * 64
_SEAL = re.compile(rb'"manifest_sha256": "([^"\n]*)"')
_MARKER = re.compile(rb'"checksums": "sha256"')

MCAP_MAGIC = b"\x89MCAP0\r\n"
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


@dataclass(frozen=True)
class FileDigest:
    """Size in bytes and SHA-256 (hex) of one file."""

    size: int
    sha256: str

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "FileDigest":
        """Inverse of :meth:`to_dict`."""
        return cls(size=int(data["size"]), sha256=str(data["sha256"]))


def hash_file(path: Path) -> FileDigest:
    """Size and SHA-256 of ``path``, read once in 1 MiB blocks."""
    h = hashlib.sha256()
    buf = bytearray(BLOCK_SIZE)
    view = memoryview(buf)
    size = 0
    with open(path, "rb", buffering=0) as f:
        while n := f.readinto(buf):
            h.update(view[:n])
            size += n
    return FileDigest(size, h.hexdigest())


def read_hashed(path: Path) -> tuple[bytearray, FileDigest]:
    """The bytes of ``path`` and their digest, from one read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb", buffering=0) as f:
        expected = os.fstat(f.fileno()).st_size
        data = bytearray(expected)
        view = memoryview(data)
        pos = 0
        while pos < expected:
            n = f.readinto(view[pos:pos + BLOCK_SIZE])
            if not n:
                break
            h.update(view[pos:pos + n])
            pos += n
        view.release()
    if pos < expected:
        del data[pos:]
    return data, FileDigest(pos, h.hexdigest())


# --- the manifest's own checksum -------------------------------------------------------------


def seal_manifest(payload: dict) -> str:
    """The manifest's JSON text with its own SHA-256 as the last key (see MANIFEST_CHECKSUM_KEY)."""
    body = {MANIFEST_CHECKSUMS_KEY: "sha256", **{k: v for k, v in payload.items() if k not in (MANIFEST_CHECKSUM_KEY, MANIFEST_CHECKSUMS_KEY)}}
    body[MANIFEST_CHECKSUM_KEY] = _ZEROS
    text = json.dumps(body, indent=2) + "\n"
    digest = hashlib.sha256(text.encode()).hexdigest()
    head, sep, tail = text.rpartition(f'"{MANIFEST_CHECKSUM_KEY}": "{_ZEROS}"')
    return head + f'"{MANIFEST_CHECKSUM_KEY}": "{digest}"' + tail


def manifest_seal(data: bytes) -> str:
    """``"ok"``, ``"damaged"`` (the checksum does not match or is missing) or ``"unsealed"``.

    Unsealed manifests were written before checksums existed: they carry neither marker.
    """
    matches = list(_SEAL.finditer(data))
    if not matches:
        return "damaged" if _MARKER.search(data) else "unsealed"
    m = matches[-1]
    recorded = m.group(1).decode("ascii", "replace")
    zeroed = data[:m.start(1)] + _ZEROS.encode() + data[m.end(1):]
    return "ok" if hashlib.sha256(zeroed).hexdigest() == recorded else "damaged"


# --- MCAP -------------------------------------------------------------------------------------


class IntegrityError(Exception):
    """A file's bytes fail a check; the message says which."""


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
    opcode, length, summary_start, offset_start, crc = struct.unpack("<BQQQI", tail[-8 - _FOOTER_SIZE:-8])
    if opcode != 0x02 or length != 20:
        raise IntegrityError("no MCAP footer before the closing magic")
    return summary_start, offset_start, crc


def _footer(data: bytes | bytearray) -> tuple[int, int, int]:
    if len(data) < 2 * len(MCAP_MAGIC) + _FOOTER_SIZE:
        raise IntegrityError("too short to be an MCAP file")
    return _parse_footer(bytes(data[-8 - _FOOTER_SIZE:]))


def _check_summary_crc(data: bytes | bytearray, summary_start: int, crc: int) -> None:
    footer_at = len(data) - 8 - _FOOTER_SIZE
    start = summary_start or footer_at
    if not len(MCAP_MAGIC) <= start <= footer_at:
        raise IntegrityError("the footer points outside the file")
    if crc and zlib.crc32(memoryview(data)[start:footer_at + _FOOTER_SIZE - 4]) != crc:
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
    return str(buf[pos + 4:end], "utf-8"), end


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
            payload = json.loads(bytes(buf[body + 22:end]))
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
                inner = _decompress(compression, mv[p + 8:p + 8 + rlen], usize)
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
    if crc and zlib.crc32(section[:footer_at + _FOOTER_SIZE - 4]) != crc:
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


# --- Parquet ----------------------------------------------------------------------------------


def check_parquet(data: bytes | bytearray, columns: list[str] | None = None):
    """Read a Parquet file's bytes verifying page checksums (where written); returns the table."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        return pq.ParquetFile(pa.py_buffer(data), page_checksum_verification=True).read(columns=columns)
    except Exception as exc:  # pyarrow reports damage as OSError, ArrowInvalid, ArrowNotImplementedError...
        raise IntegrityError(f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'unreadable'}") from None


def parquet_rows(path: Path) -> int:
    """Row count from a Parquet file's footer (the quick check)."""
    import pyarrow.parquet as pq

    try:
        return pq.ParquetFile(path).metadata.num_rows
    except Exception as exc:
        raise IntegrityError(f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else 'unreadable'}") from None


# --- which files a session describes ----------------------------------------------------------


def derived_files(root: Path) -> list[str]:
    """Relative paths of the derived files present: the transition table and the LeRobot dataset."""
    root = Path(root)
    out = []
    if (root / schema.TRANSITIONS_FILE).is_file():
        out.append(schema.TRANSITIONS_FILE)
    lerobot = root / schema.LEROBOT_DIR
    if lerobot.is_dir():
        out.extend(sorted(p.relative_to(root).as_posix() for p in lerobot.rglob("*") if p.is_file()))
    return out


def digest_derived(root: Path) -> dict[str, dict]:
    """``{relative path: FileDigest.to_dict()}`` of every derived file, to record in the manifest."""
    root = Path(root)
    return {rel: hash_file(root / rel).to_dict() for rel in derived_files(root)}


# --- verification -----------------------------------------------------------------------------

EPISODE, TABLE, LEROBOT, MANIFEST = "episode", "table", "lerobot", "manifest"


def file_kind(rel: str) -> str:
    """EPISODE, TABLE, LEROBOT or MANIFEST for a path relative to the session root."""
    if rel.startswith(schema.EPISODE_DIR + "/"):
        return EPISODE
    if rel == schema.TRANSITIONS_FILE:
        return TABLE
    if rel == schema.MANIFEST_FILE:
        return MANIFEST
    return LEROBOT


@dataclass(frozen=True)
class Finding:
    """One damaged (or missing, or unlisted) file, with what repairs it."""

    file: str
    problem: str
    fix: str

    def line(self) -> str:
        """The one line ``patchdata info`` prints."""
        return f"{self.file}: {self.problem}; {self.fix}"


def repair_command(root: Path, kind: str, resume: str | None = None) -> str:
    """What repairs a damaged file of ``kind`` (``resume``: the session's --resume command)."""
    if kind == EPISODE:
        again = f", then `{resume}` to record it again" if resume else ", which then prints the `--resume` command that records it again"
        return f"run `patchdata recover {root}` to set it aside{again}"
    if kind == MANIFEST:
        return f"run `patchdata recover {root}` to rebuild it from the episode files"
    return f"run `patchdata recover {root}` to rebuild the derived views"


@dataclass
class Verification:
    """What :func:`verify_session` found: per-file findings and the contents it read."""

    findings: list[Finding] = field(default_factory=list)
    episodes: dict[str, McapContents] = field(default_factory=dict)
    table: object | None = None
    """The transition table (pyarrow Table with columns episode and label) or its row count (quick)."""
    lerobot_info: dict | None = None
    lerobot_rows: int | None = None
    bytes_checked: int = 0
    files_checked: int = 0
    hashed: bool = False

    @property
    def damaged(self) -> set[str]:
        """Relative paths named by a finding."""
        return {f.file for f in self.findings}


def _check_one(root: Path, rel: str, recorded: FileDigest | None, deep: bool) -> tuple[str, object, int, str | None]:
    """Check one file; returns (rel, contents or None, bytes read, problem or None)."""
    path = root / rel
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        return rel, None, 0, "missing"
    if recorded is not None and size != recorded.size:
        what = "truncated" if size < recorded.size else "grown"
        return rel, None, 0, f"{size} bytes, the manifest recorded {recorded.size} ({what})"
    kind = file_kind(rel)
    try:
        if not deep:
            if kind == EPISODE:
                return rel, check_mcap_ends(path), 0, None
            if rel.endswith(".parquet"):
                return rel, parquet_rows(path), 0, None
            if rel.endswith(".json"):
                return rel, json.loads(path.read_bytes()), size, None
            return rel, None, 0, None
        if rel.endswith((".mcap", ".parquet", ".json")):
            data, digest = read_hashed(path)
        else:
            data, digest = None, hash_file(path)
        contents: object = None
        problem = None
        if data is not None:
            try:
                if kind == EPISODE:
                    contents = check_mcap(data)
                    if contents.schema_version is not None:
                        check_readable(contents.schema_version, path)  # NewerSchemaError: the reader refuses
                elif rel.endswith(".parquet"):
                    contents = check_parquet(data)  # every column: page checksums are checked on the pages read
                elif rel.endswith(".json"):
                    contents = json.loads(bytes(data))
            except IntegrityError as exc:
                problem = str(exc)
            except (ValueError, UnicodeDecodeError) as exc:
                problem = f"does not parse ({type(exc).__name__})"
        if recorded is not None and digest.sha256 != recorded.sha256:
            detail = f" and {problem}" if problem else ""
            problem = f"SHA-256 differs from the manifest (its bytes changed after it was written){detail}"
        return rel, contents, digest.size, problem
    except IntegrityError as exc:
        return rel, None, 0, str(exc)
    except (ValueError, UnicodeDecodeError) as exc:
        return rel, None, 0, f"does not parse ({type(exc).__name__})"
    except OSError as exc:
        return rel, None, 0, f"unreadable ({exc.strerror or exc})"


def verify_session(session, manifest: dict | None, deep: bool = True, resume: str | None = None, workers: int = 2) -> Verification:
    """Check every file of ``session`` against ``manifest`` (already read and its seal checked).

    ``manifest=None`` (or one without checksums) checks the files' own structure only.
    ``deep`` reads every byte (sizes, SHA-256, CRCs, page checksums); otherwise sizes and file
    ends only. Files are checked ``workers`` at a time (hashing and CRCs release the GIL).
    """
    root = session.root
    episodes_listed = {e["file"]: e for e in (manifest or {}).get("episodes", []) if e.get("file")}
    recorded: dict[str, FileDigest] = {}
    for rel, entry in episodes_listed.items():
        if "sha256" in entry and "size" in entry:
            recorded[rel] = FileDigest(int(entry["size"]), str(entry["sha256"]))
    for rel, d in ((manifest or {}).get("derived") or {}).items():
        recorded[rel] = FileDigest.from_dict(d)
    on_disk_episodes = [p.relative_to(root).as_posix() for p in session.episode_paths()]
    present = set(on_disk_episodes) | set(derived_files(root))
    wanted = sorted(present | set(recorded), key=lambda r: (file_kind(r) != EPISODE, r))
    out = Verification(hashed=deep and bool(recorded))
    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        results = list(pool.map(lambda rel: _check_one(root, rel, recorded.get(rel), deep), wanted))
    has_checksums = bool(recorded)
    for rel, contents, nbytes, problem in results:
        kind = file_kind(rel)
        out.bytes_checked += nbytes
        out.files_checked += 1
        if problem is None and has_checksums and rel not in recorded and rel in present:
            if kind == EPISODE:
                fix = f"run `patchdata recover {root}` (it checks the file's CRCs and records it) or continue with --resume"
                out.findings.append(Finding(rel, "finished but not in the manifest (the recorder stopped before recording it there)", fix))
                continue
            problem = "not in the manifest (it was not written by the last rebuild)"
        if problem is not None:
            out.findings.append(Finding(rel, problem, repair_command(root, kind, resume)))
            continue
        if kind == EPISODE:
            out.episodes[rel] = contents
        elif kind == TABLE:
            out.table = contents
        elif rel == f"{schema.LEROBOT_DIR}/meta/info.json":
            out.lerobot_info = contents
        elif rel.startswith(f"{schema.LEROBOT_DIR}/data/") and rel.endswith(".parquet"):
            rows = contents if isinstance(contents, int) else (contents.num_rows if contents is not None else 0)
            out.lerobot_rows = (out.lerobot_rows or 0) + rows
    return out


def unexpected_in_table(table) -> int | None:
    """Rows labelled unexpected in the transition table read by the deep pass (None if quick)."""
    if table is None or isinstance(table, int):
        return None
    return int(sum(1 for label in table.column("label").to_pylist() if label == "unexpected"))


def table_rows(table) -> int | None:
    """Rows of the transition table as read by either pass."""
    if table is None:
        return None
    return table if isinstance(table, int) else int(table.num_rows)



def check_episode_files(session, recorded: dict[str, FileDigest]) -> tuple[dict[str, FileDigest], list[tuple[Path, str]]]:
    """Sort a session's finished episode files into intact and damaged, reading each once.

    A file with a ``recorded`` digest must match it; one without (the manifest was lost, or
    the recorder stopped between finishing the file and recording it) must pass the MCAP
    checks (CRCs, a summary, consistent channels). Returns ({relative path: digest} of the
    intact files, [(path, why)] of the damaged ones). NewerSchemaError if a file is too new.
    """
    good: dict[str, FileDigest] = {}
    damaged: list[tuple[Path, str]] = []
    for path in session.episode_paths():
        rel = path.relative_to(session.root).as_posix()
        try:
            data, digest = read_hashed(path)
        except OSError as exc:
            damaged.append((path, f"unreadable ({exc.strerror or exc})"))
            continue
        try:
            contents = check_mcap(data)
        except IntegrityError as exc:
            contents, problem = None, str(exc)
        else:
            problem = None
            if contents.schema_version is not None:
                check_readable(contents.schema_version, path)  # a newer file is refused, not set aside
        expected = recorded.get(rel)
        if expected is not None and digest != expected:
            damaged.append((path, "SHA-256 differs from the manifest" + (f" and {problem}" if problem else "")))
            continue
        if problem is not None:
            damaged.append((path, problem))
            continue
        if contents.summary is None:
            damaged.append((path, "no episode summary (the episode did not finish)"))
        elif not contents.frame_counts_agree():
            damaged.append((path, "its channels hold different numbers of frames"))
        else:
            good[rel] = digest
    return good, damaged


def recorded_digests(manifest: dict | None) -> dict[str, FileDigest]:
    """The episode files' digests a (sealed, intact) manifest records."""
    out = {}
    for entry in (manifest or {}).get("episodes", []):
        if entry.get("file") and "sha256" in entry and "size" in entry:
            out[entry["file"]] = FileDigest(int(entry["size"]), str(entry["sha256"]))
    return out
