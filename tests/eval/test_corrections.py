"""Corrections (DAgger, ``record --mode corrections``): the learned skill drives, the
observation-only demonstrator labels; the episodes round-trip through ``train``.

One corrections episode of the shared tiny hybrid bundle (48 px) is recorded once for the
module; training reuses the shared patch session.
"""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from patchdata.cli import main

TRIAL = 1
GRID = {"n_estimators": [10], "max_features": [1.0], "min_samples_leaf": [1], "max_depth": [8]}


@pytest.fixture(scope="module")
def corrections_session(hybrid_bundle, tmp_path_factory):
    """One corrections episode (trial 1, seed 0) of the shared hybrid bundle, 48 px."""
    from eval.corrections import record_corrections
    from recorders.config import RecorderConfig

    root = tmp_path_factory.mktemp("corrections") / "corrections-1"
    config = RecorderConfig(
        task="shape-insertion-v0",
        episodes=1,
        camera_size=48,
        seed=0,
        mode="corrections",
        expert="observed",
        noise=0.0,
        models=str(hybrid_bundle),
        trials=(TRIAL,),
    )
    record_corrections(root, config)
    return root


def _episode(root):
    from patchdata.dataset.mcap_episode import read_episode

    return read_episode(root / "episodes" / "episode_000000.mcap", with_images=False)


def test_a_corrections_episode_is_an_ordinary_session_episode(corrections_session):
    from patchdata.dataset.validate import session_info

    manifest = json.loads((corrections_session / "manifest.json").read_text())
    assert manifest["config"]["mode"] == "corrections" and manifest["config"]["models"]
    assert manifest["config"]["noise"] == 0.0
    entry = manifest["episodes"][0]
    assert entry["trial"] == TRIAL and entry["demo"] is False
    ep = _episode(corrections_session)
    corrected = np.flatnonzero(np.array(ep.phase) == "skill_corrected")
    assert corrected.size > 0 and entry["corrected_frames"] == corrected.size == ep.summary["corrected_frames"]
    assert "skill" not in ep.phase and "expert_skill" not in ep.phase  # who drove is the new phase
    assert ep.phase[0] in ("plan", "replan")
    # the learner drove: the executed actions are the skill's, not the labels
    assert not np.allclose(ep.intended[corrected], ep.executed[corrected])
    info = session_info(corrections_session)
    assert info["valid"], info["problems"]
    assert info["mode"] == "corrections" and info["corrected_frames"] == corrected.size and info["demos"] == 0


def test_the_labels_are_the_demonstrators_action_for_the_logged_observation(corrections_session):
    from patchdata.experts.observed import SearchConfig, search_action
    from patchdata.geometry import Pose
    from patchdata.models.features import TouchDown
    from patchdata.tasks.base import Observation
    from patchdata.tasks.board import PIECES, trials

    ep = _episode(corrections_session)
    rows = np.flatnonzero(np.array(ep.phase) == "skill_corrected")
    shape = trials()[TRIAL].shape
    latch, config = TouchDown(), SearchConfig()
    errors = []
    for i in rows:  # the latch runs from the skill's first frame, as it did live
        tf = ep.transforms[i]
        objects = {k[len("perceived/") :]: Pose.of(p, q) for k, (p, q) in tf.items() if k.startswith("perceived/")}
        pos, quat = tf["eef"] if "eef" in tf else (ep.state[i, 0:3], ep.state[i, 3:7])
        obs = Observation(
            np.asarray(pos, float),
            np.asarray(quat, float),
            float(ep.state[i, 7]),
            bool(ep.contact[i]),
            np.asarray(ep.force[i], float),
            np.asarray(ep.joint_pos[i], float),
            objects,
            np.asarray(ep.commanded_pos[i], float),
        )
        _, action = search_action(obs, f"slot/{shape}", (f"piece/{shape}", PIECES[shape].yaw_period), latch, config)
        errors.append(np.abs(action - ep.intended[i]).max())
    errors = np.array(errors)
    assert errors[:5].max() < 1e-4, errors[:5]
    assert np.mean(errors < 1e-4) > 0.95, np.sort(errors)[-5:]


