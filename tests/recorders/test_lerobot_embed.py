"""Skipping lerobot's empty per-frame embedding leaves the LeRobot dataset the same."""

from __future__ import annotations

import json
import shutil

import pyarrow.parquet as pq

from patchdata import speed
from patchdata.dataset import lerobot_embed
from patchdata.dataset.session import Session, build_lerobot, read_episodes


def _features(table) -> dict:
    """The Hugging Face features in a table's metadata (its fingerprint differs build to build)."""
    meta = json.loads((table.schema.metadata or {}).get(b"huggingface", b"{}"))
    return meta.get("info", {}).get("features", {})


def _build(src, dst, settings) -> dict:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("lerobot"))
    session = Session(dst)
    episodes, _ = read_episodes(session)
    for ep in episodes:
        ep.images = {}  # as an evaluated episode: no camera
    with speed.using(settings):
        build_lerobot(session, episodes, use_videos=False, fps=20)
    return {p.relative_to(dst): pq.read_table(p) for p in sorted(session.lerobot_root.rglob("*.parquet"))}


def test_skipping_the_empty_embedding_writes_the_same_parquet(recorded_session, tmp_path):
    reference = _build(recorded_session, tmp_path / "reference", speed.REFERENCE)
    shipped = _build(recorded_session, tmp_path / "shipped", speed.SHIPPED)
    assert reference.keys() == shipped.keys() and reference
    for name, table in reference.items():
        assert table.equals(shipped[name]), name
        assert _features(table) == _features(shipped[name]), name


def test_a_dataset_with_images_is_still_embedded(monkeypatch):
    import datasets
    import numpy as np

    lerobot_embed.install()
    calls = []
    monkeypatch.setattr(lerobot_embed, "_original", lambda ds: calls.append(ds) or ds)
    images = datasets.Dataset.from_dict(
        {"im": [np.zeros((2, 2, 3), np.uint8)], "x": [1.0]}, features=datasets.Features({"im": datasets.Image(), "x": datasets.Value("float32")})
    )
    plain = datasets.Dataset.from_dict({"x": [1.0]})
    assert lerobot_embed._embed_images(plain) is plain and not calls
    lerobot_embed._embed_images(images)
    assert calls == [images]
