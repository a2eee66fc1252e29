"""The evaluation protocol: conditions x (task, obstacle) x seeds x trials, paired and resumable.

A *cell* is one condition on one task with or without the obstacle; every cell runs the same
``(trial, seed)`` pairs, so every condition sees the same start state, the same perception
error and (for the planner's part) the same plan: the comparison is paired. Evaluation seeds
are offset by :data:`EVAL_SEED_BASE`, so they never coincide with a recorded training
episode's seed (``seed * 100003 + episode``).

Each cell is a session directory of its own, in the recorder's format (one MCAP file per
episode, transition table, LeRobot dataset without images, manifest), so ``patchdata view``
and ``patchdata info`` work on it::

    OUT/
      eval.json                        the EvalConfig of every cell
      results.md, results.csv, results.json, plots/*.png
      shape-insertion/planner/         a session: episodes/episode_NNNNNN.mcap ...
      shape-insertion-obstacle/hybrid/
      door-opening/planner/

Episode ``seed_index * n_trials + trial`` of a cell is that trial with the seed_index-th seed.
An episode file exists only once its episode finished, so an interrupted evaluation resumes
with exactly the missing episodes. ``--workers K`` runs episodes in K processes; ``ray`` (a
:class:`recorders.ray_pool.RayOptions`) runs them on Ray actors instead (:mod:`eval.ray_eval`).
Every back end runs an episode with an :class:`eval.evaluator.Evaluator`; that module holds
the types of one episode (:class:`EvalConfig`, :class:`Cell`, :class:`Item`), which this
module re-exports.

Usage::

    cells = [Cell("shape-insertion-v0", False, parse_condition("planner"))]
    config = EvalConfig(trials=(0, 3), seeds=(0, 1))
    run_cells(Path("runs/demo"), cells, config, workers=2)
    results = collect(Path("runs/demo"), cells, config)
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from eval.conditions import parse_condition
from eval.evaluator import EVAL_SEED_BASE, Cell, EvalConfig, Evaluator, Item

__all__ = ["EVAL_SEED_BASE", "Cell", "EvalConfig", "Evaluator", "Item", "cells_for", "collect", "paper_cells", "run_cells", "work_items", "write_config"]

if TYPE_CHECKING:
    from recorders.ray_pool import RayOptions

DOOR_TASK = "door-opening-v0"
INSERTION_TASK = "shape-insertion-v0"
PAPER_SWEEP = (1, 5, 10, 20)


def cells_for(task: str, obstacle: bool, conditions: list[str]) -> list[Cell]:
    """The cells of one task for the named conditions."""
    return [Cell(task, obstacle, parse_condition(name)) for name in conditions]


def paper_cells(conditions: list[str], sweep: tuple[int, ...] = PAPER_SWEEP) -> list[Cell]:
    """The paper's protocol: every condition on the 21 trials with and without the obstacle,
    the hybrid with models trained on 1 / 5 / 10 / 20 demonstrations (without the
    obstacle), and the planner on the 10 door trials."""
    cells = cells_for(INSERTION_TASK, False, conditions) + cells_for(INSERTION_TASK, True, conditions)
    if "hybrid" in conditions:
        cells += [Cell(INSERTION_TASK, False, parse_condition(f"hybrid-{n}")) for n in sweep]
    cells.append(Cell(DOOR_TASK, False, parse_condition("planner")))
    return cells


def cell_trials(cell: Cell, config: EvalConfig) -> list[int]:
    """The trials a cell runs (the config's, within the task's range; all by default)."""
    from patchdata.tasks import spec

    n = spec(cell.task).n_trials
    return [t for t in (config.trials if config.trials is not None else range(n)) if t < n]


def episode_number(cell: Cell, seed_index: int, trial: int) -> int:
    """The episode number of ``(seed_index, trial)`` in the cell's session."""
    from patchdata.tasks import spec

    return seed_index * spec(cell.task).n_trials + trial


def work_items(out: Path, cells: list[Cell], config: EvalConfig) -> list[Item]:
    """The episodes still to run (finished episode files are skipped: resume)."""
    from patchdata.dataset.session import Session

    items = []
    for cell in cells:
        done = set(Session(out / cell.key).finished_episodes())
        for si, seed in enumerate(config.seeds):
            for trial in cell_trials(cell, config):
                number = episode_number(cell, si, trial)
                if number not in done:
                    items.append(Item(cell, si, seed, trial, number))
    return items


