"""The rendering change on the images and on the outcomes of the conditions that read images.

Patchdata's cameras draw a coarse render-only copy of the robot's meshes and antialias by 2x
supersampling (``TaskConfig.render_mesh_cell_m``, ``TaskConfig.antialiasing``); before, they
drew robosuite's full meshes with MuJoCo's 4x multisampling. This script shows both on the
same states and runs the same evaluated episodes (same trials, same evaluation seed) both
ways:

1. per camera, an image before and after (saved side by side with ``--images``), the mean
   absolute difference, the share of pixels that differ by more than 48 of 255, and the CPU
   per image of each, measured in one run;
2. for each condition that reads a camera (the hybrid's skill, pure imitation; the planner and
   the DMP read none, so their episodes are the same), the outcome table before and after and
   the trials whose outcome changed.

Usage::

    uv run python benchmarks/render_outcomes.py --models models/demo --trials 0-20
    uv run python benchmarks/render_outcomes.py --images docs/images/render-before-after.png --no-episodes
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

from patchdata._runtime import limit_threads, prepare

prepare()
limit_threads(1)

BEFORE = {"render_mesh_cell_m": 0.0, "antialiasing": "multisample"}
"""The task settings of the former rendering."""


def _tasks(size: int, obstacle: bool = False):
    from patchdata.tasks import make

    kwargs = {"camera_height": size, "camera_width": size, "obstacle": obstacle}
    return make("shape-insertion", **kwargs, **BEFORE), make("shape-insertion", **kwargs)


def compare_images(size: int, out: Path | None) -> None:
    """Images before/after on the same states, their differences and CPU per image."""
    from patchdata.spaces import CAMERAS

    before, after = _tasks(size, obstacle=True)
    rows, stats = [], {c: {"diff": [], "far": [], "before": 0.0, "after": 0.0} for c in CAMERAS}
    try:
        for task in (before, after):
            task.reset(trial=9, seed=0)
        for step in range(40):
            for task in (before, after):
                action = task.hold_action(gripper=1.0 if step > 25 else -1.0)
                action[:3] = [0.006, -0.003, -0.006 if step < 25 else 0.004]
                task.step(action)
            for camera in CAMERAS:
                t0 = time.process_time()
                a = before.render(camera)
                t1 = time.process_time()
                b = after.render(camera)
                t2 = time.process_time()
                s = stats[camera]
                s["before"] += t1 - t0
                s["after"] += t2 - t1
                diff = np.abs(a.astype(int) - b)
                s["diff"].append(diff.mean())
                s["far"].append((diff.max(axis=2) > 48).mean())
                if step in (10, 39):
                    rows.append((camera, step, a, b))
        n = 40
        print(f"{size} px, 40 states of trial 9 with the obstacle; CPU per image, {os.getloadavg()[0]:.2f} load")
        print(f"{'camera':<10} {'before ms':>10} {'after ms':>9} {'ratio':>6} {'mean |diff|':>12} {'pixels > 48':>12}")
        for camera, s in stats.items():
            print(
                f"{camera:<10} {1e3 * s['before'] / n:10.2f} {1e3 * s['after'] / n:9.2f} {s['before'] / s['after']:5.2f}x {np.mean(s['diff']):12.2f} {100 * np.mean(s['far']):11.2f}%"
            )
        print(
            f"faces drawn from: {after.cameras.render_copy.faces} (coarse copy, visual and collision meshes) vs {int(sum(before.sim.model._model.mesh_facenum))}"
        )
    finally:
        before.close()
        after.close()
    if out is not None:
        from PIL import Image

        scale = max(1, 192 // size)
        strips = [np.concatenate([a, np.full((size, 2, 3), 255, np.uint8), b], axis=1) for camera, step, a, b in rows if step == 39]
        grid = np.concatenate([np.concatenate([s, np.full((2, s.shape[1], 3), 255, np.uint8)], axis=0) for s in strips], axis=0)
        Image.fromarray(grid).resize((grid.shape[1] * scale, grid.shape[0] * scale), Image.NEAREST).save(out)
        print(f"wrote {out}: before (left) and after (right), overhead / angled / wrist")


def compare_outcomes(models: Path, conditions: list[str], trials: list[int], size: int) -> None:
    """The outcome table of each condition with the former and the current rendering."""
    from eval.conditions import parse_condition
    from eval.protocol import Cell, EvalConfig, Evaluator, Item

    class _Evaluator(Evaluator):
        def __init__(self, out, config, task_kwargs) -> None:
            super().__init__(out, config)
            self.task_kwargs = task_kwargs

        def task(self, cell):
            key = (cell.task, cell.obstacle)
            if key not in self._tasks:
                from patchdata.tasks import make

                self._tasks[key] = make(cell.task, camera_height=size, camera_width=size, obstacle=cell.obstacle, **self.task_kwargs)
            return self._tasks[key]

    scratch = Path(tempfile.mkdtemp(prefix="render-outcomes-"))
    config = EvalConfig(trials=tuple(trials), seeds=(0,), models=str(models), camera_size=size)
    try:
        for name in conditions:
            cell = Cell("shape-insertion-v0", False, parse_condition(name))
            outcomes = {}
            for label, kwargs in (("before", BEFORE), ("after", {})):
                evaluator = _Evaluator(scratch / label, config, kwargs)
                try:
                    outcomes[label] = {t: evaluator.run(Item(cell, 0, 0, t, t))["outcome"] for t in trials}
                finally:
                    evaluator.close()
            changed = [t for t in trials if outcomes["before"][t] != outcomes["after"][t]]
            for label in ("before", "after"):
                c = Counter(outcomes[label].values())
                print(
                    f"{name:<10} {label:<7} success {c['success']:>2}  partial {c['partial']:>2}  failure {c['failure']:>2}   (trials {','.join(map(str, trials))}, eval seed 0)"
                )
            print(f"{name:<10} changed: {', '.join(f'trial {t}: {outcomes["before"][t]} -> {outcomes["after"][t]}' for t in changed) or 'none'}")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def main() -> None:
    """Compare and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, default=None, help="a `patchdata train all` bundle (for the outcome tables)")
    parser.add_argument("--conditions", default="hybrid,imitation")
    parser.add_argument("--trials", default="0-20", help="e.g. 0-20 or 1,8,15")
    parser.add_argument("--camera-size", type=int, default=64)
    parser.add_argument("--images", type=Path, default=None, help="save the before/after image pair here")
    parser.add_argument("--no-episodes", action="store_true", help="only the images")
    args = parser.parse_args()
    compare_images(args.camera_size, args.images)
    if args.no_episodes or args.models is None:
        return
    if "-" in args.trials:
        lo, hi = (int(v) for v in args.trials.split("-"))
        trials = list(range(lo, hi + 1))
    else:
        trials = [int(t) for t in args.trials.split(",")]
    compare_outcomes(args.models, [c for c in args.conditions.split(",") if c], trials, args.camera_size)


if __name__ == "__main__":
    main()
