"""Simulated perception: the only view of the world the planner and controllers get.

Two sensors, after the paper's robot (section V-A):

* :class:`TagPoseEstimator` -- AprilTag-like pose estimates of pieces, slots, obstacle and
  door handle. Each object gets a systematic error drawn once per episode (tag detection
  and camera calibration errors do not average out between frames) plus a small
  independent jitter on every reading. The defaults give about 1 cm of horizontal error on
  a slot, as the paper reports for its holes. Both are deterministic functions of the
  episode's seed: the systematic errors come from their own random stream, and the jitter
  of reading ``k`` (the control step it is taken at) of object ``key`` comes from a stream
  keyed by ``(key, k)``. Reading twice at the same step gives the same estimate, and no
  caller's extra readings change another caller's -- so every controller and every
  condition sees the same perception for the same ``(trial, seed)``.
* :class:`ContactSensor` -- binary contact from the end-effector force, compensated for the
  hand's own weight and thresholded above what free-space acceleration produces (the
  authors used 4.5 N).

Usage::

    est = TagPoseEstimator(PerceptionConfig(), seed=(0, 3))
    est.new_episode(["slot/circle", "piece/circle"])
    perceived = est.estimate("slot/circle", true_pose, reading=0)
"""

from __future__ import annotations

import math
import zlib
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata.geometry import Pose
from patchdata.config import DictConfig


@dataclass(frozen=True)
class ErrorModel(DictConfig):
    """Error of one class of tag: Gaussian per axis, standard deviations."""

    xy_std_m: float
    z_std_m: float
    yaw_std_deg: float

    @property
    def horizontal_rms_m(self) -> float:
        """Root-mean-square horizontal position error, sqrt(2) * xy_std_m."""
        return math.sqrt(2.0) * self.xy_std_m


@dataclass(frozen=True)
class CloseRangeConfig(DictConfig):
    """The wrist camera reading the target's tag at close range (:class:`CloseRangeTagEstimator`).

    A tag's pose error grows with the camera's distance: the overhead camera's 7 mm per axis
    at about a metre is ``xy_std_per_m``; the same detector on the hand's camera 10-15 cm from
    the tag is about ten times better. A real Panda carries such a camera on its hand (e.g. an
    Intel RealSense D405 on the flange).
    """

    enabled: bool = True
    xy_std_per_m: float = 0.007
    """Horizontal error per axis per metre of camera-to-tag distance."""
    z_std_per_m: float = 0.002
    yaw_std_deg: float = 1.0
    min_std_m: float = 0.0003
    max_range_m: float = 0.25
    """Farther than this the wrist camera does not resolve the tag."""
    half_fov_deg: float = 35.0
    """The tag must lie within this angle of the camera's optical axis: the hand camera's field
    of view is 75 degrees (37.5 either side), less the tag's own extent."""
    occluded_radius_m: float = 0.03
    """The held piece hides a tag less than this far (horizontally) from the hand."""


@dataclass(frozen=True)
class PerceptionConfig(DictConfig):
    """Error statistics of the simulated perception (all standard deviations).

    ``slot`` defaults to 7 mm per horizontal axis: 1.0 cm RMS horizontal error, the
    paper's "about 1 cm" on the hole.
    """

    slot: ErrorModel = ErrorModel(0.007, 0.002, 2.0)
    piece: ErrorModel = ErrorModel(0.003, 0.002, 3.0)
    obstacle: ErrorModel = ErrorModel(0.005, 0.002, 3.0)
    handle: ErrorModel = ErrorModel(0.005, 0.003, 2.0)
    jitter_std_m: float = 0.0005
    """Independent noise added to every reading, on each axis."""
    contact_threshold_n: float = 4.5
    """Force above which the end effector is in contact (the authors' robot used 4.5 N)."""
    close: CloseRangeConfig = CloseRangeConfig()
    """The wrist camera's close-range reading of the target's tag."""

    def model_for(self, key: str) -> ErrorModel:
        """Error model of an object key such as ``"slot/circle"`` (class before the slash)."""
        kind = key.split("/", 1)[0]
        if not hasattr(self, kind):
            raise KeyError(f"no perception error model for object kind {kind!r}")
        return getattr(self, kind)

    @classmethod
    def exact(cls) -> "PerceptionConfig":
        """A perception without any error (the true state, for comparisons)."""
        zero = ErrorModel(0.0, 0.0, 0.0)
        close = CloseRangeConfig(xy_std_per_m=0.0, z_std_per_m=0.0, yaw_std_deg=0.0, min_std_m=0.0)
        return cls(slot=zero, piece=zero, obstacle=zero, handle=zero, jitter_std_m=0.0, close=close)


