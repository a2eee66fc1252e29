"""Recover a session after a crash or damage: set aside unreadable episode files and
rebuild the LeRobot dataset, the transition table and the manifest from the MCAP files.

Usage::

    report = recover_session(Path("datasets/demo"))
    report["damaged"]       # files moved to episodes/damaged/
"""

from __future__ import annotations

import json
from pathlib import Path

from recorders.config import RecorderConfig
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.session import Session, SessionError, read_episodes, rebuild_derived


def _config_from_episodes(session: Session) -> dict:
    for path in session.episode_paths():
        try:
            ep = read_episode(path, with_images=False)
        except Exception:
            continue
        if "config.json" in ep.attachments:
            return RecorderConfig.from_dict(json.loads(ep.attachments["config.json"])["recorder"]).to_dict()
    raise SessionError(f"cannot recover {session.root}: neither the manifest nor any readable episode holds the recorder configuration")


def recover_session(root: Path, on_episode=None) -> dict:
    """Rebuild the session's derived data; returns what was done."""
    session = Session(root)
    if not session.root.exists():
        raise SessionError(f"no session at {root}: the directory does not exist")
    if not session.exists() and not session.partial_files():
        raise SessionError(f"no session at {root}: it has neither {session.manifest_path.name} nor episode files")
    try:
        config = session.config()
    except SessionError:
        config = _config_from_episodes(session)
    removed = [p.name for p in session.partial_files()]
    for partial in session.partial_files():
        partial.unlink()
    _, damaged = read_episodes(session, with_images=False, skip_damaged=True)
    moved = []
    if damaged:
        quarantine = session.episode_dir / "damaged"
        quarantine.mkdir(exist_ok=True)
        for path, _why in damaged:
            path.rename(quarantine / path.name)
            moved.append(path.name)
    from patchdata.tasks.base import TaskConfig

    stats = rebuild_derived(session, config, TaskConfig().control_freq, on_episode=on_episode)
    return {**stats, "damaged": moved, "partial_removed": removed}
