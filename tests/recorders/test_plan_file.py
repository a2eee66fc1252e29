"""Recording plans: they round-trip, bad plan files are one line for `record --plan`, and a
session recorded from a plan resumes its own plan (no simulator runs here)."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

from patchdata.cli import main
from patchdata.dataset.session import SessionError
from recorders.config import RecorderConfig, episode_seed, episode_start
from recorders.plan_file import RecordingPlan, read_plan, write_plan

PLAN = RecordingPlan("shape-insertion-v0", False, ((7, 2_000_007), (3, 2_000_003)), ({"score": 1.5}, {"score": 1.2}), {"written_by": "test"})


def one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_a_plan_round_trips(tmp_path):
    path = write_plan(tmp_path / "plan.json", PLAN)
    assert read_plan(path) == PLAN
    assert json.loads(path.read_text())["episodes"][0] == {"trial": 7, "seed": 2_000_007, "score": 1.5}


def test_the_plan_sets_each_episodes_trial_and_seed():
    config = RecorderConfig(episodes=2, plan=PLAN.episodes)
    assert [episode_start(config, e, 21) for e in range(2)] == [(7, 2_000_007), (3, 2_000_003)]
    assert episode_start(RecorderConfig(), 22, 21) == (1, episode_seed(RecorderConfig(), 22))
    assert RecorderConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    with pytest.raises(ValueError, match="plan of 2 episodes"):
        RecorderConfig(episodes=3, plan=PLAN.episodes)


@pytest.mark.parametrize(
    "text, expected",
    [
        (None, "no plan file"),
        ("{not json", "not valid JSON"),
        ('{"kind": "something else"}', "is not a recording plan"),
        ('{"kind": "patchdata-recording-plan", "version": 1, "task": "shape-insertion-v0", "episodes": []}', "lists no episodes"),
        ('{"kind": "patchdata-recording-plan", "version": 1, "task": "shape-insertion-v0", "episodes": [{"trial": "a", "seed": 1}]}', "integer trial and seed"),
        ('{"kind": "patchdata-recording-plan", "version": 9, "task": "shape-insertion-v0", "episodes": [{"trial": 1, "seed": 1}]}', "version 9"),
    ],
)
def test_record_refuses_an_unreadable_plan_in_one_line(capsys, tmp_path, text, expected):
    plan = tmp_path / "plan.json"
    if text is not None:
        plan.write_text(text)
    err = one_line_error(capsys, ["record", "--plan", str(plan), "--out", str(tmp_path / "s")])
    assert expected in err and not (tmp_path / "s").exists()


def test_record_refuses_a_plan_that_does_not_fit_its_options(capsys, tmp_path):
    path = write_plan(tmp_path / "plan.json", PLAN)
    out = tmp_path / "s"
    assert "drop --episodes" in one_line_error(capsys, ["record", "--plan", str(path), "--episodes", "2", "--out", str(out)])
    assert "without the obstacle; drop --obstacle" in one_line_error(capsys, ["record", "--plan", str(path), "--obstacle", "--out", str(out)])
    assert "pass --task shape-insertion-v0" in one_line_error(capsys, ["record", "--plan", str(path), "--task", "door-opening", "--out", str(out)])
    far = write_plan(tmp_path / "far.json", replace(PLAN, episodes=((99, 1),), details=()))
    assert "trial 99" in one_line_error(capsys, ["record", "--plan", str(far), "--out", str(out)])
    assert not out.exists()


def test_a_plan_session_resumes_its_own_plan(tmp_path):
    from patchdata.dataset.session import Session
    from recorders.record import prepare_session

    root = tmp_path / "s"
    config = RecorderConfig(episodes=2, plan=PLAN.episodes)
    Session(root).write_manifest(config.to_dict(), [])
    _, resumed, todo = prepare_session(root, RecorderConfig(), resume=True)  # `record --out s --resume`, no --plan
    assert resumed.plan == PLAN.episodes and todo == [0, 1]
    with pytest.raises(SessionError, match="from another plan"):
        prepare_session(root, RecorderConfig(episodes=1, plan=((1, 5),)), resume=True)
    plain = tmp_path / "plain"
    Session(plain).write_manifest(RecorderConfig(episodes=2).to_dict(), [])
    with pytest.raises(SessionError, match="without a plan"):
        prepare_session(plain, config, resume=True)
