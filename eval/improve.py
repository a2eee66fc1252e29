"""The data-centric loop as one command: record, train, evaluate, suggest or correct, repeat.

One *line* is a strategy for spending a person's demonstrations; each of its *rounds* trains
the hybrid's models on the data so far and evaluates the hybrid on the same (trial, seed)
pairs, so the lines' points are paired. Every line starts from the same bundle: the first
``demos[0]`` demonstrations of the base session, the paper's collection (the planner runs the
trials in order and the expert demonstrates wherever it fails). Then, for each later total in
``demos``:

- ``random`` (the paper's collection): the first N demonstrations of the base session.
- ``suggest``: ``patchdata suggest`` with the previous round's bundle and evaluation picks
  (trial, seed) pairs for the missing demonstrations, the recorder records exactly them, and
  the new session joins the training data (a suggested episode gives a demonstration only
  where the planner fails, so a round may fall short; the next round asks for the rest).
- ``corrections`` (DAgger): the base session's first N demonstrations, plus a corrections
  session recorded with the previous round's bundle on the trials its evaluation missed
  (the observation-only demonstrator labels every state the learned skill visits).

Everything lands in ``OUT/<strategy>/round-K/`` (plan.json, session/, models/, eval/) and
the rows in ``OUT/improve.json``, ``OUT/improve.md`` and ``OUT/improve.png`` (success against
demonstrations, one line per strategy, 95 % Wilson intervals, the paper's points). A run
that stops resumes where it stopped: finished bundles, sessions and episodes are kept.

Usage::

    config = ImproveConfig(strategies=("random", "suggest"), demos=(1, 5, 10))
    rows = improve(Path("datasets/patch-24"), Path("runs/improve"), config)
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from patchdata.config import DictConfig
from patchdata.files import atomic_write

if TYPE_CHECKING:
    from trainers.jobs import Jobs
    from trainers.sessions import SessionRef

STRATEGIES = ("random", "suggest", "corrections")
"""The lines :func:`improve` can draw (module docstring)."""

CORRECTIONS_SEED_BASE = 5000
"""Recording seed of a corrections round: ``5000 + 10 * round + seed`` (away from the base session's)."""


class ImproveError(ValueError):
    """A loop that cannot run as asked (one line, naming the fix)."""


@dataclass(frozen=True)
class ImproveConfig(DictConfig):
    """What every line of one ``patchdata improve`` run shares (saved in ``OUT/improve-config.json``)."""

    strategies: tuple[str, ...] = ("suggest",)
    demos: tuple[int, ...] = (1, 5, 10)
    """Demonstration totals of the rounds, increasing; the first is every line's start."""
    corrections: int = 7
    """Corrections episodes a ``corrections`` round records (on the trials last evaluated as missed)."""
    eval_trials: tuple[int, ...] = tuple(range(21))
    eval_seeds: tuple[int, ...] = (0, 1)
    camera_size: int = 64
    seed: int = 0
    """Training seed and ``suggest``'s candidate seed."""
    workers: int = 2
    task: str = "shape-insertion-v0"

    def __post_init__(self) -> None:
        bad = [s for s in self.strategies if s not in STRATEGIES]
        if bad or not self.strategies:
            raise ImproveError(f"unknown strategy {','.join(bad) or '(none)'}; choose from {', '.join(STRATEGIES)}")
        if not self.demos or any(d < 1 for d in self.demos) or list(self.demos) != sorted(set(self.demos)):
            raise ImproveError(f"--demos {','.join(map(str, self.demos))} is invalid; give increasing totals of 1 or more, e.g. 1,5,10")
        if self.corrections < 1 or self.workers < 1:
            raise ImproveError("--corrections and --workers must be at least 1")


@dataclass
class RoundRow:
    """One evaluated round of one line."""

    strategy: str
    round: int
    demos: int
    corrections_episodes: int
    corrected_frames: int
    sessions: list[str]
    bundle: str
    success: int
    partial: int
    failure: int
    episodes: int
    success_ci95: list[float]
    wall_s: float
    cpu_s: float

    def to_dict(self) -> dict:
        """JSON form."""
        return dict(self.__dict__)


def _cpu_s() -> float:
    from trainers.progress import tree_cpu_seconds

    return tree_cpu_seconds()


def paper_curve() -> dict[int, int]:
    """The paper's hybrid successes of 21 by demonstrations (Fig. 6), from :data:`eval.report.PAPER`."""
    from eval.report import PAPER

    out = {}
    for (task, obstacle, condition), row in PAPER.items():
        if task == "shape-insertion" and not obstacle and condition.startswith("hybrid-"):
            out[int(condition.split("-")[1])] = row["success"]
    return dict(sorted(out.items()))


def _refs(sessions: list[Path]) -> list["SessionRef"]:
    from trainers.sessions import open_sessions

    return open_sessions(sessions)


def demo_count(sessions: list[Path]) -> int:
    """Demonstrations the sessions hold (corrections episodes are not demonstrations)."""
    return sum(len(r.demo_episodes) for r in _refs(sessions))


def train_round(sessions: list[Path], n_demos: int, out: Path, jobs: "Jobs | None" = None, seed: int = 0) -> Path:
    """``train all --demos n_demos`` on ``sessions`` (their demonstrations in session order),
    without the baselines, with ``jobs`` (a :class:`trainers.jobs.Jobs`; default its defaults
    with ``seed``); an existing bundle at ``out`` is kept (resume)."""
    if (out / "config.json").exists():
        return out
    from trainers.jobs import Jobs
    from trainers.train import train_all

    jobs = Jobs().with_seed(seed) if jobs is None else jobs
    bundle, _ = train_all(_refs(sessions), [], jobs, out, n_demos=n_demos, progress=False, imitation=False, paper_skill=False)
    return bundle


def evaluate_round(bundle: Path, out: Path, config: ImproveConfig, on_episode: Callable[[dict], None] | None = None) -> dict:
    """The hybrid on the evaluation pairs (resumes); returns its results row."""
    from eval.protocol import EvalConfig, cells_for, collect, run_cells
    from eval.report import write_results

    cells = cells_for(config.task, False, ["hybrid"])
    eval_config = EvalConfig(trials=config.eval_trials, seeds=config.eval_seeds, models=str(bundle), camera_size=config.camera_size)
    run_cells(out, cells, eval_config, workers=config.workers, on_episode=on_episode)
    rows = collect(out, cells, eval_config)
    write_results(out, rows, eval_config.to_dict())
    return rows[0]


def missed_trials(row: dict, limit: int) -> tuple[int, ...]:
    """Up to ``limit`` trials of an evaluated hybrid row, the most missed first (failure 1,
    partial 0.5 per episode; ties by trial); all missed trials when fewer."""
    score: dict[int, float] = {}
    for e in row["episodes"]:
        score[e["trial"]] = score.get(e["trial"], 0.0) + {"failure": 1.0, "partial": 0.5}.get(e["outcome"], 0.0)
    ranked = sorted((t for t, s in score.items() if s > 0), key=lambda t: (-score[t], t))
    return tuple(ranked[:limit])


def record_suggested(
    bundle: Path,
    sessions: list[Path],
    eval_dir: Path,
    budget: int,
    out: Path,
    config: ImproveConfig,
    on_episode: Callable | None = None,
    log: Callable[[str], None] = print,
) -> Path | None:
    """Suggest ``budget`` pairs with ``bundle`` and its evaluation (each pick logged with its
    reason), record them into ``out/session``; None when nothing scores above 0."""
    from eval.suggest import SuggestConfig, suggest
    from eval.suggest_inputs import load_scoring_models, open_inputs
    from recorders.config import RecorderConfig
    from recorders.plan_file import read_plan, write_plan
    from recorders.record import record_session

    plan_path = out / "plan.json"
    if not plan_path.exists():
        inputs = open_inputs(bundle, sessions, eval_dir)
        result = suggest(inputs, SuggestConfig(budget=budget, seed=config.seed), models=load_scoring_models(inputs.bundle))
        if not result.picks:
            return None
        for i, c in enumerate(result.picks, 1):
            log(f"   {i:>2}. {c.why()}")
        write_plan(plan_path, result.recording_plan(inputs))
    plan = read_plan(plan_path)
    root = out / "session"
    from patchdata.tasks import spec

    recorder = RecorderConfig(
        task=config.task,
        episodes=len(plan.episodes),
        camera_size=config.camera_size,
        seed=config.seed,
        expert=spec(config.task).default_expert,
        plan=plan.episodes,
    )
    record_session(root, recorder, resume=root.exists(), workers=config.workers, on_episode=on_episode)
    return root


def record_corrections_round(
    bundle: Path, trials: tuple[int, ...], episodes: int, seed: int, out: Path, config: ImproveConfig, on_episode: Callable | None = None
) -> Path:
    """A corrections session of ``episodes`` episodes on ``trials`` (cycled) driven by ``bundle``."""
    from eval.corrections import record_corrections
    from recorders.config import RecorderConfig

    root = out / "session"
    recorder = RecorderConfig(
        task=config.task,
        episodes=episodes,
        camera_size=config.camera_size,
        seed=seed,
        expert="observed",
        noise=0.0,
        mode="corrections",
        models=str(bundle),
        trials=trials,
    )
    record_corrections(root, recorder, resume=root.exists(), workers=config.workers, on_episode=on_episode)
    return root


def _row(strategy: str, k: int, n_demos: int, sessions: list[Path], bundle: Path, row: dict, started: float, cpu0: float) -> RoundRow:
    s = row["summary"]
    corr_eps, corr_frames = corrections_stats(bundle)
    return RoundRow(
        strategy,
        k,
        n_demos,
        corr_eps,
        corr_frames,
        [str(p) for p in sessions],
        str(bundle),
        s["success"],
        s["partial"],
        s["failure"],
        s["episodes"],
        s["success_ci95"],
        round(time.perf_counter() - started, 1),
        round(_cpu_s() - cpu0, 1),
    )


def start_round(
    base: Path,
    out: Path,
    config: ImproveConfig,
    log: Callable[[str], None] = print,
    on_episode: Callable[[dict], None] | None = None,
    jobs: "Jobs | None" = None,
) -> tuple[RoundRow, dict]:
    """Round 0, every line's start: the first ``demos[0]`` demonstrations of ``base``."""
    started, cpu0 = time.perf_counter(), _cpu_s()
    rdir = out / "round-0"
    n = config.demos[0]
    log(f"[start] train on the first {n} demonstration(s) of {base}")
    bundle = train_round([base], n, rdir / "models", jobs, config.seed)
    log(f"[start] evaluate the hybrid on {len(config.eval_trials)} trials x {len(config.eval_seeds)} seeds")
    row = evaluate_round(bundle, rdir / "eval", config, on_episode)
    result = _row("start", 0, n, [base], bundle, row, started, cpu0)
    log(f"[start] {n} demonstration(s): success {result.success}/{result.episodes}")
    return result, row


def run_line(
    strategy: str,
    base: Path,
    out: Path,
    config: ImproveConfig,
    start: tuple[RoundRow, dict],
    log: Callable[[str], None] = print,
    on_episode: Callable[[dict], None] | None = None,
    jobs: "Jobs | None" = None,
) -> list[RoundRow]:
    """Rounds 1, 2, ... of one strategy's line from the shared ``start`` (module docstring).
    ``base`` must hold ``max(config.demos)`` demonstrations for ``random`` and ``corrections``
    (:func:`improve` checks it before anything runs)."""
    first, start_eval = start
    rows = [RoundRow(**{**first.to_dict(), "strategy": strategy})]
    extra: list[Path] = []  # sessions recorded by this line, newest first (their demonstrations come first)
    bundle, row, eval_dir = Path(first.bundle), start_eval, out / "round-0" / "eval"
    have = 0  # demonstrations of this line's own sessions
    for k, target in enumerate(config.demos[1:], 1):
        started, cpu0 = time.perf_counter(), _cpu_s()
        rdir = out / strategy / f"round-{k}"
        rdir.mkdir(parents=True, exist_ok=True)
        if strategy == "suggest":
            budget = target - (have + config.demos[0])
            session = None
            if budget >= 1:
                log(f"[{strategy} {k}] suggest {budget} pair(s) with the last bundle and its evaluation, then record them")
                session = record_suggested(bundle, [*extra, base], eval_dir, budget, rdir, config, on_episode, log)
            if session is not None:
                extra.insert(0, session)
                have = demo_count(extra)
            n_demos = have + config.demos[0]
        else:
            n_demos = target
        if strategy == "corrections":
            trials = missed_trials(row, config.corrections) or tuple(config.eval_trials)
            log(f"[{strategy} {k}] {config.corrections} corrections episodes with the last bundle on trials {','.join(map(str, trials))}")
            seed = CORRECTIONS_SEED_BASE + 10 * k + config.seed
            extra.insert(0, record_corrections_round(bundle, trials, config.corrections, seed, rdir, config, on_episode))
        sessions = [*extra, base]
        log(f"[{strategy} {k}] train on {n_demos} demonstrations" + (f" + {len(extra)} corrections session(s)" if strategy == "corrections" else ""))
        bundle = train_round(sessions, n_demos, rdir / "models", jobs, config.seed)
        log(f"[{strategy} {k}] evaluate the hybrid on {len(config.eval_trials)} trials x {len(config.eval_seeds)} seeds")
        eval_dir = rdir / "eval"
        row = evaluate_round(bundle, eval_dir, config, on_episode)
        rows.append(_row(strategy, k, n_demos, sessions, bundle, row, started, cpu0))
        r = rows[-1]
        log(f"[{strategy} {k}] {n_demos} demonstrations: success {r.success}/{r.episodes}, partial {r.partial}, failure {r.failure}")
    return rows


def improve(
    base: Path,
    out: Path,
    config: ImproveConfig,
    log: Callable[[str], None] = print,
    on_episode: Callable[[dict], None] | None = None,
    jobs: "Jobs | None" = None,
) -> list[RoundRow]:
    """Every line of ``config.strategies`` from the shared start; writes OUT/improve.{json,md,png}.
    ``jobs`` (a :class:`trainers.jobs.Jobs`) trains every round (default: the defaults, ``config.seed``)."""
    base, out = Path(base), Path(out)
    held, needed = demo_count([base]), max(config.demos) if set(config.strategies) - {"suggest"} else config.demos[0]
    if needed > held:
        raise ImproveError(
            f"{base} holds {held} demonstrations, fewer than --demos asks ({needed}); record more episodes into it (`patchdata record --resume`)"
        )
    out.mkdir(parents=True, exist_ok=True)
    saved = out / "improve-config.json"
    doc = json.loads(json.dumps({**config.to_dict(), "base": str(base)}))
    if saved.exists():
        old = json.loads(saved.read_text())
        if {k: v for k, v in old.items() if k != "strategies"} != {k: v for k, v in doc.items() if k != "strategies"}:
            raise ImproveError(f"{out} holds a loop with other options ({saved}); resume it with the same options or choose another --out")
    atomic_write(saved, json.dumps(doc, indent=2))
    start = start_round(base, out, config, log, on_episode, jobs)
    rows: list[RoundRow] = []
    for strategy in config.strategies:
        rows += run_line(strategy, base, out, config, start, log, on_episode, jobs)
        write_improve(out, rows)
    return rows


def write_improve(out: Path, rows: list[RoundRow]) -> list[Path]:
    """OUT/improve.json, improve.md (a row per round) and improve.png."""
    from eval.metrics import wilson

    paths = [out / "improve.json", out / "improve.md"]
    atomic_write(paths[0], json.dumps([r.to_dict() for r in rows], indent=2))
    lines = [
        "| strategy | round | demonstrations | corrections episodes (frames) | success | 95 % | partial | failure | paper (of 21) | wall s | CPU s |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    curve = paper_curve()
    for r in rows:
        lo, hi = wilson(r.success, r.episodes)
        paper = curve.get(r.demos)
        lines.append(
            f"| {r.strategy} | {r.round} | {r.demos} | {r.corrections_episodes} ({r.corrected_frames}) | {r.success}/{r.episodes} | "
            f"{100 * lo:.0f}-{100 * hi:.0f} % | {r.partial} | {r.failure} | {'-' if paper is None else paper} | {r.wall_s:.0f} | {r.cpu_s:.0f} |"
        )
    atomic_write(paths[1], "\n".join(lines) + "\n")
    plot = improve_plot(rows, out / "improve.png")
    return paths + ([plot] if plot else [])


def improve_plot(rows: list[RoundRow], path: Path) -> Path | None:
    """Success rate against demonstrations, one line per strategy (95 % Wilson), the paper's points."""
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eval.metrics import wilson

    fig, ax = plt.subplots(figsize=(6, 4.2))
    labels = {"random": "paper's collection (first N failures)", "suggest": "suggested demonstrations", "corrections": "demonstrations + corrections (DAgger)"}
    for i, strategy in enumerate(dict.fromkeys(r.strategy for r in rows)):
        line = sorted((r for r in rows if r.strategy == strategy), key=lambda r: r.demos)
        x = [r.demos * (1 + 0.04 * (i - 1)) for r in line]  # a small offset keeps the intervals apart
        y = [r.success / r.episodes for r in line]
        ci = [wilson(r.success, r.episodes) for r in line]
        ax.errorbar(
            x,
            y,
            yerr=[[v - lo for v, (lo, _) in zip(y, ci)], [hi - v for v, (_, hi) in zip(y, ci)]],
            marker="o",
            capsize=3,
            label=labels.get(strategy, strategy),
        )
    paper = paper_curve()
    ax.plot(list(paper), [v / 21 for v in paper.values()], "D--", color="black", label="paper (real robot, of 21)")
    ticks = sorted({r.demos for r in rows} | set(paper))
    ax.set_xscale("log")
    ax.set_xticks(ticks)
    ax.set_xticklabels([str(t) for t in ticks])
    ax.set_ylim(0, 1.05)
    ax.set_xlabel("expert demonstrations")
    ax.set_ylabel("hybrid success rate")
    ax.set_title(f"Hybrid success against demonstrations\n({rows[0].episodes} paired episodes a point, 95 % Wilson intervals)", fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def corrections_stats(bundle: Path) -> tuple[int, int]:
    """(corrections episodes, corrected frames) the bundle's skill was trained on (its metrics)."""
    path = Path(bundle) / "skill" / "metrics.json"
    metrics = json.loads(path.read_text()) if path.exists() else {}
    return int(metrics.get("corrected_episodes", 0)), int(metrics.get("corrected_frames", 0))
