"""Evaluation on Ray, on the local Ray cluster of tests/conftest.py (2 CPUs, no dashboard): the
planner's episodes and results on 2 Ray workers, one of them killed mid-episode, equal those
of one local worker (the shared ``planner_run``)."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from eval.protocol import collect, run_cells
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.session import Session
from patchdata.dataset.validate import session_info
from recorders.ray_pool import RayOptions

WALL_CLOCK_KEYS = {"planning_time_s", "time_s"}
"""Fields that measure wall-clock time: the only content allowed to differ."""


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
    columns = {
        c: np.asarray(getattr(ep, c)).tobytes()
        for c in ("state", "intended", "executed", "waypoint_index", "contact", "anomaly", "sim_states", "joint_pos", "force")
    }
    messages = {m: json.dumps(without_wall_clock(getattr(ep, m)), sort_keys=True) for m in ("transitions", "plans", "phase_events", "decisions", "transforms")}
    return {
        "frames": ep.n_frames,
        "phase": list(ep.phase),
        "columns": columns,
        "messages": messages,
        "summary": without_wall_clock(ep.summary),
        "metadata": ep.metadata,
        "images": {k: list(v) for k, v in ep.images.items()},
    }


def kill_mid_episode(events: list[dict], episode: int, killed: list[int]):
    """An ``on_event`` that SIGKILLs the actor running ``episode`` half a second after it opened
    the episode's file, the first time only."""

    def watch(worker: dict, cell: str) -> None:
        partial = Path(worker["scratch"], "cells", cell, "episodes", f"episode_{episode:06d}.mcap.partial")
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and not partial.exists():
            time.sleep(0.02)
        time.sleep(0.5)
        if partial.exists():
            os.kill(worker["pid"], signal.SIGKILL)
            killed.append(worker["pid"])

    def on_event(event: dict) -> None:
        events.append(event)
        if event["event"] == "running" and event["job"].episode == episode and event["attempt"] == 1:
            threading.Thread(target=watch, args=(event["worker"], event["job"].cell.key), daemon=True).start()

    return on_event


@pytest.mark.slow
def test_two_ray_workers_one_killed_evaluate_the_same_as_one_local_worker(planner_run, planner_config, ray_cluster, tmp_path):
    reference, cells, _ = planner_run
    target = 9  # trial 9, seed index 0: the second of the two episodes
    events: list[dict] = []
    killed: list[int] = []
    out = tmp_path / "ray"
    assert run_cells(out, cells, planner_config, workers=2, ray=RayOptions(on_event=kill_mid_episode(events, target, killed))) == 2
    assert len(killed) == 1
    assert sorted(e["job"].episode for e in events if e["event"] == "running") == [4, target, target]  # the killed one twice, the other once
    [loss] = [e for e in events if e["event"] == "lost"]
    assert loss["job"].episode == target and loss["worker"]["pid"] == killed[0]
    done = {e["job"].episode: e["worker"]["pid"] for e in events if e["event"] == "done"}
    assert set(done) == {4, target} and done[target] != killed[0] and os.getpid() not in done.values()
    root, ref_root = out / cells[0].key, reference / cells[0].key
    info = session_info(root)
    assert info["valid"], info["problems"]
    assert Session(root).finished_episodes() == [4, target] and not Session(root).partial_files()
    assert without_wall_clock([r["episodes"] for r in collect(out, cells, planner_config)]) == without_wall_clock(
        [r["episodes"] for r in collect(reference, cells, planner_config)]
    )
    for a, b in zip(Session(ref_root).episode_paths(), Session(root).episode_paths(), strict=True):
        assert a.name == b.name and episode_content(a) == episode_content(b), a.name
