"""The operator's view: MuJoCo's passive viewer set up for giving a demonstration.

The window opens on a camera a person can insert from (``goal``: close to the goal, from
the robot's right-hand side, so the arm does not hide the slot), with
robosuite's collision geometry and the viewer's side panels hidden, and a translucent green
marker on the goal (the task's target object, e.g. the open slot); Shift+C cycles through
``goal``, the ``wrist`` camera and the task's fixed ``overhead`` and ``angled`` cameras.
:meth:`TeleopViewer.axes` says which horizontal world directions are "right" and "away"
on screen for the camera in use (a free camera the person turned with the mouse included),
which is how the keys move the hand relative to the view. Without a window (``window=False``)
the same object keeps the camera and its axes, so a scripted operator sees what a person would.

Usage::

    viewer = TeleopViewer(task, camera="goal")          # opens the window
    right, away = viewer.axes()
    viewer.overlay([("top left", "Keys", "...")])
    viewer.sync()                                       # after each step
    viewer.close()
"""

from __future__ import annotations

import contextlib
import math

import numpy as np

CAMERAS = ("goal", "wrist", "overhead", "angled")
"""The operator's cameras, in Shift+C order."""
CAMERA_TITLES = {"goal": "near the goal", "wrist": "wrist camera", "overhead": "overhead", "angled": "angled"}
_MUJOCO_CAMERAS = {"wrist": "robot0_eye_in_hand", "overhead": "overhead", "angled": "angled"}
GRID = {"top left": "mjGRID_TOPLEFT", "top right": "mjGRID_TOPRIGHT", "bottom left": "mjGRID_BOTTOMLEFT", "bottom right": "mjGRID_BOTTOMRIGHT"}
COLLISION_GROUP = 0
"""robosuite puts collision geoms in geom group 0 (visual ones in 1)."""
GOAL_RGBA = (0.1, 0.85, 0.2, 0.8)
"""Colour of the goal marker: a thin post standing on the goal, with a ball on top."""


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-9 else v


def screen_axes(forward: np.ndarray, up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal unit vectors (right, away) that look right and up on screen.

    ``forward`` is the camera's viewing direction and ``up`` its image-up direction (world
    frame). "Away" is the horizontal part of both (for a camera looking straight down it is
    image-up, for a level camera the viewing direction); "right" is "away" turned -90
    degrees about the vertical.
    """
    heading = np.asarray(forward, dtype=float) + np.asarray(up, dtype=float)
    heading[2] = 0.0
    away = _unit(heading)
    right = np.array([away[1], -away[0], 0.0])
    return right, away


def free_camera_axes(azimuth_deg: float, elevation_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """(right, away) of a MuJoCo free camera with this azimuth and elevation."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    return screen_axes(forward, up)


def goal_view(task) -> dict:
    """The free camera near the goal: lookat, distance, azimuth and elevation (degrees).

    It looks at the point between the hand and the goal (the task's target object) from the
    robot's right-hand side, across the robot's forward direction and 55 degrees down, far
    enough to show both: from there the arm is seen in profile and does not hide the goal,
    the hand or the piece in it.
    """
    target = np.asarray(task.true_objects()[task.target_key()].position, dtype=float)
    hand = np.asarray(task.eef_pose().position, dtype=float)
    model, data = task.sim.model, task.sim.data
    base_id = model.body_name2id(task.robot.robot_model.root_body)
    forward = np.array(data.body_xmat[base_id]).reshape(3, 3)[:, 0]
    spread = float(np.linalg.norm((hand - target)[:2]))
    lookat = (target + hand) / 2
    lookat[2] = target[2] + 0.05
    return {
        "lookat": lookat,
        "distance": float(np.clip(0.7 + 1.2 * spread, 0.7, 1.3)),
        "azimuth": math.degrees(math.atan2(forward[1], forward[0])) + 90.0,
        "elevation": -55.0,
    }


