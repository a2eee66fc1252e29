"""The skill's contract: what a bundle's skill reads, and a render size it refuses."""

from __future__ import annotations

import pytest

from patchdata.models.skill_spec import SkillSpec, SkillSpecError


def test_a_legacy_bundle_gets_the_papers_spec_and_a_new_one_round_trips():
    legacy = SkillSpec.from_bundle_config({"camera": "wrist", "image_size": 128, "frame": "relative", "columns": ["z0", "rel_x"]})
    assert legacy.inputs == "paper" and legacy.reads_image and legacy.image_size == 128
    spec = SkillSpec(inputs="observation", columns=("rel_x",), camera=None, image_size=None, frame="relative", action_encoding="lead")
    assert SkillSpec.from_bundle_config({"spec": spec.to_dict()}) == spec
    assert not spec.reads_image


def test_a_skill_is_never_fed_resized_images():
    spec = SkillSpec.from_bundle_config({"camera": "wrist", "image_size": 128})
    spec.check_render_size(128)
    with pytest.raises(SkillSpecError, match="pass --camera-size 128"):
        spec.check_render_size(64)
    SkillSpec(inputs="observation", columns=(), camera=None, image_size=None, frame="relative", action_encoding=None).check_render_size(64)


def test_unknown_inputs_are_refused():
    with pytest.raises(SkillSpecError, match="unknown skill inputs"):
        SkillSpec(inputs="pixels", columns=(), camera=None, image_size=None, frame="relative", action_encoding=None)
