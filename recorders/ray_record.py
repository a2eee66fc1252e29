"""Recording on Ray: each actor keeps one task (simulator and renderer) for many episodes.

:func:`record_on_ray` is the ``ray`` branch of :func:`recorders.record.record_session`: it
hands the missing episodes to a :class:`recorders.ray_pool.RayPool` and reports each one as
its file lands in the session, exactly as the local workers do, so the manifest, the lock,
the full-disk handling and the derived views are the recorder's own.

Usage::

    from recorders.ray_pool import RayOptions
    record_session(Path("datasets/demo"), RecorderConfig(episodes=8), workers=2, ray=RayOptions())
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from recorders.config import RecorderConfig
from recorders.ray_pool import RayOptions, RayPool, ray_connection


class RecordRunner:
    """Actor side: records episodes of one config into ``scratch/episodes/``."""

    def __init__(self, scratch: Path, config: dict) -> None:
        from patchdata.dataset.session import Session
        from recorders.episode import EpisodeRunner, make_task

        self.config = RecorderConfig.from_dict(config)
        self.session = Session(Path(scratch))
        self.session.episode_dir.mkdir(parents=True, exist_ok=True)
        self.task = make_task(self.config)
        self.runner = EpisodeRunner(self.task, self.config)
        self.attachments = self.runner.config_attachment()

    def run(self, episode: int) -> tuple[dict, Path]:
        """Record one episode; returns its summary and its finished file."""
        path = self.session.episode_path(episode)
        return self.runner.run(episode, path, self.attachments), path

    def close(self) -> None:
        """Release the simulator."""
        self.task.close()


def record_on_ray(session, config: RecorderConfig, todo: list[int], workers: int, report: Callable[[dict], None], options: RayOptions) -> None:
    """Record ``todo`` into ``session`` on Ray actors (``workers`` <= 0: one per CPU of the cluster);
    ``report(summary)`` runs in the driver once each episode's file is in place."""
    if not todo:
        return
    with ray_connection(options) as cluster:
        n = workers if workers > 0 else cluster.cpus
        pool = RayPool(("recorders.ray_record:RecordRunner", {"config": config.to_dict()}), min(n, len(todo)), options, what="recording")
        pool.run(todo, destination=session.episode_path, on_done=lambda _episode, summary: report(summary), describe=lambda e: f"{e:06d}")
