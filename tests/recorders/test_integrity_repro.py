"""Reproducible bytes: the same task, episodes and seed give identical episode content, recorded in
one process or sharded over several workers (wall-clock durations aside)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from patchdata.dataset.mcap_episode import EpisodeData, read_episode
from patchdata.dataset.session import Session

WALL_CLOCK_KEYS = {"planning_time_s"}
"""Fields that measure wall-clock time, the only content allowed to differ between recordings."""


def without_wall_clock(value):
    """``value`` with every WALL_CLOCK_KEYS entry removed, at any depth."""
    if isinstance(value, dict):
        return {k: without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(value, list):
        return [without_wall_clock(v) for v in value]
    return value


def assert_same_content(a: EpisodeData, b: EpisodeData) -> None:
    """Frames (image bytes, states, actions, phases, sim states), labels and messages are identical."""
    name = a.path.name
    assert a.n_frames == b.n_frames, name
    assert set(a.images) == set(b.images), name
    for camera in a.images:
        different = [i for i, (x, y) in enumerate(zip(a.images[camera], b.images[camera])) if x != y]
        assert not different, f"{name}: {camera} image bytes differ from frame {different[:1]}"
    for column in ("state", "intended", "executed", "waypoint_index", "contact", "anomaly", "sim_states", "joint_pos", "force"):
        np.testing.assert_array_equal(getattr(a, column), getattr(b, column), err_msg=f"{name}: {column}")
    assert a.phase == b.phase, name
    for messages in ("transitions", "plans", "phase_events", "decisions", "transforms"):
        assert json.dumps(without_wall_clock(getattr(a, messages))) == json.dumps(without_wall_clock(getattr(b, messages))), f"{name}: {messages}"
    assert a.summary == b.summary and a.metadata == b.metadata and a.attachments == b.attachments, name


@pytest.mark.slow
def test_the_same_seed_records_the_same_episodes_with_one_worker_or_two(recorded_session, tmp_path):
    """The shared session (2 episodes, one process) against the same config recorded by 2 spawned workers."""
    out = tmp_path / "again"
    patchdata = str(Path(sys.executable).parent / "patchdata")
    cfg = Session(recorded_session).config()  # recorded in this process, one episode after the other
    proc = subprocess.run(
        [
            patchdata,
            "record",
            "--episodes",
            str(cfg["episodes"]),
            "--camera-size",
            str(cfg["camera_size"]),
            "--seed",
            str(cfg["seed"]),
            "--expert",
            cfg["expert"],
            "--out",
            str(out),
            "--workers",
            "2",
        ],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    first, second = Session(recorded_session).episode_paths(), Session(out).episode_paths()
    assert [p.name for p in first] == [p.name for p in second] == ["episode_000000.mcap", "episode_000001.mcap"]
    for a, b in zip(first, second):
        assert_same_content(read_episode(a), read_episode(b))
