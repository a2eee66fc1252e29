"""The training jobs: sessions -> tables -> fit -> bundle.

=============  =================================================================================
job            what it fits, from what
=============  =================================================================================
failure-map    GP on g(s_t) over every plan transition's start state (patch sessions)
vae            the paper's VAE on the demonstrations' camera frames
skill          random forest on the ``expert_skill`` frames (and corrections sessions'
               ``skill_corrected`` frames, weighted alike): the robot's own sensing -> the
               setpoint's lead (``observation``, default) or the paper's [z, eef pose] ->
               intended action (``paper``; the bundle holds its VAE as the part ``vae/``)
initiation     N(mean, Σ) of the first ``expert_skill`` state of each demonstration
dmp            goal-scaled DMP from one full-demo demonstration (transport and insertion)
imitation      whole-task policy from full-demo sessions: ``forest`` (VAE z + eef pose -> RF)
               or lerobot's ``act`` / ``diffusion`` through lerobot's training script
all            failure map + VAE + skill + skill_paper (the paper's formulation) + initiation
               set (the hybrid), and the DMP and the
               imitation policy when full-demo sessions are given: one bundle of sub-bundles
=============  =================================================================================

Usage::

    refs = open_sessions([Path("/work/sessions/patch-21")])
    result = run_job("skill", refs, Jobs(), n_demos=5)
    result.save(Path("models/skill-5"), sessions=[r.to_dict() for r in refs])
    train_all(refs, full_refs, Jobs(), Path("models/hybrid"))
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path

from trainers.config import DMPJob, FailureMapJob, ImitationJob, InitiationJob, SkillJob, VAEJob
from trainers.data import demonstrations
from trainers.result import Trained
from trainers.sessions import SKILL_MODES, DataError, SessionRef, patch_only, require_mode

JOBS = ("failure-map", "vae", "skill", "initiation", "dmp", "imitation", "all")


@dataclass(frozen=True)
class Jobs:
    """The configuration of every job (one run may use several)."""

    failure_map: FailureMapJob = field(default_factory=FailureMapJob)
    vae: VAEJob = field(default_factory=VAEJob)
    skill: SkillJob = field(default_factory=SkillJob)
    initiation: InitiationJob = field(default_factory=InitiationJob)
    dmp: DMPJob = field(default_factory=DMPJob)
    imitation: ImitationJob = field(default_factory=ImitationJob)

    def with_seed(self, seed: int) -> "Jobs":
        """Every job with ``seed``."""
        return Jobs(*(replace(getattr(self, name), seed=seed) for name in ("failure_map", "vae", "skill", "initiation", "dmp", "imitation")))

    def with_jobs(self, n: int) -> "Jobs":
        """The failure map's folds and the grid searches in ``n`` processes."""
        return replace(self, failure_map=replace(self.failure_map, n_jobs=n), skill=replace(self.skill, n_jobs=n),
                       imitation=replace(self.imitation, n_jobs=n))

    def with_camera(self, camera: str) -> "Jobs":
        """The VAE, the skill and the forest imitation policy on ``camera``."""
        return replace(self, vae=replace(self.vae, camera=camera), skill=replace(self.skill, camera=camera), imitation=replace(self.imitation, camera=camera))


def _patch_demos(refs: list[SessionRef], n_demos: int | None, what: str, progress: bool = False):
    """Demonstrations of the patch sessions, with the corrections sessions' corrected frames."""
    require_mode(refs, SKILL_MODES, what)
    return demonstrations(refs, n_demos, what=what, progress=progress)


def run_job(name: str, refs: list[SessionRef], jobs: Jobs, n_demos: int | None = None, progress: bool = True, vae: Trained | None = None) -> Trained:
    """Run one job (not ``all``) on ``refs``; ``vae`` reuses a fitted VAE for the skill."""
    from trainers.baselines import fit_dmp, fit_imitation_forest
    from trainers.failure import fit_failure_map
    from trainers.skill import fit_initiation, fit_skill
    from trainers.vision import fit_vae

    if name == "failure-map":  # Algorithm 1's labels: the corrections sessions' transitions are not used
        patch = patch_only(refs, "the failure map")
        result = fit_failure_map(patch, jobs.failure_map, n_demos, progress)
        if len(patch) < len(refs):
            result.sessions = [r.to_dict() for r in patch]
        return result
    if name == "vae":
        return fit_vae(refs, demonstrations(refs, n_demos, what="the VAE", progress=progress), jobs.vae, progress)
    if name == "skill":
        demos = _patch_demos(refs, n_demos, "the skill", progress)
        if vae is None and jobs.skill.inputs == "paper":
            vae = fit_vae(refs, demos, replace(jobs.vae, camera=jobs.skill.camera), progress)
        return fit_skill(refs, demos, jobs.skill, vae, progress)
    if name == "initiation":
        patch_only(refs, "the initiation set")
        return fit_initiation(refs, _patch_demos(refs, n_demos, "the initiation set", progress), jobs.initiation, progress)
    if name == "dmp":
        return fit_dmp(refs, jobs.dmp, progress)
    if name == "imitation":
        require_mode(refs, "full-demo", "the imitation policy")
        if jobs.imitation.policy == "forest":
            return fit_imitation_forest(refs, jobs.imitation, replace(jobs.vae, camera=jobs.imitation.camera), n_demos, progress)
        from trainers.lerobot_policy import fit_lerobot_policy

        if n_demos is not None:
            raise DataError("--demos selects demonstrations for patchdata's own models; a lerobot policy trains on the whole LeRobot dataset (record a session of N episodes instead)")
        return fit_lerobot_policy(refs, jobs.imitation, progress)
    raise DataError(f"unknown job {name!r}; one of {', '.join(JOBS)}")


