"""The loggers: bulk columns carry the episode's values; the live stream matches the bulk file."""

from __future__ import annotations

import numpy as np
from rrd_tools import rrd_rows, rrd_static, rrd_verify

from patchdata.viewer import entities as E


def _column(path, entity: str, component: str) -> list:
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    values = []
    for chunk in reader.stream(store=reader.recordings()[0]):
        if chunk.entity_path == f"/{entity}" and not chunk.is_static:
            batch = chunk.to_record_batch()
            if component in batch.schema.names:
                values.extend(batch.column(component).to_pylist())
    return values


def test_bulk_actions_are_intended_and_executed_per_frame(saved_rrd, episode):
    k = dict(E.ACTION_DIMS)["dx"]
    rows = np.array([r for r in _column(saved_rrd, E.action_entity("dx"), "Scalars:scalars")], dtype=float)
    assert rows.shape == (episode.n_frames, 2)
    np.testing.assert_allclose(rows[:, 0], episode.intended[:, k], rtol=1e-6)
    np.testing.assert_allclose(rows[:, 1], episode.executed[:, k], rtol=1e-6)


def test_bulk_transforms_follow_the_end_effector(saved_rrd, episode):
    translations = np.array([r[0] for r in _column(saved_rrd, E.frame_entity("eef"), "Transform3D:translation")])
    expected = np.array([tfs["eef"][0] for tfs in episode.transforms])
    np.testing.assert_allclose(translations, expected, atol=1e-6)


def test_bulk_images_are_the_stored_png_bytes(saved_rrd, episode):
    blobs = _column(saved_rrd, E.camera_entity("angled"), "EncodedImage:blob")
    assert len(blobs) == episode.n_frames
    assert bytes(blobs[0][0]) == episode.images["angled"][0]


def test_unexpected_marker_carries_its_reason(saved_rrd, episode):
    unexpected = [r for r in episode.transitions if r["transition"]["label"] != "expected"]
    labels = [label for row in _column(saved_rrd, E.TRANSITION_UNEXPECTED, "Points3D:labels") for label in row]
    assert len(labels) == len(unexpected)
    for label, record in zip(labels, unexpected):
        assert record["transition"]["reason"] in label
    texts = [t for row in _column(saved_rrd, E.EVENTS_UNEXPECTED, "TextLog:text") for t in row]
    assert all("unexpected, reason" in t for t in texts) and len(texts) == len(unexpected)


def test_live_stream_received_every_frame_and_the_same_entities(viewed_session, saved_rrd, episode, rerun_home):
    assert rrd_verify(viewed_session.live_rrd, rerun_home, footers=False).returncode == 0
    live, bulk = rrd_rows(viewed_session.live_rrd), rrd_rows(saved_rrd)
    assert set(live) == set(bulk)
    for entity in bulk:
        assert live[entity] == bulk[entity], entity
    assert live["/cameras/overhead"] == list(range(episode.n_frames))
    assert rrd_static(viewed_session.live_rrd) >= {"/world", "/world/board", "/episode"}


def test_scene_draws_every_kind_of_frame_for_both_tasks(tmp_path):
    import rerun as rr

    from patchdata.viewer.scene import frame_geometry, log_frame_geometry, log_world

    frames = [
        "eef",
        "true/slot/circle",
        "perceived/slot/square",
        "true/piece/circle",
        "perceived/piece/rectangle",
        "true/obstacle/box",
        "perceived/obstacle/box",
        "true/handle/door",
        "perceived/handle/door",
    ]
    for frame in frames:
        assert frame_geometry(frame), frame
    rec = rr.RecordingStream(E.APPLICATION_ID)
    rec.save(tmp_path / "scene.rrd")
    for task in ("shape-insertion-v0", "door-opening-v0"):
        log_world(rec, task)
    log_frame_geometry(rec, frames)
    rec.flush()
    rec.disconnect()
    static = rrd_static(tmp_path / "scene.rrd")
    assert {"/world", "/world/table", "/world/board", "/world/true/piece/circle/knob", "/world/true/obstacle/box", "/world/true/handle/door"} <= static
