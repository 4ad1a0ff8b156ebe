"""One evaluation harness for every policy: the same held-out seeds, the same metrics.

``hale-env evaluate --env ID --scenario NAME --policies fixed,greedy,random,ppo=PATH --episodes N --seed START``

Every policy answers ``predict(observation, state, episode_start, deterministic, action_masks)``
like a Stable-Baselines3 model (:mod:`agents.policies`, :mod:`agents.sb3.policy`,
:mod:`agents.rllib`). :func:`rollout` flies a policy's episodes on given seeds, in an
environment or a vector environment, and returns their records
(:class:`~agents.evaluation.episode.EpisodeResult`, the metrics of
:mod:`agents.evaluation.episode`), writing nothing; :func:`evaluate` is every policy's rollout
on the seeds START .. START+N-1 (default START = 100000, never a training seed: training uses
0 .. 9999 and its evaluation callback 10000 .. 99999), their summary
(:func:`agents.evaluation.stats.summarise`: each metric's mean with a 95 % bootstrap interval,
percentile, 10 000 resamples of the episodes, and, since all policies fly the same seeds, the
paired difference from the reference with its own bootstrap interval,
:func:`agents.evaluation.stats.paired_comparison`; each policy's mean wall time per decision) and
the report (the tables printed, the JSON, the CSV and the plots, :mod:`agents.evaluation.report`).

Nothing flown is lost: every episode goes to the run's journal ``OUT/evaluation.episodes.jsonl``
as it ends (:mod:`agents.evaluation.journal`), and ``resume=True`` (``--resume``) reads the
episodes written back instead of flying them again and flies the rest, giving the report the uncut
run gives (the CSV byte for byte; the JSON but its wall times). Every output path is checked
before any episode (its folder made and written to); an ``OUT`` holding another evaluation's
files is refused unless ``force=True`` (``--force``), which removes them first, so that a run cut
short never leaves a previous run's plots or JSON beside its own. A model file whose loading would
unpickle (a Stable-Baselines3 zip, an RLlib checkpoint) is refused unless ``trust_model=True``.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterable

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from tqdm.auto import tqdm

import hale_env  # noqa: F401  (registers the ids)

from ..policies import make_policy, unlabelled
from .episode import STEP_INFO, EpisodeRecorder, EpisodeResult, run_episode
from .journal import Journal, journal_path, read_journal
from .report import format_summary, report_paths, write_report
from .stats import summarise

DEFAULT_SEED = 100_000
RAY_CHUNK = 5  # episodes per Ray task: one environment and one policy built per task


def build_policy(spec, env, trust_model: bool = False):
    """A policy from its spec: fixed, greedy, random (with :options; LABEL=NAME:options reports
    a variant under a name of its own, ``plan5=info-greedy:horizon=5``), NAME=PATH for a saved model
    (a hale-env model ``PATH.zip``, or ``builtin:ID`` for the committed model of an id; ``rllib=PATH``,
    or any NAME with a folder PATH, for an RLlib checkpoint's run folder,
    :class:`agents.rllib.RLlibPolicy`, needing the [rllib] extra), or a (name, factory) pair whose
    factory(env) builds a policy of your own. ``trust_model``: load a model whose loading unpickles
    (a Stable-Baselines3 zip, an RLlib checkpoint), which runs any code the file holds."""
    name = build_name(spec)
    if not isinstance(spec, str):
        return name, spec[1](env)
    if unlabelled(spec)[0] is not None:
        return name, make_policy(spec, env)
    if "=" in spec.split(":", 1)[0]:  # NAME=PATH (options of a hand-written policy follow a colon)
        path = spec.split("=", 1)[1]
        if name == "rllib" or (not path.startswith("builtin:") and Path(path).is_dir()):
            from ..rllib import RLlibPolicy

            return name, RLlibPolicy.load(path, env, trust=trust_model)
        from ..sb3.policy import SB3Policy

        return name, SB3Policy.load(path, env, trust=trust_model)
    return name, make_policy(spec, env)


def add_normalised_scores(summary: dict, env_id: str, scenario, overrides: dict | None) -> None:
    """Each policy's ``normalised_score`` (0 the fixed schedule's mean error on the task, 100 the
    task's reference, ``configs/normalised_scores.yaml``; :mod:`agents.evaluation.normalised`) and
    the pair in ``normalised_reference``; None for a task without a pair, a scenario given as a
    path, or one changed by overrides (the pair was measured on the task as named)."""
    from .normalised import normalised_score, reference

    plain = (isinstance(scenario, str) and "/" not in scenario and not scenario.endswith((".yaml", ".yml"))
             and not overrides)
    ref = reference(env_id, scenario) if plain else None
    summary["normalised_reference"] = None if ref is None else {
        "zero_m": ref.zero_m, "zero_policy": ref.zero_policy, "hundred_m": ref.hundred_m,
        "hundred_policy": ref.hundred_policy, "source": ref.source}
    for entry in summary["policies"].values():
        entry["normalised_score"] = (None if ref is None else
                                     normalised_score(env_id, scenario, entry["mean_position_error_m"]))


def build_name(spec) -> str:
    """The name a policy spec is reported under (as :func:`build_policy` names it)."""
    if not isinstance(spec, str):
        return str(spec[0])
    label = unlabelled(spec.strip())[0]
    if label is not None:
        return label
    head = spec.split(":", 1)[0]
    return head.split("=", 1)[0] if "=" in head else spec.split(":")[0]


def _seed_list(seeds: Iterable[int]) -> list[int]:
    out = list(seeds)
    if not out:
        raise ValueError("no seeds to fly")
    bad = [s for s in out if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)) or s < 0]
    if bad:
        raise ValueError(f"seeds must be whole numbers >= 0, got {bad[:5]}")
    if len(set(out)) != len(out):
        twice = sorted(s for s in set(out) if out.count(s) > 1)
        raise ValueError(f"a seed given twice flies the same episode twice: {twice}")
    return [int(s) for s in out]


def rollout(policy, env, seeds: Iterable[int], name: str | None = None,
            on_episode: Callable[[EpisodeResult], None] | None = None) -> list[EpisodeResult]:
    """The episodes of ``policy`` from ``env.reset(seed=s)`` for each of ``seeds`` (whole numbers,
    none twice), as :class:`EpisodeResult` records in the order of ``seeds``; nothing is written.

    ``env``: a Gymnasium environment (an episode after the other, :func:`run_episode`) or a
    Gymnasium vector environment of N envs with next-step autoreset (Gymnasium's default and the
    native one's), which flies N seeds at once, one per env (the last batch padded with its own
    last seed, whose repeats are not recorded): ``policy.predict`` is then given the (N, ...)
    observations and masks (a finished env's mask all allowed, its action being ignored) with
    ``episode_start`` True in every row at a batch's first step; the records are those the
    single environment gives, as the same seed flies the same episode. A policy with
    ``reset_episode`` (drawing its own random numbers per episode) needs single environments, or
    a vector environment of one. A hand-written policy flies a vector environment as
    :class:`agents.policies.batch.RowPolicies` (a copy per env; told which rows still fly, its
    ``live`` argument). ``name``: the records' policy name (default the policy's
    ``name``, else its class's); ``on_episode``: called with each record when its episode ends.
    """
    seeds = _seed_list(seeds)
    name = name or getattr(policy, "name", None) or type(policy).__name__
    if isinstance(env, VectorEnv):
        return _vector_rollout(policy, env, seeds, name, on_episode)
    out = []
    for s in seeds:
        timing: list[float] = []
        metrics, t, err = run_episode(env, policy, s, timing)
        out.append(EpisodeResult(name, s, metrics, t, err, timing[0]))
        if on_episode is not None:
            on_episode(out[-1])
    return out


def _vector_masks(env: VectorEnv) -> np.ndarray:
    if hasattr(env, "action_masks"):  # the native vector environment's batched call
        return np.asarray(env.action_masks(), dtype=bool)
    return np.stack([np.asarray(m, dtype=bool) for m in env.call("action_masks")])


def _row_info(infos: dict, i: int) -> dict:
    """Env ``i``'s values of :data:`STEP_INFO` in a vector step's infos (Gymnasium's arrays with
    their ``_key`` masks); a key it lacks is a ValueError naming it."""
    missing = [k for k in STEP_INFO if k not in infos or not infos.get(f"_{k}", np.ones(i + 1, bool))[i]]
    if missing:
        raise ValueError(f"the vector environment's step infos hold no {', '.join(missing)} for env {i}: the "
                         f"evaluation's metrics need {', '.join(STEP_INFO)}")
    return {k: infos[k][i] for k in STEP_INFO}


def _vector_rollout(policy, env: VectorEnv, seeds: list[int], name: str, on_episode) -> list[EpisodeResult]:
    mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
    if mode != AutoresetMode.NEXT_STEP:
        raise ValueError(f"rollout over a vector environment needs next-step autoreset (AutoresetMode.NEXT_STEP), "
                         f"got {mode}")
    n = env.num_envs
    if n > 1 and hasattr(policy, "reset_episode"):
        raise ValueError(f"{type(policy).__name__} draws its random numbers per episode (reset_episode): fly it in "
                         f"single environments, or a vector environment of one, not of {n}")
    done: dict[int, EpisodeResult] = {}
    for k in range(0, len(seeds), n):
        batch = seeds[k:k + n]
        if hasattr(policy, "reset_episode"):
            policy.reset_episode(batch[0])
        obs, _ = env.reset(seed=batch + [batch[-1]] * (n - len(batch)))
        live = np.arange(n) < len(batch)
        records = [EpisodeRecorder() for _ in batch]
        state, start = None, np.ones(n, dtype=bool)
        while live.any():
            masks = np.where(live[:, None], _vector_masks(env), True)
            t0 = time.perf_counter()
            kw = {"live": live.copy()} if getattr(policy, "accepts_live", False) else {}
            actions, state = policy.predict(obs, state=state, episode_start=start, deterministic=True,
                                            action_masks=masks, **kw)
            share = (time.perf_counter() - t0) / int(live.sum())  # one call decided for every live row
            start = np.zeros(n, dtype=bool)
            obs, rewards, terminated, truncated, infos = env.step(actions)
            for i in np.flatnonzero(live):
                records[i].decision_s += share
                records[i].step(float(rewards[i]), _row_info(infos, i))
                if terminated[i] or truncated[i]:
                    live[i] = False
                    metrics, t, err = records[i].result(bool(terminated[i]))
                    done[k + i] = EpisodeResult(name, batch[i], metrics, t, err, records[i].decision_s)
                    if on_episode is not None:
                        on_episode(done[k + i])
    return [done[j] for j in range(len(seeds))]


RAY_CHUNK = 5  # episodes per Ray task: one environment and one policy built per task


def _episodes_task(job):
    """A Ray task: ``(env_id, scenario, overrides, spec, seeds, trust_model)`` -> the seeds'
    records, as :func:`rollout` gives them (this module's import of hale_env registers the ids in
    the worker)."""
    env_id, scenario, overrides, spec, seeds, trust_model = job
    env = gymnasium.make(env_id, scenario=scenario, **overrides)
    name, policy = build_policy(spec, env, trust_model)
    out = rollout(policy, env, seeds, name=name)
    env.close()
    return out


class OutputError(OSError):
    """An output that cannot be written (a full disk, a read-only folder): one line naming the file
    and the cause, and what was kept."""


def _probe_folder(folder: Path, what: str) -> None:
    """Make ``folder`` and write a file in it now, before any episode: a folder that cannot be
    made or written in is an OutputError naming it."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".hale-env-probe.")
        os.close(fd)
        os.unlink(probe)
    except FileExistsError:
        raise OutputError(f"{what} {folder}: a file of that name is in the way, not a folder") from None
    except OSError as exc:
        raise OutputError(f"{what} {folder} cannot be written in: {exc.strerror or exc}") from None


def _run_identity(env_id, scenario, overrides, seed, episodes, policies) -> dict:
    import hale_env as _hale

    return {"env_id": env_id, "scenario": str(scenario), "overrides": overrides, "seed_start": seed,
            "episodes": episodes, "policy_specs": [p if isinstance(p, str) else str(p[0]) for p in policies],
            "hale_env": _hale.__version__}


def _same_run(recorded: dict, identity: dict) -> list[str]:
    """The keys at which a journal's run differs from this one (its version aside)."""
    return [k for k in identity if k != "hale_env" and recorded.get(k) != identity[k]]


def evaluate(env_id: str, scenario: str, policies: list, episodes: int = 30, seed: int = DEFAULT_SEED,
             overrides: dict | None = None, progress: bool = True, out_dir: str | Path = "results",
             json_path: str | Path | None = None, csv_path: str | Path | None = None, make_plots: bool = True,
             ray: bool = False, ray_address: str | None = None, reference: str | None = None,
             resume: bool = False, force: bool = False, trust_model: bool = False) -> dict:
    """Run every policy on the same seeds (:func:`rollout`), summarise them
    (:func:`agents.evaluation.stats.summarise`), print the tables and write the JSON, the CSV
    and the plots (:func:`agents.evaluation.report.write_report`); return the summary.

    Every episode goes to the journal ``OUT/evaluation.episodes.jsonl`` as it ends; ``resume``:
    the episodes a journal of this same run holds are read back, not flown again. An ``out_dir``
    holding another evaluation's files is a FileExistsError unless ``force`` (they are then
    removed before any episode) or ``resume``. Every output folder is made and written to first:
    one that cannot be is an :class:`OutputError`, as is a write failing later (a full disk), the
    episodes written so far kept in the journal. ``trust_model``: load model files whose loading
    unpickles (Stable-Baselines3 zips, RLlib checkpoints).

    ``ray=True``: the episodes run as Ray tasks (:mod:`hale_env.distributed`; a local Ray, or the
    cluster at ``ray_address``), :data:`RAY_CHUNK` episodes of one policy per task, journaled as
    the run's tasks come back; the numbers are the local run's, bit for bit. ``reference``: the
    policy the paired differences are taken from (default the fixed schedule, when it is evaluated;
    the best heuristic, say, to test a learned agent against it)."""
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    if not policies:
        raise ValueError("no policies given")
    if resume and force:
        raise ValueError("resume continues the run in out_dir, force replaces it: give one of them")
    overrides = overrides or {}
    out_dir = Path(out_dir)
    paths = report_paths(out_dir, json_path, csv_path)
    journal_file = journal_path(out_dir)
    # every output checked before any work: the folders made and written to
    for what, folder in (("--out", out_dir), ("--json's folder", paths["json"].parent),
                         ("--csv's folder", paths["csv"].parent)):
        _probe_folder(folder, what)
    for what, key in (("--json", "json"), ("--csv", "csv")):
        if paths[key].is_dir():
            raise OutputError(f"{what} {paths[key]} is a folder, not a file")
    identity = _run_identity(env_id, scenario, overrides, seed, episodes, policies)
    recorded, kept, whole = read_journal(journal_file)
    present = [p for p in [*paths.values(), journal_file] if p.exists()]
    if resume:
        if recorded is None:
            raise FileNotFoundError(f"--resume: no journal {journal_file} of an evaluation to continue")
        differ = _same_run(recorded, identity)
        if differ:
            raise ValueError(f"--resume: the journal {journal_file} is of another run (its "
                             f"{', '.join(f'{k}={recorded.get(k)!r}' for k in differ)}); resume with the same "
                             f"arguments, or give --force to replace it")
    elif present:
        if not force:
            raise FileExistsError(f"{out_dir} holds the files of another evaluation ({', '.join(p.name for p in present)}): "
                                  f"give --force to replace them, --resume to continue that run, or another --out")
        for p in present:
            p.unlink()
        kept, whole = [], 0
    t0 = time.perf_counter()
    built = []
    for spec in policies:  # build every policy first, so a bad path fails before any episode runs
        env = gymnasium.make(env_id, scenario=scenario, **overrides)
        name, policy = build_policy(spec, env, trust_model)
        built.append((name, policy, env))
    names = [b[0] for b in built]
    if len(set(names)) != len(names):
        raise ValueError(f"policy names must differ, got {names}")
    if reference is not None and reference not in names:
        raise ValueError(f"the reference policy {reference!r} is not among the policies {names}")
    wanted = set(range(seed, seed + episodes))
    have = {(r.policy, r.seed): r for r in kept if r.policy in names and r.seed in wanted}
    todo = {name: [s for s in range(seed, seed + episodes) if (name, s) not in have] for name in names}
    bar = tqdm(total=len(built) * episodes, initial=len(have), disable=not progress, desc="evaluating (episodes)")
    try:
        journal = Journal(journal_file, identity, keep_bytes=whole if resume else 0)
    except OSError as exc:
        raise OutputError(f"cannot write the journal {journal_file}: {exc.strerror or exc}") from None

    def keep(record: EpisodeResult) -> None:
        try:
            journal.append(record)
        except OSError as exc:
            raise OutputError(f"cannot write the journal {journal_file}: {exc.strerror or exc}; the "
                              f"{len(have)} episodes before are kept in it (continue with --resume)") from None
        have[(record.policy, record.seed)] = record
        bar.update()

    try:
        if ray or ray_address is not None:
            from hale_env.distributed import ray_map

            for *_, env in built:
                env.close()
            jobs = [(env_id, scenario, overrides, spec, todo[name][k:k + RAY_CHUNK], trust_model)
                    for spec, name in zip(policies, names) for k in range(0, len(todo[name]), RAY_CHUNK)]
            if jobs:
                chunks = ray_map(_episodes_task, jobs, address=ray_address, progress=None,
                                 weights=[len(j[4]) for j in jobs])
                for chunk in chunks:
                    for record in chunk:
                        keep(record)
        else:
            for name, policy, env in built:
                if todo[name]:
                    rollout(policy, env, todo[name], name=name, on_episode=keep)
                env.close()
    finally:
        journal.close()
        bar.close()
    results = [have[(name, s)] for name in names for s in range(seed, seed + episodes)]
    summary = summarise(results, reference=reference or "fixed")
    summary.update({"env_id": env_id, "scenario": scenario, "episodes": episodes, "seed_start": seed,
                    "policy_specs": identity["policy_specs"], "seconds": time.perf_counter() - t0})
    if resume:
        summary["resumed_episodes"] = len(results) - sum(len(v) for v in todo.values())
    add_normalised_scores(summary, env_id, scenario, overrides)
    print(f"{env_id} on {scenario}, {episodes} episodes, seeds {seed}..{seed + episodes - 1} "
          f"({summary['seconds']:.0f} s)")
    print(format_summary(summary))
    try:
        write_report(summary, results, out_dir, json_path, csv_path, make_plots)
    except OSError as exc:
        raise OutputError(f"cannot write the report ({exc.filename or out_dir}): {exc.strerror or exc}; every "
                          f"episode is kept in {journal_file} (write the report again with --resume)") from None
    return summary


__all__ = ["DEFAULT_SEED", "RAY_CHUNK", "OutputError", "add_normalised_scores", "build_name", "build_policy", "evaluate", "rollout"]
