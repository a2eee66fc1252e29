"""Outcome counts and their uncertainty: 95 % Wilson score intervals.

Usage::

    wilson(19, 21)            # (0.70, 0.97)
    summarize([{"outcome": "success", ...}, ...])
"""

from __future__ import annotations

import math
from collections.abc import Iterable

OUTCOMES = ("success", "partial", "failure")
Z95 = 1.959963984540054


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (``(0, 1)`` when ``n`` is 0)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(episodes: Iterable[dict]) -> dict:
    """Counts, rates with Wilson intervals, obstacle hits, unexpected transitions, hand-overs
    and times over episode summaries (as the evaluator writes them)."""
    rows = list(episodes)
    n = len(rows)
    out: dict = {"episodes": n}
    for outcome in OUTCOMES:
        k = sum(r["outcome"] == outcome for r in rows)
        lo, hi = wilson(k, n)
        out[outcome] = k
        out[f"{outcome}_rate"] = round(k / n, 4) if n else None
        out[f"{outcome}_ci95"] = [round(lo, 4), round(hi, 4)]
    out["hit_obstacle"] = sum(r.get("reason") == "hit_obstacle" for r in rows)
    out["no_plan"] = sum(bool(r.get("no_plan")) for r in rows)
    out["unexpected_transitions"] = sum(int(r.get("unexpected", 0)) for r in rows)
    out["episodes_with_unexpected"] = sum(int(r.get("unexpected", 0)) > 0 for r in rows)
    out["handovers"] = sum(bool(r.get("handover")) for r in rows)
    out["predicted_failures"] = sum(bool(r.get("predicted_failure")) for r in rows)
    times = [float(r.get("time_s", 0.0)) for r in rows]
    out["mean_time_s"] = round(sum(times) / n, 2) if n else None
    steps = [int(r.get("frames", 0)) for r in rows]
    out["mean_steps"] = round(sum(steps) / n, 1) if n else None
    return out