BIAS_STREAM = 1
JITTER_STREAM = 2
CLOSE_STREAM = 3
JITTER_BLOCK = 512
"""Readings per jitter block: one random generator draws the jitter of this many steps."""


class TagPoseEstimator:
    """Noisy pose estimates, with one systematic error per object and episode.

    ``seed`` is the episode's entropy (e.g. ``(seed, trial)``); see the module docstring.
    """

    def __init__(self, config: PerceptionConfig, seed: tuple[int, ...] | int = 0) -> None:
        self.config = config
        self.seed = tuple(seed) if isinstance(seed, (tuple, list)) else (int(seed),)
        self._bias: dict[str, tuple[np.ndarray, float]] = {}
        self._bias_rng = np.random.default_rng([*self.seed, BIAS_STREAM])
        self._jitter: dict[tuple[str, int], np.ndarray] = {}

    def new_episode(self, keys: list[str]) -> None:
        """Draw the systematic error of every object for a new episode (in ``keys`` order)."""
        self._bias = {}
        self._jitter = {}
        self._bias_rng = np.random.default_rng([*self.seed, BIAS_STREAM])
        for key in keys:
            self._bias[key] = self._draw(self.config.model_for(key))

    def _draw(self, model: ErrorModel) -> tuple[np.ndarray, float]:
        offset = self._bias_rng.normal(0.0, 1.0, 3) * np.array([model.xy_std_m, model.xy_std_m, model.z_std_m])
        yaw = math.radians(model.yaw_std_deg) * float(self._bias_rng.normal())
        return offset, yaw

    def bias(self, key: str) -> tuple[np.ndarray, float]:
        """The systematic (position offset, yaw offset) of an object this episode."""
        if key not in self._bias:
            self._bias[key] = self._draw(self.config.model_for(key))
        offset, yaw = self._bias[key]
        return offset.copy(), yaw

    def jitter(self, key: str, reading: int) -> np.ndarray:
        """The independent noise of reading ``reading`` of object ``key`` (metres, per axis)."""
        if self.config.jitter_std_m <= 0:
            return np.zeros(3)
        block, offset = divmod(int(reading), JITTER_BLOCK)
        cached = self._jitter.get((key, block))
        if cached is None:
            rng = np.random.default_rng([*self.seed, JITTER_STREAM, zlib.crc32(key.encode()), block])
            cached = rng.normal(0.0, self.config.jitter_std_m, (JITTER_BLOCK, 3))
            self._jitter = {k: v for k, v in self._jitter.items() if k[0] != key}
            self._jitter[(key, block)] = cached
        return cached[offset].copy()

    def estimate(self, key: str, true_pose: Pose, reading: int = 0) -> Pose:
        """A perceived pose of object ``key`` whose true pose is ``true_pose``, at ``reading``."""
        offset, yaw = self.bias(key)
        pos = true_pose.position + offset + self.jitter(key, reading)
        rot = Rotation.from_euler("z", yaw) * true_pose.rotation
        return Pose.of(pos, rot.as_quat())


CLOSE_PREFIX = "close/"
"""Observation key prefix of a close-range reading: ``"close/slot/circle"``."""


