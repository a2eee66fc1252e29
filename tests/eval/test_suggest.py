"""`patchdata suggest`: deterministic for a seed, followed by `record --plan`, refuses a bundle and
a session that do not belong together and bad input with one line, and picks with diversity.

The candidates are kept to two trials x one seed (two plans a run) on the shared patch session
and its tiny bundle."""

from __future__ import annotations

import json
import math
import shutil

import pytest

from eval.suggest import SUGGEST_SEED_BASE, Candidate, SuggestConfig, candidate_seeds, pick
from patchdata.cli import main

pytestmark = pytest.mark.slow  # the fixtures record a session

TRIALS = "1,4"


def one_line_error(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def suggest_argv(bundle, session, out, *more: str) -> list[str]:
    return ["suggest", "--models", str(bundle), "--session", str(session), "--trials", TRIALS, "--seeds-per-trial", "1", "--quiet", "--out", str(out), *more]


@pytest.fixture(scope="module")
def plan_path(hybrid_bundle, patch_session, tmp_path_factory):
    """A one-pair plan suggested for the shared session (seed 3)."""
    out = tmp_path_factory.mktemp("suggest") / "plan.json"
    assert main(suggest_argv(hybrid_bundle, patch_session, out, "--budget", "1", "--seed", "3")) == 0
    return out


def test_the_same_seed_gives_the_same_plan_and_another_seed_other_pairs(plan_path, hybrid_bundle, patch_session, tmp_path, capsys):
    again = tmp_path / "again.json"
    assert main(suggest_argv(hybrid_bundle, patch_session, again, "--budget", "1", "--seed", "3")) == 0
    out = capsys.readouterr().out
    assert json.loads(again.read_text()) == json.loads(plan_path.read_text())
    pick_lines = [line for line in out.splitlines() if line.lstrip().startswith("1. trial")]
    assert len(pick_lines) == 1 and "score" in pick_lines[0] and "p_fail" in pick_lines[0] and "coverage" in pick_lines[0]
    doc = json.loads(plan_path.read_text())
    (entry,) = doc["episodes"]
    assert entry["trial"] in (1, 4) and entry["seed"] >= SUGGEST_SEED_BASE and entry["why"]
    assert doc["sessions"][0]["root"] == str(patch_session) and doc["suggest"]["seed"] == 3
    # --force overwrites; another seed draws other reset seeds
    assert main(suggest_argv(hybrid_bundle, patch_session, again, "--budget", "2", "--seed", "4", "--force")) == 0
    other = json.loads(again.read_text())["episodes"]
    assert {e["trial"] for e in other} == {1, 4}  # two picks, two trials: no trial twice first
    assert not {e["seed"] for e in other} & {entry["seed"]}


def test_record_follows_the_plan(plan_path, tmp_path):
    from patchdata.dataset.session import Session

    out = tmp_path / "suggested"
    assert main(["record", "--plan", str(plan_path), "--camera-size", "48", "--out", str(out)]) == 0
    manifest = Session(out).read_manifest()
    (episode,) = manifest["episodes"]
    entry = json.loads(plan_path.read_text())["episodes"][0]
    assert (episode["trial"], episode["seed"]) == (entry["trial"], entry["seed"])
    assert manifest["config"]["plan"] == [[entry["trial"], entry["seed"]]] and manifest["config"]["episodes"] == 1


def _forged_bundle(bundle, tmp_path, as_full_demo: bool = False, **changes):
    """A copy of ``bundle`` whose config.json records another training session."""
    copy = tmp_path / "bundle"
    shutil.copytree(bundle, copy)
    doc = json.loads((copy / "config.json").read_text())
    if as_full_demo:  # the given session as the bundle's full-demo session
        doc["config"]["full_demo_sessions"] = [dict(doc["sessions"][0])]
    doc["sessions"][0].update(changes)
    (copy / "config.json").write_text(json.dumps(doc))
    return copy


OTHER = "0000000000000000"


@pytest.mark.parametrize(
    "changes, expected",
    [
        ({"fingerprint": OTHER}, "changed since"),
        ({"fingerprint": OTHER, "name": "other", "root": "/elsewhere/other"}, "was not trained on"),
        ({"fingerprint": OTHER, "task": "door-opening-v0"}, "was trained on door-opening-v0 sessions"),
        ({"fingerprint": OTHER, "obstacle": True}, "recorded without the obstacle"),
        ({"fingerprint": OTHER, "as_full_demo": True}, "is the full-demo session"),
    ],
)
def test_a_bundle_and_a_session_that_do_not_belong_together_are_refused(hybrid_bundle, patch_session, tmp_path, capsys, changes, expected):
    forged = _forged_bundle(hybrid_bundle, tmp_path, **changes)
    out = tmp_path / "plan.json"
    err = one_line_error(capsys, suggest_argv(forged, patch_session, out))
    assert expected in err and "train" in err and not out.exists()


def test_bad_input_is_one_line_and_writes_nothing(hybrid_bundle, patch_session, tmp_path, capsys):
    out = tmp_path / "plan.json"
    assert "--budget 0 is invalid" in one_line_error(capsys, suggest_argv(hybrid_bundle, patch_session, out, "--budget", "0"))
    assert "no model bundle" in one_line_error(capsys, suggest_argv(tmp_path / "nowhere", patch_session, out))
    assert "does not exist" in one_line_error(capsys, suggest_argv(hybrid_bundle, tmp_path / "nowhere", out))
    damaged = tmp_path / "damaged"
    shutil.copytree(hybrid_bundle, damaged)
    (damaged / "config.json").write_text("{not json")
    assert "damaged" in one_line_error(capsys, suggest_argv(damaged, patch_session, out))
    assert not out.exists()
    out.write_text("mine")
    assert "--force" in one_line_error(capsys, suggest_argv(hybrid_bundle, patch_session, out))
    assert out.read_text() == "mine"


def test_an_evaluation_of_another_bundle_is_refused(hybrid_bundle, patch_session, tmp_path, capsys):
    run = tmp_path / "eval"
    run.mkdir()
    (run / "results.json").write_text(json.dumps({"config": {"models": str(tmp_path / "other")}, "cells": [], "episodes": {}}))
    err = one_line_error(capsys, suggest_argv(hybrid_bundle, patch_session, tmp_path / "plan.json", "--eval", str(run)))
    assert "not " + str(hybrid_bundle) in err and "drop --eval" in err


def test_the_evaluations_failures_raise_their_trials_score(hybrid_bundle, patch_session, tmp_path):
    run = tmp_path / "eval"
    run.mkdir()
    cell = {"key": "shape-insertion/hybrid", "task": "shape-insertion-v0", "obstacle": False, "condition": "hybrid"}
    episodes = [
        {"trial": 1, "seed": 1_000_000, "outcome": "failure"},
        {"trial": 1, "seed": 1_000_001, "outcome": "partial"},
        {"trial": 4, "seed": 1_000_000, "outcome": "success"},
    ]
    (run / "results.json").write_text(json.dumps({"config": {"models": str(hybrid_bundle)}, "cells": [cell], "episodes": {cell["key"]: episodes}}))
    out = tmp_path / "plan.json"
    assert main(suggest_argv(hybrid_bundle, patch_session, out, "--budget", "2", "--eval", str(run))) == 0
    by_trial = {e["trial"]: e for e in json.loads(out.read_text())["episodes"]}
    assert by_trial[1]["eval_failure"] == 0.75 and by_trial[1]["eval_episodes"] == 2 and by_trial[4]["eval_failure"] == 0.0
    for e in by_trial.values():
        expected = e["uncertainty"] + e["p_fail"] * (e["coverage"] + e["eval_failure"])
        assert e["score"] == pytest.approx(expected, abs=2e-4)


def _candidate(trial: int, seed: int, score: float) -> Candidate:
    return Candidate(trial, seed, "", True, 0.5, 0.1, 0.5, "insert", True, math.nan, 0.0, 0.0, 0, score)


def test_no_trial_is_picked_twice_before_every_trial_with_a_positive_score_is():
    cands = [_candidate(0, 10, 3.0), _candidate(0, 11, 2.9), _candidate(1, 12, 1.0), _candidate(2, 13, 0.5), _candidate(3, 14, 0.0)]
    assert [(c.trial, c.seed) for c in pick(cands, 10)] == [(0, 10), (1, 12), (2, 13), (0, 11)]  # trial 3 scores 0: never
    assert [(c.trial, c.seed) for c in pick(cands, 2)] == [(0, 10), (1, 12)]


def test_candidate_seeds_skip_those_already_recorded():
    config = SuggestConfig(seeds_per_trial=2, seed=1)
    first = candidate_seeds(5, 21, config, frozenset())
    assert first == [SUGGEST_SEED_BASE + 100_003 + 5, SUGGEST_SEED_BASE + 100_003 + 21 + 5]
    assert candidate_seeds(5, 21, config, frozenset(first[:1])) == [first[1], SUGGEST_SEED_BASE + 100_003 + 42 + 5]
    with pytest.raises(ValueError, match="budget"):
        SuggestConfig(budget=0)
