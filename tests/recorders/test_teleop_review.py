"""A human demonstration is kept only when accepted: the recorder's episodes and the dataset.

Two full-demo episodes are recorded through the recorder's EpisodeRunner with a keyboard
device fed by a script (no window): in episode 0 the operator redoes the first take and
accepts the second; in episode 1 they discard their take. The LeRobot dataset is then
built from the episode files as the recorder does.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from patchdata.dataset import schema
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.session import Session, rebuild_derived
from patchdata.experts.teleop_keys import KeyboardDevice
from patchdata.vocabulary import DecisionKind
from recorders.config import RecorderConfig
from recorders.episode import EpisodeRunner

pytestmark = pytest.mark.slow

CONFIG = RecorderConfig(episodes=2, mode="full-demo", expert="keyboard", camera_size=48, use_videos=False, seed=0)
UP = ("up", True, False)
TAKES = {
    # episode 0: take 1 lifts 3 cm and is redone; take 2 lifts 2 cm, marks the skill, is kept
    # (a tap waits until the hand has stopped after the one before: at most 24 steps)
    0: {2: [UP] * 3, 80: [("r", True, False)], 81: [("r", True, False)], 100: [UP] * 2, 160: [("m", True, False)], 170: [("enter", False, False)]},
    # episode 1: one take, discarded with two presses of Delete
    1: {2: [UP] * 4, 110: [("delete", False, False)], 111: [("delete", False, False)]},
}


class Script:
    """Taps keys at given device reads, counted over the whole episode."""

    def __init__(self, taps) -> None:
        self.taps, self.reads = taps, 0

    def __call__(self, keys: KeyboardDevice) -> None:
        for key, shift, ctrl in self.taps.get(self.reads, []):
            keys.tap(key, shift, ctrl)
        self.reads += 1


@pytest.fixture(scope="module")
def reviewed_session(tmp_path_factory):
    from patchdata.tasks import make

    root = tmp_path_factory.mktemp("teleop") / "reviewed"
    session = Session(root)
    session.episode_dir.mkdir(parents=True)
    task = make("shape-insertion", camera_height=48, camera_width=48)
    try:
        keys = KeyboardDevice()
        runner = EpisodeRunner(task, CONFIG, device=keys)
        attachments = runner.config_attachment()
        for episode, taps in TAKES.items():
            keys.feeders[:] = [Script(taps)]
            runner.run(episode, session.episode_path(episode), attachments)
    finally:
        task.close()
    rebuild_derived(session, CONFIG.to_dict(), task.config.control_freq)
    return session


def _expert(ep) -> np.ndarray:
    return np.array([p.startswith("expert_") for p in ep.phase])


def test_an_accepted_demonstration_is_stored_and_marked(reviewed_session):
    ep = read_episode(reviewed_session.episode_path(0))
    assert ep.summary["review"] == "accepted" and ep.summary["redos"] == 1 and ep.summary["demo"]
    expert = _expert(ep)
    # only the second take: its anchor step, one step per read from read 82 (after the redo
    # at read 81) to read 169; Shift+M at read 160 starts the skill; Enter at read 170 keeps it
    phases = [p for p, e in zip(ep.phase, expert) if e]
    assert phases == ["expert_reset"] * (1 + 160 - 82) + ["expert_skill"] * (170 - 160)
    raised = ep.intended[expert][1:, 2].sum()
    assert raised == pytest.approx(0.02, abs=1e-6), "the kept take raised the hand 2 cm (the redone one 3 cm)"
    reviews = [(d["frame_index"], d["details"]["verdict"]) for d in ep.decisions if d["kind"] == DecisionKind.REVIEW]
    first = int(np.argmax(expert))
    assert reviews == [(first, "redo"), (first, "accept")]
    # the kept take starts from the hand-over state: the state after the last plan frame
    assert ep.n_frames == first + expert.sum()


def test_a_discarded_demonstration_never_enters_the_dataset(reviewed_session):
    ep = read_episode(reviewed_session.episode_path(1))
    assert ep.summary["review"] == "discarded" and ep.summary["redos"] == 0 and not ep.summary["demo"]
    assert not _expert(ep).any() and set(ep.phase) == {"plan"}
    assert [d["details"]["verdict"] for d in ep.decisions if d["kind"] == DecisionKind.REVIEW] == ["discard"]
    # the outcome is judged where the plan left the piece (lifted in the hand), not after the take
    assert ep.summary["outcome"] == "failure" and ep.summary["details"]["height_above_floor_m"] > 0.03


def test_the_lerobot_dataset_holds_the_accepted_demonstration_only(reviewed_session):
    files = sorted((reviewed_session.lerobot_root / "data").rglob("*.parquet"))
    frames = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    episodes = {n: read_episode(reviewed_session.episode_path(n), with_images=False) for n in TAKES}
    assert len(frames) == sum(ep.n_frames for ep in episodes.values())
    expert_codes = {schema.PHASES.index("expert_reset"), schema.PHASES.index("expert_skill")}
    number = frames[schema.EPISODE_FEATURE].map(lambda v: int(np.asarray(v).reshape(-1)[0]))
    phase = frames["phase"].map(lambda v: int(np.asarray(v).reshape(-1)[0]))
    assert phase[number == 0].isin(expert_codes).sum() == _expert(episodes[0]).sum() > 0
    assert not phase[number == 1].isin(expert_codes).any()
