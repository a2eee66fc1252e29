"""Summarise and validate a session (``patchdata info``).

Two layers. First every file is verified against the manifest
(:func:`patchdata.dataset.integrity.verify_session`: sizes, SHA-256, MCAP CRCs, Parquet page
checksums, the manifest's own checksum); each damaged file is one problem line naming the file
and the command that repairs it. Then, if every file is intact, the counts must agree across
the MCAP files, the LeRobot dataset, the transition table and the manifest.

Usage::

    summary = session_info(Path("datasets/demo"))              # reads every byte once
    summary = session_info(Path("datasets/demo"), quick=True)  # sizes and file ends only
    summary["valid"], summary["problems"]
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from patchdata.dataset import schema
from patchdata.dataset.errors import SessionError
from patchdata.dataset.integrity import (
    MANIFEST,
    Finding,
    manifest_seal,
    repair_command,
    table_rows,
    unexpected_in_table,
    verify_session,
)
from patchdata.dataset.lock import STALE, read_lock
from patchdata.dataset.session import Session, resume_command
from patchdata.dataset.versions import check_readable


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def load_manifest(session: Session) -> tuple[dict | None, Finding | None, bool]:
    """(manifest, finding, sealed): the manifest if intact, else a finding naming the damage.

    NewerSchemaError (not a finding) when an intact manifest declares a newer schema.
    """
    fix = repair_command(session.root, MANIFEST)
    name = schema.MANIFEST_FILE
    try:
        data = session.manifest_path.read_bytes()
    except FileNotFoundError:
        return None, Finding(name, "missing", fix), False
    seal = manifest_seal(data)
    if seal == "damaged":
        return None, Finding(name, "its checksum does not match its contents (damaged or truncated)", fix), False
    try:
        manifest = json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        return None, Finding(name, f"does not parse ({type(exc).__name__})", fix), False
    if not isinstance(manifest, dict) or not isinstance(manifest.get("episodes", []), list):
        return None, Finding(name, "is not a session manifest", fix), False
    check_readable(manifest.get("schema_version"), session.root)
    return manifest, None, seal == "ok"


def _lerobot_loads(session: Session) -> str | None:
    """None if lerobot loads the dataset, else why not (one line)."""
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset

        LeRobotDataset(f"patchdata/{session.root.name}", root=session.lerobot_root)
    except Exception as exc:  # any failure to load is a finding, reported in one line
        first = str(exc).splitlines()[0] if str(exc) else ""
        return f"{type(exc).__name__}: {first}"
    return None


def _installed(name: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def session_info(root: Path, quick: bool = False) -> dict:
    """The session's summary and the problems found validating it (``quick``: skip the hash pass)."""
    session = Session(root)
    if not session.root.exists():
        raise SessionError(
            f"no session at {root}: the directory does not exist; record one with `patchdata record --out {root}` or give the directory a recorder wrote"
        )
    if not session.exists():
        raise SessionError(f"no session at {root}: it has neither a manifest nor episode files; give the directory `patchdata record --out` wrote")
    notes: list[str] = []
    holder = read_lock(session.root)
    if holder is not None and holder.state() != STALE:
        notes.append(f"being written by {holder.describe()}: counts may disagree until it finishes")
    manifest, manifest_finding, sealed = load_manifest(session)
    config = (manifest or {}).get("config") or {}
    resume = resume_command(root, config) if config else None
    report = verify_session(session, manifest, deep=not quick, resume=resume)
    findings = ([manifest_finding] if manifest_finding else []) + report.findings
    problems = [f.line() for f in findings]
    recover = f"run `patchdata recover {root}`"
    has_checksums = sealed and any("sha256" in e for e in (manifest or {}).get("episodes", []))
    if manifest is not None and not has_checksums:
        notes.append(f"no checksums recorded (written before patchdata recorded them): structure checked, not bytes; `patchdata recover {root}` records them")
    major = check_readable(manifest.get("schema_version"), root) if manifest else None
    if major is not None and major < schema.schema_major(schema.SCHEMA_VERSION):
        notes.append(
            f"schema {manifest.get('schema_version')} (older, read as it is); `patchdata migrate {root}` rewrites its derived views in schema {schema.SCHEMA_VERSION}"
        )

    listed = {e["file"]: e for e in (manifest or {}).get("episodes", []) if e.get("file")}
    contents = report.episodes
    summaries: list[dict] = []
    frames = transitions = unexpected = 0
    for rel, c in sorted(contents.items()):
        entry = listed.get(rel, {})
        summary = c.summary if c.summary is not None else entry
        if not quick and c.summary is None:
            problems.append(Finding(rel, "has no episode summary (the episode did not finish)", repair_command(root, "episode", resume)).line())
            continue
        if not c.frame_counts_agree():
            problems.append(Finding(rel, "its channels hold different numbers of frames", repair_command(root, "episode", resume)).line())
            continue
        summaries.append(summary)
        frames += c.frames
        transitions += c.transitions
        unexpected += c.unexpected if not quick else int(entry.get("unexpected") or 0)
        if summary.get("frames") is not None and summary.get("frames") != c.frames:
            problems.append(f"{rel}: its summary says {summary.get('frames')} frames, the file holds {c.frames}; {recover}")
    outcomes = Counter(s.get("outcome") for s in summaries)
    demos = sum(bool(s.get("demo")) for s in summaries)
    corrected = [int(s.get("corrected_frames") or 0) for s in summaries]

    lerobot_frames = lerobot_episodes = table_n = None
    if not findings:
        on_disk = set(contents)
        if manifest is not None and set(listed) != on_disk:
            problems.append(f"the manifest lists {len(listed)} episodes but {len(on_disk)} episode files are readable; {recover}")
        with_frames = sum(1 for c in contents.values() if c.frames > 0)
        info = report.lerobot_info
        if info is None and with_frames:
            problems.append(f"the LeRobot dataset has no meta/info.json; {recover}")
        elif info is not None:
            lerobot_frames, lerobot_episodes = info.get("total_frames"), info.get("total_episodes")
            if lerobot_frames != frames or lerobot_episodes != with_frames:
                problems.append(
                    f"the LeRobot dataset holds {lerobot_episodes} episodes / {lerobot_frames} frames, the MCAP files {with_frames} / {frames}; {recover}"
                )
            elif report.lerobot_rows is not None and report.lerobot_rows != lerobot_frames:
                problems.append(f"the LeRobot data files hold {report.lerobot_rows} rows, its info.json says {lerobot_frames} frames; {recover}")
        table_n = table_rows(report.table)
        if table_n is None:
            problems.append(f"{schema.TRANSITIONS_FILE} is missing; {recover}")
        else:
            table_unexpected = unexpected_in_table(report.table)
            if table_n != transitions or (table_unexpected is not None and table_unexpected != unexpected):
                problems.append(
                    f"{schema.TRANSITIONS_FILE} has {table_n} rows ({table_unexpected} unexpected), the MCAP files {transitions} transitions ({unexpected}); {recover}"
                )
        recorded_lerobot = ((manifest or {}).get("software") or {}).get("lerobot")
        if info is not None and not quick and (not has_checksums or recorded_lerobot != _installed("lerobot")):
            # checksums show the files are those lerobot loaded when they were built; without
            # them, or under another lerobot version, lerobot itself must load them
            why = _lerobot_loads(session)
            if why:
                problems.append(f"the LeRobot dataset does not load ({why}); {recover}")
    partials = session.partial_files()
    if partials:
        problems.append(f"{len(partials)} unfinished episode file(s) from an interrupted recorder; {recover} or record with --resume")
    return {
        "root": str(root),
        "task": (manifest or {}).get("task"),
        "schema_version": (manifest or {}).get("schema_version"),
        "episodes": len(summaries),
        "outcomes": dict(outcomes),
        "frames": frames,
        "transitions": transitions,
        "unexpected": unexpected,
        "demos": demos,
        "mode": config.get("mode", "patch") if config else None,
        "expert": config.get("expert") if config else None,
        "corrected_frames": sum(corrected),
        "corrected_episodes": sum(1 for c in corrected if c > 0),
        "lerobot_episodes": lerobot_episodes,
        "lerobot_frames": lerobot_frames,
        "table_rows": table_n,
        "size_bytes": _size(session.root),
        "verified": "quick" if quick else ("sha256" if has_checksums else "structure"),
        "bytes_checked": report.bytes_checked,
        "files_checked": report.files_checked,
        "damaged": sorted(f.file for f in findings),
        "valid": not problems,
        "problems": problems,
        "notes": notes,
    }
