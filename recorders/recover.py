"""Recover a session after a crash or damage: set aside damaged episode files and rebuild the
LeRobot dataset, the transition table and the manifest from the intact MCAP files.

An episode file is intact when it matches the SHA-256 the manifest recorded for it; where the
manifest is damaged or lists no digest for it, when it passes the MCAP checks (CRCs, a
summary, consistent channels). Damaged files go to ``episodes/damaged/`` (nothing is deleted
but unfinished ``.partial`` files); ``patchdata record --resume`` records them again. The
session keeps its schema version (``patchdata migrate`` changes it). Recovering takes the
session's write lock.

Usage::

    report = recover_session(Path("datasets/demo"))
    report["damaged"]       # files moved to episodes/damaged/
"""

from __future__ import annotations

import json
from pathlib import Path

from recorders.config import recorder_config_of
from patchdata.dataset import schema
from patchdata.dataset.integrity import check_episode_files, recorded_digests
from patchdata.dataset.lock import SessionLock
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.session import Session, SessionError, rebuild_derived
from patchdata.dataset.validate import load_manifest

DAMAGED_DIR = "damaged"


def _config_from_episodes(session: Session) -> dict:
    for path in session.episode_paths():
        try:
            ep = read_episode(path, with_images=False)
        except SessionError:
            raise
        except Exception:
            continue
        if "config.json" in ep.attachments:
            return recorder_config_of(json.loads(ep.attachments["config.json"])["recorder"]).to_dict()
    raise SessionError(f"cannot recover {session.root}: neither the manifest nor any readable episode holds the recorder configuration")


def _schema_without_manifest(session: Session) -> str:
    """The schema of a session whose manifest is lost: from the old LeRobot features, else this one's."""
    info = session.lerobot_root / "meta" / "info.json"
    try:
        features = json.loads(info.read_text()).get("features", {})
    except (OSError, ValueError):
        return schema.SCHEMA_VERSION
    return "1.0" if schema.EXECUTED_ACTION_FEATURE_V1 in features else schema.SCHEMA_VERSION


def _set_aside(session: Session, path: Path) -> str:
    quarantine = session.episode_dir / DAMAGED_DIR
    quarantine.mkdir(exist_ok=True)
    target = quarantine / path.name
    n = 1
    while target.exists():  # an earlier damaged copy of the same episode stays too
        target = quarantine / f"{path.name}.{n}"
        n += 1
    path.rename(target)
    return path.name


def recover_session(root: Path, on_episode=None, command: str | None = None) -> dict:
    """Rebuild the session's derived data from its intact episode files; returns what was done."""
    session = Session(root)
    if not session.root.exists():
        raise SessionError(f"no session at {root}: the directory does not exist")
    if not session.exists() and not session.partial_files():
        raise SessionError(f"no session at {root}: it has neither {session.manifest_path.name} nor episode files")
    with SessionLock(session.root, command):
        manifest, manifest_finding, sealed = load_manifest(session)  # NewerSchemaError: refuse
        if manifest is not None and manifest.get("config"):
            config = dict(manifest["config"])
            version = str(manifest.get("schema_version") or "1.0")
        else:
            config = _config_from_episodes(session)
            version = _schema_without_manifest(session)
        removed = [p.name for p in session.partial_files()]
        for partial in session.partial_files():
            partial.unlink()
        trusted = recorded_digests(manifest) if sealed else {}
        good, damaged = check_episode_files(session, trusted)
        moved = [_set_aside(session, path) for path, _why in damaged]
        from patchdata.tasks.base import TaskConfig

        stats = rebuild_derived(
            session,
            config,
            TaskConfig().control_freq,
            task_config=(manifest or {}).get("task_config"),
            on_episode=on_episode,
            digests=good,
            schema_version=version,
        )
    return {
        **stats,
        "damaged": moved,
        "damaged_why": {path.name: why for path, why in damaged},
        "partial_removed": removed,
        "manifest_rebuilt": manifest_finding is not None,
        "schema_version": version,
    }