def _worker(out: str, config: EvalConfig, items: list[Item], threads: int, queue) -> None:
    from patchdata._runtime import limit_threads

    limit_threads(threads)
    evaluator = Evaluator(Path(out), config)
    try:
        for item in items:
            queue.put({"cell": item.cell.key, "summary": evaluator.run(item)})
        queue.put({"worker_done": True})
    except KeyboardInterrupt:
        queue.put({"worker_done": True, "interrupted": True})
    except Exception as exc:  # reported to the driver, which stops the evaluation
        import traceback

        queue.put({"worker_done": True, "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()})
    finally:
        evaluator.close()


def write_config(out: Path, cells: list[Cell], config: EvalConfig) -> None:
    """``OUT/eval.json``: the config and the cells (refuses to change a resumed evaluation's)."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "eval.json"
    doc = json.loads(json.dumps({"config": config.to_dict(), "cells": [c.to_dict() for c in cells]}))
    if path.exists():
        old = json.loads(path.read_text())
        if old.get("config") != doc["config"]:
            raise ValueError(f"{out} holds an evaluation with other settings ({path}); resume it with the same options or choose another --out")
        known = {c["key"] for c in old.get("cells", [])}
        doc["cells"] = old["cells"] + [c for c in doc["cells"] if c["key"] not in known]
    path.write_text(json.dumps(doc, indent=2))


def run_cells(
    out: Path, cells: list[Cell], config: EvalConfig, workers: int = 1, on_episode: Callable[[dict], None] | None = None, ray: RayOptions | None = None
) -> int:
    """Run every missing episode of ``cells``; returns how many ran. Sessions are finalised
    (table, LeRobot dataset, manifest) at the end. ``ray`` (a RayOptions) runs the episodes on
    ``workers`` Ray actors (<= 0: one per CPU of the cluster)."""
    from patchdata._runtime import limit_threads

    out = Path(out)
    write_config(out, cells, config)
    items = work_items(out, cells, config)
    done = 0

    def report(msg: dict) -> None:
        nonlocal done
        done += 1
        if on_episode is not None:
            on_episode(msg["summary"])

    try:
        if ray is not None:
            from eval.ray_eval import evaluate_on_ray

            evaluate_on_ray(out, config, items, workers, report, ray)
        elif workers <= 1 or len(items) <= 1:
            limit_threads(2)
            evaluator = Evaluator(out, config)
            try:
                for item in items:
                    report({"summary": evaluator.run(item)})
            finally:
                evaluator.close()
        else:
            _run_parallel(out, config, items, workers, report)
    finally:
        finalize_sessions(out, cells, config)
    return done


def _run_parallel(out: Path, config: EvalConfig, items: list[Item], workers: int, report: Callable[[dict], None]) -> None:
    from patchdata.runner import run_in_processes, shards

    errors = run_in_processes(_worker, [(str(out), config, shard, 1) for shard in shards(items, workers)], report)
    if errors:
        raise RuntimeError(f"an evaluation worker failed: {errors[0]['error']}\n{errors[0].get('traceback', '')}")


def finalize_sessions(out: Path, cells: list[Cell], config: EvalConfig) -> None:
    """Write each cell's transition table, LeRobot dataset and manifest from its MCAP files."""
    from patchdata.dataset.session import Session, rebuild_derived
    from patchdata.tasks.config import TaskConfig

    for cell in cells:
        session = Session(out / cell.key)
        if not session.episode_paths():
            continue
        manifest_config = {**config.to_dict(), **cell.to_dict(), "use_videos": False, "created_by": "patchdata eval"}
        rebuild_derived(session, manifest_config, TaskConfig().control_freq)


def collect(out: Path, cells: list[Cell], config: EvalConfig) -> list[dict]:
    """Per cell: its description, the summaries of its finished episodes and their statistics."""
    from eval.metrics import summarize
    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.dataset.session import Session

    rows = []
    for cell in cells:
        session = Session(Path(out) / cell.key)
        summaries = [read_episode(p, with_images=False).summary for p in session.episode_paths()]
        wanted = {episode_number(cell, si, t) for si in range(len(config.seeds)) for t in cell_trials(cell, config)}
        summaries = [s for s in summaries if s["episode"] in wanted]
        rows.append({**cell.to_dict(), "summary": summarize(summaries), "episodes": summaries})
    return rows
