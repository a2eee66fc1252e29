"""The VAE job: camera frames of the demonstrations -> the paper's VAE -> plots.

Usage::

    demos = demonstrations(refs)
    result = fit_vae(refs, demos, VAEJob(camera="wrist"), progress=True)
    z = result.model.transform(demos.images(refs, "wrist"))
"""

from __future__ import annotations

import time

import numpy as np

from trainers.config import VAEJob
from trainers.data import Demonstrations
from trainers.result import Trained
from trainers.sessions import DataError, SessionRef


def image_size(refs: list[SessionRef], job: VAEJob) -> int:
    """The VAE's input size: the job's, or the sessions' recorded size (which must agree)."""
    if job.image_size:
        return int(job.image_size)
    sizes = {r.camera_size for r in refs}
    if len(sizes) != 1:
        raise DataError(f"the sessions were recorded at different camera sizes ({sorted(sizes)}); pass --image-size to train on one")
    return int(sizes.pop())


def make_vae(job: VAEJob, size: int, progress: bool = False):
    """An unfitted :class:`patchdata.models.ImageVAE` configured by ``job`` for ``size`` px."""
    from patchdata.models import ImageVAE

    return ImageVAE(
        latent_dim=job.latent_dim,
        image_size=size,
        epochs=job.epochs,
        batch_size=job.batch_size,
        lr=job.lr,
        augment_factor=job.augment,
        max_steps=job.max_steps or None,
        progress=progress,
        random_state=job.seed,
    )


def subsample(n: int, cap: int) -> np.ndarray:
    """``cap`` evenly spaced row indices out of ``n`` (all when ``cap`` is 0 or larger)."""
    if not cap or cap >= n:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, cap).round().astype(np.int64))


def fit_vae(refs: list[SessionRef], demos: Demonstrations, job: VAEJob, progress: bool = True) -> Trained:
    """Fit the VAE on the ``job.camera`` frames of ``demos``."""
    from trainers.plots import latent_projection, loss_curve, vae_reconstructions

    size = image_size(refs, job)
    images = demos.images(refs, job.camera, size, progress=progress)
    rows = subsample(len(images), job.max_frames)
    started, cpu = time.perf_counter(), time.process_time()
    model = make_vae(job, size, progress).fit(images[rows])
    fit_s, fit_cpu = time.perf_counter() - started, time.process_time() - cpu
    z = np.asarray(model.transform(images))
    rng = np.random.default_rng(job.seed)
    shown = np.sort(rng.choice(len(images), size=min(8, len(images)), replace=False))
    recon = np.asarray(model.reconstruct(images[shown]))
    err = recon.astype(float) - images[shown].astype(float)
    losses = list(np.asarray(getattr(model, "loss_curve_", []), dtype=float))
    metrics = {
        "frames": int(len(rows)),
        "steps": int(getattr(model, "n_steps_", 0)),
        "final_loss": float(losses[-1]) if losses else float("nan"),
        "reconstruction_mse_uint8": float(np.mean(err**2)),
        "latent_std": np.asarray(z).std(axis=0).tolist(),
        "fit_wall_s": fit_s,
        "fit_cpu_s": fit_cpu,
    }
    plots = {
        "vae_reconstructions.png": vae_reconstructions(images[shown], recon),
        "vae_loss.png": loss_curve(losses, f"VAE training loss ({job.camera}, {len(rows)} frames)"),
        "vae_latent.png": latent_projection(z, demos.phase, f"VAE latent z ({job.camera}), first two PCs, by phase"),
    }
    config = {**job.to_dict(), "image_size": size, "trained_on": "camera frames of the demonstrations"}
    return Trained("vae", model=model, config=config, metrics=metrics, plots=plots)
