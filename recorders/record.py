"""Record a session: Algorithm 1 over the task's trials, one MCAP file per episode.

The recorder holds the session's write lock (:class:`patchdata.dataset.lock.SessionLock`)
while it writes. Each finished episode is hashed by the driver, which records it in the
manifest. When a write fails for lack of space or an I/O error, the episode in flight is
dropped, every finished one stays as it is, and :class:`DiskFullError` says how much space the
rest needs and how to continue.

Usage::

    from recorders.ray_pool import RayOptions
    from recorders.record import record_session
    stats = record_session(Path("datasets/demo"), RecorderConfig(episodes=4), workers=1)
    stats = record_session(Path("datasets/demo-ray"), RecorderConfig(episodes=8), workers=2, ray=RayOptions())   # Ray actors

``workers`` > 1 runs episodes in local spawned processes; ``ray`` (a
:class:`recorders.ray_pool.RayOptions`) runs them on Ray actors instead, locally or on a
cluster (:mod:`recorders.ray_record`, docs/scaling.md).

``runner`` replaces the episode runner (:class:`recorders.episode.EpisodeRunner`, Algorithm 1)
by another with the same ``run`` / ``config_attachment``: a module-level callable
``runner(task, config, viewer)``, so spawned workers can import it by name. A layer above
passes its own episodes this way and keeps the recorder's lock, manifest, resume and
full-disk handling (``--mode corrections``: :func:`eval.corrections.record_corrections`).
"""

from __future__ import annotations

import errno
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from recorders.config import RecorderConfig, recorder_config_of
from patchdata.dataset.errors import DiskFullError
from patchdata.dataset.integrity import FileDigest, check_episode_files, hash_file, recorded_digests
from patchdata.dataset.lock import SessionLock, check_unlocked
from patchdata.dataset.session import Session, SessionError, manifest_entry, read_episodes, rebuild_derived, resume_command
from patchdata.dataset.versions import check_readable

WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EIO, errno.EFBIG)
"""Write failures that stop a recording cleanly (no space, quota, I/O error, file too large)."""
DERIVED_FRACTION = 0.25
"""Space the derived views take, as a fraction of the MCAP files (measured: 0.18 at 48 px)."""

if TYPE_CHECKING:
    from patchdata.viewer.live import LiveViewer
    from recorders.ray_pool import RayOptions


@dataclass
class Progress:
    """Running totals shown by the progress bar."""

    episodes: int = 0
    frames: int = 0
    unexpected: int = 0
    demos: int = 0
    started: float = field(default_factory=time.perf_counter)
    summaries: list[dict] = field(default_factory=list)

    def add(self, summary: dict) -> None:
        """Count one finished episode."""
        self.episodes += 1
        self.frames += summary["frames"]
        self.unexpected += summary["unexpected"]
        self.demos += int(summary["demo"])
        self.summaries.append(summary)

    @property
    def fps(self) -> float:
        """Recorded frames per wall-clock second."""
        return self.frames / max(time.perf_counter() - self.started, 1e-9)


def _run_episodes(
    root: str,
    config: RecorderConfig,
    episodes: list[int],
    report: Callable[[dict], None],
    viewer: LiveViewer | None = None,
    make_runner: Callable | None = None,
) -> None:
    from recorders.episode import EpisodeRunner, make_task

    session = Session(Path(root))
    task = make_task(config)
    try:
        runner = make_runner(task, config, viewer) if make_runner is not None else EpisodeRunner(task, config, viewer=viewer)
        attachments = runner.config_attachment()
        for episode in episodes:
            report(runner.run(episode, session.episode_path(episode), attachments))
    finally:
        task.close()


def _worker(root: str, config: RecorderConfig, episodes: list[int], viewer: LiveViewer | None, make_runner: Callable | None, queue) -> None:
    from patchdata._runtime import limit_threads

    limit_threads(1)  # one simulator per core
    try:
        _run_episodes(root, config, episodes, queue.put, viewer, make_runner)
        queue.put({"worker_done": True})
    except KeyboardInterrupt:
        queue.put({"worker_done": True, "interrupted": True})
    except Exception as exc:  # reported to the parent, which stops the session
        queue.put(
            {"worker_done": True, "error": f"{type(exc).__name__}: {exc}", "errno": getattr(exc, "errno", None), "filename": getattr(exc, "filename", None)}
        )


