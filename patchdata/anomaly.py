"""Model-failure detection on plan transitions (paper section IV-C, DESIGN section 5).

After each plan waypoint the observed state is compared with the state the planner's model
expected. The transition model is Gaussian around the expected state with a standard
deviation that grows with the length of the move::

    s_{t+1} ~ N(expected s_{t+1}, k_0 |expected s_{t+1} - s_t|)

separately for position (Euclidean distance, metres) and rotation (quaternion distance
1 - |<q1, q2>|), each sigma with a floor. ``s_t`` is the state observed before the action.
A transition is *unexpected* when the observed position or rotation lies outside the
confidence region, or when the binary contact differs from the predicted one (unexpected
contact, or expected contact missing).

Confidence region: the error, a distance, is compared with ``z * sigma``. With the paper's
p = 0.98 (two-sided, ``z = Phi^-1((1 + p) / 2)``) that is 2.33 sigma; the authors' robot
code used 1.96 sigma, which is p = 0.95. Both are exposed: ``p`` sets the bound unless ``z``
is given; :meth:`TransitionModel.authors` is the authors' setting (k_0 = 0.35, floors 5 mm
and 0.01, 1.96 sigma).

Usage::

    from patchdata.anomaly import AnomalyDetector, RobotState, TransitionModel
    detector = AnomalyDetector(TransitionModel())
    t = detector.label(RobotState.of(obs0), expected=RobotState(pos, quat, False), observed=RobotState.of(obs1))
    t.label, t.reason            # 'unexpected', 'position'
    fitted = fit_k0(transitions) # a TransitionModel with k_0 fitted to recorded transitions
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, replace

import numpy as np
from scipy.stats import norm

from patchdata.geometry import quat_distance
from patchdata.config import DictConfig

EXPECTED = "expected"
UNEXPECTED = "unexpected"


@dataclass(frozen=True)
class TransitionModel(DictConfig):
    """The planner's transition model and the detector's thresholds."""

    k0_pos: float = 0.35
    k0_rot: float = 0.35
    sigma_floor_pos_m: float = 0.005
    sigma_floor_rot: float = 0.01
    """Floor on the rotation sigma, in quaternion distance (1 - |<q1, q2>|)."""
    p: float = 0.98
    z: float | None = None
    """Bound in sigmas; when None it follows from ``p`` (two-sided: 2.33 for p = 0.98)."""
    check_contact: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.p < 1.0:
            raise ValueError(f"p must lie in (0, 1), got {self.p}")
        if self.z is not None and self.z <= 0:
            raise ValueError(f"z must be positive, got {self.z}")
        for name in ("k0_pos", "k0_rot", "sigma_floor_pos_m", "sigma_floor_rot"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be non-negative, got {getattr(self, name)}")

    @classmethod
    def authors(cls) -> "TransitionModel":
        """The authors' robot setting: k_0 = 0.35, floors 5 mm and 0.01, a 1.96 sigma bound."""
        return cls(z=1.96)

    @property
    def bound_z(self) -> float:
        """The bound in sigmas actually used."""
        return float(self.z) if self.z is not None else float(norm.ppf(0.5 + self.p / 2.0))

    def sigmas(self, start: "RobotState", expected: "RobotState") -> tuple[float, float]:
        """(sigma_pos, sigma_rot) of the transition from ``start`` to ``expected``."""
        move = float(np.linalg.norm(expected.pos - start.pos))
        turn = quat_distance(expected.quat, start.quat)
        return max(self.k0_pos * move, self.sigma_floor_pos_m), max(self.k0_rot * turn, self.sigma_floor_rot)

    def to_dict(self) -> dict:
        """JSON-ready form (with the bound in sigmas it implies)."""
        return {**asdict(self), "bound_z": round(self.bound_z, 4)}


@dataclass(frozen=True)
class RobotState:
    """The state the detector sees: grip-site position, orientation (x, y, z, w), contact."""

    pos: np.ndarray
    quat: np.ndarray
    contact: bool = False

    @classmethod
    def of(cls, obs) -> "RobotState":
        """From a task :class:`~patchdata.tasks.base.Observation`."""
        return cls(np.array(obs.eef_pos, dtype=float), np.array(obs.eef_quat, dtype=float), bool(obs.contact))

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {"pos": [round(float(v), 6) for v in self.pos], "quat": [round(float(v), 6) for v in self.quat], "contact": bool(self.contact)}

    @classmethod
    def from_dict(cls, data: dict) -> "RobotState":
        """Inverse of :meth:`to_dict`."""
        return cls(np.array(data["pos"], dtype=float), np.array(data["quat"], dtype=float), bool(data.get("contact", False)))


