"""The evaluation of policies, a core a script can build on:

* :func:`rollout` (:mod:`~agents.evaluation.harness`): a policy's episodes in an environment or a
  vector environment on given seeds, as :class:`EpisodeResult` records (:data:`METRICS`), nothing
  written;
* :func:`paired_comparison` (:mod:`~agents.evaluation.stats`): two policies' episodes on the same
  seeds, the mean difference and its bootstrap interval; :func:`summarise`, every policy's
  statistics;
* :func:`evaluate`: every policy's rollout on the same held-out seeds, their summary, and the
  report (:mod:`~agents.evaluation.report`: tables, plots, JSON and CSV);
* :mod:`~agents.evaluation.journal`: the episodes of a run as they end, what ``--resume`` reads back;
* :mod:`~agents.evaluation.aggregate`: several tasks pooled with rliable.

For example::

    env = gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise")
    seeds = range(100_000, 100_030)
    fixed = rollout(make_policy("fixed", env), env, seeds, name="fixed")
    greedy = rollout(make_policy("greedy", env), env, seeds, name="greedy")
    paired_comparison(greedy, fixed, "mean_position_error_m")  # {"mean": ..., "ci95": [lo, hi], ...}

This module only hands the names on.
"""

from .episode import METRICS, EpisodeResult, run_episode
from .harness import DEFAULT_SEED, OutputError, build_name, build_policy, evaluate, rollout
from .report import METRIC_LABELS, format_summary, write_report
from .stats import BOOTSTRAP, IQM_METRICS, bootstrap_ci, iqm_ci, paired_comparison, seeded_interval_estimates, summarise

__all__ = ["BOOTSTRAP", "DEFAULT_SEED", "OutputError", "IQM_METRICS", "METRICS", "METRIC_LABELS", "EpisodeResult", "bootstrap_ci",
           "build_name", "build_policy", "evaluate", "format_summary", "iqm_ci", "paired_comparison", "rollout",
           "run_episode", "seeded_interval_estimates", "summarise", "write_report"]