class CloseRangeTagEstimator:
    """The hand camera's reading of a tag, with an error proportional to its distance.

    The error's direction is drawn once per episode and object (a calibration error of the hand
    camera does not average out); its size is ``xy_std_per_m`` times the current distance, at
    least ``min_std_m``. A reading is taken only while the tag is within range and field of view
    and not under the held piece; the estimator keeps the last one (the slot does not move), so
    the key stays in the observation once the tag has been seen.
    """

    def __init__(self, config: CloseRangeConfig, seed: tuple[int, ...] | int = 0) -> None:
        self.config = config
        self.seed = tuple(seed) if isinstance(seed, (tuple, list)) else (int(seed),)
        self._unit: dict[str, tuple[np.ndarray, float]] = {}
        self._last: dict[str, Pose] = {}

    def new_episode(self) -> None:
        """Forget the last readings (a new episode's errors come from the seed)."""
        self._unit = {}
        self._last = {}

    def _unit_error(self, key: str) -> tuple[np.ndarray, float]:
        if key not in self._unit:
            rng = np.random.default_rng([*self.seed, CLOSE_STREAM, zlib.crc32(key.encode())])
            self._unit[key] = (rng.normal(0.0, 1.0, 3), float(rng.normal()))
        return self._unit[key]

    def visible(self, tag: np.ndarray, camera_pos: np.ndarray, camera_axis: np.ndarray, hand_xy: np.ndarray | None) -> bool:
        """Whether the camera at ``camera_pos`` looking along ``camera_axis`` reads the tag at
        ``tag``; ``hand_xy`` None: nothing the hand holds can hide it (the held piece's own tag)."""
        c = self.config
        ray = np.asarray(tag, dtype=float) - np.asarray(camera_pos, dtype=float)
        dist = float(np.linalg.norm(ray))
        if not c.enabled or dist > c.max_range_m or dist < 1e-6:
            return False
        angle = math.degrees(math.acos(float(np.clip(ray @ camera_axis / dist, -1.0, 1.0))))
        hidden = hand_xy is not None and float(np.linalg.norm(np.asarray(tag[:2]) - np.asarray(hand_xy))) < c.occluded_radius_m
        return angle <= c.half_fov_deg and not hidden

    def estimate(self, key: str, true_pose: Pose, camera_pos: np.ndarray, camera_axis: np.ndarray, hand_xy: np.ndarray | None) -> Pose | None:
        """A new reading of ``key`` if the camera sees its tag now, else the last one (None if never seen)."""
        if self.visible(true_pose.position, camera_pos, camera_axis, hand_xy):
            c = self.config
            dist = float(np.linalg.norm(true_pose.position - np.asarray(camera_pos)))
            unit, yaw_unit = self._unit_error(key)
            std = np.array([max(c.min_std_m, c.xy_std_per_m * dist)] * 2 + [max(c.min_std_m, c.z_std_per_m * dist)])
            if c.xy_std_per_m == 0 and c.z_std_per_m == 0:
                std = np.zeros(3)
            rot = Rotation.from_euler("z", math.radians(c.yaw_std_deg) * yaw_unit) * true_pose.rotation
            self._last[key] = Pose.of(true_pose.position + unit * std, rot.as_quat())
        return self._last.get(key)


class ContactSensor:
    """Binary contact from the wrist force sensor.

    The reading is rotated into the world frame and the hand's static load (measured
    with :meth:`calibrate` in free space) is subtracted, so that the remaining force is
    what the environment exerts on the hand.
    """

    def __init__(self, threshold_n: float) -> None:
        self.threshold_n = threshold_n
        self._baseline = np.zeros(3)

    def calibrate(self, force_world: np.ndarray) -> None:
        """Store the free-space force (hand weight) to subtract from later readings."""
        self._baseline = np.asarray(force_world, dtype=float).copy()

    def external_force(self, force_world: np.ndarray) -> np.ndarray:
        """Force exerted on the hand by the environment, world frame."""
        return np.asarray(force_world, dtype=float) - self._baseline

    def in_contact(self, force_world: np.ndarray) -> bool:
        """Whether the external force exceeds the threshold."""
        return bool(np.linalg.norm(self.external_force(force_world)) > self.threshold_n)
