"""HG-DAgger (``record --mode corrections --expert keyboard``): a person takes over from the
learned skill and hands back; the episode round-trips through record -> view -> train.

One corrections episode of the shared tiny hybrid bundle (48 px) is recorded once for the
module through the recorder itself (:func:`eval.corrections.record_corrections`), with a
keyboard device fed by a script instead of a person at a window: Shift+T at the skill's
device read K, a raise and a step right, Shift+G at read M; then, after the piece touched down,
Shift+T again at read K2, holding the hand, and Shift+G at read M2.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from patchdata.cli import main
from patchdata.experts.teleop_keys import KeyboardDevice
from patchdata.vocabulary import DecisionKind, Phase

pytestmark = pytest.mark.slow

TRIAL = 1
K, M = 4, 44
"""Shift+T at the skill's device read K, Shift+G at read M (one read a control step)."""
K2, M2 = 75, 95
"""The second take-over: after the touch-down (the skill's frame 69 on this trial and seed)."""
PERSON_FRAMES = (M - K) + (M2 - K2)
BETA = 0.005
GRID = {"n_estimators": [10], "max_features": [1.0], "min_samples_leaf": [1], "max_depth": [8]}


class Script:
    """Taps keys at given device reads."""

    def __init__(self, taps) -> None:
        self.taps, self.reads = taps, 0

    def __call__(self, keys: KeyboardDevice) -> None:
        for key, shift in self.taps.get(self.reads, []):
            keys.tap(key, shift)
        self.reads += 1


@pytest.fixture(scope="module")
def takeover_session(hybrid_bundle, tmp_path_factory):
    """One HG-DAgger episode (trial 1, seed 0) of the shared hybrid bundle, 48 px."""
    from eval.corrections import record_corrections
    from recorders.config import RecorderConfig

    root = tmp_path_factory.mktemp("hg-dagger") / "hg-dagger-1"
    config = RecorderConfig(
        task="shape-insertion-v0",
        episodes=1,
        camera_size=48,
        seed=0,
        mode="corrections",
        expert="keyboard",
        noise=BETA,
        models=str(hybrid_bundle),
        trials=(TRIAL,),
    )
    keys = KeyboardDevice()
    taps = {K: [("t", True)], K + 14: [("up", True)], K + 30: [("right", False)], M: [("g", True)], K2: [("t", True)], M2: [("g", True)]}
    keys.feeders[:] = [Script(taps)]
    record_corrections(root, config, device=keys)
    return root


def _episode(root):
    from patchdata.dataset.mcap_episode import read_episode

    return read_episode(root / "episodes" / "episode_000000.mcap", with_images=False)


def test_the_frames_say_who_drove_and_the_persons_actions_were_executed(takeover_session):
    from patchdata.dataset.validate import session_info

    ep = _episode(takeover_session)
    phase = np.array(ep.phase)
    start = int(np.flatnonzero(phase == Phase.SKILL)[0])  # the skill's first frame: its first device read
    assert set(phase[:start]) <= {Phase.PLAN, Phase.REPLAN}
    assert list(phase[start : start + K]) == [Phase.SKILL] * K
    assert list(phase[start + K : start + M]) == [Phase.EXPERT_TAKEOVER] * (M - K)
    assert list(phase[start + M : start + K2]) == [Phase.SKILL] * (K2 - M)
    assert list(phase[start + K2 : start + M2]) == [Phase.EXPERT_TAKEOVER] * (M2 - K2)
    assert set(phase[start + M2 :]) == {Phase.SKILL}
    person = slice(start + K, start + M)
    intended, executed = ep.intended[person], ep.executed[person]
    steps = np.linalg.norm(intended[1:, :3], axis=1)
    taps = np.flatnonzero(steps > 1e-9) + 1
    assert len(taps) == 2 and np.allclose(steps[taps - 1], 0.01, atol=1e-6), steps  # the two key steps, 10 mm each
    assert intended[taps[0], 2] == pytest.approx(0.01, abs=1e-6)
    idle = [i for i in range(1, M - K) if i not in taps]
    np.testing.assert_array_equal(executed[idle], intended[idle])  # the hand held: no noise, no skill
    noise = executed[taps, :3] - intended[taps, :3]
    assert np.all(np.abs(noise) <= BETA + 1e-6) and np.abs(noise).max() > 1e-4  # DART noise on the person's steps
    skill = phase == Phase.SKILL
    np.testing.assert_array_equal(ep.executed[skill], ep.intended[skill])  # the skill drove unnoised
    decisions = [(d["frame_index"], d["kind"]) for d in ep.decisions if d["kind"] in (DecisionKind.TAKEOVER, DecisionKind.HAND_BACK)]
    assert decisions == [(start + f, kind) for f in (K, M, K2, M2) for kind in [DecisionKind.TAKEOVER if f in (K, K2) else DecisionKind.HAND_BACK]]
    held = slice(start + K2 + 1, start + M2)  # the second take-over: the person holds the hand
    np.testing.assert_array_equal(ep.intended[held, :3], 0.0)
    np.testing.assert_array_equal(ep.executed[held], ep.intended[held])

    manifest = json.loads((takeover_session / "manifest.json").read_text())
    assert manifest["config"]["expert"] == "keyboard" and manifest["config"]["noise"] == BETA
    entry = manifest["episodes"][0]
    assert entry["demo"] is False and entry["corrected_frames"] == PERSON_FRAMES
    assert ep.summary["takeovers"] == 2 and ep.summary["skill_frames"] == int(skill.sum())
    info = session_info(takeover_session)
    assert info["valid"], info["problems"]
    assert info["mode"] == "corrections" and info["expert"] == "keyboard" and info["corrected_frames"] == PERSON_FRAMES and info["demos"] == 0


