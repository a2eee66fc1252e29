"""Small real sessions, recorded once per test run and shared by the trainer tests.

- ``patch_session``: 3 shape-insertion episodes in patch mode (trials 0-2), 48 px cameras.
- ``full_session``: 1 full-demo episode (trial 0, rectangle from the oval cell), 48 px.

Recording takes a few minutes on two cores; set ``PATCHDATA_TEST_PATCH_SESSION`` /
``PATCHDATA_TEST_FULL_SESSION`` to directories recorded with the same settings to reuse
them while developing. Do not modify these sessions in a test (copy them first); the
frame cache that the trainers write under ``SESSION/cache`` is the one exception.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from recorders.config import RecorderConfig

PATCH_CONFIG = RecorderConfig(episodes=3, camera_size=48, seed=0, mode="patch")
FULL_CONFIG = RecorderConfig(episodes=1, camera_size=48, seed=0, mode="full-demo")


def _session(tmp_path_factory, env: str, name: str, config: RecorderConfig) -> Path:
    given = os.environ.get(env)
    if given:
        return Path(given)
    from recorders.record import record_session

    root = tmp_path_factory.mktemp("trainer-sessions") / name
    record_session(root, config)
    return root


@pytest.fixture(scope="session")
def patch_session(tmp_path_factory) -> Path:
    """Three patch-mode episodes with their demonstrations (do not modify)."""
    return _session(tmp_path_factory, "PATCHDATA_TEST_PATCH_SESSION", "patch-3", PATCH_CONFIG)


@pytest.fixture(scope="session")
def full_session(tmp_path_factory) -> Path:
    """One full-demo episode (do not modify)."""
    return _session(tmp_path_factory, "PATCHDATA_TEST_FULL_SESSION", "full-1", FULL_CONFIG)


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


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    import torch

    torch.set_num_threads(1)
