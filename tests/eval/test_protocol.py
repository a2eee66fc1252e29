"""The evaluation protocol on real episodes: sessions, resume, results files, CLI errors."""

from __future__ import annotations

import csv
import json

import pytest

from eval.metrics import summarize, wilson
from eval.protocol import EvalConfig, collect, run_cells, work_items
from eval.report import write_results
from patchdata.cli import main

CONFIG = EvalConfig(trials=(4, 9), seeds=(0,), camera_size=32)
"""The config of the ``planner_run`` fixture (tests/eval/conftest.py)."""


def test_wilson_interval():
    lo, hi = wilson(19, 21)
    assert lo == pytest.approx(0.7109, abs=1e-3) and hi == pytest.approx(0.9735, abs=1e-3)
    assert wilson(0, 0) == (0.0, 1.0)
    assert wilson(0, 10)[0] == pytest.approx(0.0, abs=1e-12) and wilson(10, 10)[1] == pytest.approx(1.0)


def test_each_cell_is_a_valid_session_and_resumes_without_redoing(planner_run):
    from patchdata.dataset.session import Session
    from patchdata.dataset.validate import session_info

    out, cells, ran = planner_run
    assert ran == 2
    root = out / cells[0].key
    info = session_info(root)
    assert info["valid"], info["problems"]
    assert info["episodes"] == 2 and info["transitions"] > 20
    session = Session(root)
    first = session.episode_paths()[0]
    before = first.stat().st_mtime_ns
    second = session.episode_paths()[1]
    second.unlink()
    assert [i.trial for i in work_items(out, cells, CONFIG)] == [9]
    assert run_cells(out, cells, CONFIG) == 1
    assert first.stat().st_mtime_ns == before and second.exists()


def test_results_files_agree(planner_run):
    out, cells, _ = planner_run
    rows = collect(out, cells, CONFIG)
    paths = write_results(out, rows, CONFIG.to_dict())
    doc = json.loads((out / "results.json").read_text())
    with open(out / "results.csv") as f:
        table = list(csv.DictReader(f))
    md = (out / "results.md").read_text()
    s = doc["cells"][0]["summary"]
    assert s == summarize(doc["episodes"][cells[0].key])
    assert int(table[0]["success"]) == s["success"] and int(table[0]["episodes"]) == s["episodes"] == 2
    assert f"{s['failure']}/2" in md and "| shape-insertion/planner |" in md
    assert doc["cells"][0]["paper"]["success"] == 1
    assert all(p.exists() for p in paths) and (out / "plots" / "outcomes.png").stat().st_size > 1000


def test_runs_of_disjoint_seeds_merge_into_one_results_set(planner_run, tmp_path):
    """benchmarks/merge_results.py's rows: a cell's episodes over the runs, its summary
    recomputed; one (trial, seed) pair twice is refused."""
    import copy

    from eval.report import merged_rows

    out, cells, _ = planner_run
    write_results(out, collect(out, cells, CONFIG), CONFIG.to_dict())
    first = json.loads((out / "results.json").read_text())
    second = copy.deepcopy(first)
    for episode in second["episodes"][cells[0].key]:
        episode["eval_seed"] = 1
    rows = merged_rows([first, second])
    assert [r["key"] for r in rows] == [cells[0].key]
    merged = rows[0]["summary"]
    single = first["cells"][0]["summary"]
    assert merged["episodes"] == 4 and merged["success"] == 2 * single["success"]
    assert merged == summarize(rows[0]["episodes"])
    write_results(tmp_path / "merged", rows, CONFIG.to_dict())
    assert "/4" in (tmp_path / "merged" / "results.md").read_text()
    with pytest.raises(ValueError, match="share"):
        merged_rows([first, first])


@pytest.mark.parametrize(
    "argv, message",
    [
        (["eval", "--conditions", "hybrid", "--trials", "0"], "need trained models: pass --models"),
        (["eval", "--conditions", "hybrid", "--models", "/nonexistent/models"], "is not a model bundle"),
        (["eval", "--conditions", "planer"], "unknown condition 'planer'"),
        (["eval", "--conditions", "expert-true"], "need trained models: pass --models"),
        (["eval", "--seeds", "3-1"], "runs backwards"),
        (["eval", "--task", "door-opening", "--obstacle"], "--obstacle is not an option"),
    ],
)
def test_bad_options_give_one_line_and_exit_2(argv, message, tmp_path, capsys):
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (out / "results.md").exists()


def test_diagnostic_conditions_are_marked_in_the_results():
    from eval.conditions import parse_condition
    from eval.protocol import Cell

    assert parse_condition("hybrid-paper").variant == "paper" and parse_condition("hybrid-paper").learned
    true = parse_condition("expert-true")
    assert true.kind == "hybrid" and not true.learned and not true.deployable
    observed = Cell("shape-insertion-v0", False, parse_condition("expert-observed")).to_dict()
    assert observed["learned"] is False and observed["deployable"] is True
    assert Cell("shape-insertion-v0", False, parse_condition("hybrid-5")).to_dict()["demos"] == 5


def test_a_bundle_of_the_wrong_kind_is_refused(tmp_path, capsys):
    from patchdata.models.bundle import write_bundle

    bundle = write_bundle(tmp_path / "dmp-only", "dmp", config={"frames": 3})
    assert main(["eval", "--conditions", "hybrid", "--models", str(bundle), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs a bundle written by `patchdata train all`" in err[0]
