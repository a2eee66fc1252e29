"""The skill and initiation-set jobs (paper IV-E).

- Skill: frames of the demonstrations' ``expert_skill`` segment, the corrections
  sessions' ``skill_corrected`` frames (the learned skill drove, the label is the
  demonstrator's action for that observation) and ``expert_takeover`` frames (a person took
  over from the skill, the label is the person's action; the skill's own ``skill`` frames of
  that episode have no label and are not fit: :data:`WEIGHTING`), each frame weighted alike -> VAE z of the camera frame
  and the end-effector pose (world, or relative to the perceived target slot) -> random
  forest to the intended action in the same frame (translation, grip-yaw change, gripper:
  :func:`patchdata.models.features.skill_targets`), grid search with folds grouped by episode.
- Initiation set: the first ``expert_skill`` state of each demonstration (never a corrected
  frame: where the learned skill happened to start is not a demonstrated start) -> N(mean, Σ) with
  shrinkage; its columns are the end-effector position, orientation and contact in the
  chosen frame (:func:`initiation_states`, inverse :func:`initiation_to_world`).

Usage::

    skill = fit_skill(refs, demos, SkillJob(), vae_result, progress=True)
    iset = fit_initiation(refs, demos, InitiationJob())
    heldout_initiation(initiation_states(demos, "relative"), InitiationJob())
"""

from __future__ import annotations

import time
import warnings

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata.dataset import schema
from patchdata.experts.observed import SearchConfig
from patchdata.vocabulary import Frame
from trainers.config import InitiationJob, SkillJob
from trainers.data import CONTEXT_PHASES, Demonstrations
from trainers.progress import working
from trainers.result import Trained
from trainers.sessions import DataError, SessionRef

INITIATION_COLUMNS = {
    "world": ("eef_x", "eef_y", "eef_z", "eef_qx", "eef_qy", "eef_qz", "eef_qw", "contact"),
    "relative": ("rel_x", "rel_y", "rel_z", "rel_qx", "rel_qy", "rel_qz", "rel_qw", "contact"),
}


def skill_rows(demos: Demonstrations, phases: tuple[str, ...]) -> np.ndarray:
    """Rows of ``demos`` in the given segments."""
    codes = [schema.PHASES.index(p) for p in phases]
    return np.flatnonzero(np.isin(demos.phase, codes))


def skill_inputs_of(demos: Demonstrations, z: np.ndarray, frame: str) -> np.ndarray:
    """``[z, pose]`` rows (:func:`patchdata.models.features.skill_inputs`) of ``demos``."""
    from patchdata.models.features import skill_inputs

    return skill_inputs(z, demos.eef_pos, demos.eef_quat, frame, demos.target_pos, demos.target_yaw)


def latents(refs: list[SessionRef], demos: Demonstrations, vae, camera: str, size: int | None, progress: bool = False) -> np.ndarray:
    """VAE z of every row's ``camera`` frame."""
    return np.asarray(vae.transform(demos.images(refs, camera, size, progress=progress)))


def fit_forest(X: np.ndarray, y: np.ndarray, groups: np.ndarray, job, progress: bool, what: str):
    """A :class:`patchdata.models.ForestSkill` grid-searched with folds grouped by episode."""
    from patchdata.models import ForestSkill

    model = ForestSkill(param_grid=job.param_grid, cv_folds=job.cv_folds, random_state=job.seed, n_jobs=job.n_jobs)
    with working(f"fit {what} (grid search, {len(np.unique(groups))} episodes, {len(X)} frames)", enabled=progress):
        model.fit(X, y, groups=groups)
    return model


def cv_plot(model, title: str):
    """The grid search's grouped CV scores (mean ± std over folds), best highlighted."""
    from trainers.plots import cv_results

    results = getattr(model, "cv_results_", []) or []
    if not results:
        return None
    mean = [r["mean_test_score"] for r in results]
    std = [r["std_test_score"] for r in results]
    labels = [", ".join(f"{k.replace('n_estimators', 'trees').replace('min_samples_', 'min_')}={v}" for k, v in r["params"].items()) for r in results]
    best = int(np.argmax(mean))
    return cv_results(np.array(mean), np.array(std), labels, title, best)


