"""Trained bundles as the evaluator's controllers: the hybrid's models, the DMP, imitation.

Every part is read through its spec (:mod:`patchdata.models.specs`), never by key.

A ``patchdata train all`` bundle holds the parts ``failure_map``, ``vae``, ``skill`` (with
its own ``vae``), ``initiation`` and, when full-demo sessions were given, ``dmp`` and
``imitation``. The hybrid sweep's bundles (models trained on N demonstrations) are
``BUNDLE/sweep/demos-N`` or, when the evaluation trained them, ``OUT/models/demos-N``.

The learned controllers see only what the robot sees: the observation (end-effector pose,
gripper, contact, perceived objects) and the camera their model was trained on, rendered at
the size it was trained at. The task tells them which perceived object is the target
(:meth:`patchdata.tasks.base.Task.target_key`), the frame poses are expressed in.

A skill or policy ends after its step budget, or once it has released the piece: its
gripper command open for ``release_steps`` steps after having been closed (every
demonstration ends with release and retreat).

Which condition needs which parts, and which of these classes loads them, is said by the
condition classes of :mod:`eval.conditions`.

Usage::

    models = HybridModels.load(Path("models/demo"))
    mean, std, transition = models.plan_failure(plan, obs, "slot/circle")
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from patchdata.control import Command, Controller
from patchdata.geometry import Pose, clip_norm, step_toward
from patchdata.models.specs import SKILL_MAX_STEPS, DMPSpec, FailureMapSpec, InitiationSpec, PolicySpec, SkillSpec
from patchdata.planning.plan import Plan
from patchdata.tasks.base import Observation, Task, down_quat
from patchdata.vocabulary import Frame, Phase

MAX_STEP_M = 0.01
"""Largest translation a learned controller commands per step (the expert's free-motion step)."""
DMP_MAX_STEP_M = 0.03
"""Largest step of the DMP controller toward its trajectory's next point."""


def _image(images: dict[str, np.ndarray], camera: str, size: int) -> np.ndarray:
    import cv2

    frame = images[camera]
    if frame.shape[0] != size or frame.shape[1] != size:
        frame = cv2.resize(frame, (size, size), interpolation=cv2.INTER_AREA)
    return frame


def _target(obs: Observation, key: str) -> tuple[np.ndarray, float]:
    pose = obs.objects[key]
    return pose.position, pose.yaw


class ForestController(Controller):
    """A random-forest policy on [VAE z of one camera, end-effector pose] (skill or imitation),
    as its :class:`~patchdata.models.specs.SkillSpec` says."""

    def __init__(self, vae, forest, spec: SkillSpec, phase: str, release_steps: int = 15) -> None:
        self.vae = vae
        self.action_encoding = spec.action_encoding
        self.forest = forest
        self.cameras = (spec.camera,)
        self.camera = spec.camera
        self.image_size = int(spec.image_size)
        self.frame = spec.frame
        self.phase = phase
        self.max_steps = spec.max_steps
        self.release_steps = release_steps
        self._steps = 0
        self._closed = False
        self._open_run = 0
        self._key = ""

    def start(self, task: Task, obs: Observation) -> None:
        """Remember which perceived object is the target."""
        self._key = task.target_key()
        self._closed = obs.gripper_width < 0.03

    def act(self, obs: Observation, images: dict[str, np.ndarray]) -> Command | None:
        """The forest's action for the current image and pose."""
        from patchdata.models.features import skill_action, skill_inputs

        if self._steps >= self.max_steps or (self._closed and self._open_run >= self.release_steps):
            return None
        z = np.asarray(self.vae.transform(_image(images, self.camera, self.image_size)[None]))
        pos, yaw = _target(obs, self._key)
        X = skill_inputs(z, np.asarray(obs.eef_pos)[None], np.asarray(obs.eef_quat)[None], self.frame, pos[None], np.array([yaw]))
        out = np.asarray(self.forest.predict(X))
        if self.action_encoding is not None:  # translation in the skill's frame, yaw change, gripper
            out = skill_action(out, np.asarray(obs.eef_quat)[None], self.frame, np.array([yaw]))
        action = _action(out[0], obs)
        self._steps += 1
        if action[7] > 0:
            self._closed, self._open_run = True, 0
        else:
            self._open_run += 1
        return Command(action, self.phase)


def _action(a: np.ndarray, obs: Observation) -> np.ndarray:
    """A predicted action made valid: translation clipped, quaternion normalised, gripper +-1."""
    delta = clip_norm(np.asarray(a[:3], dtype=float), MAX_STEP_M)
    quat = np.asarray(a[3:7], dtype=float)
    quat = quat / np.linalg.norm(quat) if np.linalg.norm(quat) > 1e-6 else np.asarray(obs.eef_quat, dtype=float)
    return np.concatenate([delta, quat, [1.0 if a[7] > 0 else -1.0]])


class ObservationSkillController(Controller):
    """The ``observation`` formulation's skill: the robot's own sensing -> the setpoint's lead.

    Its input row is built by the same function as the observation-only demonstrator's
    (:func:`patchdata.experts.observed.observation_row`) from the observation alone; the task
    only says which perceived objects are the target and the carried piece. It ends when its
    end is observed -- released (gripper open) and lifted clear of the touch-down height -- or
    after its step budget. Its gripper opens only as far as freeing the knob needs, as the
    demonstrator's does (:func:`patchdata.experts.observed.gripper_command`).
    """

    cameras: tuple[str, ...] = ()

    def __init__(self, forest, spec: SkillSpec, phase: str = Phase.SKILL) -> None:
        self.forest = forest
        self.action_encoding = spec.action_encoding
        self.phase = phase
        self.max_steps = spec.max_steps
        self._steps = 0
        self._key = ""
        self._held = None
        self._latch = None

    def start(self, task: Task, obs: Observation) -> None:
        """Remember which perceived objects are the target and the carried piece."""
        from patchdata.models.features import TouchDown

        self._key, self._held = task.target_key(), task.held_object()
        self._latch = TouchDown()
        self._steps = 0

    def observe(self, obs: Observation) -> None:
        """See an observation without acting on it (a person drives, HG-DAgger): the touch-down
        latch runs on, so it is what it would be had the skill driven; no step is counted."""
        self._latch.update(float(obs.eef_pos[2]), bool(obs.contact))

    def act(self, obs: Observation, images: dict[str, np.ndarray]) -> Command | None:
        """The forest's lead for the current observation, as an action."""
        from patchdata.experts.observed import SearchConfig, gripper_command, observation_row, search_done, skill_target
        from patchdata.models.features import TOWARD_ENCODING, from_toward_frame, lead_action

        if self._steps >= self.max_steps:
            return None
        row = observation_row(obs, self._key, self._held, self._latch)
        if search_done(row, SearchConfig()):
            return None
        out = np.asarray(self.forest.predict(row[None])).reshape(1, -1)
        if self.action_encoding == TOWARD_ENCODING:
            out = from_toward_frame(out, row[None])
        target = skill_target(obs, self._key)
        action = lead_action(out, np.asarray(obs.eef_pos)[None], np.asarray(obs.eef_quat)[None], np.asarray(obs.commanded_pos)[None], np.array([target.yaw]))[0]
        self._steps += 1
        action[7] = gripper_command(float(action[7]), float(obs.gripper_width), SearchConfig())
        return Command(action, self.phase)


class ExpertSkill(Controller):
    """A scripted expert in the skill's place (diagnostic conditions ``expert-observed`` and
    ``expert-true``): it repositions and inserts from wherever the hand-over left the hand,
    without DART noise. ``expert-true`` reads the simulator's true state: a ceiling, never a
    deployable controller."""

    noisy = False

    def __init__(self, which: str, max_steps: int = SKILL_MAX_STEPS, search=None) -> None:
        self.which = which
        self.max_steps = max_steps
        self.search = search
        """``observed``: the demonstrator's :class:`~patchdata.experts.observed.SearchConfig` (None: its defaults)."""
        self.phase = Phase.SKILL
        self._inner = None

    def start(self, task: Task, obs: Observation) -> None:
        """Build the expert on ``task``."""
        from patchdata.control import GeneratorController

        if self.which == "observed":
            expert = task.spec.make_observed_expert(task)
            if self.search is not None:
                expert.search = self.search
        else:
            expert = task.spec.make_expert(task)
        self._inner = GeneratorController(expert.actions)
        self._inner.start(task, obs)

    def act(self, obs: Observation, images: dict[str, np.ndarray]) -> Command | None:
        """The expert's next action."""
        out = self._inner.act(obs, images)
        return None if out is None else Command(out.action, self.phase)


class HybridModels:
    """The hybrid's failure map, initiation set and skill (see :class:`eval.hybrid.HybridModels`),
    each with its spec; without a skill (``forest`` None) they only score plans."""

    def __init__(
        self,
        failure_map,
        failure_spec: FailureMapSpec,
        initiation,
        initiation_spec: InitiationSpec,
        forest=None,
        skill_spec: SkillSpec | None = None,
        vae=None,
        expert: str | None = None,
    ) -> None:
        self.failure_map = failure_map
        self.failure_spec = failure_spec
        self.initiation = initiation
        self.initiation_spec = initiation_spec
        self.forest = forest
        self.skill_spec = skill_spec
        self.vae = vae
        self.expert = expert
        """``observed`` or ``true``: a scripted expert acts instead of the learned skill (diagnostics)."""
        self.expert_search = None
        """With ``expert="observed"``: that demonstrator's settings (None: its defaults)."""

    @property
    def threshold(self) -> float:
        """The failure map's tau."""
        return float(self.failure_spec.threshold)

    @property
    def init_frame(self) -> str:
        """The frame of the initiation set's states."""
        return self.initiation_spec.frame

    @classmethod
    def load(cls, path: Path, skill_part: str | None = "skill", expert: str | None = None) -> "HybridModels":
        """From a ``train all`` bundle; ``skill_part`` names the skill (``skill``, or ``skill_paper``:
        the paper's formulation; None: no skill, the models only score plans), ``expert`` puts a
        scripted expert in the skill's place."""
        from patchdata.models.bundle import load_model

        failure_map, failure_spec = load_model(path / "failure_map"), FailureMapSpec.from_bundle(path / "failure_map")
        initiation, initiation_spec = load_model(path / "initiation"), InitiationSpec.from_bundle(path / "initiation")
        if skill_part is None:
            return cls(failure_map, failure_spec, initiation, initiation_spec)
        spec = SkillSpec.from_bundle(path / skill_part)
        vae = None
        if spec.reads_image:
            vae = load_model(path / skill_part / "vae") if (path / skill_part / "vae").exists() else load_model(path / "vae")
        return cls(failure_map, failure_spec, initiation, initiation_spec, load_model(path / skill_part), spec, vae, expert)

    def plan_failure(self, plan: Plan, obs: Observation, target_key: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """GP mean, standard deviation and transition index of the states along the plan."""
        from eval.hybrid import PATH_STEP_M, plan_states
        from patchdata.models.features import failure_map_features

        states = plan_states(plan, PATH_STEP_M)
        target_pos, yaw = _target(obs, target_key)
        n = len(states.pos)
        X = failure_map_features(
            self.failure_spec.features,
            pos=states.pos,
            quat=states.quat,
            contact=states.contact,
            action=states.action,
            target_pos=np.tile(target_pos, (n, 1)),
            target_yaw=np.full(n, yaw),
        )
        mean, std = self.failure_map.predict(X, return_std=True)
        return np.asarray(mean, dtype=float), np.asarray(std, dtype=float), states.transition

    def sample_goal(self, obs: Observation, target_key: str, rng: np.random.Generator) -> Pose:
        """A grip-site pose sampled from the initiation set, in the world."""
        state = np.asarray(self.initiation.sample_covered(rng)) if hasattr(self.initiation, "sample_covered") else np.asarray(self.initiation.sample(1, rng))[0]
        if self.init_frame == Frame.RELATIVE:
            target_pos, yaw = _target(obs, target_key)
            turn = Rotation.from_euler("z", yaw)
            pos = turn.apply(state[:3]) + target_pos
            quat = (turn * Rotation.from_quat(state[3:7] / np.linalg.norm(state[3:7]))).as_quat()
        else:
            pos, quat = state[:3], state[3:7] / np.linalg.norm(state[3:7])
        return Pose.of(pos, quat)

    def skill(self) -> Controller:
        """A new skill controller (the expert of a diagnostic condition, if one is set)."""
        if self.expert is not None:
            return ExpertSkill(self.expert, self.skill_spec.max_steps, self.expert_search)
        if self.skill_spec.inputs == "observation":
            return ObservationSkillController(self.forest, self.skill_spec, Phase.SKILL)
        return ForestController(self.vae, self.forest, self.skill_spec, Phase.SKILL)


class DMPController(Controller):
    """The DMP baseline after the planner's grasp: transport and insert along the DMP's
    trajectory to the goal it learned relative to the target, then release and retreat.

    The DMP models the three translations (paper V-A); the hand turns from its orientation
    after the lift to the planner's place orientation along the way.
    """

    phase = Phase.DMP

    def __init__(self, dmp, goal_in_target: np.ndarray, steps: int, dt: float, place_yaw: float | None) -> None:
        self.dmp = dmp
        self.goal_in_target = np.asarray(goal_in_target, dtype=float)
        self.n_steps = int(steps)
        self.dt = dt
        self.place_yaw = place_yaw
        self._plan: list[tuple[np.ndarray, np.ndarray, float]] = []
        self._task: Task | None = None

    def start(self, task: Task, obs: Observation) -> None:
        """Roll the DMP out from the current position to the goal at the perceived target."""
        self._task = task
        target_pos, yaw = _target(obs, task.target_key())
        goal = Rotation.from_euler("z", yaw).apply(self.goal_in_target) + target_pos
        traj = np.asarray(self.dmp.rollout(np.asarray(obs.eef_pos, dtype=float), goal, n_steps=self.n_steps))
        q0 = Rotation.from_quat(obs.eef_quat)
        q1 = Rotation.from_quat(down_quat(self.place_yaw)) if self.place_yaw is not None else q0
        slerp = Slerp([0.0, 1.0], Rotation.concatenate([q0, q1]))
        quats = slerp(np.linspace(0.0, 1.0, len(traj))).as_quat()
        self._plan = [(p, q, 1.0) for p, q in zip(traj[1:], quats[1:])]
        end, q_end = traj[-1], quats[-1]
        self._plan += [(end, q_end, 1.0)] * 8 + [(end, q_end, -1.0)] * 12
        self._plan += [(end + [0.0, 0.0, 0.01 * k], q_end, -1.0) for k in range(1, 7)]

    def act(self, obs: Observation, images: dict[str, np.ndarray]) -> Command | None:
        """The next point of the trajectory."""
        if not self._plan:
            return None
        target, quat, gripper = self._plan.pop(0)
        return Command(np.concatenate([step_toward(target, self._task.commanded_position(), DMP_MAX_STEP_M), quat, [gripper]]), self.phase)


class DMPModels:
    """The DMP part of a bundle."""

    def __init__(self, dmp, spec: DMPSpec) -> None:
        self.model = dmp
        self.spec = spec

    @classmethod
    def load(cls, path: Path) -> "DMPModels":
        """From the bundle's ``dmp`` part."""
        from patchdata.models.bundle import load_model

        return cls(load_model(path), DMPSpec.from_bundle(path))

    def dmp(self, place_yaw: float | None = None) -> Controller:
        """A new DMP controller."""
        return DMPController(self.model, self.spec.goal_in_target_frame, self.spec.frames, self.spec.dt, place_yaw)


class LeRobotController(Controller):
    """A policy trained through lerobot, acting from the observation state and its cameras."""

    phase = Phase.POLICY

    def __init__(self, policy, pre, post, spec: PolicySpec, release_steps: int = 15) -> None:
        self.policy = policy
        self.pre = pre
        self.post = post
        self.cameras = spec.cameras
        self.image_size = spec.image_size
        self.task_text = spec.task_text
        self.max_steps = spec.max_steps
        self.release_steps = release_steps
        self._steps = 0
        self._closed = False
        self._open_run = 0

    def start(self, task: Task, obs: Observation) -> None:
        """Reset the policy's action queue."""
        self.policy.reset()

    def act(self, obs: Observation, images: dict[str, np.ndarray]) -> Command | None:
        """The policy's next action."""
        import torch

        if self._steps >= self.max_steps or (self._closed and self._open_run >= self.release_steps):
            return None
        batch = {"observation.state": torch.as_tensor(obs.state_vector(), dtype=torch.float32)[None], "task": [self.task_text]}
        for camera in self.cameras:
            frame = _image(images, camera, self.image_size)
            batch[f"observation.images.{camera}"] = torch.as_tensor(frame, dtype=torch.float32).permute(2, 0, 1)[None] / 255.0
        with torch.inference_mode():
            action = self.post(self.policy.select_action(self.pre(batch)))
        a = np.asarray(action.detach().cpu().numpy() if hasattr(action, "detach") else action, dtype=float).reshape(-1)
        self._steps += 1
        command = _action(a, obs)
        if command[7] > 0:
            self._closed, self._open_run = True, 0
        else:
            self._open_run += 1
        return Command(command, self.phase)


class ImitationModels:
    """The imitation part of a bundle: a forest policy (a :class:`~patchdata.models.specs.SkillSpec`)
    or a lerobot policy (a :class:`~patchdata.models.specs.PolicySpec`)."""

    def __init__(self, path: Path, model_type: str, spec: SkillSpec | PolicySpec) -> None:
        self.path = path
        self.model_type = model_type
        self.spec = spec
        self._loaded = None

    @classmethod
    def load(cls, path: Path) -> "ImitationModels":
        """From the bundle's ``imitation`` part."""
        from patchdata.models.bundle import read_config
        from patchdata.models.specs import load_spec

        return cls(path, read_config(path)["model_type"], load_spec(path))

    def policy(self) -> Controller:
        """A new policy controller."""
        from patchdata.models.bundle import load_lerobot_processors, load_model

        if self.model_type == "imitation-forest":
            if self._loaded is None:
                self._loaded = (load_model(self.path / "vae"), load_model(self.path))
            vae, forest = self._loaded
            return ForestController(vae, forest, self.spec, Phase.POLICY)
        if self._loaded is None:
            policy = load_model(self.path)
            policy.eval()
            self._loaded = (policy, *load_lerobot_processors(self.path))
        policy, pre, post = self._loaded
        return LeRobotController(policy, pre, post, self.spec)
