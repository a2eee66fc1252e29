"""Baseline jobs from full-demo sessions: the DMP (paper V-A) and the random-forest imitation
policy (the paper's representation, VAE z + end-effector pose, over whole episodes).

The DMP learns the transport and insertion: the expert's frames after the planner's grasp
and lift, up to the release of the piece (the retreat after it is not part of the motion
the DMP must reproduce). Its goal at test time is the insertion point relative to the
perceived target slot, stored in the bundle's config.

Usage::

    dmp = fit_dmp(full_refs, DMPJob(), progress=True)
    il = fit_imitation_forest(full_refs, ImitationJob(), VAEJob(), n_demos=None, progress=True)
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from trainers.config import DMPJob, ImitationJob, SkillJob, VAEJob
from trainers.data import Demonstrations, _episode_frames, demonstrations
from trainers.result import Trained
from trainers.sessions import DataError, SessionRef, require_mode

PAPER_DMP_TRIAL = ("rectangle", "oval")
"""The paper's DMP demonstration: the rectangle piece from the oval start cell."""


def dmp_episode(refs: list[SessionRef], job: DMPJob) -> tuple[int, int, str]:
    """(session, episode, why) of the demonstration the DMP learns from.

    The paper's: the rectangle piece from the oval cell, with the obstacle. Only a
    successful demonstration is a template; when the paper's trial has none, the first
    successful rectangle demonstration (obstacle sessions first) stands in, and ``why``
    says so.
    """
    if job.episode >= 0:
        for s, ref in enumerate(refs):
            if job.episode in ref.demo_episodes:
                return s, job.episode, "chosen with --episode"
        raise DataError(
            f"episode {job.episode} is not a demonstration of {', '.join(str(r.root) for r in refs)}; pass one of {sorted({e for r in refs for e in r.demo_episodes})[:10]}"
        )
    from patchdata.tasks.board import trials

    table = trials()
    ordered = sorted(range(len(refs)), key=lambda s: not refs[s].obstacle)  # the paper's demo had the obstacle
    candidates = [(s, e) for s in ordered for e in refs[s].demo_episodes if refs[s].outcomes.get(e) == "success"]
    for s, e in candidates:
        t = table[refs[s].trials[e]]
        if (t.shape, t.start_cell) == PAPER_DMP_TRIAL:
            return s, e, "the paper's trial (rectangle from the oval cell)" + (", with the obstacle" if refs[s].obstacle else "")
    for s, e in candidates:
        if table[refs[s].trials[e]].shape == PAPER_DMP_TRIAL[0]:
            t = table[refs[s].trials[e]]
            return (
                s,
                e,
                f"stand-in: no successful demonstration of the paper's trial; rectangle from the {t.start_cell} cell"
                + (", with the obstacle" if refs[s].obstacle else ""),
            )
    raise DataError(
        "no successful full-demo demonstration with the rectangle piece (the paper's DMP demonstration); record trial 0 with --mode full-demo or pass --episode E"
    )


def transport_and_insert(demo: Demonstrations) -> np.ndarray:
    """Rows of one episode's expert frames from the grasp to the release of the piece.

    After the planner's grasp and lift every expert frame holds the piece until the
    release; where the expert grasped itself (no plan), the motion starts at its grasp.
    """
    closed = demo.action[:, 7] > 0
    holding = np.flatnonzero(closed)
    if holding.size < 3:
        raise DataError("the demonstration does not carry the piece (fewer than 3 frames with the gripper closed)")
    release = holding[-1]
    opened = np.flatnonzero(~closed[: release + 1])
    start = opened[-1] + 1 if opened.size else 0
    return np.arange(start, release + 1)


