"""Time of `patchdata train all` per model on a recorded session, CPU seconds beside wall.

Runs :func:`trainers.train.train_all` once (the code path of ``patchdata train all``) on a
patch session and, when given, a full-demo session, and prints per model the wall and CPU
seconds of this process (a lerobot policy runs in a subprocess: its CPU time is counted from
the child's resource usage), the total, and the ratio of the total to the 5-minute target.
``--cold`` removes the session's decoded-frame cache first, so the video decoding is timed
too (it happens once per session and camera).

    uv run python benchmarks/training.py --session /work/sessions/patch-21 \\
        --full-demo-session /work/sessions/full-21-obstacle [--cold] [--threads 2]
"""

from __future__ import annotations

import argparse
import json
import os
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
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None, help="also write the timings here")
    args = parser.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", str(args.threads))
    os.environ.setdefault("MKL_NUM_THREADS", str(args.threads))
    import torch

    torch.set_num_threads(args.threads)
    from trainers.frames import CACHE_DIR
    from trainers.sessions import open_sessions
    from trainers.train import Jobs, train_all

    if args.cold:
        for root in args.session + args.full_demo_session:
            shutil.rmtree(root / CACHE_DIR, ignore_errors=True)
    refs = open_sessions(args.session)
    full = open_sessions(args.full_demo_session) if args.full_demo_session else []
    out = Path(tempfile.mkdtemp(prefix="bench-train-")) / "hybrid"
    started, cpu = time.perf_counter(), time.process_time()
    children = os.times()
    path, timings = train_all(refs, full, Jobs(), out, progress=False, imitation=not args.no_imitation)
    wall = time.perf_counter() - started
    after = os.times()
    own_cpu = time.process_time() - cpu
    child_cpu = (after.children_user - children.children_user) + (after.children_system - children.children_system)
    from patchdata.models.bundle import read_metrics

    print(f"train all on {', '.join(r.name for r in refs + full)} ({sum(len(r.episodes) for r in refs)} patch episodes, "
          f"{sum(len(r.demo_episodes) for r in refs)} demos; {torch.get_num_threads()} torch threads)")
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
    print(f"{'total':<14}{wall:>10.1f}{own_cpu + child_cpu:>10.1f}   (bundle writing included)")
    print(f"total / target {TARGET_S:.0f} s = {wall / TARGET_S:.2f}")
    if args.json:
        args.json.write_text(json.dumps({"timings": timings, "wall_s": wall, "cpu_s": own_cpu + child_cpu, "target_s": TARGET_S}, indent=2))
    shutil.rmtree(out.parent, ignore_errors=True)


if __name__ == "__main__":
    main()
