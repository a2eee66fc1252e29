"""Model bundles: one directory per trained model, or a bundle of sub-bundles.

A bundle is what ``patchdata train`` writes and the evaluator loads::

    models/NAME/
      config.json     bundle schema, model type, every hyper-parameter, the sessions it was
                      trained on (each with its fingerprint), patchdata and library versions
      model/          the model's own ``save(dir)`` (safetensors / skops / npz: no pickle)
      metrics.json    what training measured (CV scores, AUCs, losses)
      *.png           plots

``train all`` writes a bundle of type ``hybrid`` whose ``config.json`` names its parts; each
part (``failure_map/``, ``vae/``, ``skill/``, ``initiation/``, and ``dmp/`` or
``imitation/`` when trained) is itself a bundle. A policy trained through lerobot keeps
lerobot's own layout (``config.json`` + ``model.safetensors`` + processor files) in
``model/``. Loading refuses a bundle whose schema this patchdata does not know.

Usage::

    write_bundle(Path("models/fm"), "failure-map", model=fmap, config={...}, metrics={...},
                 sessions=[ref.to_dict()], plots={"failure_map.png": fig})
    fmap = load_model(Path("models/fm"))
    parts = load_parts(Path("models/hybrid"))     # {"failure_map": FailureMap, ...}
    policy = load_model(Path("models/act"))       # a lerobot policy (from_pretrained)
    pre, post = load_lerobot_processors(Path("models/act"))
    print(describe(Path("models/hybrid")))
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import tempfile
import time
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import Any

BUNDLE_SCHEMA = "1.0"
"""Major.minor of the bundle layout; loading accepts the majors in :data:`READABLE_MAJORS`."""
READABLE_MAJORS = (1,)
CONFIG_FILE = "config.json"
METRICS_FILE = "metrics.json"
MODEL_DIR = "model"

MODEL_TYPES: dict[str, str] = {
    "failure-map": "patchdata.models.failure_map:FailureMap",
    "vae": "patchdata.models.vae:ImageVAE",
    "skill": "patchdata.models.skill:ForestSkill",
    "initiation": "patchdata.models.initiation:InitiationSet",
    "dmp": "patchdata.models.dmp:DMP",
    "imitation-forest": "patchdata.models.skill:ForestSkill",
    "imitation-lerobot": "",
    "hybrid": "",
}
"""Bundle model type -> the class that loads its ``model/`` directory ("" where none does:
a lerobot policy loads through lerobot, a hybrid bundle through its parts)."""

LIBRARIES = ("patchdata", "numpy", "scikit-learn", "torch", "gpytorch", "skops", "safetensors", "lerobot", "scipy")


class BundleError(ValueError):
    """A bundle that cannot be written or read as asked; the message names the fix."""


def library_versions() -> dict[str, str]:
    """Python and the versions of the libraries a bundle's models depend on."""
    out = {"python": platform.python_version()}
    for name in LIBRARIES:
        try:
            out[name] = importlib_metadata.version(name)
        except importlib_metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


def _json(value: Any) -> Any:
    """A JSON-ready copy (numpy scalars and arrays, tuples, paths; NaN as null)."""
    from patchdata.files import jsonable

    return jsonable(value, non_finite="null")


def check_new(out: Path) -> None:
    """Refuse an ``--out`` that exists already (a bundle is never overwritten)."""
    out = Path(out)
    if out.exists():
        raise BundleError(f"{out} exists already; pass a new --out directory (bundles are never overwritten) or remove it first")


