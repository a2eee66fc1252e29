"""Byte-identity of recording, training and evaluation across two trees (a refactor's check).

``run`` records a small fixed set with the code it runs with -- a 2-episode patch session and
a 1-episode full-demo session (32 px, seed 0) --, trains a small ``train all`` bundle on them
(failure map, skill, initiation set, DMP, forest imitation), and evaluates planner, hybrid,
dmp, imitation and expert-observed on trials 4 and 9 (the planner also with the obstacle);
it writes OUT/digest.json, a digest of every episode. ``--bundle B`` evaluates with another
run's bundle (an old bundle still loads and acts the same). ``compare A B`` says, per
episode, bundle file, manifest and derived file, whether two runs are the same: episodes by
their arrays, images and JSON topics without wall-clock fields (``time_s``,
``planning_time_s``); JSON files without wall-clock fields and paths; weights and Parquet
byte for byte; the forests by their fitted trees (skops names its members by object ids).
A recorded file's raw bytes differ between any two runs: its summary holds wall-clock times.

Usage (each tree on PYTHONPATH in turn; ``git archive REV | tar -x -C DIR`` makes one)::

    cd /tmp/before && PYTHONPATH=. python /path/to/benchmarks/identity.py run /tmp/id-before
    cd /tmp/after && PYTHONPATH=. python /path/to/benchmarks/identity.py run /tmp/id-after --bundle /tmp/id-before/bundle
    python benchmarks/identity.py compare /tmp/id-before /tmp/id-after      # last line: 0 difference(s)

A differing episode is named with what differs in it (its arrays, images or JSON topics by
name; for metadata alone, the keys added, removed or changed), a differing JSON file with its
changed keys. ``digest OUT`` rewrites a run's digest with this version of the script.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np

EPISODE_WALL = re.compile(r"(^|_)time_s$|wall|cpu|created|timestamp|version")
"""Keys left out of an episode's JSON topics (wall-clock times, library versions)."""
FILE_WALL = re.compile(
    r"(^|_)time_s$|wall|cpu|created|updated|timestamp|version|fingerprint|^root$|^path$|^models$|"
    r"manifest_sha256|checksums|fit_time|score_time|seconds"
)
"""Keys left out of the JSON files compared (also paths, and hashes over files with wall-clock fields)."""
CONDITIONS = ["planner", "hybrid", "dmp", "imitation", "expert-observed"]
ARRAYS = ("state", "intended", "executed", "waypoint_index", "contact", "anomaly", "sim_states", "joint_pos", "force", "commanded_pos")
"""The per-frame arrays of an episode that are compared."""
TOPICS = ("metadata", "summary", "phase", "transitions", "plans", "phase_events", "transforms", "decisions")
"""An episode's JSON topics, compared without wall-clock fields."""


def clean(value, wall: re.Pattern = EPISODE_WALL):
    """``value`` without the keys ``wall`` matches, at any depth."""
    if isinstance(value, dict):
        return {k: clean(v, wall) for k, v in value.items() if not wall.search(str(k))}
    if isinstance(value, list):
        return [clean(v, wall) for v in value]
    return value


