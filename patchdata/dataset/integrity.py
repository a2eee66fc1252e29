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

The parts live by concept: checksums and the manifest's seal in
:mod:`patchdata.dataset.checksums`, the MCAP record parser in
:mod:`patchdata.dataset.mcap_records`, the Parquet checks in
:mod:`patchdata.dataset.parquet_checks`; this module holds the verification and its report,
and re-exports their names.

Usage::

    digest = hash_file(Path("DIR/transitions.parquet"))        # FileDigest(size, sha256)
    text = seal_manifest(payload)                               # JSON with its own SHA-256
    report = verify_session(Session(Path("DIR")), manifest)
    for finding in report.findings:
        print(finding.line())
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from patchdata.dataset import schema
from patchdata.dataset.checksums import (
    BLOCK_SIZE,
    MANIFEST_CHECKSUM_KEY,
    MANIFEST_CHECKSUMS_KEY,
    FileDigest,
    hash_file,
    manifest_seal,
    read_hashed,
    recorded_digests,
    seal_manifest,
)
from patchdata.dataset.errors import IntegrityError
from patchdata.dataset.mcap_records import MCAP_MAGIC, McapContents, check_mcap, check_mcap_ends
from patchdata.dataset.parquet_checks import check_parquet, parquet_rows
from patchdata.dataset.versions import check_readable

__all__ = [
    "BLOCK_SIZE",
    "EPISODE",
    "LEROBOT",
    "MANIFEST",
    "MANIFEST_CHECKSUMS_KEY",
    "MANIFEST_CHECKSUM_KEY",
    "MCAP_MAGIC",
    "TABLE",
    "FileDigest",
    "Finding",
    "IntegrityError",
    "McapContents",
    "Verification",
    "check_episode_files",
    "check_mcap",
    "check_mcap_ends",
    "check_parquet",
    "derived_files",
    "digest_derived",
    "file_kind",
    "hash_file",
    "manifest_seal",
    "parquet_rows",
    "read_hashed",
    "recorded_digests",
    "repair_command",
    "seal_manifest",
    "table_rows",
    "unexpected_in_table",
    "verify_session",
]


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
