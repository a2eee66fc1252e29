"""Schema versions: a newer session is refused by every reader in one line; an older (1.x) one is
read as it is, kept in its schema by recover, and migrated only by `patchdata migrate`."""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import pytest

from patchdata.cli import main
from patchdata.dataset import schema
from patchdata.dataset.errors import NewerSchemaError
from patchdata.dataset.integrity import seal_manifest
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.session import Session, build_lerobot, build_transitions, read_episodes
from patchdata.dataset.validate import session_info
from patchdata.dataset.versions import require_readable_session


def rewrite_mcap(path: Path, schema_tag: str | None, drop_topics: tuple[str, ...] = ()) -> None:
    """Copy an MCAP file record by record, changing its schema tag (None: drop it) and dropping topics."""
    from mcap.records import Attachment, Channel, DataEnd, Header, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    out = io.BytesIO()
    writer = Writer(out, compression=CompressionType.ZSTD)
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(path, "rb") as f:
        for record in StreamReader(f).records:
            if isinstance(record, DataEnd):
                break
            if isinstance(record, Header):
                writer.start(profile=record.profile, library=record.library)
            elif isinstance(record, Schema):
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding, record.data)
            elif isinstance(record, Channel) and record.topic not in drop_topics:
                channel_ids[record.id] = writer.register_channel(record.topic, record.message_encoding, schema_ids[record.schema_id], record.metadata)
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.add_message(channel_ids[record.channel_id], record.log_time, record.data, record.publish_time, record.sequence)
            elif isinstance(record, Attachment):
                writer.add_attachment(record.create_time, record.log_time, record.name, record.media_type, record.data)
            elif isinstance(record, Metadata):
                if record.name != "schema":
                    writer.add_metadata(record.name, record.metadata)
                elif schema_tag is not None:
                    writer.add_metadata("schema", {"version": schema_tag})
    writer.finish()
    path.write_bytes(out.getvalue())


