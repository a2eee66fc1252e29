"""The failure map S~ (paper IV-C): GP regression on the decision rule g(s) in {0, 1}.

The inputs are the states from which plan transitions start (a feature set of
:mod:`patchdata.models.features`), the label is 1 when the transition was unexpected. A
Matern nu=5/2 kernel with one length scale per input dimension (ARD) times a constant
amplitude, plus a noise term; hyper-parameters by L-BFGS-B on the marginal likelihood; a
state is predicted to fail where the posterior mean reaches ``threshold`` (tau = 0.75).

Two back ends, chosen by ``method``:

- ``"exact"`` — scikit-learn's ``GaussianProcessRegressor`` with
  ``ConstantKernel * Matern(length_scale=ones(d), nu=2.5) + WhiteKernel`` and its
  ``fmin_l_bfgs_b`` optimiser: the paper's formulation, O(n^3) (about 4k points is the
  practical limit on two cores).
- ``"sparse"`` — a GPyTorch stochastic variational GP (SVGP): ``n_inducing`` inducing
  points initialised from the data (k-means centres, or a random subset), the same kernel
  (``ScaleKernel(MaternKernel(nu=2.5, ard_num_dims=d))``), trained by minibatch Adam on the
  ELBO with ``num_data`` = the dataset size, in float32; if a Cholesky factorisation fails
  (``NotPSDError``) the fit restarts in float64 (``dtype_`` says which was used).
- ``"auto"`` — exact up to ``exact_max_points`` rows, sparse above.

Inputs are standardised (per-column mean and standard deviation of the training rows,
scale 1 for a constant column) before either back end sees them.

**Likelihood of the sparse GP: Gaussian (default).** The exact GP is a *regression* of the
0/1 labels with zero prior mean and Gaussian noise; its posterior mean is a kernel-weighted
estimate of E[g(s)] = P(unexpected | s) that falls back to 0 (no failure) away from the data,
and tau = 0.75 is a threshold on that estimate. An SVGP with a Gaussian likelihood and a
zero mean is the sparse variational approximation of *the same model* (it becomes the exact
GP as the inducing points cover the data, Titsias 2009), so the sparse mean and the exact
mean estimate the same quantity and tau keeps its meaning across the switch at
``exact_max_points``. A Bernoulli (probit) likelihood would be a different model — a
classifier whose probability reverts to its learned base rate (not 0) away from the data
and is calibrated differently near it — so tau = 0.75 would mean something else; it is
available as ``likelihood="bernoulli"`` for comparison (DESIGN section 11 measured a
Bernoulli SVGP at AUC 0.967 on a 6-D problem) but is not the default.

Outputs: :meth:`FailureMap.predict` gives the posterior mean clipped to [0, 1] and, with
``return_std=True``, the predictive standard deviation of g (including the noise term; for
the Bernoulli likelihood ``sqrt(p (1 - p))``). :meth:`FailureMap.predict_failure` flags the
rows whose mean reaches ``threshold`` — run it over a plan's expected states for Algorithm 2.
:meth:`FailureMap.score` is the ROC AUC of the unclipped mean. The exact GP keeps the
optimiser's ``ConvergenceWarning`` messages in ``optimizer_warnings_`` instead of printing
them (a length scale at its upper bound is ARD switching an irrelevant input off).

Usage::

    from patchdata.models import FailureMap
    fmap = FailureMap().fit(X, y)                 # y: 1 = unexpected transition
    p, std = fmap.predict(X_plan, return_std=True)
    if fmap.predict_failure(X_plan).any(): ...    # replan to the skill
    fmap.save(Path("models/fmap"))
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.base import BaseEstimator
from sklearn.exceptions import ConvergenceWarning

from patchdata.models.specs import FAILURE_THRESHOLD
from sklearn.metrics import roc_auc_score
from sklearn.utils.validation import check_is_fitted, validate_data

from patchdata.models.io import ModelFormatError, load_arrays, load_tensors, read_params, save_arrays, save_tensors, write_params

EXACT_FILE = "exact_gp.npz"
SPARSE_FILE = "sparse_gp.safetensors"
SCALER_FILE = "inputs.npz"
METHODS = ("auto", "exact", "sparse")
LIKELIHOODS = ("gaussian", "bernoulli")
PREDICT_BATCH = 8192


def exact_kernel(n_features: int):
    """``ConstantKernel * Matern(nu=2.5, ARD) + WhiteKernel`` for standardised inputs."""
    from sklearn.gaussian_process.kernels import ConstantKernel, Matern, WhiteKernel

    return ConstantKernel(0.25, (1e-4, 1e2)) * Matern(length_scale=np.ones(n_features), length_scale_bounds=(1e-2, 1e3), nu=2.5) + WhiteKernel(
        0.05, (1e-6, 1e1)
    )


class FailureMap(BaseEstimator):
    """GP regression on g(s) in {0, 1}: exact (scikit-learn) or sparse (GPyTorch SVGP)."""

    def __init__(
        self,
        method: str = "auto",
        threshold: float = FAILURE_THRESHOLD,
        exact_max_points: int = 3000,
        n_inducing: int = 256,
        epochs: int = 2,
        min_steps: int = 200,
        batch_size: int = 4096,
        lr: float = 0.05,
        likelihood: str = "gaussian",
        inducing_init: str = "kmeans",
        n_restarts_optimizer: int = 0,
        progress: bool = True,
        random_state: int | None = 0,
    ) -> None:
        self.method = method
        self.threshold = threshold
        self.exact_max_points = exact_max_points
        self.n_inducing = n_inducing
        self.epochs = epochs
        self.min_steps = min_steps
        self.batch_size = batch_size
        self.lr = lr
        self.likelihood = likelihood
        self.inducing_init = inducing_init
        self.n_restarts_optimizer = n_restarts_optimizer
        self.progress = progress
        self.random_state = random_state

    # -- fitting -------------------------------------------------------------------------
    def _check_params(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        if self.likelihood not in LIKELIHOODS:
            raise ValueError(f"likelihood must be one of {LIKELIHOODS}, got {self.likelihood!r}")
        if self.inducing_init not in ("kmeans", "random"):
            raise ValueError(f"inducing_init must be 'kmeans' or 'random', got {self.inducing_init!r}")
        if not 0.0 <= self.threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {self.threshold}")

    def _standardise(self, X: np.ndarray) -> np.ndarray:
        return (X - self.x_mean_) / self.x_scale_

    def fit(self, X: np.ndarray, y: np.ndarray) -> "FailureMap":
        """Fit to transition-start features ``X (n, d)`` and labels ``y`` (1 = unexpected)."""
        self._check_params()
        X, y = validate_data(self, X, y, y_numeric=True, dtype=np.float64)
        self.x_mean_ = X.mean(axis=0)
        std = X.std(axis=0)
        self.x_scale_ = np.where(std > 0, std, 1.0)
        Xs = self._standardise(X)
        self.method_ = self.method if self.method != "auto" else ("exact" if len(X) <= self.exact_max_points else "sparse")
        self.n_train_ = len(X)
        start = time.perf_counter()
        if self.method_ == "exact":
            self._fit_exact(Xs, y)
        else:
            if self.likelihood == "bernoulli" and not np.isin(y, (0.0, 1.0)).all():
                raise ValueError("likelihood='bernoulli' needs labels in {0, 1}")
            self._fit_sparse(Xs, y)
        self.fit_seconds_ = time.perf_counter() - start
        return self

    def _fit_exact(self, Xs: np.ndarray, y: np.ndarray) -> None:
        from sklearn.gaussian_process import GaussianProcessRegressor

        gp = GaussianProcessRegressor(
            kernel=exact_kernel(Xs.shape[1]),
            optimizer="fmin_l_bfgs_b",
            n_restarts_optimizer=self.n_restarts_optimizer,
            normalize_y=False,
            random_state=self.random_state,
        )
        # an irrelevant input's length scale running to its upper bound is ARD doing its job;
        # keep the optimiser's warnings on the model instead of printing them
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", ConvergenceWarning)
            self.gp_ = gp.fit(Xs, y)
        self.optimizer_warnings_ = [str(w.message) for w in caught if issubclass(w.category, ConvergenceWarning)]
        for w in caught:
            if not issubclass(w.category, ConvergenceWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        self.kernel_ = gp.kernel_
        self.log_marginal_likelihood_ = float(gp.log_marginal_likelihood_value_)
        self.dtype_ = "float64"

    def _inducing_points(self, Xs: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(self.random_state)
        m = min(self.n_inducing, len(Xs))
        if self.inducing_init == "random" or m == len(Xs):
            return Xs[rng.choice(len(Xs), size=m, replace=False)]
        from sklearn.cluster import MiniBatchKMeans

        pool = Xs[rng.choice(len(Xs), size=min(len(Xs), 40 * m), replace=False)]
        km = MiniBatchKMeans(n_clusters=m, n_init=1, random_state=self.random_state, batch_size=max(1024, 2 * m), max_iter=20)
        return km.fit(pool).cluster_centers_

    def _fit_sparse(self, Xs: np.ndarray, y: np.ndarray) -> None:
        import torch
        from linear_operator.utils.errors import NotPSDError

        inducing = self._inducing_points(Xs)
        seed = 0 if self.random_state is None else int(self.random_state)
        # gpytorch draws from torch's global generator (variational initialisation): seed a fork of it
        with torch.random.fork_rng(devices=[]):
            try:
                torch.manual_seed(seed)
                self._train_sparse(Xs, y, inducing, "float32", seed)
            except NotPSDError:
                warnings.warn("FailureMap: float32 Cholesky failed (NotPSDError); refitting in float64", RuntimeWarning, stacklevel=3)
                torch.manual_seed(seed)
                self._train_sparse(Xs, y, inducing, "float64", seed)

    def _train_sparse(self, Xs: np.ndarray, y: np.ndarray, inducing: np.ndarray, dtype: str, seed: int) -> None:
        import gpytorch
        import torch
        from tqdm.auto import tqdm

        from patchdata.models._svgp import sparse_model

        tdtype = getattr(torch, dtype)
        gen = torch.Generator().manual_seed(seed)
        model, lik = sparse_model(torch.as_tensor(inducing, dtype=tdtype), self.likelihood)
        model.covar_module.base_kernel.lengthscale = 1.0
        model.covar_module.outputscale = max(float(np.var(y)), 1e-2)
        if self.likelihood == "gaussian":
            lik.noise = 0.1
        X_t = torch.tensor(Xs, dtype=tdtype)
        y_t = torch.tensor(y, dtype=tdtype)
        n = len(X_t)
        batch = min(self.batch_size, n)
        per_epoch = math.ceil(n / batch)
        n_epochs = max(int(self.epochs), math.ceil(self.min_steps / per_epoch))
        model.train()
        lik.train()
        optimiser = torch.optim.Adam(list(model.parameters()) + list(lik.parameters()), lr=self.lr)
        elbo = gpytorch.mlls.VariationalELBO(lik, model, num_data=n)
        curve = []
        bar = tqdm(total=n_epochs * per_epoch, desc="failure map (SVGP)", unit="step", delay=1.0, disable=not self.progress, leave=False)
        try:
            for _ in range(n_epochs):
                order = torch.randperm(n, generator=gen)
                total = 0.0
                for i in range(per_epoch):
                    idx = order[i * batch : (i + 1) * batch]
                    optimiser.zero_grad()
                    loss = -elbo(model(X_t[idx]), y_t[idx])
                    loss.backward()
                    optimiser.step()
                    total += loss.item() * len(idx)
                    bar.update()
                curve.append(total / n)
        finally:
            bar.close()
        model.eval()
        lik.eval()
        self.svgp_ = model
        self.svgp_likelihood_ = lik
        self.loss_curve_ = curve
        self.n_epochs_ = n_epochs
        self.dtype_ = dtype

    # -- prediction ----------------------------------------------------------------------
    def _predict_raw(self, X: np.ndarray, return_std: bool) -> tuple[np.ndarray, np.ndarray | None]:
        check_is_fitted(self)
        X = validate_data(self, X, reset=False, dtype=np.float64)
        Xs = self._standardise(X)
        if self.method_ == "exact":
            if return_std:
                return self.gp_.predict(Xs, return_std=True)
            return self.gp_.predict(Xs), None
        import gpytorch
        import torch

        tdtype = getattr(torch, self.dtype_)
        means, stds = [], []
        with torch.no_grad(), gpytorch.settings.fast_pred_var():
            for i in range(0, len(Xs), PREDICT_BATCH):
                latent = self.svgp_(torch.as_tensor(Xs[i : i + PREDICT_BATCH], dtype=tdtype))
                if self.likelihood == "gaussian":
                    pred = self.svgp_likelihood_(latent)
                    means.append(pred.mean.double().numpy())
                    stds.append(pred.variance.clamp_min(0).sqrt().double().numpy())
                else:
                    p = torch.distributions.Normal(0.0, 1.0).cdf(latent.mean / torch.sqrt(1.0 + latent.variance))
                    p = p.double().numpy()
                    means.append(p)
                    stds.append(np.sqrt(p * (1.0 - p)))
        mean = np.concatenate(means) if means else np.zeros(0)
        std = np.concatenate(stds) if stds else np.zeros(0)
        return mean, (std if return_std else None)

    def predict(self, X: np.ndarray, return_std: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Posterior mean of g in [0, 1] (and, with ``return_std``, its predictive std)."""
        mean, std = self._predict_raw(X, return_std)
        mean = np.clip(mean, 0.0, 1.0)
        return (mean, std) if return_std else mean

    def predict_failure(self, X: np.ndarray) -> np.ndarray:
        """Whether each row (e.g. each expected state of a plan) is in S~: mean >= threshold."""
        return self._predict_raw(X, False)[0] >= self.threshold

    def score(self, X: np.ndarray, y: np.ndarray) -> float:
        """ROC AUC of the posterior mean against binary labels ``y``."""
        mean = self._predict_raw(X, False)[0]
        labels = np.asarray(y).reshape(-1)
        if len(np.unique(labels)) != 2:
            raise ValueError(f"score (ROC AUC) needs binary labels of both classes, got {np.unique(labels).tolist()}")
        return float(roc_auc_score(labels, mean))

    # -- persistence ---------------------------------------------------------------------
    def save(self, directory: Path) -> None:
        """Write ``params.json``, the input scaling and the GP's weights to ``directory``."""
        check_is_fitted(self)
        directory = Path(directory)
        fitted: dict[str, Any] = {
            "method_": self.method_,
            "dtype_": self.dtype_,
            "n_features_in_": self.n_features_in_,
            "n_train_": self.n_train_,
            "fit_seconds_": self.fit_seconds_,
        }
        directory.mkdir(parents=True, exist_ok=True)
        save_arrays(directory / SCALER_FILE, mean=self.x_mean_, scale=self.x_scale_)
        if self.method_ == "exact":
            fitted["log_marginal_likelihood_"] = self.log_marginal_likelihood_
            fitted["kernel_"] = str(self.kernel_)
            save_arrays(directory / EXACT_FILE, X_train=self.gp_.X_train_, y_train=self.gp_.y_train_, theta=self.kernel_.theta, alpha=self.gp_.alpha_)
        else:
            fitted["loss_curve_"] = self.loss_curve_
            fitted["n_epochs_"] = self.n_epochs_
            fitted["n_inducing_"] = int(self.svgp_.variational_strategy.inducing_points.shape[0])
            tensors = {f"model.{k}": v for k, v in self.svgp_.state_dict().items()}
            tensors.update({f"likelihood.{k}": v for k, v in self.svgp_likelihood_.state_dict().items()})
            save_tensors(directory / SPARSE_FILE, tensors)
        write_params(directory, self, fitted)

    @classmethod
    def load(cls, directory: Path) -> "FailureMap":
        """Load a failure map written by :meth:`save`."""
        params, fitted = read_params(directory, cls)
        model = cls(**params)
        directory = Path(directory)
        scaler = load_arrays(directory / SCALER_FILE)
        model.x_mean_, model.x_scale_ = scaler["mean"], scaler["scale"]
        model.method_ = fitted["method_"]
        model.dtype_ = fitted["dtype_"]
        model.n_features_in_ = int(fitted["n_features_in_"])
        model.n_train_ = int(fitted["n_train_"])
        model.fit_seconds_ = float(fitted["fit_seconds_"])
        if model.method_ == "exact":
            model._load_exact(load_arrays(directory / EXACT_FILE))
            model.log_marginal_likelihood_ = float(fitted["log_marginal_likelihood_"])
        elif model.method_ == "sparse":
            model._load_sparse(load_tensors(directory / SPARSE_FILE), int(fitted["n_inducing_"]))
            model.loss_curve_ = list(fitted["loss_curve_"])
            model.n_epochs_ = int(fitted["n_epochs_"])
        else:
            raise ModelFormatError(f"{directory}: unknown failure-map method {model.method_!r}; retrain the model")
        return model

    def _load_exact(self, arrays: dict[str, np.ndarray]) -> None:
        from sklearn.gaussian_process import GaussianProcessRegressor

        kernel = exact_kernel(self.n_features_in_).clone_with_theta(arrays["theta"])
        # optimizer=None: the same Cholesky of the same kernel matrix as the original fit's last step
        gp = GaussianProcessRegressor(kernel=kernel, optimizer=None, normalize_y=False).fit(arrays["X_train"], arrays["y_train"])
        if not np.allclose(gp.alpha_, arrays["alpha"], rtol=1e-6, atol=1e-9):
            raise ModelFormatError("the saved exact GP does not reproduce its weights; the file is damaged, retrain the model")
        self.gp_ = gp
        self.kernel_ = gp.kernel_

    def _load_sparse(self, tensors: dict[str, Any], n_inducing: int) -> None:
        import torch

        from patchdata.models._svgp import sparse_model

        tdtype = getattr(torch, self.dtype_)
        model, lik = sparse_model(torch.zeros(n_inducing, self.n_features_in_, dtype=tdtype), self.likelihood)
        model.load_state_dict({k[len("model.") :]: v for k, v in tensors.items() if k.startswith("model.")})
        lik.load_state_dict({k[len("likelihood.") :]: v for k, v in tensors.items() if k.startswith("likelihood.")})
        model.eval()
        lik.eval()
        self.svgp_ = model
        self.svgp_likelihood_ = lik
