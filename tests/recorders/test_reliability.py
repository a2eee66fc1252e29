"""Crash safety: a killed recorder keeps every finished episode; recover and resume."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from patchdata.dataset.validate import session_info
from patchdata.dataset.mcap_episode import DamagedEpisodeError, read_episode
from recorders.recover import recover_session
from patchdata.dataset.session import Session


def test_truncated_episode_is_reported_with_the_fix(session_copy):
    path = Session(session_copy).episode_paths()[1]
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DamagedEpisodeError) as exc:
        read_episode(path)
    message = str(exc.value)
    assert path.name in message and f"patchdata recover {session_copy}" in message


def test_recover_sets_damaged_files_aside_and_rebuilds(session_copy, capsys):
    from patchdata.cli import main

    session = Session(session_copy)
    damaged = session.episode_paths()[1]
    damaged.write_bytes(damaged.read_bytes()[:5000])
    assert main(["info", str(session_copy)]) == 1
    out = capsys.readouterr().out
    assert f"problem   episodes/{damaged.name}: " in out and f"patchdata recover {session_copy}" in out
    report = recover_session(session_copy)
    assert report["damaged"] == [damaged.name]
    assert (session.episode_dir / "damaged" / damaged.name).exists()
    info = session_info(session_copy)
    assert info["valid"], info["problems"]
    assert info["episodes"] == 1 and info["lerobot_episodes"] == 1


def test_recover_rebuilds_a_deleted_dataset_and_manifest(session_copy):
    import shutil

    session = Session(session_copy)
    frames = session_info(session_copy)["frames"]
    shutil.rmtree(session.lerobot_root)
    session.manifest_path.unlink()
    session.transitions_path.unlink()
    recover_session(session_copy)
    info = session_info(session_copy)
    assert info["valid"] and info["frames"] == frames == info["lerobot_frames"]


def _patchdata() -> str:
    return str(Path(sys.executable).parent / "patchdata")


@pytest.mark.slow
def test_killed_recorder_keeps_finished_episodes_and_resume_fills_the_gap(tmp_path, capsys):
    out = tmp_path / "killed"
    args = [_patchdata(), "record", "--episodes", "3", "--camera-size", "48", "--out", str(out)]
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    session = Session(out)
    deadline = time.time() + 400
    while time.time() < deadline and not session.episode_paths():
        time.sleep(0.5)
    assert session.episode_paths(), "no episode finished in time"
    # one writer at a time: recover refuses while the recorder runs, naming it
    from patchdata.cli import main

    assert main(["recover", str(out)]) == 2
    err = capsys.readouterr().err
    assert "is being written by `patchdata record --episodes 3" in err and f"pid {proc.pid} " in err, err
    time.sleep(random.uniform(0.5, 8.0))  # somewhere inside the next episode
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    finished = session.finished_episodes()
    assert finished and finished == list(range(len(finished)))
    for path in session.episode_paths():
        read_episode(path, with_images=False)  # every finished episode reads back
    assert (out / "patchdata.lock").exists()  # left by the killed recorder: stale, taken over by recover
    recover_session(out)
    assert not (out / "patchdata.lock").exists()
    info = session_info(out)
    assert info["valid"], info["problems"]
    assert info["lerobot_episodes"] == len(finished)
    # resume records exactly the missing episodes
    done = subprocess.run([_patchdata(), "record", "--episodes", "3", "--out", str(out), "--resume"], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    assert session.finished_episodes() == [0, 1, 2]
    info = session_info(out)
    assert info["valid"] and info["episodes"] == 3 and info["lerobot_episodes"] == 3
    episodes = [int(e["episode"]) for e in session.read_manifest()["episodes"]]
    assert episodes == [0, 1, 2]
    assert not session.partial_files()
