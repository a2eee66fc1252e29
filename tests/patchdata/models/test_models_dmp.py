"""DMP: reproduces its demonstration, goal scaling, amplitude scale, short axes, save/load.

scikit-learn's estimator checks do not apply: fit takes one trajectory whose axes must match
``amplitude_scale`` (the checks feed random 2-D data of any width) and there is no
predict or transform, only rollout.
"""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.models import DMP

DT = 0.05
START = np.array([0.50, -0.20, 0.85])
GOAL = np.array([0.62, 0.10, 0.82])


def demo(start=START, goal=GOAL, hump=0.08, T=120) -> np.ndarray:
    """A transport over an obstacle: minimum-jerk in x, y, z plus a z hump."""
    s = np.linspace(0.0, 1.0, T)
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    Y = start + np.outer(mj, goal - start)
    Y[:, 2] += hump * np.sin(np.pi * mj)
    return Y


def test_reproduces_the_demonstration_at_its_own_start_and_goal():
    Y = demo()
    dmp = DMP(amplitude_scale=(1.0, 1.0, 1.0)).fit(Y, dt=DT)
    path = dmp.rollout(Y[0], Y[-1])
    assert path.shape == Y.shape
    assert np.array_equal(path[0], Y[0])
    assert np.abs(path - Y).max() < 1e-3  # metres
    assert dmp.weights_.shape == (3, dmp.n_basis)
    assert dmp.goal_scaled_.all()


def test_moved_goal_scales_the_shape_per_axis():
    Y = demo()
    dmp = DMP(amplitude_scale=(1.0, 1.0, 1.0)).fit(Y, dt=DT)
    new_start = START + [0.03, 0.02, 0.0]
    new_goal = GOAL + [0.10, -0.05, 0.03]
    path = dmp.rollout(new_start, new_goal, n_steps=160)
    assert np.abs(path[-1] - new_goal).max() < 1e-3
    # the demonstration, affinely scaled per axis by (g - y0) / (g_demo - y0_demo)
    ratio = (new_goal - new_start) / (GOAL - START)
    scaled = new_start + ratio * (Y - START)
    assert np.abs(path[: len(Y)] - scaled).max() < 1e-3 * max(1.0, np.abs(ratio).max())
    # exactly (to rounding) the scaled reproduction: the forcing term is linear in g - y0
    repro = dmp.rollout(START, GOAL, n_steps=160)
    assert np.allclose(path, new_start + ratio * (repro - START), atol=1e-12)


def test_amplitude_scale_halves_the_z_shape_and_keeps_the_goal():
    Y = demo()
    full = DMP(amplitude_scale=(1.0, 1.0, 1.0)).fit(Y, dt=DT)
    half = DMP().fit(Y, dt=DT)  # the paper's (1, 1, 0.5)
    goal_only = DMP(amplitude_scale=(0.0, 0.0, 0.0)).fit(Y, dt=DT)
    a, b, c = (m.rollout(START, GOAL, n_steps=200) for m in (full, half, goal_only))
    assert np.allclose(b[:, :2], a[:, :2])
    assert np.allclose(b[:, 2] - c[:, 2], 0.5 * (a[:, 2] - c[:, 2]), atol=1e-12)
    assert abs(b[-1, 2] - GOAL[2]) < 1e-3
    assert b[:, 2].max() < a[:, 2].max() - 0.02  # the hump is visibly lower


def test_axis_without_displacement_keeps_its_shape_in_metres():
    goal = GOAL.copy()
    goal[2] = START[2]  # z starts and ends at the same height: cannot be goal-scaled
    Y = demo(goal=goal)
    dmp = DMP(amplitude_scale=(1.0, 1.0, 1.0)).fit(Y, dt=DT)
    assert list(dmp.goal_scaled_) == [True, True, False]
    assert np.abs(dmp.rollout(Y[0], Y[-1]) - Y).max() < 1e-3
    raised = goal + [0.0, 0.0, 0.02]
    path = dmp.rollout(START, raised, n_steps=200)
    assert abs(path[-1, 2] - raised[2]) < 1e-3
    hump = path[:, 2].max() - max(START[2], raised[2])
    assert 0.06 < hump < 0.09, "the 8 cm hump stays about 8 cm, not blown up by a tiny displacement"


def test_bad_input():
    with pytest.raises(ValueError, match="amplitude_scale"):
        DMP(amplitude_scale=(1.0, 1.0)).fit(demo(), dt=DT)
    with pytest.raises(ValueError, match="shape"):
        DMP().fit(np.zeros(10), dt=DT)


def test_save_load_identical(tmp_path):
    dmp = DMP().fit(demo(), dt=DT)
    dmp.save(tmp_path / "dmp")
    back = DMP.load(tmp_path / "dmp")
    assert back.get_params() == dmp.get_params()
    goal = GOAL + [0.05, 0.05, 0.0]
    assert np.array_equal(back.rollout(START, goal), dmp.rollout(START, goal))
