"""A recording session on disk: its layout, manifest and derived views.

The MCAP files under ``episodes/`` are the source of truth. The LeRobot dataset, the
transition table and the manifest's per-episode entries are derived from them and can
always be rebuilt (:func:`rebuild_derived`, which ``patchdata recover`` runs). The manifest
records the size and SHA-256 of every file and its own checksum
(:mod:`patchdata.dataset.integrity`); reading it refuses a session written by a newer
patchdata (:mod:`patchdata.dataset.versions`).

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
from patchdata.dataset.errors import SessionError
from patchdata.dataset.mcap_episode import PARTIAL_SUFFIX, DamagedEpisodeError, EpisodeData, read_episode
from patchdata.files import atomic_write

EPISODE_GLOB = "episode_*.mcap"


def software_versions() -> dict[str, str]:
    """Versions of the packages a session's data depends on."""
    out = {"python": platform.python_version()}
    for name in ("patchdata", "robosuite", "mujoco", "lerobot", "mcap", "numpy", "torch", "rerun-sdk", "scikit-learn"):
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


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
        """The manifest, checked: SessionError if missing or damaged, NewerSchemaError if too new.

        Its own checksum is verified first (a sealed manifest that changed is damaged), then its
        schema version (:func:`patchdata.dataset.versions.check_readable`).
        """
        from patchdata.dataset.integrity import manifest_seal
        from patchdata.dataset.versions import check_readable

        if not self.manifest_path.exists():
            raise SessionError(f"{self.root} has no {schema.MANIFEST_FILE}; run `patchdata recover {self.root}` to rebuild it from the episode files")
        data = self.manifest_path.read_bytes()
        damaged = f"run `patchdata recover {self.root}` to rebuild it from the episode files"
        if manifest_seal(data) == "damaged":
            raise SessionError(f"{self.manifest_path} is damaged (its checksum does not match its contents); {damaged}")
        try:
            manifest = json.loads(data)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise SessionError(f"{self.manifest_path} is damaged ({exc.msg if hasattr(exc, 'msg') else exc}); {damaged}") from None
        if not isinstance(manifest, dict):
            raise SessionError(f"{self.manifest_path} is damaged (not a JSON object); {damaged}")
        check_readable(manifest.get("schema_version"), self.root)
        return manifest

    def config(self) -> dict:
        """The recorder configuration stored with the session (as saved by the recorder)."""
        return dict(self.read_manifest()["config"])

    def write_manifest(
        self, config: dict, episodes: list[dict], task_config: dict | None = None, derived: dict[str, dict] | None = None, schema_version: str | None = None
    ) -> None:
        """Write the manifest atomically and sealed with its own checksum.

        ``config`` is the recorder configuration as a dict; ``derived`` the digests of the
        derived files (:func:`patchdata.dataset.integrity.digest_derived`); ``schema_version``
        keeps an older session's version (default: this patchdata's).
        """
        from patchdata.dataset.integrity import seal_manifest

        payload = {
            "schema_version": schema_version or schema.SCHEMA_VERSION,
            "created_by": "patchdata record",
            "updated": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "software": software_versions(),
            "task": config.get("task"),
            "seed": config.get("seed"),
            "config": config,
            "task_config": task_config or {},
            "phases": list(schema.PHASES),
            "episodes": sorted(episodes, key=lambda e: e["episode"]),
            "derived": dict(sorted((derived or {}).items())),
        }
        self.root.mkdir(parents=True, exist_ok=True)
        atomic_write(self.manifest_path, seal_manifest(payload))


def manifest_entry(summary: dict, path: Path, digest=None) -> dict:
    """The manifest's record of one finished episode, with the file's size and SHA-256.

    ``digest`` (a :class:`~patchdata.dataset.integrity.FileDigest`) is the one taken when the
    episode was finished; without it the file is hashed now.
    """
    from patchdata.dataset.integrity import hash_file

    keys = ("episode", "trial", "seed", "frames", "outcome", "reason", "transitions", "unexpected", "demo", "status")
    digest = digest or hash_file(path)
    extra = {"corrected_frames": summary["corrected_frames"]} if "corrected_frames" in summary else {}  # corrections mode
    return {**{k: summary.get(k) for k in keys}, **extra, "file": f"{schema.EPISODE_DIR}/{path.name}", "size": digest.size, "sha256": digest.sha256}


