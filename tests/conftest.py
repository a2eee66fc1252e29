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
