"""One results set (results.md, .csv, .json and the plots) from evaluation runs of disjoint
seeds or of other conditions.

``patchdata eval --protocol paper`` takes about 12 minutes a seed on two cores; running the
seeds one at a time (each resumable on its own), and the slower baselines apart, then merging
them gives the two-seed tables and plots of docs/evaluation.md. A cell's episodes are
concatenated over the runs that hold it (no (trial, evaluation seed) pair twice) and its
summary (counts, Wilson intervals) recomputed from them:

    uv run python benchmarks/merge_results.py --out runs/protocol-s01 runs/protocol-s0 runs/protocol-s1 runs/baselines
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="`patchdata eval --out` directories (each with results.json)")
    parser.add_argument("--out", type=Path, required=True, help="a new directory for the merged results")
    args = parser.parse_args()
    if args.out.exists():
        parser.error(f"{args.out} exists; give a new --out")
    missing = [str(r) for r in args.runs if not (r / "results.json").is_file()]
    if missing:
        parser.error(f"no results.json in {', '.join(missing)}; give finished `patchdata eval --out` directories")
    docs = [json.loads((r / "results.json").read_text()) for r in args.runs]
    from eval.report import merged_rows

    try:
        rows = merged_rows(docs)
    except ValueError as exc:
        parser.error(str(exc))
    from eval.report import results_table, write_results

    config = {**docs[0]["config"], "seeds": [s for d in docs for s in d["config"].get("seeds", ())], "merged_from": [str(r) for r in args.runs]}
    args.out.mkdir(parents=True)
    paths = write_results(args.out, rows, config)
    print(results_table(rows))
    print(f"wrote {', '.join(str(p) for p in paths)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
