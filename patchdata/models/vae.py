"""The paper's image VAE (IV-D): camera frames -> a 5-d latent z for the skill.

Architecture (paper IV-D, after the deep spatial autoencoder it cites)::

    image (3, S, S) in [0, 1]
    -> conv 32 filters 5x5, stride 2, ReLU
    -> conv 16 filters 3x3, stride 2, ReLU
    -> Gaussian noise, sigma = noise_sigma (0.001; training only)
    -> flatten -> dense mu_z (latent_dim), dense log sigma_z^2 (latent_dim)
    -> z = mu_z + eps * sigma_z, eps ~ N(0, I)       (reparameterisation)
    -> dense 256, ReLU -> dense 3*S*S, sigmoid       (fully connected decoder)

Loss per image: squared reconstruction error summed over pixels (the paper's MSE, summed
so that it is not drowned by the KL term) plus ``beta`` times KL(q(z|x) || N(0, I)).
The paper's ``sqrt(sigma_z)`` with sigma_z a variance is ``exp(0.5 * logvar)`` here.

Decisions:

- Images are uint8 ``(N, H, W, 3)``; they are scaled to [0, 1] floats (where a noise of
  0.001 means something) and resized to ``image_size`` (bilinear, antialiased) by
  :meth:`ImageVAE.transform` and :meth:`ImageVAE.fit` alike.
- **Augmentation x ``augment_factor``**, drawn *per sample* in the Dataset's
  ``__getitem__`` (torchvision v2 transforms applied to a whole batch draw one parameter
  set for the batch): each epoch sees every frame once as recorded and
  ``augment_factor - 1`` times with a random rotation (+-``rotation_deg``), shear
  (+-``shear_deg``), colour jitter (brightness, contrast, saturation ``color_jitter``,
  hue ``color_jitter / 10``) and pixel noise (std ``pixel_noise``).
- ``max_steps`` caps the optimiser steps (an epoch of 50x augmented frames is long).
- Training is seeded by ``random_state`` in a fork of torch's generator (the caller's
  random state is left alone); set the number of torch threads before fitting.
- :meth:`ImageVAE.transform` returns mu_z (deterministic, no noise layer);
  :meth:`ImageVAE.reconstruct` decodes mu_z to uint8 images of ``image_size``.

Usage::

    from patchdata.models import ImageVAE
    vae = ImageVAE(epochs=2).fit(frames)          # frames: uint8 (N, H, W, 3)
    z = vae.transform(frames)                     # (N, 5)
    vae.save(Path("models/vae"))
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin
from sklearn.utils.validation import check_is_fitted

from patchdata.models.io import load_tensors, read_params, save_tensors, write_params

WEIGHTS_FILE = "vae.safetensors"
INFERENCE_BATCH = 256


def _network(latent_dim: int, image_size: int, noise_sigma: float):
    """The paper's encoder/decoder as a torch module."""
    import torch
    from torch import nn

    class VAENet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.image_size = image_size
            self.conv = nn.Sequential(
                nn.Conv2d(3, 32, 5, stride=2, padding=2),
                nn.ReLU(),
                nn.Conv2d(32, 16, 3, stride=2, padding=1),
                nn.ReLU(),
            )
            side = math.ceil(math.ceil(image_size / 2) / 2)
            flat = 16 * side * side
            self.mu = nn.Linear(flat, latent_dim)
            self.logvar = nn.Linear(flat, latent_dim)
            self.decoder = nn.Sequential(nn.Linear(latent_dim, 256), nn.ReLU(), nn.Linear(256, 3 * image_size * image_size), nn.Sigmoid())

        def encode(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            h = self.conv(x)
            if self.training and noise_sigma > 0:
                h = h + noise_sigma * torch.randn_like(h)
            h = h.flatten(1)
            return self.mu(h), self.logvar(h)

        def decode(self, z: torch.Tensor) -> torch.Tensor:
            return self.decoder(z).view(-1, 3, self.image_size, self.image_size)

        def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
            mu, logvar = self.encode(x)
            z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
            return self.decode(z), mu, logvar

    return VAENet()


def _augmented_dataset(images, factor: int, rotation_deg: float, shear_deg: float, color_jitter: float, pixel_noise: float):
    """A Dataset of ``len(images) * factor`` frames; copy 0 is as recorded, the others augmented."""
    import torch
    from torchvision.transforms import v2

    affine = v2.RandomAffine(degrees=rotation_deg, shear=(-shear_deg, shear_deg, -shear_deg, shear_deg))
    colour = v2.ColorJitter(brightness=color_jitter, contrast=color_jitter, saturation=color_jitter, hue=min(0.5, color_jitter / 10))

    class AugmentedFrames(torch.utils.data.Dataset):
        def __len__(self) -> int:
            return len(images) * factor

        def __getitem__(self, index: int) -> torch.Tensor:
            img = images[index % len(images)]
            if index < len(images):
                return img
            # one image per call: every sample draws its own rotation, shear, colour and noise
            out = colour(affine(img))
            if pixel_noise > 0:
                out = out + pixel_noise * torch.randn_like(out)
            return out.clamp(0.0, 1.0)

    return AugmentedFrames()


class ImageVAE(TransformerMixin, BaseEstimator):
    """Convolutional VAE of the paper: uint8 frames -> mu_z (``latent_dim``)."""

    def __init__(
        self,
        latent_dim: int = 5,
        image_size: int = 64,
        epochs: int = 1,
        batch_size: int = 64,
        lr: float = 1e-3,
        beta: float = 1.0,
        augment_factor: int = 50,
        noise_sigma: float = 0.001,
        rotation_deg: float = 5.0,
        shear_deg: float = 5.0,
        color_jitter: float = 0.2,
        pixel_noise: float = 0.02,
        max_steps: int | None = None,
        progress: bool = True,
        random_state: int | None = 0,
        device: str = "cpu",
    ) -> None:
        self.latent_dim = latent_dim
        self.image_size = image_size
        self.epochs = epochs
        self.batch_size = batch_size
        self.lr = lr
        self.beta = beta
        self.augment_factor = augment_factor
        self.noise_sigma = noise_sigma
        self.rotation_deg = rotation_deg
        self.shear_deg = shear_deg
        self.color_jitter = color_jitter
        self.pixel_noise = pixel_noise
        self.max_steps = max_steps
        self.progress = progress
        self.random_state = random_state
        self.device = device

    # -- preprocessing -------------------------------------------------------------------
    def _to_tensor(self, images: np.ndarray):
        """uint8 ``(N, H, W, 3)`` -> float ``(N, 3, S, S)`` in [0, 1] on the CPU."""
        import torch
        import torch.nn.functional as F

        arr = np.asarray(images)
        if arr.ndim == 3:
            arr = arr[None]
        if arr.ndim != 4 or arr.shape[-1] != 3:
            raise ValueError(f"images must be uint8 (N, H, W, 3), got shape {arr.shape}")
        if arr.dtype != np.uint8:
            raise ValueError(f"images must be uint8 (0-255), got dtype {arr.dtype}")
        x = torch.from_numpy(np.ascontiguousarray(arr)).permute(0, 3, 1, 2).float() / 255.0
        if x.shape[-2:] != (self.image_size, self.image_size):
            x = F.interpolate(x, size=(self.image_size, self.image_size), mode="bilinear", antialias=True, align_corners=False).clamp(0.0, 1.0)
        return x

    # -- fitting -------------------------------------------------------------------------
    def fit(self, images: np.ndarray, y: None = None) -> "ImageVAE":
        """Train on uint8 frames ``(N, H, W, 3)`` with per-sample augmentation; ``y`` is ignored."""
        import torch
        from tqdm.auto import tqdm

        if self.augment_factor < 1:
            raise ValueError(f"augment_factor must be >= 1, got {self.augment_factor}")
        frames = self._to_tensor(images)
        seed = 0 if self.random_state is None else int(self.random_state)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            net = _network(self.latent_dim, self.image_size, self.noise_sigma).to(self.device)
            data = _augmented_dataset(frames, self.augment_factor, self.rotation_deg, self.shear_deg, self.color_jitter, self.pixel_noise)
            loader = torch.utils.data.DataLoader(data, batch_size=self.batch_size, shuffle=True, num_workers=0, generator=torch.Generator().manual_seed(seed))
            steps = self.epochs * len(loader) if self.max_steps is None else min(self.max_steps, self.epochs * len(loader))
            optimiser = torch.optim.Adam(net.parameters(), lr=self.lr)
            curve: list[float] = []
            done = 0
            net.train()
            with tqdm(total=steps, desc="VAE", unit="step", delay=1.0, disable=not self.progress, leave=False) as bar:
                while done < steps:
                    total, count = 0.0, 0
                    for batch in loader:
                        batch = batch.to(self.device)
                        recon, mu, logvar = net(batch)
                        loss = self._loss(batch, recon, mu, logvar)
                        optimiser.zero_grad()
                        loss.backward()
                        optimiser.step()
                        total += loss.item() * len(batch)
                        count += len(batch)
                        done += 1
                        bar.update()
                        bar.set_postfix(loss=f"{loss.item():.1f}", refresh=False)
                        if done >= steps:
                            break
                    curve.append(total / count)
        net.eval()
        self.net_ = net
        self.loss_curve_ = curve
        self.n_steps_ = done
        self.n_features_in_ = 3 * self.image_size * self.image_size
        return self

    def _loss(self, batch, recon, mu, logvar):
        reconstruction = ((recon - batch) ** 2).flatten(1).sum(dim=1)
        kl = -0.5 * (1 + logvar - mu**2 - logvar.exp()).sum(dim=1)
        return (reconstruction + self.beta * kl).mean()

    # -- inference -----------------------------------------------------------------------
    def _batches(self, images: np.ndarray):
        import torch

        check_is_fitted(self)
        x = self._to_tensor(images)
        with torch.no_grad():
            for i in range(0, len(x), INFERENCE_BATCH):
                yield x[i : i + INFERENCE_BATCH].to(self.device)

    def transform(self, images: np.ndarray) -> np.ndarray:
        """mu_z of each frame, ``(N, latent_dim)`` float32 (deterministic)."""
        out = [self.net_.encode(b)[0].cpu().numpy() for b in self._batches(images)]
        return np.concatenate(out) if out else np.zeros((0, self.latent_dim), np.float32)

    def reconstruct(self, images: np.ndarray) -> np.ndarray:
        """Each frame decoded from its mu_z: uint8 ``(N, image_size, image_size, 3)``."""
        out = []
        for b in self._batches(images):
            rec = self.net_.decode(self.net_.encode(b)[0])
            out.append((rec.permute(0, 2, 3, 1).cpu().numpy() * 255.0).round().astype(np.uint8))
        return np.concatenate(out) if out else np.zeros((0, self.image_size, self.image_size, 3), np.uint8)

    # -- persistence ---------------------------------------------------------------------
    def save(self, directory: Path) -> None:
        """Write ``params.json`` and the weights (``vae.safetensors``) to ``directory``."""
        check_is_fitted(self)
        directory = Path(directory)
        write_params(directory, self, {"loss_curve_": self.loss_curve_, "n_steps_": self.n_steps_})
        save_tensors(directory / WEIGHTS_FILE, self.net_.state_dict())

    @classmethod
    def load(cls, directory: Path, device: str | None = None) -> "ImageVAE":
        """Load a VAE written by :meth:`save` (onto ``device``, default the saved one)."""
        params, fitted = read_params(directory, cls)
        if device is not None:
            params["device"] = device
        model = cls(**params)
        net = _network(model.latent_dim, model.image_size, model.noise_sigma)
        net.load_state_dict(load_tensors(Path(directory) / WEIGHTS_FILE))
        model.net_ = net.to(model.device).eval()
        model.loss_curve_ = list(fitted["loss_curve_"])
        model.n_steps_ = int(fitted["n_steps_"])
        model.n_features_in_ = 3 * model.image_size * model.image_size
        return model
