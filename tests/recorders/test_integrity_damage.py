"""Every file kind, truncated or with one flipped bit, is caught by `patchdata info` in one line,
and `recover` / `record --resume` bring the session back without losing a good episode."""

from __future__ import annotations

import hashlib
import json
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from patchdata.cli import main
from patchdata.dataset.mcap_episode import read_episode
from patchdata.dataset.session import Session
from patchdata.dataset.validate import session_info
from recorders.recover import recover_session

EPISODE = "episodes/episode_000001.mcap"
TABLE = "transitions.parquet"
LEROBOT_DATA = "lerobot/data/chunk-000/file-000.parquet"
LEROBOT_EPISODES = "lerobot/meta/episodes/chunk-000/file-000.parquet"
VIDEO = "lerobot/videos/observation.images.angled/chunk-000/file-000.mp4"
MANIFEST = "manifest.json"
KINDS = [EPISODE, TABLE, LEROBOT_DATA, LEROBOT_EPISODES, VIDEO, MANIFEST]


def truncate(path: Path, rng: random.Random) -> str:
    """Cut the file at a random length; returns what was done."""
    data = path.read_bytes()
    keep = rng.randrange(len(data))
    path.write_bytes(data[:keep])
    return f"truncated {path.name} to {keep} of {len(data)} bytes"


def flip_bit(path: Path, rng: random.Random) -> str:
    """Flip one bit at a random position; returns what was done."""
    data = bytearray(path.read_bytes())
    pos, bit = rng.randrange(len(data)), rng.randrange(8)
    data[pos] ^= 1 << bit
    path.write_bytes(bytes(data))
    return f"flipped bit {bit} of byte {pos} of {len(data)} in {path.name}"


DAMAGE = {"truncate": truncate, "flip": flip_bit}


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def problem_lines(out: str) -> list[str]:
    return [line for line in out.splitlines() if line.startswith("problem")]


def test_a_fresh_session_records_a_checksum_of_every_file(recorded_session):
    session = Session(recorded_session)
    manifest = session.read_manifest()
    for entry in manifest["episodes"]:
        path = recorded_session / entry["file"]
        assert entry["size"] == path.stat().st_size and entry["sha256"] == sha256(path)
    derived = manifest["derived"]
    on_disk = {p.relative_to(recorded_session).as_posix() for p in recorded_session.rglob("*") if p.is_file()}
    assert set(derived) == on_disk - {MANIFEST} - {e["file"] for e in manifest["episodes"]}
    assert TABLE in derived and VIDEO in derived and LEROBOT_DATA in derived
    for rel, digest in derived.items():
        assert digest == {"size": (recorded_session / rel).stat().st_size, "sha256": sha256(recorded_session / rel)}
    info = session_info(recorded_session)
    assert info["valid"] and info["verified"] == "sha256", info["problems"]
    assert info["bytes_checked"] == sum(p.stat().st_size for p in recorded_session.rglob("*") if p.is_file()) - session.manifest_path.stat().st_size
    quick = session_info(recorded_session, quick=True)
    assert quick["valid"] and quick["verified"] == "quick" and quick["frames"] == info["frames"]


def test_the_transition_table_carries_page_checksums(recorded_session):
    import pyarrow.parquet as pq

    meta = pq.ParquetFile(recorded_session / TABLE).metadata
    assert meta.num_rows > 0
    # pyarrow reports no page-level flag; a flipped bit inside a data page must fail verification
    data = bytearray((recorded_session / TABLE).read_bytes())
    column = meta.row_group(0).column(meta.schema.names.index("error_pos_m"))
    start = column.dictionary_page_offset if column.has_dictionary_page else column.data_page_offset
    data[start + column.total_compressed_size - 2] ^= 0x10  # inside the last data page's values
    import pyarrow as pa

    with pytest.raises(OSError, match="CRC checksum verification"):
        pq.ParquetFile(pa.py_buffer(bytes(data)), page_checksum_verification=True).read()


def test_every_byte_of_an_episode_file_is_under_a_crc(recorded_session):
    import io
    from collections import Counter

    from mcap.reader import make_reader
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    from patchdata.dataset.integrity import IntegrityError, check_mcap

    data = Session(recorded_session).episode_paths()[0].read_bytes()
    contents = check_mcap(data)
    reader = make_reader(io.BytesIO(data), validate_crcs=True)
    assert contents.topics == Counter(channel.topic for _, channel, _ in reader.iter_messages())
    assert contents.summary == read_episode(Session(recorded_session).episode_paths()[0], with_images=False).summary
    data_end = next(r for r in StreamReader(io.BytesIO(data)).records if isinstance(r, DataEnd))
    assert data_end.data_section_crc != 0, "the writer must enable the data-section CRC"
    rng = random.Random()
    for _ in range(40):  # without any checksum from the manifest, one flipped bit anywhere is found
        damaged = bytearray(data)
        pos = rng.randrange(len(damaged))
        damaged[pos] ^= 1 << rng.randrange(8)
        with pytest.raises(IntegrityError):
            check_mcap(damaged)
            pytest.fail(f"flipped bit at byte {pos} of {len(data)} not found")


@pytest.mark.parametrize("how", sorted(DAMAGE))
@pytest.mark.parametrize("rel", KINDS)
def test_info_names_a_damaged_file_in_one_line(session_copy, rel, how, capsys):
    rng = random.Random()
    what = DAMAGE[how](session_copy / rel, rng)
    code = main(["info", str(session_copy)])
    out = capsys.readouterr().out
    lines = problem_lines(out)
    assert code == 1, f"{what}: not detected\n{out}"
    assert len(lines) == 1, f"{what}: {lines}"
    assert lines[0].startswith(f"problem   {rel}: "), f"{what}: {lines}"
    assert f"patchdata recover {session_copy}" in lines[0]
    if rel == EPISODE:
        assert "set it aside" in lines[0] and "--resume" in lines[0]


