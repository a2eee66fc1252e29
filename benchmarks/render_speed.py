"""Control steps per second with both cameras rendered every step, against no cameras.

Runs the same shape-insertion control loop three ways in one process and prints the
ratios: no cameras; both cameras every step with the project's settings (shadows and
reflections off); both cameras with MuJoCo's default shadows and reflections on.

    uv run python benchmarks/render_speed.py [--steps 200] [--size 128]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def loop(task, steps: int, render: bool) -> float:
    """Control steps per second of a slow back-and-forth motion, rendering if asked."""
    task.reset(trial=0, seed=0)
    action = task.hold_action()
    start = time.perf_counter()
    for i in range(steps):
        action[:3] = [0.004 * np.sin(i / 10), 0.004 * np.cos(i / 10), 0.0]
        task.step(action)
        if render:
            task.render("overhead")
            task.render("angled")
    return steps / (time.perf_counter() - start)


def main() -> None:
    """Measure and print the three rates and their ratios."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--size", type=int, default=128, help="camera height and width")
    args = parser.parse_args()

    from patchdata.tasks import make  # sets MUJOCO_GL before mujoco is imported

    import mujoco

    task = make("shape-insertion", camera_height=args.size, camera_width=args.size)
    task.reset(trial=0, seed=0)
    task.render("overhead")  # create the GL context outside the timing
    bare = loop(task, args.steps, render=False)
    cameras = loop(task, args.steps, render=True)
    for renderer in task.cameras._renderers.values():
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = True
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = True
    effects = loop(task, args.steps, render=True)
    print(f"shape-insertion, {args.steps} control steps at {task.config.control_freq} Hz, cameras {args.size}x{args.size}")
    print(f"no cameras                         {bare:7.1f} steps/s")
    print(f"2 cameras, shadows/reflections off {cameras:7.1f} steps/s   ({cameras / bare:.2f} x no cameras)")
    print(f"2 cameras, shadows/reflections on  {effects:7.1f} steps/s   ({effects / bare:.2f} x no cameras)")
    print(f"turning the effects off renders {cameras / effects:.2f} x faster")
    print(f"real time needs {task.config.control_freq} steps/s")


if __name__ == "__main__":
    main()
