"""What an evaluation reports: the tables (:func:`format_summary`: each metric's mean with its
95 % bootstrap interval, the interquartile means, the paired differences from the reference),
the plots (:func:`plot`: the position error against time and each metric's box plot;
:func:`plot_profile`: the performance profile) and the files (:func:`write_report`: the
summary's JSON, one CSV row per episode, the plots), each written atomically (a temporary file
beside it, then a rename: a run cut short, or a full disk, leaves the old file or the new one,
never a truncated one).
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np

from ..common import atomic_open, atomic_write

from .episode import METRICS, EpisodeResult
from .stats import IQM_METRICS, seeded_interval_estimates

METRIC_LABELS = {"mean_position_error_m": "mean pos err m", "final_position_error_m": "final pos err m",
                 "attitude_rmse_arcsec": "att RMSE \"", "return": "return", "cost": "cost",
                 "cost_route": "route cost", "within_corridor": "in corridor", "power_sensor_h": "sensor-h",
                 "stars": "stars/update"}


def format_summary(summary: dict) -> str:
    from hale_env.reproduce.common import format_table

    ref = summary["reference"]
    header = ["policy"] + [METRIC_LABELS[m] for m in METRICS]
    rows = []
    for name, e in summary["policies"].items():
        row = [name]
        for m in METRICS:
            lo, hi = e["ci95"][m]
            row.append(f"{e[m]:.4g} [{lo:.4g}, {hi:.4g}]")
        rows.append(row)
    lines = ["mean [95 % bootstrap interval] over episodes", format_table(header, rows)]
    timed = {n: e.get("mean_decision_time_s") for n, e in summary["policies"].items()}
    if any(v is not None for v in timed.values()):
        lines += ["", "mean wall time per decision (policy.predict)",
                  format_table(["policy", "s/decision"],
                               [[n, "-" if v is None else f"{v:.3g}"] for n, v in timed.items()])]
    ref_pair = summary.get("normalised_reference")
    if ref_pair is not None:
        scores = ", ".join(f"{n}: {e['normalised_score']:.1f}" for n, e in summary["policies"].items())
        lines += ["", f"normalised score (0 = {ref_pair['zero_policy']}'s {ref_pair['zero_m']:g} m, 100 = "
                      f"{ref_pair['hundred_policy']}'s {ref_pair['hundred_m']:g} m): {scores}"]
    iqm_rows = [[name] + [f"{e['iqm'][m]['value']:.4g} [{e['iqm'][m]['ci95'][0]:.4g}, {e['iqm'][m]['ci95'][1]:.4g}]"
                          for m in IQM_METRICS] for name, e in summary["policies"].items() if "iqm" in e]
    if iqm_rows:
        lines += ["", "interquartile mean [95 % bootstrap interval] over episodes",
                  format_table(["policy"] + [METRIC_LABELS[m] for m in IQM_METRICS], iqm_rows)]
    if ref is not None:
        prow = []
        for name, e in summary["policies"].items():
            p = e.get("paired_vs_" + ref)
            if p is None:
                continue
            row = [f"{name} - {ref}"]
            for m in METRICS:
                lo, hi = p[m]["ci95"]
                row.append(f"{p[m]['mean']:+.4g} [{lo:+.4g}, {hi:+.4g}]" + ("*" if p[m]["excludes_zero"] else ""))
            prow.append(row)
        if prow:
            lines += ["", f"paired difference from {ref} (same seeds), * = the 95 % interval excludes zero",
                      format_table(["pair"] + header[1:], prow)]
            rel = ", ".join(f"{n}: {100 * e['paired_vs_' + ref]['mean_position_error_relative']:+.1f} %"
                            for n, e in summary["policies"].items() if "paired_vs_" + ref in e)
            lines.append(f"mean position error relative to {ref}: {rel}")
    return "\n".join(lines)


def plot_profile(results: list[EpisodeResult], path: Path, metric: str = "mean_position_error_m") -> None:
    """The performance profile (Agarwal et al. 2021) of each policy: the fraction of its episodes
    whose ``metric`` is at most tau, against tau, with the 95 % band of rliable's stratified
    bootstrap (one task: the episodes resampled; seeded, so the figure is reproducible)."""
    from rliable.library import score_distributions  # the fraction of runs above each tau

    from hale_env.reproduce.common import pyplot

    plt = pyplot()
    names = list(dict.fromkeys(r.policy for r in results))
    values = {n: np.array([r.metrics[metric] for r in results if r.policy == n])[:, None] for n in names}
    every = np.concatenate([v.ravel() for v in values.values()])
    taus = np.linspace(0.0, float(np.percentile(every, 99)) * 1.05, 120)
    frac, band = seeded_interval_estimates(values, lambda v: 1.0 - score_distributions(v, taus), 1000, 0)
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for k, name in enumerate(names):
        ax.plot(taus, frac[name], color=f"C{k}", label=name)
        ax.fill_between(taus, band[name][0], band[name][1], color=f"C{k}", alpha=0.15)
    ax.set_xlabel(f"tau: {METRIC_LABELS[metric]}")
    ax.set_ylabel("fraction of episodes at or below tau")
    ax.set_title("performance profile (rliable: 95 % stratified bootstrap band)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)


def _save_figure(fig, path: Path) -> None:
    """A figure's PNG written whole or not at all."""
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=100, format="png")
    atomic_write(path, buffer.getvalue())


