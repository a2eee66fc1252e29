"""Geometry of the knob-puzzle board and its pieces (pure data, no simulator).

The board is a 4 x 2 grid of cells on the table. Three cells hold real slots, one for
each manipulated shape (rectangle, circle, square); the other five hold the rest of the
puzzle's pieces, seated flush, so they are flat board surface. Both the true simulation
and the planner's approximate model are built from these numbers.

All lengths are metres, in the board frame: x points away from the robot, y to its left,
z up, origin at the board's centre on the table surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from patchdata.tasks.registry import TrialObjects

CELL_PITCH = 0.13
"""Distance between neighbouring cell centres, both directions."""

GRID_ROWS = 2
GRID_COLS = 4
BASE_THICKNESS = 0.008
"""The board's solid bottom plate; the slot floors are its top."""

SLOT_DEPTH = 0.012
"""Depth of a slot, equal to a piece's thickness: a seated piece is flush."""

BOARD_HEIGHT = BASE_THICKNESS + SLOT_DEPTH
BOARD_MARGIN = 0.01
BOARD_HALF_X = GRID_ROWS * CELL_PITCH / 2 + BOARD_MARGIN
BOARD_HALF_Y = GRID_COLS * CELL_PITCH / 2 + BOARD_MARGIN

PIECE_THICKNESS = SLOT_DEPTH
KNOB_RADIUS = 0.006
KNOB_HEIGHT = 0.025
CLEARANCE = 0.002
"""Gap between a piece and its slot wall on each side (4 mm in all across the slot)."""

OBSTACLE_SIZE = (0.07, 0.08, 0.04)
"""Full size of the paper's 7 x 8 x 4 cm obstacle as placed: lying flat, 7 cm along the
path from start to goal, 8 cm across it, 4 cm tall."""

CELL_NAMES: tuple[str, ...] = (
    "rectangle",
    "oval",
    "circle",
    "triangle",
    "square",
    "heart",
    "star",
    "hexagon",
)
"""Cells in row-major order: row 0 is nearer the robot, column 0 on its right (-y)."""

SHAPES: tuple[str, ...] = ("rectangle", "circle", "square")
"""The manipulated shapes; each has the slot of the same name."""


@dataclass(frozen=True)
class ShapeSpec:
    """Footprint of a piece: a box (half sizes) or a disc (radius)."""

    name: str
    kind: str  # "box" or "disc"
    half_x: float
    half_y: float

    @property
    def radius(self) -> float:
        """Disc radius (for a box: half of its smaller side)."""
        return min(self.half_x, self.half_y)

    @property
    def yaw_period(self) -> float:
        """Turn (radians) that maps the footprint onto itself: pi for a box, pi/2 for a square
        box, 0 for a disc (every turn)."""
        if self.kind == "disc":
            return 0.0
        return math.pi / 2 if math.isclose(self.half_x, self.half_y) else math.pi

    def grown(self, margin: float) -> "ShapeSpec":
        """The footprint enlarged by ``margin`` on every side (the slot of a piece)."""
        return ShapeSpec(self.name, self.kind, self.half_x + margin, self.half_y + margin)

    def contains(self, local_xy: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Which points (in the shape's own frame) lie inside the footprint."""
        p = np.atleast_2d(local_xy)
        if self.kind == "disc":
            return np.hypot(p[:, 0], p[:, 1]) <= self.half_x + tol
        return (np.abs(p[:, 0]) <= self.half_x + tol) & (np.abs(p[:, 1]) <= self.half_y + tol)

    def extent_along(self, direction: np.ndarray, yaw: float = 0.0) -> float:
        """Half extent of the footprint (rotated by ``yaw``) along a unit direction."""
        if self.kind == "disc":
            return self.half_x
        c, s = math.cos(yaw), math.sin(yaw)
        ux = direction[0] * c + direction[1] * s
        uy = -direction[0] * s + direction[1] * c
        return abs(ux) * self.half_x + abs(uy) * self.half_y

    def sample_points(self, n: int = 9) -> np.ndarray:
        """An ``n`` x ``n`` grid of points covering the footprint, in its frame (z = 0)."""
        u = np.linspace(-1.0, 1.0, n)
        gx, gy = np.meshgrid(u * self.half_x, u * self.half_y)
        pts = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
        return pts[self.contains(pts[:, :2], tol=1e-9)]


PIECES: dict[str, ShapeSpec] = {
    "rectangle": ShapeSpec("rectangle", "box", 0.0125, 0.025),
    "circle": ShapeSpec("circle", "disc", 0.02, 0.02),
    "square": ShapeSpec("square", "box", 0.0175, 0.0175),
}

SLOTS: dict[str, ShapeSpec] = {name: spec.grown(CLEARANCE) for name, spec in PIECES.items()}


def cell_center(cell: str | int) -> np.ndarray:
    """Centre (x, y) of a cell in the board frame."""
    index = CELL_NAMES.index(cell) if isinstance(cell, str) else int(cell)
    row, col = divmod(index, GRID_COLS)
    x = (row - (GRID_ROWS - 1) / 2) * CELL_PITCH
    y = (col - (GRID_COLS - 1) / 2) * CELL_PITCH
    return np.array([x, y])


@dataclass(frozen=True)
class Trial:
    """One shape-insertion trial: a piece, the cell it starts on and its goal slot."""

    index: int
    shape: str
    start_cell: str

    @property
    def goal_cell(self) -> str:
        """The goal slot carries the shape's name."""
        return self.shape


def trials() -> list[Trial]:
    """The 21 trials: each shape from each of the 7 cells that are not its goal."""
    out: list[Trial] = []
    for shape in SHAPES:
        for cell in CELL_NAMES:
            if cell != shape:
                out.append(Trial(len(out), shape, cell))
    return out


@dataclass(frozen=True)
class ObstaclePlacement:
    """Where the obstacle stands for a trial, in the board frame."""

    center_xy: tuple[float, float]
    yaw: float
    size: tuple[float, float, float] = OBSTACLE_SIZE

    def footprint_contains(self, xy: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Which board-frame points lie in the obstacle's footprint."""
        p = np.atleast_2d(xy) - np.array(self.center_xy)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        lx = p[:, 0] * c + p[:, 1] * s
        ly = -p[:, 0] * s + p[:, 1] * c
        return (np.abs(lx) <= self.size[0] / 2 + tol) & (np.abs(ly) <= self.size[1] / 2 + tol)


def obstacle_placement(trial: Trial) -> ObstaclePlacement:
    """Stand the obstacle across the straight path from the start cell to the goal slot.

    Its 7 cm side lies along the path and it is centred in the free gap between the edge of
    the piece at its start and the edge of the goal slot, so it blocks every straight line
    from start to goal and covers neither the goal nor the piece.
    """
    start = cell_center(trial.start_cell)
    goal = cell_center(trial.goal_cell)
    delta = goal - start
    direction = delta / np.linalg.norm(delta)
    start_edge = PIECES[trial.shape].extent_along(direction)
    goal_edge = SLOTS[trial.shape].extent_along(direction)
    gap_from = start_edge
    gap_to = np.linalg.norm(delta) - goal_edge
    mid = start + direction * (gap_from + gap_to) / 2
    yaw = math.atan2(direction[1], direction[0])
    return ObstaclePlacement((float(mid[0]), float(mid[1])), float(yaw))


def trial_objects(trial: int) -> TrialObjects:
    """The perceived objects of ``trial``: its goal slot, and the piece it carries with the turn
    that maps the piece onto itself."""
    shape = trials()[trial].shape
    return TrialObjects(f"slot/{shape}", (f"piece/{shape}", PIECES[shape].yaw_period))
