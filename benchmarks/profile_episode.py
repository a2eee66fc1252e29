"""Where an episode's CPU goes: one recorded patch episode and one evaluated episode per condition.

Each episode runs in this process with the real parts (robosuite, MuJoCo, the planner, the
models, the MCAP writer, lerobot's dataset builder) while :class:`cpu_account.CpuAccount`
charges every second of process CPU (all threads) to one category: MuJoCo's physics
(``mj_step1/2``, ``mj_forward``), robosuite's environment step (substep loop, observables),
the arm and gripper controllers (robosuite's OSC, the impedance law), rendering per camera,
perception, the task's own step and observation code, planning (world-model build, inverse
kinematics, forward kinematics, collision checks, RRT search, smoothing), the failure map,
the VAE, the forest, the DMP, the initiation set, the controllers' own logic, anomaly
labelling, frame capture, MCAP writing (image encoding apart), and for the recorded
episode the session's derived files (the LeRobot build apart). ``other`` is everything no
category claims. Beside it: the *bare-MuJoCo floor*, ``mj_step`` alone for the same number of
substeps from the same states.

Each condition runs its first trial once unmeasured first: a worker pays for imports and
first calls once, not per episode. ``--compare`` runs every episode twice in one process, first on the reference paths (every
exact speed-up off, :func:`patchdata.speed.reference`, and full-detail robot meshes) and then
as shipped, and prints the two totals side by side with their ratio: the before/after table.

Usage::

    uv run python benchmarks/profile_episode.py                          # planner + recorded episode
    uv run python benchmarks/profile_episode.py --models models/demo --compare
    uv run python benchmarks/profile_episode.py --models models/demo --conditions hybrid --trials 1,8,15
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cpu_account import CpuAccount  # noqa: E402

from patchdata._runtime import import_robosuite, limit_threads, prepare  # noqa: E402

prepare()
limit_threads(1)
import_robosuite()  # quietly, before anything imports it


def instrument(account: CpuAccount) -> None:
    """Wrap the functions whose CPU the table reports (see the module docstring)."""
    import cv2
    import mujoco
    from robosuite.environments.base import MujocoEnv
    from robosuite.robots.fixed_base_robot import FixedBaseRobot

    from eval import learned
    from patchdata import control, rollout
    from patchdata.anomaly import AnomalyDetector
    from patchdata.dataset import mcap_episode, session
    from patchdata.models.dmp import DMP
    from patchdata.models.failure_map import FailureMap
    from patchdata.models.initiation import InitiationSet
    from patchdata.models.skill import ForestSkill
    from patchdata.models.vae import ImageVAE
    from patchdata.perception import ContactSensor, TagPoseEstimator
    from patchdata.planning import ik, rrt, segments
    from patchdata.planning.door_planner import DoorPlanner
    from patchdata.planning.executor import PlanExecutor
    from patchdata.planning.shape_insertion_planner import InsertionPlanner
    from patchdata.planning.world_model import WorldModel
    from patchdata.rendering import CameraRig
    from patchdata.tasks.base import Task

    physics = "MuJoCo physics (mj_step1/2, mj_forward)"
    for name in ("mj_step", "mj_step1", "mj_step2", "mj_forward"):
        account.wrap(mujoco, name, physics)
    account.wrap(MujocoEnv, "step", "robosuite env step (substep loop, observables)")
    account.wrap(MujocoEnv, "reset", "robosuite env reset")
    account.wrap(FixedBaseRobot, "control", "arm + gripper controller (robosuite OSC)")
    fast = sys.modules.get("patchdata.tasks.substeps")
    if fast is not None:
        account.wrap(fast, "control_substep", "arm + gripper controller (robosuite OSC)")
        account.wrap(fast, "policy_substep", "arm + gripper controller (robosuite OSC)")
        account.wrap(fast.SubstepLoop, "step", "robosuite env step (substep loop, observables)")
    account.wrap(CameraRig, "render", lambda self, camera: f"render {camera}")
    account.wrap(TagPoseEstimator, "estimate", "perception (tags, contact)")
    account.wrap(ContactSensor, "in_contact", "perception (tags, contact)")
    account.wrap(Task, "step", "task step + observe (patchdata)")
    account.wrap(Task, "observe", "task step + observe (patchdata)")
    account.wrap(Task, "reset", "task reset (trial set-up, settling)")
    account.wrap(WorldModel, "__init__", "planning: world-model build")
    account.wrap(WorldModel, "set_config", "planning: forward kinematics")
    account.wrap(WorldModel, "site_jacobian", "planning: forward kinematics")
    account.wrap(WorldModel, "_collide", "planning: collision checks")
    account.wrap(ik, "_attempt", "planning: inverse kinematics")
    account.wrap(rrt, "rrt_connect", "planning: RRT search")
    account.wrap(rrt, "smooth", "planning: smoothing")
    account.wrap(segments, "path_waypoints", "planning: waypoints")
    account.wrap(InsertionPlanner, "plan", "planning: other")
    account.wrap(DoorPlanner, "plan", "planning: other")
    account.wrap(FailureMap, "predict", "failure map")
    account.wrap(ImageVAE, "transform", "VAE")
    account.wrap(ForestSkill, "predict", "forest")
    account.wrap(InitiationSet, "sample", "initiation set")
    account.wrap(InitiationSet, "contains", "initiation set")
    account.wrap(DMP, "rollout", "DMP")
    for cls in (PlanExecutor, control.GeneratorController, learned.ForestController, learned.DMPController, learned.LeRobotController):
        account.wrap(cls, "act", "controller logic (executor, expert, policies)")
    account.wrap(AnomalyDetector, "label", "anomaly labelling")
    account.wrap(rollout._Snapshot, "capture", "frame capture (sim state, poses)")
    for name in [n for n in vars(mcap_episode.EpisodeWriter) if n.startswith("write_") or n in ("close", "__exit__")]:
        account.wrap(mcap_episode.EpisodeWriter, name, "MCAP writing")
    account.wrap(cv2, "imencode", "image encoding (MCAP frames)")
    account.wrap(session, "build_lerobot", "LeRobot build")
    account.wrap(session, "rebuild_derived", "session finalize (table, checks, hashes)")


class PhysicsFloor:
    """Keeps the simulator state at every control step, to time bare ``mj_step`` from them."""

    def __init__(self) -> None:
        self.states: list[tuple] = []
        self.substeps_per_step = 0
        self._model = None

    def install(self, account: CpuAccount) -> None:
        """Capture the state before every control step (outside the accounting)."""
        from patchdata.tasks.base import Task

        original = Task._raw_step
        floor = self

        def raw_step(task, raw):
            d = task.sim.data._data
            floor._model = task.sim.model._model
            floor.substeps_per_step = int(round(task.env.control_timestep / task.env.model_timestep))
            floor.states.append((d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.qacc_warmstart.copy(), d.time))
            out = original(task, raw)
            floor.states[-1] += (d.ctrl.copy(),)
            return out

        account._originals.append((Task, "_raw_step", original))
        Task._raw_step = raw_step

    def measure(self) -> tuple[int, float]:
        """(substeps, CPU seconds) of ``mj_step`` from the kept states with their last controls."""
        import mujoco

        if not self.states:
            return 0, 0.0
        model = self._model
        data = mujoco.MjData(model)
        n = 0
        cpu = 0.0
        for qpos, qvel, act, warm, t, ctrl in self.states:
            data.qpos[:], data.qvel[:], data.act[:], data.qacc_warmstart[:], data.time = qpos, qvel, act, warm, t
            data.ctrl[:] = ctrl
            t0 = time.process_time()
            for _ in range(self.substeps_per_step):
                mujoco.mj_step(model, data)
            cpu += time.process_time() - t0
            n += self.substeps_per_step
        return n, cpu


@dataclass
class Profiled:
    """One profiled episode."""

    label: str
    account: CpuAccount
    frames: int
    outcome: str
    substeps: int
    floor_cpu: float


def _profile(label: str, run) -> Profiled:
    account = CpuAccount()
    instrument(account)
    floor = PhysicsFloor()
    floor.install(account)
    try:
        with account.measure():
            frames, outcome = run()
    finally:
        account.restore()
    substeps, floor_cpu = floor.measure()
    return Profiled(label, account, frames, outcome, substeps, floor_cpu)


def record_one(task_kwargs: dict, trial: int, seed: int, out: Path) -> tuple[int, str]:
    """One Algorithm 1 episode of ``trial`` into a session at ``out`` plus its derived files."""
    from patchdata.dataset.session import Session, rebuild_derived
    from patchdata.tasks import make
    from recorders.config import RecorderConfig
    from recorders.episode import EpisodeRunner

    config = RecorderConfig(episodes=1, camera_size=task_kwargs["camera_height"], seed=seed)
    task = make("shape-insertion", **task_kwargs)
    try:
        session = Session(out)
        session.episode_dir.mkdir(parents=True, exist_ok=True)
        runner = EpisodeRunner(task, config)
        summary = runner.run(trial, session.episode_path(trial), runner.config_attachment())
        rebuild_derived(session, config.to_dict(), task.config.control_freq)
    finally:
        task.close()
    return summary["frames"], summary["outcome"]


def evaluate_one(task, condition: str, models_dir: Path | None, trial: int, out: Path, eval_seed: int = 0) -> tuple[int, str]:
    """One evaluated episode of ``condition`` on ``trial``, as ``patchdata eval`` runs it."""
    from eval.conditions import parse_condition
    from eval.protocol import Cell, EvalConfig, Evaluator, Item

    cond = parse_condition(condition)
    config = EvalConfig(trials=(trial,), seeds=(eval_seed,), models=str(models_dir) if models_dir else None)
    evaluator = Evaluator(out, config)
    cell = Cell("shape-insertion-v0", False, cond)
    evaluator._tasks[(cell.task, cell.obstacle)] = task
    evaluator.models(cell)  # loading the bundle is not part of an episode
    summary = evaluator.run(Item(cell, 0, eval_seed, trial, trial))
    return summary["frames"], summary["outcome"]


def print_profile(p: Profiled) -> None:
    """The category table of one episode."""
    total = p.account.total_cpu
    print(f"\n{p.label}: {p.frames} frames, {p.outcome}; {total:.2f} CPU s, {p.account.total_wall:.2f} s wall")
    print(f"  {'category':<52} {'CPU s':>8} {'share':>6} {'calls':>8}")
    for name, secs, calls in p.account.table():
        if secs < 0.005 * total and name != "other":
            continue
        print(f"  {name:<52} {secs:8.2f} {100 * secs / total:5.1f}% {calls:8d}")
    print(f"  {'bare-MuJoCo floor: mj_step x ' + str(p.substeps) + ' from the same states':<52} {p.floor_cpu:8.2f} {100 * p.floor_cpu / total:5.1f}%")


def _load() -> str:
    try:
        return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "load average unknown"


def main() -> None:
    """Profile and print."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--models", type=Path, default=None, help="a `patchdata train all` bundle (hybrid, dmp, imitation need one)")
    parser.add_argument("--conditions", default="planner,hybrid,dmp,imitation")
    parser.add_argument("--trials", default="1", help="evaluated trials, e.g. 1,8,15 (default 1)")
    parser.add_argument("--record-trial", type=int, default=1, help="trial of the recorded patch episode (default 1)")
    parser.add_argument("--camera-size", type=int, default=64)
    parser.add_argument("--no-record", action="store_true", help="skip the recorded episode")
    parser.add_argument("--compare", action="store_true", help="also run every episode on the reference paths first (before/after)")
    args = parser.parse_args()

    from patchdata import speed
    from patchdata.tasks import make

    conditions = [c for c in args.conditions.split(",") if c]
    if args.models is None:
        skipped = [c for c in conditions if c != "planner"]
        if skipped:
            print(f"no --models: skipping {', '.join(skipped)}")
        conditions = [c for c in conditions if c == "planner"]
    trials = [int(t) for t in args.trials.split(",")]
    size = args.camera_size
    variants = [("before", speed.REFERENCE), ("after", speed.SHIPPED)] if args.compare else [("after", speed.SHIPPED)]
    print(f"{_load()} at start, {os.cpu_count()} CPUs; one thread per simulator; per-call accounting overhead {CpuAccount.overhead() * 1e6:.2f} us")
    scratch = Path(tempfile.mkdtemp(prefix="profile-episode-"))
    results: dict[str, dict[str, Profiled]] = {}
    try:
        for variant, settings in variants:
            with speed.using(settings):
                task_kwargs = {"camera_height": size, "camera_width": size, **speed.task_overrides(settings)}
                if not args.no_record:
                    label = f"recorded patch episode, trial {args.record_trial}, {size} px"
                    results.setdefault(label, {})[variant] = p = _profile(
                        label, lambda: record_one(task_kwargs, args.record_trial, 0, scratch / variant / "record")
                    )
                    print(f"[{variant}]", end="")
                    print_profile(p)
                task = make("shape-insertion", **task_kwargs)
                try:
                    for condition in conditions:
                        # warm-up: first calls import modules and initialise torch and sklearn
                        evaluate_one(task, condition, args.models, trials[0], scratch / variant / "warmup" / condition)
                        for trial in trials:
                            label = f"evaluated episode, {condition}, trial {trial}"
                            out = scratch / variant / "eval" / f"{condition}-{trial}"
                            results.setdefault(label, {})[variant] = p = _profile(label, lambda: evaluate_one(task, condition, args.models, trial, out))
                            print(f"[{variant}]", end="")
                            print_profile(p)
                finally:
                    task.close()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    print(f"\n{_load()} at the end")
    header = f"{'episode':<52} {'frames':>6} {'outcome':>8}"
    if args.compare:
        print(f"\n{header} {'before CPU s':>12} {'after CPU s':>11} {'ratio':>6} {'after wall s':>12}")
        for label, pair in results.items():
            b, a = pair["before"], pair["after"]
            same = "" if (b.frames, b.outcome) == (a.frames, a.outcome) else f"  (before: {b.frames} frames, {b.outcome})"
            print(
                f"{label:<52} {a.frames:>6} {a.outcome:>8} {b.account.total_cpu:12.2f} {a.account.total_cpu:11.2f} {b.account.total_cpu / a.account.total_cpu:5.2f}x {a.account.total_wall:12.2f}{same}"
            )
    else:
        print(f"\n{header} {'CPU s':>8} {'wall s':>8} {'floor CPU s':>11}")
        for label, pair in results.items():
            a = pair["after"]
            print(f"{label:<52} {a.frames:>6} {a.outcome:>8} {a.account.total_cpu:8.2f} {a.account.total_wall:8.2f} {a.floor_cpu:11.2f}")
    evaluated = [pair["after"].account.total_cpu for label, pair in results.items() if label.startswith("evaluated")]
    if evaluated:
        print(f"mean evaluated episode: {np.mean(evaluated):.2f} CPU s over {len(evaluated)}")


if __name__ == "__main__":
    main()
