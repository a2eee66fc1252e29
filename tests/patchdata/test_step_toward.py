"""The one 'a step toward a target, at most so long' (patchdata.geometry)."""

from __future__ import annotations

import numpy as np

from patchdata.geometry import clip_norm, step_toward


def test_a_short_step_is_taken_whole_and_a_long_one_clipped():
    current = np.array([0.1, 0.2, 0.3])
    np.testing.assert_array_equal(step_toward([0.1, 0.2, 0.305], current, 0.01), np.array([0.1, 0.2, 0.305]) - current)
    step = step_toward([0.5, 0.2, 0.3], current, 0.01)
    assert np.isclose(np.linalg.norm(step), 0.01) and step[0] > 0 and step[1] == step[2] == 0


def test_the_clip_is_the_expression_the_controllers_used():
    # byte-identical episodes: the same floating-point operations as the copies it replaces
    rng = np.random.default_rng(0)
    for _ in range(200):
        v = rng.normal(size=3) * rng.uniform(0.0, 0.05)
        n = float(np.linalg.norm(v))
        expected = v if n <= 0.01 else v * (0.01 / n)
        np.testing.assert_array_equal(clip_norm(v, 0.01), expected)