def observation_rows(demos: Demonstrations) -> np.ndarray:
    """The skill observation row of every frame (:func:`patchdata.models.features.skill_observation`),
    the touch-down latch replayed from the first frame of each episode's rows, as it runs live."""
    from patchdata.models.features import TouchDown, held_yaw_error, skill_observation
    from trainers.data import target_yaw

    touch = np.zeros((len(demos), 2))
    for g in np.unique(demos.groups):
        rows = np.flatnonzero(demos.groups == g)
        rows = rows[np.argsort(demos.frame_index[rows], kind="stable")]
        touch[rows] = TouchDown.replay(demos.eef_pos[rows, 2], demos.contact[rows])
    yaw = target_yaw(demos.skill_target_quat)
    error = np.array([float(held_yaw_error(h, t, p)) for h, t, p in zip(target_yaw(demos.held_quat), yaw, demos.held_period)])
    return skill_observation(
        demos.eef_pos, demos.eef_quat, demos.gripper, demos.contact, demos.force, touch, demos.skill_target_pos, yaw, error, demos.held_pos
    )


def phase_errors(X: np.ndarray, y: np.ndarray, predicted: np.ndarray, search: SearchConfig | None = None) -> dict:
    """Held-out action error by the skill's sub-phase (:data:`patchdata.experts.observed.SEARCH_PHASES`,
    as ``search``, the demonstrator's :class:`~patchdata.experts.observed.SearchConfig`, draws
    them; None: its defaults): translation RMSE (mm), yaw RMSE (degrees) and how often the
    executed gripper command (close, open, or hold the release opening:
    :func:`~patchdata.experts.observed.gripper_command`) agrees."""
    from patchdata.experts.observed import SEARCH_PHASES, search_phase

    cfg = search or SearchConfig()
    executed = _executed_gripper(cfg)
    phases = np.array([search_phase(row, cfg) for row in X])
    out = {}
    for phase in SEARCH_PHASES:
        m = phases == phase
        if not m.any():
            continue
        d = predicted[m] - y[m]
        out[phase] = {
            "frames": int(m.sum()),
            "translation_rmse_mm": float(np.sqrt(np.mean(np.sum(d[:, :3] ** 2, axis=1))) * 1000),
            "yaw_rmse_deg": float(np.degrees(np.sqrt(np.mean(d[:, 3] ** 2)))),
            "gripper_agreement": float(np.mean(executed(predicted[m, 4], X[m]) == executed(y[m, 4], X[m]))),
        }
    return out


def _executed_gripper(cfg):
    from patchdata.experts.observed import gripper_command
    from patchdata.models.features import SKILL_COLUMN

    width = SKILL_COLUMN["gripper_width"]
    return lambda values, rows: np.array([gripper_command(float(v), float(r[width]), cfg) for v, r in zip(values, rows)])


def representation_metrics(X: np.ndarray, demos: Demonstrations, groups: np.ndarray, seed: int = 0) -> dict:
    """How well the skill's inputs can know where the target truly is relative to the hand.

    The label is the true target's horizontal position relative to the hand, in the frame of
    the target the skill acts on (a training label: the true state never feeds the skill).
    Reported: the RMS error (mm) of the skill's own frame (perceived target minus true), and the
    grouped-by-episode R^2 and RMSE (mm) of a forest predicting the true relative position from
    the skill's inputs -- R^2 near 1 means the inputs hold the information the expert acted on.
    """
    from sklearn.ensemble import RandomForestRegressor
    from sklearn.metrics import r2_score
    from sklearn.model_selection import GroupKFold, cross_val_predict

    from patchdata.models.features import to_target_frame
    from trainers.data import target_yaw

    ok = np.all(np.isfinite(demos.true_target_pos), axis=1)
    if ok.sum() < 10 or len(np.unique(groups[ok])) < 2:
        return {}
    yaw = target_yaw(demos.skill_target_quat)[ok]
    true_rel = to_target_frame(demos.true_target_pos[ok] - demos.eef_pos[ok], yaw)[:, :2]
    frame_error = to_target_frame(demos.skill_target_pos[ok] - demos.true_target_pos[ok], yaw)[:, :2]
    folds = GroupKFold(n_splits=min(3, len(np.unique(groups[ok]))))
    forest = RandomForestRegressor(n_estimators=50, min_samples_leaf=3, random_state=seed, n_jobs=1)
    predicted = cross_val_predict(forest, X[ok], true_rel, groups=groups[ok], cv=folds)
    return {
        "frame_error_rms_mm": float(np.sqrt(np.mean(np.sum(frame_error**2, axis=1))) * 1000),
        "true_target_r2": float(r2_score(true_rel, predicted)),
        "true_target_rmse_mm": float(np.sqrt(np.mean(np.sum((predicted - true_rel) ** 2, axis=1))) * 1000),
        "label": "true target position relative to the hand (x, y in the skill's target frame)",
    }


