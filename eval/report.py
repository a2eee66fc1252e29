"""The results of an evaluation as files: results.md (the paper's table beside ours, row for
row), results.csv, results.json and plots (outcome bars with 95 % Wilson intervals; success
against the number of demonstrations with the paper's points).

Usage::

    rows = collect(out, cells, config)          # eval.protocol
    paths = write_results(out, rows, config)
    print(results_table(rows))
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

PAPER: dict[tuple[str, bool, str], dict] = {
    ("shape-insertion", False, "planner"): {"success": 1, "partial": 15, "failure": 5, "n": 21},
    ("shape-insertion", False, "dmp"): {"success": 4, "partial": 15, "failure": 5, "n": 21},
    ("shape-insertion", False, "hybrid"): {"success": 19, "partial": 2, "failure": 0, "n": 21, "note": "20 demonstrations"},
    ("shape-insertion", False, "hybrid-1"): {"success": 7, "n": 21},
    ("shape-insertion", False, "hybrid-5"): {"success": 15, "n": 21},
    ("shape-insertion", False, "hybrid-10"): {"success": 16, "n": 21},
    ("shape-insertion", False, "hybrid-20"): {"success": 19, "n": 21},
    ("shape-insertion", True, "planner"): {"hit_obstacle": 2, "n": 21, "note": "only the hits are reported"},
    ("shape-insertion", True, "dmp"): {"hit_obstacle": 13, "n": 21, "note": "only the hits are reported"},
    ("shape-insertion", True, "hybrid"): {"success": 16, "partial": 3, "failure": 2, "hit_obstacle": 2, "n": 21},
    ("door-opening", False, "planner"): {"success": 10, "partial": 0, "failure": 0, "n": 10, "unexpected_transitions": 0},
}
"""The paper's real-robot results (section V-B/V-C), by (task name, obstacle, condition)."""


def paper_row(row: dict) -> dict | None:
    """The paper's result for a results row, if it reports one."""
    return PAPER.get((row["task"].rsplit("-v", 1)[0], bool(row["obstacle"]), row["condition"]))


def _count(s: dict, k: str) -> str:
    n = s["episodes"]
    if not n:
        return "-"
    lo, hi = s[f"{k}_ci95"]
    return f"{s[k]}/{n} ({100 * lo:.0f}-{100 * hi:.0f}%)"


def _paper_cell(p: dict | None, k: str) -> str:
    if p is None or k not in p:
        return "-"
    return f"{p[k]}/{p['n']}"


def cell_label(row: dict) -> str:
    """A row's name, marked where a scripted expert acts (not learned) or reads the true state."""
    if row.get("deployable") is False:
        return f"{row['key']} (diagnostic: reads the true state, not deployable)"
    if row.get("learned") is False:
        return f"{row['key']} (diagnostic: scripted, not learned)"
    return row["key"]


def results_table(rows: list[dict]) -> str:
    """The markdown table: ours (counts with 95 % Wilson intervals) beside the paper's."""
    head = (
        "| cell | success | partial | failure | hit obstacle | unexpected | predicted / hand-overs | s/episode "
        "| paper success | paper partial | paper failure | paper hits |"
    )
    lines = [head, "|" + "|".join(["---"] * (head.count("|") - 1)) + "|"]
    for row in rows:
        s, p = row["summary"], paper_row(row)
        lines.append(
            f"| {cell_label(row)} | {_count(s, 'success')} | {_count(s, 'partial')} | {_count(s, 'failure')} "
            f"| {s['hit_obstacle']} | {s['unexpected_transitions']} | {s['predicted_failures']} / {s['handovers']} "
            f"| {s['mean_time_s'] if s['mean_time_s'] is not None else '-'} "
            f"| {_paper_cell(p, 'success')} | {_paper_cell(p, 'partial')} | {_paper_cell(p, 'failure')} | {_paper_cell(p, 'hit_obstacle')} |"
        )
    return "\n".join(lines)


def merged_rows(docs: list[dict]) -> list[dict]:
    """Every cell of the results documents, in order of first appearance, with the episodes of
    every document that holds it and a summary recomputed over them; ValueError if a cell would
    hold one (trial, evaluation seed) twice."""
    from eval.metrics import summarize

    cells: dict[str, dict] = {}
    episodes: dict[str, list[dict]] = {}
    for doc in docs:
        for cell in doc["cells"]:
            cells.setdefault(cell["key"], {k: v for k, v in cell.items() if k != "paper"})
            episodes.setdefault(cell["key"], []).extend(doc["episodes"][cell["key"]])
    for key, eps in episodes.items():
        pairs = [(e.get("trial"), e.get("eval_seed")) for e in eps]
        if len(pairs) != len(set(pairs)):
            raise ValueError(f"{key}: the runs share (trial, evaluation seed) pairs; merge runs of disjoint seeds or of other cells")
    return [{**cell, "episodes": episodes[key], "summary": summarize(episodes[key])} for key, cell in cells.items()]


