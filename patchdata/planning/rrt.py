"""Bidirectional RRT (RRT-Connect) in joint space, with restarts and shortcut smoothing.

After Garrett's pybullet-planning ``birrt``, which the paper's planner was built on: first try
the straight joint-space segment; otherwise run RRT-Connect for ``iterations`` iterations,
restarting up to ``restarts`` times; smooth the first path found by ``smoothing_iterations``
random shortcuts. The paper's defaults: 5 restarts, 100 smoothing iterations, 200 search
iterations. Every edge is checked at ``resolution_rad`` (largest joint change between two
checked configurations), so a returned path never passes through an obstacle of the model.

Usage::

    from patchdata.planning.rrt import RRTConfig, birrt
    path = birrt(q_start, q_goal, world.in_collision, world.limits, RRTConfig(), rng)
    if path is None: ...   # no collision-free path found
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from patchdata.config import DictConfig

CollisionFn = Callable[[np.ndarray], bool]


@dataclass(frozen=True)
class RRTConfig(DictConfig):
    """Settings of the motion planner (paper defaults for the three counts)."""

    restarts: int = 5
    iterations: int = 200
    smoothing_iterations: int = 100
    step_rad: float = 0.3
    """Largest joint-space distance (L2) between two nodes of a tree."""
    resolution_rad: float = 0.015
    """Largest change of any joint between two configurations checked along an edge
    (about 1 cm at the hand for the base joint)."""


def interpolate(a: np.ndarray, b: np.ndarray, resolution: float) -> np.ndarray:
    """Configurations from ``a`` to ``b`` (both included), no joint moving more than ``resolution``."""
    n = max(1, int(np.ceil(np.max(np.abs(b - a)) / resolution)))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return a + t * (b - a)


def edge_free(a: np.ndarray, b: np.ndarray, in_collision: CollisionFn, resolution: float) -> bool:
    """Whether the straight joint-space segment from ``a`` to ``b`` is collision-free (ends included)."""
    for q in interpolate(a, b, resolution)[1:]:
        if in_collision(q):
            return False
    return True


class _Tree:
    def __init__(self, root: np.ndarray) -> None:
        self.nodes = [np.asarray(root, dtype=float)]
        self.parents = [-1]
        self._array = np.asarray(root, dtype=float)[None, :]

    def nearest(self, q: np.ndarray) -> int:
        return int(np.argmin(np.sum((self._array - q) ** 2, axis=1)))

    def add(self, q: np.ndarray, parent: int) -> int:
        self.nodes.append(q)
        self.parents.append(parent)
        self._array = np.vstack([self._array, q[None, :]])
        return len(self.nodes) - 1

    def path_to_root(self, index: int) -> list[np.ndarray]:
        out = []
        while index >= 0:
            out.append(self.nodes[index])
            index = self.parents[index]
        return out


def _connect(tree: _Tree, target: np.ndarray, in_collision: CollisionFn, cfg: RRTConfig) -> tuple[int, bool]:
    """Grow ``tree`` from its nearest node towards ``target`` until blocked or arrived."""
    index = tree.nearest(target)
    q = tree.nodes[index]
    while True:
        delta = target - q
        dist = float(np.linalg.norm(delta))
        if dist < 1e-9:
            return index, True
        nxt = target if dist <= cfg.step_rad else q + delta * (cfg.step_rad / dist)
        if not edge_free(q, nxt, in_collision, cfg.resolution_rad):
            return index, False
        index = tree.add(nxt, index)
        q = nxt
        if nxt is target:
            return index, True


def rrt_connect(
    start: np.ndarray,
    goal: np.ndarray,
    in_collision: CollisionFn,
    limits: np.ndarray,
    cfg: RRTConfig,
    rng: np.random.Generator,
) -> list[np.ndarray] | None:
    """One RRT-Connect search of ``cfg.iterations`` iterations; a path or None."""
    trees = (_Tree(start), _Tree(goal))
    lo, hi = limits[:, 0], limits[:, 1]
    for it in range(cfg.iterations):
        grow, other = (trees[0], trees[1]) if it % 2 == 0 else (trees[1], trees[0])
        sample = rng.uniform(lo, hi)
        reached_index, _ = _connect(grow, sample, in_collision, cfg)
        new_q = grow.nodes[reached_index]
        other_index, arrived = _connect(other, new_q, in_collision, cfg)
        if arrived:
            a = grow.path_to_root(reached_index)[::-1]
            b = other.path_to_root(other_index)
            path = a + b[1:]
            if grow is trees[1]:
                path = path[::-1]
            return path
    return None


def densify(path: list[np.ndarray], step: float) -> list[np.ndarray]:
    """The path with extra vertices so that no segment is longer than ``step`` (L2)."""
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        for i in range(1, n + 1):
            out.append(a + (b - a) * (i / n))
    return out


def path_length(path: list[np.ndarray]) -> float:
    """Joint-space length (sum of L2 segment lengths)."""
    return float(sum(np.linalg.norm(b - a) for a, b in zip(path[:-1], path[1:])))


def smooth(path: list[np.ndarray], in_collision: CollisionFn, iterations: int, cfg: RRTConfig, rng: np.random.Generator) -> list[np.ndarray]:
    """Random shortcutting: join two random vertices when the segment between them is free."""
    path = densify(path, cfg.step_rad)
    for _ in range(iterations):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), size=2, replace=False))
        if j - i <= 1:
            continue
        if edge_free(path[i], path[j], in_collision, cfg.resolution_rad):
            path = path[: i + 1] + densify([path[i], path[j]], cfg.step_rad)[1:] + path[j + 1 :]
    return _drop_collinear(path)


def _drop_collinear(path: list[np.ndarray], tol: float = 1e-6) -> list[np.ndarray]:
    if len(path) <= 2:
        return path
    out = [path[0]]
    for prev, cur, nxt in zip(path[:-2], path[1:-1], path[2:]):
        a, b = cur - out[-1], nxt - cur
        na, nb = np.linalg.norm(a), np.linalg.norm(b)
        if na < tol:
            continue
        if nb > tol and np.dot(a, b) / (na * nb) > 1 - 1e-9:
            continue
        out.append(cur)
    out.append(path[-1])
    return out


def birrt(
    start: np.ndarray,
    goal: np.ndarray,
    in_collision: CollisionFn,
    limits: np.ndarray,
    config: RRTConfig | None = None,
    rng: np.random.Generator | None = None,
) -> list[np.ndarray] | None:
    """A collision-free joint path from ``start`` to ``goal`` (both included), or None.

    None also when the start or the goal itself is in collision.
    """
    cfg = config or RRTConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    start = np.asarray(start, dtype=float)
    goal = np.asarray(goal, dtype=float)
    if in_collision(start) or in_collision(goal):
        return None
    if edge_free(start, goal, in_collision, cfg.resolution_rad):
        return [start, goal]
    for _ in range(cfg.restarts + 1):
        path = rrt_connect(start, goal, in_collision, limits, cfg, rng)
        if path is not None:
            return smooth(path, in_collision, cfg.smoothing_iterations, cfg, rng)
    return None


def path_is_free(path: list[np.ndarray], in_collision: CollisionFn, resolution: float) -> bool:
    """Whether every segment of ``path`` is collision-free at ``resolution``."""
    if in_collision(path[0]):
        return False
    return all(edge_free(a, b, in_collision, resolution) for a, b in zip(path[:-1], path[1:]))
