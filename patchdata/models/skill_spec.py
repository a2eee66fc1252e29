"""The contract between a trained skill and whatever runs it: what it reads, what it predicts.

The trainer writes a :class:`SkillSpec` into the skill's ``config.json`` (key ``spec``); the
evaluator builds the skill's inputs from it and nothing else, and renders the skill's camera
at exactly ``image_size`` -- a mismatch is refused with one line instead of resizing silently.
Bundles written before the spec existed get one built from their legacy keys.

Usage::

    spec = SkillSpec.from_bundle_config(read_config(bundle / "skill")["config"])
    spec.inputs, spec.camera, spec.image_size, spec.action_encoding
"""

from __future__ import annotations

from dataclasses import dataclass

from patchdata.config import DictConfig

SKILL_INPUTS = ("observation", "paper")
"""``observation``: the robot's own sensing (:data:`patchdata.models.features.SKILL_OBSERVATION_COLUMNS`)
to the setpoint's lead; ``paper``: [VAE z, end-effector pose] to the recorded action."""


class SkillSpecError(ValueError):
    """A skill cannot run as asked; the message names the mismatch and the fix."""


@dataclass(frozen=True)
class SkillSpec(DictConfig):
    """What a trained skill reads and predicts."""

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
    max_steps: int = 600
    """Its step budget when it acts."""

    def __post_init__(self) -> None:
        if self.inputs not in SKILL_INPUTS:
            raise SkillSpecError(f"unknown skill inputs {self.inputs!r}; one of {', '.join(SKILL_INPUTS)}")

    @property
    def reads_image(self) -> bool:
        """Whether the skill needs its camera rendered."""
        return self.camera is not None

    @classmethod
    def from_bundle_config(cls, config: dict) -> "SkillSpec":
        """The spec of a skill bundle's ``config`` (its ``spec``, or one built from legacy keys)."""
        if "spec" in config:
            return cls.from_dict(config["spec"])
        return cls(
            inputs="paper",
            columns=tuple(config.get("columns", ())),
            camera=config["camera"],
            image_size=int(config["image_size"]),
            frame=config.get("frame", "relative"),
            action_encoding=config.get("action_encoding"),
        )

    def check_render_size(self, size: int) -> None:
        """Refuse (one line) a render size other than the one the skill was trained on."""
        if self.image_size is not None and int(size) != int(self.image_size):
            raise SkillSpecError(
                f"the skill reads {self.camera} images of {self.image_size} px but the evaluation renders {size} px; "
                f"pass --camera-size {self.image_size} (a skill is never fed resized images)"
            )
