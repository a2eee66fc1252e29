"""A Cartesian impedance law for the simulated Panda, as Franka's own controller renders it.

robosuite's operational-space controller (OSC) computes the wrench
``F = Lambda (kp e - kd v)``: its gains are accelerations, so the stiffness the hand shows
is ``Lambda kp`` and changes with the arm's operational-space inertia ``Lambda``. At the
door handle Lambda's translational eigenvalues are 8-33 kg, so robosuite's default
``kp = 150`` is a stiffness of 1,200-4,900 N/m; a real Franka pulling a door runs much
softer. Franka's ``cartesian_impedance_example_controller`` renders a plain spring-damper
at the end effector, ``tau = J^T (K e - D v) + coriolis`` (no inertia shaping), with a
stiffness ``K`` in N/m and N m/rad; this module does the same on robosuite's arm:

    tau = J_pos^T (K_t e_pos - D_t v) + J_ori^T (K_r e_ori - D_r w) + bias + nullspace

``bias`` is robosuite's gravity and Coriolis compensation and ``nullspace`` its posture
term, both as in its OSC. The damping is ``damping_ratio`` times critical for the arm's
actual inertia, ``D = 2 zeta sqrt(K) Lambda^(1/2)`` (Franka's example uses ``2 sqrt(K)``,
critical for a unit mass; see docs/tasks-door.md).

:class:`ImpedanceSwitch` installs the law on a robosuite arm controller and switches
between it and robosuite's own OSC at run time.

Usage::

    from patchdata.tasks.impedance import FRANKA_EXAMPLE, ImpedanceSwitch
    switch = ImpedanceSwitch(task.robot.part_controllers["right"], FRANKA_EXAMPLE)
    switch.active = True           # every later env.step runs the compliant law
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class CartesianImpedance:
    """Stiffness and damping of a Cartesian spring-damper at the grip site."""

    translational_stiffness: float
    """N/m, the same along every world axis."""
    rotational_stiffness: float
    """N m/rad, the same about every world axis."""
    damping_ratio: float = 1.0
    """Damping relative to critical for the arm's operational-space inertia."""

    def __post_init__(self) -> None:
        for name in ("translational_stiffness", "rotational_stiffness", "damping_ratio"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "CartesianImpedance":
        """Inverse of :meth:`to_dict`."""
        return cls(**data)


FRANKA_EXAMPLE = CartesianImpedance(200.0, 20.0)
"""The defaults of franka_ros' ``cartesian_impedance_example_controller``
(``franka_example_controllers/cfg/compliance_param.cfg``: translational stiffness 200 N/m
in 0-400, rotational 20 N m/rad in 0-100)."""
FRANKAPY_DEFAULT = CartesianImpedance(600.0, 50.0)
"""frankapy's default Cartesian impedances (``FrankaConstants.DEFAULT_TRANSLATIONAL_STIFFNESSES``
600 N/m, ``DEFAULT_ROTATIONAL_STIFFNESSES`` 50 N m/rad), the control library of the paper's
lab; a stiffer alternative for comparison."""


def _sqrt_psd(matrix: np.ndarray) -> np.ndarray:
    vals, vecs = np.linalg.eigh(matrix)
    return (vecs * np.sqrt(np.clip(vals, 0.0, None))) @ vecs.T


def impedance_torques(controller, impedance: CartesianImpedance) -> np.ndarray:
    """Joint torques of the Cartesian spring-damper towards ``controller``'s goal pose.

    ``controller`` is a robosuite ``OperationalSpaceController`` taking absolute world-frame
    goals; its state, goal, Jacobians and mass matrix are used as its own ``run_controller``
    uses them.
    """
    from robosuite.utils.control_utils import nullspace_torques, opspace_matrices, orientation_error

    c = controller
    c.update()
    _, lambda_pos, lambda_ori, nullspace = opspace_matrices(c.mass_matrix, c.J_full, c.J_pos, c.J_ori)
    e_pos = np.asarray(c.goal_pos) - c.ref_pos
    e_ori = orientation_error(np.asarray(c.goal_ori), c.ref_ori_mat)
    k_t, k_r, zeta = impedance.translational_stiffness, impedance.rotational_stiffness, impedance.damping_ratio
    d_pos = 2.0 * zeta * np.sqrt(k_t) * _sqrt_psd(lambda_pos)
    d_ori = 2.0 * zeta * np.sqrt(k_r) * _sqrt_psd(lambda_ori)
    force = k_t * e_pos - d_pos @ c.ref_pos_vel
    torque = k_r * e_ori - d_ori @ c.ref_ori_vel
    torques = c.J_pos.T @ force + c.J_ori.T @ torque + c.torque_compensation
    torques = torques + nullspace_torques(c.mass_matrix, nullspace, c.initial_joint, c.joint_pos, c.joint_vel)
    c.torques = torques
    c.new_update = True  # what robosuite's Controller.run_controller does after each call
    return torques


class ImpedanceSwitch:
    """Runs a robosuite arm controller either as robosuite's OSC or as a Cartesian impedance.

    The switch replaces the controller's ``run_controller`` with its own on that instance;
    with ``active`` False it calls the original, so behaviour is unchanged. robosuite builds
    new controllers on every ``env.reset()``: install a new switch after each reset.
    """

    def __init__(self, controller, impedance: CartesianImpedance | None) -> None:
        self.controller = controller
        self.impedance = impedance
        self.active = False
        self._osc_run = controller.run_controller
        controller.run_controller = self._run

    def _run(self) -> np.ndarray:
        if self.active and self.impedance is not None:
            return impedance_torques(self.controller, self.impedance)
        return self._osc_run()

    @property
    def compliant(self) -> bool:
        """Whether the impedance law is what runs now."""
        return self.active and self.impedance is not None
