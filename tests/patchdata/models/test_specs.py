"""The bundles' contracts: what each part reads, the legacy keys old bundles are read from, and
a render size a skill or policy refuses."""

from __future__ import annotations

import json

import pytest

from patchdata.models.specs import (
    FAILURE_THRESHOLD,
    DMPSpec,
    FailureMapSpec,
    InitiationSpec,
    PolicySpec,
    SkillSpec,
    SkillSpecError,
    load_spec,
)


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


def test_every_bundle_kind_reads_its_legacy_keys_with_the_defaults_it_had():
    assert FailureMapSpec.from_bundle_config({}) == FailureMapSpec(features="relative", columns=(), threshold=FAILURE_THRESHOLD)
    fm = FailureMapSpec.from_bundle_config({"features": "world", "threshold": 0.5, "columns": ["x"]})
    assert (fm.features, fm.threshold, fm.columns) == ("world", 0.5, ("x",))
    assert InitiationSpec.from_bundle_config({"columns": ["x", "y"]}) == InitiationSpec(frame="relative", columns=("x", "y"))
    dmp = DMPSpec.from_bundle_config({"goal_in_target_frame": [0.0, 0.01, 0.02], "frames": 77, "dt": 0.05})
    assert dmp == DMPSpec(goal_in_target_frame=(0.0, 0.01, 0.02), frames=77, dt=0.05)


def test_a_written_spec_wins_over_the_legacy_keys_and_round_trips_through_json():
    for spec in (
        FailureMapSpec(features="relative", columns=("a", "b"), threshold=0.6),
        InitiationSpec(frame="world", columns=("x",)),
        DMPSpec(goal_in_target_frame=(0.1, 0.2, 0.3), frames=50, dt=0.05),
        PolicySpec(policy="act", cameras=("wrist",), image_size=64),
    ):
        config = {"threshold": 0.9, "frame": "relative", "spec": json.loads(json.dumps(spec.to_dict()))}
        assert type(spec).from_bundle_config(config) == spec


def test_a_lerobot_bundle_without_a_spec_reads_its_policys_input_features(tmp_path):
    features = {"observation.state": {"shape": [9]}, "observation.images.wrist": {"shape": [3, 96, 96]}, "observation.images.overhead": {"shape": [3, 96, 96]}}
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "config.json").write_text(json.dumps({"input_features": features}))
    spec = PolicySpec.from_bundle_config({"policy": "act"}, tmp_path)
    assert spec == PolicySpec(policy="act", cameras=("wrist", "overhead"), image_size=96)
    with pytest.raises(SkillSpecError, match="pass --camera-size 96"):
        spec.check_render_size(64)
    PolicySpec(policy="act", cameras=(), image_size=None).check_render_size(64)  # sees no camera


def test_load_spec_picks_the_spec_by_model_type(tmp_path):
    from patchdata.models.bundle import BundleError, write_bundle

    write_bundle(tmp_path / "fm", "failure-map", config={"features": "relative", "threshold": 0.75})
    assert load_spec(tmp_path / "fm") == FailureMapSpec(features="relative", columns=(), threshold=0.75)
    write_bundle(tmp_path / "vae", "vae", config={})
    with pytest.raises(BundleError, match="has no spec"):
        load_spec(tmp_path / "vae")
