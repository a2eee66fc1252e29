"""Learned models of the paper (IV-C to IV-E, V-A): pure estimators, no session reading.

Each class keeps scikit-learn's estimator contract (``__init__`` stores parameters, ``fit``
returns ``self``, fitted attributes end in ``_``) and saves to / loads from a directory
(``save(directory)``, ``Cls.load(directory)``; see :mod:`patchdata.models.io`).

- :class:`FailureMap` — GP regression on g(s) in {0, 1}, exact or sparse (failure_map.py)
- :class:`ImageVAE` — the paper's convolutional VAE on camera frames (vae.py)
- :class:`ForestSkill` — random-forest skill with grouped grid-search CV (skill.py)
- :class:`InitiationSet` — Gaussian initiation set with shrinkage (initiation.py)
- :class:`DMP` — goal-scaled DMP baseline, one per Cartesian axis (dmp.py)
- feature definitions shared by fit and predict (features.py)

The classes are imported lazily, so ``from patchdata.models import DMP`` does not import torch.

Usage::

    from patchdata.models import FailureMap
    fmap = FailureMap().fit(X, y)
    fmap.save(Path("models/fmap"))
    same = FailureMap.load(Path("models/fmap"))
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from patchdata.models.io import MODEL_FORMAT_VERSION, ModelFormatError

if TYPE_CHECKING:
    from patchdata.models.dmp import DMP
    from patchdata.models.failure_map import FailureMap
    from patchdata.models.features import FEATURE_SETS
    from patchdata.models.initiation import InitiationSet
    from patchdata.models.skill import ForestSkill
    from patchdata.models.vae import ImageVAE

_LAZY = {
    "DMP": "patchdata.models.dmp",
    "FailureMap": "patchdata.models.failure_map",
    "FEATURE_SETS": "patchdata.models.features",
    "ForestSkill": "patchdata.models.skill",
    "ImageVAE": "patchdata.models.vae",
    "InitiationSet": "patchdata.models.initiation",
}

__all__ = ["DMP", "FEATURE_SETS", "FailureMap", "ForestSkill", "ImageVAE", "InitiationSet", "MODEL_FORMAT_VERSION", "ModelFormatError"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from patchdata.entry_points import load_entry_point

        return load_entry_point(f"{_LAZY[name]}:{name}")
    raise AttributeError(f"module 'patchdata.models' has no attribute {name!r}")
