"""Shared fixtures: simulated tasks are built once per test run (building one takes seconds)."""

from __future__ import annotations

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
