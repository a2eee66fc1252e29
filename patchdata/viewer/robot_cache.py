"""A cache file of the viewer's Panda, so that `patchdata view` need not rebuild it every time.

Building :class:`patchdata.viewer.robot_model.RobotModel` imports robosuite, loads and
compiles its visual meshes and clusters them: a few CPU seconds per process, more than
logging an episode. The result -- the mesh-free kinematic model (MuJoCo's binary MJB) and
the link meshes of each detail -- is small (about 1 MB), so it is kept in one ``.npz`` file
under ``$XDG_CACHE_HOME/patchdata/viewer`` (``~/.cache/...`` by default; the environment
variable ``PATCHDATA_VIEWER_CACHE`` names another directory, and ``off`` disables it).

The file's name is a hash of what the result depends on: the MuJoCo and robosuite versions,
and the source of the modules that build it (the planner's ``robot_xml``, the mesh and
clustering code, this module), so a change to any of them builds a new one. A file that
cannot be read is rebuilt; a directory that cannot be written is only not cached into.

:func:`panda` is the tasks' Panda with the viewer's meshes, once per process.

Usage::

    robot = panda()                                   # cached_robot((ARM_DETAIL, GHOST_DETAIL)), once per process
    robot = cached_robot((ARM_DETAIL, GHOST_DETAIL))
    save_robot(robot, path)
    robot = load_robot(path)
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import zipfile
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from patchdata.files import atomic_write
from patchdata.viewer.robot_meshes import ARM_DETAIL, GHOST_DETAIL, LinkMesh, MeshDetail
from patchdata.viewer.robot_model import RobotModel

CACHE_FORMAT = 1
CACHE_ENV = "PATCHDATA_VIEWER_CACHE"
SOURCES = (
    "patchdata.planning.world_model",
    "patchdata.viewer.mesh_decimate",
    "patchdata.viewer.robot_meshes",
    "patchdata.viewer.robot_model",
    "patchdata.viewer.robot_cache",
)
"""Modules whose source the cached result depends on."""
_FIELDS = ("vertices", "faces", "normals", "colors")


def cache_dir() -> Path | None:
    """Where the cache file lives (None when ``PATCHDATA_VIEWER_CACHE=off``)."""
    override = os.environ.get(CACHE_ENV)
    if override:
        return None if override.lower() in ("off", "0", "no") else Path(override)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "patchdata" / "viewer"


def cache_key(details: Sequence[MeshDetail]) -> str:
    """A hash of everything the cached robot depends on (see the module docstring)."""
    digest = hashlib.sha256()
    digest.update(f"format {CACHE_FORMAT}; mujoco {mujoco.__version__}; robosuite {importlib.metadata.version('robosuite')}".encode())
    for module in SOURCES:
        digest.update(Path(importlib.util.find_spec(module).origin).read_bytes())
    digest.update(json.dumps([d.tag for d in details]).encode())
    return digest.hexdigest()[:20]


def save_robot(robot: RobotModel, path: Path) -> Path:
    """Write the robot's kinematic model and its meshes of every detail made so far to ``path`` (atomically)."""
    path = Path(path)
    buffer = np.zeros(mujoco.mj_sizeModel(robot.model), dtype=np.uint8)
    mujoco.mj_saveModel(robot.model, None, buffer)
    details = robot.mesh_details
    arrays: dict[str, np.ndarray] = {
        "kinematic_mjb": buffer,
        "link_names": np.array(robot.link_names),
        "details": np.array(json.dumps([[d.min_cell, d.max_triangles] for d in details])),
    }
    for k, detail in enumerate(details):
        for mesh in robot.meshes(detail):
            for name in _FIELDS:
                arrays[f"{k}/{mesh.body}/{name}"] = getattr(mesh, name)
    # a temporary name of this process's own: two viewers may cache the same robot at once
    return atomic_write(path, lambda f: np.savez(f, **arrays), temp=path.with_name(f"{path.name}.{os.getpid()}.tmp"), fsync=False)


def load_robot(path: Path) -> RobotModel:
    """Read a robot written by :func:`save_robot`."""
    with np.load(Path(path), allow_pickle=False) as data:
        model = mujoco.MjModel.from_binary_path("robot.mjb", {"robot.mjb": data["kinematic_mjb"].tobytes()})
        links = [str(name) for name in data["link_names"]]
        meshes = {}
        for k, (cell, budget) in enumerate(json.loads(str(data["details"]))):
            meshes[MeshDetail(float(cell), int(budget))] = tuple(LinkMesh(link, *(data[f"{k}/{link}/{name}"] for name in _FIELDS)) for link in links)
    return RobotModel(model, links, meshes)


def cached_robot(details: Sequence[MeshDetail]) -> RobotModel:
    """The Panda with meshes of ``details``: from the cache file if there is a readable one, else built and cached."""
    directory = cache_dir()
    path = directory / f"panda-{cache_key(details)}.npz" if directory is not None else None
    if path is not None and path.exists():
        try:
            robot = load_robot(path)
            if all(d in robot.mesh_details for d in details):
                return robot
        except (OSError, ValueError, KeyError, zipfile.BadZipFile):
            pass  # unreadable: build it again below and replace the file
    from patchdata.planning.world_model import robot_xml

    robot = RobotModel.from_xml(robot_xml())
    for detail in details:
        robot.meshes(detail)
    if path is not None:
        try:
            save_robot(robot, path)
        except OSError:
            pass  # a read-only cache directory: build again next time
    return robot


@functools.cache
def panda() -> RobotModel:
    """The tasks' Panda with the viewer's meshes, once per process: from the cache file when it
    is there, else built (a few CPU seconds) and cached."""
    return cached_robot((ARM_DETAIL, GHOST_DETAIL))
