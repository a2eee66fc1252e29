"""The skill's initiation set I_SKILL (paper IV-E): a Gaussian N(mean, Sigma) of its start states.

Fit on the first skill-phase state of each demonstration (one row per demonstration);
membership is the squared Mahalanobis distance against the chi-square bound
``chi2.ppf(chi2_quantile, df=n_features)``; :meth:`InitiationSet.sample` draws new start
states for the planner's goal.

Decisions:

- **Shrinkage.** A handful of demonstrations cannot estimate a full covariance. The rows are
  standardised per column (mean, standard deviation), the correlation-scale covariance is
  shrunk (Ledoit-Wolf by default; ``"oas"``, ``"none"`` or a fixed intensity in [0, 1] also
  work), and the result is scaled back. Shrinking in standardised units keeps the shrinkage
  target meaningful when columns have different units (metres, radians, 0/1 contact).
- **Variance floor.** Every column's variance is at least ``min_std**2`` (in the column's own
  units; a float for all columns or one value per column). A constant column — contact is 1
  at every skill start — therefore gets variance ``min_std**2`` instead of making Sigma
  singular: states that differ from the constant by many ``min_std`` are outside the set, and
  samples keep the constant up to ``min_std`` noise. Sigma is always positive definite.
- **One demonstration.** With a single row there is no spread to estimate: the mean is that
  row and Sigma is the floor, ``diag(min_std**2)``. Pass a ``min_std`` per column that says
  how far from that one start state the skill is still expected to work.
- **Quaternions.** q and -q are the same rotation. If ``quaternion_columns`` names the four
  columns of a quaternion, each row's quaternion is flipped to the hemisphere of a reference
  (the principal eigenvector of the fitted quaternions' scatter matrix, i.e. their average
  rotation) before fitting and before every query; sampled quaternions are renormalised.
- **Support.** A Gaussian spans the gap between starts demonstrated on two sides of the slot,
  where no demonstration began. With ``support_radius`` the fitted start states are kept and
  :meth:`InitiationSet.covered` tells whether a state's first three columns (its position) lie
  within that distance of one of them: the skill should start only where it was shown to
  (:meth:`InitiationSet.sample_covered`).

Usage::

    from patchdata.models import InitiationSet
    iset = InitiationSet(min_std=[0.005, 0.005, 0.005, 0.05, 0.05, 0.05, 1e-3]).fit(starts)
    iset.contains(state[None, :])        # array([ True])
    goal = iset.sample(1, rng)[0]
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.stats import chi2
from sklearn.base import BaseEstimator
from sklearn.covariance import OAS, LedoitWolf, ShrunkCovariance, empirical_covariance
from sklearn.utils.validation import check_is_fitted, validate_data

from patchdata.models.io import load_arrays, read_params, save_arrays, write_params

WEIGHTS_FILE = "initiation.npz"


class InitiationSet(BaseEstimator):
    """Gaussian initiation set with shrinkage, a variance floor and quaternion sign handling."""

    def __init__(
        self,
        shrinkage: str | float = "ledoit-wolf",
        chi2_quantile: float = 0.99,
        min_std: float | tuple[float, ...] = 1e-3,
        quaternion_columns: tuple[int, int, int, int] | None = None,
        random_state: int | None = 0,
        support_radius: float | None = None,
    ) -> None:
        self.support_radius = support_radius
        self.shrinkage = shrinkage
        self.chi2_quantile = chi2_quantile
        self.min_std = min_std
        self.quaternion_columns = quaternion_columns
        self.random_state = random_state

    # -- fitting -------------------------------------------------------------------------
    def _floor(self, n_features: int) -> np.ndarray:
        floor = np.asarray(self.min_std, dtype=float)
        if floor.ndim == 0:
            floor = np.full(n_features, float(floor))
        if floor.shape != (n_features,):
            raise ValueError(f"min_std has {floor.size} values, X has {n_features} columns")
        if not np.all(floor > 0):
            raise ValueError(f"min_std must be > 0 in every column, got {floor.tolist()}")
        return floor

    def _quat_index(self, n_features: int) -> np.ndarray | None:
        if self.quaternion_columns is None:
            return None
        idx = np.asarray(self.quaternion_columns, dtype=int)
        if idx.shape != (4,) or len(set(idx.tolist())) != 4 or idx.min() < 0 or idx.max() >= n_features:
            raise ValueError(f"quaternion_columns must be 4 distinct column indices below {n_features}, got {self.quaternion_columns}")
        return idx

    def _canonical(self, X: np.ndarray) -> np.ndarray:
        """``X`` with each quaternion on the reference's hemisphere (a copy)."""
        idx = self._quat_index(X.shape[1])
        if idx is None:
            return X
        X = X.copy()
        flip = X[:, idx] @ self.quaternion_reference_ < 0
        X[np.ix_(flip, idx)] *= -1.0
        return X

    def _shrunk_correlation(self, Z: np.ndarray) -> tuple[np.ndarray, float]:
        if self.shrinkage == "ledoit-wolf":
            est = LedoitWolf(assume_centered=True).fit(Z)
            return est.covariance_, float(est.shrinkage_)
        if self.shrinkage == "oas":
            est = OAS(assume_centered=True).fit(Z)
            return est.covariance_, float(est.shrinkage_)
        if self.shrinkage == "none":
            return empirical_covariance(Z, assume_centered=True), 0.0
        if isinstance(self.shrinkage, (int, float)) and not isinstance(self.shrinkage, bool) and 0.0 <= self.shrinkage <= 1.0:
            est = ShrunkCovariance(shrinkage=float(self.shrinkage), assume_centered=True).fit(Z)
            return est.covariance_, float(self.shrinkage)
        raise ValueError(f"shrinkage must be 'ledoit-wolf', 'oas', 'none' or a number in [0, 1], got {self.shrinkage!r}")

    def fit(self, X: np.ndarray, y: None = None) -> "InitiationSet":
        """Fit N(mean, Sigma) to start states ``X (n_demos, n_features)``; ``y`` is ignored."""
        if not 0.0 < self.chi2_quantile < 1.0:
            raise ValueError(f"chi2_quantile must be in (0, 1), got {self.chi2_quantile}")
        X = validate_data(self, X, dtype=np.float64, ensure_min_samples=1)
        n, d = X.shape
        floor = self._floor(d)
        idx = self._quat_index(d)
        if idx is not None:
            q = X[:, idx] / np.linalg.norm(X[:, idx], axis=1, keepdims=True)
            ref = np.linalg.eigh(q.T @ q)[1][:, -1]
            self.quaternion_reference_ = ref * np.sign(ref[np.argmax(np.abs(ref))])
            X = self._canonical(X)
        mean = X.mean(axis=0)
        std = X.std(axis=0)
        scale = np.maximum(std, floor)
        if n == 1:
            corr, shrink = np.zeros((d, d)), 1.0
        else:
            corr, shrink = self._shrunk_correlation((X - mean) / scale)
        cov = corr * np.outer(scale, scale)
        cov[np.diag_indices(d)] = np.maximum(np.diag(cov), floor**2)
        cov = 0.5 * (cov + cov.T)
        self.mean_ = mean
        self.covariance_ = cov
        self.precision_ = np.linalg.inv(cov)
        self.shrinkage_ = shrink
        self.constant_columns_ = std < floor
        self.threshold_ = float(chi2.ppf(self.chi2_quantile, df=d))
        self.n_samples_fit_ = n
        self.support_ = np.array(X[:, :3], dtype=float)
        return self

    # -- queries -------------------------------------------------------------------------
    def mahalanobis(self, X: np.ndarray) -> np.ndarray:
        """Squared Mahalanobis distance of each row of ``X`` to the mean."""
        check_is_fitted(self)
        X = self._canonical(validate_data(self, X, dtype=np.float64, reset=False))
        diff = X - self.mean_
        return np.einsum("ij,jk,ik->i", diff, self.precision_, diff)

    def contains(self, X: np.ndarray) -> np.ndarray:
        """Whether each row of ``X`` lies inside the chi-square bound (bool array)."""
        return self.mahalanobis(X) <= self.threshold_

    def covered(self, X: np.ndarray) -> np.ndarray:
        """Whether each row's position (first three columns) lies within ``support_radius`` of a
        demonstrated start (all True without a radius, or for a set saved without its starts)."""
        check_is_fitted(self)
        X = np.atleast_2d(np.asarray(X, dtype=float))
        support = getattr(self, "support_", None)
        if self.support_radius is None or support is None or not len(support):
            return np.ones(len(X), dtype=bool)
        return self.support_distance(X) <= self.support_radius

    def support_distance(self, X: np.ndarray) -> np.ndarray:
        """Distance of each row's position (first three columns) to the nearest demonstrated
        start's, in the columns' units (NaN for a set saved without its starts)."""
        check_is_fitted(self)
        X = np.atleast_2d(np.asarray(X, dtype=float))
        support = getattr(self, "support_", None)
        if support is None or not len(support):
            return np.full(len(X), np.nan)
        return np.linalg.norm(X[:, None, :3] - support[None, :, :3], axis=2).min(axis=1)

    def sample_covered(self, rng: np.random.Generator, tries: int = 200) -> np.ndarray:
        """One start state from N(mean, Sigma) that :meth:`covered` accepts; after ``tries``
        draws without one, the nearest-to-the-mean demonstrated start's position with a drawn
        orientation and contact."""
        draws = self.sample(tries, rng)
        ok = np.flatnonzero(self.covered(draws))
        if ok.size:
            return draws[ok[0]]
        out = draws[0].copy()
        support = getattr(self, "support_", None)
        if support is not None and len(support):
            out[:3] = support[np.argmin(np.linalg.norm(support - self.mean_[:3], axis=1))]
        return out

    def sample(self, n: int, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """``n`` start states drawn from N(mean, Sigma) (quaternion columns renormalised).

        ``rng`` is a numpy Generator or a seed; without one, ``random_state`` seeds a fresh
        generator, so repeated calls return the same states.
        """
        check_is_fitted(self)
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(self.random_state if rng is None else rng)
        chol = np.linalg.cholesky(self.covariance_)
        out = self.mean_ + gen.standard_normal((int(n), self.mean_.size)) @ chol.T
        idx = self._quat_index(self.mean_.size)
        if idx is not None:
            out[:, idx] /= np.linalg.norm(out[:, idx], axis=1, keepdims=True)
        return out

    # -- persistence ---------------------------------------------------------------------
    def save(self, directory: Path) -> None:
        """Write ``params.json`` and the fitted arrays (``initiation.npz``) to ``directory``."""
        check_is_fitted(self)
        directory = Path(directory)
        write_params(directory, self, {"n_features_in_": self.n_features_in_, "n_samples_fit_": self.n_samples_fit_, "shrinkage_": self.shrinkage_})
        arrays = {"mean": self.mean_, "covariance": self.covariance_, "constant_columns": self.constant_columns_}
        if self.quaternion_columns is not None:
            arrays["quaternion_reference"] = self.quaternion_reference_
        if getattr(self, "support_", None) is not None:
            arrays["support"] = self.support_
        save_arrays(directory / WEIGHTS_FILE, **arrays)

    @classmethod
    def load(cls, directory: Path) -> "InitiationSet":
        """Load a model written by :meth:`save`."""
        params, fitted = read_params(directory, cls)
        model = cls(**params)
        arrays = load_arrays(Path(directory) / WEIGHTS_FILE)
        model.mean_ = arrays["mean"]
        model.covariance_ = arrays["covariance"]
        model.precision_ = np.linalg.inv(model.covariance_)
        model.constant_columns_ = arrays["constant_columns"]
        if "quaternion_reference" in arrays:
            model.quaternion_reference_ = arrays["quaternion_reference"]
        if "support" in arrays:
            model.support_ = arrays["support"]
        model.n_features_in_ = int(fitted["n_features_in_"])
        model.n_samples_fit_ = int(fitted["n_samples_fit_"])
        model.shrinkage_ = float(fitted["shrinkage_"])
        model.threshold_ = float(chi2.ppf(model.chi2_quantile, df=model.n_features_in_))
        return model
