"""Episodes without a plan, and joining the transition table to LeRobot frames by episode."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from patchdata.dataset import schema
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.readers import lerobot_episode_map, read_transitions
from patchdata.dataset.session import Session
from patchdata.dataset.validate import session_info
from recorders.config import RecorderConfig


@pytest.fixture(scope="module")
def obstacle_session(tmp_path_factory):
    """Two obstacle episodes, seed 0: in episode 0 the box stands too close to the piece for a plan."""
    from recorders.record import record_session

    root = tmp_path_factory.mktemp("identity") / "obstacle"
    record_session(root, RecorderConfig(episodes=2, obstacle=True, camera_size=32))
    return root


def test_an_episode_without_a_plan_is_a_demonstration_from_the_start(obstacle_session):
    session = Session(obstacle_session)
    first = read_episode(session.episode_paths()[0], with_images=False)
    assert first.summary["no_plan"] and first.summary["demo"] and not first.transitions
    assert first.n_frames > 0 and first.phase[0] == "expert_reset"
    assert [d["kind"] for d in first.decisions] == ["no_plan"]
    assert first.summary["reason"] != "hit_obstacle"
    info = session_info(obstacle_session)
    assert info["valid"], info["problems"]


def test_table_rows_join_lerobot_frames_by_patchdata_episode(obstacle_session):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    session = Session(obstacle_session)
    table = pd.read_parquet(session.transitions_path)
    dataset = LeRobotDataset(f"patchdata/{obstacle_session.name}", root=session.lerobot_root)
    frames = dataset.hf_dataset.to_pandas()
    scalar = lambda v: int(np.asarray(v).ravel()[0])  # noqa: E731
    frames["episode"] = frames[schema.EPISODE_FEATURE].map(scalar)
    frames["waypoint"] = frames["waypoint_index"].map(scalar)
    frames["anomaly_flag"] = frames["anomaly"].map(scalar)
    by_key = frames.set_index(["episode", "frame_index"])
    assert len(table)
    for row in table.itertuples():
        # a transition's row points at the frame whose observation is the state it ended in;
        # the frame before it drove to the transition's waypoint
        assert by_key.loc[(row.episode, row.frame_index - 1), "waypoint"] == row.waypoint_index
        if row.label == "unexpected" and (row.episode, row.frame_index) in by_key.index:
            assert by_key.loc[(row.episode, row.frame_index), "anomaly_flag"] == 1
    mapping = lerobot_episode_map(session)
    assert mapping == {0: 0, 1: 1}
    assert len(read_transitions(session)) == len(table)