def resume_command(root: Path, config: dict) -> str:
    """The ``patchdata record ... --resume`` line that continues the session ``root``."""
    parts = ["patchdata record", f"--out {root}"]
    task = str(config.get("task") or "")
    if task and task.rsplit("-v", 1)[0] != "shape-insertion":
        parts.append(f"--task {task}")
    if config.get("obstacle"):
        parts.append("--obstacle")
    if config.get("mode") and config.get("mode") != "patch":
        parts.append(f"--mode {config['mode']}")
    if config.get("models"):
        parts.append(f"--models {config['models']}")
    if config.get("mode") == "corrections" and config.get("expert") in ("keyboard", "spacemouse"):
        parts.append(f"--expert {config['expert']}")  # a person's corrections (HG-DAgger)
    if config.get("trials"):
        parts.append("--trials " + ",".join(str(t) for t in config["trials"]))
    if config.get("episodes"):
        parts.append(f"--episodes {config['episodes']}")
    return " ".join(parts + ["--resume"])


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
    from patchdata.spaces import CAMERAS

    names: set[str] = set()
    for ep in episodes:
        if ep.n_frames:
            names.update(name for name, frames in ep.images.items() if frames)
    return tuple(c for c in CAMERAS if c in names) + tuple(sorted(names - set(CAMERAS)))


