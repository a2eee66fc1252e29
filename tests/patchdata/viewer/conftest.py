"""One short episode, recorded once for the viewer tests while it streams live to a Rerun server.

The server is the ``rerun`` binary itself (``rerun --port P --save FILE``: it listens like a
viewer and writes what arrives to FILE), so ``record --viz URL`` is exercised end to end
without a display. The same session then feeds ``patchdata view``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest
import rerun as rr
from rrd_tools import rerun_server

rr.set_strict_mode(True)  # a malformed archetype raises here instead of logging a warning


@dataclass
class ViewedSession:
    """The recorded session and what the live viewer received while it was recorded."""

    root: Path
    live_rrd: Path


@pytest.fixture(scope="session")
def rerun_home(tmp_path_factory) -> Path:
    """A private HOME for the rerun CLI (its first-run settings land here)."""
    return tmp_path_factory.mktemp("rerun-home")


@pytest.fixture(scope="session")
def viewed_session(tmp_path_factory, rerun_home) -> ViewedSession:
    """One shape-insertion episode (48 px cameras) recorded with a live viewer attached; do not modify it."""
    from patchdata.viewer.live import LiveViewer
    from recorders.config import RecorderConfig
    from recorders.record import record_session

    base = tmp_path_factory.mktemp("viewer")
    root, live_rrd = base / "session", base / "live.rrd"
    with rerun_server(live_rrd, rerun_home) as url:
        record_session(root, RecorderConfig(episodes=1, camera_size=48), viewer=LiveViewer.connect(url))
    return ViewedSession(root, live_rrd)


@pytest.fixture(scope="session")
def episode(viewed_session):
    """The session's episode, read back from its MCAP file."""
    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.dataset.session import Session

    return read_episode(Session(viewed_session.root).episode_paths()[0])


@pytest.fixture(scope="session")
def saved_rrd(viewed_session, tmp_path_factory) -> Path:
    """``patchdata view SESSION --save FILE.rrd``, run once through the CLI's entry point."""
    from patchdata.cli import main

    out = tmp_path_factory.mktemp("view") / "episode.rrd"
    assert main(["view", str(viewed_session.root), "--save", str(out)]) == 0
    return out


@pytest.fixture(scope="session")
def task_model():
    """``task_model(task_id)``: the MuJoCo model the task's simulator runs (built once per task, a few seconds)."""
    import functools

    from patchdata.tasks import make

    @functools.cache
    def build(task_id: str):
        return make(task_id).sim.model._model

    return build


@pytest.fixture(scope="session")
def decided_session(viewed_session, episode, tmp_path_factory) -> Path:
    """A copy of the session whose episode also holds an evaluator's decisions (``/decision``)."""
    import shutil

    from episode_tools import evaluated_decisions, write_with_decisions

    root = tmp_path_factory.mktemp("decided") / "session"
    shutil.copytree(viewed_session.root, root)
    path = root / "episodes" / episode.path.name
    path.unlink()
    write_with_decisions(episode, path, evaluated_decisions(episode))
    return root


@pytest.fixture(scope="session")
def decided_rrd(decided_session, tmp_path_factory) -> Path:
    """``patchdata view`` of the session with decisions, saved to a file."""
    from patchdata.cli import main

    out = tmp_path_factory.mktemp("decided-view") / "episode.rrd"
    assert main(["view", str(decided_session), "--save", str(out)]) == 0
    return out
