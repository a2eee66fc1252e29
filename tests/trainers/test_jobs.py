"""Every trainer fits on a small real session and its model round-trips through its bundle
with identical predictions; the failure map beats chance on held-out episodes; the DMP
reproduces its demonstration; the skill's CV folds are grouped by episode."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from patchdata.models.bundle import describe, load_model, load_parts, read_config, read_metrics
from patchdata.models.specs import FailureMapSpec, InitiationSpec, SkillSpec, load_spec
from trainers.config import DMPJob, FailureMapJob, ImitationJob, SkillJob, VAEJob
from trainers.data import demonstrations, failure_table
from trainers.jobs import Jobs, run_job
from trainers.train import train_all

pytestmark = pytest.mark.slow  # the fixtures record sessions

TINY_VAE = VAEJob(camera="wrist", epochs=2, augment=2, max_frames=64, batch_size=32)
TINY_GRID = {"n_estimators": [10], "max_features": [1.0, "sqrt"], "min_samples_leaf": [1, 3], "max_depth": [8]}
TINY = Jobs(vae=TINY_VAE, skill=SkillJob(param_grid=TINY_GRID), imitation=ImitationJob(cv_folds=2))


def sessions(refs):
    return [r.to_dict() for r in refs]


@pytest.fixture(scope="module")
def vae_result(refs):
    return run_job("vae", refs, TINY, progress=False)


def test_failure_map_beats_chance_on_held_out_episodes(refs, tmp_path):
    from trainers.failure import grouped_auc, table_features

    table = failure_table(refs)
    heldout = grouped_auc(table, "relative", FailureMapJob())
    assert heldout["folds"] == len(np.unique(table.groups))
    assert heldout["auc"] > 0.5
    result = run_job("failure-map", refs, TINY, progress=False)
    path = result.save(tmp_path / "fm", sessions(refs))
    loaded = load_model(path)
    X = table_features(table, "relative")
    mean, std = result.model.predict(X, return_std=True)
    mean2, std2 = loaded.predict(X, return_std=True)
    assert np.array_equal(mean, mean2) and np.array_equal(std, std2)
    assert np.array_equal(result.model.predict_failure(X), loaded.predict_failure(X))
    assert (path / "failure_map.png").exists()
    config = read_config(path)
    assert config["config"]["features"] == "relative" and config["sessions"][0]["fingerprint"] == refs[0].fingerprint
    assert load_spec(path) == FailureMapSpec(features="relative", columns=tuple(config["config"]["columns"]), threshold=FailureMapJob().threshold)
    assert read_metrics(path)["heldout_auc"] == pytest.approx(heldout["auc"])


def test_vae_round_trips(refs, vae_result, tmp_path):
    path = vae_result.save(tmp_path / "vae", sessions(refs))
    loaded = load_model(path)
    images = demonstrations(refs).images(refs, "wrist", progress=False)[:16]
    assert np.array_equal(vae_result.model.transform(images), loaded.transform(images))
    assert {"vae_reconstructions.png", "vae_loss.png", "vae_latent.png"} <= {p.name for p in path.iterdir()}
    assert len(read_metrics(path)["latent_std"]) == 5


def test_the_observation_skill_reads_its_spec_and_reports_its_phases(refs, tmp_path):
    from patchdata.models.features import SKILL_OBSERVATION_COLUMNS
    from trainers.skill import observation_rows, skill_rows

    result = run_job("skill", refs, TINY, progress=False)
    path = result.save(tmp_path / "skill-observation", sessions(refs))
    assert read_config(path)["parts"] == []  # no VAE: it reads no image
    spec = SkillSpec.from_bundle_config(read_config(path)["config"])
    assert spec.inputs == "observation" and spec.camera is None and spec.columns == SKILL_OBSERVATION_COLUMNS
    demos = demonstrations(refs)
    X = observation_rows(demos.take(skill_rows(demos, ("expert_skill",))))
    assert np.array_equal(result.model.predict(X), load_model(path).predict(X))
    metrics = read_metrics(path)
    assert set(metrics["heldout_by_phase"]) <= {"approach", "slide", "release", "retreat"} and metrics["heldout_by_phase"]
    assert metrics["representation"]["frame_error_rms_mm"] >= 0
    assert "held-out" in describe(path) and "skill spec: inputs=observation" in describe(path)


def test_the_gripper_agreement_compares_the_executed_commands():
    """A retreat frame's target is "hold the release opening" (0): a prediction that opens
    executes as that hold, so it agrees; a prediction that closes does not."""
    from patchdata.models.features import SKILL_COLUMN, SKILL_OBSERVATION_COLUMNS
    from trainers.skill import phase_errors

    X = np.zeros((3, len(SKILL_OBSERVATION_COLUMNS)))
    X[:, SKILL_COLUMN["gripper_width"]] = [0.03, 0.03, 0.03]
    y = np.zeros((3, 5))
    predicted = y.copy()
    predicted[:, 4] = [-0.2, -1.0, 0.6]
    assert phase_errors(X, y, predicted)["retreat"]["gripper_agreement"] == pytest.approx(2 / 3)


def test_skill_uses_grouped_folds_and_round_trips(refs, vae_result, tmp_path):
    from trainers.skill import latents, skill_inputs_of, skill_rows

    result = run_job("skill", refs, replace(TINY, skill=replace(TINY.skill, inputs="paper")), vae=vae_result, progress=False)
    model = result.model
    demos = demonstrations(refs)
    groups = demos.take(skill_rows(demos, ("expert_skill",))).groups
    assert len(model.cv_test_groups_) == min(3, len(np.unique(groups)))
    for test, train in zip(model.cv_test_groups_, model.cv_train_groups_):
        assert not set(test) & set(train)  # no episode on both sides of a fold
        assert set(test) | set(train) == set(np.unique(groups).tolist())
    path = result.save(tmp_path / "skill", sessions(refs))
    assert read_config(path)["parts"] == ["vae"]
    loaded = load_model(path)
    vae = load_model(path / "vae")
    sub = demos.take(skill_rows(demos, ("expert_skill",)))
    X = skill_inputs_of(sub, latents(refs, sub, vae, "wrist", 48), "relative")
    assert np.array_equal(model.predict(X), loaded.predict(X))
    assert (path / "skill_cv.png").exists()


def test_initiation_set_round_trips(refs, tmp_path):
    from trainers.skill import initiation_states

    result = run_job("initiation", refs, TINY, progress=False)
    path = result.save(tmp_path / "init", sessions(refs))
    loaded = load_model(path)
    states = initiation_states(demonstrations(refs), "relative")
    assert np.array_equal(result.model.mahalanobis(states), loaded.mahalanobis(states))
    assert result.model.contains(states).all()
    assert np.allclose(result.model.sample(4, 0), loaded.sample(4, 0))
    assert load_spec(path) == InitiationSpec(frame="relative", columns=tuple(read_config(path)["config"]["columns"]))


def test_initiation_states_convert_back_to_the_world(refs):
    from trainers.skill import initiation_states, initiation_to_world

    demos = demonstrations(refs)
    rel, world = initiation_states(demos, "relative"), initiation_states(demos, "world")
    starts = demos.take(demos.skill_starts())
    for i in range(len(rel)):
        back = initiation_to_world(rel[i], starts.target_pos[i], starts.target_yaw[i])[0]
        assert np.allclose(back[:3], world[i, :3], atol=1e-9)
        assert abs(abs(np.dot(back[3:7], world[i, 3:7])) - 1) < 1e-6  # float32 recordings


def test_dmp_reproduces_its_demonstration(full_refs, tmp_path):
    from patchdata.models import DMP
    from trainers.baselines import dmp_episode, transport_and_insert
    from trainers.data import _episode_frames

    result = run_job("dmp", full_refs, TINY, progress=False)
    s, e, _ = dmp_episode(full_refs, DMPJob())
    demo = _episode_frames(s, full_refs[s], e, whole_episode=False)
    traj = demo.take(transport_and_insert(demo)).eef_pos
    unit = DMP(amplitude_scale=(1.0, 1.0, 1.0)).fit(traj, dt=0.05).rollout(traj[0], traj[-1])
    assert np.sqrt(np.mean((unit - traj) ** 2)) < 0.003  # the shape, within 3 mm
    paper = result.model.rollout(traj[0], traj[-1])
    assert np.sqrt(np.mean((paper[:, :2] - traj[:, :2]) ** 2)) < 0.003  # x, y as demonstrated
    assert np.linalg.norm(paper[-1] - traj[-1]) < 0.005  # z scaled by 0.5, still ends at the goal
    goal = traj[-1] + np.array([0.04, -0.03, 0.0])
    moved = result.model.rollout(traj[0], goal)
    assert np.linalg.norm(moved[-1] - goal) < 0.005
    path = result.save(tmp_path / "dmp", sessions(full_refs))
    assert np.array_equal(load_model(path).rollout(traj[0], goal), moved)
    assert read_config(path)["config"]["episode"] == e
    spec = load_spec(path)
    assert spec.frames == len(traj) and spec.dt == pytest.approx(1.0 / full_refs[s].fps)


def test_imitation_forest_round_trips(full_refs, tmp_path):
    jobs = replace(TINY, imitation=ImitationJob(cv_folds=2, camera="wrist"))
    result = run_job("imitation", full_refs, jobs, progress=False)
    path = result.save(tmp_path / "il", sessions(full_refs))
    assert read_config(path)["model_type"] == "imitation-forest"
    assert load_spec(path) == SkillSpec.from_bundle_config(read_config(path)["config"]) and load_spec(path).camera == "wrist"
    demos = demonstrations(full_refs, whole_episode=True)
    from trainers.skill import latents, skill_inputs_of

    X = skill_inputs_of(demos, latents(full_refs, demos, load_model(path / "vae"), "wrist", 48), "relative")
    assert np.array_equal(result.model.predict(X), load_model(path).predict(X))
    import json

    manifest = json.loads((full_refs[0].root / "manifest.json").read_text())
    assert len(X) == sum(e["frames"] for e in manifest["episodes"] if e["demo"])  # every frame of the episode
    assert read_metrics(path)["frames"] == len(X)


def test_train_all_writes_one_bundle_of_parts(refs, full_refs, tmp_path):
    path, timings = train_all(refs, full_refs, TINY, tmp_path / "hybrid", progress=False, imitation=False)
    config = read_config(path)
    assert config["model_type"] == "hybrid"
    assert config["parts"] == ["dmp", "failure_map", "initiation", "skill", "skill_paper", "vae"]
    parts = load_parts(path)
    assert set(parts) == set(config["parts"])
    assert read_config(path / "dmp")["sessions"][0]["mode"] == "full-demo"
    assert read_config(path / "skill")["sessions"][0]["mode"] == "patch"
    text = describe(path)
    assert "failure-map" in text and "trained on" in text and refs[0].fingerprint in text
    assert set(timings) >= {"failure_map", "vae", "skill", "skill_paper", "initiation", "dmp", "total"}