def test_train_uses_the_corrected_frames_with_the_demonstrations(patch_session, corrections_session, hybrid_bundle, tmp_path):
    from patchdata.models.bundle import read_config, read_metrics
    from trainers.config import SkillJob
    from trainers.data import SKILL_CODE, demonstrations
    from trainers.jobs import Jobs
    from trainers.sessions import open_sessions
    from trainers.train import train_all

    refs = open_sessions([patch_session, corrections_session])
    corrected = int(json.loads((corrections_session / "manifest.json").read_text())["episodes"][0]["corrected_frames"])
    patch_demos = demonstrations(open_sessions([patch_session]))
    demo_frames = int((patch_demos.phase == SKILL_CODE).sum())
    out, _ = train_all(refs, [], Jobs(skill=SkillJob(param_grid=GRID)), tmp_path / "bundle", progress=False, imitation=False, paper_skill=False)
    skill = read_metrics(out / "skill")
    assert skill["frames"] == demo_frames + corrected
    assert skill["corrected_frames"] == corrected and skill["corrected_episodes"] == 1
    assert skill["demonstrations"] == np.unique(patch_demos.groups[patch_demos.phase == SKILL_CODE]).size
    # the initiation set and the failure map are the patch session's alone
    assert read_metrics(out / "initiation")["start_mean"] == pytest.approx(read_metrics(hybrid_bundle / "initiation")["start_mean"])
    assert read_metrics(out / "failure_map").get("transitions") == read_metrics(hybrid_bundle / "failure_map").get("transitions")
    assert {s["mode"] for s in read_config(out)["sessions"]} == {"patch", "corrections"}


def test_training_refuses_a_corrections_session_alone_where_it_cannot_help(corrections_session):
    from trainers.sessions import DataError, open_sessions
    from trainers.jobs import Jobs, run_job

    refs = open_sessions([corrections_session])
    for job in ("failure-map", "initiation"):
        with pytest.raises(DataError, match="needs a patch session") as exc:
            run_job(job, refs, Jobs(), progress=False)
        assert "\n" not in str(exc.value)
    with pytest.raises(DataError, match="corrections mode"):
        run_job("imitation", refs, Jobs(), progress=False)


@pytest.fixture()
def paper_skill_bundle(hybrid_bundle, tmp_path):
    """A copy of the hybrid bundle whose skill claims the paper's formulation."""
    path = tmp_path / "paper-skill"
    shutil.copytree(hybrid_bundle, path)
    file = path / "skill" / "config.json"
    doc = json.loads(file.read_text())
    doc["config"]["spec"]["inputs"] = "paper"
    file.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize(
    "extra, needle",
    [
        ([], "needs --models BUNDLE"),
        (["--models", "{paper}"], "train the bundle with --skill-inputs observation"),
        (["--models", "{bundle}", "--expert", "keyboard", "--workers", "2"], "one episode at a time"),
        (["--models", "{bundle}", "--expert", "scripted"], "cannot label the skill's states"),
        (["--models", "{missing}"], "not a model bundle"),
        (["--models", "{bundle}", "--noise", "0.005"], "corrections add no DART noise"),
    ],
)
def test_bad_corrections_input_is_one_line_and_writes_nothing(extra, needle, hybrid_bundle, paper_skill_bundle, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    names = {"paper": str(paper_skill_bundle), "bundle": str(hybrid_bundle), "missing": str(tmp_path / "nope")}
    argv = ["record", "--mode", "corrections", "--episodes", "1", "--out", "x", *[a.format(**names) for a in extra]]
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert needle in err
    assert not (tmp_path / "x").exists()


def test_models_outside_corrections_mode_is_one_line(hybrid_bundle, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(["record", "--models", str(hybrid_bundle), "--episodes", "1", "--out", "x"]))
    assert exc.value.code == 2
    assert "--mode corrections only" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_resume_keeps_the_bundle(corrections_session, hybrid_bundle, tmp_path):
    from patchdata.dataset.session import SessionError
    from recorders.config import RecorderConfig
    from recorders.record import prepare_session

    config = RecorderConfig(
        task="shape-insertion-v0", episodes=2, camera_size=48, mode="corrections", expert="observed", noise=0.0, models=str(hybrid_bundle), trials=(TRIAL,)
    )
    _, effective, todo = prepare_session(corrections_session, config, resume=True)
    assert todo == [1] and effective.mode == "corrections" and effective.models == str(hybrid_bundle)
    with pytest.raises(SessionError, match="resume it with --models"):
        prepare_session(corrections_session, RecorderConfig.from_dict({**config.to_dict(), "models": str(tmp_path / "other")}), resume=True)


def test_record_help_explains_corrections(capsys):
    with pytest.raises(SystemExit):
        main(["record", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--mode corrections --models BUNDLE" in out and "skill_corrected" in out
    assert "HG-DAgger" in out and "Shift+T takes over" in out and "expert_takeover" in out and "not supported yet" not in out
