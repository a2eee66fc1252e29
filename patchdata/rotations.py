"""scipy's single-rotation arithmetic without its per-call array-API layer: the same numbers, faster.

``scipy.spatial.transform.Rotation`` (scipy 1.18) spends most of a single-rotation call in its
array-API dispatch (``array_namespace``, ``xp_promote``, ``atleast_nd``) before its compiled
backend, ``_rotation_cy``, does the arithmetic. The planner and the executor call it hundreds of
thousands of times an episode. These functions call the same compiled routines in the same
order the public methods do, so every result is bit for bit the public API's
(tests/patchdata/test_rotations.py checks it on random inputs); where that backend is missing
(another scipy) or :data:`patchdata.speed.SpeedSettings.fast_rotations` is off, the public API
is used.

Usage::

    from patchdata.rotations import matrix_to_quat, relative_rotvec, angle_between
    quat = matrix_to_quat(mat)                 # Rotation.from_matrix(mat).as_quat()
    dr = relative_rotvec(target_q, current_q)  # (R(target) * R(current).inv()).as_rotvec()
    angle = angle_between(q1, q2)              # (R(q1).inv() * R(q2)).magnitude()
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from patchdata import speed

try:
    from scipy.spatial.transform import _rotation_cy as _cy
except ImportError:  # pragma: no cover - another scipy: the public API below
    _cy = None
_ROUTINES = ("from_quat", "from_matrix", "_from_matrix_orthogonal", "as_quat", "as_rotvec", "compose_quat", "inv", "magnitude")
if _cy is not None and not all(hasattr(_cy, name) for name in _ROUTINES):  # pragma: no cover
    _cy = None


def _normalized(quat) -> np.ndarray:
    """``Rotation.from_quat(quat)._quat``: a (1, 4) unit quaternion."""
    return _cy.from_quat(np.asarray(quat, dtype=np.float64).reshape(1, 4), normalize=True, copy=True, scalar_first=False)


def _clearly_a_rotation(m: np.ndarray) -> bool:
    """Orthogonal and right-handed with a wide margin: scipy's checks (a positive determinant,
    Gram matrix within 1e-12 of the identity) pass and it converts the matrix as it is."""
    (a, b, c), (d, e, f), (g, h, i) = m.tolist()
    off = abs(a * d + b * e + c * f) + abs(a * g + b * h + c * i) + abs(d * g + e * h + f * i)
    diag = abs(a * a + b * b + c * c - 1.0) + abs(d * d + e * e + f * f - 1.0) + abs(g * g + h * h + i * i - 1.0)
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    return off < 1e-13 and diag < 1e-7 and det > 0.5


def matrix_to_quat(matrix) -> np.ndarray:
    """``Rotation.from_matrix(matrix).as_quat()`` for one 3 x 3 matrix."""
    if _cy is None or not speed.current().fast_rotations:
        return Rotation.from_matrix(matrix).as_quat()
    m = np.asarray(matrix, dtype=np.float64)
    quat = _cy._from_matrix_orthogonal(m) if _clearly_a_rotation(m) else _cy.from_matrix(m, assume_valid=False)
    return _cy.as_quat(quat.reshape(1, 4), canonical=False, scalar_first=False)[0]


def relative_rotvec(target, current) -> np.ndarray:
    """``(Rotation.from_quat(target) * Rotation.from_quat(current).inv()).as_rotvec()``."""
    if _cy is None or not speed.current().fast_rotations:
        return (Rotation.from_quat(target) * Rotation.from_quat(current).inv()).as_rotvec()
    composed = _cy.compose_quat(_normalized(target), _cy.inv(_normalized(current)))
    return _cy.as_rotvec(_cy.from_quat(composed, normalize=True, copy=False, scalar_first=False), degrees=False)[0]


def fast() -> bool:
    """Whether the compiled single-rotation paths are in use."""
    return _cy is not None and speed.current().fast_rotations


def normalized(quat) -> np.ndarray:
    """The (1, 4) unit quaternion :func:`rotvec_to` takes (fast paths only: :func:`fast`)."""
    return _normalized(quat)


def rotvec_to(target: np.ndarray, current) -> np.ndarray:
    """:func:`relative_rotvec` with ``target`` already :func:`normalized`: an iteration towards
    one target pays its normalisation once, with the same numbers (fast paths only)."""
    composed = _cy.compose_quat(target, _cy.inv(_normalized(current)))
    return _cy.as_rotvec(_cy.from_quat(composed, normalize=True, copy=False, scalar_first=False), degrees=False)[0]


def angle_between(first, second) -> float:
    """``(Rotation.from_quat(first).inv() * Rotation.from_quat(second)).magnitude()``."""
    if _cy is None or not speed.current().fast_rotations:
        return float((Rotation.from_quat(first).inv() * Rotation.from_quat(second)).magnitude())
    composed = _cy.compose_quat(_cy.inv(_normalized(first)), _normalized(second))
    return float(_cy.magnitude(_cy.from_quat(composed, normalize=True, copy=False, scalar_first=False))[0])


def rotvec(quat) -> np.ndarray:
    """``Rotation.from_quat(quat).as_rotvec()``."""
    if _cy is None or not speed.current().fast_rotations:
        return Rotation.from_quat(quat).as_rotvec()
    return _cy.as_rotvec(_normalized(quat), degrees=False)[0]
