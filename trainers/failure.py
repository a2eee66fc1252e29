"""The failure-map job: transitions -> features -> GP on g(s_t) -> held-out AUC and a plot.

The held-out AUC comes from folds grouped by episode: every transition of an episode is
predicted by a map fit without that episode, and the out-of-fold predictions of all
episodes are scored together (an episode has at most one unexpected transition in patch
mode, so one fold alone often holds too few to score).

Usage::

    table = failure_table(refs)
    X = table_features(table, "relative")
    auc = grouped_auc(table, "relative", FailureMapJob())
    result = fit_failure_map(refs, FailureMapJob(), n_demos=None, progress=True)
"""

from __future__ import annotations

import time

import numpy as np

from trainers.config import FailureMapJob
from trainers.data import FailureTable, episodes_through_demo, failure_table
from trainers.progress import working
from trainers.result import Trained
from trainers.sessions import DataError, SessionRef


def table_features(table: FailureTable, name: str) -> np.ndarray:
    """Feature set ``name`` of :mod:`patchdata.models.features` for every transition start."""
    from patchdata.models.features import feature_set

    return feature_set(name).build(
        pos=table.start_pos, quat=table.start_quat, contact=table.start_contact, action=table.action, target_pos=table.target_pos, target_yaw=table.target_yaw
    )


def make_failure_map(job: FailureMapJob, progress: bool = False):
    """An unfitted :class:`patchdata.models.FailureMap` configured by ``job``."""
    from patchdata.models import FailureMap

    return FailureMap(method=job.method, threshold=job.threshold, random_state=job.seed, progress=progress)


def _fold_predict(job: FailureMapJob, X: np.ndarray, y: np.ndarray, train: np.ndarray, test: np.ndarray) -> np.ndarray:
    """The failure map fit on ``train``, predicting ``test``."""
    if y[train].min() == y[train].max():
        return np.full(len(test), float(y[train][0]))  # a fold without failures predicts none
    model = make_failure_map(job).fit(X[train], y[train])
    return np.asarray(model.predict(X[test]), dtype=float).reshape(-1)


def by_phase(table: FailureTable, oof: np.ndarray, threshold: float) -> dict:
    """Where the held-out map predicts failure: per plan phase, the transitions, how many were
    unexpected, and how many of the expected / unexpected ones the map put at or above ``threshold``
    (an expected transition over it is a false alarm in a phase where plans succeed)."""
    out = {}
    for phase in dict.fromkeys(table.phase.tolist()):
        m = table.phase == phase
        y, p = table.label[m], oof[m]
        out[str(phase)] = {
            "transitions": int(m.sum()),
            "unexpected": int(y.sum()),
            "false_alarms": int(((p >= threshold) & (y == 0)).sum()),
            "caught": int(((p >= threshold) & (y == 1)).sum()),
        }
    return out


def grouped_auc(table: FailureTable, features: str, job: FailureMapJob, progress: bool = False) -> dict:
    """Held-out ROC AUC of the failure map with folds grouped by episode (pooled out-of-fold),
    and where the held-out predictions fall by plan phase (:func:`by_phase`)."""
    from sklearn.metrics import roc_auc_score
    from sklearn.model_selection import GroupKFold

    X, y, groups = table_features(table, features), table.label, table.groups
    n_groups = len(np.unique(groups))
    if n_groups < 2 or y.min() == y.max():
        return {"auc": float("nan"), "folds": 0, "reason": "needs two episodes and both labels"}
    from joblib import Parallel, delayed

    folds = list(GroupKFold(n_splits=min(job.cv_folds, n_groups), shuffle=True, random_state=job.seed).split(X, y, groups))
    oof = np.full(len(y), np.nan)
    fold_auc = []
    with working(f"failure map CV ({features}, {len(folds)} grouped folds)", enabled=progress):
        preds = Parallel(n_jobs=min(job.n_jobs, len(folds)))(delayed(_fold_predict)(job, X, y, train, test) for train, test in folds)
    for (_, test), pred in zip(folds, preds):
        oof[test] = pred
        if y[test].min() != y[test].max():
            fold_auc.append(float(roc_auc_score(y[test], pred)))
    return {
        "auc": float(roc_auc_score(y, oof)),
        "fold_auc_mean": float(np.mean(fold_auc)) if fold_auc else float("nan"),
        "folds": int(min(job.cv_folds, n_groups)),
        "episodes": int(n_groups),
        "transitions": int(len(y)),
        "unexpected": int(y.sum()),
        "by_phase": by_phase(table, oof, job.threshold),
    }


