"""Evaluation on Ray: the planner condition's results and episodes are the same with 1 and 2 local
workers and 2 Ray workers, and a worker killed mid-episode costs that episode only -- on a
local Ray cluster this module starts (2 CPUs, no dashboard)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from eval.protocol import EvalConfig, cells_for, collect, run_cells
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.session import Session
from patchdata.dataset.validate import session_info
from recorders.ray_pool import RayOptions

CONFIG = EvalConfig(trials=(4, 9), seeds=(0, 1), camera_size=32)
CELLS = cells_for("shape-insertion-v0", False, ["planner"])
WALL_CLOCK_KEYS = {"planning_time_s", "time_s"}
"""Fields that measure wall-clock time: the only content allowed to differ."""


@pytest.fixture(scope="session")
def ray_cluster():
    """A local Ray instance for the whole run (shared with tests/recorders/test_ray_record.py)."""
    import ray

    if ray.is_initialized():  # started by another module's fixture
        yield ray.get_runtime_context().gcs_address
        return
    os.environ.pop("RAY_ADDRESS", None)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


def without_wall_clock(value):
    """``value`` without WALL_CLOCK_KEYS entries, at any depth."""
    if isinstance(value, dict):
        return {k: without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(value, list):
        return [without_wall_clock(v) for v in value]
    return value


def episode_content(path: Path) -> dict:
    """Everything an evaluated episode holds except wall-clock times, in comparable form."""
    ep = read_episode(path)
    columns = {c: np.asarray(getattr(ep, c)).tobytes() for c in ("state", "intended", "executed", "waypoint_index", "contact", "anomaly", "sim_states", "joint_pos", "force")}
    messages = {m: json.dumps(without_wall_clock(getattr(ep, m)), sort_keys=True) for m in ("transitions", "plans", "phase_events", "decisions", "transforms")}
    return {"frames": ep.n_frames, "phase": list(ep.phase), "columns": columns, "messages": messages,
            "summary": without_wall_clock(ep.summary), "metadata": ep.metadata, "images": {k: list(v) for k, v in ep.images.items()}}


def results(out: Path) -> list[dict]:
    """Per cell, the episode summaries without wall-clock times."""
    return [without_wall_clock(row["episodes"]) for row in collect(out, CELLS, CONFIG)]


@pytest.mark.slow
def test_one_and_two_local_workers_and_two_ray_workers_evaluate_the_same(ray_cluster, tmp_path):
    runs = {"one": {"workers": 1}, "two-local": {"workers": 2}, "two-ray": {"workers": 2, "ray": RayOptions()}}
    for name, kwargs in runs.items():
        assert run_cells(tmp_path / name, CELLS, CONFIG, **kwargs) == 4
    reference = tmp_path / "one" / CELLS[0].key
    assert len(Session(reference).episode_paths()) == 4
    for name in ("two-local", "two-ray"):
        root = tmp_path / name / CELLS[0].key
        info = session_info(root)
        assert info["valid"], info["problems"]
        assert results(tmp_path / name) == results(tmp_path / "one")
        for a, b in zip(Session(reference).episode_paths(), Session(root).episode_paths(), strict=True):
            assert a.name == b.name and episode_content(a) == episode_content(b), (name, a.name)


@pytest.mark.slow
def test_an_evaluation_worker_killed_mid_episode_costs_that_episode_only(ray_cluster, tmp_path):
    config = EvalConfig(trials=(4, 9), seeds=(0,), camera_size=32)
    target = 9  # the episode number of trial 9, seed index 0
    events: list[dict] = []
    killed: list[int] = []

    def watch(worker: dict) -> None:
        partial = Path(worker["scratch"], "cells", CELLS[0].key, "episodes", f"episode_{target:06d}.mcap.partial")
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and not partial.exists():
            time.sleep(0.02)
        time.sleep(0.5)
        if partial.exists():
            os.kill(worker["pid"], signal.SIGKILL)
            killed.append(worker["pid"])

    def on_event(event: dict) -> None:
        events.append(event)
        if event["event"] == "running" and event["job"].episode == target and event["attempt"] == 1:
            threading.Thread(target=watch, args=(event["worker"],), daemon=True).start()

    assert run_cells(tmp_path / "run", CELLS, config, workers=2, ray=RayOptions(on_event=on_event)) == 2
    assert len(killed) == 1
    assert sorted(e["job"].episode for e in events if e["event"] == "running") == [4, target, target]
    root = tmp_path / "run" / CELLS[0].key
    info = session_info(root)
    assert info["valid"], info["problems"]
    assert Session(root).finished_episodes() == [4, target] and not Session(root).partial_files()