def _heldout(model, X: np.ndarray, y: np.ndarray, groups: np.ndarray, seed: int) -> np.ndarray | None:
    """Grouped out-of-fold predictions with the grid search's best forest."""
    from sklearn.base import clone
    from sklearn.model_selection import GroupKFold

    n = len(np.unique(groups))
    if n < 2:
        return None
    out = np.zeros_like(y)
    for train, test in GroupKFold(n_splits=min(3, n)).split(X, y, groups):
        m = clone(model).set_params(param_grid={k: [v] for k, v in model.best_params_.items()})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out[test] = m.fit(X[train], y[train], groups=groups[train]).predict(X[test])
    return out


WEIGHTING = (
    "one weight per frame: demonstration (expert_skill), corrected (skill_corrected) and a person's take-over (expert_takeover) "
    "frames alike; the skill's unlabelled frames of a person's corrections (skill) weigh nothing"
)
"""How the skill's training frames are weighted (its metrics' ``weighting``)."""


def _skill_frames(demos: Demonstrations, phases: tuple[str, ...]) -> Demonstrations:
    """The demonstrations' frames of ``phases``, or DataError if there are none."""
    rows = skill_rows(demos, phases)
    if rows.size == 0:
        raise DataError(f"the demonstrations hold no {'/'.join(phases)} frames; the skill needs demonstrations that reach the skill segment")
    return demos.take(rows)


def _fit_metrics(model, X: np.ndarray, sub: Demonstrations, fit_wall: float, fit_cpu: float) -> dict:
    """The metrics both skill formulations report of a fitted forest."""
    from patchdata.vocabulary import Phase

    corrected = np.isin(sub.phase, [schema.PHASES.index(Phase.SKILL_CORRECTED), schema.PHASES.index(Phase.EXPERT_TAKEOVER)])
    return {
        "corrected_frames": int(corrected.sum()),
        "corrected_episodes": int(np.unique(sub.groups[corrected]).size),
        "takeover_frames": int((sub.phase == schema.PHASES.index(Phase.EXPERT_TAKEOVER)).sum()),
        "weighting": WEIGHTING,
        "cv_score": float(model.cv_score_),
        "cv_scoring": "R² per varying action dimension, averaged; folds grouped by episode",
        "best_params": model.best_params_,
        "cv_test_groups": model.cv_test_groups_,
        "demonstrations": int(np.unique(sub.groups[~corrected]).size),
        "frames": int(len(X)),
        "fit_wall_s": fit_wall,
        "fit_cpu_s": fit_cpu,
    }


def fit_observation_skill(demos: Demonstrations, job: SkillJob, progress: bool = True, demonstrator: SearchConfig | None = None) -> Trained:
    """The ``observation`` formulation: the skill observation row -> the setpoint's lead;
    ``demonstrator``: the settings of the demonstrator the sessions were recorded with (its
    phases split the held-out metrics; written into the config)."""
    from patchdata.models.features import ACTION_COLUMNS, SKILL_OBSERVATION_COLUMNS, TOWARD_ENCODING, lead_targets, to_toward_frame
    from trainers.data import target_yaw
    from patchdata.models.specs import SkillSpec

    sub = _skill_frames(demos, job.phases)
    if not np.all(np.isfinite(sub.commanded)):
        raise DataError(
            "the skill's observation formulation needs the arm's setpoint in every frame, which sessions recorded before patchdata 0.2 lack; "
            "re-record the session, or train the paper's formulation with --skill-inputs paper"
        )
    # the latch replays over the skill's unlabelled frames of a person's corrections too, as it ran live
    context = demos.take(skill_rows(demos, tuple(job.phases) + CONTEXT_PHASES))
    labelled = np.isin(context.phase, [schema.PHASES.index(p) for p in job.phases])
    X = observation_rows(context)[labelled]
    y = to_toward_frame(lead_targets(sub.action, sub.commanded, sub.eef_pos, sub.eef_quat, target_yaw(sub.skill_target_quat)), X)
    started, cpu = time.perf_counter(), time.process_time()
    model = fit_forest(X, y, sub.groups, job, progress, "skill")
    fit_wall, fit_cpu = time.perf_counter() - started, time.process_time() - cpu
    predicted = _heldout(model, X, y, sub.groups, job.seed)
    metrics = {
        **_fit_metrics(model, X, sub, fit_wall, fit_cpu),
        "heldout_by_phase": phase_errors(X, y, predicted, demonstrator) if predicted is not None else {},
        "representation": representation_metrics(X, sub, sub.groups, job.seed),
    }
    spec = SkillSpec(
        inputs="observation",
        columns=tuple(SKILL_OBSERVATION_COLUMNS),
        camera=None,
        image_size=None,
        frame=Frame.RELATIVE,
        action_encoding=TOWARD_ENCODING,
        max_steps=job.max_steps,
    )
    config = {
        **job.to_dict(),
        "columns": list(SKILL_OBSERVATION_COLUMNS),
        "outputs": list(ACTION_COLUMNS),
        "action_encoding": TOWARD_ENCODING,
        "spec": spec.to_dict(),
        **({"demonstrator": demonstrator.to_dict()} if demonstrator is not None else {}),
    }
    fig = cv_plot(model, "skill grid search (observation formulation), folds grouped by episode")
    return Trained("skill", model=model, config=config, metrics=metrics, plots={"skill_cv.png": fig} if fig else {})


