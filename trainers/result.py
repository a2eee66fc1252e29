"""What a training job returns, and how it becomes a bundle on disk.

Usage::

    result = Trained("skill", model=skill, config=job.to_dict(), metrics={...},
                     plots={"skill_cv.png": fig}, parts={"vae": vae_result})
    result.save(Path("models/skill"), sessions=[ref.to_dict() for ref in refs])
"""

from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any


@dataclass
class Trained:
    """A fitted model with its configuration, metrics, plots and sub-results (parts)."""

    model_type: str
    model: Any = None
    config: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    plots: dict = field(default_factory=dict)
    parts: dict[str, "Trained"] = field(default_factory=dict)
    model_dir: Path | None = None
    """A directory to copy as the bundle's ``model/`` (a lerobot ``pretrained_model``)."""
    sessions: list[dict] | None = None
    """Sessions this part was trained on, when they differ from the bundle's."""
    scratch: Path | None = None
    """A temporary directory holding ``model_dir``, removed once the bundle is written."""

    def save(self, out: Path, sessions: list[dict]) -> Path:
        """Write this result (and its parts, as sub-bundles) to the new directory ``out``."""
        from patchdata.models.bundle import check_new, write_bundle

        out = Path(out)
        check_new(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.parts.", dir=out.parent))
        try:
            part_dirs = {name: part.save(staging / name, part.sessions or sessions) for name, part in self.parts.items()}
            written = write_bundle(
                out,
                self.model_type,
                model=self.model,
                model_dir=self.model_dir,
                config=self.config,
                metrics=self.metrics,
                sessions=self.sessions or sessions,
                plots=self.plots,
                parts=part_dirs,
            )
        finally:
            shutil.rmtree(staging, ignore_errors=True)
        if self.scratch is not None:
            shutil.rmtree(self.scratch, ignore_errors=True)
        return written
