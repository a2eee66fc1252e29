"""robosuite's control step with fewer Python layers, computing the very same numbers.

One task action is ``control_freq`` times a second; robosuite runs it as 25 MuJoCo substeps,
and on every substep its arm controller (operational-space control, OSC) recomputes the
torques through several layers: the composite controller's base pose (twice), the action
limits (three times), eight Jacobian evaluations where two give every number it uses, a name
lookup per site access, and the observables robosuite updates for observations patchdata never
reads. :class:`SubstepLoop` runs the same ``MujocoEnv.step``: the first substep of an action
is robosuite's own ``robot.control(..., policy_step=True)`` (the goal and every bookkeeping
buffer), the other substeps call :func:`control_substep`, which performs robosuite's
arithmetic on the same arrays in the same order -- so the physics, every controller attribute
and the environment's counters come out bit for bit the same (tests/patchdata/tasks/
test_substeps.py). What it skips has no effect on the simulation: robosuite's observables
(never read) and repeated evaluations of the same values.

It applies to a single fixed-base arm with robosuite's OSC (absolute, world frame, no
interpolators) and a simple gripper controller under ``lite_physics``; an arm controller
replaced at run time (:class:`patchdata.tasks.impedance.ImpedanceSwitch`) is called as
installed. For anything else :meth:`SubstepLoop.applies` is false and the task uses
``env.step``. :data:`patchdata.speed.SpeedSettings.lean_substeps` switches it off.

Usage::

    loop = SubstepLoop(task.env)
    if loop.applies():
        loop.step(raw_action)          # instead of task.env.step(raw_action)
"""

from __future__ import annotations

import numpy as np


class _Arm:
    """Per-controller constants: site ids and the actuator index and limits."""

    def __init__(self, robot, part: str, controller) -> None:
        model = robot.sim.model
        self.controller = controller
        self.site = model.site_name2id(controller.ref_name) if getattr(controller, "ref_name", None) else -1
        center = f"{controller.naming_prefix}{controller.part_name}_center"
        self.center = model.site_name2id(center) if part in robot.arms else -1
        actuators = robot._ref_actuators_indexes_dict[part]
        self.actuators = actuators
        self.low = model.actuator_ctrlrange[actuators, 0]
        self.high = model.actuator_ctrlrange[actuators, 1]
        # integer arrays select what robosuite's index lists select, with less overhead
        self.qpos_index = np.asarray(controller.qpos_index)
        self.qvel_index = np.asarray(controller.qvel_index)
        self.gripper_scaling: tuple[np.ndarray, np.ndarray] | None = None


def _plain(controller, cls) -> bool:
    """Whether ``controller`` runs ``cls``'s own ``run_controller`` (not one installed on it)."""
    return type(controller) is cls and "run_controller" not in vars(controller)