def _panel(model, X: np.ndarray, base: np.ndarray, axes: tuple[int, int], labels: tuple[str, str], title: str) -> dict:
    a, b = axes
    lo, hi = X[:, [a, b]].min(axis=0), X[:, [a, b]].max(axis=0)
    pad = 0.1 * np.maximum(hi - lo, 1e-3)
    gx, gy = np.meshgrid(np.linspace(lo[0] - pad[0], hi[0] + pad[0], 80), np.linspace(lo[1] - pad[1], hi[1] + pad[1], 80))
    grid = np.tile(base, (gx.size, 1))
    grid[:, a], grid[:, b] = gx.ravel(), gy.ravel()
    prob = np.asarray(model.predict(grid), dtype=float).reshape(gx.shape)
    return {"gx": gx, "gy": gy, "prob": prob, "points": X[:, [a, b]], "xlabel": labels[0], "ylabel": labels[1], "title": title}


def plane_plot(model, table: FailureTable, X: np.ndarray, features: str, threshold: float):
    """Failure probability over the board plane (x, y) and over the vertical plane (y, z).

    The feature set's first three columns are the position (world, or relative to the
    perceived target); the other inputs are held at the median of the unexpected
    transitions (their orientation, contact, action): the slices of the map through the
    recorded failures, with every training point projected on them.
    """
    from trainers.plots import failure_map_planes

    y = table.label
    base = np.median(X[y == 1] if y.any() else X, axis=0)
    frame = "relative to the perceived target" if features.startswith("relative") else "world"
    names = [f"{c} {frame} (m)" for c in ("x", "y", "z")]
    panels = [
        _panel(model, X, base, (0, 1), (names[0], names[1]), f"board plane, at the failures' height z = {base[2]:.3f} m"),
        _panel(model, X, base, (1, 2), (names[1], names[2]), f"vertical plane, at the failures' x = {base[0]:.3f} m"),
    ]
    return failure_map_planes(panels, y, threshold, f"failure map ({features}): GP mean of g(s) over the transitions' start states")


def fit_failure_map(refs: list[SessionRef], job: FailureMapJob, n_demos: int | None = None, progress: bool = True) -> Trained:
    """Fit the failure map on every transition (of the episodes up to the ``n_demos``-th demo)."""
    table = failure_table(refs, episodes_through_demo(refs, n_demos), progress=progress)
    if table.label.sum() == 0:
        raise DataError(f"the sessions hold {len(table)} transitions but none unexpected; the failure map needs model failures (record in patch mode)")
    X = table_features(table, job.features)
    cv = grouped_auc(table, job.features, job, progress)
    started = time.perf_counter()
    cpu = time.process_time()
    with working(f"fit failure map ({job.features}, {len(X)} transitions)", enabled=progress):
        model = make_failure_map(job).fit(X, table.label)
    fit_s, fit_cpu = time.perf_counter() - started, time.process_time() - cpu
    mean = np.asarray(model.predict(X), dtype=float).reshape(-1)
    from patchdata.models.features import feature_set

    metrics = {
        "heldout_auc": cv["auc"],
        "heldout": cv,
        "train_predicted_failures": int((mean > job.threshold).sum()),
        "train_unexpected": int(table.label.sum()),
        "transitions": int(len(X)),
        "episodes": int(len(np.unique(table.groups))),
        "fit_wall_s": fit_s,
        "fit_cpu_s": fit_cpu,
    }
    from patchdata.models.specs import FailureMapSpec

    columns = tuple(feature_set(job.features).columns)
    spec = FailureMapSpec(features=job.features, columns=columns, threshold=job.threshold)
    config = {**job.to_dict(), "columns": list(columns), "inputs": "transition start state s_t", "spec": spec.to_dict()}
    for attr in ("method_", "kernel_"):
        if hasattr(model, attr):
            config[attr.rstrip("_") + "_fitted"] = str(getattr(model, attr))
    plots = {"failure_map.png": plane_plot(model, table, X, job.features, job.threshold)}
    return Trained("failure-map", model=model, config=config, metrics=metrics, plots=plots)
