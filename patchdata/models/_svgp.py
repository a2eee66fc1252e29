"""The GPyTorch sparse variational GP behind :class:`patchdata.models.FailureMap` (``method="sparse"``).

Kept in its own module so that importing the failure map does not import gpytorch, and so
that the model class has an importable name.

Usage::

    from patchdata.models._svgp import sparse_model
    model, likelihood = sparse_model(torch.randn(256, 6), "gaussian")
"""

from __future__ import annotations

import gpytorch
import torch


class SVGP(gpytorch.models.ApproximateGP):
    """SVGP with a Matern 5/2 ARD kernel times an amplitude; zero mean (constant for Bernoulli)."""

    def __init__(self, inducing: torch.Tensor, constant_mean: bool = False) -> None:
        dist = gpytorch.variational.CholeskyVariationalDistribution(inducing.shape[0])
        strategy = gpytorch.variational.VariationalStrategy(self, inducing, dist, learn_inducing_locations=True)
        super().__init__(strategy)
        self.mean_module = gpytorch.means.ConstantMean() if constant_mean else gpytorch.means.ZeroMean()
        self.covar_module = gpytorch.kernels.ScaleKernel(gpytorch.kernels.MaternKernel(nu=2.5, ard_num_dims=inducing.shape[1]))

    def forward(self, x: torch.Tensor) -> gpytorch.distributions.MultivariateNormal:
        """The prior at ``x``."""
        return gpytorch.distributions.MultivariateNormal(self.mean_module(x), self.covar_module(x))


def sparse_model(inducing: torch.Tensor, likelihood: str) -> tuple[SVGP, gpytorch.likelihoods.Likelihood]:
    """An :class:`SVGP` over ``inducing (m, d)`` and its likelihood (``"gaussian"`` or ``"bernoulli"``), in ``inducing``'s dtype."""
    if likelihood == "gaussian":
        model, lik = SVGP(inducing), gpytorch.likelihoods.GaussianLikelihood()
    elif likelihood == "bernoulli":
        model, lik = SVGP(inducing, constant_mean=True), gpytorch.likelihoods.BernoulliLikelihood()
    else:
        raise ValueError(f"likelihood must be 'gaussian' or 'bernoulli', got {likelihood!r}")
    return model.to(inducing.dtype), lik.to(inducing.dtype)
