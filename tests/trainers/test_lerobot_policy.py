"""lerobot's ACT trains a few steps through lerobot's own training script on a patchdata
dataset, unmodified, and its checkpoint loads from the bundle."""

from __future__ import annotations

import numpy as np
import pytest

from patchdata.models.bundle import load_model, read_config, read_metrics
from trainers.config import ImitationJob
from trainers.lerobot_policy import SMALL_ACT, fit_lerobot_policy, parse_losses, train_command

pytestmark = pytest.mark.slow


def test_the_command_is_offline_and_from_scratch(refs, tmp_path):
    cmd = train_command(refs[0], ImitationJob(policy="act", cameras=("wrist",)), tmp_path / "run")
    assert "--policy.pretrained_backbone_weights=null" in cmd and "--dataset.use_imagenet_stats=false" in cmd
    assert "--policy.push_to_hub=false" in cmd and "--wandb.enable=false" in cmd and "--num_workers=0" in cmd
    features = next(a for a in cmd if a.startswith("--policy.input_features="))
    assert "observation.images.wrist" in features and "observation.images.overhead" not in features


def test_parse_losses():
    log = "INFO step:10 smpl:80 ep:0 epch:0.10 loss:5.123 grdn:1\nINFO step:20 smpl:160 ep:1 epch:0.2 loss:4.5 grdn:1\n"
    assert parse_losses(log, 10) == ([10, 20], [5.123, 4.5])


def test_act_trains_a_few_steps_on_a_patchdata_dataset(refs, tmp_path):
    job = ImitationJob(policy="act", steps=2, batch_size=2, log_freq=1, cameras=("overhead", "wrist"), policy_overrides=SMALL_ACT)
    result = fit_lerobot_policy(refs, job, progress=False, threads=1, workdir=tmp_path)
    path = result.save(tmp_path / "act", [r.to_dict() for r in refs])
    metrics = read_metrics(path)
    assert metrics["loss_steps"] == [1, 2] and all(np.isfinite(metrics["loss"]))
    config = read_config(path)["config"]
    assert config["output_features"] == ["action"]  # executed_action is not a policy output
    assert config["input_features"] == ["observation.images.overhead", "observation.images.wrist", "observation.state"]
    policy = load_model(path)
    assert policy.config.chunk_size == SMALL_ACT["chunk_size"]
    # the trained policy acts on a recorded frame, the same way each time it is loaded
    import torch
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from patchdata.models.bundle import load_lerobot_processors

    frame = LeRobotDataset(f"patchdata/{refs[0].name}", root=refs[0].root / "lerobot")[10]
    obs = {k: v for k, v in frame.items() if k.startswith("observation.")}
    actions = []
    for _ in range(2):
        policy = load_model(path).eval()
        pre, post = load_lerobot_processors(path)
        with torch.no_grad():
            actions.append(post(policy.select_action(pre(obs))))
    assert actions[0].shape == (1, 8) and torch.isfinite(actions[0]).all()
    assert torch.equal(actions[0], actions[1])
    assert (path / "model" / "model.safetensors").exists() and (path / "loss.png").exists()
    assert not any(p.name.startswith("lerobot-train-") for p in tmp_path.iterdir())  # the scratch run is gone
