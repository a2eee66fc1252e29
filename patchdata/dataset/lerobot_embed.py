"""lerobot's per-frame image embedding, skipped when a dataset holds no image to embed.

``LeRobotDataset.save_episode`` (lerobot 0.6) passes every episode through
``io_utils.embed_images``, a Hugging Face ``datasets.map`` of ``embed_table_storage`` over one
row at a time -- about 2 ms a frame -- so that ``Image`` columns carry their bytes into
Parquet. patchdata's datasets store cameras as videos (recordings) or not at all (evaluated
episodes): no column needs embedding and ``embed_table_storage`` hands every column back
as it was. :func:`install` makes lerobot's writer skip the map in exactly that case and call
lerobot's own function otherwise; the Parquet files come out the same
(tests/patchdata/dataset/test_lerobot_embed.py).

Usage::

    from patchdata.dataset import lerobot_embed
    lerobot_embed.install()        # before LeRobotDataset.save_episode
"""

from __future__ import annotations

from patchdata import speed

_original = None


def _embed_images(dataset):
    from datasets.features.features import require_storage_embed

    if speed.current().skip_empty_embedding and not any(require_storage_embed(f) for f in dataset.features.values()):
        return dataset
    return _original(dataset)


def install() -> None:
    """Route lerobot's dataset writer through :func:`_embed_images` (idempotent)."""
    global _original
    from lerobot.datasets import dataset_writer

    current = getattr(dataset_writer, "embed_images", None)
    if current is None or current is _embed_images:
        return
    _original = current
    dataset_writer.embed_images = _embed_images