@dataclass(frozen=True)
class Transition:
    """One labelled transition with everything the label was computed from."""

    index: int
    phase: str
    start: RobotState
    action: np.ndarray
    expected: RobotState
    observed: RobotState
    error_pos_m: float
    error_rot: float
    sigma_pos_m: float
    sigma_rot: float
    bound_z: float
    label: str
    reason: str
    """``ok`` or the failed tests joined by ``+``: position, rotation, unexpected_contact,
    missing_contact."""
    extra: dict = field(default_factory=dict)

    @property
    def unexpected(self) -> bool:
        """Whether the transition is labelled unexpected."""
        return self.label == UNEXPECTED

    @property
    def move_m(self) -> float:
        """Length of the expected move |expected - start| (position)."""
        return float(np.linalg.norm(self.expected.pos - self.start.pos))

    @property
    def turn(self) -> float:
        """Quaternion distance of the expected rotation."""
        return quat_distance(self.expected.quat, self.start.quat)

    def to_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "index": self.index,
            "phase": self.phase,
            "start": self.start.to_dict(),
            "action": [round(float(v), 6) for v in self.action],
            "expected": self.expected.to_dict(),
            "observed": self.observed.to_dict(),
            "error_pos_m": round(self.error_pos_m, 6),
            "error_rot": round(self.error_rot, 6),
            "sigma_pos_m": round(self.sigma_pos_m, 6),
            "sigma_rot": round(self.sigma_rot, 6),
            "bound_z": round(self.bound_z, 4),
            "label": self.label,
            "reason": self.reason,
            **({"extra": self.extra} if self.extra else {}),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "Transition":
        """Inverse of :meth:`to_dict` (as stored in MCAP ``/transition`` messages)."""
        return cls(
            int(data["index"]),
            str(data["phase"]),
            RobotState.from_dict(data["start"]),
            np.array(data["action"], dtype=float),
            RobotState.from_dict(data["expected"]),
            RobotState.from_dict(data["observed"]),
            float(data["error_pos_m"]),
            float(data["error_rot"]),
            float(data["sigma_pos_m"]),
            float(data["sigma_rot"]),
            float(data["bound_z"]),
            str(data["label"]),
            str(data["reason"]),
            dict(data.get("extra", {})),
        )


class AnomalyDetector:
    """Labels transitions expected or unexpected under a :class:`TransitionModel`."""

    def __init__(self, model: TransitionModel | None = None) -> None:
        self.model = model or TransitionModel()

    def label(
        self,
        start: RobotState,
        expected: RobotState,
        observed: RobotState,
        action: np.ndarray | None = None,
        index: int = 0,
        phase: str = "",
    ) -> Transition:
        """Label the transition from ``start`` that was expected to reach ``expected``."""
        m = self.model
        sigma_pos, sigma_rot = m.sigmas(start, expected)
        err_pos = float(np.linalg.norm(observed.pos - expected.pos))
        err_rot = quat_distance(observed.quat, expected.quat)
        z = m.bound_z
        reasons = []
        if err_pos > z * sigma_pos:
            reasons.append("position")
        if err_rot > z * sigma_rot:
            reasons.append("rotation")
        if m.check_contact and observed.contact and not expected.contact:
            reasons.append("unexpected_contact")
        if m.check_contact and expected.contact and not observed.contact:
            reasons.append("missing_contact")
        action = np.zeros(8) if action is None else np.asarray(action, dtype=float)
        return Transition(
            index,
            phase,
            start,
            action,
            expected,
            observed,
            err_pos,
            err_rot,
            sigma_pos,
            sigma_rot,
            z,
            UNEXPECTED if reasons else EXPECTED,
            "+".join(reasons) or "ok",
        )


def fit_k0(transitions: Iterable[Transition], model: TransitionModel | None = None, min_move_m: float = 0.01, min_turn: float = 1e-3) -> TransitionModel:
    """``model`` with k_0 fitted to recorded transitions (maximum likelihood).

    Under the model the error e of a move of length d is N(0, (k_0 d)^2), so the maximum
    likelihood estimate is k_0 = sqrt(mean((e / d)^2)). Only moves long enough for the
    proportional term to matter (``min_move_m``, ``min_turn``) enter the fit; a component
    with no such move keeps the model's value. Fit on transitions known to be nominal
    (free-space motion, or those labelled expected).
    """
    base = model or TransitionModel()
    items = list(transitions)
    pos = [(t.error_pos_m / t.move_m) ** 2 for t in items if t.move_m >= min_move_m]
    rot = [(t.error_rot / t.turn) ** 2 for t in items if t.turn >= min_turn]
    k0_pos = math.sqrt(float(np.mean(pos))) if pos else base.k0_pos
    k0_rot = math.sqrt(float(np.mean(rot))) if rot else base.k0_rot
    return replace(base, k0_pos=k0_pos, k0_rot=k0_rot)