def _hashes(root: Path) -> dict[str, str]:
    return {p.relative_to(root).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture
def newer_session(session_copy) -> Path:
    """The shared session as a patchdata of schema 3.0 would have written it (manifest sealed)."""
    manifest = json.loads((session_copy / "manifest.json").read_text())
    manifest["schema_version"] = "3.0"
    (session_copy / "manifest.json").write_text(seal_manifest(manifest))
    return session_copy


def _one_line_refusal(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert "written by a newer patchdata (schema 3.0)" in err and "upgrade patchdata" in err, err
    return err


def test_every_reader_refuses_a_newer_session(newer_session, tmp_path, capsys):
    before = _hashes(newer_session)
    for argv in (
        ["info", str(newer_session)],
        ["info", str(newer_session), "--quick"],
        ["recover", str(newer_session)],
        ["migrate", str(newer_session)],
        ["record", "--episodes", "3", "--out", str(newer_session), "--resume"],
        ["view", str(newer_session), "--save", str(tmp_path / "x.rrd")],
    ):
        assert main(argv) == 2, argv
        _one_line_refusal(capsys)
    assert _hashes(newer_session) == before
    session = Session(newer_session)
    for read in (
        session.read_manifest,
        lambda: read_episode(session.episode_paths()[0]),
        lambda: read_episodes(session, skip_damaged=True),
        lambda: require_readable_session(newer_session),
    ):
        with pytest.raises(NewerSchemaError, match="newer patchdata"):
            read()


def test_a_newer_episode_file_is_refused_not_set_aside(session_copy, capsys):
    path = Session(session_copy).episode_paths()[1]
    rewrite_mcap(path, "3.0")
    with pytest.raises(NewerSchemaError):
        read_episode(path)
    for argv in (["info", str(session_copy)], ["recover", str(session_copy)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and path.name in err and "newer patchdata" in err, err
    assert path.exists() and not (session_copy / "episodes" / "damaged").exists()


def make_v1_session(root: Path) -> None:
    """Turn a 2.0 session into what patchdata of schema 1.0 wrote (checked against a session the
    1.0 recorder wrote): two cameras, no /decision topic, no schema tag in the episode files,
    the LeRobot feature `action.executed`, no `patchdata_episode`, an unsealed manifest
    without checksums."""
    session = Session(root)
    for path in session.episode_paths():
        rewrite_mcap(path, None, drop_topics=("/camera/wrist", schema.TOPIC_DECISION))
    config = session.config()
    episodes, _ = read_episodes(session)
    build_lerobot(session, episodes, True, 20, schema_major=1)
    build_transitions(session, episodes)
    keys = ("episode", "trial", "seed", "frames", "outcome", "reason", "transitions", "unexpected", "demo", "status")
    manifest = {
        "schema_version": "1.0",
        "created_by": "patchdata record",
        "updated": "2026-12-01T00:00:00Z",
        "software": {"patchdata": "0.1.0", "lerobot": "0.6.1"},
        "task": config["task"],
        "seed": config["seed"],
        "config": config,
        "task_config": {},
        "phases": ["plan", "expert_reset", "expert_skill"],
        "episodes": [{**{k: ep.summary.get(k) for k in keys}, "file": f"episodes/{ep.path.name}"} for ep in episodes],
    }
    session.manifest_path.write_text(json.dumps(manifest, indent=2))


def _features(root: Path) -> list[str]:
    return list(json.loads((root / "lerobot/meta/info.json").read_text())["features"])


@pytest.mark.slow
def test_a_v1_session_is_read_kept_and_migrated_only_when_asked(session_copy, capsys):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from recorders.recover import recover_session

    make_v1_session(session_copy)
    info = session_info(session_copy)
    assert info["valid"] and info["schema_version"] == "1.0" and info["episodes"] == 2, info["problems"]
    assert any("patchdata migrate" in note for note in info["notes"])
    episode = read_episode(Session(session_copy).episode_paths()[0])
    assert set(episode.images) == {"overhead", "angled"}
    ds = LeRobotDataset(f"patchdata/{session_copy.name}", root=session_copy / "lerobot")
    assert schema.EXECUTED_ACTION_FEATURE_V1 in ds.features and schema.EPISODE_FEATURE not in ds.features
    # more episodes only after migrating
    assert main(["record", "--episodes", "3", "--out", str(session_copy), "--resume"]) == 2
    assert "patchdata migrate" in capsys.readouterr().err
    # recover keeps the old schema
    recover_session(session_copy)
    assert Session(session_copy).read_manifest()["schema_version"] == "1.0"
    assert schema.EXECUTED_ACTION_FEATURE_V1 in _features(session_copy)
    # a dry run says what it will do and changes nothing
    before = _hashes(session_copy)
    assert main(["migrate", str(session_copy), "--dry-run"]) == 0
    plan = capsys.readouterr().out
    assert "schema 1.0; migrating it to schema 2.0" in plan and "migrated-from-1.0" in plan
    assert _hashes(session_copy) == before
    # migrate
    assert main(["migrate", str(session_copy)]) == 0, capsys.readouterr()
    out = capsys.readouterr().out
    assert "valid" in out
    manifest = Session(session_copy).read_manifest()
    assert manifest["schema_version"] == schema.SCHEMA_VERSION
    features = _features(session_copy)
    assert schema.EXECUTED_ACTION_FEATURE in features and schema.EPISODE_FEATURE in features
    assert schema.EXECUTED_ACTION_FEATURE_V1 not in features
    backup = session_copy / "migrated-from-1.0"
    assert _hashes(backup) == {k: v for k, v in before.items() if not k.startswith("episodes/")}
    after = _hashes(session_copy)
    assert {k: v for k, v in after.items() if k.startswith("episodes/")} == {k: v for k, v in before.items() if k.startswith("episodes/")}
    info = session_info(session_copy)
    assert info["valid"] and info["verified"] == "sha256" and info["episodes"] == 2, info["problems"]