@pytest.mark.parametrize("rel", [EPISODE, TABLE, VIDEO])
def test_quick_info_finds_truncation_without_hashing(session_copy, rel, capsys):
    path = session_copy / rel
    path.write_bytes(path.read_bytes()[:-1000])
    assert main(["info", str(session_copy), "--quick"]) == 1
    lines = problem_lines(capsys.readouterr().out)
    assert len(lines) == 1 and lines[0].startswith(f"problem   {rel}: "), lines


def test_recover_rebuilds_damaged_derived_files(session_copy):
    rng = random.Random()
    episodes = {p.name: sha256(p) for p in Session(session_copy).episode_paths()}
    frames = session_info(session_copy)["frames"]
    done = [
        truncate(session_copy / TABLE, rng),
        flip_bit(session_copy / LEROBOT_DATA, rng),
        truncate(session_copy / VIDEO, rng),
        flip_bit(session_copy / LEROBOT_EPISODES, rng),
    ]
    before = session_info(session_copy)
    assert sorted(before["damaged"]) == sorted([TABLE, LEROBOT_DATA, VIDEO, LEROBOT_EPISODES]), (done, before["problems"])
    report = recover_session(session_copy)
    assert report["damaged"] == []
    info = session_info(session_copy)
    assert info["valid"], (done, info["problems"])
    assert info["frames"] == frames == info["lerobot_frames"]
    assert {p.name: sha256(p) for p in Session(session_copy).episode_paths()} == episodes


@pytest.mark.parametrize("how", sorted(DAMAGE))
def test_recover_rebuilds_a_damaged_manifest_keeping_every_episode(session_copy, how):
    rng = random.Random()
    episodes = {p.name: sha256(p) for p in Session(session_copy).episode_paths()}
    config = Session(session_copy).config()
    what = DAMAGE[how](session_copy / MANIFEST, rng)
    report = recover_session(session_copy)
    assert report["manifest_rebuilt"] and report["damaged"] == [], what
    info = session_info(session_copy)
    assert info["valid"] and info["episodes"] == 2, (what, info["problems"])
    assert Session(session_copy).config() == config
    assert {p.name: sha256(p) for p in Session(session_copy).episode_paths()} == episodes


@pytest.mark.parametrize("how", sorted(DAMAGE))
def test_recover_sets_a_damaged_episode_aside_and_keeps_the_good_one(session_copy, how):
    rng = random.Random()
    good = session_copy / "episodes/episode_000000.mcap"
    good_hash = sha256(good)
    what = DAMAGE[how](session_copy / EPISODE, rng)
    report = recover_session(session_copy)
    assert report["damaged"] == ["episode_000001.mcap"], what
    assert (session_copy / "episodes/damaged/episode_000001.mcap").exists()
    assert sha256(good) == good_hash
    info = session_info(session_copy)
    assert info["valid"] and info["episodes"] == 1, (what, info["problems"])


def _patchdata() -> str:
    return str(Path(sys.executable).parent / "patchdata")


@pytest.mark.slow
def test_resume_records_a_set_aside_episode_again_identically(session_copy):
    original = read_episode(session_copy / EPISODE)
    good_hash = sha256(session_copy / "episodes/episode_000000.mcap")
    flip_bit(session_copy / EPISODE, random.Random())
    recover_session(session_copy)
    line = subprocess.run([_patchdata(), "info", str(session_copy)], capture_output=True, text=True, timeout=300)
    assert line.returncode == 0, line.stdout
    resume = ["record", "--out", str(session_copy), "--episodes", "2", "--resume"]
    done = subprocess.run([_patchdata(), *resume], capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-2000:]
    info = session_info(session_copy)
    assert info["valid"] and info["episodes"] == 2, info["problems"]
    assert sha256(session_copy / "episodes/episode_000000.mcap") == good_hash
    again = read_episode(session_copy / EPISODE)
    # the same seed gives the same episode, recorded alone in a fresh process
    assert again.n_frames == original.n_frames
    np.testing.assert_array_equal(again.sim_states, original.sim_states)
    np.testing.assert_array_equal(again.intended, original.intended)
    assert again.images == original.images
    assert json.dumps(again.transitions) == json.dumps(original.transitions)


def test_a_finished_episode_missing_from_the_manifest_is_adopted_not_set_aside(session_copy, capsys):
    from patchdata.dataset.integrity import seal_manifest

    # the recorder was killed after renaming episode 1 into place, before recording it
    manifest = json.loads((session_copy / MANIFEST).read_text())
    manifest["episodes"] = [e for e in manifest["episodes"] if e["file"] != EPISODE]
    (session_copy / MANIFEST).write_text(seal_manifest(manifest))
    kept = sha256(session_copy / EPISODE)
    assert main(["info", str(session_copy)]) == 1
    lines = problem_lines(capsys.readouterr().out)
    assert len(lines) == 1 and lines[0].startswith(f"problem   {EPISODE}: finished but not in the manifest"), lines
    report = recover_session(session_copy)
    assert report["damaged"] == []
    info = session_info(session_copy)
    assert info["valid"] and info["episodes"] == 2, info["problems"]
    assert sha256(session_copy / EPISODE) == kept
