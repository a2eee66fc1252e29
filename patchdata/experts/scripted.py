"""A scripted shape-insertion expert that uses the true state.

It performs the motion the paper's human operator found to work (section V-A, Fig. 4): lift
the piece out, go to a start location beside the true slot, lower it onto the board and
slide it in. Its actions are closed-loop in the true state, so DART noise on the executed
actions is corrected as it goes.

The demonstration has two segments, marked on every action: ``reset`` (getting the piece
to the skill's start location; regrasping first if the piece was dropped) and ``skill`` (the
slide into the slot, press, release and retreat). The first state of ``skill`` is a sample of
the skill's initiation set.

Usage::

    expert = ScriptedInsertionExpert(task)
    for intended, segment in expert.actions():
        task.step(noise.apply(intended))
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from patchdata.geometry import Pose, step_toward
from patchdata.tasks import board
from patchdata.tasks.base import down_quat, grip_yaw
from patchdata.tasks.shape_insertion import ShapeInsertionTask
from patchdata.config import DictConfig


@dataclass(frozen=True)
class ExpertConfig(DictConfig):
    """Settings of the scripted expert."""

    step_m: float = 0.01
    """Largest translation per action while moving freely."""
    slide_step_m: float = 0.004
    """Translation per action while sliding along the board."""
    approach_margin_m: float = 0.004
    """Gap between the piece and the slot's edge at the skill's start location."""
    press_depth_m: float = 0.003
    """How far below the contact height the commanded position goes while sliding."""
    safe_clearance_m: float = 0.05
    """Height of the piece's bottom above the board or obstacle while transferring."""
    grasp_depth_m: float = 0.014
    obstacle_margin_m: float = 0.015
    """Before lifting or turning a piece that stands lower than the obstacle's top, the
    expert slides it this far clear of the obstacle: DART noise of 5 mm on a lift could
    otherwise swing it into a box a few millimetres away."""
    max_steps: int = 600


