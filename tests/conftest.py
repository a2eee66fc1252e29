"""Shared fixtures, built once per test run: simulated tasks (building one takes seconds) and
small real sessions (recording them takes minutes).

- ``patch_session``: 3 shape-insertion episodes in patch mode (trials 0-2), 48 px cameras.
- ``full_session``: 1 full-demo episode (trial 0, rectangle from the oval cell), 48 px.

Set ``PATCHDATA_TEST_PATCH_SESSION`` / ``PATCHDATA_TEST_FULL_SESSION`` to directories recorded
with the same settings to reuse them while developing. Do not modify these sessions in a test
(copy them first); the frame cache that the trainers write under ``SESSION/cache`` is the one
exception.
"""

from __future__ import annotations

import os
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from patchdata._runtime import prepare

prepare()


@pytest.fixture(scope="session")
def insertion_task():
    """A shape-insertion task without the obstacle, shared by the whole run."""
    from patchdata.tasks import make

    task = make("shape-insertion")
    yield task
    task.close()


@pytest.fixture(scope="session")
def obstacle_task():
    """A shape-insertion task with the obstacle, shared by the whole run."""
    from patchdata.tasks import make

    task = make("shape-insertion", obstacle=True)
    yield task
    task.close()


@pytest.fixture(scope="session")
def ray_cluster():
    """One local Ray instance (2 CPUs, no dashboard) for the whole run, shared by the Ray tests
    of recorders and eval; yields its GCS address. Starting one costs a few seconds."""
    import os

    import ray

    os.environ.pop("RAY_ADDRESS", None)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray.get_runtime_context().gcs_address
    ray.shutdown()


PATCH_SETTINGS = {"episodes": 3, "camera_size": 48, "seed": 0, "mode": "patch"}
FULL_SETTINGS = {"episodes": 1, "camera_size": 48, "seed": 0, "mode": "full-demo"}
"""The RecorderConfig fields of the two shared sessions (built lazily: importing the recorder
at collection would slow every run)."""


def _session(tmp_path_factory, env: str, name: str, settings: dict) -> Path:
    given = os.environ.get(env)
    if given:
        return Path(given)
    from recorders.config import RecorderConfig
    from recorders.record import record_session

    root = tmp_path_factory.mktemp("trainer-sessions") / name
    record_session(root, RecorderConfig(**settings))
    return root


@pytest.fixture(scope="session")
def patch_session(tmp_path_factory) -> Path:
    """Three patch-mode episodes with their demonstrations (do not modify)."""
    return _session(tmp_path_factory, "PATCHDATA_TEST_PATCH_SESSION", "patch-3", PATCH_SETTINGS)


@pytest.fixture(scope="session")
def full_session(tmp_path_factory) -> Path:
    """One full-demo episode (do not modify)."""
    return _session(tmp_path_factory, "PATCHDATA_TEST_FULL_SESSION", "full-1", FULL_SETTINGS)


@pytest.fixture(scope="session")
def refs(patch_session):
    """The patch session, opened."""
    from trainers.sessions import open_sessions

    return open_sessions([patch_session])


@pytest.fixture(scope="session")
def full_refs(full_session):
    """The full-demo session, opened."""
    from trainers.sessions import open_sessions

    return open_sessions([full_session])


@dataclass(frozen=True)
class XDisplay:
    """A virtual X display (Xvfb) for tests that drive a real viewer window with xdotool."""

    name: str
    """``:N``."""

    def env(self) -> dict[str, str]:
        """The environment of a process on this display (one BLAS thread, unbuffered output)."""
        env = {k: v for k, v in os.environ.items() if k != "PYNPUT_BACKEND"}  # the tests' dummy backend
        env.update(DISPLAY=self.name, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", PYTHONUNBUFFERED="1")
        return env

    def xdo(self, *args: str, timeout: float = 30) -> str:
        """``xdotool ARGS`` on this display; its output."""
        return subprocess.run(["xdotool", *args], env=self.env(), capture_output=True, text=True, timeout=timeout).stdout.strip()

    def window(self, timeout: float, poll: float = 0.3) -> str:
        """The MuJoCo viewer window's id, once it is mapped."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            found = self.xdo("search", "--onlyvisible", "--name", "MuJoCo")
            if found:
                return found.split()[0]
            time.sleep(poll)
        raise AssertionError(f"no viewer window within {timeout:.0f} s")


XVFB_SCREEN = (1440, 900)


@pytest.fixture(scope="module")
def display() -> XDisplay:
    """A fresh virtual X display of :data:`XVFB_SCREEN` (the Xvfb tests; needs Xvfb)."""
    read, write = os.pipe()
    screen = f"{XVFB_SCREEN[0]}x{XVFB_SCREEN[1]}x24"
    server = subprocess.Popen(["Xvfb", "-displayfd", str(write), "-screen", "0", screen, "-nolisten", "tcp"], pass_fds=(write,), stderr=subprocess.DEVNULL)
    os.close(write)
    with os.fdopen(read) as pipe:
        number = pipe.readline().strip()
    assert number, "Xvfb did not start"
    yield XDisplay(f":{number}")
    server.terminate()
    server.wait(timeout=10)
