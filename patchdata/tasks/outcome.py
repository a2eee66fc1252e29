"""Outcomes judged on the true state: success, partial or failure, with a reason.

For shape insertion (paper, section V-B): *success* when the piece is completely in its
slot, *partial* when only part of it is, *failure* when it is not in the slot at all or the
robot or piece hit the obstacle.

The classifier samples points over the bottom face of the piece and asks which of them
lie inside the slot's footprint and below the board surface; this makes "part of the
piece in the slot" a measured fraction instead of a guess from the centre alone.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from patchdata.geometry import Pose, tilt_angle
from patchdata.tasks import board

OUTCOMES = ("success", "partial", "failure")

SEATED_TILT_DEG = 4.0
"""Largest tilt of a seated piece."""
SEATED_HEIGHT_TOL = 0.003
"""Largest height of a seated piece's bottom above the slot floor."""
BELOW_SURFACE_TOL = 0.001
"""A bottom point counts as in the slot once it is this far below the board surface."""
FULLY_IN_FRACTION = 0.98


@dataclass(frozen=True)
class Outcome:
    """The result of a trial."""

    outcome: str
    reason: str
    details: dict

    def __post_init__(self) -> None:
        if self.outcome not in OUTCOMES:
            raise ValueError(f"outcome must be one of {OUTCOMES}, got {self.outcome!r}")

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return asdict(self)


def classify_insertion(
    shape: str,
    piece_pose: Pose,
    slot_pose: Pose,
    board_pose: Pose,
    hit_obstacle: bool = False,
) -> Outcome:
    """Classify a shape-insertion end state.

    ``piece_pose`` is the true pose of the piece's bottom-face centre; ``slot_pose`` the
    true pose of the slot's centre on the board surface; ``board_pose`` the board frame
    (origin on the table under the board centre).
    """
    piece = board.PIECES[shape]
    slot = board.SLOTS[shape]
    bottom_world = piece_pose.transform(piece.sample_points())
    surface_z = board_pose.position[2] + board.BOARD_HEIGHT
    floor_z = board_pose.position[2] + board.BASE_THICKNESS
    in_slot_frame = slot_pose.rotation.inv().apply(bottom_world - slot_pose.position)
    inside = slot.contains(in_slot_frame[:, :2], tol=1e-4)
    below = bottom_world[:, 2] < surface_z - BELOW_SURFACE_TOL
    fraction_in = float(np.mean(inside & below))
    tilt_deg = math.degrees(tilt_angle(np.array(piece_pose.quat)))
    height_above_floor = float(piece_pose.position[2] - floor_z)
    in_board = board_pose.rotation.inv().apply(piece_pose.position - board_pose.position)
    on_board = abs(in_board[0]) <= board.BOARD_HALF_X and abs(in_board[1]) <= board.BOARD_HALF_Y
    details = {
        "fraction_in_slot": round(fraction_in, 3),
        "tilt_deg": round(tilt_deg, 2),
        "height_above_floor_m": round(height_above_floor, 4),
        "offset_from_slot_m": round(float(np.linalg.norm(in_slot_frame.mean(axis=0)[:2])), 4),
    }
    if hit_obstacle:
        return Outcome("failure", "hit_obstacle", details)
    if fraction_in >= FULLY_IN_FRACTION and tilt_deg <= SEATED_TILT_DEG and height_above_floor <= SEATED_HEIGHT_TOL:
        return Outcome("success", "seated", details)
    if fraction_in > 0.0:
        reason = "tilted_on_edge" if tilt_deg > SEATED_TILT_DEG else "not_fully_seated"
        return Outcome("partial", reason, details)
    return Outcome("failure", "not_in_slot" if on_board else "off_board", details)


def classify_door(hinge_angle: float, success_angle: float) -> Outcome:
    """The door task succeeds once the door is open past ``success_angle`` radians."""
    details = {"hinge_angle_deg": round(math.degrees(hinge_angle), 2), "success_angle_deg": round(math.degrees(success_angle), 2)}
    if hinge_angle >= success_angle:
        return Outcome("success", "door_open", details)
    if hinge_angle >= 0.25 * success_angle:
        return Outcome("partial", "door_ajar", details)
    return Outcome("failure", "door_closed", details)
