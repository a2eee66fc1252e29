"""The contracts between trained bundles and whatever runs them: one spec per bundle kind.

A trainer writes its part's spec into the part's ``config.json`` (key ``spec``); the evaluator
builds the part's controller or scoring from the spec and nothing else. Bundles written before
a spec existed get one built from their legacy keys by the spec's :meth:`BundleSpec.legacy`:
the one place that knows those keys and the defaults they fell back to.

=====================  ===================  ============================================
model type             spec                 what it says
=====================  ===================  ============================================
``failure-map``        FailureMapSpec       feature set and columns, threshold tau
``initiation``         InitiationSpec       frame of the start states, columns
``skill``              SkillSpec            inputs, camera and image size, frame, action
``imitation-forest``   SkillSpec            encoding, step budget (a forest policy is a
                                            skill acting over the whole episode)
``imitation-lerobot``  PolicySpec           cameras, image size, task text, step budget
``dmp``                DMPSpec              goal in the target's frame, rollout length, dt
=====================  ===================  ============================================

A skill (or a policy) renders its camera at exactly ``image_size``: a mismatch is refused with
one line instead of resizing silently.

Usage::

    spec = load_spec(Path("models/demo/failure_map"))      # a FailureMapSpec
    spec.threshold, spec.features
    skill = SkillSpec.from_bundle_config(read_config(bundle / "skill")["config"])
    skill.inputs, skill.camera, skill.image_size, skill.action_encoding
"""

from __future__ import annotations

import abc
import json
from dataclasses import dataclass
from pathlib import Path

from patchdata.config import DictConfig
from patchdata.vocabulary import Frame

FAILURE_THRESHOLD = 0.75
"""The paper's tau: a state is predicted to fail where the failure map's mean reaches it (IV-C)."""
SKILL_MAX_STEPS = 600
"""A skill's or policy's own step budget when it acts (the evaluation's finisher budget,
:data:`eval.conditions.MAX_STEPS`, bounds it from outside)."""
SKILL_INPUTS = ("observation", "paper")
"""``observation``: the robot's own sensing (:data:`patchdata.models.features.SKILL_OBSERVATION_COLUMNS`)
to the setpoint's lead; ``paper``: [VAE z, end-effector pose] to the recorded action."""
LEGACY_FRAME = Frame.RELATIVE
"""The frame (and failure-map feature set) a bundle written before the spec used when its
config names none."""


class SkillSpecError(ValueError):
    """A skill or policy cannot run as asked; the message names the mismatch and the fix."""


class BundleSpec(DictConfig, abc.ABC):
    """Base of the specs: read from a bundle part's ``config``, legacy bundles included."""

    @classmethod
    def from_bundle_config(cls, config: dict, path: Path | None = None):
        """The spec of a bundle part's ``config`` (its ``spec``, or :meth:`legacy`'s);
        ``path`` is the part's directory, which a few legacy specs read further files of."""
        if "spec" in config:
            return cls.from_dict(config["spec"])
        return cls.legacy(config, path)

    @classmethod
    def from_bundle(cls, path: Path):
        """The spec of the bundle part at ``path``."""
        from patchdata.models.bundle import read_config

        return cls.from_bundle_config(read_config(path)["config"], Path(path))

    @classmethod
    @abc.abstractmethod
    def legacy(cls, config: dict, path: Path | None):
        """The spec of a bundle written before the spec existed, from its config's keys."""


def check_image_size(what: str, camera: str, trained: int | None, size: int) -> None:
    """Refuse (one line) a render size other than the ``trained`` one of ``what``'s ``camera``."""
    if trained is not None and int(size) != int(trained):
        raise SkillSpecError(
            f"the {what} reads {camera} images of {trained} px but the evaluation renders {size} px; "
            f"pass --camera-size {trained} (a {what} is never fed resized images)"
        )


@dataclass(frozen=True)
class FailureMapSpec(BundleSpec):
    """What a failure map reads and where it calls a state a failure."""

    features: str
    """Its feature set (:data:`patchdata.models.features.FEATURE_SETS`)."""
    columns: tuple[str, ...]
    """The names of its input columns, in order."""
    threshold: float = FAILURE_THRESHOLD
    """tau: the mean at and above which a state is predicted to fail."""

    @classmethod
    def legacy(cls, config: dict, path: Path | None = None) -> "FailureMapSpec":
        """From the job's keys (``features``, ``threshold``, ``columns``)."""
        return cls(
            features=config.get("features", LEGACY_FRAME),
            columns=tuple(config.get("columns", ())),
            threshold=float(config.get("threshold", FAILURE_THRESHOLD)),
        )


@dataclass(frozen=True)
class InitiationSpec(BundleSpec):
    """In which frame an initiation set's start states are."""

    frame: str
    """``relative`` (in the perceived target's frame) or ``world``."""
    columns: tuple[str, ...]
    """The names of a state's columns, in order."""

    @classmethod
    def legacy(cls, config: dict, path: Path | None = None) -> "InitiationSpec":
        """From the job's keys (``frame``, ``columns``)."""
        return cls(frame=config.get("frame", LEGACY_FRAME), columns=tuple(config.get("columns", ())))


