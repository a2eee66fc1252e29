"""Record a session: Algorithm 1 over the task's trials, one MCAP file per episode.

Usage::

    from recorders.record import record_session
    stats = record_session(Path("datasets/demo"), RecorderConfig(episodes=4), workers=1)
"""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from recorders.config import RecorderConfig
from patchdata.dataset.session import Session, SessionError, manifest_entry, read_episodes, rebuild_derived

if TYPE_CHECKING:
    from patchdata.viewer.live import LiveViewer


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


def _make_task(config: RecorderConfig):
    from patchdata.tasks import make, spec

    kwargs = {"camera_height": config.camera_size, "camera_width": config.camera_size}
    if spec(config.task).supports_obstacle:
        kwargs["obstacle"] = config.obstacle
    return make(config.task, **kwargs)


def _run_episodes(root: str, config: RecorderConfig, episodes: list[int], report: Callable[[dict], None], viewer: LiveViewer | None = None) -> None:
    from recorders.episode import EpisodeRunner

    session = Session(Path(root))
    task = _make_task(config)
    try:
        runner = EpisodeRunner(task, config, viewer=viewer)
        attachments = runner.config_attachment()
        for episode in episodes:
            report(runner.run(episode, session.episode_path(episode), attachments))
    finally:
        task.close()


def _worker(root: str, config: RecorderConfig, episodes: list[int], queue, viewer: LiveViewer | None = None) -> None:
    try:
        _run_episodes(root, config, episodes, queue.put, viewer)
        queue.put({"worker_done": True})
    except KeyboardInterrupt:
        queue.put({"worker_done": True, "interrupted": True})
    except Exception as exc:  # reported to the parent, which stops the session
        queue.put({"worker_done": True, "error": f"{type(exc).__name__}: {exc}"})


def prepare_session(root: Path, config: RecorderConfig, resume: bool) -> tuple[Session, RecorderConfig, list[int]]:
    """Check the target directory and return the session, its config and the episodes to record."""
    session = Session(root)
    if session.exists() and not resume:
        raise SessionError(f"{root} already holds a session; pass --resume to continue it or choose another --out")
    if resume:
        if not session.exists():
            raise SessionError(f"nothing to resume in {root}: no session there; drop --resume to start one")
        stored = RecorderConfig.from_dict(session.config())
        if stored.task != config.task or stored.obstacle != config.obstacle or stored.mode != config.mode:
            raise SessionError(
                f"--resume must keep the session's task, obstacle and mode ({stored.task}, obstacle={stored.obstacle}, mode={stored.mode})"
            )
        config = replace(stored, episodes=max(config.episodes, stored.episodes))
        for partial in session.partial_files():
            partial.unlink()
    done = set(session.finished_episodes())
    todo = [e for e in range(config.episodes) if e not in done]
    return session, config, todo


def record_session(
    root: Path,
    config: RecorderConfig,
    resume: bool = False,
    workers: int = 1,
    on_episode: Callable[[Progress], None] | None = None,
    on_rebuild: Callable[[int], None] | None = None,
    viewer: LiveViewer | None = None,
) -> Progress:
    """Record the missing episodes of a session, then build its derived views.

    ``viewer`` (a :class:`patchdata.viewer.live.LiveViewer`) streams every episode live to a
    Rerun viewer, one recording per episode; parallel workers each stream to it too.
    """
    session, config, todo = prepare_session(root, config, resume)
    session.episode_dir.mkdir(parents=True, exist_ok=True)
    progress = Progress()
    existing, _ = read_episodes(session, with_images=False)
    entries = {int(ep.summary["episode"]): manifest_entry(ep.summary, ep.path) for ep in existing}
    session.write_manifest(config.to_dict(), list(entries.values()))

    def report(summary: dict) -> None:
        entries[summary["episode"]] = manifest_entry(summary, session.episode_path(summary["episode"]))
        session.write_manifest(config.to_dict(), list(entries.values()))
        progress.add(summary)
        if on_episode is not None:
            on_episode(progress)

    interrupted = False
    try:
        if workers <= 1 or len(todo) <= 1:
            _run_episodes(str(root), config, todo, report, viewer)
        else:
            _run_parallel(str(root), config, todo, workers, report, viewer)
    except KeyboardInterrupt:
        interrupted = True
    from patchdata.tasks.base import TaskConfig

    rebuild_derived(session, config.to_dict(), TaskConfig().control_freq, on_episode=on_rebuild)
    if interrupted:
        raise KeyboardInterrupt
    return progress


def _run_parallel(root: str, config: RecorderConfig, todo: list[int], workers: int, report: Callable[[dict], None], viewer: LiveViewer | None = None) -> None:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    shards = [todo[i::workers] for i in range(workers) if todo[i::workers]]
    procs = [ctx.Process(target=_worker, args=(root, config, shard, queue, viewer), daemon=True) for shard in shards]
    for p in procs:
        p.start()
    running = len(procs)
    errors = []
    try:
        while running:
            msg = queue.get()
            if msg.get("worker_done"):
                running -= 1
                if "error" in msg:
                    errors.append(msg["error"])
                continue
            report(msg)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join(timeout=10)
    if errors:
        raise RuntimeError(f"a recording worker failed: {errors[0]}")