def fit_skill(refs: list[SessionRef], demos: Demonstrations, job: SkillJob, vae: Trained | None, progress: bool = True) -> Trained:
    """Fit the skill on the demonstrations' ``job.phases`` frames in ``job.inputs``'s formulation;
    the paper's formulation keeps its VAE as the part ``vae``."""
    if job.inputs == "observation":
        return fit_observation_skill(demos, job, progress, refs[0].demonstrator if refs else None)
    if job.inputs != "paper":
        raise DataError(f"unknown skill inputs {job.inputs!r}; use observation or paper")
    if vae.config.get("camera") != job.camera:
        raise DataError(f"the skill reads camera {job.camera!r} but its VAE was trained on {vae.config.get('camera')!r}; train them on one camera")
    sub = _skill_frames(demos, job.phases)
    z = latents(refs, sub, vae.model, job.camera, vae.config.get("image_size"), progress)
    X = skill_inputs_of(sub, z, job.frame)
    from patchdata.models.features import ACTION_COLUMNS, SKILL_ACTION_ENCODING, skill_input_columns, skill_targets

    y = skill_targets(sub.action, sub.eef_quat, job.frame, sub.target_yaw)
    started, cpu = time.perf_counter(), time.process_time()
    model = fit_forest(X, y, sub.groups, job, progress, "skill")
    metrics = _fit_metrics(model, X, sub, time.perf_counter() - started, time.process_time() - cpu)
    from patchdata.models.specs import SkillSpec

    metrics["representation"] = representation_metrics(X, sub, sub.groups, job.seed)
    spec = SkillSpec(
        inputs="paper",
        columns=tuple(skill_input_columns(z.shape[1], job.frame)),
        camera=job.camera,
        image_size=vae.config.get("image_size"),
        frame=job.frame,
        action_encoding=SKILL_ACTION_ENCODING,
        max_steps=job.max_steps,
    )
    config = {
        **job.to_dict(),
        "columns": list(skill_input_columns(z.shape[1], job.frame)),
        "outputs": list(ACTION_COLUMNS),
        "action_encoding": SKILL_ACTION_ENCODING,
        "image_size": vae.config.get("image_size"),
        "vae": "vae",
        "spec": spec.to_dict(),
    }
    fig = cv_plot(model, f"skill grid search ({job.camera}, {job.frame} pose), folds grouped by episode")
    return Trained("skill", model=model, config=config, metrics=metrics, plots={"skill_cv.png": fig} if fig else {}, parts={"vae": vae})


def initiation_states(demos: Demonstrations, frame: str) -> np.ndarray:
    """The first ``expert_skill`` state of each demonstration: position, quaternion, contact.

    ``relative``: position ``R_z(-yaw_t)(p - p_t)`` and orientation ``R_z(-yaw_t) q`` in the
    perceived target's frame (its heading ``yaw_t``); ``world``: as recorded.
    """
    rows = demos.skill_starts()
    if rows.size == 0:
        raise DataError(
            "the demonstrations hold no expert_skill frame; the initiation set needs the skill's start states "
            "(it is fit on demonstrations only, never on corrections: pass a patch session)"
        )
    d = demos.take(rows)
    pos, quat = d.eef_pos, d.eef_quat
    if frame == Frame.RELATIVE:
        turn = Rotation.from_euler("z", -np.asarray(d.target_yaw)[:, None])
        pos = turn.apply(pos - d.target_pos)
        quat = (turn * Rotation.from_quat(quat)).as_quat()
    elif frame != "world":
        raise DataError(f"unknown frame {frame!r}; use world or relative")
    return np.column_stack([pos, quat, d.contact])


