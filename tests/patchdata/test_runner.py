"""The episode runner both layers share: episode metadata, the pick guard, the process pool."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from patchdata.runner import episode_metadata, keep_pick, run_in_processes, shards
from patchdata.tasks import spec


def _square(numbers: list[int], fail_on: int | None, queue) -> None:
    for n in numbers:
        if n == fail_on:
            queue.put({"worker_done": True, "error": f"ValueError: {n}"})
            return
        queue.put({"n": n, "square": n * n})
    queue.put({"worker_done": True})


def _die(numbers: list[int], queue) -> None:
    import os

    queue.put({"n": numbers[0]})
    queue.close()
    queue.join_thread()  # the message is sent; then no worker_done, as from a worker the kernel killed
    os._exit(3)


def test_a_worker_that_dies_without_reporting_is_an_error_not_a_hang(monkeypatch):
    import patchdata.runner as runner

    monkeypatch.setattr(runner, "SILENT_DEATH_POLL_S", 0.2)
    seen: list[dict] = []
    errors = run_in_processes(_die, [([7],)], seen.append)
    assert seen == [{"n": 7}]
    assert [e["error"] for e in errors] == ["worker process 0 died without reporting (exit code 3; out of memory?)"]


def test_work_is_dealt_round_robin_without_empty_shards():
    assert shards([0, 1, 2, 3, 4], 2) == [[0, 2, 4], [1, 3]]
    assert shards([0], 4) == [[0]]


def test_every_worker_reports_through_one_queue_and_failures_come_back():
    seen: list[dict] = []
    errors = run_in_processes(_square, [(shard, None) for shard in shards(list(range(5)), 2)], seen.append)
    assert errors == [] and sorted(m["square"] for m in seen) == [0, 1, 4, 9, 16]
    done: list[dict] = []
    errors = run_in_processes(_square, [([1, 2], 2), ([3], None)], lambda m: None, done.append)
    assert [e["error"] for e in errors] == ["ValueError: 2"] and len(done) == 2


def test_on_done_may_stop_every_worker():
    def stop(msg: dict) -> None:
        if "error" in msg:
            raise RuntimeError("stopped")

    with pytest.raises(RuntimeError, match="stopped"):
        run_in_processes(_square, [([1], 1), ([2, 3], None)], lambda m: None, stop)


def test_an_episodes_metadata_names_its_trials_objects():
    task = SimpleNamespace(task_id="shape-insertion-v0", spec=spec("shape-insertion-v0"), describe_trial=lambda t: f"trial {t}")
    meta = episode_metadata(task, episode=4, trial=3, seed=9, mode="eval", condition="planner")
    objects = spec("shape-insertion-v0").trial_objects(3)
    assert (
        meta
        == {"episode": 4, "trial": 3, "seed": 9, "task": "shape-insertion-v0", "description": "trial 3", "mode": "eval", "condition": "planner"}
        | objects.metadata()
    )


def test_the_pick_guard_keeps_only_the_grasp():
    kept = []
    plan = SimpleNamespace(keeping=lambda phases: kept.append(phases) or "grasp only")
    task = SimpleNamespace(spec=spec("shape-insertion-v0"))
    guard = keep_pick(task)
    assert guard(None, None, None) is None
    assert guard(plan, None, None) == "grasp only" and kept == [("approach", "descend", "grasp", "lift")]


def test_a_task_registered_without_objects_records_none():
    from patchdata.tasks import register, unregister

    register("objectless-v0", "patchdata.tasks.shape_insertion:ShapeInsertionTask", "no objects named", n_trials=1)
    try:
        task = SimpleNamespace(task_id="objectless-v0", spec=spec("objectless-v0"), describe_trial=lambda t: "")
        assert "target_key" not in episode_metadata(task, 0, 0, 0, "patch")
    finally:
        unregister("objectless-v0")
