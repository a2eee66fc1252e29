"""DART-style noise injection (Laskey et al. 2017; the paper's section IV-D).

Each executed expert action gets independent uniform noise in [-beta, +beta] on its
translation; the expert's intended action is kept as the training label, and the expert,
being closed-loop, corrects the disturbance on the next step.

Usage::

    noise = DartNoise(beta=0.005, rng=np.random.default_rng(0))
    executed = noise.apply(intended)
"""

from __future__ import annotations

import numpy as np


class DartNoise:
    """Uniform noise in [-beta, beta] on the translation part (dx, dy, dz) of an action."""

    def __init__(self, beta: float, rng: np.random.Generator) -> None:
        if beta < 0:
            raise ValueError(f"DART noise beta must be >= 0 metres, got {beta}")
        self.beta = float(beta)
        self.rng = rng

    def apply(self, action: np.ndarray) -> np.ndarray:
        """The executed action: ``action`` with noise on its first three entries."""
        executed = np.array(action, dtype=float, copy=True)
        if self.beta > 0:
            executed[:3] += self.rng.uniform(-self.beta, self.beta, 3)
        return executed
