"""The task interface every registered task implements.

A task wraps a robosuite environment (the true physics) and exposes only what the paper's
robot has: perceived object poses, the end-effector pose and a binary contact signal. The
true state stays available for judging outcomes, the scripted expert and the logs.

Action space (DESIGN section 6), an 8-vector in the world frame::

    [dx, dy, dz, qx, qy, qz, qw, gripper]

``dx..dz`` moves the commanded end-effector position for this control step (metres,
clipped to ``TaskConfig.max_step_m``), ``q`` is the target end-effector orientation as a
quaternion, and ``gripper`` is in [-1, 1] (-1 open, +1 close).

The commanded position is a setpoint that the arm's operational-space impedance controller
follows, as with a teleoperation device: it moves by exactly ``dx`` each step, and the arm
trails it. The setpoint never leads the measured end effector by more than
``TaskConfig.max_lead_m``, which bounds the force the arm can build up when blocked.

Usage::

    from patchdata.tasks import make
    task = make("shape-insertion", obstacle=True)
    obs = task.reset(trial=3, seed=0)
    obs = task.step(task.hold_action())
    print(task.outcome())
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata import rotations, speed
from patchdata._runtime import import_robosuite
from patchdata.geometry import Pose, clip_norm, quat_xyzw
from patchdata.perception import CLOSE_PREFIX, CloseRangeTagEstimator, ContactSensor, TagPoseEstimator
from patchdata.rendering import CameraRig
from patchdata.spaces import ACTION_NAMES, CAMERA_SOURCES, CAMERAS, STATE_NAMES  # noqa: F401  (re-exported)
from patchdata.tasks.config import TaskConfig
from patchdata.tasks.outcome import Outcome
from patchdata.tasks.substeps import SubstepLoop

TABLE_TOP_Z = 0.8
"""Height of the table surface, world frame; every task builds the same table."""
TABLE_HALF_SIZE = (0.4, 0.5, 0.025)
"""Half size of the table (robosuite's ``TableArena`` takes the full size)."""

DOWN_MATRIX = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Panda grip-site orientation pointing straight down with zero yaw: the fingers close
along world y (site x), the approach axis (site z) points down."""


def down_quat(yaw: float = 0.0) -> np.ndarray:
    """Grip-site orientation (x, y, z, w) pointing down, turned by ``yaw`` about world z."""
    return (Rotation.from_euler("z", yaw) * Rotation.from_matrix(DOWN_MATRIX)).as_quat()


def grip_yaw(quat: np.ndarray) -> float:
    """The yaw of a (roughly) downward grip-site orientation, inverse of :func:`down_quat`."""
    rel = Rotation.from_quat(quat) * Rotation.from_matrix(DOWN_MATRIX).inv()
    return float(rel.as_euler("ZYX")[0])


@dataclass(frozen=True)
class Observation:
    """What the robot perceives after a step."""

    eef_pos: np.ndarray
    eef_quat: np.ndarray
    gripper_width: float
    contact: bool
    force: np.ndarray
    joint_pos: np.ndarray
    objects: dict[str, Pose]
    commanded_pos: np.ndarray | None = None
    """The end-effector setpoint the arm's controller tracks (world frame): the robot's own
    command, which a learned controller may read like any proprioception."""

    def state_vector(self) -> np.ndarray:
        """The robot part of the state as a vector named by :data:`STATE_NAMES`."""
        return np.concatenate([self.eef_pos, self.eef_quat, [self.gripper_width, float(self.contact)]]).astype(np.float32)


class Task(abc.ABC):
    """Base class: a robosuite environment plus perception, cameras and outcome.

    Its id, trial count, planner, expert and outcome classifier live in its registry entry
    (:class:`patchdata.tasks.registry.TaskSpec`), stamped on it as :attr:`spec` by ``make()``.
    """

    def __init__(self, config: TaskConfig | None = None, spec=None) -> None:
        from patchdata.tasks.registry import spec_of_class

        self.spec = spec or spec_of_class(type(self))
        if self.spec is None:
            raise ValueError(f"{type(self).__name__} is not a registered task; register it (patchdata.tasks.register) and build it with make()")
        self.config = config or TaskConfig()
        self.env = self._make_env()
        self._substeps = SubstepLoop(self.env)
        self.sim = self.env.sim
        self._configure_physics()
        self.robot = self.env.robots[0]
        self.rng = np.random.default_rng(0)
        self.estimator = TagPoseEstimator(self.config.perception, (0, 0))
        self.close_estimator = CloseRangeTagEstimator(self.config.perception.close, (0, 0))
        self.steps = 0
        """Control steps since the last reset (the index of the next perception reading)."""
        self.contact_sensor = ContactSensor(self.config.perception.contact_threshold_n)
        self.cameras = CameraRig(
            self.sim.model._model,
            self.sim.data._data,
            {name: (self.config.camera_height, self.config.camera_width) for name in CAMERAS},
            sources=CAMERA_SOURCES,
            render_copy=self._render_copy(),
            antialiasing=self.config.antialiasing,
        )
        self._setpoint = np.zeros(3)
        self.trial_index: int | None = None
        self.seed: int | None = None
        self._force_site = self._find_force_site()

    def _render_copy(self):
        """The coarse render-only model the cameras draw (None: they draw the physics model)."""
        if self.config.render_mesh_cell_m <= 0:
            return None
        from patchdata.render_model import RenderCopy

        return RenderCopy(self.sim.model._model, self.sim.data._data, self.env.model.get_xml(), self.config.render_mesh_cell_m)

    def _env_kwargs(self) -> dict:
        """robosuite settings every task shares: Panda, absolute world-frame OSC, no
        robosuite cameras or renderer (see :mod:`patchdata.rendering`), no episode end."""
        robosuite = import_robosuite()
        return {
            "robots": "Panda",
            "controller_configs": robosuite_controller_config(robosuite),
            "initialization_noise": None,
            "has_renderer": False,
            "has_offscreen_renderer": False,
            "use_camera_obs": False,
            "control_freq": self.config.control_freq,
            "horizon": 10**9,
            "ignore_done": True,
            "hard_reset": False,
        }

    def _configure_physics(self) -> None:
        """Apply :class:`TaskConfig`'s grasp and contact settings to the MuJoCo model."""
        import mujoco

        model = self.sim.model._model
        model.opt.noslip_iterations = int(self.config.noslip_iterations)
        for i in range(model.nu):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) or ""
            if name.startswith("gripper0_") and "finger_joint" in name:
                model.actuator_gainprm[i][0] = self.config.gripper_kp
                model.actuator_biasprm[i][1] = -self.config.gripper_kp
                model.actuator_forcerange[i] = [-self.config.gripper_force_limit_n, self.config.gripper_force_limit_n]

    # -- to implement -------------------------------------------------------------------
    @abc.abstractmethod
    def _make_env(self):
        """Build the robosuite environment."""

    @abc.abstractmethod
    def _configure_trial(self, trial: int, rng: np.random.Generator) -> None:
        """Put the scene in the start state of ``trial`` (after the robosuite reset)."""

    @abc.abstractmethod
    def true_objects(self) -> dict[str, Pose]:
        """True poses of every object perception can see, keyed like ``"slot/circle"``."""

    @abc.abstractmethod
    def describe_trial(self, trial: int) -> str:
        """One line naming what ``trial`` is."""

    @abc.abstractmethod
    def target_key(self) -> str:
        """The perceived object the current trial's goal is defined on (e.g. ``"slot/circle"``):
        the frame learned models express poses in."""

    def held_object(self) -> tuple[str, float] | None:
        """The perceived object the robot carries to the target (e.g. ``("piece/circle", 0.0)``)
        and the turn that maps it onto itself (radians; 0 for any turn), or None."""
        return None

    def _after_step(self) -> None:
        """Hook for per-step bookkeeping (contact with an obstacle, for instance)."""

    @property
    def task_id(self) -> str:
        """The registered, versioned id."""
        return self.spec.id

    @property
    def n_trials(self) -> int:
        """Number of trials (from the registry)."""
        return self.spec.n_trials

    def outcome(self) -> Outcome:
        """Judge the current true state with the spec's outcome classifier."""
        return self.spec.judge(self)

    # -- episode ------------------------------------------------------------------------
    def reset(self, trial: int = 0, seed: int = 0) -> Observation:
        """Reset to the start of ``trial``; the same (trial, seed) gives the same state."""
        if not 0 <= trial < self.n_trials:
            raise IndexError(f"trial {trial} out of range: {self.task_id} has trials 0..{self.n_trials - 1}")
        self.trial_index = trial
        self.seed = seed
        self.rng = np.random.default_rng([seed, trial])
        self.estimator = TagPoseEstimator(self.config.perception, (seed, trial))
        self.close_estimator = CloseRangeTagEstimator(self.config.perception.close, (seed, trial))
        self.env.reset()
        self._configure_trial(trial, self.rng)
        self.sim.forward()
        for _ in range(self.config.settle_steps):
            self._raw_step(self._hold_raw())
        self.contact_sensor.calibrate(self.wrist_force_world())
        self._setpoint = self.eef_pose().position
        self.steps = 0
        self.estimator.new_episode(sorted(self.true_objects()))
        self._on_episode_start()
        return self.observe()

    def _on_episode_start(self) -> None:
        """Hook run once the scene has settled."""

    def step(self, action: np.ndarray) -> Observation:
        """Apply one action (see the module docstring) for one control period."""
        action = np.asarray(action, dtype=float)
        if action.shape != (len(ACTION_NAMES),):
            raise ValueError(f"action must have {len(ACTION_NAMES)} values {ACTION_NAMES}, got shape {action.shape}")
        delta = clip_norm(action[:3], self.config.max_step_m)
        measured = self.eef_pose().position
        target = self._setpoint + delta
        lead = target - measured
        if np.linalg.norm(lead) > self.config.max_lead_m:
            target = measured + lead * (self.config.max_lead_m / np.linalg.norm(lead))
        self._setpoint = target
        rotvec = rotations.rotvec(action[3:7])
        self._raw_step(np.concatenate([target, rotvec, [np.clip(action[7], -1.0, 1.0)]]))
        self.steps += 1
        return self.observe()

    def _raw_step(self, raw: np.ndarray) -> None:
        if speed.current().lean_substeps and self._substeps.applies():
            self._substeps.step(raw)
        else:
            self.env.step(raw)
        self._after_step()

    def _hold_raw(self) -> np.ndarray:
        pose = self.eef_pose()
        return np.concatenate([pose.position, rotations.rotvec(pose.quat), [-1.0]])

    def hold_action(self, gripper: float = -1.0) -> np.ndarray:
        """An action that keeps the commanded pose where it is."""
        return np.concatenate([np.zeros(3), self.eef_pose().quat, [gripper]])

    def commanded_position(self) -> np.ndarray:
        """The end-effector setpoint the controller is tracking (world frame)."""
        return self._setpoint.copy()

    # -- state --------------------------------------------------------------------------
    def eef_pose(self) -> Pose:
        """True end-effector (grip site) pose; the robot's own kinematics measure it exactly."""
        site = self.robot.eef_site_id["right"]
        pos = np.array(self.sim.data.site_xpos[site])
        quat = rotations.matrix_to_quat(np.array(self.sim.data.site_xmat[site]).reshape(3, 3))
        return Pose.of(pos, quat)

    def gripper_width(self) -> float:
        """Distance between the fingers, metres."""
        qpos = self.sim.data.qpos[self.robot._ref_gripper_joint_pos_indexes["right"]]
        return float(np.sum(np.abs(qpos)))

    def _find_force_site(self) -> int:
        sensor_name = self.robot.gripper["right"].important_sensors["force_ee"]
        sensor_id = self.sim.model.sensor_name2id(sensor_name)
        return int(self.sim.model._model.sensor_objid[sensor_id])

    def wrist_force_world(self) -> np.ndarray:
        """Force measured at the wrist sensor, rotated into the world frame."""
        sensor_name = self.robot.gripper["right"].important_sensors["force_ee"]
        local = np.array(self.robot.get_sensor_measurement(sensor_name))
        rot = np.array(self.sim.data.site_xmat[self._force_site]).reshape(3, 3)
        return rot @ local

    def close_range_keys(self) -> tuple[str, ...]:
        """Objects whose tags the hand camera reads at close range (``"close/<key>"`` in the
        observation once seen; the held object's own tag is never hidden by the hand); none by default."""
        return ()

    def hand_camera(self) -> tuple[np.ndarray, np.ndarray]:
        """Position and optical axis (unit, world frame) of the hand camera, from the arm's kinematics."""
        cam = self.sim.model.camera_name2id(CAMERA_SOURCES.get("wrist", "wrist"))
        rot = np.array(self.sim.data.cam_xmat[cam]).reshape(3, 3)
        return np.array(self.sim.data.cam_xpos[cam]), -rot[:, 2]

    def perceived_objects(self) -> dict[str, Pose]:
        """Perceived pose of every object (systematic episode error plus the jitter of this step),
        and the hand camera's close-range readings (:meth:`close_range_keys`)."""
        true = self.true_objects()
        objects = {key: self.estimator.estimate(key, pose, self.steps) for key, pose in true.items()}
        keys = [k for k in self.close_range_keys() if k in true]
        if keys:
            camera_pos, axis = self.hand_camera()
            hand_xy = self.eef_pose().position[:2]
            held = self.held_object()
            for key in keys:
                occluder = None if held is not None and key == held[0] else hand_xy
                close = self.close_estimator.estimate(key, true[key], camera_pos, axis, occluder)
                if close is not None:
                    objects[CLOSE_PREFIX + key] = close
        return objects

    def observe(self) -> Observation:
        """The current observation."""
        pose = self.eef_pose()
        force = self.wrist_force_world()
        return Observation(
            eef_pos=pose.position,
            eef_quat=np.array(pose.quat),
            gripper_width=self.gripper_width(),
            contact=self.contact_sensor.in_contact(force),
            force=self.contact_sensor.external_force(force),
            joint_pos=np.array(self.sim.data.qpos[self.robot._ref_joint_pos_indexes]),
            objects=self.perceived_objects(),
            commanded_pos=self._setpoint.copy(),
        )

    def body_pose(self, body: str) -> Pose:
        """True pose of a MuJoCo body by name."""
        bid = self.sim.model.body_name2id(body)
        return Pose.of(np.array(self.sim.data.body_xpos[bid]), quat_xyzw(np.array(self.sim.data.body_xquat[bid])))

    def simulator_state(self) -> np.ndarray:
        """The flattened MuJoCo state (time, qpos, qvel) for exact replay."""
        return np.array(self.sim.get_state().flatten())

    # -- images -------------------------------------------------------------------------
    def render(self, camera: str) -> np.ndarray:
        """An upright RGB image from ``camera`` (one of :data:`CAMERAS`)."""
        return self.cameras.render(camera)

    def close(self) -> None:
        """Release the renderer and the simulator."""
        self.cameras.close()
        self.env.close()


