"""The DMP baseline (paper V-A): one goal-scaled dynamic movement primitive per Cartesian axis.

The paper uses Kroemer et al. (2016, section IV-A)'s DMP, whose attractor is the *start*
``y0`` and whose forcing term, multiplied by object features, carries both the shape and the
goal. With the goal offset ``phi = g - y0`` as the feature (the paper's "goal state parameter
that scales the DMP trajectory towards the goal"), per axis::

    tau^2 y'' = alpha_z (beta_z (y0 - y) - tau y')
                + alpha_z beta_z ( s * sum_k psi_k(x) w_k x / sum_k psi_k(x)  +  phi * psi_0(x) )
    tau x'    = -alpha_x x,   x(0) = 1
    psi_k(x)  = exp(-h_k (x - c_k)^2),   psi_0(x) = 1 - x
    s         = amplitude_scale * phi        (goal-scaled axis)

``psi_0`` rises from 0 to 1 as the phase decays, so the system settles at ``y0 + phi = g``;
the ``K`` Gaussian basis functions (centres spaced evenly in time) carry the shape.
Because the forcing term is linear in ``phi``, the trajectory's offset from its start is
linear in the goal offset: with ``amplitude_scale = 1`` a rollout to a moved goal is the
demonstration scaled per axis by ``(g - y0) / (g_demo - y0_demo)`` — the goal-scaled
formulation. (movement-primitives 0.9 leaves the forcing term unscaled on purpose, and
pydmps fits by locally weighted regression rather than ridge regression; neither does what
the paper does, hence this numpy implementation.)

Decisions:

- **Weights by ridge regression** (the paper's): the demonstration's forcing target, from
  finite-difference velocity and acceleration (``numpy.gradient``), minus the goal term,
  regressed on the normalised basis with penalty ``ridge``. The goal weight is fixed at 1 so
  that every rollout converges to its goal.
- **Amplitude scale** per axis multiplies the *shape* part of the forcing term at rollout
  (the paper scales the z trajectory by 0.5 because a short z displacement makes the shape
  sensitive to the goal). The goal part is not scaled, so the DMP still ends at the goal;
  with ``amplitude_scale < 1`` it does not reproduce the demonstration's shape on that axis,
  even at the demonstration's own goal (the z hump is half as high with the default 0.5).
- **Short displacements.** An axis whose demonstrated displacement ``|g_demo - y0_demo|``
  is below ``min_displacement`` (metres) cannot be goal-scaled (dividing by a tiny
  displacement would blow the shape up); it keeps its shape in absolute units
  (``s = amplitude_scale``) and only its goal moves. ``goal_scaled_`` says which axes are.
- Rollouts integrate with semi-implicit Euler, ``substeps`` per control period ``dt``,
  starting at rest.

Usage::

    from patchdata.models import DMP
    dmp = DMP().fit(demo_positions, dt=0.05)           # (T, 3) end-effector positions
    path = dmp.rollout(start, new_goal)                 # (T, 3), path[0] == start
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.utils.validation import check_is_fitted

from patchdata.models.io import load_arrays, read_params, save_arrays, write_params

WEIGHTS_FILE = "dmp.npz"


class DMP(BaseEstimator):
    """Goal-scaled DMP, one per trajectory axis, weights by ridge regression."""

    def __init__(
        self,
        n_basis: int = 25,
        alpha_z: float = 25.0,
        beta_z: float = 6.25,
        alpha_x: float = 4.6,
        ridge: float = 1e-6,
        amplitude_scale: tuple[float, ...] = (1.0, 1.0, 0.5),
        dt: float = 0.05,
        min_displacement: float = 0.01,
        substeps: int = 10,
    ) -> None:
        self.n_basis = n_basis
        self.alpha_z = alpha_z
        self.beta_z = beta_z
        self.alpha_x = alpha_x
        self.ridge = ridge
        self.amplitude_scale = amplitude_scale
        self.dt = dt
        self.min_displacement = min_displacement
        self.substeps = substeps

    # -- basis ---------------------------------------------------------------------------
    def _phase(self, t: np.ndarray) -> np.ndarray:
        return np.exp(-self.alpha_x * np.asarray(t, dtype=float) / self.tau_)

    def _shape_basis(self, x: np.ndarray) -> np.ndarray:
        """Normalised, phase-weighted basis ``x psi_k(x) / sum_k psi_k(x)``, shape (len(x), K)."""
        psi = np.exp(-self.widths_ * (np.asarray(x)[:, None] - self.centers_) ** 2)
        return x[:, None] * psi / np.maximum(psi.sum(axis=1, keepdims=True), 1e-300)

    def _make_basis(self) -> None:
        self.centers_ = np.exp(-self.alpha_x * np.linspace(0.0, 1.0, self.n_basis))
        gaps = np.abs(np.diff(self.centers_))
        gaps = np.append(gaps, gaps[-1])
        self.widths_ = 1.0 / gaps**2

    def _amplitudes(self, n_axes: int) -> np.ndarray:
        amp = np.asarray(self.amplitude_scale, dtype=float).reshape(-1)
        if amp.size != n_axes:
            raise ValueError(f"amplitude_scale has {amp.size} values, the trajectory has {n_axes} axes")
        return amp

    # -- fitting -------------------------------------------------------------------------
    def fit(self, trajectory: np.ndarray, y: None = None, dt: float | None = None) -> "DMP":
        """Fit the weights to one demonstration ``trajectory (T, n_axes)`` sampled every ``dt`` s."""
        Y = np.asarray(trajectory, dtype=float)
        if Y.ndim != 2 or Y.shape[0] < 3:
            raise ValueError(f"trajectory must have shape (T >= 3, n_axes), got {Y.shape}")
        if not np.isfinite(Y).all():
            raise ValueError("trajectory contains NaN or inf")
        if self.n_basis < 2:
            raise ValueError(f"n_basis must be >= 2, got {self.n_basis}")
        self._amplitudes(Y.shape[1])
        step = float(self.dt if dt is None else dt)
        if step <= 0:
            raise ValueError(f"dt must be > 0, got {step}")
        T = Y.shape[0]
        self.dt_ = step
        self.n_steps_ = T
        self.tau_ = (T - 1) * step
        self._make_basis()
        vel = np.gradient(Y, step, axis=0, edge_order=2)
        acc = np.gradient(vel, step, axis=0, edge_order=2)
        y0, goal = Y[0], Y[-1]
        phi = goal - y0
        self.goal_scaled_ = np.abs(phi) >= self.min_displacement
        s_demo = np.where(self.goal_scaled_, phi, 1.0)
        # the point the critically damped system tracks: y + (tau^2 y'' + alpha_z tau y') / (alpha_z beta_z)
        tracked = Y + (self.tau_**2 * acc + self.alpha_z * self.tau_ * vel) / (self.alpha_z * self.beta_z)
        x = self._phase(np.arange(T) * step)
        target = (tracked - y0 - np.outer(1.0 - x, phi)) / s_demo
        A = self._shape_basis(x)
        gram = A.T @ A + self.ridge * np.eye(self.n_basis)
        self.weights_ = np.linalg.solve(gram, A.T @ target).T
        self.y0_ = y0
        self.goal_ = goal
        self.n_features_in_ = Y.shape[1]
        return self

    # -- rollout -------------------------------------------------------------------------
    def rollout(self, y0: np.ndarray, goal: np.ndarray, n_steps: int | None = None) -> np.ndarray:
        """Positions ``(n_steps, n_axes)`` from ``y0`` (at rest) toward ``goal``, every ``dt_`` s.

        ``n_steps`` defaults to the demonstration's length; a longer rollout keeps settling
        at the goal.
        """
        check_is_fitted(self)
        start = np.asarray(y0, dtype=float).reshape(-1)
        end = np.asarray(goal, dtype=float).reshape(-1)
        if start.size != self.n_features_in_ or end.size != self.n_features_in_:
            raise ValueError(f"y0 and goal need {self.n_features_in_} values, got {start.size} and {end.size}")
        steps = self.n_steps_ if n_steps is None else int(n_steps)
        if steps < 1:
            raise ValueError(f"n_steps must be >= 1, got {steps}")
        phi = end - start
        s = self._amplitudes(self.n_features_in_) * np.where(self.goal_scaled_, phi, 1.0)
        h = self.dt_ / self.substeps
        k = self.alpha_z * self.beta_z
        tau = self.tau_
        # the tracked point depends on the phase only: compute it for every substep at once
        x = self._phase(np.arange((steps - 1) * self.substeps) * h)
        tracked = start + np.outer(1.0 - x, phi) + s * (self._shape_basis(x) @ self.weights_.T)
        y = start.copy()
        v = np.zeros_like(y)
        out = np.empty((steps, y.size))
        out[0] = y
        for j, point in enumerate(tracked):
            v = v + h * (k * (point - y) - self.alpha_z * tau * v) / tau**2
            y = y + h * v
            if (j + 1) % self.substeps == 0:
                out[(j + 1) // self.substeps] = y
        return out

    # -- persistence ---------------------------------------------------------------------
    def save(self, directory: Path) -> None:
        """Write ``params.json`` and the weights (``dmp.npz``) to ``directory``."""
        check_is_fitted(self)
        directory = Path(directory)
        write_params(directory, self, {"dt_": self.dt_, "n_steps_": self.n_steps_, "tau_": self.tau_, "n_features_in_": self.n_features_in_})
        save_arrays(
            directory / WEIGHTS_FILE,
            weights=self.weights_,
            y0=self.y0_,
            goal=self.goal_,
            goal_scaled=self.goal_scaled_,
            centers=self.centers_,
            widths=self.widths_,
        )

    @classmethod
    def load(cls, directory: Path) -> "DMP":
        """Load a DMP written by :meth:`save`."""
        params, fitted = read_params(directory, cls)
        model = cls(**params)
        arrays = load_arrays(Path(directory) / WEIGHTS_FILE)
        model.weights_ = arrays["weights"]
        model.y0_ = arrays["y0"]
        model.goal_ = arrays["goal"]
        model.goal_scaled_ = arrays["goal_scaled"]
        model.centers_ = arrays["centers"]
        model.widths_ = arrays["widths"]
        model.dt_ = float(fitted["dt_"])
        model.n_steps_ = int(fitted["n_steps_"])
        model.tau_ = float(fitted["tau_"])
        model.n_features_in_ = int(fitted["n_features_in_"])
        return model
