"""Render both cameras of one trial's start state and print its true and perceived poses.

Writes DIR/overhead.png, DIR/angled.png and DIR/poses.json.

Example:
    patchdata render --task shape-insertion --trial 3 --obstacle --out runs/render
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from patchdata.cli import CliError
from patchdata.commands.common import add_task_argument, check_obstacle, resolve_task


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of ``patchdata render``."""
    add_task_argument(parser)
    parser.add_argument("--trial", type=int, default=0, help="trial index (default: 0)")
    parser.add_argument("--obstacle", action="store_true", help="place the obstacle (shape-insertion only)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the start-state jitter and perception error (default: 0)")
    parser.add_argument("--size", type=int, default=256, help="image height and width in pixels (default: 256)")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="folder for the images and poses.json")


def pose_table(true: dict, perceived: dict) -> list[str]:
    """Lines comparing true and perceived positions (mm error) and yaw."""
    import numpy as np

    lines = [f"{'object':<18} {'true position (m)':<26} {'perceived position (m)':<26} {'error':>8}"]
    for key in sorted(true):
        t, p = true[key], perceived[key]
        err = float(np.linalg.norm(t.position - p.position)) * 1000
        fmt = lambda v: "(" + ", ".join(f"{x:+.4f}" for x in v) + ")"  # noqa: E731
        lines.append(f"{key:<18} {fmt(t.pos):<26} {fmt(p.pos):<26} {err:6.1f}mm")
    return lines


def run(args: argparse.Namespace) -> int:
    """Reset the trial, write both images and the poses."""
    spec = resolve_task(args.task)
    check_obstacle(spec, args.obstacle)
    if not 0 <= args.trial < spec.n_trials:
        raise CliError(f"trial {args.trial} out of range; {spec.id} has trials 0..{spec.n_trials - 1}")
    if args.size < 16 or args.size > 2048:
        raise CliError(f"--size {args.size} out of range; use 16..2048 pixels")
    from PIL import Image

    from patchdata.tasks import make_task

    task = make_task(spec.id, camera_size=args.size, obstacle=args.obstacle)
    try:
        obs = task.reset(trial=args.trial, seed=args.seed)
        args.out.mkdir(parents=True, exist_ok=True)
        for camera in ("overhead", "angled"):
            Image.fromarray(task.render(camera)).save(args.out / f"{camera}.png")
        true = task.true_objects()
        print(f"{spec.id} {task.describe_trial(args.trial)} (seed {args.seed}{', obstacle' if args.obstacle else ''})")
        print("\n".join(pose_table(true, obs.objects)))
        print(f"end effector at ({', '.join(f'{v:+.4f}' for v in obs.eef_pos)}), contact: {obs.contact}")
        payload = {
            "task": spec.id,
            "trial": args.trial,
            "seed": args.seed,
            "obstacle": args.obstacle,
            "true": {k: v.as_dict() for k, v in true.items()},
            "perceived": {k: v.as_dict() for k, v in obs.objects.items()},
            "eef": {"pos": obs.eef_pos.round(6).tolist(), "quat": obs.eef_quat.round(6).tolist()},
        }
        (args.out / "poses.json").write_text(json.dumps(payload, indent=2))
        print(f"wrote {args.out / 'overhead.png'}, {args.out / 'angled.png'} and {args.out / 'poses.json'}")
    finally:
        task.close()
    return 0
