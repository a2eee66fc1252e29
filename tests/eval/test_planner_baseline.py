"""The pure-planner baseline and ``patchdata plan``: results, no-plan trials, CLI errors."""

from __future__ import annotations

import json

import pytest

from eval.planner_baseline import BaselineConfig, payload, run_baseline, totals
from patchdata.cli import main

REQUIRED = {"trial", "outcome", "reason", "unexpected_transitions", "planning_time_s"}


def test_a_trial_without_a_plan_is_recorded_and_the_run_goes_on(obstacle_task):
    # Trial 0, seed 0 (rectangle from the neighbouring oval cell): the obstacle stands 4 mm
    # from the piece, and perceived 5 mm off it leaves the model no room to lift the piece.
    config = BaselineConfig(task="shape-insertion", obstacle=True, trials=(0, 2))
    seen = []
    results = run_baseline(config, task=obstacle_task, on_trial=seen.append)
    assert [r.trial for r in results] == [0, 2] == [r.trial for r in seen]
    assert results[0].outcome == "failure" and results[0].reason == "no_plan" and not results[0].planned
    assert results[0].planner_reason and results[0].message
    assert results[1].planned and results[1].transitions > 10
    doc = json.loads(json.dumps(payload(config, results)))
    for item in doc["trials"]:
        assert REQUIRED <= set(item)
        assert item["outcome"] in ("success", "partial", "failure")
    assert doc["totals"]["no_plan"] == 1 and doc["totals"]["trials"] == 2
    assert doc["config"]["transition_model"]["bound_z"] == pytest.approx(2.3263, abs=1e-4)
    assert doc["trials"][1]["transition_log"][0]["label"] in ("expected", "unexpected")


def test_plan_command_writes_results(tmp_path, capsys):
    out = tmp_path / "door.json"
    assert main(["plan", "--task", "door-opening", "--trials", "0", "--out", str(out), "--no-transitions"]) == 0
    printed = capsys.readouterr().out
    assert "totals over 1 trials" in printed and "door_open" in printed
    doc = json.loads(out.read_text())
    assert REQUIRED <= set(doc["trials"][0])
    assert doc["trials"][0]["outcome"] == "success"


def test_plan_command_fails_clearly_when_no_trial_has_a_plan(capsys):
    assert main(["plan", "--obstacle", "--trials", "0"]) == 2
    last = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress bar
    assert last.startswith("patchdata plan: error: no selected trial has a plan (trial 0: ")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["plan", "--task", "door-opening", "--obstacle"], "--obstacle is not an option"),
        (["plan", "--trials", "21"], "out of range"),
        (["plan", "--trials", "x"], "invalid trials"),
        (["plan", "--task", "nope"], "unknown task"),
        (["plan", "--p", "1.2"], "must lie in (0, 1)"),
        (["plan", "--k0", "-1"], "must be positive"),
    ],
)
def test_invalid_options_give_one_line_and_exit_2(argv, message, capsys):
    with pytest.raises(SystemExit) as info:
        rc = main(argv)
        raise SystemExit(rc)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]


@pytest.mark.slow
def test_pure_planner_mostly_fails_on_shape_insertion(insertion_task):
    results = run_baseline(BaselineConfig(task="shape-insertion"), task=insertion_task)
    t = totals(results)
    assert t["trials"] == 21 and t["no_plan"] == 0
    assert t["success"] <= 5  # the paper: 1 of 21
    assert t["trials_with_unexpected"] >= 15
    flagged = [r.first_unexpected["phase"] for r in results if r.first_unexpected]
    assert sum(p in ("insert", "press") for p in flagged) >= 0.8 * len(flagged)


@pytest.mark.slow
def test_pure_planner_opens_the_door():
    results = run_baseline(BaselineConfig(task="door-opening"))
    assert totals(results)["success"] == 10
