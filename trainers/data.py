"""Session(s) -> typed training tables, offline (the simulator never runs).

Two tables come out of the recorded sessions:

- :class:`FailureTable` — one row per plan transition, keyed by its start state s_t: the
  start pose and contact, the waypoint's action, the label g(s_t) = 1 for an unexpected
  transition (Algorithm 1 adds s_t to D~_s), the episode and trial, and the *perceived*
  target pose at the start frame, joined from the MCAP ``/tf`` topic.
- :class:`Demonstrations` — every frame of the expert's segments (``expert_reset`` and
  ``expert_skill``), and of a corrections session every ``skill_corrected`` frame (the
  learned skill drove, the demonstrator's action is the intended one) or, from a person's
  corrections (HG-DAgger), every ``expert_takeover`` frame (the person's action) with the
  ``skill`` frames around them, unlabelled context (:data:`CONTEXT_PHASES`); with
  ``whole_episode`` every frame of the episode: the intended action
  (the training label), the executed one, the end-effector pose, contact, gripper, the
  perceived target, and where the frame sits in the session's LeRobot dataset so camera
  frames can be looked up in the decoded-video cache (:mod:`trainers.frames`).

Usage::

    refs = open_sessions([Path("/work/sessions/patch-21")])
    table = failure_table(refs)                     # X/y for the failure map
    demos = demonstrations(refs, n_demos=5)         # the first 5 demonstrations
    starts = demos.skill_starts()                   # first expert_skill frame of each demo
    images = demos.images(refs, "wrist")            # uint8 (n, H, W, 3), decoded once
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path

import numpy as np

from patchdata.dataset import schema
from patchdata.dataset.mcap_episode import DamagedEpisodeError, EpisodeData, read_episode
from patchdata.tasks.registry import TrialObjects, UnknownTaskError, spec
from patchdata.vocabulary import Phase
from trainers.sessions import DataError, SessionRef, correction_episodes, first_demos, open_sessions

EXPERT_PHASES = (Phase.EXPERT_RESET, Phase.EXPERT_SKILL)
LABELLED_PHASES = EXPERT_PHASES + (Phase.SKILL_CORRECTED, Phase.EXPERT_TAKEOVER)
"""Frames whose intended action is the expert's: its demonstrations, the corrections
sessions' frames where the learned skill drove and the demonstrator labelled (DAgger), and
those where a person took over from the skill (HG-DAgger)."""
CONTEXT_PHASES = (Phase.SKILL,)
"""Frames of a corrections session read without a label: the learned skill driving while a
person watched (HG-DAgger). No model learns from them; the skill's touch-down latch replays
over them, so a take-over frame's observation row is the one the skill had live
(:func:`trainers.skill.observation_rows`)."""
SKILL_CODE = schema.PHASES.index(Phase.EXPERT_SKILL)


def trial_objects(ep: EpisodeData, task: str, trial: int) -> TrialObjects:
    """The /tf child frames of an episode's target and carried object (with the turn that maps
    it onto itself): as the episode's metadata records them, or -- sessions recorded before it
    did -- as the task registry names them for ``trial``."""
    recorded = TrialObjects.from_metadata(ep.metadata)
    if recorded is not None:
        return recorded
    try:
        return spec(task).trial_objects(trial)
    except (UnknownTaskError, ValueError):
        raise DataError(f"no target object is known for task {task!r}; train on sessions of a registered task that names one") from None


def target_yaw(quat: np.ndarray) -> np.ndarray:
    """Heading about world z of (n, 4) quaternions xyzw (as :func:`patchdata.geometry.quat_yaw`)."""
    from scipy.spatial.transform import Rotation

    q = np.asarray(quat, dtype=float).reshape(-1, 4)
    return Rotation.from_quat(q).as_euler("ZYX")[:, 0] if len(q) else np.zeros(0)


def _episode(ref: SessionRef, episode: int) -> EpisodeData:
    """One episode's columns (no images), read once per process and session fingerprint."""
    return _read_cached(str(ref.root), episode, ref.fingerprint)


@lru_cache(maxsize=128)
def _read_cached(root: str, episode: int, fingerprint: str) -> EpisodeData:
    path = Path(root) / schema.EPISODE_DIR / f"episode_{episode:06d}.mcap"
    try:
        return read_episode(path, with_images=False)
    except DamagedEpisodeError as exc:
        raise DataError(str(exc)) from None
    except FileNotFoundError:
        raise DataError(f"{path} is listed in the manifest but missing; run `patchdata recover {root}`") from None


