"""The training jobs' registry: job name -> its config class and its fit function.

=============  =================================================================================
job            what it fits, from what
=============  =================================================================================
failure-map    GP on g(s_t) over every plan transition's start state (patch sessions)
vae            the paper's VAE on the demonstrations' camera frames
skill          random forest on the ``expert_skill`` frames (and corrections sessions'
               ``skill_corrected`` and ``expert_takeover`` frames, weighted alike; a person's
               corrections' unlabelled ``skill`` frames not at all): the robot's own sensing -> the
               setpoint's lead (``observation``, default) or the paper's [z, eef pose] ->
               intended action (``paper``; the bundle holds its VAE as the part ``vae/``)
initiation     N(mean, Σ) of the first ``expert_skill`` state of each demonstration
dmp            goal-scaled DMP from one full-demo demonstration (transport and insertion)
imitation      whole-task policy from full-demo sessions: ``forest`` (VAE z + eef pose -> RF)
               or lerobot's ``act`` / ``diffusion`` through lerobot's training script
=============  =================================================================================

:data:`JOBS` holds one :class:`JobSpec` per job: its name on the command line, the field of
:class:`Jobs` that holds its frozen config (a class of :mod:`trainers.config`) and its fit
function, all of one signature ``fit(refs, jobs, n_demos, progress, vae) -> Trained``.
``all`` (:data:`ALL`, :func:`trainers.train.train_all`) is not a job of its own: it runs
several into one bundle. ``patchdata train`` takes its choices from :func:`job_names`.
This module imports only the configs; a fit function imports its libraries when it runs.

Usage::

    JOBS["skill"].config                      # trainers.config.SkillJob
    result = run_job("skill", refs, Jobs(), n_demos=5)
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields, replace
from typing import TYPE_CHECKING

from trainers.config import DMPJob, FailureMapJob, ImitationJob, InitiationJob, SkillJob, VAEJob

if TYPE_CHECKING:
    from trainers.result import Trained
    from trainers.sessions import SessionRef

ALL = "all"
"""The job that trains every model of a hybrid bundle (:func:`trainers.train.train_all`)."""


@dataclass(frozen=True)
class Jobs:
    """The configuration of every job (one run may use several); one field per :data:`JOBS` entry."""

    failure_map: FailureMapJob = field(default_factory=FailureMapJob)
    vae: VAEJob = field(default_factory=VAEJob)
    skill: SkillJob = field(default_factory=SkillJob)
    initiation: InitiationJob = field(default_factory=InitiationJob)
    dmp: DMPJob = field(default_factory=DMPJob)
    imitation: ImitationJob = field(default_factory=ImitationJob)

    def with_seed(self, seed: int) -> "Jobs":
        """Every job with ``seed``."""
        return replace(self, **{f.name: replace(getattr(self, f.name), seed=seed) for f in fields(self)})

    def with_jobs(self, n: int) -> "Jobs":
        """The failure map's folds and the grid searches in ``n`` processes."""
        return replace(self, failure_map=replace(self.failure_map, n_jobs=n), skill=replace(self.skill, n_jobs=n), imitation=replace(self.imitation, n_jobs=n))

    def with_camera(self, camera: str) -> "Jobs":
        """The VAE, the skill and the forest imitation policy on ``camera``."""
        return replace(self, vae=replace(self.vae, camera=camera), skill=replace(self.skill, camera=camera), imitation=replace(self.imitation, camera=camera))


FitFunction = Callable[["list[SessionRef]", Jobs, "int | None", bool, "Trained | None"], "Trained"]


@dataclass(frozen=True)
class JobSpec:
    """One registered training job."""

    name: str
    """Its name on the command line (``patchdata train NAME``)."""
    field: str
    """The :class:`Jobs` field holding its config."""
    config: type
    """Its frozen config class (saved in the bundle's config.json)."""
    fit: FitFunction
    """``fit(refs, jobs, n_demos, progress, vae) -> Trained``; ``vae`` a fitted VAE to reuse."""
    summary: str
    """One line for ``patchdata train --help``."""


def patch_demonstrations(refs: list[SessionRef], n_demos: int | None, what: str, progress: bool = False):
    """Demonstrations of the patch sessions, with the corrections sessions' corrected frames."""
    from trainers.data import demonstrations
    from trainers.sessions import SKILL_MODES, require_mode

    require_mode(refs, SKILL_MODES, what)
    return demonstrations(refs, n_demos, what=what, progress=progress)


def _fit_failure_map(refs, jobs: Jobs, n_demos, progress, vae=None):
    """Algorithm 1's labels: the corrections sessions' transitions are not used."""
    from trainers.failure import fit_failure_map
    from trainers.sessions import patch_only

    patch = patch_only(refs, "the failure map")
    result = fit_failure_map(patch, jobs.failure_map, n_demos, progress)
    if len(patch) < len(refs):
        result.sessions = [r.to_dict() for r in patch]
    return result


