"""A short session recorded once per test run and shared by the recorder tests."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from recorders.config import RecorderConfig

SESSION_CONFIG = RecorderConfig(episodes=2, camera_size=64, seed=0)


@pytest.fixture(scope="session")
def recorded_session(tmp_path_factory) -> Path:
    """Two shape-insertion episodes (patch mode, scripted expert); do not modify it."""
    from recorders.record import record_session

    root = tmp_path_factory.mktemp("sessions") / "short"
    record_session(root, SESSION_CONFIG)
    return root


@pytest.fixture
def session_copy(recorded_session, tmp_path) -> Path:
    """A private copy of the shared session that a test may damage."""
    dst = tmp_path / "copy"
    shutil.copytree(recorded_session, dst)
    return dst