def _timed(timings: dict, name: str, fn):
    from trainers.progress import tree_cpu_seconds

    started, cpu = time.perf_counter(), tree_cpu_seconds()
    out = fn()
    timings[name] = {"wall_s": time.perf_counter() - started, "cpu_s": tree_cpu_seconds() - cpu}
    return out


def train_all(refs: list[SessionRef], full_refs: list[SessionRef], jobs: Jobs, out: Path, n_demos: int | None = None,
              progress: bool = True, imitation: bool = True, paper_skill: bool = True) -> tuple[Path, dict]:
    """Everything the hybrid needs from ``refs`` (+ DMP and imitation from ``full_refs``).

    With the observation skill, ``paper_skill`` False skips the paper's formulation and its VAE
    (a sweep bundle that only the ``hybrid-N`` conditions read).

    Returns the bundle path and per-model timings: wall seconds and CPU seconds of this
    process and its workers (grid-search and fold processes, a lerobot subprocess).
    """
    from patchdata.models.bundle import check_new

    check_new(out)
    patch_only(refs, "train all (the hybrid's failure map, skill and initiation set)")
    if full_refs:
        require_mode(full_refs, "full-demo", "the DMP and imitation baselines (--full-demo-session)")
    timings: dict[str, dict] = {}
    parts: dict[str, Trained] = {}
    parts["failure_map"] = _timed(timings, "failure_map", lambda: run_job("failure-map", refs, jobs, n_demos, progress))
    demos = _timed(timings, "tables", lambda: _patch_demos(refs, n_demos, "the skill", progress))
    vae_job = replace(jobs.vae, camera=jobs.skill.camera)
    from trainers.skill import fit_initiation, fit_skill
    from trainers.vision import fit_vae, image_size

    needs_vae = jobs.skill.inputs == "paper" or paper_skill
    if needs_vae:
        # decoded once here (or read from the session's cache); the VAE and the skill reuse it
        _timed(timings, "frames", lambda: demos.images(refs, vae_job.camera, image_size(refs, vae_job), progress=progress))
        parts["vae"] = _timed(timings, "vae", lambda: fit_vae(refs, demos, vae_job, progress))
    parts["skill"] = _timed(timings, "skill", lambda: fit_skill(refs, demos, jobs.skill, parts.get("vae"), progress))
    if jobs.skill.inputs != "paper" and paper_skill:  # the paper's formulation beside the default, for every comparison
        parts["skill_paper"] = _timed(timings, "skill_paper", lambda: fit_skill(refs, demos, replace(jobs.skill, inputs="paper"), parts["vae"], progress))
    parts["initiation"] = _timed(timings, "initiation", lambda: fit_initiation(refs, demos, jobs.initiation, progress))
    if full_refs:
        parts["dmp"] = _timed(timings, "dmp", lambda: run_job("dmp", full_refs, jobs, None, progress))
        if imitation:
            parts["imitation"] = _timed(timings, "imitation", lambda: run_job("imitation", full_refs, jobs, n_demos, progress))
        for name in ("dmp", "imitation"):
            if name in parts:
                parts[name].sessions = [r.to_dict() for r in full_refs]
    total = {"wall_s": sum(t["wall_s"] for t in timings.values()), "cpu_s": sum(t["cpu_s"] for t in timings.values())}
    config = {
        "parts": {name: part.model_type for name, part in parts.items()},
        "demos": n_demos,
        "jobs": {k: v.to_dict() for k, v in {"failure_map": jobs.failure_map, "vae": vae_job, "skill": jobs.skill, "initiation": jobs.initiation,
                                              "dmp": jobs.dmp, "imitation": jobs.imitation}.items()},
        "full_demo_sessions": [r.to_dict() for r in full_refs],
    }
    metrics = {
        "failure_map_heldout_auc": parts["failure_map"].metrics.get("heldout_auc"),
        "skill_cv_score": parts["skill"].metrics.get("cv_score"),
        "initiation_heldout_inside": parts["initiation"].metrics.get("heldout_inside"),
        "vae_final_loss": parts["vae"].metrics.get("final_loss") if "vae" in parts else None,
        "timings": {**timings, "total": total},
    }
    result = Trained("hybrid", config=config, metrics=metrics, parts=parts)
    path = result.save(out, sessions=[r.to_dict() for r in refs])
    return path, {**timings, "total": total}