def _osc_torques(arm: _Arm, m, d) -> np.ndarray:
    """robosuite's ``OperationalSpaceController.run_controller`` (world frame, no interpolators)."""
    import mujoco
    from robosuite.utils.control_utils import nullspace_torques, opspace_matrices, orientation_error

    c = arm.controller
    nv = m.nv
    if c.new_update:  # Controller.update with lite_physics: the reference site, joints, mass matrix
        jacp, jacr = np.zeros((3, nv)), np.zeros((3, nv))
        mujoco.mj_jacSite(m, d, jacp, jacr, arm.site)
        c.ref_pos[:] = d.site_xpos[arm.site]
        c.ref_ori_mat[:, :] = d.site_xmat[arm.site].reshape([3, 3])
        c.ref_pos_vel[:] = np.dot(jacp, d.qvel)
        c.ref_ori_vel[:] = np.dot(jacr, d.qvel)
        c.J_pos[:, :] = jacp[:, arm.qvel_index]
        c.J_ori[:, :] = jacr[:, arm.qvel_index]
        c.J_full[:3] = c.J_pos
        c.J_full[3:] = c.J_ori
        c.joint_pos = d.qpos[arm.qpos_index]
        c.joint_vel = d.qvel[arm.qvel_index]
        mass_matrix = np.ndarray(shape=(nv, nv), dtype=np.float64, order="C")
        mujoco.mj_fullM(m, mass_matrix, d.qM)
        c.mass_matrix = mass_matrix[arm.qvel_index, :][:, arm.qvel_index]  # F-ordered, as robosuite's
        c.new_update = False
    ori_error = orientation_error(c.goal_ori, c.ref_ori_mat)
    position_error = c.goal_pos - c.ref_pos
    jacp, jacr = np.zeros((3, nv)), np.zeros((3, nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, arm.center)
    vel_pos_error = -(c.ref_pos_vel - np.dot(jacp, d.qvel))
    desired_force = np.multiply(np.array(position_error), np.array(c.kp[0:3])) + np.multiply(vel_pos_error, c.kd[0:3])
    vel_ori_error = -(c.ref_ori_vel - np.dot(jacr, d.qvel))
    desired_torque = np.multiply(np.array(ori_error), np.array(c.kp[3:6])) + np.multiply(vel_ori_error, c.kd[3:6])
    lambda_full, lambda_pos, lambda_ori, nullspace_matrix = opspace_matrices(c.mass_matrix, c.J_full, c.J_pos, c.J_ori)
    if c.uncoupling:
        wrench = np.concatenate([np.dot(lambda_pos, desired_force), np.dot(lambda_ori, desired_torque)])
    else:
        wrench = np.dot(lambda_full, np.concatenate([desired_force, desired_torque]))
    c.torques = np.dot(c.J_full.T, wrench) + d.qfrc_bias[arm.qvel_index]
    c.torques += nullspace_torques(c.mass_matrix, nullspace_matrix, c.initial_joint, c.joint_pos, c.joint_vel)
    c.new_update = True
    return c.torques


def _gripper_velocities(arm: _Arm, d) -> np.ndarray:
    """robosuite's ``SimpleGripController.run_controller`` once its goal is set (no interpolator)."""
    g = arm.controller
    if g.new_update:
        g.joint_pos = d.qpos[arm.qpos_index]
        g.joint_vel = d.qvel[arm.qvel_index]
        g.new_update = False
    desired_qvel = np.array(g.goal_qvel)
    g.vels = desired_qvel
    if g.use_action_scaling:
        if arm.gripper_scaling is None:  # constant: robosuite computes it from the actuator range every call
            ctrl_range = np.stack([g.actuator_min, g.actuator_max], axis=-1)
            arm.gripper_scaling = (0.5 * (ctrl_range[:, 1] + ctrl_range[:, 0]), 0.5 * (ctrl_range[:, 1] - ctrl_range[:, 0]))
        bias, weight = arm.gripper_scaling
        g.vels = bias + weight * desired_qvel
    g.new_update = True
    return g.vels


def control_substep(loop: "SubstepLoop") -> None:
    """One substep of ``FixedBaseRobot.control(action, policy_step=False)``."""
    robot = loop.robot
    m, d = loop.model, loop.data
    composite = robot.composite_controller
    for part in robot.arms:  # CompositeController.update_state
        site = loop.parts[part].center
        composite.part_controllers[part].update_origin(np.array(d.site_xpos[site]), np.array(d.site_xmat[site].reshape([3, 3])))
    applied = composite._applied_action_dict
    applied.clear()
    for part, arm in loop.parts.items():
        c = arm.controller
        if loop.kinds[part] == "osc":
            out = _osc_torques(arm, m, d)
        elif loop.kinds[part] == "gripper" and c.goal_qvel is not None and c.interpolator is None:
            out = _gripper_velocities(arm, d)
        else:
            out = c.run_controller()
        applied[part] = out
    for part, out in applied.items():
        arm = loop.parts[part]
        d.ctrl[arm.actuators] = np.clip(out, arm.low, arm.high)


def policy_substep(loop: "SubstepLoop", action: np.ndarray) -> None:
    """The first substep of an action: robosuite's own ``robot.control`` with ``policy_step``."""
    loop.robot.control(action, policy_step=True)


class SubstepLoop:
    """``MujocoEnv.step`` for one fixed-base arm, computing the same numbers (module docstring)."""

    def __init__(self, env) -> None:
        self.env = env
        self._bound: int | None = None

    def _bind(self) -> bool:
        """(Re)read the controllers, which robosuite rebuilds on reset; whether the loop applies."""
        from robosuite.controllers.parts.arm.osc import OperationalSpaceController
        from robosuite.controllers.parts.gripper.simple_grip import SimpleGripController
        from robosuite.robots.fixed_base_robot import FixedBaseRobot

        env = self.env
        self.robot = robot = env.robots[0]
        composite = robot.composite_controller
        key = (
            id(composite),
            *(id(c) for c in composite.part_controllers.values()),
            *(id(vars(c).get("run_controller")) for c in composite.part_controllers.values()),
        )
        if key == self._bound:
            return self._applies
        self._bound = key
        self.model, self.data = env.sim.model._model, env.sim.data._data
        self.parts, self.kinds = {}, {}
        ok = len(env.robots) == 1 and type(robot) is FixedBaseRobot and env.lite_physics and env.viewer is None
        for part, controller in composite.part_controllers.items():
            if not robot._enabled_parts.get(part, False):
                continue
            if isinstance(controller, OperationalSpaceController):
                ok &= part in robot.arms and controller.ref_name is not None and getattr(controller, "num_ref_sites", 1) == 1
                if _plain(controller, OperationalSpaceController):
                    ok &= controller.interpolator_pos is None and controller.interpolator_ori is None
                    ok &= controller.input_ref_frame == "world" and controller.lite_physics
                    self.kinds[part] = "osc"
                else:
                    self.kinds[part] = "installed"
            elif _plain(controller, SimpleGripController):
                self.kinds[part] = "gripper"
            else:
                ok = False
            self.parts[part] = _Arm(robot, part, controller)
        self._applies = bool(ok and self.parts)
        return self._applies

    def applies(self) -> bool:
        """Whether the environment is one this loop reproduces exactly."""
        return self._bind()

    def step(self, action: np.ndarray) -> None:
        """``env.step(action)``, skipping the observables (nobody reads them)."""
        import mujoco

        env = self.env
        if not self._bind():
            env.step(action)
            return
        if env.done:
            raise ValueError("executing action in terminated episode")
        env.timestep += 1
        m, d = self.model, self.data
        for i in range(int(env.control_timestep / env.model_timestep)):
            mujoco.mj_step1(m, d)
            if i == 0:
                policy_substep(self, action)
            else:
                control_substep(self)
            mujoco.mj_step2(m, d)
        env.cur_time += env.control_timestep
        env._post_action(action)
