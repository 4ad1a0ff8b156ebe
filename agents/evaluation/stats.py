"""The statistics of an evaluation: each metric's mean with a 95 % percentile bootstrap interval
(:func:`bootstrap_ci`, 10 000 resamples of the episodes), the interquartile mean with its
interval (:func:`iqm_ci`), and, since all policies fly the same seeds, the paired difference of
two policies seed by seed with its own bootstrap interval (:func:`paired_comparison`);
:func:`summarise` is all of them for every policy of an evaluation. :func:`seeded_interval_estimates`
is rliable's stratified bootstrap made reproducible (the performance profile and
:mod:`agents.evaluation.aggregate` use it).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .episode import METRICS, EpisodeResult

BOOTSTRAP = 10_000
IQM_METRICS = ("mean_position_error_m", "return")


def bootstrap_ci(values, rng: np.random.Generator, n: int = BOOTSTRAP) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the mean."""
    v = np.asarray(values, dtype=float)
    if v.size < 2:
        return float(v.mean()), float(v.mean())
    means = v[rng.integers(0, v.size, size=(n, v.size))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(lo), float(hi)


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


def _by_seed(results: Sequence[EpisodeResult], what: str) -> dict[int, EpisodeResult]:
    out: dict[int, EpisodeResult] = {}
    for r in results:
        if r.seed in out:
            raise ValueError(f"{what} holds seed {r.seed} twice (policy {r.policy!r})")
        out[r.seed] = r
    return out


def paired_comparison(results: Sequence[EpisodeResult], reference: Sequence[EpisodeResult],
                      metric: str = "mean_position_error_m", rng: np.random.Generator | int = 0,
                      n: int = BOOTSTRAP) -> dict:
    """The difference ``results - reference`` in ``metric``, seed by seed, of two policies'
    episodes on the same seeds (:func:`agents.evaluation.harness.rollout`): ``{"mean": the mean
    difference, "ci95": [lo, hi] its 95 % bootstrap interval (:func:`bootstrap_ci`, the pairs
    resampled), "excludes_zero": whether the interval leaves zero out}``. ``rng``: a Generator
    (drawn from, as :func:`summarise` does for all its intervals) or a seed. Seeds that are not
    in both, a seed twice in one, or an unknown metric are a ValueError naming them."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}")
    mine, theirs = _by_seed(results, "results"), _by_seed(reference, "the reference")
    if not mine:
        raise ValueError("no episodes to compare")
    if set(mine) != set(theirs):
        only_mine, only_theirs = sorted(set(mine) - set(theirs)), sorted(set(theirs) - set(mine))
        raise ValueError(f"the episodes must be paired on the same seeds: only in results {only_mine[:10]}, only in "
                         f"the reference {only_theirs[:10]}")
    rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    d = np.array([mine[s].metrics[metric] - theirs[s].metrics[metric] for s in sorted(mine)])
    lo, hi = bootstrap_ci(d, rng, n)
    return {"mean": float(d.mean()), "ci95": [lo, hi], "excludes_zero": bool(lo > 0 or hi < 0)}


def summarise(results: list[EpisodeResult], reference: str = "fixed", seed: int = 0) -> dict:
    """Per policy of ``results``: its episodes and seeds, each metric's mean and 95 % bootstrap
    interval, the IQM of :data:`IQM_METRICS` with theirs, the episodes that terminated, the mean
    wall time of a decision (``mean_decision_time_s``: the policy's ``predict`` time over all its
    decisions, None when the records carry none) and, when
    ``reference`` is among the policies, the paired differences from it on the seeds both flew
    (:func:`paired_comparison`) and the mean position error relative to it; every interval drawn
    from one Generator seeded ``seed``, in that order, so the same results give the same summary."""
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
        timed = [r for r in eps if r.decision_s is not None]
        steps = sum(int(r.metrics["steps"]) for r in timed)
        # the wall time of policy.predict per decision, over every decision of the run (None: not measured)
        entry["mean_decision_time_s"] = (sum(r.decision_s for r in timed) / steps
                                         if timed and len(timed) == len(eps) and steps else None)
        if reference in by and name != reference:
            ref = {r.seed: r for r in by[reference]}
            common = [r for r in eps if r.seed in ref]  # the seeds both flew
            paired = {m: paired_comparison(common, [ref[r.seed] for r in common], m, rng) for m in METRICS}
            ref_mean = float(np.mean([ref[r.seed].metrics["mean_position_error_m"] for r in common]))
            paired["mean_position_error_relative"] = paired["mean_position_error_m"]["mean"] / ref_mean
            entry["paired_vs_" + reference] = paired
        out["policies"][name] = entry
    return out


def seeded_interval_estimates(scores: dict, func, reps: int, seed: int):
    """rliable's ``get_interval_estimates``, reproducible: rliable 1.2's StratifiedBootstrap draws
    its resampling indices from numpy's global generator whatever ``random_state`` says, so the
    global generator is seeded for the call and given back its state after it (the caller's draws
    are left as they were). The FutureWarning arch 7 gives for rliable's ``random_state`` keyword is
    rliable's business, not the user's, and is filtered here alone."""
    import warnings

    from rliable import library as rly

    saved = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
            return rly.get_interval_estimates(scores, func, reps=reps, random_state=np.random.RandomState(seed))
    finally:
        np.random.set_state(saved)


__all__ = ["BOOTSTRAP", "IQM_METRICS", "bootstrap_ci", "iqm_ci", "paired_comparison", "seeded_interval_estimates",
           "summarise"]
