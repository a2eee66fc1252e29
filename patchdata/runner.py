"""Running episodes, shared by recording (:mod:`recorders`) and evaluation (:mod:`eval`).

- :func:`episode_metadata` -- what every logged episode's MCAP metadata says: the episode,
  trial, seed, task, a description, the mode, and the trial's perceived objects
  (:class:`patchdata.tasks.TrialObjects`: ``target_key``, ``held_object``), so a reader never
  derives them from the task's name (a task registered without ``objects`` records none).
- :func:`logged_episode` -- one episode logged to MCAP: the writer (teed to a live viewer when
  one is given), the rollout's result, the closing ``done`` phase and the summary.
- :func:`keep_pick` -- the plan guard that keeps only the grasp (the task's ``pick_phases``):
  full-demo recording and the DMP condition.
- :func:`shards` and :func:`run_in_processes` -- work dealt to spawned local processes, each
  reporting through one queue: the recorder's and the evaluator's ``--workers K``.

Tasks are built by :func:`patchdata.tasks.make_task`; Ray actors are
:mod:`recorders.ray_pool`'s.

Usage::

    metadata = episode_metadata(task, episode=0, trial=3, seed=7, mode="patch")
    summary = logged_episode(path, task, metadata, lambda sink: run(sink), lambda result: {...})
    errors = run_in_processes(worker, [(root, config, shard) for shard in shards(episodes, 4)], report)
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable, Sequence
from queue import Empty
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from patchdata.planning.plan import Plan
    from patchdata.episode import EpisodeResult
    from patchdata.rollout import Rollout
    from patchdata.tasks.base import Observation, Task
    from patchdata.viewer.live import LiveViewer

SILENT_DEATH_POLL_S = 5.0
"""With no message for this long, :func:`run_in_processes` looks for workers that died silently."""
END_PHASE = "done"
"""The phase event that closes every logged episode (its note: the outcome); not a frame's phase."""


def episode_metadata(task: Task, episode: int, trial: int, seed: int, mode: str, **extra: Any) -> dict:
    """The MCAP metadata of one episode of ``task`` (``extra`` appended: condition, models), with
    the trial's perceived objects where the task's registration names them (``objects``)."""
    metadata = {"episode": episode, "trial": trial, "seed": seed, "task": task.task_id, "description": task.describe_trial(trial), "mode": mode, **extra}
    if task.spec.objects is not None:
        metadata.update(task.spec.trial_objects(trial).metadata())
    return metadata


def logged_episode(
    path: Path,
    task: Task,
    metadata: dict,
    run: Callable[[Any], EpisodeResult],
    summarize: Callable[[EpisodeResult], dict],
    attachments: dict[str, bytes] | None = None,
    viewer: LiveViewer | None = None,
) -> dict:
    """Log one episode into ``path``: ``run(sink)`` runs it on the writer (or its tee to
    ``viewer``), ``summarize(result)`` gives its summary, written last; returns the summary."""
    from patchdata.dataset.mcap_episode import EpisodeWriter

    with EpisodeWriter(path, fps=task.config.control_freq, metadata=metadata, attachments=attachments) as writer:
        sink = viewer.tee(writer, metadata) if viewer is not None else writer
        result = run(sink)
        summary = summarize(result)
        sink.write_phase(result.frames, END_PHASE, result.outcome.outcome)
        sink.write_summary(result.frames, summary)
    return summary


def keep_pick(task: Task) -> Callable[[Plan | None, Observation, Rollout], Plan | None]:
    """A guard that keeps only the grasp of the plan (the task's ``pick_phases``)."""

    def guard(plan: Plan | None, obs: Observation, rollout: Rollout) -> Plan | None:
        return None if plan is None else plan.keeping(task.spec.pick_phases)

    return guard


def shards(items: Sequence, workers: int) -> list[list]:
    """``items`` dealt round-robin to at most ``workers`` shards (none empty)."""
    return [list(items[i::workers]) for i in range(workers) if items[i::workers]]


def run_in_processes(
    target: Callable[..., None],
    shards: Sequence[tuple],
    report: Callable[[dict], None],
    on_done: Callable[[dict], None] | None = None,
) -> list[dict]:
    """Run ``target(*shard, queue)`` for every shard in its own spawned process.

    A worker puts its messages on ``queue`` -- ``report(message)`` is called with each -- and
    ends with a message holding ``worker_done`` (and ``error`` where it failed). ``on_done``
    sees each of those first and may raise to stop every worker. A worker that dies without
    that message (killed, out of memory, a crash in native code) counts as done with an
    ``error`` saying so, instead of leaving the caller waiting. Returns the ``worker_done``
    messages that hold an ``error``; every process is stopped and joined on the way out.
    """
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=target, args=(*shard, queue), daemon=True) for shard in shards]
    for p in procs:
        p.start()
    running, errors, silent = len(procs), [], set()
    try:
        while running:
            try:
                msg = queue.get(timeout=SILENT_DEATH_POLL_S)
            except Empty:
                msg = _silent_death(procs, running, silent)
                if msg is None:
                    continue
            if msg.get("worker_done"):
                running -= 1
                if on_done is not None:
                    on_done(msg)
                if "error" in msg:
                    errors.append(msg)
                continue
            report(msg)
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
            p.join(timeout=10)
    return errors


def _silent_death(procs: Sequence[mp.process.BaseProcess], running: int, seen: set[int]) -> dict | None:
    """A ``worker_done`` error for one worker that exited without reporting, or None.

    With the queue empty, fewer live processes than workers still counted as running means one
    ended without its last message (whose exit code then says how)."""
    alive = sum(p.is_alive() for p in procs)
    if alive >= running:
        return None
    for i, p in enumerate(procs):
        if not p.is_alive() and p.exitcode not in (0, None) and i not in seen:
            seen.add(i)
            how = f"killed by signal {-p.exitcode}" if p.exitcode < 0 else f"exit code {p.exitcode}"
            return {"worker_done": True, "error": f"worker process {i} died without reporting ({how}; out of memory?)"}
    return None
