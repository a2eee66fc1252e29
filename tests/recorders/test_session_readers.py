"""A recorded session read back through every reader: the counts agree."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from patchdata.tasks.base import ACTION_NAMES, CAMERAS, STATE_NAMES
from patchdata.dataset import schema
from patchdata.dataset.validate import session_info
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.session import Session


def test_every_reader_agrees(recorded_session):
    session = Session(recorded_session)
    episodes = [read_episode(p) for p in session.episode_paths()]
    assert [int(e.summary["episode"]) for e in episodes] == [0, 1]
    manifest = json.loads(session.manifest_path.read_text())
    assert manifest["schema_version"] == schema.SCHEMA_VERSION
    assert {"robosuite", "mujoco", "lerobot", "python"} <= set(manifest["software"])
    assert [e["frames"] for e in manifest["episodes"]] == [e.n_frames for e in episodes]
    table = pd.read_parquet(session.transitions_path)
    assert len(table) == sum(len(e.transitions) for e in episodes)
    assert set(table["label"]) <= {"expected", "unexpected"}
    info = session_info(recorded_session)
    assert info["valid"], info["problems"]
    assert info["frames"] == sum(e.n_frames for e in episodes) == info["lerobot_frames"]


def test_episode_content_is_consistent(recorded_session):
    for path in Session(recorded_session).episode_paths():
        ep = read_episode(path)
        n = ep.n_frames
        assert n > 20
        assert ep.state.shape == (n, len(STATE_NAMES)) and ep.intended.shape == (n, len(ACTION_NAMES))
        assert set(ep.images) == set(CAMERAS) and all(len(v) == n for v in ep.images.values())
        assert ep.image("angled", 0).shape == (64, 64, 3)
        assert ep.sim_states.shape[0] == n
        assert ep.metadata["task"] == "shape-insertion-v0" and "description" in ep.metadata
        assert "config.json" in ep.attachments
        assert ep.plans, "the plan is logged"
        # phases appear in order: plan first, then the expert's reset and skill if there was a demo
        order = [p for i, p in enumerate(ep.phase) if i == 0 or ep.phase[i - 1] != p]
        assert order[0] == "plan"
        if ep.summary["demo"]:
            assert order[-2:] == ["expert_reset", "expert_skill"]
            expert = np.array([p != "plan" for p in ep.phase])
            # DART: executed expert actions differ from the intended ones by at most beta
            diff = np.abs(ep.executed[expert, :3] - ep.intended[expert, :3])
            assert diff.max() <= 0.005 + 1e-6 and diff.max() > 0.001
            assert ep.anomaly.sum() == 1, "the first unexpected transition is flagged on its frame"
        plan_frames = np.array([p == "plan" for p in ep.phase])
        np.testing.assert_array_equal(ep.executed[plan_frames], ep.intended[plan_frames])
        assert ep.summary["transitions"] == len(ep.transitions)
        assert ep.summary["unexpected"] == sum(t["transition"]["label"] == "unexpected" for t in ep.transitions)


def test_lerobot_dataset_loads_with_declared_features(recorded_session):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    session = Session(recorded_session)
    ds = LeRobotDataset(f"patchdata/{recorded_session.name}", root=session.lerobot_root)
    assert ds.num_episodes == 2
    declared = schema.lerobot_features((64, 64))
    assert set(declared) <= set(ds.features)
    assert ds.features["observation.state"]["names"] == list(STATE_NAMES)
    assert ds.features["action"]["names"] == list(ACTION_NAMES)
    item = ds[5]
    assert tuple(item["observation.state"].shape) == (len(STATE_NAMES),)
    assert tuple(item["observation.images.angled"].shape) == (3, 64, 64)
    assert "piece" in item["task"]
    first = read_episode(session.episode_paths()[0])
    np.testing.assert_allclose(item["action"].numpy(), first.intended[5], atol=1e-6)
    assert int(item["phase"]) == schema.PHASES.index(first.phase[5])


def test_mcap_files_pass_rerun_check(recorded_session, tmp_path):
    rerun = Path(sys.executable).parent / "rerun"
    env = {**os.environ, "HOME": str(tmp_path), "RERUN_ANALYTICS": "0"}
    for path in Session(recorded_session).episode_paths():
        proc = subprocess.run([str(rerun), "mcap", "check", str(path)], capture_output=True, text=True, env=env, timeout=120)
        assert proc.returncode == 0, proc.stdout + proc.stderr
        assert "/camera/angled" in proc.stdout and "/transition" in proc.stdout


def test_record_refuses_an_existing_session_without_resume(recorded_session, capsys):
    from patchdata.cli import main

    before = sorted(p.stat().st_mtime_ns for p in Session(recorded_session).episode_paths())
    assert main(["record", "--episodes", "2", "--out", str(recorded_session)]) == 2
    err = capsys.readouterr().err
    assert "already holds a session" in err and "--resume" in err
    assert sorted(p.stat().st_mtime_ns for p in Session(recorded_session).episode_paths()) == before


def test_info_cli(recorded_session, capsys):
    from patchdata.cli import main

    assert main(["info", str(recorded_session)]) == 0
    out = capsys.readouterr().out
    assert "episodes  2" in out and "valid" in out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["record", "--episodes", "0", "--out", "x"], "episodes must be at least 1"),
        (["record", "--noise", "-1", "--out", "x"], "noise beta"),
        (["record", "--workers", "0", "--out", "x"], "--workers 0 is invalid"),
        (["record", "--expert", "keyboard", "--out", "x"], "needs a display"),
        (["record", "--task", "door-opening", "--obstacle", "--out", "x"], "--obstacle is not an option"),
        (["record", "--teleop-step", "0", "--out", "x"], "teleop step must be in"),
        (["info", "nowhere"], "no session at nowhere"),
        (["recover", "nowhere"], "no session at nowhere"),
    ],
)
def test_bad_input(argv, needle, capsys, tmp_path, monkeypatch):
    from patchdata.cli import main

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "x").exists()