def test_the_viewer_marks_the_persons_segment(takeover_session, tmp_path):
    from rerun.chunk import RrdReader

    from patchdata.dataset.mcap_episode import read_episode
    from patchdata.viewer import entities as E
    from patchdata.viewer.episode_log import save_episode

    ep = read_episode(takeover_session / "episodes" / "episode_000000.mcap")
    path = save_episode(ep, tmp_path / "episode.rrd")
    reader = RrdReader(path)
    values = []
    for chunk in reader.stream(store=reader.recordings()[0]):
        if chunk.entity_path == f"/{E.DRIVER}" and not chunk.is_static:
            batch = chunk.to_record_batch()
            if "Scalars:scalars" in batch.schema.names:
                values.extend(v[0] for v in batch.column("Scalars:scalars").to_pylist())
    drivers = np.array(values)
    assert len(drivers) == ep.n_frames
    phase = np.array(ep.phase)
    np.testing.assert_array_equal(drivers == 3, phase == Phase.EXPERT_TAKEOVER)  # the person's segment, marked
    np.testing.assert_array_equal(drivers == 1, phase == Phase.SKILL)
    assert E.phase_color(Phase.EXPERT_TAKEOVER) != E.phase_color(Phase.SKILL)


def test_train_uses_the_persons_frames_only_with_the_demonstrations(patch_session, takeover_session, hybrid_bundle, tmp_path):
    from patchdata.dataset import schema
    from patchdata.models.bundle import read_config, read_metrics
    from trainers.config import SkillJob
    from trainers.data import SKILL_CODE, demonstrations
    from trainers.jobs import Jobs
    from trainers.sessions import open_sessions
    from trainers.skill import skill_rows
    from trainers.train import train_all

    refs = open_sessions([patch_session, takeover_session])
    demos = demonstrations(refs)
    kinds = {schema.PHASES[c] for c in np.unique(demos.phase[demos.session == 1])}
    assert kinds == {Phase.SKILL, Phase.EXPERT_TAKEOVER}  # the skill's frames are read as context ...
    used = demos.take(skill_rows(demos, SkillJob().phases))
    assert set(np.unique(used.phase[used.session == 1])) == {schema.PHASES.index(Phase.EXPERT_TAKEOVER)}  # ... and never fit
    demo_frames = int((demonstrations(open_sessions([patch_session])).phase == SKILL_CODE).sum())
    out, _ = train_all(refs, [], Jobs(skill=SkillJob(param_grid=GRID)), tmp_path / "bundle", progress=False, imitation=False, paper_skill=False)
    skill = read_metrics(out / "skill")
    assert skill["frames"] == demo_frames + PERSON_FRAMES
    assert skill["corrected_frames"] == skill["takeover_frames"] == PERSON_FRAMES and skill["corrected_episodes"] == 1
    assert "expert_takeover" in skill["weighting"] and "weigh nothing" in skill["weighting"]
    # the initiation set and the failure map are the patch session's alone
    assert read_metrics(out / "initiation")["start_mean"] == pytest.approx(read_metrics(hybrid_bundle / "initiation")["start_mean"])
    assert {s["mode"] for s in read_config(out)["sessions"]} == {"patch", "corrections"}


def test_the_takeover_rows_replay_the_latch_from_the_skills_first_frame(patch_session, takeover_session):
    """A take-over frame's observation row is the skill's own live row: the touch-down latch
    runs over the skill's frames before the take-over too (the second take-over comes after the
    touch-down, which a latch over the person's frames alone would not have seen)."""
    from patchdata.dataset import schema
    from patchdata.models.features import SKILL_OBSERVATION_COLUMNS, TouchDown
    from trainers.data import demonstrations
    from trainers.sessions import open_sessions
    from trainers.skill import observation_rows

    ep = _episode(takeover_session)
    phase = np.array(ep.phase)
    ran = np.flatnonzero(np.isin(phase, [Phase.SKILL, Phase.EXPERT_TAKEOVER]))
    live = TouchDown.replay(ep.state[ran, 2], ep.contact[ran])[np.isin(phase[ran], [Phase.EXPERT_TAKEOVER])]
    demos = demonstrations(open_sessions([patch_session, takeover_session]))
    mine = demos.take(demos.session == 1)
    rows = observation_rows(mine)[mine.phase == schema.PHASES.index(Phase.EXPERT_TAKEOVER)]

    cols = [SKILL_OBSERVATION_COLUMNS.index("touched"), SKILL_OBSERVATION_COLUMNS.index("sink")]
    np.testing.assert_allclose(rows[:, cols], live, atol=1e-9)
    assert live[:, 0].sum() == M2 - K2, "the second take-over's frames are after the touch-down"
    alone = TouchDown.replay(ep.state[phase == Phase.EXPERT_TAKEOVER, 2], ep.contact[phase == Phase.EXPERT_TAKEOVER])
    assert not np.allclose(alone, live), "a latch over the person's frames alone differs: the context matters"


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--expert", "keyboard", "--workers", "2"], "one episode at a time"),
        (["--expert", "keyboard"], "needs a display"),
    ],
)
def test_bad_person_corrections_input_is_one_line_and_writes_nothing(extra, needle, hybrid_bundle, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    argv = ["record", "--mode", "corrections", "--models", str(hybrid_bundle), "--episodes", "1", "--out", "x", *extra]
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert needle in err
    assert not (tmp_path / "x").exists()


def test_a_persons_corrections_resume_with_the_person(takeover_session):
    from patchdata.dataset.session import resume_command

    manifest = json.loads((takeover_session / "manifest.json").read_text())
    assert "--expert keyboard" in resume_command(takeover_session, manifest["config"])
