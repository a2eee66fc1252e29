"""Saving and loading learned models: ``params.json`` plus weights in a safe format.

Every model directory holds ``params.json`` — the class name, the model format version
(:data:`MODEL_FORMAT_VERSION`), every hyper-parameter and the small fitted values — and its
weights in a format that cannot run code when loaded:

- torch tensors: safetensors (:func:`save_tensors` / :func:`load_tensors`);
- scikit-learn objects: skops (:func:`save_sklearn` / :func:`load_sklearn`), loaded with an
  explicit list of trusted types (``trusted=True`` is never used);
- numpy arrays: ``.npz`` read with ``allow_pickle=False`` (:func:`save_arrays` /
  :func:`load_arrays`).

Never pickle or joblib: a model directory is something a user may download.

Usage::

    from patchdata.models.io import read_params, write_params
    write_params(directory, model, fitted={"n_features_in_": 3})
    params, fitted = read_params(directory, type(model))
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from patchdata.files import jsonable

MODEL_FORMAT_VERSION = 1
"""Version of the model directory layout; loading refuses any other value."""

PARAMS_FILE = "params.json"


class ModelFormatError(ValueError):
    """A model directory that this patchdata cannot load (missing, damaged, other version or class)."""


def _jsonable(value: Any) -> Any:
    """A JSON-compatible copy of a hyper-parameter or fitted value (tuples become lists); a
    value JSON cannot hold is a TypeError naming the file."""
    try:
        return jsonable(value, strict=True)
    except TypeError as exc:
        raise TypeError(f"{exc} (in {PARAMS_FILE})") from None


def _params_from_json(params: dict[str, Any]) -> dict[str, Any]:
    """Undo the tuple -> list conversion for top-level hyper-parameters."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}


def write_params(directory: Path, model: Any, fitted: dict[str, Any] | None = None) -> Path:
    """Write ``params.json`` for ``model`` (its class, the format version, ``get_params()``)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    doc = {
        "class": type(model).__name__,
        "format_version": MODEL_FORMAT_VERSION,
        "params": _jsonable(model.get_params(deep=False)),
        "fitted": _jsonable(fitted or {}),
    }
    path = directory / PARAMS_FILE
    path.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    return path


def read_params(directory: Path, cls: type) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read ``params.json`` written for ``cls``; returns (hyper-parameters, fitted values).

    Raises :class:`ModelFormatError` (one line naming the problem) when the file is missing
    or damaged, or was written for another class or another format version.
    """
    path = Path(directory) / PARAMS_FILE
    if not path.is_file():
        raise ModelFormatError(f"{path} not found: {directory} is not a saved {cls.__name__} (save it with {cls.__name__}.save)")
    try:
        doc = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ModelFormatError(f"{path} is damaged ({exc}); save the model again") from None
    if not isinstance(doc, dict):
        raise ModelFormatError(f"{path} is damaged (not a JSON object); save the model again")
    version = doc.get("format_version")
    if version != MODEL_FORMAT_VERSION:
        raise ModelFormatError(
            f"{path} has model format version {version!r}, this patchdata reads only {MODEL_FORMAT_VERSION}; "
            "use the patchdata that wrote it or retrain the model"
        )
    if doc.get("class") != cls.__name__:
        raise ModelFormatError(f"{path} holds a {doc.get('class')!r}, not a {cls.__name__}; load it with its own class")
    params = doc.get("params")
    if not isinstance(params, dict):
        raise ModelFormatError(f"{path} is damaged (no 'params' object); save the model again")
    known = set(cls().get_params(deep=False))
    unknown = set(params) - known
    if unknown:
        raise ModelFormatError(f"{path} has hyper-parameters {sorted(unknown)} that {cls.__name__} does not know; use the patchdata that wrote it")
    return _params_from_json(params), doc.get("fitted") or {}


def save_arrays(path: Path, **arrays: np.ndarray) -> None:
    """Write numpy arrays to an ``.npz`` file (plain numeric arrays only: no objects)."""
    for name, arr in arrays.items():
        if np.asarray(arr).dtype == object:
            raise TypeError(f"array {name!r} has dtype object; only numeric arrays are saved")
    np.savez(Path(path), **{k: np.asarray(v) for k, v in arrays.items()})


def load_arrays(path: Path) -> dict[str, np.ndarray]:
    """Read an ``.npz`` written by :func:`save_arrays`, refusing pickled objects."""
    path = Path(path)
    if not path.is_file():
        raise ModelFormatError(f"{path} not found; the model directory is incomplete, save the model again")
    try:
        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except ValueError as exc:
        raise ModelFormatError(f"{path} cannot be read safely ({exc})") from None


def save_sklearn(path: Path, obj: Any) -> None:
    """Write a scikit-learn object with skops."""
    import skops.io as sio

    sio.dump(obj, Path(path))


def load_sklearn(path: Path, trusted: list[str]) -> Any:
    """Read a skops file, trusting only the type names in ``trusted``.

    Any other type the file would construct is refused with :class:`ModelFormatError`
    before anything is built.
    """
    import skops.io as sio

    path = Path(path)
    if not path.is_file():
        raise ModelFormatError(f"{path} not found; the model directory is incomplete, save the model again")
    untrusted = set(sio.get_untrusted_types(file=path))
    refused = sorted(untrusted - set(trusted))
    if refused:
        raise ModelFormatError(f"{path} contains types this model never saves: {refused}; refusing to load it")
    return sio.load(path, trusted=sorted(untrusted))


def save_tensors(path: Path, tensors: dict[str, Any]) -> None:
    """Write torch tensors with safetensors (moved to the CPU, made contiguous)."""
    from safetensors.torch import save_file

    save_file({k: v.detach().cpu().contiguous() for k, v in tensors.items()}, str(Path(path)))


def load_tensors(path: Path) -> dict[str, Any]:
    """Read torch tensors written by :func:`save_tensors` (on the CPU)."""
    from safetensors.torch import load_file

    path = Path(path)
    if not path.is_file():
        raise ModelFormatError(f"{path} not found; the model directory is incomplete, save the model again")
    return load_file(str(path), device="cpu")
