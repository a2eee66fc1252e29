"""Time of `patchdata train all` per model on a recorded session, CPU seconds beside wall.

Runs :func:`trainers.train.train_all` once (the code path of ``patchdata train all``) on a
patch session and, when given, a full-demo session, and prints per model the wall and CPU
seconds of this process and its workers (the grid searches' and folds' joblib processes, a
lerobot subprocess), the total, and the ratio of the total to the 5-minute target.
``--cold`` removes the session's decoded-frame cache first, so the video decoding is timed
too (it happens once per session and camera).

    uv run python benchmarks/training.py --session /work/sessions/patch-21 \\
        --full-demo-session /work/sessions/full-21-obstacle [--cold] [--threads 2] [--torch-threads 1]
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

TARGET_S = 300.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--session", type=Path, action="append", required=True)
    parser.add_argument("--full-demo-session", type=Path, action="append", default=[])
    parser.add_argument("--no-imitation", action="store_true", help="skip the imitation policy")
    parser.add_argument("--cold", action="store_true", help="remove the sessions' frame caches first")
    parser.add_argument("--threads", type=int, default=2, help="processes of the grid searches and CV folds (default 2)")
    parser.add_argument("--torch-threads", type=int, default=None, help="torch threads (default: --threads; 1 on a machine others load)")
    parser.add_argument("--json", type=Path, default=None, help="also write the timings here")
    parser.add_argument("--out", type=Path, default=None, help="keep the bundle here (a new directory; default: a temporary one, removed)")
    args = parser.parse_args()
    from patchdata._runtime import limit_threads

    limit_threads(args.torch_threads or args.threads)
    import torch

    from trainers.frames import CACHE_DIR
    from trainers.sessions import open_sessions
    from trainers.jobs import Jobs
    from trainers.train import train_all

    if args.cold:
        for root in args.session + args.full_demo_session:
            shutil.rmtree(root / CACHE_DIR, ignore_errors=True)
    refs = open_sessions(args.session)
    full = open_sessions(args.full_demo_session) if args.full_demo_session else []
    out = args.out or Path(tempfile.mkdtemp(prefix="bench-train-")) / "hybrid"
    from trainers.progress import tree_cpu_seconds

    started, cpu = time.perf_counter(), tree_cpu_seconds()
    path, timings = train_all(refs, full, Jobs().with_jobs(args.threads), out, progress=False, imitation=not args.no_imitation)
    wall = time.perf_counter() - started
    total_cpu = tree_cpu_seconds() - cpu
    from patchdata.models.bundle import read_metrics

    print(
        f"train all on {', '.join(r.name for r in refs + full)} ({sum(len(r.episodes) for r in refs)} patch episodes, "
        f"{sum(len(r.demo_episodes) for r in refs)} demos; {torch.get_num_threads()} torch threads, {args.threads} processes for grid searches and folds)"
    )
    print(f"{'model':<14}{'wall s':>10}{'CPU s':>10}")
    for name, t in timings.items():
        if name == "total":
            continue
        extra = ""
        if name == "imitation":
            m = read_metrics(path / "imitation")
            if "cpu_s" in m:
                extra = f"   (lerobot subprocess: {m['wall_s']:.1f} s wall, {m['cpu_s']:.1f} s CPU)"
        print(f"{name:<14}{t['wall_s']:>10.1f}{t['cpu_s']:>10.1f}{extra}")
    print(f"{'total':<14}{wall:>10.1f}{total_cpu:>10.1f}   (bundle writing included)")
    print(f"total / target {TARGET_S:.0f} s = {wall / TARGET_S:.2f}")
    if args.json:
        args.json.write_text(json.dumps({"timings": timings, "wall_s": wall, "cpu_s": total_cpu, "target_s": TARGET_S}, indent=2))
    if args.out is None:
        shutil.rmtree(out.parent, ignore_errors=True)


if __name__ == "__main__":
    main()