def fit_dmp(refs: list[SessionRef], job: DMPJob, progress: bool = True) -> Trained:
    """Fit the goal-scaled DMP to one full-demo demonstration's transport and insertion."""
    from patchdata.models import DMP
    from patchdata.models.specs import DMPSpec
    from trainers.plots import trajectory

    require_mode(refs, "full-demo", "the DMP")
    s, e, why = dmp_episode(refs, job)
    demo = _episode_frames(s, refs[s], e, whole_episode=False)
    if demo is None:
        raise DataError(f"episode {e} of {refs[s].root} has no expert frames; pick another with --episode")
    rows = transport_and_insert(demo)
    d = demo.take(rows)
    traj = d.eef_pos
    dt = 1.0 / refs[s].fps
    model = DMP(n_basis=job.n_basis, ridge=job.ridge, amplitude_scale=tuple(job.amplitude_scale), dt=dt).fit(traj, dt=dt)
    same = model.rollout(traj[0], traj[-1])
    unit = DMP(n_basis=job.n_basis, ridge=job.ridge, amplitude_scale=(1.0, 1.0, 1.0), dt=dt).fit(traj, dt=dt).rollout(traj[0], traj[-1])
    moved_goal = traj[-1] + np.array([0.05, -0.04, 0.0])
    moved = model.rollout(traj[0], moved_goal)
    ty = float(d.target_yaw[-1])
    turn = Rotation.from_euler("z", -ty)
    config = {
        **job.to_dict(),
        "session": str(refs[s].root),
        "episode": int(e),
        "why_this_episode": why,
        "trial": int(d.trial[0]),
        "frames": int(len(traj)),
        "dt": dt,
        "axes": ["x", "y", "z"],
        "demo_start": traj[0].tolist(),
        "demo_goal": traj[-1].tolist(),
        "goal_in_target_frame": turn.apply(traj[-1] - d.target_pos[-1]).tolist(),
        "quat_start": d.eef_quat[0].tolist(),
        "quat_goal_in_target_frame": (turn * Rotation.from_quat(d.eef_quat[-1])).as_quat().tolist(),
        "segment": "expert frames from the grasp (the planner's, then its lift) to the release",
    }
    config["spec"] = DMPSpec(goal_in_target_frame=tuple(config["goal_in_target_frame"]), frames=config["frames"], dt=dt).to_dict()
    metrics = {
        "rmse_same_goal_m": np.sqrt(np.mean((same - traj) ** 2, axis=0)).tolist(),
        "rmse_same_goal_unit_amplitude_m": np.sqrt(np.mean((unit - traj) ** 2, axis=0)).tolist(),
        "end_error_same_goal_m": float(np.linalg.norm(same[-1] - traj[-1])),
        "end_error_moved_goal_m": float(np.linalg.norm(moved[-1] - moved_goal)),
        "goal_scaled_axes": np.asarray(model.goal_scaled_).tolist(),
    }
    plots = {"dmp.png": trajectory(traj, same, moved, f"DMP from episode {e} (trial {int(d.trial[0])}): demonstration, same goal, goal moved by (5, -4, 0) cm")}
    return Trained("dmp", model=model, config=config, metrics=metrics, plots=plots)


def fit_imitation_forest(refs: list[SessionRef], job: ImitationJob, vae_job: VAEJob, n_demos: int | None = None, progress: bool = True) -> Trained:
    """The paper's representation as a whole-task policy: VAE z + eef pose -> random forest,
    on every frame of the first ``n_demos`` full-demo episodes."""
    from trainers.skill import fit_skill
    from trainers.vision import fit_vae

    require_mode(refs, "full-demo", "the imitation policy")
    demos = demonstrations(refs, n_demos, whole_episode=True, what="the imitation policy", progress=progress)
    from trainers.vision import subsample

    demos = demos.take(subsample(len(demos), job.max_frames))  # consecutive frames are near duplicates
    vae = fit_vae(refs, demos, vae_job, progress)
    skill_job = SkillJob(
        inputs="paper",
        camera=job.camera,
        frame=job.frame,
        phases=tuple(_phase_names(demos)),
        cv_folds=job.cv_folds,
        param_grid=job.param_grid,
        n_jobs=job.n_jobs,
        seed=job.seed,
    )
    result = fit_skill(refs, demos, skill_job, vae, progress)
    result.model_type = "imitation-forest"
    result.config = {**result.config, "policy": "forest", "whole_episode": True}
    return result


def _phase_names(demos: Demonstrations) -> list[str]:
    from patchdata.dataset import schema

    return [schema.PHASES[c] for c in np.unique(demos.phase)]
