"""`patchdata improve`: one start bundle, a suggest and a corrections round on tiny data, the
rows, table and plot, resume without new work, and bad input as one line."""

from __future__ import annotations

import json

import pytest

from eval.improve import ImproveConfig, ImproveError, improve, missed_trials
from patchdata.cli import main

pytestmark = pytest.mark.slow  # records, trains and evaluates

GRID = {"n_estimators": [10], "max_features": [1.0], "min_samples_leaf": [1], "max_depth": [8]}


def light_jobs():
    from trainers.config import SkillJob
    from trainers.jobs import Jobs

    return Jobs(skill=SkillJob(param_grid=GRID))


@pytest.fixture(scope="module")
def loop(patch_session, tmp_path_factory):
    """suggest and corrections from one demonstration to two, evaluated on one trial."""
    out = tmp_path_factory.mktemp("improve") / "loop"
    config = ImproveConfig(strategies=("suggest", "corrections"), demos=(1, 2), corrections=1, eval_trials=(4,), eval_seeds=(0,), camera_size=48, workers=1)
    lines: list[str] = []
    rows = improve(patch_session, out, config, log=lines.append, jobs=light_jobs())
    return out, config, rows, lines


def test_rows_per_strategy_and_round(loop, patch_session):
    out, config, rows, lines = loop
    assert [(r.strategy, r.round) for r in rows] == [("suggest", 0), ("suggest", 1), ("corrections", 0), ("corrections", 1)]
    assert rows[0].bundle == rows[2].bundle  # one shared start
    assert all(r.episodes == 1 and r.success + r.partial + r.failure == 1 for r in rows)
    corrections = rows[3]
    assert corrections.demos == 2 and corrections.corrections_episodes == 1 and corrections.corrected_frames > 0
    assert corrections.sessions[-1] == str(patch_session)
    saved = json.loads((out / "improve.json").read_text())
    assert [r["strategy"] for r in saved] == [r.strategy for r in rows]
    table = (out / "improve.md").read_text().splitlines()
    assert len(table) == 2 + len(rows) and "| suggest | 1 |" in table[3]
    assert (out / "improve.png").stat().st_size > 0
    assert any(line.startswith("[suggest 1] suggest 1 pair") for line in lines)


def test_suggest_round_records_the_plan(loop):
    from recorders.plan_file import read_plan
    from trainers.sessions import open_sessions

    out, _, rows, _ = loop
    plan = read_plan(out / "suggest" / "round-1" / "plan.json")
    ref = open_sessions([out / "suggest" / "round-1" / "session"])[0]
    assert ref.mode == "patch" and len(ref.episodes) == len(plan.episodes) == 1
    assert rows[1].demos == 1 + len(ref.demo_episodes)
    cref = open_sessions([out / "corrections" / "round-1" / "session"])[0]
    assert cref.mode == "corrections" and len(cref.episodes) == 1


def test_resume_runs_nothing_new(loop, patch_session):
    out, config, rows, _ = loop

    def episodes() -> list[str]:
        return sorted(str(p) for p in out.rglob("*.mcap"))

    before = episodes()
    again = improve(patch_session, out, config, log=lambda line: None, jobs=light_jobs())
    assert episodes() == before
    assert [(r.strategy, r.demos, r.success) for r in again] == [(r.strategy, r.demos, r.success) for r in rows]
    with pytest.raises(ImproveError, match="other options"):
        improve(patch_session, out, ImproveConfig(strategies=("suggest",), demos=(1, 3), eval_trials=(4,), eval_seeds=(0,), camera_size=48), jobs=light_jobs())


def test_missed_trials_ranks_failures_first():
    row = {
        "episodes": [
            {"trial": 1, "outcome": "partial"},
            {"trial": 2, "outcome": "failure"},
            {"trial": 3, "outcome": "success"},
            {"trial": 1, "outcome": "partial"},
            {"trial": 0, "outcome": "partial"},
        ]
    }
    assert missed_trials(row, 3) == (1, 2, 0)
    assert missed_trials(row, 1) == (1,)
    assert missed_trials({"episodes": [{"trial": 5, "outcome": "success"}]}, 2) == ()


@pytest.mark.parametrize(
    "more, needle",
    [
        (["--demos", "5,1"], "increasing"),
        (["--demos", "a"], "--demos"),
        (["--strategy", "magic"], "unknown strategy magic"),
        (["--demos", "1,2", "--camera-size", "64"], "--camera-size 48"),
        (["--demos", "9"], "fewer than the start's 9"),
        (["--strategy", "random", "--demos", "1,9"], "fewer than --demos asks (9)"),
    ],
)
def test_bad_input_is_one_line(capsys, patch_session, tmp_path, more, needle):
    out = tmp_path / "out"
    assert main(["improve", "--session", str(patch_session), "--out", str(out), "--camera-size", "48", *more]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not out.exists()


def test_refuses_a_missing_or_full_demo_session(capsys, tmp_path, full_session):
    assert main(["improve", "--session", str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 2
    assert "not a recorded session" in capsys.readouterr().err
    assert main(["improve", "--session", str(full_session), "--out", str(tmp_path / "o"), "--camera-size", "48"]) == 2
    assert "full-demo session" in capsys.readouterr().err
