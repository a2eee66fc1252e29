"""Wrist forces and unexpected transitions of the pure door planner, per trial.

Runs the door planner's plan on each of the 10 door trials (one seed) with the default
executor and anomaly detector, and prints per trial: the outcome, the opening angle, the
norm of the compensated wrist force (median, 95th percentile, max) over the control steps of
the ``grasp`` and of the ``turn`` phase, and the unexpected transitions with their reasons.
docs/tasks-door.md keeps the table from before and after the door was made compliant;
``--impedance osc`` reproduces "before" (robosuite's stiff OSC throughout), the default
``franka`` is the task as it is (Franka's example Cartesian impedance while holding),
``frankapy`` the stiffer frankapy defaults.

    uv run python benchmarks/door_forces.py [--seed 0] [--trials 0-9] [--impedance franka] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter

import numpy as np

PHASES = ("grasp", "turn")
IMPEDANCES = {"osc": None, "franka": "FRANKA_EXAMPLE", "frankapy": "FRANKAPY_DEFAULT"}
"""``--impedance`` choices: the holding impedance's name in :mod:`patchdata.tasks.impedance`
(None: robosuite's stiff OSC throughout, the task before it was made compliant)."""


def _trials(text: str) -> list[int]:
    if "-" in text:
        lo, hi = (int(v) for v in text.split("-"))
        return list(range(lo, hi + 1))
    return [int(v) for v in text.split(",")]


def run_trial(task, trial: int, seed: int) -> dict:
    """Plan and execute one trial; the per-step force norms by phase and the transitions."""
    from patchdata.anomaly import AnomalyDetector
    from patchdata.planning import make_planner
    from patchdata.planning.executor import ExecutorConfig
    from patchdata.planning.plan import NoPlanError
    from patchdata.rollout import Rollout

    obs = task.reset(trial=trial, seed=seed)
    try:
        plan = make_planner("door-opening", seed).plan(obs)
    except NoPlanError as exc:
        return {"trial": trial, "outcome": "no_plan", "reason": exc.reason, "angle_deg": math.degrees(task.hinge_angle()), "forces": {}, "unexpected": []}
    probe = _force_probe(plan, ExecutorConfig())
    rollout = Rollout(task, AnomalyDetector())
    rollout.resume()
    result = rollout.run(probe)
    forces, at_transition = probe.forces, probe.at_transition
    unexpected = [f"{t.phase}:{t.reason}" for t in result.transitions if t.unexpected]
    detail = [
        {
            "index": t.index,
            "phase": t.phase,
            "reason": t.reason,
            "error_pos_m": t.error_pos_m,
            "bound_pos_m": t.bound_z * t.sigma_pos_m,
            "error_rot": t.error_rot,
            "bound_rot": t.bound_z * t.sigma_rot,
            "force_n": at_transition[t.index],
        }
        for t in result.transitions
        if t.unexpected
    ]
    return {
        "unexpected_detail": detail,
        "trial": trial,
        "outcome": task.outcome().outcome,
        "angle_deg": math.degrees(task.hinge_angle()),
        "forces": forces,
        "unexpected": unexpected,
        "n_transitions": len(result.transitions),
    }


def _force_probe(plan, config):
    """The plan's executor, noting the wrist force after every step (under the phase of the
    waypoint being driven to) and at every labelled transition."""
    from patchdata.control import Checkpoint, Command
    from patchdata.planning.executor import PlanExecutor

    class ForceProbe(PlanExecutor):
        def __init__(self) -> None:
            super().__init__(plan, config)
            self.forces: dict[str, list[float]] = {}
            self.at_transition: dict[int, float] = {}
            self._done = 0
            self._stepped = False

        def act(self, obs, images):
            force = float(np.linalg.norm(obs.force))
            if self._stepped:  # ``obs`` is the state after the last step
                phase = plan.waypoints[min(self._done, len(plan.waypoints) - 1)].phase
                self.forces.setdefault(phase, []).append(force)
            out = super().act(obs, images)
            self._stepped = isinstance(out, Command)
            if isinstance(out, Checkpoint):
                self.at_transition[out.waypoint.index] = force
                self._done += 1
            return out

    return ForceProbe()


def _stats(values: list[float]) -> tuple[float, float, float]:
    if not values:
        return (float("nan"),) * 3
    v = np.asarray(values)
    return float(np.median(v)), float(np.percentile(v, 95)), float(v.max())


def main() -> None:
    """Run every requested trial and print the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--trials", default="0-9", help="a range such as 0-9 or a list such as 0,3,7")
    parser.add_argument("--impedance", choices=sorted(IMPEDANCES), default="franka", help="arm impedance while holding the handle")
    parser.add_argument("--json", default=None, help="also write the per-trial figures to this JSON file")
    args = parser.parse_args()

    from patchdata.tasks import impedance, make

    task = make("door-opening", camera_height=48, camera_width=48)
    task.holding_impedance = getattr(impedance, IMPEDANCES[args.impedance]) if IMPEDANCES[args.impedance] else None
    rows = []
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for trial in _trials(args.trials):
        rows.append(run_trial(task, trial, args.seed))
        print(f"\rtrial {trial}  {time.perf_counter() - wall0:5.0f} s", end="", flush=True)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    task.close()
    print()
    print(f"door-opening, pure planner, seed {args.seed}, holding impedance {args.impedance}; |wrist force| in N (median / 95th pct / max over control steps)")
    print(f"{'trial':>5} {'outcome':>8} {'angle':>6}   {'grasp med/p95/max':>19}   {'turn med/p95/max':>19}  {'unexp':>5}  reasons")
    totals: Counter = Counter()
    all_f: dict[str, list[float]] = {p: [] for p in PHASES}
    for r in rows:
        cells = []
        for phase in PHASES:
            f = r["forces"].get(phase, [])
            all_f[phase].extend(f)
            cells.append("{:5.1f} /{:5.1f} /{:5.1f}".format(*_stats(f)))
        reasons = Counter(r["unexpected"])
        totals.update(reasons)
        why = ", ".join(f"{k} x{v}" for k, v in sorted(reasons.items())) or "-"
        print(f"{r['trial']:>5} {r['outcome']:>8} {r['angle_deg']:6.1f}   {cells[0]:>19}   {cells[1]:>19}  {len(r['unexpected']):>5}  {why}")
    cells = ["{:5.1f} /{:5.1f} /{:5.1f}".format(*_stats(all_f[p])) for p in PHASES]
    outcomes = Counter(r["outcome"] for r in rows)
    print(
        f"{'all':>5} {outcomes['success']:>5}/{len(rows):<2} {'':6}   {cells[0]:>19}   {cells[1]:>19}  {sum(totals.values()):>5}  "
        + (", ".join(f"{k} x{v}" for k, v in sorted(totals.items())) or "-")
    )
    print(f"{len(rows)} trials in {wall:.0f} s wall, {cpu:.0f} s CPU")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"seed": args.seed, "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