def sha(path: Path) -> str:
    """SHA-256 of a file's bytes."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _sha_json(value) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True, default=str).encode()).hexdigest()


def episode_digest(path: Path) -> dict:
    """One episode's digest: a hash per part (``parts``: every array, the images, each JSON topic
    without wall-clock fields), the whole episode's hash over them (``normalised``) and the
    metadata itself, so a difference can be named."""
    from patchdata.dataset.mcap_episode import read_episode

    ep = read_episode(path)
    parts = {}
    for name in ARRAYS:
        a = getattr(ep, name)
        parts[name] = hashlib.sha256(b"none" if a is None else np.ascontiguousarray(a).tobytes()).hexdigest()
    images = hashlib.sha256()
    for camera in sorted(ep.images):
        for image in ep.images[camera]:
            images.update(image)
    parts["images"] = images.hexdigest()
    doc = {k: clean(getattr(ep, k)) for k in TOPICS}
    parts.update({k: _sha_json(v) for k, v in doc.items()})
    return {"normalised": _sha_json(parts), "frames": len(ep.phase), "outcome": ep.summary.get("outcome"), "parts": parts, "metadata": doc["metadata"]}


def changed_keys(a, b, prefix: str = "") -> list[str]:
    """Dotted paths of the keys whose values differ between two JSON documents (``+key``: only in
    ``b``, ``-key``: only in ``a``)."""
    if not (isinstance(a, dict) and isinstance(b, dict)):
        return [] if a == b else [prefix or "(value)"]
    out = []
    for k in sorted(set(a) | set(b), key=str):
        key = f"{prefix}.{k}" if prefix else str(k)
        if k not in a:
            out.append(f"+{key}")
        elif k not in b:
            out.append(f"-{key}")
        else:
            out += changed_keys(a[k], b[k], key)
    return out


def episode_difference(da: dict, db: dict) -> str:
    """What differs between two episode digests: the parts, and the metadata keys by name."""
    pa, pb = da.get("parts"), db.get("parts")
    if pa is None or pb is None:
        return "a digest written before parts were hashed: run `identity.py digest` on both runs"
    parts = [k for k in sorted(set(pa) | set(pb)) if pa.get(k) != pb.get(k)]
    if parts == ["metadata"]:
        return "metadata only: " + ", ".join(changed_keys(da["metadata"], db["metadata"]))
    return "parts: " + ", ".join(parts)


def run(out: Path, bundle_override: Path | None) -> None:
    """Record, train, evaluate; write OUT/digest.json."""
    from patchdata._runtime import limit_threads, prepare

    prepare()
    limit_threads(1)
    from eval.protocol import EvalConfig, cells_for, run_cells
    from recorders.config import RecorderConfig
    from recorders.record import record_session
    from trainers.config import SkillJob
    from trainers.jobs import Jobs
    from trainers.sessions import open_sessions
    from trainers.train import train_all

    out.mkdir(parents=True, exist_ok=True)
    patch, full, bundle = out / "patch", out / "full", out / "bundle"
    if not patch.exists():
        record_session(patch, RecorderConfig(episodes=2, camera_size=32, seed=0, mode="patch"))
    if not full.exists():
        record_session(full, RecorderConfig(episodes=1, camera_size=32, seed=0, mode="full-demo"))
    if not bundle.exists():
        grid = {"n_estimators": [5], "max_features": [1.0], "min_samples_leaf": [1], "max_depth": [6]}
        jobs = Jobs(skill=SkillJob(param_grid=grid))
        jobs = replace(jobs, vae=replace(jobs.vae, epochs=1, max_frames=40), imitation=replace(jobs.imitation, param_grid=grid, max_frames=60))
        train_all(open_sessions([patch]), open_sessions([full]), jobs, bundle, progress=False, paper_skill=False)
    config = EvalConfig(trials=(4, 9), seeds=(0,), camera_size=32, models=str(bundle_override or bundle), max_steps=300)
    cells = cells_for("shape-insertion-v0", False, CONDITIONS) + cells_for("shape-insertion-v0", True, ["planner"])
    run_cells(out / "eval", cells, config)
    write_digest(out)


def write_digest(out: Path) -> None:
    """Write OUT/digest.json from the episodes a run recorded (``run`` ends with it)."""
    digest = {str(p.relative_to(out)): episode_digest(p) for root in (out / "patch", out / "full", out / "eval") for p in sorted(root.rglob("*.mcap"))}
    (out / "digest.json").write_text(json.dumps(digest, indent=1, sort_keys=True))
    for key, d in digest.items():
        print(f"{key}: {d['outcome']}, {d['frames']} frames")


def _json_pair(p: Path, q: Path, a: Path, b: Path) -> tuple[dict, dict]:
    """The JSON files ``p`` (of run ``a``) and ``q`` (of run ``b``) without wall-clock fields and their run's directory."""
    ja, jb = json.loads(p.read_text().replace(str(a), "RUN")), json.loads(q.read_text().replace(str(b), "RUN"))
    if p.name == "manifest.json":
        for doc in (ja, jb):  # the episode files hold wall-clock fields: their hashes differ
            doc["episodes"] = [{k: v for k, v in e.items() if k not in ("sha256", "size")} for e in doc.get("episodes", [])]
            doc.get("derived", {}).pop("lerobot/meta/stats.json", None)  # its keys' order varies run to run; compared parsed
    return clean(ja, FILE_WALL), clean(jb, FILE_WALL)


