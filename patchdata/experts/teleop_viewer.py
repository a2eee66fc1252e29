"""The operator's view: MuJoCo's passive viewer set up for giving a demonstration.

At the hand-over the window opens on the ``goal`` view, framed from what the robot
*perceives* (the perceived piece and target, never the true poses; :func:`handover_views`):
close, low (25 degrees down), looking across the line from the piece to the target so both
and the gap between them are on screen, from the side where the arm does not stand in
front. A second, *side* view at a right angle to it (10 degrees down) is drawn as an inset
in the bottom-right corner, for the depth the main view cannot show; it follows the main
view when the person turns it. The target is marked by a magenta arrow labelled ``goal``
that points down at it (no piece is magenta). robosuite's collision geometry and the
viewer's side panels are hidden.

Shift+C cycles through ``goal``, the ``wrist`` camera and the task's fixed ``overhead`` and
``angled`` cameras; the goal view comes back as the person left it (turned or zoomed with
the mouse). :meth:`TeleopViewer.axes` says which horizontal world directions are "right" and
"away" on screen for the camera in use, which is how the keys move the hand relative to the
view. :meth:`TeleopViewer.toggle_panels` hides the text boxes and the inset. Without a window
(``window=False``) the same object keeps the cameras and their axes, so a scripted operator
sees what a person would.

Usage::

    viewer = TeleopViewer(task, camera="goal", objects=obs.objects)   # opens the window
    right, away = viewer.axes()
    viewer.overlay([("top left", "Keys", "...")])
    viewer.sync()                                       # after each step
    viewer.close()
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

CAMERAS = ("goal", "wrist", "overhead", "angled")
"""The operator's cameras, in Shift+C order."""
CAMERA_TITLES = {"goal": "goal view", "wrist": "wrist camera", "overhead": "overhead camera", "angled": "angled camera"}
_MUJOCO_CAMERAS = {"wrist": "robot0_eye_in_hand", "overhead": "overhead", "angled": "angled"}
GRID = {"top left": "mjGRID_TOPLEFT", "top right": "mjGRID_TOPRIGHT", "bottom left": "mjGRID_BOTTOMLEFT", "bottom right": "mjGRID_BOTTOMRIGHT"}
COLLISION_GROUP = 0
"""robosuite puts collision geoms in geom group 0 (visual ones in 1)."""
GOAL_RGBA = (0.9, 0.1, 0.9, 0.9)
"""Colour of the goal marker, a magenta ring labelled ``goal``: no piece is magenta."""
GOAL_RING_M = 0.055
"""Radius of the ring drawn on the board around the perceived goal: wide enough that the
perception error (about 1 cm) stays inside it, so it names the goal without pretending to
outline it."""
GOAL_RING_SEGMENTS = 28
GOAL_RING_LIFT_M = 0.006
"""The ring floats this far above the perceived goal, clear of the board's surface whatever
the perceived height's error (2 mm standard deviation)."""
INSET_SIZE = (270, 360)
"""Height and width of the side-view inset, pixels."""
INSET_EVERY = 3
"""The inset is rendered every this many window updates (it costs a render on a CPU)."""
MAIN_ELEVATION = -25.0
NEAR_ELEVATION = -40.0
"""The goal view looks down more steeply when the piece is at the goal: over the piece's
edges onto the board around it."""
SIDE_ELEVATION = -12.0
SPREAD_NEAR_M = 0.02
"""Piece and target closer than this (horizontally): frame across the robot's reach instead."""


@dataclass(frozen=True)
class View:
    """A MuJoCo free camera: where it looks, from how far, from which direction (degrees)."""

    lookat: tuple[float, float, float]
    distance: float
    azimuth: float
    elevation: float

    def apply(self, cam) -> None:
        """Set an ``MjvCamera`` to this view (as a free camera)."""
        import mujoco

        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.fixedcamid = -1
        cam.lookat[:] = self.lookat
        cam.distance = self.distance
        cam.azimuth = self.azimuth
        cam.elevation = self.elevation

    @classmethod
    def of(cls, cam) -> "View":
        """The view an ``MjvCamera`` shows now."""
        return cls(tuple(float(v) for v in cam.lookat), float(cam.distance), float(cam.azimuth), float(cam.elevation))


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


def _azimuth_from(side: np.ndarray) -> float:
    """Azimuth of a camera standing on ``side`` (horizontal unit vector) of what it looks at."""
    return math.degrees(math.atan2(-side[1], -side[0]))