def _fit_vae(refs, jobs: Jobs, n_demos, progress, vae=None):
    from trainers.data import demonstrations
    from trainers.vision import fit_vae

    return fit_vae(refs, demonstrations(refs, n_demos, what="the VAE", progress=progress), jobs.vae, progress)


def _fit_skill(refs, jobs: Jobs, n_demos, progress, vae=None):
    from trainers.skill import fit_skill
    from trainers.vision import fit_vae

    demos = patch_demonstrations(refs, n_demos, "the skill", progress)
    if vae is None and jobs.skill.inputs == "paper":
        vae = fit_vae(refs, demos, replace(jobs.vae, camera=jobs.skill.camera), progress)
    return fit_skill(refs, demos, jobs.skill, vae, progress)


def _fit_initiation(refs, jobs: Jobs, n_demos, progress, vae=None):
    from trainers.sessions import patch_only
    from trainers.skill import fit_initiation

    patch_only(refs, "the initiation set")
    return fit_initiation(refs, patch_demonstrations(refs, n_demos, "the initiation set", progress), jobs.initiation, progress)


def _fit_dmp(refs, jobs: Jobs, n_demos, progress, vae=None):
    from trainers.baselines import fit_dmp

    return fit_dmp(refs, jobs.dmp, progress)


def _fit_imitation(refs, jobs: Jobs, n_demos, progress, vae=None):
    from trainers.sessions import DataError, require_mode

    require_mode(refs, "full-demo", "the imitation policy")
    if jobs.imitation.policy == "forest":
        from trainers.baselines import fit_imitation_forest

        return fit_imitation_forest(refs, jobs.imitation, replace(jobs.vae, camera=jobs.imitation.camera), n_demos, progress)
    from trainers.lerobot_policy import fit_lerobot_policy

    if n_demos is not None:
        raise DataError(
            "--demos selects demonstrations for patchdata's own models; a lerobot policy trains on the whole LeRobot dataset (record a session of N episodes instead)"
        )
    return fit_lerobot_policy(refs, jobs.imitation, progress)


JOBS: dict[str, JobSpec] = {
    spec.name: spec
    for spec in (
        JobSpec(
            "failure-map",
            "failure_map",
            FailureMapJob,
            _fit_failure_map,
            "GP on g(s_t) over every plan transition (patch sessions; not a corrections session's)",
        ),
        JobSpec("vae", "vae", VAEJob, _fit_vae, "the paper's VAE on the demonstrations' camera frames"),
        JobSpec(
            "skill",
            "skill",
            SkillJob,
            _fit_skill,
            "random forest on the expert_skill (and corrections' skill_corrected / expert_takeover) frames: --skill-inputs observation | paper",
        ),
        JobSpec(
            "initiation",
            "initiation",
            InitiationJob,
            _fit_initiation,
            "Gaussian initiation set of the skill's start states (the first expert_skill state of each demonstration)",
        ),
        JobSpec("dmp", "dmp", DMPJob, _fit_dmp, "goal-scaled DMP from one full-demo demonstration (needs --mode full-demo data)"),
        JobSpec("imitation", "imitation", ImitationJob, _fit_imitation, "whole-task policy from full-demo sessions: --policy forest | act | diffusion"),
    )
}
"""Job name -> its spec, in the order ``patchdata train --help`` lists them."""


def job_names() -> tuple[str, ...]:
    """Every name ``patchdata train`` accepts: the registry's and :data:`ALL`."""
    return (*JOBS, ALL)


def describe_jobs() -> str:
    """The registry (and ``all``) as a table for ``--help``."""
    rows = [(name, spec.summary) for name, spec in JOBS.items()]
    rows.append(
        (
            ALL,
            "failure map, VAE, skill, skill_paper (for hybrid-paper) and initiation set (the hybrid), "
            "plus the DMP and the imitation policy from --full-demo-session: one bundle of sub-bundles",
        )
    )
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"  {name.ljust(width)}  {text}" for name, text in rows)


def run_job(name: str, refs: list[SessionRef], jobs: Jobs, n_demos: int | None = None, progress: bool = True, vae: Trained | None = None) -> Trained:
    """Run one registered job (not ``all``) on ``refs``; ``vae`` reuses a fitted VAE for the skill."""
    if name not in JOBS:
        from trainers.sessions import DataError

        raise DataError(f"unknown job {name!r}; one of {', '.join(job_names())}")
    return JOBS[name].fit(refs, jobs, n_demos, progress, vae)
