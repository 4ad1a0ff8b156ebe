"""One evaluation harness for every policy: the same held-out seeds, the same metrics.

``hale-env evaluate --env ID --scenario NAME --policies fixed,greedy,random,ppo=PATH --episodes N --seed START``

Every policy answers ``predict(observation, state, episode_start, deterministic, action_masks)``
like a Stable-Baselines3 model (:mod:`agents.policies`, :mod:`agents.sb3`). Each one flies the
episodes of seeds START .. START+N-1 (default START = 100000, never a training seed: training
uses 0 .. 9999 and its evaluation callback 10000 .. 99999). Per episode: the mean and the final
horizontal position error (m), the attitude RMSE (arcsec), the return, the cost (the sum of the
scenario's named costs, ``reward.cost_terms``), the route's cost (intervals spent outside the
corridor), whether the episode stayed inside the corridor throughout (1 or 0; its mean is the
share of episodes that kept the constraint), the sensor-hours run and the stars seen per update. The table gives each metric's mean with a 95 % bootstrap interval
(percentile, 10 000 resamples of the episodes) and, since all policies fly the same seeds, the
paired difference from the fixed schedule with its own bootstrap interval.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium
import numpy as np
from tqdm.auto import tqdm

import hale_env  # noqa: F401  (registers the ids)

METRICS = ("mean_position_error_m", "final_position_error_m", "attitude_rmse_arcsec", "return", "cost", "cost_route",
           "within_corridor", "power_sensor_h", "stars")
METRIC_LABELS = {"mean_position_error_m": "mean pos err m", "final_position_error_m": "final pos err m",
                 "attitude_rmse_arcsec": "att RMSE \"", "return": "return", "cost": "cost",
                 "cost_route": "route cost", "within_corridor": "in corridor", "power_sensor_h": "sensor-h",
                 "stars": "stars/update"}
DEFAULT_SEED = 100_000
BOOTSTRAP = 10_000


@dataclass
class EpisodeResult:
    policy: str
    seed: int
    metrics: dict
    t_h: np.ndarray
    error_m: np.ndarray


def build_policy(spec, env):
    """A policy from its spec: fixed, greedy, random (with :options; LABEL=NAME:options reports
    a variant under a name of its own, ``plan5=info-greedy:horizon=5``), NAME=PATH for a saved model
    (an SB3 ``PATH.zip``; ``rllib=PATH``, or any NAME with a folder PATH, for an RLlib checkpoint's
    run folder, :class:`agents.rllib.RLlibPolicy`, needing the [rllib] extra), or a (name, factory)
    pair whose factory(env) builds a policy of your own."""
    from .policies import make_policy, unlabelled

    name = build_name(spec)
    if not isinstance(spec, str):
        return name, spec[1](env)
    if unlabelled(spec)[0] is not None:
        return name, make_policy(spec, env)
    if "=" in spec.split(":", 1)[0]:  # NAME=PATH (options of a hand-written policy follow a colon)
        path = spec.split("=", 1)[1]
        if name == "rllib" or Path(path).is_dir():
            from .rllib import RLlibPolicy

            return name, RLlibPolicy.load(path, env)
        from .sb3 import SB3Policy

        return name, SB3Policy.load(path, env)
    return name, make_policy(spec, env)


def build_name(spec) -> str:
    """The name a policy spec is reported under (as :func:`build_policy` names it)."""
    from .policies import unlabelled

    if not isinstance(spec, str):
        return str(spec[0])
    label = unlabelled(spec.strip())[0]
    if label is not None:
        return label
    head = spec.split(":", 1)[0]
    return head.split("=", 1)[0] if "=" in head else spec.split(":")[0]


def run_episode(env, policy, seed: int) -> tuple[dict, np.ndarray, np.ndarray]:
    """One episode of ``policy`` from ``env.reset(seed=seed)``; a policy with ``reset_episode``
    (the random one) is reset to this seed first, so an episode depends on its seed alone."""
    if hasattr(policy, "reset_episode"):
        policy.reset_episode(seed)
    obs, _ = env.reset(seed=seed)
    state, start = None, True
    t, err, mean_err, att, rew, cost, route, power, stars = [], [], [], [], [], [], [], [], []
    done = False
    while not done:
        mask = env.unwrapped.action_masks()
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True, action_masks=mask)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        t.append(info["time_s"] / 3600.0)
        err.append(info["horizontal_error_m"])
        mean_err.append(info["mean_horizontal_error_m"])
        att.append(info["attitude_rms_arcsec"])
        rew.append(reward)
        cost.append(info["cost"])
        route.append(info["cost_route"])
        power.append(info["cost_power"])
        stars.append(float(np.sum(info["stars_per_sensor"])))
    metrics = {
        "mean_position_error_m": float(np.mean(mean_err)),
        "final_position_error_m": float(err[-1]),
        "attitude_rmse_arcsec": float(np.sqrt(np.mean(np.square(att)))),
        "return": float(np.sum(rew)),
        "cost": float(np.sum(cost)),
        "cost_route": float(np.sum(route)),
        "within_corridor": float(np.sum(route) == 0.0),
        "power_sensor_h": float(np.sum(power)) / 3600.0,
        "stars": float(np.mean(stars)),
        "terminated": bool(terminated),
        "steps": len(t),
    }
    return metrics, np.asarray(t), np.asarray(err)


def bootstrap_ci(values, rng: np.random.Generator, n: int = BOOTSTRAP) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the mean."""
    v = np.asarray(values, dtype=float)
    if v.size < 2:
        return float(v.mean()), float(v.mean())
    means = v[rng.integers(0, v.size, size=(n, v.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


IQM_METRICS = ("mean_position_error_m", "return")


def iqm_ci(values, rng: np.random.Generator, n: int = BOOTSTRAP) -> tuple[float, float, float]:
    """(interquartile mean, 95 % bootstrap interval): the mean of the middle half of the episodes
    (``scipy.stats.trim_mean(x, 0.25)``), the statistic "Deep RL at the Edge of the Statistical
    Precipice" (Agarwal et al. 2021) recommends as robust to outlying episodes yet efficient; the
    interval resamples the episodes (one task: rliable's stratified bootstrap is this)."""
    from scipy.stats import trim_mean

    v = np.asarray(values, dtype=float)
    iqm = float(trim_mean(v, 0.25))
    if v.size < 2:
        return iqm, iqm, iqm
    stats = trim_mean(v[rng.integers(0, v.size, size=(n, v.size))], 0.25, axis=1)
    lo, hi = np.percentile(stats, [2.5, 97.5])
    return iqm, float(lo), float(hi)


def summarise(results: list[EpisodeResult], reference: str = "fixed", seed: int = 0) -> dict:
    rng = np.random.default_rng(seed)
    names = list(dict.fromkeys(r.policy for r in results))
    by = {n: sorted((r for r in results if r.policy == n), key=lambda r: r.seed) for n in names}
    out: dict = {"policies": {}, "reference": reference if reference in by else None}
    for name in names:
        eps = by[name]
        entry: dict = {"episodes": len(eps), "seeds": [r.seed for r in eps], "ci95": {}}
        for m in METRICS:
            vals = [r.metrics[m] for r in eps]
            entry[m] = float(np.mean(vals))
            entry["ci95"][m] = bootstrap_ci(vals, rng)
        entry["iqm"] = {}
        for m in IQM_METRICS:
            iqm, lo, hi = iqm_ci([r.metrics[m] for r in eps], rng)
            entry["iqm"][m] = {"value": iqm, "ci95": [lo, hi]}
        entry["terminated_episodes"] = int(sum(r.metrics["terminated"] for r in eps))
        if reference in by and name != reference:
            ref = {r.seed: r for r in by[reference]}
            common = [r for r in eps if r.seed in ref]
            paired = {}
            for m in METRICS:
                d = np.array([r.metrics[m] - ref[r.seed].metrics[m] for r in common])
                lo, hi = bootstrap_ci(d, rng)
                paired[m] = {"mean": float(d.mean()), "ci95": [lo, hi], "excludes_zero": bool(lo > 0 or hi < 0)}
            ref_mean = float(np.mean([ref[r.seed].metrics["mean_position_error_m"] for r in common]))
            paired["mean_position_error_relative"] = paired["mean_position_error_m"]["mean"] / ref_mean
            entry["paired_vs_" + reference] = paired
        out["policies"][name] = entry
    return out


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

    from .aggregate import seeded_interval_estimates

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
    fig.savefig(path, dpi=100)
    plt.close(fig)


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
    fig.savefig(path_time, dpi=100)
    plt.close(fig)

    fig, axes = plt.subplots(1, len(METRICS), figsize=(3.2 * len(METRICS), 4))
    for ax, m in zip(axes, METRICS):
        data = [[r.metrics[m] for r in results if r.policy == n] for n in names]
        ax.boxplot(data, tick_labels=names)
        ax.set_title(METRIC_LABELS[m])
        ax.tick_params(axis="x", rotation=45)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path_box, dpi=100)
    plt.close(fig)


RAY_CHUNK = 5  # episodes per Ray task: one environment and one policy built per task


def _episodes_task(job):
    """A Ray task: ``(env_id, scenario, overrides, spec, seeds)`` -> [(metrics, t, err)] per seed
    (this module's import of hale_env registers the ids in the worker)."""
    env_id, scenario, overrides, spec, seeds = job
    env = gymnasium.make(env_id, scenario=scenario, **overrides)
    _, policy = build_policy(spec, env)
    out = [run_episode(env, policy, s) for s in seeds]
    env.close()
    return out


def evaluate(env_id: str, scenario: str, policies: list, episodes: int = 30, seed: int = DEFAULT_SEED,
             overrides: dict | None = None, progress: bool = True, out_dir: str | Path = "results",
             json_path: str | Path | None = None, csv_path: str | Path | None = None, make_plots: bool = True,
             ray: bool = False, ray_address: str | None = None, reference: str | None = None) -> dict:
    """Run every policy on the same seeds; print the table; write JSON, CSV and plots.

    ``ray=True``: the episodes run as Ray tasks (:mod:`hale_env.distributed`; a local Ray, or the
    cluster at ``ray_address``), :data:`RAY_CHUNK` episodes of one policy per task; the numbers
    are the local run's, bit for bit. ``reference``: the policy the paired differences are taken
    from (default the fixed schedule, when it is evaluated; the best heuristic, say, to test a
    learned agent against it)."""
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    if not policies:
        raise ValueError("no policies given")
    overrides = overrides or {}
    results: list[EpisodeResult] = []
    t0 = time.perf_counter()
    built = []
    for spec in policies:  # build every policy first, so a bad path fails before any episode runs
        env = gymnasium.make(env_id, scenario=scenario, **overrides)
        name, policy = build_policy(spec, env)
        built.append((name, policy, env))
    names = [b[0] for b in built]
    if len(set(names)) != len(names):
        raise ValueError(f"policy names must differ, got {names}")
    if reference is not None and reference not in names:
        raise ValueError(f"the reference policy {reference!r} is not among the policies {names}")
    bar = tqdm(total=len(built) * episodes, disable=not progress, desc="evaluating (episodes)")
    if ray or ray_address is not None:
        from hale_env.distributed import ray_map

        for *_, env in built:
            env.close()
        jobs = [(env_id, scenario, overrides, spec, list(range(seed + k, min(seed + k + RAY_CHUNK, seed + episodes))))
                for spec in policies for k in range(0, episodes, RAY_CHUNK)]
        chunks = ray_map(_episodes_task, jobs, address=ray_address, progress=bar, weights=[len(j[4]) for j in jobs])
        for job, chunk in zip(jobs, chunks):
            name = build_name(job[3])
            for s, (metrics, t, err) in zip(job[4], chunk):
                results.append(EpisodeResult(name, s, metrics, t, err))
    else:
        for name, policy, env in built:
            for k in range(episodes):
                metrics, t, err = run_episode(env, policy, seed + k)
                results.append(EpisodeResult(name, seed + k, metrics, t, err))
                bar.update()
            env.close()
    bar.close()
    summary = summarise(results, reference=reference or "fixed")
    summary.update({"env_id": env_id, "scenario": scenario, "episodes": episodes, "seed_start": seed,
                    "policy_specs": [p if isinstance(p, str) else p[0] for p in policies], "seconds": time.perf_counter() - t0})
    print(f"{env_id} on {scenario}, {episodes} episodes, seeds {seed}..{seed + episodes - 1} "
          f"({summary['seconds']:.0f} s)")
    print(format_summary(summary))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jp = Path(json_path) if json_path else out_dir / "evaluation.json"
    jp.parent.mkdir(parents=True, exist_ok=True)
    jp.write_text(json.dumps(summary, indent=2) + "\n")
    cp = Path(csv_path) if csv_path else out_dir / "evaluation.csv"
    with cp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "seed", *METRICS, "terminated", "steps"])
        for r in results:
            w.writerow([r.policy, r.seed, *(r.metrics[m] for m in METRICS), r.metrics["terminated"], r.metrics["steps"]])
    print(f"wrote {jp}\nwrote {cp}")
    if make_plots:
        p1, p2, p3 = out_dir / "evaluation_time.png", out_dir / "evaluation_box.png", out_dir / "evaluation_profile.png"
        plot(results, p1, p2)
        plot_profile(results, p3)
        print(f"wrote {p1}\nwrote {p2}\nwrote {p3}")
    return summary


__all__ = ["evaluate", "summarise", "bootstrap_ci", "iqm_ci", "plot_profile", "run_episode", "build_policy", "METRICS", "DEFAULT_SEED"]
