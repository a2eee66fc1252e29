"""An evaluated episode's ``/decision`` messages on the timeline and in the 3D scene, saved and live alike.

The evaluator does not exist yet: the session's episode is written again with decisions
added through ``EpisodeWriter.write_decision`` (``episode_tools.write_with_decisions``).
"""

from __future__ import annotations

import numpy as np
from episode_tools import evaluated_decisions, replay
from rrd_tools import rrd_column, rrd_rows, rrd_verify

from patchdata.viewer import entities as E


def test_decisions_file_passes_rerun_verify(decided_rrd, rerun_home):
    proc = rrd_verify(decided_rrd, rerun_home)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_decisions_are_on_the_timeline_with_what_was_decided(decided_rrd, episode):
    decisions = evaluated_decisions(episode)
    rows = rrd_rows(decided_rrd)
    assert rows[f"/{E.EVENTS_DECISIONS}"] == sorted(d["frame_index"] for d in decisions)
    texts = [t for _, row in rrd_column(decided_rrd, E.EVENTS_DECISIONS, "TextLog:text") for t in row]
    waypoint = decisions[0]["details"]["waypoint"]
    assert texts[0] == f"predicted failure at waypoint {waypoint}: probability 0.83 (std 0.07)"
    assert f"hand-over to skill at waypoint {waypoint}: predicted_failure" in texts
    assert any(t.startswith("initiation sample: skill starts at (") for t in texts)
    assert any(t.startswith("re-plan to initiation_sample") for t in texts)
    levels = [lvl for _, row in rrd_column(decided_rrd, E.EVENTS_DECISIONS, "TextLog:level") for lvl in row]
    assert levels.count("WARN") == 1
    ((frame, probability),) = rrd_column(decided_rrd, E.FAILURE_PROBABILITY, "Scalars:scalars")
    assert frame == decisions[0]["frame_index"] and probability == [0.83]


def test_decisions_are_marked_in_the_scene(decided_rrd, episode):
    decisions = {d["kind"]: d for d in evaluated_decisions(episode)}
    failure = decisions["predicted_failure"]
    ((frame, positions),) = rrd_column(decided_rrd, E.decision_entity("predicted_failure"), "Points3D:positions")
    target = next(wp["target"]["pos"] for wp in episode.plans[0]["plan"]["waypoints"] if wp["index"] == failure["details"]["waypoint"])
    assert frame == failure["frame_index"]
    np.testing.assert_allclose(positions[0], target, atol=1e-6)
    ((_, labels),) = rrd_column(decided_rrd, E.decision_entity("predicted_failure"), "Points3D:labels")
    assert labels == [f"failure p=0.83 at waypoint {failure['details']['waypoint']}"]
    ((frame, positions),) = rrd_column(decided_rrd, E.decision_entity("handover"), "Points3D:positions")
    np.testing.assert_allclose(positions[0], episode.state[frame, :3], atol=1e-6)  # at the end effector
    sample = decisions["initiation_sample"]["details"]["pose"]
    ((_, positions),) = rrd_column(decided_rrd, E.decision_entity("initiation_sample"), "Points3D:positions")
    np.testing.assert_allclose(positions[0], sample["pos"], atol=1e-6)
    ((_, vectors),) = rrd_column(decided_rrd, f"{E.decision_entity('initiation_sample')}/axes", "Arrows3D:vectors")
    from scipy.spatial.transform import Rotation

    np.testing.assert_allclose(np.array(vectors), 0.04 * Rotation.from_quat(sample["quat"]).as_matrix().T, atol=1e-6)
    assert f"/{E.decision_entity('replan')}" in rrd_rows(decided_rrd)


def test_live_logger_draws_the_same_entities_and_frames_as_the_saved_file(decided_rrd, episode, tmp_path):
    """Replayed through the live logger (as ``record --viz`` would send it), the episode with
    its decisions gives the same entities on the same frames as ``patchdata view``."""
    from patchdata.dataset.mcap_episode import EpisodeWriter
    from patchdata.viewer.episode_log import episode_fps, new_recording
    from patchdata.viewer.live import LiveEpisode, TeeWriter

    fps = episode_fps(episode)
    rec = new_recording(metadata=episode.metadata)
    live_rrd = tmp_path / "live.rrd"
    rec.save(live_rrd)
    with EpisodeWriter(tmp_path / "copy.mcap", fps=fps, metadata=episode.metadata) as writer:
        replay(TeeWriter(writer, LiveEpisode(rec, episode.metadata, fps)), episode, evaluated_decisions(episode))
    live, bulk = rrd_rows(live_rrd), rrd_rows(decided_rrd)
    assert set(live) == set(bulk)
    for entity in bulk:
        assert live[entity] == bulk[entity], entity
    for entity in (f"/{E.EVENTS_DECISIONS}", f"/{E.ROBOT_ARM}/robot0_link7", f"/{E.ROBOT_GHOST}/robot0_link7"):
        assert entity in live
