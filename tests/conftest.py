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