def plot(results: list[EpisodeResult], path_time: Path, path_box: Path) -> None:
    from hale_env.reproduce.common import pyplot

    plt = pyplot()
    names = list(dict.fromkeys(r.policy for r in results))
    fig, ax = plt.subplots(figsize=(9, 4.5))
    for k, name in enumerate(names):
        eps = [r for r in results if r.policy == name]
        n = min(len(r.error_m) for r in eps)
        E = np.array([r.error_m[:n] for r in eps])
        t = eps[0].t_h[:n]
        med = np.median(E, axis=0)
        ax.semilogy(t, med, color=f"C{k}", label=f"{name} (median)")
        ax.fill_between(t, np.percentile(E, 25, axis=0), np.percentile(E, 75, axis=0), color=f"C{k}", alpha=0.15)
    ax.set_xlabel("time (h)")
    ax.set_ylabel("horizontal position error (m)")
    ax.set_title("position error against time (median and interquartile band over episodes)")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    _save_figure(fig, path_time)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 4))
    for ax, m in zip(axes, METRICS):
        data = [[r.metrics[m] for r in results if r.policy == n] for n in names]
        ax.boxplot(data, tick_labels=names)
        ax.set_title(METRIC_LABELS[m])
        ax.tick_params(axis="x", rotation=45)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    _save_figure(fig, path_box)
    plt.close(fig)


def report_paths(out_dir: str | Path = "results", json_path: str | Path | None = None,
                 csv_path: str | Path | None = None) -> dict[str, Path]:
    """The files an evaluation writes: ``json``, ``csv`` and the three plots."""
    out_dir = Path(out_dir)
    return {"json": Path(json_path) if json_path else out_dir / "evaluation.json",
            "csv": Path(csv_path) if csv_path else out_dir / "evaluation.csv",
            "time": out_dir / "evaluation_time.png", "box": out_dir / "evaluation_box.png",
            "profile": out_dir / "evaluation_profile.png"}


def csv_text(results: list[EpisodeResult]) -> str:
    """The episodes' CSV: a row per policy and episode, the metrics in :data:`METRICS` order, then
    ``terminated`` and ``steps``."""
    buffer = io.StringIO(newline="")
    w = csv.writer(buffer)
    w.writerow(["policy", "seed", *METRICS, "terminated", "steps"])
    for r in results:
        w.writerow([r.policy, r.seed, *(r.metrics[m] for m in METRICS), r.metrics["terminated"], r.metrics["steps"]])
    return buffer.getvalue()


def write_report(summary: dict, results: list[EpisodeResult], out_dir: str | Path = "results",
                 json_path: str | Path | None = None, csv_path: str | Path | None = None,
                 make_plots: bool = True) -> list[Path]:
    """Write the summary's JSON (default ``OUT/evaluation.json``; non-finite numbers refused), the
    episodes' CSV (default ``OUT/evaluation.csv``, :func:`csv_text`) and, with ``make_plots``,
    the three plots, each atomically; print and return the paths written."""
    paths = report_paths(out_dir, json_path, csv_path)
    Path(out_dir).mkdir(parents=True, exist_ok=True)
    jp, cp = paths["json"], paths["csv"]
    jp.parent.mkdir(parents=True, exist_ok=True)
    cp.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(jp, json.dumps(summary, indent=2, allow_nan=False) + "\n")
    with atomic_open(cp, "w", newline="") as fh:
        fh.write(csv_text(results))
    print(f"wrote {jp}\nwrote {cp}")
    written = [jp, cp]
    if make_plots:
        p1, p2, p3 = paths["time"], paths["box"], paths["profile"]
        plot(results, p1, p2)
        plot_profile(results, p3)
        print(f"wrote {p1}\nwrote {p2}\nwrote {p3}")
        written += [p1, p2, p3]
    return written


__all__ = ["METRIC_LABELS", "csv_text", "format_summary", "plot", "plot_profile", "report_paths", "write_report"]
