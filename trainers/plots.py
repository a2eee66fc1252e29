"""Training plots (matplotlib, Agg): returned as figures, saved by the bundle writer.

Usage::

    fig = failure_map_planes([{"gx": gx, "gy": gy, "prob": p, "points": xy, ...}], labels, 0.75, "title")
    fig = vae_reconstructions(originals, reconstructions)
    fig = loss_curve(vae.loss_curve_, "VAE loss (MSE + KL)")
    fig = latent_projection(z, phases)
    fig = cv_results(scores, labels, "skill grid search")
"""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from patchdata.dataset import schema  # noqa: E402


def failure_map_planes(panels: list[dict], labels: np.ndarray, threshold: float, title: str):
    """Predicted failure probability over planes, the training points on each (x = unexpected).

    Each panel: ``gx, gy, prob`` (the grid and the map's mean on it), ``points`` (n, 2),
    ``xlabel``, ``ylabel``, ``title``.
    """
    fig, axes = plt.subplots(1, len(panels), figsize=(5.6 * len(panels), 4.8), squeeze=False)
    ok = labels == 0
    mesh = None
    for ax, panel in zip(axes[0], panels):
        gx, gy, prob, points = panel["gx"], panel["gy"], panel["prob"], panel["points"]
        mesh = ax.pcolormesh(gx, gy, np.clip(prob, 0, 1), cmap="magma", vmin=0, vmax=1, shading="auto")
        if prob.min() < threshold < prob.max():
            ax.contour(gx, gy, prob, levels=[threshold], colors="cyan", linewidths=1.2)
        ax.scatter(points[ok, 0], points[ok, 1], s=9, c="white", edgecolors="k", linewidths=0.3, label="expected")
        ax.scatter(points[~ok, 0], points[~ok, 1], s=45, c="lime", marker="x", linewidths=1.6, label="unexpected")
        ax.set_xlabel(panel["xlabel"])
        ax.set_ylabel(panel["ylabel"])
        ax.set_title(panel["title"], fontsize=9)
    axes[0, 0].legend(loc="upper right", fontsize=8, framealpha=0.7)
    fig.colorbar(mesh, ax=axes[0].tolist(), label=f"predicted failure probability (cyan: τ = {threshold})")
    fig.suptitle(title, fontsize=10)
    return fig


def vae_reconstructions(originals: np.ndarray, reconstructions: np.ndarray, n: int = 8):
    """Originals (top row) above their reconstructions (bottom row)."""
    n = min(n, len(originals))
    fig, axes = plt.subplots(2, n, figsize=(1.4 * n, 3.0), squeeze=False)
    for i in range(n):
        for row, img in enumerate((originals[i], reconstructions[i])):
            axes[row, i].imshow(np.clip(img, 0, 255).astype(np.uint8) if img.dtype != np.uint8 else img)
            axes[row, i].axis("off")
    axes[0, 0].set_title("original", fontsize=8, loc="left")
    axes[1, 0].set_title("reconstruction", fontsize=8, loc="left")
    fig.tight_layout()
    return fig


def loss_curve(losses, title: str, xlabel: str = "epoch", steps=None, logy: bool = True):
    """A training loss curve."""
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    losses = np.asarray(losses, dtype=float)
    x = np.arange(1, len(losses) + 1) if steps is None else np.asarray(steps)
    ax.plot(x, losses, lw=1.4)
    if logy and (losses > 0).all():
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("loss")
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def latent_projection(z: np.ndarray, phases: np.ndarray, title: str = "VAE latent z (PCA), by phase"):
    """The first two principal components of z, coloured by the frame's phase."""
    zc = z - z.mean(axis=0)
    _, _, vt = np.linalg.svd(zc, full_matrices=False)
    p = zc @ vt[:2].T if vt.shape[0] >= 2 else np.c_[zc[:, :1], np.zeros(len(zc))]
    fig, ax = plt.subplots(figsize=(5.2, 4.2))
    for code in np.unique(phases):
        m = phases == code
        ax.scatter(p[m, 0], p[m, 1], s=6, alpha=0.7, label=schema.PHASES[int(code)])
    ax.set_xlabel("PC 1")
    ax.set_ylabel("PC 2")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, markerscale=2)
    fig.tight_layout()
    return fig


def cv_results(mean: np.ndarray, std: np.ndarray, labels: list[str], title: str, best: int | None = None):
    """Grouped cross-validation score of each candidate (mean ± std over folds), sorted."""
    mean = np.asarray(mean, dtype=float)
    std = np.asarray(std, dtype=float)
    order = np.argsort(mean)
    fig, ax = plt.subplots(figsize=(6.5, 0.22 * len(mean) + 1.6))
    y = np.arange(len(mean))
    colors = ["tab:orange" if best is not None and i == best else "tab:blue" for i in order]
    ax.barh(y, mean[order], xerr=std[order], color=colors, alpha=0.85, error_kw={"lw": 0.8})
    ax.set_yticks(y)
    ax.set_yticklabels([labels[i] for i in order], fontsize=6)
    ax.set_xlabel("grouped CV score (R², folds by episode)")
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def bars(values: dict[str, float], title: str, xlabel: str, errors: dict[str, float] | None = None):
    """Horizontal bars, one per named value (the data decisions' comparisons)."""
    names = list(values)
    fig, ax = plt.subplots(figsize=(5.5, 0.45 * len(names) + 1.3))
    err = [errors.get(n, 0.0) for n in names] if errors else None
    ax.barh(np.arange(len(names)), [values[n] for n in names], xerr=err, color="tab:blue", alpha=0.85)
    ax.set_yticks(np.arange(len(names)))
    ax.set_yticklabels(names, fontsize=8)
    ax.set_xlabel(xlabel)
    ax.set_title(title, fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return fig


def trajectory(demo: np.ndarray, rollout: np.ndarray, moved: np.ndarray | None = None, title: str = "DMP"):
    """A demonstrated trajectory, its DMP rollout and one to a moved goal, per axis."""
    fig, axes = plt.subplots(1, 3, figsize=(10, 3))
    for k, name in enumerate("xyz"):
        axes[k].plot(demo[:, k], label="demonstration", lw=2, alpha=0.6)
        axes[k].plot(rollout[:, k], "--", label="DMP, same goal")
        if moved is not None:
            axes[k].plot(moved[:, k], ":", label="DMP, moved goal")
        axes[k].set_title(f"{name} (m)", fontsize=9)
        axes[k].set_xlabel("step")
    axes[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig
