"""DART noise: uniform in [-beta, beta] on the translation only."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.experts import DartNoise


def test_noise_is_bounded_uniform_and_only_on_translation():
    noise = DartNoise(0.005, np.random.default_rng(0))
    intended = np.array([0.01, -0.02, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0])
    samples = np.array([noise.apply(intended) for _ in range(5000)])
    diff = samples[:, :3] - intended[:3]
    assert np.abs(diff).max() <= 0.005
    assert np.std(diff[:, 0]) == pytest.approx(0.005 / np.sqrt(3), rel=0.05)
    np.testing.assert_array_equal(samples[:, 3:], np.tile(intended[3:], (5000, 1)))
    assert intended[0] == 0.01, "the intended action is not modified"


def test_zero_beta_is_exact_and_negative_is_rejected():
    a = np.arange(8, dtype=float)
    np.testing.assert_array_equal(DartNoise(0.0, np.random.default_rng(0)).apply(a), a)
    with pytest.raises(ValueError):
        DartNoise(-0.001, np.random.default_rng(0))


def test_a_hold_is_executed_without_noise():
    noise = DartNoise(0.005, np.random.default_rng(0))
    hold = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0])
    for _ in range(100):
        np.testing.assert_array_equal(noise.apply(hold), hold)
    moving = np.array([0.0, 0.0, -0.002, 0.0, 0.0, 0.0, 1.0, 1.0])
    assert not np.array_equal(noise.apply(moving), moving)
