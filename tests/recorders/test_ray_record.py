"""Recording on Ray: the same episodes at any parallelism, a worker killed mid-episode, a driver
killed mid-session -- on a local Ray cluster this module starts (2 CPUs, no dashboard)."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from patchdata.dataset.mcap_episode import EpisodeData, read_episode
from patchdata.dataset.session import Session
from patchdata.dataset.validate import session_info
from recorders.config import RecorderConfig
from recorders.ray_pool import RayOptions
from recorders.record import record_session
from test_integrity_repro import assert_same_content

CONFIG = RecorderConfig(episodes=4, camera_size=32, seed=0, use_videos=False)


@pytest.fixture(scope="session")
def ray_cluster():
    """A local Ray instance for the whole run (shared with tests/eval/test_ray_eval.py)."""
    import ray

    if ray.is_initialized():  # started by another module's fixture
        yield ray.get_runtime_context().gcs_address
        return
    os.environ.pop("RAY_ADDRESS", None)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """CONFIG's 4 episodes recorded by one local worker, in this process."""
    root = tmp_path_factory.mktemp("ray") / "one-worker"
    record_session(root, CONFIG, workers=1)
    return root


def comparable(episode: EpisodeData) -> EpisodeData:
    """The episode with the session's episode count taken out of its config attachment: a
    session of 2 episodes and one of 4 hold the same first episodes."""
    config = json.loads(episode.attachments["config.json"])
    config["recorder"].pop("episodes")
    return dataclasses.replace(episode, attachments={**episode.attachments, "config.json": json.dumps(config, sort_keys=True).encode()})


def assert_same_episodes(reference: Path, other: Path) -> None:
    """``other``'s episodes are a complete, valid session whose episodes equal the reference's."""
    info = session_info(other)
    assert info["valid"], info["problems"]
    paths = Session(other).episode_paths()
    assert info["episodes"] == len(paths) and not Session(other).partial_files()
    for path in paths:
        assert_same_content(comparable(read_episode(Session(reference).root / "episodes" / path.name)), comparable(read_episode(path)))


def without_file_digests(root: Path) -> list[dict]:
    """The manifest's episode entries without size and SHA-256 (the wall-clock planning time is in the bytes)."""
    return [{k: v for k, v in e.items() if k not in ("size", "sha256")} for e in Session(root).read_manifest()["episodes"]]


@pytest.mark.slow
def test_one_and_two_local_workers_and_two_ray_workers_record_the_same_episodes(reference, ray_cluster, tmp_path):
    two_local, two_ray = tmp_path / "two-local", tmp_path / "two-ray"
    events: list[dict] = []
    record_session(two_local, CONFIG, workers=2)
    progress = record_session(two_ray, CONFIG, workers=2, ray=RayOptions(on_event=events.append))
    assert sorted(s["episode"] for s in progress.summaries) == [0, 1, 2, 3]
    workers = {e["worker"]["pid"] for e in events if e["event"] == "done"}
    assert len(workers) == 2 and os.getpid() not in workers  # both actors worked, in their own processes
    for other in (two_local, two_ray):
        assert [p.name for p in Session(other).episode_paths()] == [f"episode_{i:06d}.mcap" for i in range(4)]
        assert_same_episodes(reference, other)
        assert without_file_digests(other) == without_file_digests(reference)


def kill_when_partial(events: list[dict], episode: int, killed: list[int]):
    """An ``on_event`` that SIGKILLs the actor running ``episode`` the first time, a second
    after the actor opened the episode's file (mid-episode: an episode takes many seconds)."""

    def watch(worker: dict) -> None:
        partial = Path(worker["scratch"]) / "episodes" / f"episode_{episode:06d}.mcap.partial"
        deadline = time.monotonic() + 600
        while time.monotonic() < deadline and not partial.exists():
            time.sleep(0.05)
        time.sleep(1.0)
        if partial.exists():
            os.kill(worker["pid"], signal.SIGKILL)
            killed.append(worker["pid"])

    def on_event(event: dict) -> None:
        events.append(event)
        if event["event"] == "running" and event["job"] == episode and event["attempt"] == 1:
            threading.Thread(target=watch, args=(event["worker"],), daemon=True).start()

    return on_event


@pytest.mark.slow
def test_a_worker_killed_mid_episode_costs_that_episode_only(reference, ray_cluster, tmp_path):
    out = tmp_path / "killed-worker"
    events: list[dict] = []
    killed: list[int] = []
    config = dataclasses.replace(CONFIG, episodes=3)
    record_session(out, config, workers=2, ray=RayOptions(on_event=kill_when_partial(events, 1, killed)))
    assert len(killed) == 1
    started = [e["job"] for e in events if e["event"] == "running"]
    assert sorted(started) == [0, 1, 1, 2]  # episode 1 twice, every other once
    [loss] = [e for e in events if e["event"] == "lost"]
    assert loss["job"] == 1 and loss["worker"]["pid"] == killed[0]
    retry = [e for e in events if e["event"] == "running" and e["job"] == 1][1]
    assert retry["attempt"] == 2 and retry["worker"]["pid"] != killed[0]
    assert not Path(loss["worker"]["scratch"], "episodes", "episode_000001.mcap").exists()
    assert Session(out).finished_episodes() == [0, 1, 2]
    assert_same_episodes(reference, out)


@pytest.mark.slow
def test_a_driver_killed_mid_session_leaves_a_session_that_resume_completes(reference, ray_cluster, tmp_path):
    out = tmp_path / "killed-driver"
    config = dataclasses.replace(CONFIG, episodes=3)
    patchdata = str(Path(sys.executable).parent / "patchdata")
    log = open(tmp_path / "driver.log", "w+")
    driver = subprocess.Popen(
        [patchdata, "record", "--episodes", "3", "--camera-size", "32", "--seed", "0", "--images", "--out", str(out), "--ray", ray_cluster, "--workers", "1"],
        stdout=log, stderr=subprocess.STDOUT,
    )
    session = Session(out)
    deadline = time.monotonic() + 900
    while not session.finished_episodes() and driver.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert driver.poll() is None, (tmp_path / "driver.log").read_text()[-2000:]
    driver.send_signal(signal.SIGKILL)  # episode 0 is in place, episode 1 in flight on the actor
    driver.wait(timeout=60)
    assert session.finished_episodes() == [0]
    assert not session.partial_files()
    record_session(out, config, resume=True, workers=2, ray=RayOptions())
    assert session.finished_episodes() == [0, 1, 2]
    assert_same_episodes(reference, out)
