"""Board geometry: the 21 trials and the obstacle's placement rules."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.tasks import board


def test_twenty_one_distinct_trials():
    trials = board.trials()
    assert len(trials) == 21
    assert len({(t.shape, t.start_cell) for t in trials}) == 21
    assert all(t.start_cell != t.goal_cell for t in trials)
    assert {t.shape for t in trials} == set(board.SHAPES)
    assert [t.index for t in trials] == list(range(21))


def test_slots_have_clearance_of_a_few_millimetres():
    for shape, piece in board.PIECES.items():
        slot = board.SLOTS[shape]
        assert slot.half_x - piece.half_x == pytest.approx(board.CLEARANCE)
        assert 0.001 <= board.CLEARANCE <= 0.005


def _segment_hits(placement, a, b, n=200):
    pts = a[None, :] + np.linspace(0, 1, n)[:, None] * (b - a)[None, :]
    return placement.footprint_contains(pts).any()


@pytest.mark.parametrize("trial", board.trials(), ids=lambda t: f"{t.shape}-from-{t.start_cell}")
def test_obstacle_blocks_every_straight_path_and_spares_the_goal(trial):
    placement = board.obstacle_placement(trial)
    start = board.cell_center(trial.start_cell)
    goal = board.cell_center(trial.goal_cell)
    piece_points = board.PIECES[trial.shape].sample_points(7)[:, :2]
    for p in piece_points:
        assert _segment_hits(placement, start + p, goal + p), "a straight path passes the obstacle"
    slot_points = board.SLOTS[trial.shape].sample_points(15)[:, :2] + goal
    assert not placement.footprint_contains(slot_points, tol=0.002).any(), "obstacle covers the goal"
    assert not placement.footprint_contains(piece_points + start, tol=0.002).any(), "obstacle covers the piece"
    assert board.OBSTACLE_SIZE[2] > board.PIECE_THICKNESS + board.KNOB_HEIGHT


def test_cell_centres_form_a_four_by_two_grid():
    centres = np.array([board.cell_center(c) for c in board.CELL_NAMES])
    assert len(np.unique(centres[:, 0].round(6))) == 2
    assert len(np.unique(centres[:, 1].round(6))) == 4
