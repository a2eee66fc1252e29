"""Failure-map fit time, held-out AUC and peak memory: exact GP vs sparse GP at 10k-1M points.

In one run: the exact GP (scikit-learn, L-BFGS-B) on ``--exact-size`` (2000) points and the
sparse GP (GPyTorch SVGP, Gaussian likelihood, fixed epochs) on each of ``--sizes``
(10k, 100k, 1M), all scored on the same held-out set. Each fit runs in a fresh subprocess
(spawned), so its peak resident memory (``resource.getrusage(RUSAGE_SELF).ru_maxrss``) is
its own; wall seconds (``time.perf_counter``) and CPU seconds (``time.process_time``, all
threads) are measured around ``fit`` only. Targets (issue 9): 100k fit <= 60 s on 2 cores
with AUC no worse than the exact GP's minus 0.01; 1M in the same 60 s.

Data:

- default, a synthetic 6-D problem: s ~ U[-1, 1]^6, P(unexpected | s) =
  0.03 + 0.92 sigmoid((0.45 - |s[:2] - (0.3, -0.2)|) / 0.05) — a failure disc in two of the
  six dimensions, the other four irrelevant; labels ~ Bernoulli(P). The Bayes AUC (scoring
  by the true P) is printed beside the models'.
- ``--session DIR`` (repeatable): the failure-map rows of recorded sessions, built with the
  trainers' own table (``trainers.data.failure_table`` and
  ``trainers.failure.table_features``, feature set ``--features``); ``--table FILE.npz``:
  the same rows saved as arrays ``X``, ``y``, ``groups`` (and optionally ``cells``).
  Recorded rows are **resampled with their measured noise**: the episodes are split into
  train and held-out episodes (a quarter held out, by group); every resampled row copies a
  random recorded row of its side, keeps its label, and adds Gaussian jitter of the
  per-feature noise sigma_j measured in the recording. sigma_j is the pooled within-cell
  standard deviation, where a cell is one planned transition repeated across episodes
  (same trial and waypoint index; ``cells`` in the npz): the spread that execution and
  perception noise gave the same nominal state. Without cells, sigma_j is estimated from
  each row's nearest neighbour in another episode (1.4826 * median |difference| / sqrt 2).
  Binary columns (contact) are copied, not jittered.

Run on an idle machine (other work on 2 cores makes it read 2-4x slow)::

    uv run python benchmarks/failure_map.py                       # synthetic 6-D
    uv run python benchmarks/failure_map.py --sizes 10000 100000  # skip 1M
    uv run python benchmarks/failure_map.py --session datasets/patch-21 --features relative
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import sys
import time
from pathlib import Path

import numpy as np

CENTRE = np.array([0.3, -0.2])


def synthetic(n: int, d: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The synthetic problem: features, labels and the true failure probability."""
    X = rng.uniform(-1.0, 1.0, size=(n, d))
    p = 0.03 + 0.92 / (1.0 + np.exp(-(0.45 - np.linalg.norm(X[:, :2] - CENTRE, axis=1)) / 0.05))
    return X, (rng.random(n) < p).astype(float), p


# -- recorded rows and their noise -------------------------------------------------------
def recorded_rows(sessions: list[str], table: str | None, features: str) -> dict[str, np.ndarray]:
    """X, y, groups (and cells) of recorded sessions or of an npz table."""
    if table:
        with np.load(table, allow_pickle=False) as data:
            rows = {k: data[k] for k in data.files}
        missing = {"X", "y", "groups"} - set(rows)
        if missing:
            raise SystemExit(f"{table} lacks arrays {sorted(missing)}; save X, y, groups (and optionally cells) with numpy.savez")
        return rows
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    try:
        from trainers.data import failure_table, load
        from trainers.failure import table_features
    except ImportError as exc:
        raise SystemExit(f"--session needs the trainers package ({exc}); pass --table FILE.npz with X, y, groups instead")
    t = failure_table(load([Path(s) for s in sessions]))
    cells = t.trial.astype(np.int64) * 10_000 + t.waypoint_index.astype(np.int64)
    return {"X": table_features(t, features), "y": t.label.astype(float), "groups": t.groups, "cells": cells}


