"""The patchdata CLI: listing, rendering, the probe and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from patchdata.cli import main


def run_cli(*args: str) -> subprocess.CompletedProcess:
    """Run the installed ``patchdata`` console script."""
    script = Path(sys.executable).parent / "patchdata"
    return subprocess.run([str(script), *args], capture_output=True, text=True, timeout=300)


def test_tasks_lists_ids_with_trial_counts(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert "shape-insertion-v0" in out and "door-opening-v0" in out
    line = next(row for row in out.splitlines() if row.startswith("shape-insertion-v0"))
    assert " 21 " in line


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["render", "--task", "knob-puzzle", "--out", "x"], "valid tasks: door-opening"),
        (["render", "--trial", "21", "--out", "x"], "has trials 0..20"),
        (["render", "--task", "door-opening", "--obstacle", "--out", "x"], "tasks with an obstacle: shape-insertion-v0"),
        (["trial", "--trials", "0,a"], "use 'all', a number"),
        (["trial", "--poses", "guessed"], "invalid choice"),
        (["render", "--size", "5", "--out", "x"], "use 16..2048"),
        (["record", "--demonstrator", "depth=1", "--out", "x"], "use KEY=VALUE with KEY one of strategy"),
        (["record", "--expert", "scripted", "--demonstrator", "strategy=slide", "--out", "x"], "--expert scripted does not use it"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        code = main(argv)
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert needle in err
    assert not (tmp_path / "x").exists()


def test_console_script_reports_errors_without_tracebacks():
    proc = run_cli("render", "--task", "nope", "--out", "unused")
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "Traceback" not in proc.stderr
    assert "WARNING" not in proc.stderr


def test_render_writes_images_and_poses(tmp_path):
    out = tmp_path / "render"
    proc = run_cli("render", "--trial", "2", "--obstacle", "--size", "64", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "slot/rectangle" in proc.stdout and "obstacle/box" in proc.stdout
    from PIL import Image

    for camera in ("overhead", "angled"):
        assert Image.open(out / f"{camera}.png").size == (64, 64)
    poses = json.loads((out / "poses.json").read_text())
    assert set(poses["true"]) == set(poses["perceived"])
    # nothing from the stack's import-time noise reaches the user
    assert "robosuite WARNING" not in proc.stderr + proc.stdout
    assert "SyntaxWarning" not in proc.stderr


def test_trial_runs_the_probe_and_writes_results(tmp_path, capsys):
    out = tmp_path / "trial"
    assert main(["trial", "--trials", "8", "--poses", "true", "--out", str(out)]) == 0
    stdout = capsys.readouterr().out
    assert "totals over 1 trials" in stdout
    results = json.loads((out / "results.json").read_text())
    assert results["trials"][0]["trial"] == 8
    assert results["trials"][0]["outcome"] == "success"
    assert (out / "trial08_start.png").exists() and (out / "trial08_end.png").exists()


def test_a_config_option_takes_its_default_and_its_help_from_the_dataclass():
    import argparse
    from dataclasses import dataclass, field

    from patchdata.commands.common import add_config_option, default_note

    @dataclass(frozen=True)
    class Inner:
        step_m: float = 0.02

    @dataclass(frozen=True)
    class Outer:
        size: int = 48
        inner: Inner = field(default_factory=Inner)

    parser = argparse.ArgumentParser()
    add_config_option(parser, "--size", Outer(), "size", "pixels", type=int)
    add_config_option(parser, "--step", Outer(), "inner.step_m", "metres", note=", two centimetres", type=float)
    assert vars(parser.parse_args([])) == {"size": 48, "step": 0.02}
    text = parser.format_help()
    assert "pixels (default: 48)" in text and "metres (default: 0.02, two centimetres)" in text
    assert default_note(Outer(), "inner.step_m") == "(default: 0.02)"


def test_record_and_train_defaults_are_their_configs():
    from patchdata.cli import build_parser
    from recorders.config import RecorderConfig
    from trainers.jobs import Jobs

    parser = build_parser()
    args = parser.parse_args(["record", "--out", "x"])
    rec = RecorderConfig()
    assert (args.seed, args.camera_size) == (rec.seed, rec.camera_size)
    teleop = (args.teleop_step, args.teleop_fine_step, args.teleop_time, args.teleop_camera, args.teleop_noise_fraction, args.teleop_press_depth)
    t = rec.teleop
    assert teleop == (t.step_m, t.fine_step_m, t.budget_s, t.camera, t.noise_fraction, t.press_depth_m)
    args = parser.parse_args(["train", "skill", "--out", "x"])
    jobs = Jobs()
    assert (args.seed, args.method, args.policy) == (jobs.skill.seed, jobs.failure_map.method, jobs.imitation.policy)