class ScriptedInsertionExpert:
    """Finishes a shape-insertion trial from the current state, using the true state."""

    def __init__(self, task: ShapeInsertionTask, config: ExpertConfig | None = None) -> None:
        self.task = task
        self.config = config or ExpertConfig()
        self.shape = task.trial.shape
        self.steps = 0

    # -- true-state helpers -------------------------------------------------------------
    def _surface_z(self) -> float:
        return float(self.task.board_pose().position[2] + board.BOARD_HEIGHT)

    def _holding(self) -> bool:
        knob = self.task.knob_pose(self.shape).position
        eef = self.task.eef_pose().position
        return self.task.gripper_width() < 0.02 and np.linalg.norm(knob - eef) < 0.03

    def _safe_z_offset(self) -> float:
        """Height of the piece bottom above which transfers are collision-free."""
        top = self._surface_z()
        obstacle = self.task.obstacle_pose()
        if obstacle is not None:
            top = max(top, obstacle.position[2] + board.OBSTACLE_SIZE[2] / 2)
        return top + self.config.safe_clearance_m

    def _piece_in_hand(self) -> tuple[np.ndarray, float]:
        """Offset of the piece's bottom centre from the grip site, and its yaw relative to the grip."""
        eef = self.task.eef_pose()
        piece = self.task.piece_pose(self.shape)
        return piece.position - eef.position, piece.yaw - grip_yaw(np.array(eef.quat))

    def approach_direction(self) -> np.ndarray:
        """Unit vector from the skill's start location towards the slot (horizontal).

        Along the fingers' closing axis when the board's edge and the obstacle allow: a
        piece held by its knob pivots about the axis through both finger pads if it is
        dragged across that axis, but not along it. Otherwise across it.
        """
        slot = self.task.slot_pose(self.shape)
        finger = self.task.eef_pose().rotation.apply([1.0, 0.0, 0.0])[:2]
        finger /= np.linalg.norm(finger)
        across = np.array([-finger[1], finger[0]])
        for direction in (finger, -finger, across, -across):
            start = self._start_xy(slot, direction)
            local = start - self.task.board_pose().position[:2]
            piece_extent = board.PIECES[self.shape].extent_along(direction)
            on_board = abs(local[0]) + piece_extent < board.BOARD_HALF_X and abs(local[1]) + piece_extent < board.BOARD_HALF_Y
            clear = True
            if self.task.placement is not None and self.task.obstacle_pose() is not None:
                placement = self.task.placement
                pts = board.PIECES[self.shape].sample_points(5)[:, :2] + local
                clear = not placement.footprint_contains(pts, tol=0.03).any()
            if on_board and clear:
                return direction
        return finger

    def _start_xy(self, slot: Pose, direction: np.ndarray) -> np.ndarray:
        spec = board.PIECES[self.shape]
        distance = board.SLOTS[self.shape].extent_along(direction) + spec.extent_along(direction) + self.config.approach_margin_m
        return slot.position[:2] - direction * distance

    def _target_yaw(self) -> float:
        """Grip yaw that aligns the piece with the slot, nearest to the current grip yaw."""
        current = grip_yaw(np.array(self.task.eef_pose().quat))
        if board.PIECES[self.shape].kind == "disc":
            return current
        _, rel = self._piece_in_hand()
        wanted = self.task.slot_pose(self.shape).yaw - rel
        period = math.pi if self.shape == "rectangle" else math.pi / 2
        return wanted + period * round((current - wanted) / period)

    # -- action generation --------------------------------------------------------------
    def _toward(self, target: np.ndarray, quat: np.ndarray, gripper: float, step: float) -> np.ndarray:
        return np.concatenate([step_toward(target, self.task.commanded_position(), step), quat, [gripper]])

    def _reach(self, target, quat, gripper, step=None, tol=0.006, limit=150, settle=15):
        """Walk the setpoint to ``target``; done when the hand is within ``tol`` or has had
        ``settle`` steps to catch up with a setpoint already there."""
        step = step or self.config.step_m
        waited = 0
        for _ in range(limit):
            if np.linalg.norm(self.task.eef_pose().position - target) <= tol or waited >= settle:
                return
            if np.linalg.norm(self.task.commanded_position() - target) < 1e-4:
                waited += 1
            yield self._toward(target, quat, gripper, step)

    def _hold(self, gripper: float, n: int, quat=None):
        for _ in range(n):
            q = self.task.eef_pose().quat if quat is None else quat
            yield self._toward(self.task.commanded_position(), np.array(q), gripper, self.config.step_m)

    FINGER_REACH_M = 0.05
    """Half span of the open fingers along their closing axis, pads included."""

    def regrasp_yaw(self) -> float:
        """Hand yaw for grasping the knob: the piece's own yaw unless the open fingers would
        come down on the obstacle; then the nearest yaw (15 degree steps) that clears it."""
        knob = self.task.knob_pose(self.shape)
        placement = self.task.placement if self.task.obstacle_pose() is not None else None
        if placement is None:
            return knob.yaw
        centre = knob.position[:2] - self.task.board_pose().position[:2]
        reach = np.linspace(-self.FINGER_REACH_M, self.FINGER_REACH_M, 11)
        best, best_gap = knob.yaw, -1.0
        for k in sorted(range(-6, 6), key=abs):
            yaw = knob.yaw + k * math.pi / 12
            axis = np.array([-math.sin(yaw), math.cos(yaw)])  # site x (the fingers) is world y at yaw 0
            points = centre + reach[:, None] * axis
            if not placement.footprint_contains(points, tol=0.015).any():
                return yaw
            gap = float(np.min(np.abs(reach[placement.footprint_contains(points, tol=0.015)])))
            if gap > best_gap:
                best, best_gap = yaw, gap
        return best

    def _regrasp(self):
        knob = self.task.knob_pose(self.shape)
        quat = down_quat(self.regrasp_yaw())
        grasp = knob.position - np.array([0.0, 0.0, self.config.grasp_depth_m])
        lift_z = self._safe_z_offset() + board.KNOB_HEIGHT
        here = self.task.eef_pose().position
        yield from self._hold(-1.0, 8)
        yield from self._reach(np.array([here[0], here[1], max(here[2], lift_z)]), quat, -1.0)
        yield from self._reach(grasp + [0, 0, 0.06], quat, -1.0)
        yield from self._reach(grasp, quat, -1.0, step=0.006, tol=0.003)
        yield from self._hold(1.0, 12, quat)

    def obstacle_gap(self) -> tuple[float, np.ndarray]:
        """Horizontal gap (m) between the piece's footprint and the obstacle's, and the unit
        world direction that leads away from the obstacle (its nearest face's normal)."""
        placement = self.task.placement if self.task.obstacle_pose() is not None else None
        if placement is None:
            return float("inf"), np.zeros(2)
        piece = self.task.piece_pose(self.shape)
        c, s = math.cos(piece.yaw), math.sin(piece.yaw)
        local = board.PIECES[self.shape].sample_points(7)[:, :2] @ np.array([[c, s], [-s, c]])
        pts = local + piece.position[:2] - self.task.board_pose().position[:2]
        d = pts - np.array(placement.center_xy)
        co, so = math.cos(placement.yaw), math.sin(placement.yaw)
        lx, ly = d[:, 0] * co + d[:, 1] * so, -d[:, 0] * so + d[:, 1] * co
        ox, oy = np.abs(lx) - placement.size[0] / 2, np.abs(ly) - placement.size[1] / 2
        gap = float(np.min(np.hypot(np.maximum(ox, 0.0), np.maximum(oy, 0.0))))
        centre = piece.position[:2] - self.task.board_pose().position[:2] - np.array(placement.center_xy)
        cx, cy = centre[0] * co + centre[1] * so, -centre[0] * so + centre[1] * co
        if abs(cx) - placement.size[0] / 2 > abs(cy) - placement.size[1] / 2:
            away = np.sign(cx) * np.array([co, so])
        else:
            away = np.sign(cy) * np.array([-so, co])
        return gap, away

    def _clear_obstacle(self):
        """Slide the held piece along the board until it is ``obstacle_margin_m`` clear of the obstacle."""
        obstacle = self.task.obstacle_pose()
        if obstacle is None or self.task.piece_pose(self.shape).position[2] > obstacle.position[2] + board.OBSTACLE_SIZE[2] / 2:
            return
        quat = np.array(self.task.eef_pose().quat)
        for _ in range(40):
            gap, away = self.obstacle_gap()
            if gap >= self.config.obstacle_margin_m:
                return
            step = min(self.config.step_m, self.config.obstacle_margin_m - gap + 0.002)
            target = self.task.commanded_position() + np.concatenate([away * max(step, 0.006), [0.0]])
            yield self._toward(target, quat, 1.0, self.config.step_m)

    def _segment_reset(self):
        if not self._holding():
            yield from self._regrasp()
        yield from self._clear_obstacle()
        offset, _ = self._piece_in_hand()
        quat = down_quat(self._target_yaw())
        here = self.task.eef_pose().position
        lift_z = self._safe_z_offset() - offset[2]
        yield from self._reach(np.array([here[0], here[1], max(here[2], lift_z)]), quat, 1.0)
        slot = self.task.slot_pose(self.shape)
        direction = self.approach_direction()
        start = self._start_xy(slot, direction)
        offset, _ = self._piece_in_hand()
        yield from self._reach(np.array([start[0] - offset[0], start[1] - offset[1], lift_z]), quat, 1.0)
        above_board = self._surface_z() + 0.004 - offset[2]
        offset, _ = self._piece_in_hand()
        yield from self._reach(np.array([start[0] - offset[0], start[1] - offset[1], above_board]), quat, 1.0, step=0.006)

    def _segment_skill(self):
        slot = self.task.slot_pose(self.shape)
        quat = down_quat(self._target_yaw())
        floor_z = self.task.board_pose().position[2] + board.BASE_THICKNESS
        for _ in range(120):
            quat = down_quat(self._target_yaw())  # the piece may turn in the fingers: re-aim
            offset, _ = self._piece_in_hand()
            piece = self.task.piece_pose(self.shape).position
            remaining = slot.position[:2] - piece[:2]
            seated = piece[2] < floor_z + 0.003 and np.linalg.norm(remaining) < 0.003
            if seated:
                break
            # walk the setpoint: its lead over the hand is what pushes the piece along
            step = min(self.config.slide_step_m, float(np.linalg.norm(remaining)))
            xy = self.task.commanded_position()[:2]
            if np.linalg.norm(remaining) > 1e-6:
                xy = xy + remaining / np.linalg.norm(remaining) * step
            over_hole = np.linalg.norm(remaining) <= board.CLEARANCE + 0.001
            bottom = floor_z if over_hole else self._surface_z()
            z = bottom - offset[2] - self.config.press_depth_m
            target = np.array([xy[0], xy[1], z])
            yield np.concatenate([step_toward(target, self.task.commanded_position(), self.config.step_m), quat, [1.0]])
        yield from self._hold(1.0, 4, quat)
        yield from self._release(quat)

    RELEASE_WIDTH_M = 0.02
    """Finger opening that frees the knob (12 mm across) with 4 mm to spare on each side."""

    def release_half_width(self) -> float:
        """How far each finger may open from the knob without reaching into the obstacle
        (12 mm allowed for the finger's own thickness and half width); 4 cm (fully open) when nothing is near."""
        full = 0.04
        placement = self.task.placement if self.task.obstacle_pose() is not None else None
        if placement is None:
            return full
        knob = self.task.knob_pose(self.shape).position[:2] - self.task.board_pose().position[:2]
        axis = self.task.eef_pose().rotation.apply([1.0, 0.0, 0.0])[:2]
        axis /= np.linalg.norm(axis)
        for d in np.arange(0.006, full + 0.0125, 0.001):
            if placement.footprint_contains(np.array([knob + d * axis, knob - d * axis]), tol=0.012).any():
                return max(0.0, d - 0.012)
        return full

    def _release(self, quat):
        """Open the gripper and lift away; beside the obstacle, open only as far as it allows
        (the gripper holds a partial opening with command 0) and lift before opening fully."""
        allowed = self.release_half_width()
        if allowed >= 0.04:
            yield from self._hold(-1.0, 10, quat)
            here = self.task.eef_pose().position
            yield from self._reach(here + [0, 0, 0.06], quat, -1.0, limit=40)
            return
        for _ in range(10):
            if self.task.gripper_width() >= min(self.RELEASE_WIDTH_M, 2 * allowed):
                break
            yield from self._hold(-1.0, 1, quat)
        yield from self._hold(0.0, 4, quat)
        here = self.task.eef_pose().position
        yield from self._reach(here + [0, 0, 0.06], quat, 0.0, limit=40)

    def actions(self) -> Iterator[tuple[np.ndarray, str]]:
        """Yield (intended action, segment) until the demonstration is done.

        Each action is computed from the state left by the previous one, so the caller
        must step the task with it (noisy or not) before asking for the next.
        """
        for segment, gen in (("reset", self._segment_reset()), ("skill", self._segment_skill())):
            for action in gen:
                if self.steps >= self.config.max_steps:
                    return
                self.steps += 1
                yield action, segment