def _away_from(direction: np.ndarray, to_base: np.ndarray) -> np.ndarray:
    """``direction`` or its opposite, whichever points farther from the robot's base."""
    return direction if float(direction @ to_base) <= 0.0 else -direction


def _nearest_axis(direction: np.ndarray, yaw: float) -> np.ndarray:
    """The axis of a frame turned ``yaw`` about the vertical (its x or y, either sign) that
    points most nearly along ``direction`` (horizontal)."""
    axes = (np.array([math.cos(yaw), math.sin(yaw), 0.0]), np.array([-math.sin(yaw), math.cos(yaw), 0.0]))
    best = max(axes, key=lambda a: abs(float(a @ direction)))
    return best if float(best @ direction) >= 0.0 else -best


def handover_views(
    target: np.ndarray, piece: np.ndarray, base: np.ndarray, fingers: np.ndarray | None = None, target_yaw: float | None = None
) -> tuple[View, View]:
    """The goal view and its side view at a right angle, from perceived positions.

    ``target`` and ``piece`` are the perceived goal (e.g. the slot) and the perceived piece
    (or the hand, where nothing is held), ``base`` the robot's base and ``fingers`` the
    gripper's closing axis (the robot knows where it stands and how its hand is turned).
    Both views look at the point between piece and target, at the target's height, from
    the side farther from the base, where the arm is behind the hand, not in front of it.

    With piece and target apart (more than :data:`SPREAD_NEAR_M`), the goal view looks
    across the line between them, so both and the gap between them are side by side on
    screen. With them together (a patch hand-over: the piece pressed on the slot's edge,
    somewhere within the perception error) it looks across the fingers' closing axis: the
    fingers stand side by side and the hand's narrow side faces the camera, so the board
    around the piece, where the open part of the slot shows, is not hidden behind the hand.
    With ``target_yaw`` (the perceived slot's turn about the vertical) that axis is snapped
    to the slot's own axis nearest to it, so the arrow keys move the piece along the slot's
    edges (Left/Right along one, Up/Down along the other) and the edges run square on
    screen. The side view stands a quarter turn away, low, for depth.
    """
    target, piece, base = (np.asarray(v, dtype=float) for v in (target, piece, base))
    lookat = (target + piece) / 2
    lookat[2] = target[2]
    to_base = _unit(np.array([base[0] - lookat[0], base[1] - lookat[1], 0.0]))
    gap = np.array([target[0] - piece[0], target[1] - piece[1], 0.0])
    spread = float(np.linalg.norm(gap))
    if spread > SPREAD_NEAR_M:
        line = gap
    elif fingers is not None and float(np.linalg.norm(np.asarray(fingers, dtype=float)[:2])) > 1e-6:
        line = np.array([fingers[0], fingers[1], 0.0])
        if target_yaw is not None:
            line = _nearest_axis(_unit(line), target_yaw)
    else:
        line = -to_base  # the robot's reach: view from its side
    line = _unit(line)
    side = _away_from(np.array([-line[1], line[0], 0.0]), to_base)
    side2 = _away_from(line, to_base)
    look = tuple(float(v) for v in lookat)
    near = spread <= SPREAD_NEAR_M
    main = View(look, float(np.clip(0.25 + 1.1 * spread, 0.25, 0.9)), _azimuth_from(side), MAIN_ELEVATION if not near else NEAR_ELEVATION)
    inset = View(look, float(np.clip(0.18 + 1.1 * spread, 0.18, 0.9)), _azimuth_from(side2), SIDE_ELEVATION)
    return main, inset


def perceived_piece(objects: dict, target_key: str, hand: np.ndarray) -> np.ndarray:
    """The perceived position of what the person moves to the target: the piece of a
    ``slot/<shape>`` target, else the hand."""
    kind, _, name = target_key.partition("/")
    piece = objects.get(f"piece/{name}") if kind == "slot" else None
    return np.asarray(piece.position if piece is not None else hand, dtype=float)


