"""``patchdata view``: a saved .rrd verifies, holds the layout's entities and every frame; bad input is one line, exit 2."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rrd_tools import rrd_rows, rrd_static, rrd_verify, rerun_env

from patchdata.cli import main

EXPECTED_TEMPORAL = {
    "/cameras/overhead",
    "/cameras/angled",
    "/world/eef",
    "/world/true/slot/rectangle",
    "/world/perceived/slot/rectangle",
    "/world/true/piece/rectangle",
    "/world/perceived/piece/rectangle",
    "/world/trajectory",
    "/world/plan/waypoints",
    "/world/transitions/expected",
    "/world/transitions/observed",
    "/timeseries/action/dx",
    "/timeseries/action/dy",
    "/timeseries/action/dz",
    "/timeseries/action/gripper",
    "/timeseries/contact",
    "/timeseries/phase",
    "/timeseries/transition/error",
    "/timeseries/transition/bound",
    "/events/phases",
    "/events/transitions",
    "/events/outcome",
    "/world/robot/arm/robot0_link7",
    "/world/robot/arm/gripper0_right_leftfinger",
    "/world/robot/ghost/robot0_link7",
    "/world/plan/grip_path",
}
EXPECTED_STATIC = {"/world", "/world/table", "/world/board", "/world/true/slot/rectangle", "/world/eef", "/episode", "/world/robot/arm/robot0_link0"}
PER_FRAME = (
    "/cameras/overhead",
    "/cameras/angled",
    "/cameras/wrist",
    "/world/eef",
    "/world/robot/arm/robot0_link1",
    "/world/trajectory",
    "/timeseries/action/dx",
    "/timeseries/contact",
    "/timeseries/phase",
)


def one_line_error(capsys, argv: list[str]) -> str:
    """Run the CLI in-process, expect exit 2 and exactly one line on stderr; return it."""
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_saved_rrd_passes_rerun_verify(saved_rrd, rerun_home):
    proc = rrd_verify(saved_rrd, rerun_home)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_saved_rrd_holds_the_expected_entity_paths(saved_rrd, episode):
    rows = rrd_rows(saved_rrd)
    assert EXPECTED_TEMPORAL <= set(rows), EXPECTED_TEMPORAL - set(rows)
    assert EXPECTED_STATIC <= rrd_static(saved_rrd)
    if episode.summary["unexpected"]:
        assert {"/world/transitions/unexpected", "/events/unexpected", "/timeseries/transition/unexpected"} <= set(rows)


def test_saved_rrd_holds_every_frame_of_the_episode(saved_rrd, episode, viewed_session):
    manifest = json.loads((viewed_session.root / "manifest.json").read_text())
    frames = manifest["episodes"][0]["frames"]
    assert frames == episode.n_frames > 0
    rows = rrd_rows(saved_rrd)
    for entity in PER_FRAME:
        assert rows[entity] == list(range(frames)), entity
    assert len(rows["/world/transitions/expected"]) == len(episode.transitions) == episode.summary["transitions"]
    assert len(rows.get("/events/unexpected", [])) == episode.summary["unexpected"]


def test_saved_rrd_has_both_timelines_and_a_blueprint(saved_rrd, episode):
    from rerun.chunk import RrdReader

    reader = RrdReader(saved_rrd)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    chunks = list(reader.stream(store=reader.recordings()[0]))
    assert set().union(*(c.timeline_names for c in chunks)) == {"frame_index", "timestamp"}  # no log_time: all columns
    chunk = next(c for c in chunks if c.entity_path == "/cameras/overhead")
    batch = chunk.to_record_batch()
    seconds = np.array(batch.column("timestamp").cast("int64").to_pylist()) / 1e9
    np.testing.assert_allclose(seconds, np.array(batch.column("frame_index").to_pylist()) / 20.0, atol=1e-9)
    blueprint = {c.entity_path for c in reader.stream(store=reader.blueprints()[0])}
    views = {p.split("/")[2] for p in blueprint if p.startswith("/view/")}
    assert len(views) == 9  # 3 cameras, episode text, 3D scene, events, 3 time series


def test_console_script_saves_a_verified_file(viewed_session, tmp_path, rerun_home):
    out = tmp_path / "ep.rrd"
    script = Path(sys.executable).parent / "patchdata"
    proc = subprocess.run(
        [str(script), "view", str(viewed_session.root), "--episode", "0", "--save", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=rerun_env(rerun_home),
    )
    assert proc.returncode == 0, proc.stderr
    assert "episode_000000" in proc.stdout and f"rerun {out}" in proc.stdout
    assert "Traceback" not in proc.stderr
    assert rrd_verify(out, rerun_home).returncode == 0


def test_all_writes_one_verified_recording_per_episode(viewed_session, tmp_path, rerun_home):
    session = tmp_path / "two"
    shutil.copytree(viewed_session.root, session)
    shutil.copy(session / "episodes" / "episode_000000.mcap", session / "episodes" / "episode_000001.mcap")
    assert main(["view", str(session), "--all", "--save", str(tmp_path / "all.rrd")]) == 0
    files = sorted(tmp_path.glob("all_episode_*.rrd"))
    assert [f.name for f in files] == ["all_episode_000000.rrd", "all_episode_000001.rrd"]
    from rerun.chunk import RrdReader

    ids = set()
    for f in files:
        assert rrd_verify(f, rerun_home).returncode == 0
        (store,) = RrdReader(f).recordings()
        ids.add(store.recording_id)
    assert len(ids) == 2


def test_connect_streams_to_a_running_viewer(viewed_session, episode, tmp_path, rerun_home):
    from rrd_tools import rerun_server

    received = tmp_path / "received.rrd"
    with rerun_server(received, rerun_home) as url:
        assert main(["view", str(viewed_session.root), "--connect", url]) == 0
    assert rrd_verify(received, rerun_home, footers=False).returncode == 0
    assert rrd_rows(received)["/cameras/angled"] == list(range(episode.n_frames))


def test_missing_session(capsys, tmp_path):
    err = one_line_error(capsys, ["view", str(tmp_path / "nowhere"), "--save", str(tmp_path / "x.rrd")])
    assert "no session at" in err and "does not exist" in err and "patchdata record --out" in err
    assert not (tmp_path / "x.rrd").exists()


def test_directory_without_a_session(capsys, tmp_path):
    err = one_line_error(capsys, ["view", str(tmp_path), "--save", str(tmp_path / "x.rrd")])
    assert "holds no session" in err


def test_episode_out_of_range(capsys, viewed_session, tmp_path):
    err = one_line_error(capsys, ["view", str(viewed_session.root), "--episode", "5", "--save", str(tmp_path / "x.rrd")])
    assert "episode 5 is not in" in err and "holds episode 0" in err
    assert not (tmp_path / "x.rrd").exists()


def test_damaged_mcap_names_the_file_and_the_fix(capsys, viewed_session, tmp_path):
    session = tmp_path / "damaged"
    shutil.copytree(viewed_session.root, session)
    path = session / "episodes" / "episode_000000.mcap"
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    err = one_line_error(capsys, ["view", str(session), "--save", str(tmp_path / "x.rrd")])
    assert "episode_000000.mcap is damaged" in err and f"patchdata recover {session}" in err


def test_save_needs_an_rrd_name(capsys, viewed_session, tmp_path):
    err = one_line_error(capsys, ["view", str(viewed_session.root), "--save", str(tmp_path / "x.txt")])
    assert "must end in .rrd" in err


def test_without_a_display_it_says_so_and_suggests_save(capsys, viewed_session, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    for argv in (["view", str(viewed_session.root)], ["view", str(viewed_session.root), "--spawn"]):
        err = one_line_error(capsys, argv)
        assert "no display" in err and "--save FILE.rrd" in err


@pytest.mark.parametrize("url, needle", [("rerun+http://127.0.0.1:1/proxy", "no Rerun viewer answers"), ("http://example", "not a Rerun viewer URL")])
def test_connect_to_nothing(capsys, viewed_session, url, needle):
    err = one_line_error(capsys, ["view", str(viewed_session.root), "--connect", url])
    assert needle in err