def robosuite_controller_config(robosuite) -> dict:
    """Panda's BASIC composite controller with the arm taking absolute world-frame poses."""
    config = robosuite.load_composite_controller_config(robot="Panda")
    arm = config["body_parts"]["right"]
    arm["input_type"] = "absolute"
    arm["input_ref_frame"] = "world"
    return config


def table_arena(env, cameras: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray, float]]):
    """The shared table with the robot placed at its edge and the task's cameras.

    ``cameras`` maps a camera name to (position, target, image-up vector, vertical field of
    view in degrees). Call from a robosuite environment's ``_load_model``.
    """
    from robosuite.models.arenas import TableArena

    full = tuple(2 * v for v in TABLE_HALF_SIZE)
    robot = env.robots[0].robot_model
    robot.set_base_xpos(robot.base_xpos_offset["table"](full[0]))
    arena = TableArena(table_full_size=full, table_offset=np.array((0.0, 0.0, TABLE_TOP_Z)), has_legs=False)
    arena.set_origin([0, 0, 0])
    for name, (pos, target, up, fovy) in cameras.items():
        arena.set_camera(name, pos, look_at_quat(pos, target, up), {"fovy": str(fovy)})
    return arena


def look_at_quat(pos: np.ndarray, target: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> np.ndarray:
    """MuJoCo (w, x, y, z) quaternion of a camera at ``pos`` looking at ``target``."""
    forward = np.asarray(target, float) - np.asarray(pos, float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-6:
        right = np.cross(forward, np.array([1.0, 0.0, 0.0]))
    right /= np.linalg.norm(right)
    cam_up = np.cross(right, forward)
    mat = np.stack([right, cam_up, -forward], axis=1)
    x, y, z, w = Rotation.from_matrix(mat).as_quat()
    return np.array([w, x, y, z])
