"""One evaluated episode: what an evaluation's cells share, the cell, the episode to run, and
the :class:`Evaluator` that runs it in this process.

Every back end of :func:`eval.protocol.run_cells` runs episodes through an Evaluator: the
loop in the driver, each spawned worker process, each Ray actor (:mod:`eval.ray_eval`). It
keeps one task per (task, obstacle) and one set of loaded models per condition; an episode
is logged as the cell's session's ``episodes/episode_NNNNNN.mcap`` in the recorder's format.

Usage::

    evaluator = Evaluator(Path("runs/demo"), EvalConfig(trials=(4,), camera_size=32))
    cell = Cell("shape-insertion-v0", False, parse_condition("planner"))
    summary = evaluator.run(Item(cell, seed_index=0, seed=0, trial=4, episode=4))
    evaluator.close()
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from eval.conditions import MAX_STEPS, Condition
from patchdata.config import DictConfig

EVAL_SEED_BASE = 1_000_000
"""Evaluation seed s resets trials with seed ``EVAL_SEED_BASE + s``."""


@dataclass(frozen=True)
class EvalConfig(DictConfig):
    """What every cell of an evaluation shares (saved in ``OUT/eval.json`` and each manifest)."""

    trials: tuple[int, ...] | None = None
    """Trial indices; None means all of each task's trials."""
    seeds: tuple[int, ...] = (0,)
    models: str | None = None
    """The ``patchdata train all`` bundle the learned conditions use."""
    images: bool = False
    """Log every camera with every frame (off: only what a controller reads is rendered)."""
    camera_size: int = 64
    max_steps: int = MAX_STEPS
    """Step budget of a finishing controller (skill, DMP, policy)."""


@dataclass(frozen=True)
class Cell:
    """One condition on one task, with or without the obstacle."""

    task: str
    obstacle: bool
    condition: Condition

    @property
    def key(self) -> str:
        """``<task name>[-obstacle]/<condition>``: also the cell's directory under OUT."""
        name = self.task.rsplit("-v", 1)[0]
        return f"{name}{'-obstacle' if self.obstacle else ''}/{self.condition.name}"

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "key": self.key,
            "task": self.task,
            "obstacle": self.obstacle,
            "condition": self.condition.name,
            "kind": self.condition.kind,
            "demos": self.condition.demos,
            "variant": self.condition.variant,
            "learned": self.condition.learned,
            "deployable": self.condition.deployable,
        }


@dataclass(frozen=True)
class Item:
    """One episode to run."""

    cell: Cell
    seed_index: int
    seed: int
    trial: int
    episode: int


class Evaluator:
    """Runs episodes of cells in one process, keeping one task per (task, obstacle) and one
    set of loaded models per condition."""

    def __init__(self, out: Path, config: EvalConfig) -> None:
        self.out = Path(out)
        self.config = config
        self._tasks: dict = {}
        self._models: dict = {}

    def task(self, cell: Cell):
        """The built task of a cell (built once)."""
        key = (cell.task, cell.obstacle)
        if key not in self._tasks:
            from patchdata.tasks import make_task

            self._tasks[key] = make_task(cell.task, camera_size=self.config.camera_size, obstacle=cell.obstacle)
        return self._tasks[key]

    def models(self, cell: Cell):
        """The loaded models of a cell's condition (None for the planner)."""
        if not cell.condition.needs_models:
            return None
        key = (cell.condition.name, cell.task)
        if key not in self._models:
            self._models[key] = cell.condition.load_models(Path(self.config.models) if self.config.models else None, cell.task)
        return self._models[key]

    def run(self, item: Item) -> dict:
        """Run and log one episode; returns its summary."""
        from patchdata.anomaly import AnomalyDetector
        from patchdata.dataset.session import Session
        from patchdata.episode import run_episode
        from patchdata.rollout import Rollout
        from patchdata.runner import episode_metadata, logged_episode
        from recorders.episode import episode_summary

        cell, config = item.cell, self.config
        task = self.task(cell)
        session = Session(self.out / cell.key)
        session.episode_dir.mkdir(parents=True, exist_ok=True)
        seed = EVAL_SEED_BASE + item.seed
        metadata = episode_metadata(task, item.episode, item.trial, seed, "eval", condition=cell.condition.name)
        hooks = cell.condition.episode_hooks(task, self.models(cell), seed, item.trial, config.max_steps)
        t0 = time.perf_counter()

        def run(sink):
            rollout = Rollout(task, AnomalyDetector(), writer=sink, cameras=None if config.images else ())
            return run_episode(rollout, item.trial, seed, **hooks.run_kwargs())

        def summarize(result) -> dict:
            return {
                **episode_summary(item.episode, result),
                "condition": cell.condition.name,
                "demo": False,
                "eval_seed": item.seed,
                "time_s": round(time.perf_counter() - t0, 3),
                "finisher": result.finisher,
                "finisher_steps": result.finisher_steps,
                **hooks.summary(),
            }

        return logged_episode(session.episode_path(item.episode), task, metadata, run, summarize)

    def close(self) -> None:
        """Release the simulators."""
        for task in self._tasks.values():
            task.close()
        self._tasks.clear()