def write_bundle(
    out: Path,
    model_type: str,
    *,
    model: Any = None,
    config: dict | None = None,
    metrics: dict | None = None,
    sessions: list[dict] | None = None,
    plots: dict[str, Any] | None = None,
    parts: dict[str, Path] | None = None,
    model_dir: Path | None = None,
) -> Path:
    """Write a bundle to ``out`` atomically (built in a sibling temp directory, then renamed).

    ``model`` is saved with its own ``save(dir)``; ``model_dir`` (a directory such as a
    lerobot ``pretrained_model``) is copied instead; ``parts`` maps part names to bundles
    already written, which are moved inside; ``plots`` maps PNG file names to matplotlib
    figures.
    """
    out = Path(out)
    check_new(out)
    if model_type not in MODEL_TYPES:
        raise BundleError(f"unknown model type {model_type!r}; one of {', '.join(MODEL_TYPES)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        if model is not None:
            model.save(tmp / MODEL_DIR)
        elif model_dir is not None:
            shutil.copytree(model_dir, tmp / MODEL_DIR)
        for name, path in (parts or {}).items():
            shutil.move(str(path), str(tmp / name))
        for name, fig in (plots or {}).items():
            fig.savefig(tmp / name, dpi=110, bbox_inches="tight")
            import matplotlib.pyplot as plt

            plt.close(fig)
        doc = {
            "bundle_schema": BUNDLE_SCHEMA,
            "model_type": model_type,
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "config": _json(config or {}),
            "sessions": _json(sessions or []),
            "parts": sorted(parts or {}),
            "plots": sorted(plots or {}),
            "versions": library_versions(),
        }
        (tmp / CONFIG_FILE).write_text(json.dumps(doc, indent=2) + "\n")
        (tmp / METRICS_FILE).write_text(json.dumps(_json(metrics or {}), indent=2) + "\n")
        check_new(out)
        os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out


def read_config(path: Path) -> dict:
    """The bundle's ``config.json``; BundleError (one line) for a missing or unknown bundle."""
    path = Path(path)
    file = path / CONFIG_FILE
    if not file.is_file():
        raise BundleError(f"{path} is not a model bundle (no {CONFIG_FILE}); give a directory `patchdata train` wrote")
    try:
        doc = json.loads(file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise BundleError(f"{file} is damaged ({exc}); train the model again") from None
    version = str(doc.get("bundle_schema", ""))
    try:
        major = int(version.split(".", 1)[0])
    except ValueError:
        major = -1
    if major not in READABLE_MAJORS:
        raise BundleError(
            f"{path} has bundle schema {version or 'none'!r}, this patchdata reads {', '.join(f'{m}.x' for m in READABLE_MAJORS)}; use the patchdata that wrote it or train again"
        )
    if doc.get("model_type") not in MODEL_TYPES:
        raise BundleError(f"{path} holds an unknown model type {doc.get('model_type')!r}; use the patchdata that wrote it")
    return doc


def read_metrics(path: Path) -> dict:
    """The bundle's ``metrics.json`` (empty when absent)."""
    file = Path(path) / METRICS_FILE
    return json.loads(file.read_text()) if file.is_file() else {}


def _model_class(model_type: str):
    from patchdata.entry_points import load_entry_point

    return load_entry_point(MODEL_TYPES[model_type])


def load_model(path: Path) -> Any:
    """The model of a single-model bundle, loaded with its class's ``load``."""
    doc = read_config(path)
    model_type = doc["model_type"]
    if model_type == "hybrid":
        raise BundleError(f"{path} is a bundle of parts ({', '.join(doc['parts'])}); load it with load_parts")
    if model_type == "imitation-lerobot":
        return load_lerobot_policy(path)
    return _model_class(model_type).load(Path(path) / MODEL_DIR)


def load_parts(path: Path) -> dict[str, Any]:
    """Every part of a ``hybrid`` bundle, loaded: part name -> model."""
    doc = read_config(path)
    if doc["model_type"] != "hybrid":
        return {doc["model_type"]: load_model(path)}
    return {name: load_model(Path(path) / name) for name in doc["parts"]}


def load_lerobot_policy(path: Path):
    """A policy trained through lerobot (its own ``from_pretrained``), with its processors."""
    from lerobot.policies.factory import get_policy_class

    doc = read_config(path)
    model_dir = Path(path) / MODEL_DIR
    policy_cls = get_policy_class(doc["config"]["policy"])
    return policy_cls.from_pretrained(str(model_dir))


def load_lerobot_processors(path: Path):
    """The (preprocessor, postprocessor) pair saved with a lerobot policy's bundle."""
    from lerobot.policies.factory import make_pre_post_processors

    policy_config = load_lerobot_policy(path).config
    return make_pre_post_processors(policy_config, pretrained_path=str(Path(path) / MODEL_DIR))


def describe(path: Path, indent: str = "") -> str:
    """A few lines for people: what the bundle is, what it was trained on, its metrics."""
    doc = read_config(path)
    metrics = read_metrics(path)
    lines = [f"{indent}{Path(path).name}: {doc['model_type']} (bundle schema {doc['bundle_schema']}, created {doc['created']})"]
    for s in doc.get("sessions", []):
        lines.append(
            f"{indent}  trained on {s.get('root')} ({s.get('mode')}, schema {s.get('schema_version')}, "
            f"{len(s.get('episodes', []))} episodes, {len(s.get('demo_episodes', []))} demos, fingerprint {s.get('fingerprint')})"
        )
    config = doc.get("config", {})
    if config:
        shown = ", ".join(f"{k}={_short(v)}" for k, v in config.items() if not isinstance(v, dict))
        if shown:
            lines.append(f"{indent}  config: {shown}")
    if metrics:
        shown = ", ".join(f"{k}={_short(v)}" for k, v in metrics.items() if not isinstance(v, (dict, list)))
        if shown:
            lines.append(f"{indent}  metrics: {shown}")
    if isinstance(config.get("spec"), dict):
        spec = config["spec"]
        lines.append(
            f"{indent}  skill spec: inputs={spec.get('inputs')}, camera={spec.get('camera') or 'none'}, image_size={spec.get('image_size') or '-'}, "
            f"frame={spec.get('frame')}, actions={spec.get('action_encoding')}, max_steps={spec.get('max_steps')}"
        )
    for phase, m in (metrics.get("heldout_by_phase") or {}).items():
        lines.append(
            f"{indent}  held-out {phase}: {m['frames']} frames, translation RMSE {m['translation_rmse_mm']:.2f} mm, "
            f"yaw RMSE {m['yaw_rmse_deg']:.2f} deg, gripper agreement {m['gripper_agreement']:.2f}"
        )
    phases = (metrics.get("heldout") or {}).get("by_phase") or {}
    if phases:
        lines.append(
            f"{indent}  held-out by plan phase (transitions / unexpected / false alarms / caught at tau): "
            + ", ".join(f"{k} {v['transitions']}/{v['unexpected']}/{v['false_alarms']}/{v['caught']}" for k, v in phases.items())
        )
    rep = metrics.get("representation") or {}
    if rep:
        lines.append(
            f"{indent}  what the inputs know of the true target: its frame errs {rep['frame_error_rms_mm']:.1f} mm RMS; "
            f"predicted from the inputs R2 {rep['true_target_r2']:.2f}, RMSE {rep['true_target_rmse_mm']:.1f} mm (grouped folds)"
        )
    if doc.get("plots"):
        lines.append(f"{indent}  plots: {', '.join(doc['plots'])}")
    v = doc.get("versions", {})
    lines.append(
        f"{indent}  versions: patchdata {v.get('patchdata')}, torch {v.get('torch')}, scikit-learn {v.get('scikit-learn')}, lerobot {v.get('lerobot')}"
    )
    for name in doc.get("parts", []):
        lines.append(describe(Path(path) / name, indent + "  "))
    return "\n".join(lines)


def _short(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, list) and len(value) > 4:
        return f"[{len(value)} values]"
    text = str(value)
    return text if len(text) <= 100 else text[:97] + "..."
