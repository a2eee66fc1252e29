"""DART-style noise injection (Laskey et al. 2017; the paper's section IV-D).

Each action the expert gives -- a commanded translation -- is executed with independent
uniform noise in [-beta, +beta] on that translation; the expert's intended action is kept as
the training label, and the expert, being closed-loop, corrects the disturbance on the next
step. A hold (zero commanded translation: the operator is not moving the hand, e.g. while
the gripper closes) is executed as given: the paper adds the noise to the operator's
actions, and noise on idle steps would accumulate in the setpoint and drift the hand (or
shove a piece being grasped into a neighbouring obstacle).

Usage::

    noise = DartNoise(beta=0.005, rng=np.random.default_rng(0))
    executed = noise.apply(intended)
    executed = noise.apply(intended, beta=0.0005)   # a bound of its own for this action

A controller may scale the bound to the size of each action (a person's fine key step,
:mod:`patchdata.experts.teleop`); the random stream is drawn the same way either way.
"""

from __future__ import annotations

import numpy as np

HOLD_EPS_M = 1e-9
"""A commanded translation at most this long (every axis) is a hold."""


class DartNoise:
    """Uniform noise in [-beta, beta] on the translation part (dx, dy, dz) of an action."""

    def __init__(self, beta: float, rng: np.random.Generator) -> None:
        if beta < 0:
            raise ValueError(f"DART noise beta must be >= 0 metres, got {beta}")
        self.beta = float(beta)
        self.rng = rng

    def apply(self, action: np.ndarray, beta: float | None = None) -> np.ndarray:
        """The executed action: ``action`` with noise on its translation (none on a hold).

        ``beta`` replaces :attr:`beta` for this action (a controller's own bound for it).
        """
        beta = self.beta if beta is None else float(beta)
        executed = np.array(action, dtype=float, copy=True)
        if beta > 0 and np.any(np.abs(executed[:3]) > HOLD_EPS_M):
            executed[:3] += self.rng.uniform(-beta, beta, 3)
        return executed
