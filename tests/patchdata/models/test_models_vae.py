"""ImageVAE: learns, separates two scenes in z, augments per sample, save/load.

scikit-learn's estimator checks do not apply: the input is uint8 images (N, H, W, 3), not
the 2-D float tables the checks generate.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from patchdata.models import ImageVAE
from patchdata.models.vae import _augmented_dataset


def squares(n_per_cluster: int = 10, size: int = 32, seed: int = 0):
    """Grey frames with a red square top-left (cluster 0) or a blue one bottom-right (cluster 1)."""
    rng = np.random.default_rng(seed)
    images, labels = [], []
    for label, (corner, colour) in enumerate([((4, 4), (220, 30, 30)), ((18, 18), (30, 30, 220))]):
        for _ in range(n_per_cluster):
            img = np.full((size, size, 3), 128, np.uint8)
            r, c = corner[0] + rng.integers(-2, 3), corner[1] + rng.integers(-2, 3)
            img[r : r + 9, c : c + 9] = colour
            images.append(img)
            labels.append(label)
    return np.stack(images), np.array(labels)


@pytest.fixture(scope="module")
def fitted():
    images, labels = squares()
    vae = ImageVAE(image_size=32, epochs=100, batch_size=10, augment_factor=3, max_steps=120, progress=False, lr=2e-3)
    return vae.fit(images), images, labels


def test_loss_decreases_and_z_separates_the_two_scenes(fitted):
    vae, images, labels = fitted
    assert vae.n_steps_ == 120
    assert vae.loss_curve_[-1] < 0.75 * vae.loss_curve_[0]
    z = vae.transform(images)
    assert z.shape == (20, 5) and z.dtype == np.float32
    a, b = z[labels == 0], z[labels == 1]
    axis = (b.mean(0) - a.mean(0)) / np.linalg.norm(b.mean(0) - a.mean(0))
    # along the line between the cluster means, the clusters do not overlap, with a margin
    margin = (b @ axis).min() - (a @ axis).max()
    assert margin > 0.3 * (b.mean(0) - a.mean(0)) @ axis
    assert np.array_equal(vae.transform(images), z), "transform is deterministic"
    rec = vae.reconstruct(images[:2])
    assert rec.shape == (2, 32, 32, 3) and rec.dtype == np.uint8


def test_inputs_are_resized_and_checked(fitted):
    vae, images, _ = fitted
    big = np.repeat(np.repeat(images[:3], 2, axis=1), 2, axis=2)  # 64x64 of the same scenes
    assert vae.transform(big).shape == (3, 5)
    with pytest.raises(ValueError, match="uint8"):
        vae.transform(images.astype(np.float32))


def test_augmentation_is_drawn_per_sample():
    torch.manual_seed(0)  # the draws come from torch's global generator: the order of earlier tests changed them
    img = torch.from_numpy(squares(1)[0][0]).permute(2, 0, 1).float() / 255
    data = _augmented_dataset(img[None], factor=9, rotation_deg=10.0, shear_deg=10.0, color_jitter=0.0, pixel_noise=0.0)
    batch = next(iter(torch.utils.data.DataLoader(data, batch_size=9)))
    assert torch.equal(batch[0], img), "copy 0 is the frame as recorded"
    augmented = batch[1:].flatten(1)
    diffs = torch.cdist(augmented, augmented)
    off_diagonal = diffs[~torch.eye(8, dtype=torch.bool)]
    # two draws a fraction of a degree apart can give the same pixels on a 48 px square: most
    # pairs must differ (one transform for the whole batch would make every pair equal)
    assert (off_diagonal > 1e-3).float().mean() > 0.9, "every augmented copy has its own rotation and shear"


def test_save_load_identical(fitted, tmp_path):
    vae, images, _ = fitted
    vae.save(tmp_path / "vae")
    back = ImageVAE.load(tmp_path / "vae")
    assert back.get_params() == vae.get_params()
    assert np.array_equal(back.transform(images), vae.transform(images))
    assert np.array_equal(back.reconstruct(images), vae.reconstruct(images))
    assert back.loss_curve_ == vae.loss_curve_
