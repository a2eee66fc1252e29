"""Shape insertion's static scene for Rerun: the board, from the simulator's own geoms.

The task registry names :func:`log_board` as shape insertion's ``viewer_scene``;
:func:`patchdata.viewer.scene.log_world` calls it once per recording.

Usage::

    import rerun as rr
    log_board(rr.RecordingStream("patchdata"))
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from patchdata.viewer import entities as E
from patchdata.viewer.scene import SOLID, rgba_bytes, xyzw


def log_board(rec: rr.RecordingStream) -> None:
    """Shape insertion's board from the simulator's own geoms."""
    from patchdata.tasks.shape_insertion import BOARD_ORIGIN, board_geoms

    boxes = [g for g in board_geoms() if g["type"] == "box"]
    discs = [g for g in board_geoms() if g["type"] == "cylinder"]
    rec.log(
        E.BOARD,
        rr.Boxes3D(
            centers=[np.add(BOARD_ORIGIN, g["loc"]) for g in boxes],
            half_sizes=[g["size"] for g in boxes],
            quaternions=[xyzw(g["quat"]) for g in boxes],
            colors=[rgba_bytes(g["rgba"]) for g in boxes],
            fill_mode=SOLID,
        ),
        static=True,
    )
    if discs:
        rec.log(
            f"{E.BOARD}/decorations",
            rr.Cylinders3D(
                centers=[np.add(BOARD_ORIGIN, g["loc"]) for g in discs],
                radii=[g["size"][0] for g in discs],
                lengths=[2 * g["size"][1] for g in discs],
                colors=[rgba_bytes(g["rgba"]) for g in discs],
                fill_mode=SOLID,
            ),
            static=True,
        )