def measured_noise(X: np.ndarray, groups: np.ndarray, cells: np.ndarray | None) -> np.ndarray:
    """Per-feature noise sigma_j of recorded rows (see the module docstring)."""
    if cells is not None:
        num, dof = np.zeros(X.shape[1]), 0
        for c in np.unique(cells):
            rows = X[cells == c]
            if len(rows) >= 2:
                num += ((rows - rows.mean(axis=0)) ** 2).sum(axis=0)
                dof += len(rows) - 1
        if dof > 0:
            return np.sqrt(num / dof)
    from sklearn.neighbors import NearestNeighbors

    scale = np.where(X.std(axis=0) > 0, X.std(axis=0), 1.0)
    diffs = []
    for g in np.unique(groups):
        inside, outside = X[groups == g], X[groups != g]
        if len(outside) == 0:
            continue
        nn = NearestNeighbors(n_neighbors=1).fit(outside / scale)
        idx = nn.kneighbors(inside / scale, return_distance=False)[:, 0]
        diffs.append(np.abs(inside - outside[idx]))
    return 1.4826 * np.median(np.vstack(diffs), axis=0) / np.sqrt(2.0)


def resample(X: np.ndarray, y: np.ndarray, sigma: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` rows copied from random recorded rows, jittered by N(0, sigma^2) except binary columns."""
    pick = rng.integers(0, len(X), size=n)
    binary = np.all(np.isin(X, (0.0, 1.0)), axis=0)
    noise = rng.standard_normal((n, X.shape[1])) * np.where(binary, 0.0, sigma)
    return X[pick] + noise, y[pick]


# -- one measured fit, in its own process --------------------------------------------------
def measure(job: dict) -> dict:
    """Fit one map on ``job``'s data file, score it on the test set; report time and memory."""
    import resource

    import torch

    torch.set_num_threads(job["threads"])
    from patchdata.models import FailureMap

    with np.load(job["data"], allow_pickle=False) as data:
        X, y = data[f"X_{job['n']}"], data[f"y_{job['n']}"]
        Xt, yt = data["X_test"], data["y_test"]
    rss_before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    fmap = FailureMap(method=job["method"], epochs=job["epochs"], min_steps=job["min_steps"], n_inducing=job["inducing"], progress=False)
    wall, cpu = time.perf_counter(), time.process_time()
    fmap.fit(X, y)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    auc = fmap.score(Xt, yt)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    steps = getattr(fmap, "n_epochs_", 0) * int(np.ceil(len(X) / min(fmap.batch_size, len(X)))) if job["method"] == "sparse" else 0
    return {"n": job["n"], "method": job["method"], "wall": wall, "cpu": cpu, "auc": auc, "peak_mb": peak, "before_mb": rss_before, "steps": steps}


def main() -> None:
    """Build the data once, fit every configuration in a fresh process, print the table."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000], help="sparse GP training sizes")
    parser.add_argument("--exact-size", type=int, default=2000)
    parser.add_argument("--test-size", type=int, default=20_000)
    parser.add_argument("--threads", type=int, default=2, help="torch and BLAS threads (the cores you own)")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--min-steps", type=int, default=200)
    parser.add_argument("--inducing", type=int, default=256)
    parser.add_argument("--session", action="append", default=[], help="recorded session directory (repeatable)")
    parser.add_argument("--table", help="npz with X, y, groups (and optionally cells) instead of --session")
    parser.add_argument("--features", default="relative", help="feature set for --session")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scratch", default="/tmp", help="where the data file for the subprocesses goes")
    args = parser.parse_args()
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(args.threads)

    rng = np.random.default_rng(args.seed)
    sizes = [args.exact_size] + list(args.sizes)
    arrays: dict[str, np.ndarray] = {}
    if args.session or args.table:
        rows = recorded_rows(args.session, args.table, args.features)
        X, y, groups = rows["X"].astype(float), rows["y"].astype(float), rows["groups"]
        sigma = measured_noise(X, groups, rows.get("cells"))
        ids = np.unique(groups)
        held = rng.choice(ids, size=max(1, len(ids) // 4), replace=False)
        test = np.isin(groups, held)
        if y[test].min() == y[test].max() or y[~test].min() == y[~test].max():
            raise SystemExit("the held-out or the training episodes hold only one class; record more episodes")
        for n in sorted(set(sizes)):
            arrays[f"X_{n}"], arrays[f"y_{n}"] = resample(X[~test], y[~test], sigma, n, rng)
        arrays["X_test"], arrays["y_test"] = resample(X[test], y[test], sigma, args.test_size, rng)
        source = f"{len(X)} recorded transitions of {len(ids)} episodes ({int(y.sum())} unexpected), feature set {args.features!r}"
        print(f"data: {source}; resampled with measured noise sigma = {np.array2string(sigma, precision=4)}")
        bayes = None
    else:
        d = 6
        for n in sorted(set(sizes)):
            arrays[f"X_{n}"], arrays[f"y_{n}"], _ = synthetic(n, d, rng)
        arrays["X_test"], arrays["y_test"], p_test = synthetic(args.test_size, d, rng)
        from sklearn.metrics import roc_auc_score

        bayes = roc_auc_score(arrays["y_test"], p_test)
        print(f"data: synthetic 6-D failure disc (see --help); held-out {args.test_size} points, Bayes AUC {bayes:.4f}")
    data_file = Path(args.scratch) / f"failure_map_bench_{os.getpid()}.npz"
    np.savez(data_file, **arrays)
    jobs = [{"n": args.exact_size, "method": "exact"}] + [{"n": n, "method": "sparse"} for n in args.sizes]
    common = {"data": str(data_file), "threads": args.threads, "epochs": args.epochs, "min_steps": args.min_steps, "inducing": args.inducing}
    load = os.getloadavg()[0]
    print(
        f"{args.threads} threads; load average before: {load:.2f} on {os.cpu_count()} cores; sparse: {args.inducing} inducing, batch 4096, >= {args.epochs} epochs and >= {args.min_steps} steps"
    )
    print(f"{'method':7} {'points':>9} {'steps':>6} {'wall s':>8} {'CPU s':>8} {'AUC':>7} {'peak MB':>8} {'(before fit)':>12}")
    results = []
    ctx = mp.get_context("spawn")
    try:
        for job in jobs:
            with ctx.Pool(1) as pool:
                r = pool.apply(measure, ({**common, **job},))
            results.append(r)
            print(
                f"{r['method']:7} {r['n']:>9} {r['steps']:>6} {r['wall']:>8.1f} {r['cpu']:>8.1f} {r['auc']:>7.4f} {r['peak_mb']:>8.0f} {r['before_mb']:>12.0f}",
                flush=True,
            )
    finally:
        data_file.unlink(missing_ok=True)
    exact = results[0]
    if bayes is not None:
        print(f"Bayes AUC {bayes:.4f}; exact GP on {exact['n']}: {exact['auc']:.4f}")
    for r in results[1:]:
        verdicts = [f"fit {r['wall']:.1f} s {'<=' if r['wall'] <= 60 else '>'} 60 s"]
        if r["n"] <= 100_000:
            ok = r["auc"] >= exact["auc"] - 0.01
            verdicts.append(f"AUC {r['auc']:.4f} {'>=' if ok else '<'} exact - 0.01 = {exact['auc'] - 0.01:.4f}")
        print(f"sparse {r['n']:>9}: " + "; ".join(verdicts) + f"; {r['wall'] / exact['wall']:.2f} x the exact GP's wall time")
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