def _poses(ep: EpisodeData, name: str, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions (n, 3) and quaternions xyzw (n, 4) of /tf frame ``name`` at ``frames``."""
    key = f"perceived/{name}"
    if not ep.transforms or key not in ep.transforms[0]:
        raise DataError(f"{ep.path} has no /tf frame {key!r}; record the session with a patchdata that logs perceived poses")
    last = len(ep.transforms) - 1
    pos = np.array([ep.transforms[min(int(f), last)][key][0] for f in frames], dtype=np.float64).reshape(-1, 3)
    quat = np.array([ep.transforms[min(int(f), last)][key][1] for f in frames], dtype=np.float64).reshape(-1, 4)
    return pos, quat


def _poses_preferring(ep: EpisodeData, names: list[str], frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`_poses`, frame by frame from the first of ``names`` that the frame's /tf holds
    (a close-range reading where the hand camera has one, else the overhead estimate)."""
    last = len(ep.transforms) - 1
    pos, quat = np.zeros((len(frames), 3)), np.zeros((len(frames), 4))
    for i, f in enumerate(frames):
        tf = ep.transforms[min(int(f), last)]
        key = next((f"perceived/{n}" for n in names if f"perceived/{n}" in tf), None)
        if key is None:
            raise DataError(f"{ep.path} has none of the /tf frames {names} at frame {int(f)}; record the session with a patchdata that logs them")
        pos[i], quat[i] = tf[key]
    return pos, quat


def _true_poses(ep: EpisodeData, name: str, frames: np.ndarray) -> np.ndarray:
    """True positions (n, 3) of /tf frame ``true/<name>`` at ``frames`` (a training label only)."""
    last = len(ep.transforms) - 1
    key = f"true/{name}"
    if not ep.transforms or key not in ep.transforms[0]:
        return np.full((len(frames), 3), np.nan)
    return np.array([ep.transforms[min(int(f), last)][key][0] for f in frames], dtype=np.float64).reshape(-1, 3)


class _Table:
    """Columns of equal length with row selection and concatenation."""

    def __len__(self) -> int:
        return int(len(getattr(self, fields(self)[0].name)))

    def take(self, rows: np.ndarray):
        """The rows ``rows`` (indices or a boolean mask) as a new table."""
        return type(self)(**{f.name: getattr(self, f.name)[rows] for f in fields(self)})

    @classmethod
    def concat(cls, tables: list):
        """One table holding the rows of ``tables`` in order."""
        return cls(**{f.name: np.concatenate([getattr(t, f.name) for t in tables]) for f in fields(cls)})

    @property
    def target_yaw(self) -> np.ndarray:
        """Heading (radians about world z) of the perceived target, per row."""
        return target_yaw(self.target_quat)

    @property
    def groups(self) -> np.ndarray:
        """One id per (session, episode): the grouping of cross-validation folds."""
        return self.session.astype(np.int64) * 1_000_000 + self.episode.astype(np.int64)


@dataclass
class FailureTable(_Table):
    """One row per plan transition: start state s_t, action, perceived target, label g(s_t)."""

    session: np.ndarray
    episode: np.ndarray
    trial: np.ndarray
    frame_index: np.ndarray
    """Frame whose observation is the start state s_t."""
    waypoint_index: np.ndarray
    phase: np.ndarray
    """The plan phase of the waypoint (approach, descend, grasp, lift, transfer, ...)."""
    start_pos: np.ndarray
    start_quat: np.ndarray
    start_contact: np.ndarray
    action: np.ndarray
    target_pos: np.ndarray
    target_quat: np.ndarray
    label: np.ndarray
    """1 where the transition was unexpected (s_t in D~_s), 0 where it was expected."""


@dataclass
class Demonstrations(_Table):
    """Frames of the expert's demonstrations (or of whole episodes), one row per frame."""

    session: np.ndarray
    episode: np.ndarray
    trial: np.ndarray
    frame_index: np.ndarray
    phase: np.ndarray
    """Phase code, an index into :data:`patchdata.dataset.schema.PHASES`."""
    eef_pos: np.ndarray
    eef_quat: np.ndarray
    gripper: np.ndarray
    contact: np.ndarray
    action: np.ndarray
    """The intended action: the training label."""
    executed: np.ndarray
    """The executed action (with DART noise)."""
    target_pos: np.ndarray
    target_quat: np.ndarray
    force: np.ndarray
    """External wrist force (n, 3), world frame."""
    commanded: np.ndarray
    """The arm's setpoint before the action (n, 3); NaN in sessions recorded before it was logged."""
    skill_target_pos: np.ndarray
    """The target the skill acts on: the hand camera's close-range reading where the frame has
    one, else the overhead estimate (:func:`patchdata.experts.observed.skill_target`)."""
    skill_target_quat: np.ndarray
    held_pos: np.ndarray
    """The carried object's perceived pose (close-range where read), or the hand's when none."""
    held_quat: np.ndarray
    held_period: np.ndarray
    """Turn (radians) that maps the carried object onto itself, per row (0: any turn)."""
    true_target_pos: np.ndarray
    """The target's true position (a training label, never an input); NaN where not logged."""

    def skill_starts(self) -> np.ndarray:
        """Row index of the first ``expert_skill`` frame of each episode (its initiation state)."""
        out = []
        for g in np.unique(self.groups):
            rows = np.flatnonzero((self.groups == g) & (self.phase == SKILL_CODE))
            if rows.size:
                out.append(rows[np.argmin(self.frame_index[rows])])
        return np.array(sorted(out), dtype=np.int64)

    def n_episodes(self) -> int:
        """Number of distinct (session, episode) pairs."""
        return int(np.unique(self.groups).size)

    def images(self, refs: list[SessionRef], camera: str, size: int | None = None, progress: bool = True) -> np.ndarray:
        """Camera frames of every row, uint8 (n, H, W, 3), from the decoded-video cache."""
        from trainers.frames import session_frames

        out = None
        for s in np.unique(self.session):
            rows = np.flatnonzero(self.session == s)
            cache = session_frames(refs[int(s)], camera, size, progress=progress)
            picked = cache.lookup(self.episode[rows], self.frame_index[rows])
            if out is None:
                out = np.zeros((len(self),) + picked.shape[1:], dtype=np.uint8)
            out[rows] = picked
        return out if out is not None else np.zeros((0, 0, 0, 3), dtype=np.uint8)


def _bar(total: int, desc: str, progress: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="episode", disable=not progress, leave=False, delay=1.0)


def failure_table(refs: list[SessionRef], episodes: list[tuple[int, int]] | None = None, progress: bool = False) -> FailureTable:
    """The failure-map table of ``refs`` (optionally only the (session, episode) pairs given)."""
    import pandas as pd

    wanted = set(episodes) if episodes is not None else None
    tables = []
    for s, ref in enumerate(refs):
        t = pd.read_parquet(ref.root / schema.TRANSITIONS_FILE)
        if wanted is not None:
            t = t[[(s, int(e)) in wanted for e in t["episode"]]]
        if t.empty:
            continue
        t = t.sort_values(["episode", "frame_index"], kind="stable")
        # a transition starts where the previous one of its episode ended (frame 0 for the first)
        start = t.groupby("episode")["frame_index"].shift(1).fillna(0).astype(np.int64).to_numpy()
        target_pos = np.zeros((len(t), 3))
        target_quat = np.zeros((len(t), 4))
        with _bar(len(np.unique(t["episode"])), f"read transitions of {ref.name}", progress) as bar:
            for e in np.unique(t["episode"]):
                rows = np.flatnonzero(t["episode"].to_numpy() == e)
                ep = _episode(ref, int(e))
                name = trial_objects(ep, ref.task, int(t["trial"].iloc[rows[0]])).target
                target_pos[rows], target_quat[rows] = _poses(ep, name, start[rows])
                bar.update()
        tables.append(
            FailureTable(
                session=np.full(len(t), s, dtype=np.int64),
                episode=t["episode"].to_numpy(np.int64),
                trial=t["trial"].to_numpy(np.int64),
                frame_index=start,
                waypoint_index=t["waypoint_index"].to_numpy(np.int64),
                phase=t["phase"].to_numpy(str),
                start_pos=np.stack(t["start_pos"].to_numpy()).astype(np.float64),
                start_quat=np.stack(t["start_quat"].to_numpy()).astype(np.float64),
                start_contact=t["start_contact"].to_numpy(np.float64),
                action=np.stack(t["action"].to_numpy()).astype(np.float64),
                target_pos=target_pos,
                target_quat=target_quat,
                label=(t["label"].to_numpy(str) == "unexpected").astype(np.int64),
            )
        )
    if not tables:
        raise DataError(f"the sessions hold no plan transitions ({', '.join(str(r.root) for r in refs)}); record a patch session with `patchdata record`")
    return FailureTable.concat(tables)


def _episode_frames(s: int, ref: SessionRef, e: int, whole_episode: bool) -> Demonstrations | None:
    ep = _episode(ref, e)
    wanted = LABELLED_PHASES + (CONTEXT_PHASES if ref.mode == "corrections" else ())
    rows = np.arange(ep.n_frames) if whole_episode else np.flatnonzero([p in wanted for p in ep.phase])
    if rows.size == 0:
        return None
    trial = int(ep.summary.get("trial", ref.trials.get(e, -1)))
    objects = trial_objects(ep, ref.task, trial)
    name = objects.target
    target_pos, target_quat = _poses(ep, name, rows)
    skill_pos, skill_quat = _poses_preferring(ep, [f"close/{name}", name], rows)
    state = ep.state[rows].astype(np.float64)
    held = objects.held
    if held is not None:
        held_pos, held_quat = _poses_preferring(ep, [f"close/{held[0]}", held[0]], rows)
    else:
        held_pos, held_quat = state[:, 0:3].copy(), state[:, 3:7].copy()
    force = ep.force[rows] if ep.force is not None and len(ep.force) == ep.n_frames else np.zeros((rows.size, 3))
    commanded = ep.commanded_pos[rows] if ep.commanded_pos is not None else np.full((rows.size, 3), np.nan)
    return Demonstrations(
        session=np.full(rows.size, s, dtype=np.int64),
        episode=np.full(rows.size, e, dtype=np.int64),
        trial=np.full(rows.size, trial, dtype=np.int64),
        frame_index=rows.astype(np.int64),
        phase=np.array([schema.PHASES.index(ep.phase[i]) for i in rows], dtype=np.int64),
        eef_pos=state[:, 0:3],
        eef_quat=state[:, 3:7],
        gripper=state[:, 7],
        contact=ep.contact[rows].astype(np.float64),
        action=ep.intended[rows].astype(np.float64),
        executed=ep.executed[rows].astype(np.float64),
        target_pos=target_pos,
        target_quat=target_quat,
        force=np.asarray(force, dtype=np.float64),
        commanded=np.asarray(commanded, dtype=np.float64),
        skill_target_pos=skill_pos,
        skill_target_quat=skill_quat,
        held_pos=held_pos,
        held_quat=held_quat,
        held_period=np.full(rows.size, held[1] if held is not None else 0.0),
        true_target_pos=_true_poses(ep, name, rows),
    )


def demonstrations(
    refs: list[SessionRef], n_demos: int | None = None, whole_episode: bool = False, what: str = "this model", progress: bool = False
) -> Demonstrations:
    """Frames of the first ``n_demos`` demonstrations (all when None), in episode order, and
    the ``skill_corrected`` / ``expert_takeover`` frames (with the ``skill`` frames as context)
    of every episode of the corrections sessions among ``refs`` (``n_demos`` counts
    demonstrations only: corrections are added whole).

    With ``whole_episode`` every frame of each demonstrated episode is kept (the planner's
    grasp included): the data of a whole-task imitation policy.
    """
    corrections = [] if whole_episode else correction_episodes(refs)
    picked = first_demos(refs, None)
    if not picked and not corrections:
        raise DataError(
            f"{what} needs demonstrations but {', '.join(str(r.root) for r in refs)} hold none; record episodes that reach a model failure (patch mode) or use --mode full-demo"
        )
    demos = first_demos(refs, n_demos) if picked or n_demos is not None else []
    picked = sorted(set(demos) | set(corrections))
    parts = []
    with _bar(len(picked), "read demonstrations", progress) as bar:
        for s, e in picked:
            if (d := _episode_frames(s, refs[s], e, whole_episode)) is not None:
                parts.append(d)
            bar.update()
    if not parts:
        raise DataError(f"the demonstrations of {', '.join(str(r.root) for r in refs)} hold no expert frames (nor skill_corrected ones); re-record the session")
    return Demonstrations.concat(parts)


def episodes_through_demo(refs: list[SessionRef], n_demos: int | None) -> list[tuple[int, int]] | None:
    """(session, episode) pairs Algorithm 1 had recorded when its ``n_demos``-th demo ended.

    The failure map trained for a ``--demos N`` run sees the transitions of those episodes
    only (None: every episode).
    """
    if n_demos is None:
        return None
    last_s, last_e = first_demos(refs, n_demos)[-1]
    return [(s, e) for s, ref in enumerate(refs) for e in ref.episodes if (s, e) <= (last_s, last_e)]


def load(roots: list[Path]) -> list[SessionRef]:
    """Shorthand for :func:`trainers.sessions.open_sessions`."""
    return open_sessions([Path(r) for r in roots])
