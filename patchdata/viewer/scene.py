"""Static 3D geometry of a task scene for Rerun: table, slots, pieces, obstacle (the board: :mod:`patchdata.viewer.board_scene`).

The geometry comes from the task definitions themselves (:mod:`patchdata.tasks.board` and
the geom lists of :mod:`patchdata.tasks.shape_insertion`), so the viewer draws the board the
simulator builds. Everything here is logged once, statically; what moves is the transform of
each /tf frame, logged per frame under ``world/<frame>`` by the episode loggers, and each
frame's shape is logged here in its own local coordinates under that same path.

Usage::

    import rerun as rr
    rec = rr.RecordingStream("patchdata")
    log_world(rec, "shape-insertion-v0")
    log_frame_geometry(rec, ["eef", "true/slot/rectangle", "perceived/slot/rectangle"])
"""

from __future__ import annotations

from collections.abc import Iterable

import rerun as rr

from patchdata.tasks.base import TABLE_HALF_SIZE, TABLE_TOP_Z
from patchdata.viewer import entities as E

TABLE_COLOR = (95, 95, 100, 255)
WIREFRAME = rr.components.FillMode.MajorWireframe
SOLID = rr.components.FillMode.Solid


def rgba_bytes(rgba: Iterable[float], alpha: float | None = None) -> tuple[int, int, int, int]:
    """A MuJoCo RGBA in [0, 1] (alpha optional, or replaced by ``alpha``) as Rerun's 0-255 colour."""
    r, g, b, a = (list(rgba) + [1.0])[:4]
    a = a if alpha is None else alpha
    return (int(r * 255), int(g * 255), int(b * 255), int(a * 255))


def xyzw(wxyz: Iterable[float] | None) -> list[float]:
    """A geom's (w, x, y, z) quaternion as Rerun's (x, y, z, w) list; None (no rotation) is the identity."""
    if wxyz is None:
        return [0.0, 0.0, 0.0, 1.0]
    w, x, y, z = wxyz
    return [x, y, z, w]


def log_world(rec: rr.RecordingStream, task_id: str) -> None:
    """Log the static scene: Z-up world coordinates, the table and the task's own static scene
    (its registry entry's ``viewer_scene``, e.g. shape-insertion's board)."""
    rec.log(E.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(
        E.TABLE,
        rr.Boxes3D(
            centers=[[0.0, 0.0, TABLE_TOP_Z - TABLE_HALF_SIZE[2]]],
            half_sizes=[TABLE_HALF_SIZE],
            colors=[TABLE_COLOR],
            fill_mode=SOLID,
        ),
        static=True,
    )
    from patchdata.tasks import UnknownTaskError, load_entry_point, spec

    try:
        scene = spec(task_id).viewer_scene
    except UnknownTaskError:
        scene = None  # a session of a task this installation does not register
    if scene:
        load_entry_point(scene)(rec)


def frame_geometry(frame: str) -> list[tuple[str, object]]:
    """What draws a /tf frame, in its own local coordinates: (sub-path, archetype) pairs.

    ``frame`` is a /tf child frame name (``eef``, ``true/slot/<shape>``,
    ``perceived/piece/<shape>``, ``true/obstacle/box``, ``true/handle/door`` ...); the sub-path
    is appended to ``world/<frame>`` ("" for the frame's own entity). True objects are solid
    or green, perceived ones orange wireframes; unknown frames get axes and a dot.
    """
    from patchdata.tasks import board

    if frame == "eef":
        return [
            ("", rr.TransformAxes3D(axis_length=0.05)),
            ("", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.006, colors=[(255, 255, 255)], labels=["end effector"], show_labels=False)),
        ]
    source, _, name = frame.partition("/")
    kind, _, shape = name.partition("/")
    truth = source == "true"
    color = E.TRUE_COLOR if truth else E.PERCEIVED_COLOR
    who = "true" if truth else "perceived"
    if kind == "slot" and shape in board.SLOTS:
        spec = board.SLOTS[shape]
        centre = [[0.0, 0.0, -board.SLOT_DEPTH / 2]]
        label = [f"{who} {shape} slot"]
        if spec.kind == "disc":
            return [
                (
                    "",
                    rr.Cylinders3D(
                        centers=centre, radii=[spec.radius], lengths=[board.SLOT_DEPTH], colors=[color], fill_mode=WIREFRAME, labels=label, show_labels=False
                    ),
                )
            ]
        half = [[spec.half_x, spec.half_y, board.SLOT_DEPTH / 2]]
        return [("", rr.Boxes3D(centers=centre, half_sizes=half, colors=[color], fill_mode=WIREFRAME, labels=label, show_labels=False))]
    if kind == "piece" and shape in board.PIECES:
        return _piece(shape, truth)
    if kind == "obstacle":
        half = [[s / 2 for s in board.OBSTACLE_SIZE]]
        rgba = (150, 60, 60, 220) if truth else color + (255,)
        return [("", rr.Boxes3D(half_sizes=half, colors=[rgba], fill_mode=SOLID if truth else WIREFRAME, labels=[f"{who} obstacle"], show_labels=False))]
    return [("", rr.TransformAxes3D(axis_length=0.04)), ("", rr.Points3D([[0.0, 0.0, 0.0]], radii=0.008, colors=[color], labels=[f"{who} {kind}"]))]


def _piece(shape: str, truth: bool) -> list[tuple[str, object]]:
    from patchdata.tasks.shape_insertion import piece_geoms

    out: list[tuple[str, object]] = []
    who = "true" if truth else "perceived"
    fill = SOLID if truth else WIREFRAME
    for g in piece_geoms(shape):
        rgba = rgba_bytes(g["rgba"]) if truth else E.PERCEIVED_COLOR + (255,)
        label = [f"{who} {shape} piece ({g['name']})"]
        if g["type"] == "box":
            arch = rr.Boxes3D(centers=[g["loc"]], half_sizes=[g["size"]], colors=[rgba], fill_mode=fill, labels=label, show_labels=False)
        else:
            arch = rr.Cylinders3D(
                centers=[g["loc"]], radii=[g["size"][0]], lengths=[2 * g["size"][1]], colors=[rgba], fill_mode=fill, labels=label, show_labels=False
            )
        out.append((g["name"], arch))
    return out


def log_frame_geometry(rec: rr.RecordingStream, frames: Iterable[str]) -> None:
    """Log each frame's shape statically under ``world/<frame>`` (its transform moves it)."""
    for frame in frames:
        path = E.frame_entity(frame)
        for sub, archetype in frame_geometry(frame):
            rec.log(f"{path}/{sub}" if sub else path, archetype, static=True)
