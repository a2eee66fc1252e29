"""Recording on Ray, on the local Ray cluster of tests/conftest.py (2 CPUs, no dashboard).

One driver (``patchdata record --ray ADDRESS --workers 2``, a subprocess) records the shared
2-episode session's config: the test kills the actor running episode 1 mid-episode, then the
driver itself once episode 0 is in place; ``--resume`` on Ray completes the session. Every
episode then equals the one a single local worker recorded (``recorded_session``; 1 against 2
local workers is tests/recorders/test_integrity_repro.py). Episode 0 is the short one (284
frames), episode 1 the long one (611), so episode 1 is still running when episode 0 lands.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from patchdata.dataset.mcap_episode import EpisodeData, read_episode
from patchdata.dataset.session import Session
from patchdata.dataset.validate import session_info
from recorders.config import RecorderConfig
from recorders.ray_pool import SCRATCH_DIR, RayOptions
from recorders.record import record_session
from test_integrity_repro import assert_same_content

DEADLINE_S = 900


def comparable(episode: EpisodeData) -> EpisodeData:
    """The episode with the session's episode count taken out of its config attachment."""
    config = json.loads(episode.attachments["config.json"])
    config["recorder"].pop("episodes")
    return dataclasses.replace(episode, attachments={**episode.attachments, "config.json": json.dumps(config, sort_keys=True).encode()})


def assert_same_episodes(reference: Path, other: Path) -> None:
    """``other`` is a complete, valid session whose episodes equal the reference's."""
    info = session_info(other)
    assert info["valid"], info["problems"]
    paths = Session(other).episode_paths()
    assert [p.name for p in paths] == [p.name for p in Session(reference).episode_paths()]
    assert info["episodes"] == len(paths) and not Session(other).partial_files()
    for path in paths:
        assert_same_content(comparable(read_episode(Session(reference).episode_path(int(path.stem.split("_")[1])))), comparable(read_episode(path)))


def alive(pid: int) -> bool:
    """Whether process ``pid`` exists."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def actors_writing(episode: int) -> list[int]:
    """Pids of live Ray actors (of this machine) with ``episode``'s file open in their scratch directory."""
    scratch = Path(tempfile.gettempdir()) / SCRATCH_DIR
    pids = [int(p.parts[-3].split("-")[0]) for p in scratch.glob(f"*/episodes/episode_{episode:06d}.mcap.partial")]
    return [pid for pid in pids if alive(pid)]


def wait_for(condition, driver: subprocess.Popen, log: Path, what: str):
    """Poll ``condition()`` until it is truthy; fails when the driver exits or time runs out."""
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        assert driver.poll() is None, f"the driver exited (rc {driver.returncode}) before {what}: {log.read_text()[-2000:]}"
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}")


@pytest.fixture(scope="module")
def killed_driver_session(recorded_session, ray_cluster, tmp_path_factory) -> dict:
    """The shared session's config recorded by a driver on 2 Ray workers; the actor running
    episode 1 is SIGKILLed a second into it, the driver as soon as episode 0 is in place."""
    config = Session(recorded_session).config()
    out = tmp_path_factory.mktemp("ray") / "killed"
    log = out.parent / "driver.log"
    patchdata = str(Path(sys.executable).parent / "patchdata")
    argv = [
        patchdata,
        "record",
        "--episodes",
        str(config["episodes"]),
        "--camera-size",
        str(config["camera_size"]),
        "--seed",
        str(config["seed"]),
        "--expert",
        config["expert"],
        "--out",
        str(out),
        "--ray",
        ray_cluster,
        "--workers",
        "2",
    ]
    with open(log, "w") as f:
        driver = subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT)
    try:
        [victim] = wait_for(lambda: actors_writing(1), driver, log, "an actor started episode 1")
        time.sleep(1.0)
        os.kill(victim, signal.SIGKILL)
        retry = wait_for(lambda: [p for p in actors_writing(1) if p != victim], driver, log, "episode 1 restarted on another actor")
        session = Session(out)
        wait_for(session.finished_episodes, driver, log, "episode 0 in place")
        driver.send_signal(signal.SIGKILL)
        driver.wait(timeout=60)
    finally:
        if driver.poll() is None:
            driver.kill()
    return {
        "out": out,
        "log": log.read_text(),
        "victim": victim,
        "retry": retry,
        "finished": session.finished_episodes(),
        "partials": session.partial_files(),
        "config": config,
    }


@pytest.mark.slow
def test_a_worker_killed_mid_episode_costs_that_episode_only(killed_driver_session):
    run = killed_driver_session
    assert run["retry"] and run["victim"] not in run["retry"]  # episode 1 runs again, on a new actor
    assert "lost" in run["log"] and "episode 000001" in run["log"], run["log"][-2000:]  # the driver said so
    assert run["finished"] == [0]  # episode 0, on the other actor, went on and landed
    assert not run["partials"]  # the driver writes a file only once all of it arrived


@pytest.mark.slow
def test_a_driver_killed_mid_session_leaves_a_session_that_resume_completes(killed_driver_session, recorded_session):
    out = killed_driver_session["out"]
    events: list[dict] = []
    config = RecorderConfig.from_dict(killed_driver_session["config"])
    progress = record_session(out, config, resume=True, workers=2, ray=RayOptions(on_event=events.append))
    assert [s["episode"] for s in progress.summaries] == [1]  # only the missing episode
    assert {e["worker"]["pid"] for e in events if e["event"] == "done"}.isdisjoint({os.getpid()})
    assert_same_episodes(recorded_session, out)  # every episode equals one local worker's


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["record", "--ray", "--expert", "keyboard", "--out", "x"], "drop --ray"),
        (["record", "--ray", "--viz", "--out", "x"], "drop --ray"),
        (["record", "--ray", "--workers", "0", "--out", "x"], "--workers 0 is invalid"),
        (["eval", "--ray", "--workers", "0", "--conditions", "planner", "--out", "x"], "--workers 0 is invalid"),
    ],
)
def test_bad_ray_input_gets_one_line_and_exit_2(argv, needle, capsys, tmp_path, monkeypatch):
    from patchdata.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err
    assert not (tmp_path / "x").exists()


def test_a_cluster_address_that_nobody_answers_is_refused_at_once():
    from recorders.ray_pool import RayUnavailable, check_reachable

    started = time.monotonic()
    with pytest.raises(RayUnavailable, match="no Ray cluster answers at 127.0.0.1:1"):
        check_reachable("127.0.0.1:1")
    with pytest.raises(RayUnavailable, match="is not HOST:PORT"):
        check_reachable("head-node")
    assert time.monotonic() - started < 10