class TeleopViewer:
    """The operator's window (or, with ``window=False``, just the camera; module docstring)."""

    def __init__(self, task, camera: str = "goal", window: bool = True, on_key=None) -> None:
        """``on_key(glfw_key_code)`` is called for every key the window receives, after the
        viewer itself handled it."""
        import mujoco

        self.task = task
        self._mujoco = mujoco
        model = task.sim.model._model
        self.cameras = tuple(c for c in CAMERAS if c == "goal" or mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, _MUJOCO_CAMERAS[c]) >= 0)
        if camera not in self.cameras:
            raise ValueError(f"unknown teleoperation camera {camera!r}; use one of {', '.join(self.cameras)}")
        self.camera = camera
        self.handle = None
        self._cam = mujoco.MjvCamera()
        if window:
            import mujoco.viewer

            self.handle = mujoco.viewer.launch_passive(model, task.sim.data._data, key_callback=on_key, show_left_ui=False, show_right_ui=False)
            self._cam = self.handle.cam
            with self.handle.lock():
                self.handle.opt.geomgroup[COLLISION_GROUP] = 0
                self._mark_goal()
        self.use(camera)

    def _mark_goal(self) -> None:
        """Draw the goal marker into the viewer's user scene."""
        mujoco = self._mujoco
        scene = self.handle.user_scn
        if scene is None or scene.maxgeom < 2:
            return
        goal = np.asarray(self.task.true_objects()[self.task.target_key()].position, dtype=float)
        rgba = np.array(GOAL_RGBA, dtype=np.float32)
        mujoco.mjv_initGeom(scene.geoms[0], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.008, 0.0, 0.0]), goal + [0.0, 0.0, 0.12], np.eye(3).flatten(), rgba)
        mujoco.mjv_initGeom(scene.geoms[1], mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).flatten(), rgba)
        mujoco.mjv_connector(scene.geoms[1], mujoco.mjtGeom.mjGEOM_CAPSULE, 0.0015, goal + [0.0, 0.0, 0.002], goal + [0.0, 0.0, 0.12])
        scene.ngeom = 2

    @property
    def window(self) -> bool:
        """Whether a window is open."""
        return self.handle is not None

    def use(self, camera: str) -> None:
        """Look through ``camera`` (one of :attr:`cameras`)."""
        mujoco = self._mujoco
        self.camera = camera
        cam = self._cam
        lock = self.handle.lock() if self.handle is not None else contextlib.nullcontext()
        with lock:
            if camera == "goal":
                view = goal_view(self.task)
                cam.type = mujoco.mjtCamera.mjCAMERA_FREE
                cam.fixedcamid = -1
                cam.lookat[:] = view["lookat"]
                cam.distance = view["distance"]
                cam.azimuth = view["azimuth"]
                cam.elevation = view["elevation"]
            else:
                cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                cam.fixedcamid = mujoco.mj_name2id(self.task.sim.model._model, mujoco.mjtObj.mjOBJ_CAMERA, _MUJOCO_CAMERAS[camera])

    def next_camera(self) -> str:
        """Switch to the next camera; returns its name."""
        self.use(self.cameras[(self.cameras.index(self.camera) + 1) % len(self.cameras)])
        return self.camera

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal world (right, away) of the camera in use (see :func:`screen_axes`)."""
        mujoco = self._mujoco
        cam = self._cam
        if cam.type == mujoco.mjtCamera.mjCAMERA_FIXED and cam.fixedcamid >= 0:
            xmat = np.array(self.task.sim.data._data.cam_xmat[cam.fixedcamid]).reshape(3, 3)
            return screen_axes(-xmat[:, 2], xmat[:, 1])
        return free_camera_axes(float(cam.azimuth), float(cam.elevation))

    def overlay(self, texts: list[tuple[str, str, str]]) -> None:
        """Draw ``(corner, left column, right column)`` text boxes over the scene (the top
        right one, the latest message, in the big font)."""
        if self.handle is None:
            return
        mujoco = self._mujoco
        font = {True: mujoco.mjtFont.mjFONT_BIG, False: mujoco.mjtFont.mjFONT_NORMAL}
        self.handle.set_texts([(font[corner == "top right"], getattr(mujoco.mjtGridPos, GRID[corner]), left, right) for corner, left, right in texts])

    def sync(self) -> None:
        """Show the current simulation state."""
        if self.handle is not None:
            self.handle.sync()

    def is_running(self) -> bool:
        """False once the person closed the window (True without a window)."""
        return self.handle is None or self.handle.is_running()

    def close(self) -> None:
        """Close the window."""
        if self.handle is not None:
            self.handle.close()
            self.handle = None