def prepare_session(root: Path, config: RecorderConfig, resume: bool, check_lock: bool = True) -> tuple[Session, RecorderConfig, list[int]]:
    """Check the target directory and return the session, its config and the episodes to record.

    Refuses (SessionError, one line) a session another writer holds (unless ``check_lock`` is
    False: the caller holds the lock), an existing session
    without ``resume``, a session of a newer schema or, with ``resume``, of an older one
    (``patchdata migrate`` it first) or of another task, obstacle or mode, or (with a plan,
    ``config.plan``) one recorded without that plan. A session recorded from a plan resumes
    its own plan.
    """
    session = Session(root)
    if check_lock and session.root.exists():
        check_unlocked(session.root)
    if session.exists() and not resume:
        raise SessionError(f"{root} already holds a session; pass --resume to continue it or choose another --out")
    if resume:
        if not session.exists():
            raise SessionError(f"nothing to resume in {root}: no session there; drop --resume to start one")
        manifest = session.read_manifest()  # damaged: recover first; newer schema: refused
        if check_readable(manifest.get("schema_version"), root) < 2:
            raise SessionError(f"{root} has schema {manifest.get('schema_version')}; run `patchdata migrate {root}` before recording more episodes into it")
        stored = recorder_config_of(dict(manifest["config"]))
        if stored.task != config.task or stored.obstacle != config.obstacle or stored.mode != config.mode:
            raise SessionError(f"--resume must keep the session's task, obstacle and mode ({stored.task}, obstacle={stored.obstacle}, mode={stored.mode})")
        if stored.mode == "corrections" and Path(stored.models).resolve() != Path(config.models).resolve():
            raise SessionError(f"{root} records the corrections of {stored.models}; resume it with --models {stored.models}, or record these into a new --out")
        if config.plan and config.plan != stored.plan:
            what = "from another plan" if stored.plan else "without a plan"
            raise SessionError(f"{root} was recorded {what}; record this plan into a new --out (train on both sessions), or resume without --plan")
        # a session recorded from a plan continues its own plan: its length is fixed
        config = stored if stored.plan else replace(stored, episodes=max(config.episodes, stored.episodes))
    done = set(session.finished_episodes())
    todo = [e for e in range(config.episodes) if e not in done]
    return session, config, todo


def _existing_entries(session: Session, resume: bool) -> tuple[dict[int, dict], dict[str, FileDigest], dict]:
    """Manifest entries and digests of the episodes already there, verified; refuses damaged ones."""
    if not resume:
        return {}, {}, {}
    manifest = session.read_manifest()
    good, damaged = check_episode_files(session, recorded_digests(manifest))
    if damaged:
        path, why = damaged[0]
        raise SessionError(f"{path} is damaged ({why}); run `patchdata recover {session.root}` to set it aside, then --resume records it again")
    entries = {int(e["episode"]): e for e in manifest.get("episodes", []) if e.get("file") in good}
    listed = {e["file"] for e in entries.values()}
    unlisted = [session.root / rel for rel in good if rel not in listed]
    if unlisted:  # finished after the last manifest write: summaries from the files themselves
        for ep in read_episodes(session, with_images=False)[0]:
            if ep.path in unlisted:
                rel = ep.path.relative_to(session.root).as_posix()
                entries[int(ep.summary["episode"])] = manifest_entry(ep.summary, ep.path, good[rel])
    return entries, good, manifest.get("derived") or {}


def _prior_episode_bytes(config: RecorderConfig) -> int:
    """A guess at one episode's MCAP size before any finished: PNGs dominate (measured at 48 px:
    ~310 frames of 3 cameras at about half the raw RGB size)."""
    from patchdata.tasks.base import CAMERAS

    return int(310 * len(CAMERAS) * config.camera_size**2 * 3 * 0.5)


def _space_needed(session: Session, config: RecorderConfig) -> tuple[int, int, int, bool]:
    """(bytes needed, episodes left, bytes per episode, whether that is a guess: none finished)."""
    sizes = [p.stat().st_size for p in session.episode_paths()]
    left = max(0, config.episodes - len(sizes))
    mean = int(sum(sizes) / len(sizes)) if sizes else _prior_episode_bytes(config)
    total_mcap = sum(sizes) + left * mean
    return int(left * mean + DERIVED_FRACTION * total_mcap), left, mean, not sizes


def _disk_full(session: Session, config: RecorderConfig, code: int | None, filename: str | None, building: bool = False) -> DiskFullError:
    """Clean up after a failed write and say how much space the rest needs, in one line."""
    for partial in session.partial_files():  # of workers stopped mid-episode; ours is gone already
        partial.unlink(missing_ok=True)
    for tmp in session.root.glob("*.tmp"):
        tmp.unlink(missing_ok=True)
    need, left, mean, guess = _space_needed(session, config)
    free = shutil.disk_usage(session.root).free
    what = os.strerror(code) if code else "a write failed"
    where = f" ({filename})" if filename else ""
    kept = len(session.episode_paths())
    basis = "a guess from the camera size: no episode finished" if guess else "from the finished episodes' sizes"
    lost = "while building the derived views" if building else "the episode in flight was dropped"
    return DiskFullError(
        f"{what} writing {session.root}{where}: {lost}, {kept} finished episode{'s' if kept != 1 else ''} kept; "
        f"about {need / 1e6:.1f} MB more are needed for {left} more episode{'s' if left != 1 else ''} of ~{mean / 1e6:.1f} MB and the derived views ({basis}), "
        f"{free / 1e6:.1f} MB are free; free space, then continue with `{resume_command(session.root, config.to_dict())}`"
    )