def add_goal_marker(scene, goal: np.ndarray, toward_azimuth: float) -> None:
    """Append the goal marker to an ``MjvScene``: a magenta ring on the board around
    ``goal``, labelled ``goal`` on the side facing a camera with this azimuth."""
    import mujoco

    if scene.ngeom + GOAL_RING_SEGMENTS + 1 > scene.maxgeom:
        return
    centre = np.asarray(goal, dtype=float) + [0.0, 0.0, GOAL_RING_LIFT_M]
    rgba = np.array(GOAL_RGBA, dtype=np.float32)
    angles = np.linspace(0.0, 2 * math.pi, GOAL_RING_SEGMENTS + 1)
    points = centre + GOAL_RING_M * np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    for a, b in zip(points[:-1], points[1:]):
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.eye(3).flatten(), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.002, a, b)
        scene.ngeom += 1
    az = math.radians(toward_azimuth)
    geom = scene.geoms[scene.ngeom]
    near = centre - GOAL_RING_M * np.array([math.cos(az), math.sin(az), 0.0])
    mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_SPHERE, np.array([0.004, 0.0, 0.0]), near, np.eye(3).flatten(), rgba)
    geom.label = "goal"
    scene.ngeom += 1


class TeleopViewer:
    """The operator's window (or, with ``window=False``, just the cameras; module docstring)."""

    def __init__(self, task, camera: str = "goal", window: bool = True, on_key=None, objects: dict | None = None) -> None:
        """``objects`` are the perceived poses the views are framed from (the task's current
        perception when not given); ``on_key(glfw_key_code)`` is called for every key the
        window receives, after the viewer itself handled it."""
        import mujoco

        self.task = task
        self._mujoco = mujoco
        model = task.sim.model._model
        self.cameras = tuple(c for c in CAMERAS if c == "goal" or mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, _MUJOCO_CAMERAS[c]) >= 0)
        if camera not in self.cameras:
            raise ValueError(f"unknown teleoperation camera {camera!r}; use one of {', '.join(self.cameras)}")
        objects = objects if objects is not None else task.perceived_objects()
        self.goal = np.asarray(objects[task.target_key()].position, dtype=float)
        """The perceived goal the views are framed on and the marker points at."""
        hand = np.asarray(task.eef_pose().position, dtype=float)
        base = np.array(task.sim.data.body_xpos[task.sim.model.body_name2id(task.robot.robot_model.root_body)])
        fingers = task.eef_pose().rotation.apply([1.0, 0.0, 0.0])
        target_yaw = objects[task.target_key()].yaw if task.target_key().startswith("slot/") else None
        self.views = handover_views(self.goal, perceived_piece(objects, task.target_key(), hand), base, fingers, target_yaw)
        """(goal view, side view) as framed at the hand-over."""
        self._goal_view = self.views[0]
        """The goal view as the person last left it."""
        self.panels = True
        """Whether the text boxes and the inset are shown (Shift+H)."""
        self.camera = ""
        """The camera in use (set by :meth:`use`)."""
        self.handle = None
        self._cam = mujoco.MjvCamera()
        self._inset = None
        self._syncs = 0
        if window:
            import mujoco.viewer

            self.handle = mujoco.viewer.launch_passive(model, task.sim.data._data, key_callback=on_key, show_left_ui=False, show_right_ui=False)
            self._cam = self.handle.cam
            with self.handle.lock():
                self.handle.opt.geomgroup[COLLISION_GROUP] = 0
                if self.handle.user_scn is not None:
                    self.handle.user_scn.ngeom = 0
                    add_goal_marker(self.handle.user_scn, self.goal, self.views[0].azimuth)
        self.use(camera)

    @property
    def window(self) -> bool:
        """Whether a window is open."""
        return self.handle is not None

    def use(self, camera: str) -> None:
        """Look through ``camera`` (one of :attr:`cameras`); the goal view comes back as left."""
        mujoco = self._mujoco
        lock = self.handle.lock() if self.handle is not None else contextlib.nullcontext()
        with lock:
            cam = self._cam
            if self.camera == "goal" and cam.type == mujoco.mjtCamera.mjCAMERA_FREE:
                self._goal_view = View.of(cam)
            self.camera = camera
            if camera == "goal":
                self._goal_view.apply(cam)
            else:
                cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
                cam.fixedcamid = mujoco.mj_name2id(self.task.sim.model._model, mujoco.mjtObj.mjOBJ_CAMERA, _MUJOCO_CAMERAS[camera])

    def next_camera(self) -> str:
        """Switch to the next camera; returns its name."""
        self.use(self.cameras[(self.cameras.index(self.camera) + 1) % len(self.cameras)])
        return self.camera

    def goal_view(self) -> View:
        """The goal view as it is now (as the person left it, while another camera is in use)."""
        if self.camera == "goal" and self._cam.type == self._mujoco.mjtCamera.mjCAMERA_FREE:
            return View.of(self._cam)
        return self._goal_view

    def side_view(self) -> View:
        """The inset's view: a quarter turn from the goal view as it is now, on the side the
        hand-over chose, at the same point; low, for depth."""
        main, (framed_main, framed_side) = self.goal_view(), self.views
        turn = (framed_side.azimuth - framed_main.azimuth + 180.0) % 360.0 - 180.0
        return View(main.lookat, framed_side.distance * main.distance / framed_main.distance, main.azimuth + turn, SIDE_ELEVATION)

    def axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Horizontal world (right, away) of the camera in use (see :func:`screen_axes`)."""
        mujoco = self._mujoco
        cam = self._cam
        if cam.type == mujoco.mjtCamera.mjCAMERA_FIXED and cam.fixedcamid >= 0:
            xmat = np.array(self.task.sim.data._data.cam_xmat[cam.fixedcamid]).reshape(3, 3)
            return screen_axes(-xmat[:, 2], xmat[:, 1])
        return free_camera_axes(float(cam.azimuth), float(cam.elevation))

    # -- what is drawn over the scene -----------------------------------------------------
    def toggle_panels(self) -> bool:
        """Hide or show the text boxes and the inset; returns whether they are shown now."""
        self.panels = not self.panels
        if self.handle is not None and not self.panels:
            self.handle.clear_images()
        self._syncs = 0
        return self.panels

    def overlay(self, texts: list[tuple[str, str, str]]) -> None:
        """Draw ``(corner, left column, right column)`` text boxes over the scene (the top
        right one, the latest message, in the big font). With the panels hidden only a
        one-line reminder is drawn."""
        if self.handle is None:
            return
        mujoco = self._mujoco
        if not self.panels:
            texts = [("bottom left", "Shift+H shows the panels", "")]
        font = {True: mujoco.mjtFont.mjFONT_BIG, False: mujoco.mjtFont.mjFONT_NORMAL}
        self.handle.set_texts([(font[corner == "top right"], getattr(mujoco.mjtGridPos, GRID[corner]), left, right) for corner, left, right in texts])

    def inset_image(self) -> np.ndarray:
        """The side view, rendered offscreen (upright RGB, :data:`INSET_SIZE`), captioned."""
        mujoco = self._mujoco
        if self._inset is None:
            model = self.task.sim.model._model
            height, width = INSET_SIZE
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
            model.vis.global_.offheight = max(model.vis.global_.offheight, height)
            self._inset = mujoco.Renderer(model, height=height, width=width)
            self._inset_option = mujoco.MjvOption()
            self._inset_option.geomgroup[COLLISION_GROUP] = 0
            self._inset_cam = mujoco.MjvCamera()
        self.side_view().apply(self._inset_cam)
        self._inset.update_scene(self.task.sim.data._data, camera=self._inset_cam, scene_option=self._inset_option)
        add_goal_marker(self._inset.scene, self.goal, self._inset_cam.azimuth)
        image = self._inset.render().copy()
        image[:2], image[-2:], image[:, :2], image[:, -2:] = 255, 255, 255, 255
        return _caption(image, "side view (a quarter turn from the main view)")

    def _draw_inset(self) -> None:
        if self.handle is None or not self.panels or self.camera != "goal" or self._syncs % INSET_EVERY:
            if self.handle is not None and self.camera != "goal":
                self.handle.clear_images()
            return
        viewport = self.handle.viewport
        if viewport is None or viewport.width < 2 * INSET_SIZE[1] or viewport.height < 2 * INSET_SIZE[0]:
            return
        rect = self._mujoco.MjrRect(viewport.width - INSET_SIZE[1] - 8, 8, INSET_SIZE[1], INSET_SIZE[0])
        self.handle.set_images([(rect, self.inset_image())])

    def sync(self) -> None:
        """Show the current simulation state (and, every few updates, the inset)."""
        if self.handle is not None:
            self._draw_inset()
            self._syncs += 1
            self.handle.sync()

    def is_running(self) -> bool:
        """False once the person closed the window (True without a window)."""
        return self.handle is None or self.handle.is_running()

    def close(self) -> None:
        """Close the window."""
        if self.handle is not None:
            self.handle.close()
            self.handle = None
        if self._inset is not None:
            self._inset.close()
            self._inset = None


def _caption(image: np.ndarray, text: str) -> np.ndarray:
    """``image`` with ``text`` written on a dark band along its top."""
    from PIL import Image, ImageDraw

    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    draw.rectangle((2, 2, image.shape[1] - 3, 17), fill=(40, 40, 40))
    draw.text((6, 4), text, fill=(235, 235, 235))
    return np.asarray(picture)
