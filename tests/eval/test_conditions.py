"""The condition registry: one class per condition, every name form parsed, the results files'
fields unchanged, the help listing generated from it."""

from __future__ import annotations

import subprocess
import sys

import pytest

from eval.conditions import CONDITIONS, Condition, ConditionError, condition_names, parse_condition
from eval.protocol import Cell

STORED = {
    # name -> the fields every results file and manifest records (Cell.to_dict), as before the registry
    "planner": {"kind": "planner", "demos": None, "variant": None, "learned": True, "deployable": True},
    "hybrid": {"kind": "hybrid", "demos": None, "variant": None, "learned": True, "deployable": True},
    "hybrid-5": {"kind": "hybrid", "demos": 5, "variant": None, "learned": True, "deployable": True},
    "hybrid-paper": {"kind": "hybrid", "demos": None, "variant": "paper", "learned": True, "deployable": True},
    "expert-observed": {"kind": "hybrid", "demos": None, "variant": "expert-observed", "learned": False, "deployable": True},
    "expert-true": {"kind": "hybrid", "demos": None, "variant": "expert-true", "learned": False, "deployable": False},
    "dmp": {"kind": "dmp", "demos": None, "variant": None, "learned": True, "deployable": True},
    "imitation": {"kind": "imitation", "demos": None, "variant": None, "learned": True, "deployable": True},
}


@pytest.mark.parametrize("name", sorted(STORED))
def test_every_condition_keeps_its_stored_fields(name):
    row = Cell("shape-insertion-v0", False, parse_condition(name)).to_dict()
    assert {k: row[k] for k in STORED[name]} == STORED[name]
    assert row["condition"] == name


@pytest.mark.parametrize("key", list(CONDITIONS))
def test_every_registered_class_is_complete(key):
    cls = CONDITIONS[key]
    assert issubclass(cls, Condition) and cls.key == key and cls.summary and cls.kind
    condition = cls(key)
    assert parse_condition(f" {key} ") == condition
    assert condition.needs_models == bool(cls.parts)


@pytest.mark.parametrize("name", ["planer", "planner-3", "hybrid-paper-5", "dmp-2", "hybrid-", "Hybrid", ""])
def test_unknown_names_are_refused_with_every_form(name):
    with pytest.raises(ConditionError) as info:
        parse_condition(name)
    assert str(info.value).endswith("use planner, hybrid, hybrid-N (N demonstrations), hybrid-paper, expert-observed, expert-true, dmp or imitation")


def test_the_sweep_form_is_the_hybrid_on_n_demonstrations(tmp_path):
    condition = parse_condition("hybrid-10")
    assert type(condition) is CONDITIONS["hybrid"] and condition.demos == 10
    assert condition.bundle_path(tmp_path) == tmp_path / "sweep" / "demos-10"
    (tmp_path / "extra" / "demos-10").mkdir(parents=True)
    assert condition.bundle_path(tmp_path, [tmp_path / "extra"]) == tmp_path / "extra" / "demos-10"
    with pytest.raises(ConditionError, match="train all --session SESSION --demos 10"):
        parse_condition("hybrid-10").check_models(tmp_path / "missing", "shape-insertion-v0")


def test_the_planner_needs_no_models(tmp_path):
    planner = parse_condition("planner")
    planner.check_models(tmp_path / "none", "shape-insertion-v0")
    assert planner.load_models(None, "shape-insertion-v0") is None


def test_learned_conditions_ask_for_a_bundle():
    with pytest.raises(ConditionError, match="pass --models DIR"):
        parse_condition("dmp").load_models(None, "shape-insertion-v0")


def test_a_missing_part_names_how_to_train_it(tmp_path):
    from patchdata.models.bundle import write_bundle

    part = write_bundle(tmp_path / "part", "dmp", config={"frames": 3})  # any single-model bundle
    bundle = write_bundle(tmp_path / "fm-only", "hybrid", parts={"failure_map": part})
    with pytest.raises(ConditionError, match=r"no dmp part, which condition dmp needs \(train all with --full-demo-session"):
        parse_condition("dmp").check_models(bundle, "shape-insertion-v0")
    with pytest.raises(ConditionError, match=r"no initiation, skill_paper part, which condition hybrid-paper needs \(train all writes it"):
        parse_condition("hybrid-paper").check_models(bundle, "shape-insertion-v0")
    with pytest.raises(ConditionError, match=r"no skill, initiation part, which condition expert-true needs$"):
        parse_condition("expert-true").check_models(bundle, "shape-insertion-v0")


def test_an_imitation_policy_is_never_fed_resized_images(tmp_path):
    from patchdata.models.bundle import write_bundle

    legacy = {"camera": "wrist", "image_size": 128, "frame": "relative", "policy": "forest"}  # written before the spec
    part = write_bundle(tmp_path / "imitation", "imitation-forest", config=legacy)
    bundle = write_bundle(tmp_path / "bundle", "hybrid", parts={"imitation": part})
    imitation = parse_condition("imitation")
    imitation.check_models(bundle, "shape-insertion-v0", camera_size=128)
    with pytest.raises(ConditionError, match=r"imitation: the skill reads wrist images of 128 px but the evaluation renders 64 px; pass --camera-size 128"):
        imitation.check_models(bundle, "shape-insertion-v0", camera_size=64)


def test_imitation_reads_a_bare_policy_bundle(tmp_path):
    from patchdata.models.bundle import write_bundle

    spec = {"camera": "wrist", "image_size": 64, "frame": "relative", "policy": "forest"}
    bare = write_bundle(tmp_path / "act-10", "imitation-forest", config=spec, sessions=[{"task": "shape-insertion-v0"}])
    imitation = parse_condition("imitation")
    imitation.check_models(bare, "shape-insertion-v0", camera_size=64)
    assert imitation.policy_path(bare) == bare
    with pytest.raises(ConditionError, match=r"act-10: the skill reads wrist images of 64 px but the evaluation renders 128 px; pass --camera-size 64"):
        imitation.check_models(bare, "shape-insertion-v0", camera_size=128)
    with pytest.raises(ConditionError, match=r"trained on shape-insertion-v0 sessions, not door-opening-v0"):
        imitation.check_models(bare, "door-opening-v0")
    other = write_bundle(tmp_path / "dmp", "dmp", config={"frames": 3})
    with pytest.raises(
        ConditionError, match=r"is a dmp bundle; condition imitation needs a bundle written by `patchdata train all` or by `patchdata train imitation`"
    ):
        imitation.check_models(other, "shape-insertion-v0")


def test_eval_help_lists_the_registry():
    out = subprocess.run([sys.executable, "-m", "patchdata", "eval", "--help"], capture_output=True, text=True, timeout=120, check=True).stdout
    for name in condition_names():
        assert f"\n  {name} " in out, name