def write_results(out: Path, rows: list[dict], config_doc: dict, notes: str = "") -> list[Path]:
    """Write results.md, results.csv, results.json and the plots; returns the paths."""
    out = Path(out)
    (out / "plots").mkdir(parents=True, exist_ok=True)
    doc = {
        "config": config_doc,
        "cells": [{k: v for k, v in row.items() if k != "episodes"} | {"paper": paper_row(row)} for row in rows],
        "episodes": {row["key"]: row["episodes"] for row in rows},
    }
    (out / "results.json").write_text(json.dumps(doc, indent=1, default=str))
    fields = [
        "key",
        "task",
        "obstacle",
        "condition",
        "kind",
        "demos",
        "variant",
        "learned",
        "deployable",
        "episodes",
        "success",
        "partial",
        "failure",
        "success_rate",
        "success_ci95_lo",
        "success_ci95_hi",
        "hit_obstacle",
        "no_plan",
        "unexpected_transitions",
        "handovers",
        "predicted_failures",
        "mean_time_s",
        "paper_success",
        "paper_partial",
        "paper_failure",
        "paper_hit_obstacle",
    ]
    with open(out / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        for row in rows:
            s, p = row["summary"], paper_row(row) or {}
            writer.writerow(
                {
                    "key": row["key"],
                    "task": row["task"],
                    "obstacle": row["obstacle"],
                    "condition": row["condition"],
                    "kind": row["kind"],
                    "demos": row["demos"],
                    "variant": row.get("variant"),
                    "learned": row.get("learned", True),
                    "deployable": row.get("deployable", True),
                    "episodes": s["episodes"],
                    "success": s["success"],
                    "partial": s["partial"],
                    "failure": s["failure"],
                    "success_rate": s["success_rate"],
                    "success_ci95_lo": s["success_ci95"][0],
                    "success_ci95_hi": s["success_ci95"][1],
                    "hit_obstacle": s["hit_obstacle"],
                    "no_plan": s["no_plan"],
                    "unexpected_transitions": s["unexpected_transitions"],
                    "handovers": s["handovers"],
                    "predicted_failures": s["predicted_failures"],
                    "mean_time_s": s["mean_time_s"],
                    "paper_success": p.get("success"),
                    "paper_partial": p.get("partial"),
                    "paper_failure": p.get("failure"),
                    "paper_hit_obstacle": p.get("hit_obstacle"),
                }
            )
    md = [
        "# Evaluation results",
        "",
        f"Seeds {config_doc.get('seeds')}, trials {config_doc.get('trials') or 'all'}; "
        "counts with 95 % Wilson intervals of the rate; the paper's real-robot counts beside them.",
        "",
        results_table(rows),
        "",
    ]
    if notes:
        md += [notes, ""]
    md += ["![outcomes](plots/outcomes.png)", ""]
    plots = [outcome_plot(rows, out / "plots" / "outcomes.png")]
    sweep = demos_plot(rows, out / "plots" / "success_vs_demos.png")
    if sweep is not None:
        plots.append(sweep)
        md += ["![success against demonstrations](plots/success_vs_demos.png)", ""]
    (out / "results.md").write_text("\n".join(md))
    return [out / "results.md", out / "results.csv", out / "results.json", *plots]


def outcome_plot(rows: list[dict], path: Path) -> Path:
    """Stacked outcome rates per cell, with the 95 % Wilson interval of the success rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [row["key"] for row in rows]
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(rows) + 2), 4.2))
    bottom = [0.0] * len(rows)
    colours = {"success": "#3a923a", "partial": "#e0a030", "failure": "#c03b3b"}
    for k in ("success", "partial", "failure"):
        values = [row["summary"][f"{k}_rate"] or 0.0 for row in rows]
        ax.bar(labels, values, bottom=bottom, color=colours[k], label=k)
        bottom = [b + v for b, v in zip(bottom, values)]
    rates = [row["summary"]["success_rate"] or 0.0 for row in rows]
    lo = [r - row["summary"]["success_ci95"][0] for r, row in zip(rates, rows)]
    hi = [row["summary"]["success_ci95"][1] - r for r, row in zip(rates, rows)]
    ax.errorbar(labels, rates, yerr=[lo, hi], fmt="none", ecolor="black", capsize=4, label="success 95 % CI")
    labelled = False
    for i, row in enumerate(rows):
        p = paper_row(row)
        if p and "success" in p:
            ax.plot(i, p["success"] / p["n"], marker="D", color="black", markersize=6, linestyle="none", label=None if labelled else "paper success")
            labelled = True
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("fraction of episodes")
    ax.set_title("Outcomes per condition")
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    plt.setp(ax.get_xticklabels(), rotation=30, ha="right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def demos_plot(rows: list[dict], path: Path) -> Path | None:
    """Success rate of the hybrid against the number of demonstrations, with the paper's."""
    sweep = sorted((row["demos"], row) for row in rows if row["kind"] == "hybrid" and row["demos"] and not row["obstacle"])
    if not sweep:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    demos = [d for d, _ in sweep]
    rates = [row["summary"]["success_rate"] or 0.0 for _, row in sweep]
    lo = [r - row["summary"]["success_ci95"][0] for r, (_, row) in zip(rates, sweep)]
    hi = [row["summary"]["success_ci95"][1] - r for r, (_, row) in zip(rates, sweep)]
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.errorbar(demos, rates, yerr=[lo, hi], marker="o", capsize=4, label="this simulation (95 % CI)")
    paper = [(d, PAPER[("shape-insertion", False, f"hybrid-{d}")]) for d in demos if ("shape-insertion", False, f"hybrid-{d}") in PAPER]
    if paper:
        ax.plot([d for d, _ in paper], [p["success"] / p["n"] for _, p in paper], marker="D", color="black", linestyle="--", label="paper (real robot)")
    ax.set_xscale("log")
    ax.set_xticks(demos)
    ax.set_xticklabels([str(d) for d in demos])
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("demonstrations")
    ax.set_ylabel("success rate")
    ax.set_title("Hybrid: success against demonstrations")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