class _WriteFailed(Exception):
    """A worker's write failed with one of WRITE_ERRNOS."""

    def __init__(self, code: int | None, filename: str | None, building: bool = False) -> None:
        super().__init__(code, filename)
        self.code, self.filename, self.building = code, filename, building


def record_session(
    root: Path,
    config: RecorderConfig,
    resume: bool = False,
    workers: int = 1,
    on_episode: Callable[[Progress], None] | None = None,
    on_rebuild: Callable[[int], None] | None = None,
    viewer: LiveViewer | None = None,
    command: str | None = None,
    ray: RayOptions | None = None,
    runner: Callable | None = None,
) -> Progress:
    """Record the missing episodes of a session, then build its derived views.

    ``viewer`` (a :class:`patchdata.viewer.live.LiveViewer`) streams every episode live to a
    Rerun viewer, one recording per episode; parallel workers each stream to it too.
    ``command`` is what the lock file shows (default: this process's command line).
    ``ray`` runs the episodes on Ray actors, ``workers`` of them (<= 0: one per CPU of the
    cluster); the driver alone writes the session. ``viewer`` cannot be combined with it.
    ``runner`` replaces the episode runner (module docstring); not with ``ray``.
    Raises SessionLockedError if another writer holds the session, DiskFullError when a
    write fails for lack of space.
    """
    if ray is not None and viewer is not None:
        raise ValueError("a live viewer streams from local workers only; record without Ray or without the viewer")
    if ray is not None and runner is not None:
        raise ValueError("Ray actors run the recorder's own episodes only; record these without Ray")
    prepare_session(root, config, resume)
    Path(root).mkdir(parents=True, exist_ok=True)
    with SessionLock(Path(root), command):
        session, config, todo = prepare_session(root, config, resume, check_lock=False)  # again, now that nobody else writes
        for partial in session.partial_files():
            partial.unlink()
        try:
            return _record_locked(session, config, todo, resume, workers, on_episode, on_rebuild, viewer, ray, runner)
        except _WriteFailed as exc:
            raise _disk_full(session, config, exc.code, exc.filename, exc.building) from None
        except OSError as exc:
            if exc.errno not in WRITE_ERRNOS:
                raise
            raise _disk_full(session, config, exc.errno, exc.filename) from None


def _record_locked(
    session: Session, config: RecorderConfig, todo: list[int], resume: bool, workers: int, on_episode, on_rebuild, viewer, ray=None, runner=None
) -> Progress:
    root = session.root
    session.episode_dir.mkdir(parents=True, exist_ok=True)
    progress = Progress()
    entries, digests, derived = _existing_entries(session, resume)
    session.write_manifest(config.to_dict(), list(entries.values()), derived=derived)

    def report(summary: dict) -> None:
        path = session.episode_path(summary["episode"])
        digest = hash_file(path)  # the file was just finished and renamed into place
        digests[path.relative_to(root).as_posix()] = digest
        entries[summary["episode"]] = manifest_entry(summary, path, digest)
        session.write_manifest(config.to_dict(), list(entries.values()), derived=derived)
        progress.add(summary)
        if on_episode is not None:
            on_episode(progress)

    interrupted = False
    try:
        if ray is not None:
            from recorders.ray_record import record_on_ray

            record_on_ray(session, config, todo, workers, report, ray)
        elif workers <= 1 or len(todo) <= 1:
            _run_episodes(str(root), config, todo, report, viewer, runner)
        else:
            _run_parallel(str(root), config, todo, workers, report, viewer, runner)
    except KeyboardInterrupt:
        interrupted = True
    from patchdata.tasks.base import TaskConfig

    try:
        rebuild_derived(session, config.to_dict(), TaskConfig().control_freq, on_episode=on_rebuild, digests=digests)
    except OSError as exc:
        if exc.errno not in WRITE_ERRNOS:
            raise
        raise _WriteFailed(exc.errno, exc.filename, building=True) from None
    if interrupted:
        raise KeyboardInterrupt
    return progress


def _run_parallel(
    root: str,
    config: RecorderConfig,
    todo: list[int],
    workers: int,
    report: Callable[[dict], None],
    viewer: LiveViewer | None = None,
    runner: Callable | None = None,
) -> None:
    from patchdata.runner import run_in_processes, shards

    def on_done(msg: dict) -> None:
        if msg.get("errno") in WRITE_ERRNOS:
            raise _WriteFailed(msg["errno"], msg.get("filename"))  # stop the others: the disk is full

    errors = run_in_processes(_worker, [(root, config, shard, viewer, runner) for shard in shards(todo, workers)], report, on_done)
    if errors:
        raise RuntimeError(f"a recording worker failed: {errors[0]['error']}")
