"""Do the scripted expert's demonstrations keep clear of the obstacle? All 21 trials, both modes.

Runs the recorder's Algorithm 1 episodes (``recorders.episode.record_episode``) on the
obstacle task without rendering or logging, and reports per episode the outcome, whether the
planner found a plan, who finished and -- the point -- whether and where the hand or the
piece touched the obstacle during the demonstration (phase and step). A demonstration that
hits the obstacle would teach the DMP and the imitation policy to hit it.

Usage::

    uv run python benchmarks/obstacle_demos.py                 # both modes, seed 0
    uv run python benchmarks/obstacle_demos.py --mode full-demo --seed 3 --trials 0,1
"""

from __future__ import annotations

import argparse
import time

from patchdata._runtime import prepare

prepare()

from patchdata.control import Controller  # noqa: E402


class HitWatch(Controller):
    """Wraps the expert and notes the first step at which the task reports an obstacle hit."""

    def __init__(self, inner: Controller, task) -> None:
        self.inner, self.task = inner, task
        self.noisy, self.cameras = inner.noisy, inner.cameras
        self.steps = 0
        self.hit: tuple[str, int] | None = None
        self._was_hit = False

    def start(self, task, obs) -> None:
        self._was_hit = task.hit_obstacle
        self.inner.start(task, obs)

    def act(self, obs, images):
        out = self.inner.act(obs, images)
        if out is not None and hasattr(out, "phase"):
            self.steps += 1
            if self.task.hit_obstacle and not self._was_hit and self.hit is None:
                self.hit = (out.phase, self.steps)
        return out

    def decisions(self):
        return self.inner.decisions()


def main() -> None:
    """Run the episodes and print one line each, then the totals."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mode", choices=("patch", "full-demo", "both"), default="both")
    parser.add_argument("--seed", type=int, default=0, help="session seed (episode e has seed seed*100003+e)")
    parser.add_argument("--trials", default="all", help="'all' or a list 0,3,7")
    args = parser.parse_args()

    import recorders.episode as episode
    from patchdata.rollout import Rollout
    from patchdata.tasks import make
    from recorders.config import RecorderConfig, episode_seed

    trials = range(21) if args.trials == "all" else [int(t) for t in args.trials.split(",")]
    task = make("shape-insertion", obstacle=True, camera_height=32, camera_width=32)
    make_expert = episode.make_expert
    for mode in ("patch", "full-demo") if args.mode == "both" else (args.mode,):
        config = RecorderConfig(mode=mode, obstacle=True, seed=args.seed)
        hits = demos = 0
        for trial in trials:
            watches: list[HitWatch] = []

            def watched(task, config, watches=watches):
                watch = HitWatch(make_expert(task, config), task)
                watches.append(watch)
                return watch

            episode.make_expert = watched
            t0 = time.perf_counter()
            result = episode.record_episode(Rollout(task, noise=config.noise), trial, episode_seed(config, trial), config)
            hit = watches[0].hit if watches else None
            demos += bool(watches)
            hits += hit is not None
            print(
                f"{mode:<9} trial {trial:>2}  {result.outcome.outcome:<8} {result.outcome.reason:<16} "
                f"{'no plan' if result.no_plan else 'plan':<8} finisher={result.finisher or '-':<9} "
                f"expert steps {result.finisher_steps:>4}  hit: {hit or 'no'}  ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
        episode.make_expert = make_expert
        print(f"{mode}: {demos} demonstrations over {len(trials)} trials, {hits} touched the obstacle")
    task.close()


if __name__ == "__main__":
    main()
