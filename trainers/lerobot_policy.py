"""lerobot's own policies (ACT, diffusion) trained by lerobot's own training script on a
session's LeRobot dataset: offline, on the CPU, from scratch (no pretrained weights).

A schema 2.0 dataset trains unmodified: its only ``action*`` feature is ``action`` (the
intended action), so lerobot's feature selection makes exactly that the policy output; the
policy reads ``observation.state`` and the cameras named in ``cameras`` (all by default).
Per-frame columns such as ``phase`` or ``patchdata_episode`` are not policy features.

The job runs ``lerobot-train`` in a subprocess (its console script, i.e.
``lerobot.scripts.lerobot_train``) with ``HF_HUB_OFFLINE=1``, reads its log for the loss
curve, and copies the last checkpoint's ``pretrained_model`` (lerobot's layout:
``config.json``, ``model.safetensors``, processor files) into the bundle's ``model/``. The
output directory is always new, so ``--resume`` is never needed; to continue a run by hand,
call ``lerobot-train --config_path=OUT/checkpoints/last/pretrained_model/train_config.json
--resume=true``.

Usage::

    cmd = train_command(ref, ImitationJob(policy="act", steps=200), Path("/tmp/act"))
    result = fit_lerobot_policy(ref, ImitationJob(policy="act", steps=200), progress=True)
"""

from __future__ import annotations

import json
import os
import re
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from patchdata.models.specs import PolicySpec
from trainers.config import ImitationJob
from trainers.result import Trained
from trainers.sessions import DataError, SessionRef

POLICIES = ("act", "diffusion")
LOSS_LINE = re.compile(r"\bstep:(\S+)\s.*?\bloss:([-+0-9.eE]+)")

SMALL_ACT = {
    "dim_model": 64,
    "n_heads": 2,
    "dim_feedforward": 128,
    "n_encoder_layers": 1,
    "n_decoder_layers": 1,
    "n_vae_encoder_layers": 1,
    "chunk_size": 10,
    "n_action_steps": 10,
    "latent_dim": 8,
}
"""A tiny ACT for tests and smoke runs (the ResNet-18 backbone stays)."""


def lerobot_train_script() -> str:
    """Path of lerobot's ``lerobot-train`` console script in this environment."""
    script = Path(sys.executable).with_name("lerobot-train")
    if not script.exists():
        found = shutil.which("lerobot-train")
        if not found:
            raise DataError("lerobot-train is not installed in this environment; install lerobot with its training extra")
        return found
    return str(script)


def _camera_shape(ref: SessionRef, camera: str) -> list[int]:
    info = json.loads((ref.root / "lerobot" / "meta" / "info.json").read_text())
    feature = info["features"].get(f"observation.images.{camera}")
    if feature is None:
        cams = [k.removeprefix("observation.images.") for k in info["features"] if k.startswith("observation.images.")]
        raise DataError(f"{ref.root} has no camera {camera!r}; its cameras: {', '.join(cams)}")
    h, w, c = feature["shape"]
    return [c, h, w]


def input_features(ref: SessionRef, cameras: tuple[str, ...]) -> dict | None:
    """lerobot ``policy.input_features`` for ``observation.state`` and ``cameras`` (None: all)."""
    if not cameras:
        return None
    info = json.loads((ref.root / "lerobot" / "meta" / "info.json").read_text())
    state = info["features"]["observation.state"]["shape"]
    out = {"observation.state": {"type": "STATE", "shape": list(state)}}
    for camera in cameras:
        out[f"observation.images.{camera}"] = {"type": "VISUAL", "shape": _camera_shape(ref, camera)}
    return out


def _value(v) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v)
    return str(v)


def train_command(ref: SessionRef, job: ImitationJob, output_dir: Path) -> list[str]:
    """The ``lerobot-train`` command line for ``job`` on ``ref``'s LeRobot dataset."""
    if job.policy not in POLICIES:
        raise DataError(f"unknown lerobot policy {job.policy!r}; one of {', '.join(POLICIES)}")
    args = [
        lerobot_train_script(),
        f"--dataset.repo_id=patchdata/{ref.name}",
        f"--dataset.root={ref.root / 'lerobot'}",
        "--dataset.use_imagenet_stats=false",
        f"--policy.type={job.policy}",
        "--policy.device=cpu",
        "--policy.push_to_hub=false",
        "--wandb.enable=false",
        f"--output_dir={output_dir}",
        f"--steps={job.steps}",
        f"--batch_size={job.batch_size}",
        "--num_workers=0",
        f"--log_freq={job.log_freq}",
        f"--save_freq={job.steps}",
        f"--seed={job.seed}",
    ]
    if job.policy in ("act", "diffusion"):
        args.append("--policy.pretrained_backbone_weights=null")
    features = input_features(ref, job.cameras)
    if features is not None:
        args.append(f"--policy.input_features={json.dumps(features)}")
    for key, value in job.policy_overrides.items():
        args.append(f"--policy.{key}={_value(value)}")
    return args


