"""Typed, frozen configurations of the training jobs; each is saved in its bundle's config.json.

The defaults are the decisions documented in docs/training.md (made from the data: the
failure map's feature set, the skill's camera, the frame of reference of the skill's pose
input and of the initiation set).

Usage::

    job = SkillJob(camera="wrist", frame="relative")
    job.to_dict()                        # JSON-ready
    SkillJob.from_dict(job.to_dict()) == job
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

from patchdata.models.specs import FAILURE_THRESHOLD, SKILL_MAX_STEPS
from patchdata.vocabulary import Frame, Phase

DEFAULT_CAMERA = "wrist"
"""The skill's camera (docs/training.md, decision b)."""
DEFAULT_FRAME = Frame.RELATIVE
"""Frame of the skill's pose input and of the initiation set (docs/training.md, decision c)."""
DEFAULT_FEATURES = "relative"
"""The failure map's feature set (docs/training.md, decision a)."""


SKILL_GRID = {
    "n_estimators": [25, 50],
    "max_features": [1.0, "sqrt"],
    "min_samples_split": [2, 5],
    "min_samples_leaf": [1, 3],
    "max_depth": [None, 12],
}
"""The skill's grid: two values of each of the paper's five forest parameters (32 forests
per fold); fewer trees than scikit-learn's default keep a 21-demonstration grid search
inside the training budget (docs/training.md)."""


class _Config:
    def to_dict(self) -> dict:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict):
        """Inverse of :meth:`to_dict` (unknown keys are ignored; lists become tuples)."""
        names = {f.name: f for f in fields(cls)}
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k in names})


@dataclass(frozen=True)
class FailureMapJob(_Config):
    """GP failure map on g(s_t) (paper IV-C)."""

    features: str = DEFAULT_FEATURES
    method: str = "auto"
    """``exact`` (scikit-learn GP regression), ``sparse`` (GPyTorch SVGP) or ``auto`` (by size)."""
    threshold: float = FAILURE_THRESHOLD
    cv_folds: int = 3
    """Folds grouped by episode for the held-out AUC."""
    n_jobs: int = 1
    """Processes for the held-out folds."""
    seed: int = 0


@dataclass(frozen=True)
class VAEJob(_Config):
    """The paper's VAE on camera frames of the demonstrations (IV-D)."""

    camera: str = DEFAULT_CAMERA
    image_size: int = 0
    """Pixels (square); 0 keeps the recorded size."""
    latent_dim: int = 5
    epochs: int = 10
    batch_size: int = 64
    augment: int = 5
    """Views of each frame per epoch (one as recorded, the others augmented: rotation, shear,
    colour, noise, drawn per sample); ``augment * epochs`` = 50 views of every frame over
    the training, the paper's x50."""
    max_steps: int = 0
    """Cap on the optimiser steps (0: epochs x batches)."""
    max_frames: int = 400
    """Cap on the frames the VAE trains on, evenly subsampled (0: all). Consecutive frames
    at 20 Hz are near duplicates; 400 of a 21-episode session's ~1800 keeps every
    ~4th frame and the training inside the time budget (docs/training.md)."""
    lr: float = 1e-3
    seed: int = 0


SKILL_INPUTS = ("observation", "paper")
"""The skill's formulations (docs/training.md): ``observation`` -- the robot's own sensing
(:data:`patchdata.models.features.SKILL_OBSERVATION_COLUMNS`) to the setpoint's lead, the
default; ``paper`` -- the paper's [VAE z of 5, end-effector pose] to the recorded action."""


@dataclass(frozen=True)
class SkillJob(_Config):
    """Random-forest skill from its inputs to the intended action (IV-E)."""

    inputs: str = "observation"
    """``observation`` or ``paper`` (:data:`SKILL_INPUTS`)."""
    max_steps: int = SKILL_MAX_STEPS
    """The skill's step budget when it acts (evaluation)."""
    camera: str = DEFAULT_CAMERA
    frame: str = DEFAULT_FRAME
    phases: tuple[str, ...] = (Phase.EXPERT_SKILL.value, Phase.SKILL_CORRECTED.value, Phase.EXPERT_TAKEOVER.value)
    """Segments the skill learns from (it acts from its initiation set on): the demonstrations'
    ``expert_skill`` frames, the corrections sessions' ``skill_corrected`` frames (the learned
    skill driving, the demonstrator's action the label) and ``expert_takeover`` frames (a
    person driving after taking over, the person's action the label), one weight per frame.
    A person's session's ``skill`` frames have no label and weigh nothing."""
    cv_folds: int = 3
    param_grid: dict | None = field(default_factory=lambda: dict(SKILL_GRID))
    """None: the ForestSkill default grid."""
    n_jobs: int = 1
    """Processes for the grid search (each forest runs on one)."""
    seed: int = 0


@dataclass(frozen=True)
class InitiationJob(_Config):
    """Gaussian initiation set of the first skill-phase state of each demonstration."""

    frame: str = DEFAULT_FRAME
    chi2_quantile: float = 0.99
    shrinkage: str = "ledoit-wolf"
    min_std: tuple[float, ...] = (0.004, 0.004, 0.004, 0.02, 0.02, 0.02, 0.02, 0.1)
    """Variance floor per column (x, y, z m; qx, qy, qz, qw; contact)."""
    support_radius_m: float | None = 0.015
    """A sampled start counts only within this distance of a demonstrated one (None: any
    sample of the Gaussian). Starts demonstrated on two sides of the slot make the Gaussian
    span the gap between them; measured: starts drawn there, 6-9 cm from the slot, left the
    skill where no demonstration had been (docs/evaluation.md)."""
    seed: int = 0


@dataclass(frozen=True)
class DMPJob(_Config):
    """The DMP baseline from one full-demo demonstration (paper V-A)."""

    episode: int = -1
    """Episode of the full-demo session to learn from; -1: the paper's (rectangle piece from
    the oval cell), the first such episode."""
    n_basis: int = 25
    ridge: float = 1e-6
    amplitude_scale: tuple[float, float, float] = (1.0, 1.0, 0.5)
    seed: int = 0


@dataclass(frozen=True)
class ImitationJob(_Config):
    """A whole-task imitation policy from full-demo sessions."""

    policy: str = "forest"
    """``forest`` (VAE z + eef pose -> random forest), or lerobot's ``act`` / ``diffusion``."""
    camera: str = DEFAULT_CAMERA
    frame: str = DEFAULT_FRAME
    cv_folds: int = 3
    param_grid: dict | None = field(default_factory=lambda: dict(SKILL_GRID))
    max_frames: int = 1200
    """forest: at most this many frames (evenly subsampled from the whole episodes; 0: all)."""
    n_jobs: int = 1
    steps: int = 200
    """lerobot policies: optimisation steps."""
    batch_size: int = 8
    cameras: tuple[str, ...] = ()
    """lerobot policies: cameras the policy sees (empty: every camera of the dataset)."""
    policy_overrides: dict = field(default_factory=dict)
    """lerobot policies: extra ``--policy.KEY=VALUE`` settings (e.g. small model dims)."""
    log_freq: int = 10
    seed: int = 0
