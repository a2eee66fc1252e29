"""Evaluation on Ray: each actor keeps one :class:`eval.evaluator.Evaluator` (its tasks and loaded
models) for many episodes; the episode files stream back to the driver through
:class:`recorders.ray_pool.RayPool`, which writes them into the cells' sessions.

The model bundle (``EvalConfig.models``) is sent to the actors through Ray's object store and
unpacked into an actor's scratch directory when its node does not see the bundle's path (a
cluster without a shared file system); where the path exists it is used as it is.

Usage::

    from recorders.ray_pool import RayOptions
    run_cells(Path("runs/demo"), cells, EvalConfig(trials=(0, 3)), workers=2, ray=RayOptions())
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from eval.evaluator import EvalConfig, Evaluator, Item
from recorders.ray_pool import RayOptions, RayPool, ray_connection


def pack_bundle(root: Path) -> dict[str, bytes]:
    """Every file of a model bundle, by its path relative to ``root``."""
    return {p.relative_to(root).as_posix(): p.read_bytes() for p in sorted(Path(root).rglob("*")) if p.is_file()}


def unpack_bundle(files: dict[str, bytes], root: Path) -> Path:
    """Write :func:`pack_bundle`'s files under ``root``; returns ``root``."""
    for rel, data in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    return root


class EvalRunner:
    """Actor side: evaluates items into ``scratch/cells/<cell>/episodes/``."""

    def __init__(self, scratch: Path, config: dict, bundle=None) -> None:
        import ray

        cfg = EvalConfig.from_dict(config)
        if bundle is not None and not Path(cfg.models).is_dir():
            cfg = dataclasses.replace(cfg, models=str(unpack_bundle(ray.get(bundle), Path(scratch) / "models")))
        self.evaluator = Evaluator(Path(scratch) / "cells", cfg)

    def run(self, item: Item) -> tuple[dict, Path]:
        """Evaluate one item; returns the driver's message (cell key, summary) and the finished file."""
        from patchdata.dataset.session import Session

        summary = self.evaluator.run(item)
        path = Session(self.evaluator.out / item.cell.key).episode_path(item.episode)
        return {"cell": item.cell.key, "summary": summary}, path

    def close(self) -> None:
        """Release the simulators."""
        self.evaluator.close()


def evaluate_on_ray(out: Path, config: EvalConfig, items: list[Item], workers: int, report: Callable[[dict], None], options: RayOptions) -> None:
    """Run ``items`` on Ray actors (``workers`` <= 0: one per CPU of the cluster); each episode's
    file lands in ``out/<cell>/episodes/`` before ``report({"cell", "summary"})`` runs."""
    from patchdata.dataset.session import Session

    if not items:
        return
    with ray_connection(options) as cluster:
        import ray

        kwargs: dict = {"config": config.to_dict()}
        if config.models and any(item.cell.condition.needs_models for item in items):
            kwargs["bundle"] = ray.put(pack_bundle(Path(config.models)))
        n = workers if workers > 0 else cluster.cpus
        pool = RayPool(("eval.ray_eval:EvalRunner", kwargs), min(n, len(items)), options, what="evaluation")
        pool.run(
            items,
            destination=lambda item: Session(Path(out) / item.cell.key).episode_path(item.episode),
            on_done=lambda _item, message: report(message),
            describe=lambda item: f"{item.episode} of {item.cell.key}",
        )