def _same_forest(p: Path, q: Path) -> bool:
    from patchdata.models.bundle import load_model

    fa, fb = load_model(p), load_model(q)
    return (
        np.array_equal(fa.y_mean_, fb.y_mean_)
        and np.array_equal(fa.y_scale_, fb.y_scale_)
        and all(
            np.array_equal(getattr(ta.tree_, k), getattr(tb.tree_, k))
            for ta, tb in zip(fa.forest_.estimators_, fb.forest_.estimators_, strict=True)
            for k in ("value", "threshold", "feature", "children_left", "children_right")
        )
    )


def compare(a: Path, b: Path) -> int:
    """Print one line per compared thing and the count of differences; returns that count."""
    a, b = Path(a).resolve(), Path(b).resolve()
    da, db = (json.loads((r / "digest.json").read_text()) for r in (a, b))
    lines = []
    for key in sorted(k for k in set(da) | set(db) if k.endswith(".mcap")):
        same = key in da and key in db and da[key]["normalised"] == db[key]["normalised"]
        d = da.get(key) or db[key]
        text = f"{key} ({d['outcome']}, {d['frames']} frames)"
        if not same:
            text += ": " + (episode_difference(da[key], db[key]) if key in da and key in db else "in one run only")
        lines.append((same, text))
    for p in sorted(a.rglob("*")):
        rel = p.relative_to(a)
        if not p.is_file() or rel.suffix in (".mcap", ".png", ".skops") or rel.name == "digest.json" or "cache" in rel.parts:
            continue
        q = b / rel
        if not q.exists():
            lines.append((False, f"{rel} missing"))
        elif rel.suffix == ".json":
            ja, jb = _json_pair(p, q, a, b)
            keys = "" if ja == jb else ": " + ", ".join(changed_keys(ja, jb))
            lines.append((ja == jb, f"{rel} (JSON without wall-clock fields){keys}"))
        else:
            lines.append((sha(p) == sha(q), f"{rel} (bytes)"))
    for skops in sorted(a.glob("bundle/*/model/*.skops")):
        part = skops.parent.parent
        lines.append((_same_forest(part, b / part.relative_to(a)), f"{part.relative_to(a)} forest (fitted trees)"))
    for same, text in lines:
        print(f"{'same' if same else 'DIFF'}  {text}")
    bad = sum(not same for same, _ in lines)
    print(f"{bad} difference(s) in {len(lines)} compared")
    return bad


def main() -> None:
    """Parse the command line and run ``run`` or ``compare``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="what", required=True)
    r = sub.add_parser("run", help="record, train and evaluate the fixed set into OUT")
    r.add_argument("out", type=Path)
    r.add_argument("--bundle", type=Path, default=None, help="evaluate with this bundle (another run's) instead of OUT/bundle")
    d = sub.add_parser("digest", help="rewrite OUT/digest.json from OUT's recorded episodes (a run digested by an older version of this script)")
    d.add_argument("out", type=Path)
    c = sub.add_parser("compare", help="compare two runs")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = parser.parse_args()
    if args.what == "run":
        run(args.out, args.bundle)
    elif args.what == "digest":
        write_digest(args.out)
    else:
        raise SystemExit(1 if compare(args.a, args.b) else 0)


if __name__ == "__main__":
    main()
