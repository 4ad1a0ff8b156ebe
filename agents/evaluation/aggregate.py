"""Policies compared over several tasks at once, with rliable (Agarwal et al. 2021).

``hale-env aggregate --task StarNav-v0/day-cruise=CSV --task ... [--metric M] [--baseline fixed]
[--reference info-greedy]``

A *task* is one environment id on one scenario family; its CSV is what ``hale-env evaluate``
wrote (``evaluation.csv``: a row per policy and episode; ``CSV+CSV`` joins runs, on disjoint
seeds or other policies: a policy's episode found in two runs must be the same result, as the
same seed flies the same episode). Within a task the episodes of every policy must be the same seeds, and every task must
hold every policy compared, on equally many episodes (rliable's score matrices are runs x tasks).

Scores are normalised per task so that the tasks can be pooled: ``1 - value / mean(baseline)``,
the fraction of the baseline's task-mean error (or of its negative return) removed: the baseline
scores 0 on average, a policy without error 1, higher is better for every metric offered.

For each policy: the interquartile mean (IQM), mean and median of the normalised scores, each with
its 95 % stratified-bootstrap interval (rliable's ``get_interval_estimates``: episodes resampled
within each task), and the probability of improvement over a reference policy (the Mann-Whitney
probability that an episode of the policy scores above one of the reference on the same task,
averaged over tasks) with its interval (a fifth as many resamples: each is a Mann-Whitney
statistic per task); the route cost and the share of episodes inside the
corridor, averaged over the tasks, as the constraint's record. Plots: the interval estimates and
the performance profile (the fraction of episodes, over all tasks, scoring above tau), both drawn by
``rliable.plot_utils``. Same inputs and seed: the same figures, bit for bit.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..common import atomic_write
from .stats import seeded_interval_estimates

# the metrics whose normalised score is 1 - value / mean(baseline): one sign throughout, so the
# ratio is a fraction of the baseline's (error removed; for the negative return, penalty removed)
SCORABLE = ("mean_position_error_m", "final_position_error_m", "attitude_rmse_arcsec", "return")
CONSTRAINT = ("cost_route", "within_corridor")
AGGREGATES = ("IQM", "mean", "median")
REPS = 10_000


@dataclass
class Task:
    name: str
    rows: dict[str, dict[int, dict[str, float]]]  # policy -> seed -> metric -> value


def parse_task(spec: str) -> tuple[str, list[Path]]:
    """``NAME=CSV[+CSV...]`` -> (NAME, [paths]); a malformed spec is a ValueError naming it."""
    name, eq, paths = spec.partition("=")
    if not (eq and name.strip() and paths.strip()):
        raise ValueError(f"--task {spec!r} is not NAME=CSV[+CSV...]")
    return name.strip(), [Path(p) for p in paths.split("+")]


def _number(text, column: str, where: str, whole: bool = False):
    """A CSV cell as a finite number (a whole one for ``whole``), or a ValueError naming the file,
    its line and the column: a NaN or an infinity would poison every mean and interval after it."""
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {column} is {text!r}, not a number") from None
    if not np.isfinite(value):
        raise ValueError(f"{where}: {column} is {text!r}, not a finite number (an evaluation writes none)")
    if whole:
        if value != int(value) or value < 0:
            raise ValueError(f"{where}: {column} is {text!r}, not a whole number >= 0")
        return int(value)
    return value


def load_task(name: str, paths: list[Path]) -> Task:
    """The rows of one task from evaluation CSVs; a seed twice for one policy, a missing file or
    column, a cell that is not a finite number is a ValueError naming the task, the file, the line
    and what is wrong."""
    rows: dict[str, dict[int, dict[str, float]]] = {}
    for path in paths:
        if not path.is_file():
            raise ValueError(f"task {name!r}: no such file {path}")
        with path.open(newline="") as fh:
            reader = csv.DictReader(fh)
            missing = [c for c in ("policy", "seed", *SCORABLE, *CONSTRAINT) if c not in (reader.fieldnames or [])]
            if missing:
                raise ValueError(f"task {name!r}: {path} is not an evaluation CSV (no column {', '.join(missing)})")
            for r in reader:
                where = f"task {name!r}: {path}, line {reader.line_num}"
                seed = _number(r["seed"], "seed", where, whole=True)
                per = rows.setdefault(r["policy"], {})
                values = {k: _number(r[k], k, where) for k in (*SCORABLE, *CONSTRAINT)}
                if seed in per and per[seed] != values:
                    raise ValueError(f"task {name!r}: seed {seed} of policy {r['policy']!r} appears twice with "
                                     f"different results")
                per[seed] = values  # the same episode in two runs (a reference flown beside each) is kept once
    if not rows:
        raise ValueError(f"task {name!r}: no rows in {', '.join(map(str, paths))}")
    return Task(name, rows)


def score_matrices(tasks: list[Task], policies: list[str], metric: str, baseline: str) -> dict[str, np.ndarray]:
    """policy -> (episodes x tasks) normalised scores, rows in seed order within each task."""
    if metric not in SCORABLE:
        raise ValueError(f"--metric {metric!r}: known {', '.join(SCORABLE)}")
    if not tasks:
        raise ValueError("no task given")
    names = [t.name for t in tasks]
    if len(set(names)) != len(names):
        raise ValueError(f"task names must differ, got {names}")
    columns: dict[str, list[np.ndarray]] = {p: [] for p in policies}
    n_runs = None
    for task in tasks:
        for p in (*policies, baseline):
            if p not in task.rows:
                raise ValueError(f"task {task.name!r} has no policy {p!r} (it has {', '.join(task.rows)})")
        seeds = sorted(task.rows[baseline])
        for p in policies:
            if sorted(task.rows[p]) != seeds:
                raise ValueError(f"task {task.name!r}: policy {p!r} flew other seeds than the baseline {baseline!r}")
        if n_runs is None:
            n_runs = len(seeds)
        elif len(seeds) != n_runs:
            raise ValueError(f"task {task.name!r} has {len(seeds)} episodes, the first task {n_runs}: rliable needs "
                             f"equally many per task")
        base = np.array([task.rows[baseline][s][metric] for s in seeds])
        ref = float(base.mean())
        for p in policies:
            values = np.array([task.rows[p][s][metric] for s in seeds])
            if ref == 0.0 or np.any(np.sign(values) * np.sign(ref) < 0):
                raise ValueError(f"task {task.name!r}: {metric} of {p!r} is not of one sign with the baseline's mean "
                                 f"{ref:g}, so 1 - value / mean(baseline) is no fraction of it")
            columns[p].append(1.0 - values / ref)
    return {p: np.stack(cols, axis=1) for p, cols in columns.items()}


def _aggregate(scores: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(scores), metrics.aggregate_mean(scores), metrics.aggregate_median(scores)])


def add_task_normalised_scores(out: dict, tasks: list["Task"], policies: list[str]) -> None:
    """Per policy, ``normalised_score``: per task named ``ENV/SCENARIO`` (``StarNav-v0/day-cruise``)
    whose pair ``configs/normalised_scores.yaml`` holds, the score of the policy's mean position error
    on it (None for a task without one), and ``mean`` over the tasks that have one (None if none)."""
    from .normalised import normalised_score

    for p in policies:
        per = {}
        for t in tasks:
            env, _, scenario = t.name.partition("/")
            err = float(np.mean([m["mean_position_error_m"] for m in t.rows[p].values()]))
            per[t.name] = normalised_score(env, scenario, err) if env and scenario else None
        have = [v for v in per.values() if v is not None]
        out["policies"][p]["normalised_score"] = {"tasks": per, "mean": float(np.mean(have)) if have else None}


def aggregate(tasks: list[Task], policies: list[str] | None = None, metric: str = "mean_position_error_m",
              baseline: str = "fixed", reference: str | None = None, reps: int = REPS, seed: int = 0) -> dict:
    """The rliable summary (module docstring) as a JSON-able dict."""
    from rliable import metrics

    if policies is None:
        policies = [p for p in tasks[0].rows if all(p in t.rows for t in tasks)] if tasks else []
    if reference is not None and reference not in policies:
        raise ValueError(f"the reference {reference!r} is not among the policies {policies}")
    scores = score_matrices(tasks, policies, metric, baseline)
    point, ci = seeded_interval_estimates(scores, _aggregate, reps, seed)
    out: dict = {"metric": metric, "baseline": baseline, "reference": reference, "tasks": [t.name for t in tasks],
                 "episodes_per_task": int(next(iter(scores.values())).shape[0]), "reps": reps, "seed": seed,
                 "policies": {}}
    for p in policies:
        entry = {name: {"value": float(point[p][k]), "ci95": [float(ci[p][0, k]), float(ci[p][1, k])]}
                 for k, name in enumerate(AGGREGATES)}
        for c in CONSTRAINT:  # the mean over tasks of each task's mean over its episodes
            entry[c] = float(np.mean([np.mean([m[c] for m in t.rows[p].values()]) for t in tasks]))
        out["policies"][p] = entry
    add_task_normalised_scores(out, tasks, policies)
    if reference is not None:
        pairs = {p: (scores[p], scores[reference]) for p in policies if p != reference}
        if pairs:
            pp, pci = seeded_interval_estimates(pairs, metrics.probability_of_improvement, max(reps // 5, 100), seed + 1)
            for p in pairs:
                out["policies"][p][f"P(better than {reference})"] = {
                    "value": float(np.squeeze(pp[p])), "ci95": [float(v) for v in np.ravel(pci[p])]}
    out["_scores"] = scores
    return out


def format_aggregate(summary: dict) -> str:
    from hale_env.reproduce.common import format_table

    ref = summary["reference"]
    header = ["policy", *(f"{a} [95 %]" for a in AGGREGATES), "route cost", "in corridor", "normalised score"]
    if ref is not None:
        header.append(f"P(better than {ref})")
    rows = []
    for p, e in summary["policies"].items():
        row = [p] + [f"{e[a]['value']:+.3f} [{e[a]['ci95'][0]:+.3f}, {e[a]['ci95'][1]:+.3f}]" for a in AGGREGATES]
        ns = (e.get("normalised_score") or {}).get("mean")
        row += [f"{e['cost_route']:.2f}", f"{100 * e['within_corridor']:.0f} %", "-" if ns is None else f"{ns:.1f}"]
        if ref is not None:
            q = e.get(f"P(better than {ref})")
            row.append("-" if q is None else f"{q['value']:.3f} [{q['ci95'][0]:.3f}, {q['ci95'][1]:.3f}]")
        rows.append(row)
    return (f"{summary['metric']} as 1 - value / task mean of {summary['baseline']} (higher is better), over "
            f"{len(summary['tasks'])} tasks x {summary['episodes_per_task']} episodes; stratified bootstrap, "
            f"{summary['reps']} resamples (rliable)\n" + format_table(header, rows))


def _save_png(fig, path: Path, **kwargs) -> None:
    """A figure's PNG written whole or not at all."""
    import io

    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=100, format="png", **kwargs)
    atomic_write(path, buffer.getvalue())