def initiation_to_world(states: np.ndarray, target_pos: np.ndarray, target_yaw: float) -> np.ndarray:
    """Relative initiation states (e.g. samples) back in the world, for a target at
    ``target_pos`` with heading ``target_yaw``: position, quaternion, contact."""
    s = np.atleast_2d(states)
    turn = Rotation.from_euler("z", float(target_yaw))
    pos = turn.apply(s[:, :3]) + np.asarray(target_pos)
    quat = (turn * Rotation.from_quat(s[:, 3:7])).as_quat()
    return np.column_stack([pos, quat, s[:, 7:]])


def shrinkage_for(job: InitiationJob, n_demos: int) -> str | float:
    """The shrinkage used with ``n_demos`` start states.

    Ledoit-Wolf estimates an intensity of 0 from two rows (a rank-one, singular Σ), so
    with fewer than three demonstrations OAS (0.76 for two rows of white noise) is used.
    """
    if job.shrinkage == "ledoit-wolf" and n_demos < 3:
        return "oas"
    return job.shrinkage


def make_initiation(job: InitiationJob, n_demos: int = 3):
    """An unfitted :class:`patchdata.models.InitiationSet` configured by ``job``."""
    from patchdata.models import InitiationSet

    return InitiationSet(
        shrinkage=shrinkage_for(job, n_demos),
        chi2_quantile=job.chi2_quantile,
        min_std=tuple(job.min_std),
        quaternion_columns=(3, 4, 5, 6),
        random_state=job.seed,
        support_radius=job.support_radius_m,
    )


def gaussian_loglik(model, X: np.ndarray) -> np.ndarray:
    """Log-density of rows of ``X`` under the fitted N(mean, Σ) (quaternion signs canonicalised)."""
    d2 = model.mahalanobis(X)
    _, logdet = np.linalg.slogdet(model.covariance_)
    return -0.5 * (d2 + logdet + model.covariance_.shape[0] * np.log(2 * np.pi))


def heldout_initiation(states: np.ndarray, job: InitiationJob) -> dict:
    """Leave-one-demonstration-out: log-density and membership of each held-out start state.

    The log-density (not the Mahalanobis distance alone) is the score: a set made wide
    enough to contain everything pays for its volume through log det Σ.
    """
    n = len(states)
    if n < 3:
        return {"heldout_loglik": float("nan"), "heldout_inside": float("nan"), "demonstrations": n}
    loglik, inside = [], []
    for i in range(n):
        keep = np.arange(n) != i
        model = make_initiation(job, int(keep.sum())).fit(states[keep])
        loglik.append(float(gaussian_loglik(model, states[i : i + 1])[0]))
        inside.append(bool(model.contains(states[i : i + 1])[0]))
    return {
        "heldout_loglik": float(np.mean(loglik)),
        "heldout_loglik_median": float(np.median(loglik)),
        "heldout_inside": float(np.mean(inside)),
        "demonstrations": n,
    }


def fit_initiation(refs: list[SessionRef], demos: Demonstrations, job: InitiationJob, progress: bool = True) -> Trained:
    """Fit the initiation set on the skill's start states."""
    from patchdata.models.specs import InitiationSpec

    states = initiation_states(demos, job.frame)
    with working(f"fit initiation set ({len(states)} demonstrations)", enabled=progress and len(states) > 50):
        model = make_initiation(job, len(states)).fit(states)
    metrics = {
        **heldout_initiation(states, job),
        "train_inside": float(np.mean(model.contains(states))),
        "start_mean": states.mean(axis=0).tolist(),
        "start_std": states.std(axis=0).tolist(),
    }
    config = {
        **job.to_dict(),
        "columns": list(INITIATION_COLUMNS[job.frame]),
        "shrinkage_used": shrinkage_for(job, len(states)),
        "target": "perceived target slot at the skill's start" if job.frame == Frame.RELATIVE else None,
        "spec": InitiationSpec(frame=job.frame, columns=tuple(INITIATION_COLUMNS[job.frame])).to_dict(),
    }
    return Trained("initiation", model=model, config=config, metrics=metrics)
