"""Training: sessions -> tables -> fit -> bundle; ``all`` trains a hybrid's every model.

The single jobs (failure-map, vae, skill, initiation, dmp, imitation) are registered in
:mod:`trainers.jobs` (name -> config class and fit function); :func:`run_job` runs one of
them. :func:`train_all` (``patchdata train all``) runs the failure map, VAE, skill,
skill_paper (the paper's formulation) and initiation set (the hybrid), and the DMP and the
imitation policy when full-demo sessions are given, into one bundle of sub-bundles.

Usage::

    refs = open_sessions([Path("/work/sessions/patch-21")])
    result = run_job("skill", refs, Jobs(), n_demos=5)
    result.save(Path("models/skill-5"), sessions=[r.to_dict() for r in refs])
    train_all(refs, full_refs, Jobs(), Path("models/hybrid"))
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

from trainers.jobs import Jobs, patch_demonstrations, run_job
from trainers.result import Trained
from trainers.sessions import SessionRef, patch_only, require_mode


def _timed(timings: dict, name: str, fn):
    from trainers.progress import tree_cpu_seconds

    started, cpu = time.perf_counter(), tree_cpu_seconds()
    out = fn()
    timings[name] = {"wall_s": time.perf_counter() - started, "cpu_s": tree_cpu_seconds() - cpu}
    return out


def train_all(
    refs: list[SessionRef],
    full_refs: list[SessionRef],
    jobs: Jobs,
    out: Path,
    n_demos: int | None = None,
    progress: bool = True,
    imitation: bool = True,
    paper_skill: bool = True,
) -> tuple[Path, dict]:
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
    demos = _timed(timings, "tables", lambda: patch_demonstrations(refs, n_demos, "the skill", progress))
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
        "jobs": {
            k: v.to_dict()
            for k, v in {
                "failure_map": jobs.failure_map,
                "vae": vae_job,
                "skill": jobs.skill,
                "initiation": jobs.initiation,
                "dmp": jobs.dmp,
                "imitation": jobs.imitation,
            }.items()
        },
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