def parse_losses(log: str, log_freq: int) -> tuple[list[int], list[float]]:
    """(steps, losses) from a ``lerobot-train`` log (its ``step:N ... loss:X`` lines)."""
    steps, losses = [], []
    for match in LOSS_LINE.finditer(log):
        steps.append((len(steps) + 1) * log_freq)
        losses.append(float(match.group(2)))
    return steps, losses


def run_lerobot_train(
    cmd: list[str], threads: int, progress: bool, total: int, log_freq: int, name: str = "policy", log_path: Path | None = None
) -> tuple[str, float, float]:
    """Run ``cmd`` with offline, thread-limited settings; returns (log, wall s, child CPU s).

    The log is also written, line by line, to ``log_path`` (follow it with ``tail -f``).
    """
    from tqdm import tqdm

    env = {
        **os.environ,
        "HF_HUB_OFFLINE": "1",
        "HF_DATASETS_OFFLINE": "1",
        "WANDB_MODE": "disabled",
        "OMP_NUM_THREADS": str(threads),
        "MKL_NUM_THREADS": str(threads),
        "TOKENIZERS_PARALLELISM": "false",
    }
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    bar = tqdm(total=total, desc=f"lerobot-train {name}", unit="step", disable=not progress)
    chunks: list[str] = []
    sink = open(log_path, "w") if log_path is not None else None
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True, bufsize=1)
    assert proc.stdout is not None
    for line in proc.stdout:
        chunks.append(line)
        if sink is not None:
            sink.write(line)
            sink.flush()
        if LOSS_LINE.search(line):
            bar.update(min(log_freq, total - bar.n))
    rc = proc.wait()
    bar.close()
    if sink is not None:
        sink.close()
    wall = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    log = "".join(chunks)
    if rc != 0:
        tail = [line for line in log.splitlines() if line.strip()][-1:] or ["(no output)"]
        raise DataError(f"lerobot-train failed (exit {rc}): {tail[0][:300]}")
    return log, wall, cpu


def fit_lerobot_policy(refs: list[SessionRef], job: ImitationJob, progress: bool = True, threads: int | None = None, workdir: Path | None = None) -> Trained:
    """Train ``job.policy`` through lerobot on the one session in ``refs``.

    ``threads`` (default: this process's ``OMP_NUM_THREADS``, else 1) sizes the subprocess's
    torch pool. The run's log is written live to ``<tmp>/lerobot_train.log`` (the path is
    printed when ``progress`` is on) and kept in the bundle's ``model/``.
    """
    if threads is None:
        threads = int(os.environ.get("OMP_NUM_THREADS", "1") or 1)
    from trainers.plots import loss_curve

    if len(refs) != 1:
        raise DataError(f"a lerobot policy trains on one session's LeRobot dataset; got {len(refs)} (merge them with lerobot-edit-dataset first)")
    ref = refs[0]
    tmp = Path(tempfile.mkdtemp(prefix="lerobot-train-", dir=workdir))
    output_dir = tmp / "run"
    if progress:
        print(f"lerobot-train log: {tmp / 'lerobot_train.log'}", flush=True)
    try:
        cmd = train_command(ref, job, output_dir)
        log, wall, cpu = run_lerobot_train(cmd, threads, progress, job.steps, job.log_freq, job.policy, tmp / "lerobot_train.log")
        steps, losses = parse_losses(log, job.log_freq)
        model_dir = (output_dir / "checkpoints" / "last").resolve() / "pretrained_model"
        if not model_dir.exists():
            raise DataError(f"lerobot-train wrote no checkpoint under {output_dir / 'checkpoints'}")
        saved = tmp / "pretrained_model"
        shutil.copytree(model_dir, saved)
        shutil.copy(tmp / "lerobot_train.log", saved / "lerobot_train.log")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    shutil.rmtree(output_dir, ignore_errors=True)
    policy_config = json.loads((saved / "config.json").read_text())
    config = {
        **job.to_dict(),
        "policy": job.policy,
        "command": [Path(cmd[0]).name] + cmd[1:],
        "input_features": sorted(policy_config.get("input_features", {})),
        "output_features": sorted(policy_config.get("output_features", {})),
        "dataset": f"patchdata/{ref.name} at {ref.root / 'lerobot'}",
        "spec": PolicySpec.from_policy_config(job.policy, policy_config).to_dict(),
    }
    metrics = {
        "steps": job.steps,
        "final_loss": losses[-1] if losses else float("nan"),
        "loss_steps": steps,
        "loss": losses,
        "wall_s": wall,
        "cpu_s": cpu,
        "s_per_step": wall / max(job.steps, 1),
    }
    plots = {"loss.png": loss_curve(losses, f"lerobot {job.policy} training loss ({ref.name}, batch {job.batch_size})", "step", steps)} if losses else {}
    return Trained("imitation-lerobot", model_dir=saved, config=config, metrics=metrics, plots=plots, scratch=tmp)
