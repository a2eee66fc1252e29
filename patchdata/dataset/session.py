"""A recording session on disk: its layout, manifest and derived views.

The MCAP files under ``episodes/`` are the source of truth. The LeRobot dataset, the
transition table and the manifest's per-episode entries are derived from them and can
always be rebuilt (:func:`rebuild_derived`, which ``patchdata recover`` runs).

Usage::

    session = Session(Path("datasets/demo"))
    session.episode_paths()          # finished episodes, in order
    rebuild_derived(session)         # LeRobot dataset + transitions.parquet + manifest
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import sys
import time
from collections.abc import Callable
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np

from patchdata.dataset import schema
from patchdata.dataset.mcap_episode import PARTIAL_SUFFIX, DamagedEpisodeError, EpisodeData, read_episode

EPISODE_GLOB = "episode_*.mcap"


class SessionError(Exception):
    """A session cannot be used as asked; the message says why and what to do."""


def software_versions() -> dict[str, str]:
    """Versions of the packages a session's data depends on."""
    out = {"python": platform.python_version()}
    for name in ("patchdata", "robosuite", "mujoco", "lerobot", "mcap", "numpy", "torch", "rerun-sdk", "scikit-learn"):
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class Session:
    """Paths and bookkeeping of one session directory."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    @property
    def episode_dir(self) -> Path:
        """Where the MCAP files live."""
        return self.root / schema.EPISODE_DIR

    @property
    def manifest_path(self) -> Path:
        """The manifest file."""
        return self.root / schema.MANIFEST_FILE

    @property
    def lerobot_root(self) -> Path:
        """Root of the derived LeRobot dataset."""
        return self.root / schema.LEROBOT_DIR

    @property
    def transitions_path(self) -> Path:
        """The derived transition table."""
        return self.root / schema.TRANSITIONS_FILE

    def exists(self) -> bool:
        """Whether the directory holds a session (a manifest or episode files)."""
        return self.manifest_path.exists() or (self.episode_dir.exists() and any(self.episode_dir.glob(EPISODE_GLOB)))

    def episode_path(self, episode: int) -> Path:
        """Path of episode ``episode``'s MCAP file."""
        return self.episode_dir / f"episode_{episode:06d}.mcap"

    def episode_paths(self) -> list[Path]:
        """Finished episode files, in episode order."""
        if not self.episode_dir.exists():
            return []
        return sorted(self.episode_dir.glob(EPISODE_GLOB))

    def finished_episodes(self) -> list[int]:
        """Indices of the finished episodes."""
        return [int(p.stem.split("_")[1]) for p in self.episode_paths()]

    def partial_files(self) -> list[Path]:
        """Files of episodes that were in flight when a recorder stopped."""
        if not self.episode_dir.exists():
            return []
        return sorted(self.episode_dir.glob("*" + PARTIAL_SUFFIX))

    def read_manifest(self) -> dict:
        """The manifest, or a SessionError naming the problem and the fix."""
        if not self.manifest_path.exists():
            raise SessionError(f"{self.root} has no {schema.MANIFEST_FILE}; run `patchdata recover {self.root}` to rebuild it from the episode files")
        try:
            return json.loads(self.manifest_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SessionError(f"{self.manifest_path} is damaged ({exc.msg if hasattr(exc, 'msg') else exc}); run `patchdata recover {self.root}` to rebuild it") from None

    def config(self) -> dict:
        """The recorder configuration stored with the session (as saved by the recorder)."""
        return dict(self.read_manifest()["config"])

    def write_manifest(self, config: dict, episodes: list[dict], task_config: dict | None = None) -> None:
        """Write the manifest atomically; ``config`` is the recorder configuration as a dict."""
        payload = {
            "schema_version": schema.SCHEMA_VERSION,
            "created_by": "patchdata record",
            "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "software": software_versions(),
            "task": config.get("task"),
            "seed": config.get("seed"),
            "config": config,
            "task_config": task_config or {},
            "phases": list(schema.PHASES),
            "episodes": sorted(episodes, key=lambda e: e["episode"]),
        }
        self.root.mkdir(parents=True, exist_ok=True)
        _atomic_write(self.manifest_path, json.dumps(payload, indent=2))


def manifest_entry(summary: dict, path: Path) -> dict:
    """The manifest's record of one finished episode."""
    keys = ("episode", "trial", "seed", "frames", "outcome", "reason", "transitions", "unexpected", "demo", "status")
    return {**{k: summary.get(k) for k in keys}, "file": f"{schema.EPISODE_DIR}/{path.name}"}


def task_string(metadata: dict[str, str]) -> str:
    """The LeRobot task string of an episode."""
    return metadata.get("description") or metadata.get("task", "")


class _QuietStderr:
    """Silence C libraries (the video encoder) that write straight to file descriptor 2."""

    def __enter__(self):
        sys.stderr.flush()
        self._saved = os.dup(2)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        os.close(devnull)
        return self

    def __exit__(self, *exc):
        sys.stderr.flush()
        os.dup2(self._saved, 2)
        os.close(self._saved)


def recorded_cameras(episodes: list[EpisodeData]) -> tuple[str, ...]:
    """The cameras the episodes hold images of, in :data:`~patchdata.tasks.base.CAMERAS` order."""
    from patchdata.tasks.base import CAMERAS

    names: set[str] = set()
    for ep in episodes:
        if ep.n_frames:
            names.update(name for name, frames in ep.images.items() if frames)
    return tuple(c for c in CAMERAS if c in names) + tuple(sorted(names - set(CAMERAS)))


def build_lerobot(session: Session, episodes: list[EpisodeData], use_videos: bool, fps: int, on_episode: Callable[[int], None] | None = None) -> None:
    """(Re)write the LeRobot v3 dataset from episode data through ``LeRobotDataset``.

    Episodes without frames have no LeRobot episode; every frame carries patchdata's
    episode number (:data:`~patchdata.dataset.schema.EPISODE_FEATURE`) to join on.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    if session.lerobot_root.exists():
        shutil.rmtree(session.lerobot_root)
    sized = [ep for ep in episodes if ep.n_frames]
    if not sized:
        return
    cameras = recorded_cameras(sized)
    height, width = sized[0].image(cameras[0], 0).shape[:2] if cameras else (0, 0)
    features = schema.lerobot_features((height, width), use_videos, cameras)
    repo_id = f"patchdata/{session.root.name}"
    with _QuietStderr():
        dataset = LeRobotDataset.create(repo_id, fps=fps, features=features, root=session.lerobot_root, robot_type="franka_panda", use_videos=use_videos and bool(cameras), streaming_encoding=use_videos and bool(cameras))
        try:
            for ep in sized:
                task = task_string(ep.metadata)
                number = np.array([int(ep.summary["episode"])], dtype=np.int64)
                for i in range(ep.n_frames):
                    frame = {
                        "observation.state": ep.state[i],
                        "action": ep.intended[i],
                        schema.EXECUTED_ACTION_FEATURE: ep.executed[i],
                        schema.EPISODE_FEATURE: number,
                        "phase": np.array([schema.PHASES.index(ep.phase[i])], dtype=np.int64),
                        "waypoint_index": np.array([ep.waypoint_index[i]], dtype=np.int64),
                        "contact": np.array([int(ep.contact[i])], dtype=np.int64),
                        "anomaly": np.array([int(ep.anomaly[i])], dtype=np.int64),
                        "task": task,
                    }
                    for camera in cameras:
                        frame[f"observation.images.{camera}"] = ep.image(camera, i)
                    dataset.add_frame(frame)
                dataset.save_episode()
                if on_episode is not None:
                    on_episode(int(ep.summary["episode"]))
        finally:
            dataset.finalize()


def build_transitions(session: Session, episodes: list[EpisodeData]) -> int:
    """(Re)write the Parquet table with one row per plan transition; returns the row count."""
    import pandas as pd

    rows = []
    for ep in episodes:
        for record in ep.transitions:
            t = record["transition"]
            rows.append({
                "episode": int(ep.summary["episode"]),
                "trial": int(ep.summary.get("trial", -1)),
                "frame_index": int(record["frame_index"]),
                "waypoint_index": int(record["waypoint_index"]),
                "phase": record["phase"],
                "label": t["label"],
                "reason": t["reason"],
                "start_pos": t["start"]["pos"],
                "start_quat": t["start"]["quat"],
                "start_contact": t["start"]["contact"],
                "action": t["action"],
                "expected_pos": t["expected"]["pos"],
                "expected_quat": t["expected"]["quat"],
                "expected_contact": t["expected"]["contact"],
                "observed_pos": t["observed"]["pos"],
                "observed_quat": t["observed"]["quat"],
                "observed_contact": t["observed"]["contact"],
                "error_pos_m": t["error_pos_m"],
                "error_rot": t["error_rot"],
                "sigma_pos_m": t["sigma_pos_m"],
                "sigma_rot": t["sigma_rot"],
                "bound_z": t["bound_z"],
            })
    table = pd.DataFrame(rows, columns=[
        "episode", "trial", "frame_index", "waypoint_index", "phase", "label", "reason", "start_pos", "start_quat",
        "start_contact", "action", "expected_pos", "expected_quat", "expected_contact", "observed_pos", "observed_quat",
        "observed_contact", "error_pos_m", "error_rot", "sigma_pos_m", "sigma_rot", "bound_z",
    ])
    tmp = session.transitions_path.with_name(session.transitions_path.name + ".tmp")
    table.to_parquet(tmp, index=False)
    os.replace(tmp, session.transitions_path)
    return len(table)


def read_episodes(session: Session, with_images: bool = True, skip_damaged: bool = False) -> tuple[list[EpisodeData], list[tuple[Path, str]]]:
    """Read every finished episode; damaged ones raise, or are returned apart with ``skip_damaged``."""
    good, damaged = [], []
    for path in session.episode_paths():
        try:
            good.append(read_episode(path, with_images=with_images))
        except DamagedEpisodeError as exc:
            if not skip_damaged:
                raise
            damaged.append((path, str(exc)))
    return good, damaged


def rebuild_derived(session: Session, config: dict, fps: int, task_config: dict | None = None, on_episode: Callable[[int], None] | None = None) -> dict:
    """Rebuild the LeRobot dataset, transition table and manifest from the MCAP files.

    ``config`` is the recorder configuration as a dict (its ``use_videos`` picks video or
    image storage for the cameras).
    """
    episodes, _ = read_episodes(session)
    build_lerobot(session, episodes, bool(config.get("use_videos", True)), fps, on_episode)
    n_rows = build_transitions(session, episodes)
    entries = [manifest_entry(ep.summary, ep.path) for ep in episodes]
    session.write_manifest(config, entries, task_config)
    return {"episodes": len(episodes), "frames": sum(ep.n_frames for ep in episodes), "transitions": n_rows}