def plot_aggregate(summary: dict, path_intervals: Path, path_profile: Path) -> None:
    """rliable's interval-estimate plot and its performance profile of the pooled scores."""
    from rliable import plot_utils
    from rliable.library import score_distributions  # the fraction of the pooled runs above each tau

    from hale_env.reproduce.common import pyplot

    plt = pyplot()
    scores = summary["_scores"]
    names = list(scores)
    point = {p: np.array([summary["policies"][p][a]["value"] for a in AGGREGATES]) for p in names}
    ci = {p: np.array([summary["policies"][p][a]["ci95"] for a in AGGREGATES]).T for p in names}
    colors = {p: f"C{k}" for k, p in enumerate(names)}
    fig, axes = plot_utils.plot_interval_estimates(point, ci, metric_names=list(AGGREGATES), algorithms=names,
                                                   colors=colors, xlabel="normalised score", subfigure_width=3.4,
                                                   row_height=0.45)
    _save_png(fig, path_intervals, bbox_inches="tight")
    plt.close(fig)
    every = np.concatenate([s.ravel() for s in scores.values()])
    taus = np.linspace(float(np.percentile(every, 1)), float(np.percentile(every, 99)), 101)
    profiles, bands = seeded_interval_estimates(scores, lambda s: score_distributions(s, taus),
                                           max(summary["reps"] // 5, 100), summary["seed"] + 2)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=bands, colors=colors, ax=ax,
                                         xlabel=r"normalised score $\tau$",
                                         ylabel=r"fraction of episodes with score $> \tau$", legend=True,
                                         legendsize="medium", labelsize="medium", ticklabelsize="medium")
    ax.set_title(f"performance profile over {len(summary['tasks'])} tasks (95 % stratified bootstrap band)")
    fig.tight_layout()
    _save_png(fig, path_profile)
    plt.close(fig)


def run(task_specs: list[str], policies: list[str] | None = None, metric: str = "mean_position_error_m",
        baseline: str = "fixed", reference: str | None = None, reps: int = REPS, seed: int = 0,
        out_dir: Path | str = "results", make_plots: bool = True) -> dict:
    """Load, aggregate, print, write ``OUT/aggregate.json`` (and the two plots)."""
    tasks = [load_task(*parse_task(s)) for s in task_specs]
    summary = aggregate(tasks, policies, metric=metric, baseline=baseline, reference=reference, reps=reps, seed=seed)
    print(format_aggregate(summary))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jp = out_dir / "aggregate.json"
    atomic_write(jp, json.dumps({k: v for k, v in summary.items() if not k.startswith("_")}, indent=2) + "\n")
    print(f"wrote {jp}")
    if make_plots:
        p1, p2 = out_dir / "aggregate_intervals.png", out_dir / "aggregate_profile.png"
        plot_aggregate(summary, p1, p2)
        print(f"wrote {p1}\nwrote {p2}")
    return summary


__all__ = ["AGGREGATES", "SCORABLE", "Task", "aggregate", "format_aggregate", "load_task", "parse_task",
           "plot_aggregate", "run", "score_matrices"]