def build_lerobot(
    session: Session, episodes: list[EpisodeData], use_videos: bool, fps: int, on_episode: Callable[[int], None] | None = None, schema_major: int = 2
) -> None:
    """(Re)write the LeRobot v3 dataset from episode data through ``LeRobotDataset``.

    Episodes without frames have no LeRobot episode; every frame carries patchdata's
    episode number (:data:`~patchdata.dataset.schema.EPISODE_FEATURE`) to join on.
    ``schema_major=1`` writes the layout of schema 1.x instead (``action.executed``, no
    episode column), so that recovering an old session does not migrate it unasked.
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from patchdata.dataset import lerobot_embed

    lerobot_embed.install()
    if session.lerobot_root.exists():
        shutil.rmtree(session.lerobot_root)
    sized = [ep for ep in episodes if ep.n_frames]
    if not sized:
        return
    cameras = recorded_cameras(sized)
    height, width = sized[0].image(cameras[0], 0).shape[:2] if cameras else (0, 0)
    features = schema.lerobot_features((height, width), use_videos, cameras)
    executed_key = schema.EXECUTED_ACTION_FEATURE
    if schema_major < 2:
        features = _features_v1(features)
        executed_key = schema.EXECUTED_ACTION_FEATURE_V1
    repo_id = f"patchdata/{session.root.name}"
    with _QuietStderr():
        dataset = LeRobotDataset.create(
            repo_id,
            fps=fps,
            features=features,
            root=session.lerobot_root,
            robot_type="franka_panda",
            use_videos=use_videos and bool(cameras),
            streaming_encoding=use_videos and bool(cameras),
        )
        try:
            for ep in sized:
                task = task_string(ep.metadata)
                number = np.array([int(ep.summary["episode"])], dtype=np.int64)
                for i in range(ep.n_frames):
                    frame = {
                        "observation.state": ep.state[i],
                        "action": ep.intended[i],
                        executed_key: ep.executed[i],
                        schema.EPISODE_FEATURE: number,
                        "phase": np.array([schema.PHASES.index(ep.phase[i])], dtype=np.int64),
                        "waypoint_index": np.array([ep.waypoint_index[i]], dtype=np.int64),
                        "contact": np.array([int(ep.contact[i])], dtype=np.int64),
                        "anomaly": np.array([int(ep.anomaly[i])], dtype=np.int64),
                        "task": task,
                    }
                    if schema_major < 2:
                        del frame[schema.EPISODE_FEATURE]
                    for camera in cameras:
                        frame[f"observation.images.{camera}"] = ep.image(camera, i)
                    dataset.add_frame(frame)
                dataset.save_episode()
                if on_episode is not None:
                    on_episode(int(ep.summary["episode"]))
        finally:
            dataset.finalize()


def _features_v1(features: dict) -> dict:
    """Schema 1.x's LeRobot features from 2.x's: the executed action as ``action.executed``, no episode column."""
    out = {}
    for key, spec in features.items():
        if key == schema.EPISODE_FEATURE:
            continue
        out[schema.EXECUTED_ACTION_FEATURE_V1 if key == schema.EXECUTED_ACTION_FEATURE else key] = spec
    return out


def check_lerobot_loads(session: Session) -> None:
    """Load the LeRobot dataset through lerobot itself; SessionError (one line) if it does not.

    Run once when the dataset is built, before its files are hashed: afterwards the recorded
    hashes show that the files are still the ones lerobot loaded.
    """
    if not session.lerobot_root.exists():
        return
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    try:
        LeRobotDataset(f"patchdata/{session.root.name}", root=session.lerobot_root)
    except Exception as exc:  # any failure to load is reported in one line
        first = str(exc).splitlines()[0] if str(exc) else ""
        raise SessionError(f"the LeRobot dataset just built in {session.lerobot_root} does not load ({type(exc).__name__}: {first})") from None


def build_transitions(session: Session, episodes: list[EpisodeData]) -> int:
    """(Re)write the Parquet table with one row per plan transition; returns the row count."""
    import pandas as pd

    rows = []
    for ep in episodes:
        for record in ep.transitions:
            t = record["transition"]
            rows.append(
                {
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
                }
            )
    table = pd.DataFrame(
        rows,
        columns=[
            "episode",
            "trial",
            "frame_index",
            "waypoint_index",
            "phase",
            "label",
            "reason",
            "start_pos",
            "start_quat",
            "start_contact",
            "action",
            "expected_pos",
            "expected_quat",
            "expected_contact",
            "observed_pos",
            "observed_quat",
            "observed_contact",
            "error_pos_m",
            "error_rot",
            "sigma_pos_m",
            "sigma_rot",
            "bound_z",
        ],
    )
    atomic_write(session.transitions_path, lambda f: table.to_parquet(f, index=False, write_page_checksum=True), fsync=False)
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


def rebuild_derived(
    session: Session,
    config: dict,
    fps: int,
    task_config: dict | None = None,
    on_episode: Callable[[int], None] | None = None,
    digests: dict | None = None,
    schema_version: str | None = None,
) -> dict:
    """Rebuild the LeRobot dataset, transition table and manifest from the MCAP files.

    ``config`` is the recorder configuration as a dict (its ``use_videos`` picks video or
    image storage for the cameras). ``digests`` maps episode files (relative paths) to the
    :class:`~patchdata.dataset.integrity.FileDigest` taken when each was finished; files
    without one are hashed now. ``schema_version`` keeps an older session in its own schema
    (default: this patchdata's). The new derived files are checked to load through lerobot
    and hashed into the manifest.
    """
    from patchdata.dataset.integrity import digest_derived
    from patchdata.dataset.versions import check_readable

    version = schema_version or schema.SCHEMA_VERSION
    major = check_readable(version, session.root)
    episodes, _ = read_episodes(session)
    build_lerobot(session, episodes, bool(config.get("use_videos", True)), fps, on_episode, schema_major=major)
    n_rows = build_transitions(session, episodes)
    check_lerobot_loads(session)
    digests = digests or {}
    entries = [manifest_entry(ep.summary, ep.path, digests.get(f"{schema.EPISODE_DIR}/{ep.path.name}")) for ep in episodes]
    session.write_manifest(config, entries, task_config, derived=digest_derived(session.root), schema_version=version)
    return {"episodes": len(episodes), "frames": sum(ep.n_frames for ep in episodes), "transitions": n_rows}