@dataclass(frozen=True)
class DMPSpec(BundleSpec):
    """Where a DMP goes and how it is rolled out."""

    goal_in_target_frame: tuple[float, float, float]
    """Its goal (m) in the perceived target's frame."""
    frames: int
    """Points of its rollout (the demonstration's length)."""
    dt: float
    """Seconds between two points (the recording's control period)."""

    @classmethod
    def legacy(cls, config: dict, path: Path | None = None) -> "DMPSpec":
        """From the fit's keys (``goal_in_target_frame``, ``frames``, ``dt``)."""
        return cls(goal_in_target_frame=tuple(config["goal_in_target_frame"]), frames=int(config.get("frames", 100)), dt=float(config.get("dt", 0.05)))


@dataclass(frozen=True)
class SkillSpec(BundleSpec):
    """What a trained skill (or forest imitation policy) reads and predicts."""

    inputs: str
    """One of :data:`SKILL_INPUTS`."""
    columns: tuple[str, ...]
    """The names of its input columns, in order."""
    camera: str | None
    """The camera it reads (None: no image)."""
    image_size: int | None
    """The square size, in pixels, its camera must be rendered at."""
    frame: str
    """``relative`` (poses in the target's frame) or ``world``."""
    action_encoding: str | None
    """What its outputs are (:data:`patchdata.models.features.LEAD_ENCODING`,
    :data:`~patchdata.models.features.SKILL_ACTION_ENCODING`, or None: the raw 8-d world action)."""
    max_steps: int = SKILL_MAX_STEPS
    """Its step budget when it acts."""

    def __post_init__(self) -> None:
        if self.inputs not in SKILL_INPUTS:
            raise SkillSpecError(f"unknown skill inputs {self.inputs!r}; one of {', '.join(SKILL_INPUTS)}")

    @property
    def reads_image(self) -> bool:
        """Whether the skill needs its camera rendered."""
        return self.camera is not None

    @classmethod
    def legacy(cls, config: dict, path: Path | None = None) -> "SkillSpec":
        """The paper's formulation, from the keys ``camera``, ``image_size``, ``frame``,
        ``columns`` and ``action_encoding``."""
        return cls(
            inputs="paper",
            columns=tuple(config.get("columns", ())),
            camera=config["camera"],
            image_size=int(config["image_size"]),
            frame=config.get("frame", LEGACY_FRAME),
            action_encoding=config.get("action_encoding"),
        )

    def check_render_size(self, size: int) -> None:
        """Refuse (one line) a render size other than the one the skill was trained on."""
        check_image_size("skill", str(self.camera), self.image_size, size)


@dataclass(frozen=True)
class PolicySpec(BundleSpec):
    """What a policy trained through lerobot reads."""

    policy: str
    """lerobot's policy type (``act``, ``diffusion``)."""
    cameras: tuple[str, ...]
    """The cameras it sees, in the order of its input features."""
    image_size: int | None
    """The square size its cameras must be rendered at (None: it sees none)."""
    task_text: str = ""
    """The task string it is conditioned on."""
    max_steps: int = SKILL_MAX_STEPS
    """Its step budget when it acts."""

    @classmethod
    def from_policy_config(cls, policy: str, policy_config: dict, task_text: str = "") -> "PolicySpec":
        """From lerobot's saved policy ``config.json`` (its ``input_features``)."""
        images = [(k, f) for k, f in policy_config.get("input_features", {}).items() if k.startswith("observation.images.")]
        return cls(
            policy=policy,
            cameras=tuple(k.split(".")[-1] for k, _ in images),
            image_size=int(images[0][1]["shape"][-1]) if images else None,
            task_text=task_text,
        )

    @classmethod
    def legacy(cls, config: dict, path: Path | None = None) -> "PolicySpec":
        """From the policy's own ``model/config.json`` in the bundle at ``path``."""
        if path is None:
            raise SkillSpecError("a lerobot policy bundle without a spec is read from its directory; give its path")
        from patchdata.models.bundle import MODEL_DIR

        policy_config = json.loads((Path(path) / MODEL_DIR / "config.json").read_text())
        return cls.from_policy_config(config.get("policy", ""), policy_config, config.get("task_text", ""))

    def check_render_size(self, size: int) -> None:
        """Refuse (one line) a render size other than the one the policy was trained on."""
        check_image_size("policy", "/".join(self.cameras), self.image_size, size)


SPECS: dict[str, type[BundleSpec]] = {
    "failure-map": FailureMapSpec,
    "initiation": InitiationSpec,
    "skill": SkillSpec,
    "imitation-forest": SkillSpec,
    "imitation-lerobot": PolicySpec,
    "dmp": DMPSpec,
}
"""Bundle model type -> its spec class (a VAE's contract is its skill's; a hybrid has parts)."""


def load_spec(path: Path) -> BundleSpec:
    """The spec of the bundle part at ``path`` (BundleError, one line, for a kind without one)."""
    from patchdata.models.bundle import BundleError, read_config

    doc = read_config(path)
    cls = SPECS.get(doc["model_type"])
    if cls is None:
        raise BundleError(f"{path} is a {doc['model_type']} bundle, which has no spec; give one of its parts ({', '.join(SPECS)})")
    return cls.from_bundle_config(doc["config"], Path(path))
