"""Session -> tables: the failure-map table, the demonstrations, the frame cache, --demos,
several sessions, and schema 1.0 sessions."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest

from patchdata.dataset import schema
from patchdata.dataset.mcap_episode import read_episode
from trainers.data import SKILL_CODE, demonstrations, episodes_through_demo, failure_table, trial_objects
from trainers.frames import cache_path, session_frames
from trainers.sessions import DataError, open_session, open_sessions

pytestmark = pytest.mark.slow  # the fixtures record sessions


def test_session_ref_describes_the_recording(refs, patch_session):
    ref = refs[0]
    manifest = json.loads((patch_session / schema.MANIFEST_FILE).read_text())
    assert ref.mode == "patch" and ref.schema_version == manifest["schema_version"]
    assert list(ref.episodes) == [e["episode"] for e in manifest["episodes"]]
    assert list(ref.demo_episodes) == [e["episode"] for e in manifest["episodes"] if e["demo"]]
    assert ref.camera_size == 48
    assert open_session(patch_session).fingerprint == ref.fingerprint


def test_failure_table_rows_labels_and_perceived_target(refs, patch_session):
    table = failure_table(refs)
    parquet = pd.read_parquet(patch_session / schema.TRANSITIONS_FILE)
    assert len(table) == len(parquet)
    assert table.label.sum() == (parquet["label"] == "unexpected").sum() > 0
    ep = int(table.episode[0])
    episode = read_episode(patch_session / schema.EPISODE_DIR / f"episode_{ep:06d}.mcap", with_images=False)
    rows = np.flatnonzero(table.episode == ep)
    assert table.frame_index[rows[0]] == 0  # the first transition starts at the first frame
    # each later transition starts where the previous one ended
    ends = parquet[parquet["episode"] == ep].sort_values("frame_index")["frame_index"].to_numpy()
    assert np.array_equal(table.frame_index[rows[1:]], ends[:-1])
    name = f"perceived/{trial_objects(episode, refs[0].task, int(table.trial[rows[0]])).target}"
    for r in rows[:5]:
        pos, quat = episode.transforms[int(table.frame_index[r])][name]
        assert np.allclose(table.target_pos[r], pos) and np.allclose(table.target_quat[r], quat)
    # the start state of a transition is the recorded end-effector pose at its start frame
    assert np.allclose(table.start_pos[rows[1]], episode.state[int(table.frame_index[rows[1]]), :3], atol=1e-4)


def test_an_episodes_objects_come_from_its_metadata_or_for_old_sessions_from_the_task_registry(refs, patch_session):
    from types import SimpleNamespace

    from patchdata.tasks import board

    episode = read_episode(next((patch_session / schema.EPISODE_DIR).glob("*.mcap")), with_images=False)
    trial = int(episode.metadata["trial"])
    shape = board.trials()[trial].shape
    assert episode.metadata["target_key"] == f"slot/{shape}"  # recorded with every episode
    assert trial_objects(episode, refs[0].task, trial) == (f"slot/{shape}", (f"piece/{shape}", board.PIECES[shape].yaw_period))
    old = SimpleNamespace(metadata={"trial": str(trial)})  # an episode recorded before the key
    assert trial_objects(old, "shape-insertion-v0", trial) == trial_objects(episode, refs[0].task, trial)
    assert trial_objects(old, "door-opening-v0", 3) == ("handle/door", None)
    with pytest.raises(DataError, match="no target object is known"):
        trial_objects(old, "juggling-v0", 0)


def test_demonstrations_hold_the_expert_segments(refs):
    demos = demonstrations(refs)
    assert set(np.unique(demos.phase)) <= {schema.PHASES.index("expert_reset"), SKILL_CODE}
    assert demos.n_episodes() == len(refs[0].demo_episodes)
    starts = demos.skill_starts()
    assert len(starts) == demos.n_episodes()
    for r in starts:
        same = (demos.groups == demos.groups[r]) & (demos.phase == SKILL_CODE)
        assert demos.frame_index[r] == demos.frame_index[same].min()
    assert demos.action.shape == (len(demos), 8) and demos.eef_pos.shape == (len(demos), 3)


def test_demos_n_takes_the_first_demonstrations(refs):
    first = demonstrations(refs, n_demos=1)
    assert set(np.unique(first.episode)) == {refs[0].demo_episodes[0]}
    assert episodes_through_demo(refs, 1) == [(0, e) for e in refs[0].episodes if e <= refs[0].demo_episodes[0]]
    with pytest.raises(DataError, match="more demonstrations than the sessions hold"):
        demonstrations(refs, n_demos=99)


def test_several_sessions_are_combined(patch_session, tmp_path):
    copy = tmp_path / "again"
    shutil.copytree(patch_session, copy, ignore=shutil.ignore_patterns("cache"))
    both = open_sessions([patch_session, copy])
    one = failure_table(both[:1])
    table = failure_table(both)
    assert len(table) == 2 * len(one)
    assert len(np.unique(table.groups)) == 2 * len(np.unique(one.groups))  # episodes stay apart
    with pytest.raises(DataError, match="given twice"):
        open_sessions([patch_session, patch_session])


def test_frames_are_decoded_once_and_match_the_recording(refs, patch_session):
    ref = refs[0]
    cache = session_frames(ref, "wrist", progress=False)
    path = cache_path(ref, "wrist", 48)
    assert path.exists()
    stamp = path.stat().st_mtime_ns
    again = session_frames(ref, "wrist", progress=False)
    assert path.stat().st_mtime_ns == stamp and np.array_equal(again.frames, cache.frames)
    ep = refs[0].demo_episodes[0]
    episode = read_episode(patch_session / schema.EPISODE_DIR / f"episode_{ep:06d}.mcap")
    png = np.stack([episode.image("wrist", i) for i in (0, episode.n_frames // 2, episode.n_frames - 1)])
    video = cache.lookup(np.full(3, ep), np.array([0, episode.n_frames // 2, episode.n_frames - 1]))
    assert video.shape == png.shape
    assert np.abs(video.astype(int) - png.astype(int)).mean() < 8  # lossy video, same frames
    other = cache.lookup(np.array([ep]), np.array([episode.n_frames - 1]))
    assert np.abs(other.astype(int) - png[:1].astype(int)).mean() > np.abs(video[2:].astype(int) - png[2:].astype(int)).mean()


def test_a_changed_session_decodes_again(refs, patch_session, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(patch_session, copy)
    ref = open_session(copy)
    session_frames(ref, "overhead", progress=False)
    path = cache_path(ref, "overhead", 48)
    with np.load(path) as z:
        stale = {k: z[k] for k in z.files}
    stale["fingerprint"] = np.array("0" * 16)
    stale["frames"] = np.zeros_like(stale["frames"])
    np.savez_compressed(path, **stale)
    fresh = session_frames(ref, "overhead", progress=False)
    assert fresh.frames.any()  # the stale cache was not used


def test_an_unknown_camera_and_missing_session_are_one_line_errors(refs, tmp_path):
    with pytest.raises(DataError, match="no LeRobot video of camera 'top'"):
        session_frames(refs[0], "top", progress=False)
    with pytest.raises(DataError, match="does not exist"):
        open_session(tmp_path / "nothing")


def _as_schema_1(src, dst):
    """A copy of a session in schema 1.0's layout (`action.executed`, no `patchdata_episode`),
    written by the data layer's own rebuild for old sessions."""
    from patchdata.dataset.session import Session, rebuild_derived

    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("lerobot", "cache"))
    session = Session(dst)
    manifest = session.read_manifest()
    rebuild_derived(session, manifest["config"], 20, manifest.get("task_config"), schema_version="1.0")


def test_schema_1_sessions_are_read(refs, patch_session, tmp_path):
    old = tmp_path / "v1"
    _as_schema_1(patch_session, old)
    info = json.loads((old / "lerobot" / "meta" / "info.json").read_text())["features"]
    assert schema.EXECUTED_ACTION_FEATURE_V1 in info and schema.EPISODE_FEATURE not in info
    ref = open_session(old)
    assert ref.major == 1
    demos = demonstrations([ref])
    new = demonstrations(refs)
    assert np.array_equal(demos.action, new.action)
    frames = demos.images([ref], "angled", progress=False)
    assert frames.shape == (len(demos), 48, 48, 3)
    assert np.abs(frames.astype(int) - new.images(refs, "angled", progress=False).astype(int)).mean() < 8
