"""The data decisions behind the trainers' defaults, measured on recorded sessions.

(a) Failure-map feature set: held-out ROC AUC of every feature set of
    :mod:`patchdata.models.features`, folds grouped by episode.
(b) The skill's camera: the skill's grouped CV score (R²) with the VAE z of each camera
    (and with the pose alone, as the floor that an image has to beat).
(c) Frames of reference: the skill's grouped CV score with its pose input in world
    coordinates vs relative to the perceived target slot; the initiation set's
    leave-one-demonstration-out log-density and coverage in both frames.

Prints a Markdown report, writes figures (``--figures DIR``) and the numbers (``--json``).

    uv run python -m trainers.decisions --session /work/sessions/patch-21 \\
        --figures docs/images --json docs/training-decisions.json
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from trainers.config import FailureMapJob, InitiationJob, SkillJob, VAEJob
from trainers.data import demonstrations, failure_table
from trainers.sessions import SessionRef, open_sessions


def feature_sets(refs: list[SessionRef], job: FailureMapJob, progress: bool) -> dict:
    """(a) Held-out AUC of each failure-map feature set."""
    from patchdata.models.features import FEATURE_SETS
    from trainers.failure import grouped_auc

    table = failure_table(refs)
    out = {}
    for name in FEATURE_SETS:
        started = time.perf_counter()
        out[name] = {**grouped_auc(table, name, job, progress), "wall_s": time.perf_counter() - started}
    return out


def _skill_score(X, y, groups, job: SkillJob) -> dict:
    from patchdata.models import ForestSkill

    started = time.perf_counter()
    model = ForestSkill(param_grid=job.param_grid, cv_folds=job.cv_folds, random_state=job.seed).fit(X, y, groups=groups)
    return {
        "cv_score": float(model.cv_score_),
        "best_params": model.best_params_,
        "wall_s": time.perf_counter() - started,
        "std_at_best": float(max(model.cv_results_, key=lambda r: r["mean_test_score"])["std_test_score"]) if model.cv_results_ else float("nan"),
    }


def cameras(refs: list[SessionRef], vae_job: VAEJob, skill_job: SkillJob, progress: bool) -> dict:
    """(b) The skill's grouped CV score with each camera's z, and with the pose alone."""
    from patchdata.models.features import pose_features
    from trainers.frames import session_cameras
    from trainers.skill import skill_inputs_of, skill_rows
    from trainers.vision import fit_vae

    demos = demonstrations(refs)
    sub = demos.take(skill_rows(demos, skill_job.phases))
    out = {}
    pose = pose_features(sub.eef_pos, sub.eef_quat, skill_job.frame, sub.target_pos, sub.target_yaw)
    out["pose only"] = _skill_score(pose, sub.action, sub.groups, skill_job)
    names = sorted(set.intersection(*(set(session_cameras(r)) for r in refs)))
    for camera in names:
        vae = fit_vae(refs, demos, replace(vae_job, camera=camera), progress)
        z = np.asarray(vae.model.transform(sub.images(refs, camera, vae.config["image_size"], progress=False)))
        out[camera] = {
            **_skill_score(skill_inputs_of(sub, z, skill_job.frame), sub.action, sub.groups, skill_job),
            "vae_final_loss": vae.metrics["final_loss"],
            "vae_fit_s": vae.metrics["fit_wall_s"],
        }
        out[camera]["_z"] = z
    return out


def slot_groups(refs: list[SessionRef], session: np.ndarray, trial: np.ndarray) -> np.ndarray:
    """The target slot (the trial's shape) of each row, as an integer group."""
    from patchdata.tasks.board import SHAPES, trials

    table = trials()
    return np.array([SHAPES.index(table[int(t)].shape) for t in trial], dtype=np.int64)


def heldout_slot_initiation(states: np.ndarray, slots: np.ndarray, job: InitiationJob) -> dict:
    """Initiation set fit on the other slots' demonstrations, scored on each held-out slot's."""
    from trainers.skill import gaussian_loglik, make_initiation

    loglik, inside = [], []
    for slot in np.unique(slots):
        train, test = slots != slot, slots == slot
        model = make_initiation(job, int(train.sum())).fit(states[train])
        loglik.extend(gaussian_loglik(model, states[test]).tolist())
        inside.extend(model.contains(states[test]).tolist())
    return {"heldout_loglik": float(np.mean(loglik)), "heldout_inside": float(np.mean(inside)), "slots": int(len(np.unique(slots)))}


def frames(refs: list[SessionRef], z: np.ndarray, skill_job: SkillJob, init_job: InitiationJob) -> dict:
    """(c) World vs relative: the skill's CV score with ``z`` and the initiation set held out,
    with folds grouped by episode and with every target slot held out in turn."""
    from trainers.skill import heldout_initiation, initiation_states, skill_inputs_of, skill_rows

    demos = demonstrations(refs)
    sub = demos.take(skill_rows(demos, skill_job.phases))
    sub_slots = slot_groups(refs, sub.session, sub.trial)
    starts = demos.take(demos.skill_starts())
    start_slots = slot_groups(refs, starts.session, starts.trial)
    out = {}
    for frame in ("world", "relative"):
        X = skill_inputs_of(sub, z, frame)
        job = replace(skill_job, frame=frame)
        states = initiation_states(demos, frame)
        ijob = replace(init_job, frame=frame)
        out[frame] = {
            "skill": _skill_score(X, sub.action, sub.groups, job),
            "skill_by_slot": _skill_score(X, sub.action, sub_slots, replace(job, cv_folds=len(np.unique(sub_slots)))),
            "initiation": heldout_initiation(states, ijob),
            "initiation_by_slot": heldout_slot_initiation(states, start_slots, ijob),
            "start_spread_m": float(np.linalg.norm(states[:, :3].std(axis=0))),
        }
    return out


def report(a: dict, b: dict, c: dict, camera: str | None) -> str:
    """The decisions measured, as Markdown tables (sections not measured are left out)."""
    lines: list[str] = []
    if a:
        lines += [
            "### (a) failure-map feature set (held-out AUC, folds grouped by episode)",
            "",
            "| feature set | held-out AUC | mean per-fold AUC | transitions | unexpected | episodes |",
            "|---|---|---|---|---|---|",
        ]
        for name, r in a.items():
            lines.append(
                f"| {name} | {r['auc']:.3f} | {r.get('fold_auc_mean', float('nan')):.3f} | {r.get('transitions')} | {r.get('unexpected')} | {r.get('episodes')} |"
            )
        lines.append("")
    if b:
        lines += [
            "### (b) the skill's camera (grouped CV R² of the skill, relative pose)",
            "",
            "| input | CV R² | std over folds | best parameters |",
            "|---|---|---|---|",
        ]
        for name, r in b.items():
            label = name if name == "pose only" else f"z({name}) + pose"
            lines.append(f"| {label} | {r['cv_score']:.3f} | {r['std_at_best']:.3f} | {r['best_params']} |")
        lines.append("")
    if c:
        lines += [
            f"### (c) frame of reference (skill with z({camera}) + pose; initiation set of the skill's start states)",
            "",
            "| frame | skill CV R², folds by episode | skill CV R², each slot held out | initiation: held-out demo inside / log-density | initiation: held-out slot inside / log-density | spread of starts (m) |",
            "|---|---|---|---|---|---|",
        ]
        for frame, r in c.items():
            i, j = r["initiation"], r["initiation_by_slot"]
            lines.append(
                f"| {frame} | {r['skill']['cv_score']:.3f} | {r['skill_by_slot']['cv_score']:.3f} | {i['heldout_inside']:.2f} / {i['heldout_loglik']:.1f} | "
                f"{j['heldout_inside']:.2f} / {j['heldout_loglik']:.1f} | {r['start_spread_m']:.3f} |"
            )
    return "\n".join(lines)


def figures(a: dict, b: dict, c: dict, directory: Path) -> None:
    """Bar charts of the decisions measured, as ``training-decision-*.png``."""
    from trainers.plots import bars

    directory.mkdir(parents=True, exist_ok=True)
    charts = []
    if a:
        charts.append(("features", bars({k: v["auc"] for k, v in a.items()}, "(a) failure-map feature sets", "held-out ROC AUC (folds grouped by episode)")))
    if b:
        label = {k: (k if k == "pose only" else f"z({k}) + pose") for k in b}
        charts.append(
            (
                "camera",
                bars(
                    {label[k]: v["cv_score"] for k, v in b.items()},
                    "(b) the skill's camera",
                    "skill CV R² (folds grouped by episode), ± std over folds",
                    {label[k]: v["std_at_best"] for k, v in b.items()},
                ),
            )
        )
    if c:
        charts.append(
            (
                "frame-skill",
                bars(
                    {f"{k}, folds by episode": v["skill"]["cv_score"] for k, v in c.items()}
                    | {f"{k}, each slot held out": v["skill_by_slot"]["cv_score"] for k, v in c.items()},
                    "(c) the skill's pose input: world vs relative to the perceived target",
                    "skill CV R²",
                ),
            )
        )
        charts.append(
            (
                "frame-initiation",
                bars(
                    {f"{k}, demo held out": v["initiation"]["heldout_inside"] for k, v in c.items()}
                    | {f"{k}, slot held out": v["initiation_by_slot"]["heldout_inside"] for k, v in c.items()},
                    "(c) the initiation set: world vs relative",
                    "fraction of held-out start states inside the set",
                ),
            )
        )
    import matplotlib.pyplot as plt

    for name, fig in charts:
        fig.savefig(directory / f"training-decision-{name}.png", dpi=110, bbox_inches="tight")
        plt.close(fig)


def anomaly_frames(refs: list[SessionRef], path: Path, n: int = 3) -> None:
    """Every camera at the first unexpected transition of the first ``n`` demonstrations
    (the frames a skill sees when it takes over), from the decoded LeRobot videos."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from trainers.frames import session_cameras, session_frames

    from trainers.data import _episode

    ref = refs[0]
    firsts = []
    for e in ref.demo_episodes:
        flagged = np.flatnonzero(_episode(ref, e).anomaly)
        if flagged.size:
            firsts.append((e, int(flagged[0])))  # the frame whose observation is the unexpected state
        if len(firsts) == n:
            break
    cams = session_cameras(ref)
    fig, axes = plt.subplots(len(firsts), len(cams), figsize=(2.6 * len(cams), 2.6 * len(firsts)), squeeze=False)
    for i, (e, f) in enumerate(firsts):
        for j, cam in enumerate(cams):
            img = session_frames(ref, cam, progress=False).lookup(np.array([e]), np.array([f]))[0]
            axes[i, j].imshow(img)
            axes[i, j].set_xticks([])
            axes[i, j].set_yticks([])
            if i == 0:
                axes[i, j].set_title(cam, fontsize=10)
        axes[i, 0].set_ylabel(f"episode {e}, frame {f}", fontsize=8)
    fig.suptitle("the first unexpected state of each demonstration", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description="Measure the trainers' data decisions on recorded sessions.")
    parser.add_argument("--session", type=Path, action="append", required=True)
    parser.add_argument("--figures", type=Path, default=None)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--quiet", action="store_true")
    parser.add_argument("--only", default="a,b,c", help="which decisions to measure (c needs a camera: --camera, or b)")
    parser.add_argument("--camera", default=None, help="(c) without (b): the camera whose z the skill reads")
    args = parser.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    refs = open_sessions(args.session)
    progress = not args.quiet
    only = set(args.only.split(","))
    a = feature_sets(refs, FailureMapJob(), progress) if "a" in only else {}
    b = cameras(refs, VAEJob(), SkillJob(), progress) if "b" in only else {}
    c, best = {}, args.camera
    if "c" in only:
        if best is None:
            best = max((k for k in b if k != "pose only"), key=lambda k: b[k]["cv_score"])
            z = b[best]["_z"]
        else:
            from trainers.skill import skill_rows
            from trainers.vision import fit_vae

            demos = demonstrations(refs)
            vae = fit_vae(refs, demos, VAEJob(camera=best), progress)
            sub = demos.take(skill_rows(demos, SkillJob().phases))
            z = np.asarray(vae.model.transform(sub.images(refs, best, vae.config["image_size"], progress=False)))
        c = frames(refs, z, SkillJob(camera=best), InitiationJob())
    for v in b.values():
        v.pop("_z", None)
    print(report(a, b, c, best))
    if args.figures:
        figures(a, b, c, args.figures)
        anomaly_frames(refs, args.figures / "training-frames-first-failure.png")
    if args.json:
        args.json.write_text(
            json.dumps({"features": a, "cameras": b, "frames": c, "best_camera": best, "sessions": [r.to_dict() for r in refs]}, indent=2, default=str)
        )


if __name__ == "__main__":
    main()
