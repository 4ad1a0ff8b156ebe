"""Tune a hand-written strategy's few numbers on paired flights: ``hale-env tune`` and :func:`tune`.

::

    hale-env tune --env hale_env/StarNav-v0 --scenario day-cruise --policy greedy --trials 40 --seeds 0:16
    hale-env tune --env hale_env/StarTrack-v0 --scenario day-track --policy greedy --trials 30 --seeds 0:16 \\
        --sampler tpe --study greedy-track --out results/tune-track

What it does:

* The policy's tunable parameters are its class's schema (:mod:`agents.policies.params`; greedy's
  scorer weights, the fixed schedule's period and rotation, the corridor rule's margin,
  info-greedy's weight and horizon, the pointing task's greedy and planner, or a class of your own
  with a ``tunable`` tuple). Options given in the spec (``greedy:margin=0.3``) are held, not tuned.
  The *incumbent* is the policy with its untuned defaults.
* **Common random numbers.** Every trial flies the same K training seeds S ... S+K-1 (``--seeds
  S:K``), all K flights in one native vector environment (the policy's copies one per row,
  :class:`agents.policies.batch.RowPolicies`), and is scored by the paired mean of its return
  against the incumbent's on those same seeds: ``mean_s (R_trial(s) - R_incumbent(s))``, higher is
  better, 0 the incumbent. The seeds' own spread (far larger than two rules' difference on one
  seed) cancels from every comparison; a trial's value depends on its parameters alone (the same
  parameters give the same value, bit for bit).
* **An Optuna study in SQLite** (``--storage sqlite:///PATH``, default ``OUT/study.db``; ``--study
  NAME``): every trial is in the file as it ends, so a study cut short (Ctrl-C, a lost machine)
  goes on where it stopped when the same command runs again (``--trials N`` adds N finished
  trials; a trial that was running when its process died is marked failed and asked again), and
  two processes given the same storage and study share it. The study records what it tunes (the
  id, scenario, overrides, policy, parameters, seeds, sampler); continuing it with other ones is
  refused (a second process sharing a study gives another ``--sampler-seed``, or it would ask
  the same points). Samplers: ``cmaes`` (Optuna's CmaEsSampler on the ``cmaes`` library, started at the
  defaults; the default) or ``tpe``; the defaults are the study's first trial, so the best is
  never worse than the incumbent on the training seeds. ``--jobs J`` flies J trials at once in
  J processes (``--ray``: as Ray tasks); a study is repeatable for a given J and ``--sampler-seed``.
* **The result**: the best trial as a policy config (``OUT/STUDY.yaml``, loadable as
  ``greedy:config=PATH``, :mod:`agents.policies.policy_config`, with the study's record in it),
  then the tuned policy against the incumbent on H held-out seeds S+100000 ... (``--held-out H``,
  30 by default; never a training seed), their paired difference in return and in mean position
  error with 95 % bootstrap intervals, printed and in the JSON's ``held_out`` entry
  (``OUT/tune.json``), and a figure (``OUT/tune.png``: the trials' values and the best so far; the
  held-out differences seed by seed).

From Python, :func:`tune` takes the same arguments (and a policy class of your own)::

    from agents.tuning import tune
    result = tune("hale_env/StarNav-v0", "day-cruise", "greedy", trials=20, seeds=(0, 8))
    result["best"]["params"], result["held_out"]["difference"]["return"]
"""

from __future__ import annotations

import json
import math
import os
import platform
import socket
import time
from pathlib import Path
from typing import Any, Sequence

import gymnasium
import numpy as np

import hale_env  # noqa: F401  (registers the ids)

from .common import atomic_write, versions
from .evaluation.harness import rollout
from .evaluation.stats import bootstrap_ci, paired_comparison
from .policies.batch import RowPolicies
from .policies.params import Param, check_params, tunable_parameters
from .policies.registry import HAND_WRITTEN, TRACK_POLICIES, load_entry_point, policy_class, unlabelled

SAMPLERS = ("cmaes", "tpe")
HELD_OUT_OFFSET = 100_000  # the held-out seeds are S + 100000 ...: never a training seed (0 ... 99999)
IDENTITY_KEYS = ("env_id", "scenario", "overrides", "policy", "fixed", "params", "seeds", "sampler")


def _need_optuna():
    try:
        import optuna
    except ImportError as exc:
        raise ImportError(f"hale-env tune needs the [tune] extra (pip install -e \".[tune]\": optuna and cmaes): "
                          f"{exc}") from None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return optuna


# --- what is tuned -----------------------------------------------------------------------------------

def resolve_policy(policy, env) -> tuple[str, type, dict[str, Any], str]:
    """(name, class, held keyword arguments, entry) of ``policy`` for ``env``: a hand-written spec
    (``greedy``, ``greedy:margin=0.3``), an entry point ``"module:Class"`` of a class of your own, a
    class, or a ``(class, kwargs)`` pair. ``entry`` is how a worker process rebuilds it (the spec or
    the entry point; a class defined in ``__main__`` cannot be)."""
    if isinstance(policy, tuple) and len(policy) == 2 and isinstance(policy[0], type):
        cls, kwargs = policy
        return cls.__name__, cls, dict(kwargs), f"{cls.__module__}:{cls.__qualname__}"
    if isinstance(policy, type):
        return policy.__name__, policy, {}, f"{policy.__module__}:{policy.__qualname__}"
    if not isinstance(policy, str) or not policy.strip():
        raise TypeError(f"policy must be a spec (greedy, greedy:margin=0.3), 'module:Class' or a class, got {policy!r}")
    spec = unlabelled(policy.strip())[1]
    name = spec.partition(":")[0]
    if name in HAND_WRITTEN or name in TRACK_POLICIES:
        name, cls, kwargs = policy_class(spec, env)
        return name, cls, kwargs, spec
    try:
        cls = load_entry_point(spec)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ValueError(f"unknown policy {policy!r}: not a hand-written one ({', '.join(sorted({*HAND_WRITTEN, *TRACK_POLICIES}))}) "
                         f"nor an importable 'module:Class' ({exc})") from None
    if not isinstance(cls, type):
        raise TypeError(f"{policy!r} is not a class")
    return cls.__name__, cls, {}, spec


def search_space(cls, env, held: dict, only: Sequence[str] | None = None) -> tuple[Param, ...]:
    """The parameters the study searches: the class's schema for ``env``, less the ``held`` ones
    and, when ``only`` names some, those alone."""
    params = tunable_parameters(cls, env)
    names = [p.name for p in params]
    if only:
        unknown = sorted(set(only) - set(names))
        if unknown:
            raise ValueError(f"{cls.__name__} has no tunable parameter {', '.join(unknown)} here; its: {', '.join(names)}")
    out = tuple(p for p in params if p.name not in held and (not only or p.name in only))
    if not out:
        raise ValueError(f"nothing left to tune: every tunable parameter of {cls.__name__} ({', '.join(names)}) is held")
    return out


def defaults_of(policy, params: Sequence[Param]) -> dict[str, Any]:
    """The values the built policy runs with (the incumbent's untuned defaults), checked to lie in
    their declared ranges."""
    out = {}
    for p in params:
        if not hasattr(policy, p.attribute):
            raise TypeError(f"{type(policy).__name__} declares {p.name!r} tunable but has no attribute "
                            f"{p.attribute!r} holding its value (Param(attr=...))")
        out[p.name] = p.check(getattr(policy, p.attribute), f"{type(policy).__name__}'s default")
    return out


# --- the flights of a trial ------------------------------------------------------------------------

class Flights:
    """K seeds of one id and scenario in one native vector environment; :meth:`fly` is one policy
    on all of them (one vector call per decision)."""

    def __init__(self, env_id: str, scenario: str, overrides: dict, seeds: Sequence[int]):
        self.seeds = [int(s) for s in seeds]
        self.envs = gymnasium.make_vec(env_id, num_envs=len(self.seeds), vectorization_mode="vector_entry_point",
                                       scenario=scenario, **overrides)
        self.envs.reset(seed=self.seeds)  # the rows' views need flights to read

    def fly(self, cls, kwargs: dict, name: str = "policy"):
        policy = RowPolicies(self.envs, lambda env: cls(env, **kwargs), name=name)
        return rollout(policy, self.envs, self.seeds, name=name)

    def close(self):
        self.envs.close()


_WORKER: dict[str, Any] = {}


def _worker_init(env_id, scenario, overrides, seeds):
    _WORKER["flights"] = Flights(env_id, scenario, overrides, seeds)


def _worker_trial(job):
    """A worker's trial: (entry, held, values) -> the returns and mean position errors by seed."""
    entry, held, values = job
    flights = _WORKER["flights"]
    _, cls, _, _ = resolve_policy(entry, flights.envs.row(0))
    records = flights.fly(cls, {**held, **values})
    return [r.metrics["return"] for r in records], [r.metrics["mean_position_error_m"] for r in records]


def _ray_trial(job):
    """A Ray task's trial: it builds its flights (a task holds no state between calls)."""
    entry, held, values, env_id, scenario, overrides, seeds = job
    _worker_init(env_id, scenario, overrides, seeds)
    try:
        return _worker_trial((entry, held, values))
    finally:
        _WORKER.pop("flights").close()


# --- the study ----------------------------------------------------------------------------------------

def _distribution(optuna, p: Param):
    if p.integer:
        return optuna.distributions.IntDistribution(int(p.low), int(p.high), log=p.log)
    return optuna.distributions.FloatDistribution(float(p.low), float(p.high), log=p.log)


def _sampler(optuna, kind: str, seed: int, x0: dict, n_params: int):
    if kind == "cmaes":
        if n_params < 2:
            raise ValueError("the cmaes sampler searches two or more parameters (CMA-ES in one dimension is Optuna's "
                             "random sampler); give --sampler tpe, or tune more parameters")
        import warnings

        with warnings.catch_warnings():  # x0 is deprecated since Optuna 4.9 (its removal is due in 6.0, the
            warnings.simplefilter("ignore", FutureWarning)  # pin's bound): the search must start at the defaults
            return optuna.samplers.CmaEsSampler(x0=x0, seed=seed, warn_independent_sampling=False)
    if kind == "tpe":
        return optuna.samplers.TPESampler(seed=seed, multivariate=True, warn_independent_sampling=False)
    raise ValueError(f"unknown sampler {kind!r}; known: {', '.join(SAMPLERS)}")


def _storage_url(storage: str | None, out_dir: Path) -> str:
    if storage is None:
        return f"sqlite:///{(out_dir / 'study.db').resolve()}"
    if not isinstance(storage, str) or "://" not in storage:
        raise ValueError(f"--storage is an Optuna storage URL (sqlite:///PATH), got {storage!r}")
    if storage.startswith("sqlite:///"):
        folder = Path(storage[len("sqlite:///"):]).parent
        if not folder.is_dir():
            raise FileNotFoundError(f"--storage {storage}: no folder {folder}")
    return storage


class _Deferred:
    """Ctrl-C held back while the study's bookkeeping runs (a trial asked and marked with its
    process, a trial told), then raised: a study is never left with a trial half made. Outside the
    main thread (where signals cannot be handled) it holds nothing back."""

    def __enter__(self):
        import signal
        import threading

        self.caught, self.previous = False, {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                handler = signal.getsignal(sig)
                if sig == signal.SIGTERM and handler in (signal.SIG_DFL, signal.SIG_IGN, None):
                    continue  # SIGTERM only where it ends the run as Ctrl-C does (hale-env tune)
                self.previous[sig] = signal.signal(sig, self._hold)
        return self

    def _hold(self, signum, frame):
        self.caught = True

    def __exit__(self, *exc):
        import signal

        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        if self.caught and exc[0] is None:
            raise KeyboardInterrupt
        return False


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def fail_stale_trials(study) -> list[int]:
    """Mark failed the trials left running by a process of this machine that is gone (a study cut
    short); their parameters are asked again. Returns their numbers."""
    optuna = _need_optuna()
    host, stale = socket.gethostname(), []
    for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        pid, where = t.user_attrs.get("pid"), t.user_attrs.get("host")
        if where == host and isinstance(pid, int) and pid != os.getpid() and not _pid_alive(pid):
            study.tell(t.number, state=optuna.trial.TrialState.FAIL)
            stale.append(t.number)
    return stale


def _check_identity(study, identity: dict) -> None:
    recorded = study.user_attrs.get("identity")
    if recorded is None:
        optuna = _need_optuna()
        ran = [t for t in study.trials if t.state != optuna.trial.TrialState.WAITING]  # enqueued points are welcome
        if ran:
            raise ValueError(f"study {study.study_name!r} holds {len(ran)} trials of another tool (no "
                             f"hale-env record): give another --study")
        study.set_user_attr("identity", identity)
        return
    differ = [k for k in IDENTITY_KEYS if recorded.get(k) != identity.get(k)]
    if differ:
        raise ValueError(f"study {study.study_name!r} tunes another problem (its "
                         f"{', '.join(f'{k}={recorded.get(k)!r}' for k in differ)}; now "
                         f"{', '.join(f'{k}={identity.get(k)!r}' for k in differ)}): give another --study, or the "
                         f"same arguments to continue it")


def _short(p: Param) -> str:
    return f"{p.name}[{p.low:g},{p.high:g}{',log' if p.log else ''}{',int' if p.integer else ''}]"


def parse_seeds(text: str) -> tuple[int, int]:
    """``S:K`` -> (S, K): K training seeds from S (S >= 0, K >= 2); a ValueError naming what is wrong."""
    start, sep, count = str(text).partition(":")
    try:
        s, k = int(start), int(count)
    except ValueError:
        raise ValueError(f"--seeds is S:K (K training seeds from S, e.g. 0:16), got {text!r}") from None
    if not sep or s < 0 or k < 2:
        raise ValueError(f"--seeds is S:K with S >= 0 and K >= 2 (a paired mean needs two seeds), got {text!r}")
    if s + k > HELD_OUT_OFFSET:
        raise ValueError(f"--seeds {text}: training seeds must stay below {HELD_OUT_OFFSET} (the held-out ones start there)")
    return s, k


def _paired(values: np.ndarray, seed: int = 0) -> dict:
    lo, hi = bootstrap_ci(values, np.random.default_rng(seed))
    return {"mean": float(np.mean(values)), "ci95": [lo, hi], "excludes_zero": bool(lo > 0 or hi < 0)}


def tune(env_id: str, scenario: str, policy, trials: int = 30, seeds: tuple[int, int] | str = (0, 16),
         sampler: str = "cmaes", storage: str | None = None, study: str | None = None, jobs: int = 1,
         ray: bool = False, ray_address: str | None = None, out: str | Path = "results/tune",
         json_path: str | Path | None = None, held_out: int = 30, overrides: dict | None = None,
         params: Sequence[str] | None = None, sampler_seed: int = 0, progress: bool = True,
         make_plot: bool = True) -> dict:
    """Tune ``policy`` on ``env_id`` / ``scenario`` (the module docstring); returns the result
    (what the JSON holds): ``best`` (its parameters, value and interval on the training seeds),
    ``incumbent``, ``trials``, ``held_out``, the files written."""
    optuna = _need_optuna()
    if isinstance(trials, bool) or not isinstance(trials, (int, np.integer)) or trials < 0:
        raise ValueError(f"trials must be a whole number >= 0 (the finished trials to add), got {trials!r}")
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or jobs < 1:
        raise ValueError(f"jobs must be a whole number >= 1, got {jobs!r}")
    if isinstance(held_out, bool) or not isinstance(held_out, (int, np.integer)) or held_out < 0 or held_out == 1:
        raise ValueError(f"held_out must be 0 (none) or a whole number >= 2 (seeds), got {held_out!r}")
    if sampler not in SAMPLERS:
        raise ValueError(f"unknown sampler {sampler!r}; known: {', '.join(SAMPLERS)}")
    start, k = parse_seeds(seeds) if isinstance(seeds, str) else parse_seeds(f"{seeds[0]}:{seeds[1]}")
    train_seeds = list(range(start, start + k))
    overrides = dict(overrides or {})
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if not os.access(out_dir, os.W_OK):
        raise PermissionError(f"--out {out_dir}: not writable")
    json_file = Path(json_path) if json_path is not None else out_dir / "tune.json"
    if not json_file.parent.is_dir():
        raise FileNotFoundError(f"--json {json_file}: no folder {json_file.parent}")
    t_start = time.perf_counter()

    flights = Flights(env_id, scenario, overrides, train_seeds)
    row = flights.envs.row(0)
    name, cls, held, entry = resolve_policy(policy, row)
    space = search_space(cls, row, held, params)
    incumbent_policy = cls(row, **held)
    defaults = defaults_of(incumbent_policy, space)
    held_in_schema = {k: v for k, v in held.items() if k in {p.name for p in tunable_parameters(cls, row)}}
    study_name = study or f"{name}_{env_id.split('/')[-1]}_{Path(str(scenario)).stem}"
    url = _storage_url(storage, out_dir)
    identity = {"env_id": env_id, "scenario": str(scenario), "overrides": {k: repr(v) for k, v in overrides.items()},
                "policy": entry, "fixed": {k: repr(v) for k, v in held.items()},
                "params": [_short(p) for p in space], "seeds": [start, k], "sampler": sampler,
                "sampler_seed": int(sampler_seed), "jobs": int(jobs)}
    if not isinstance(entry, str) or entry.startswith("__main__:"):
        if jobs > 1 or ray:
            raise ValueError(f"{entry}: a class defined in __main__ cannot be rebuilt by a worker process: put it in a "
                             f"module, or tune with jobs=1")

    distributions = {p.name: _distribution(optuna, p) for p in space}
    the_study = optuna.create_study(study_name=study_name, storage=url, direction="maximize", load_if_exists=True,
                                    sampler=_sampler(optuna, sampler, int(sampler_seed), defaults, len(space)))
    _check_identity(the_study, identity)
    # the incumbent on the training seeds, recorded with the study (a continued study checks it)
    inc_records = flights.fly(cls, held, name="incumbent")
    inc_return = np.array([r.metrics["return"] for r in inc_records])
    inc_error = np.array([r.metrics["mean_position_error_m"] for r in inc_records])
    recorded = the_study.user_attrs.get("incumbent_returns")
    if recorded is None:
        the_study.set_user_attr("incumbent_returns", inc_return.tolist())
    elif not np.array_equal(np.array(recorded), inc_return):
        raise ValueError(f"study {study_name!r}: the incumbent's returns on the training seeds differ from those the "
                         f"study recorded (another version of the code or its data?): give another --study")
    stale = fail_stale_trials(the_study)
    done_before = [t for t in the_study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not the_study.trials:
        the_study.enqueue_trial(defaults)  # trial 0: the incumbent itself (value 0)

    pool = None
    if jobs > 1 and not (ray or ray_address):
        import concurrent.futures
        import multiprocessing

        pool = concurrent.futures.ProcessPoolExecutor(
            max_workers=jobs, mp_context=multiprocessing.get_context("spawn"), initializer=_worker_init,
            initargs=(env_id, scenario, overrides, train_seeds))

    from tqdm.auto import tqdm

    bar = tqdm(total=trials, disable=not progress, desc="tuning (trials)")
    finished, asked = 0, []
    try:
        while finished < trials:
            batch = []
            for _ in range(min(jobs, trials - finished)):
                with _Deferred():
                    t = the_study.ask(distributions)
                    t.set_user_attr("pid", os.getpid())
                    t.set_user_attr("host", socket.gethostname())
                    batch.append(t)
                    asked.append(t)
            t0 = time.perf_counter()
            if ray or ray_address:
                from hale_env.distributed import ray_map

                outcomes = ray_map(_ray_trial, [(entry, held, dict(t.params), env_id, scenario, overrides, train_seeds)
                                                for t in batch], address=ray_address)
            elif pool is not None:
                outcomes = list(pool.map(_worker_trial, [(entry, held, dict(t.params)) for t in batch]))
            else:
                outcomes = []
                for t in batch:
                    recs = flights.fly(cls, {**held, **t.params}, name=f"trial {t.number}")
                    outcomes.append(([r.metrics["return"] for r in recs],
                                     [r.metrics["mean_position_error_m"] for r in recs]))
            seconds = (time.perf_counter() - t0) / len(batch)
            for t, (returns, errors) in zip(batch, outcomes):
                d = np.asarray(returns) - inc_return
                with _Deferred():
                    t.set_user_attr("returns", [float(x) for x in returns])
                    t.set_user_attr("mean_position_error_m", float(np.mean(errors)))
                    t.set_user_attr("seconds", seconds)
                    the_study.tell(t, float(d.mean()))
                    asked.remove(t)
                finished += 1
                bar.update()
            bar.set_postfix(best=f"{the_study.best_value:+.3f}")
    except BaseException:
        for t in asked:  # cut short: the trials in flight are failed, asked again when the study goes on
            the_study.tell(t, state=optuna.trial.TrialState.FAIL)
        raise
    finally:
        bar.close()
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    flights.close()

    complete = [t for t in the_study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if not complete:
        raise ValueError(f"study {study_name!r} has no finished trial yet: give trials >= 1")
    best = max(complete, key=lambda t: (t.value, -t.number))
    best_params = check_params(space, dict(best.params))
    d_train = np.asarray(best.user_attrs["returns"]) - inc_return
    result: dict[str, Any] = {
        "env_id": env_id, "scenario": str(scenario), "overrides": overrides, "policy": name, "entry": entry,
        "held": held, "study": study_name, "storage": url, "sampler": sampler, "sampler_seed": int(sampler_seed),
        "jobs": int(jobs), "params": [p.describe() for p in space], "training_seeds": [start, start + k - 1],
        "incumbent": {"params": defaults, "mean_return": float(inc_return.mean()),
                      "mean_position_error_m": float(inc_error.mean())},
        "best": {"trial": best.number, "params": best_params, "value": float(best.value),
                 "training": _paired(d_train), "mean_position_error_m": best.user_attrs["mean_position_error_m"],
                 "is_incumbent": best_params == defaults},
        "trials": [{"number": t.number, "state": t.state.name, "params": dict(t.params), "value": t.value,
                    "seconds": t.user_attrs.get("seconds")} for t in the_study.trials],
        "trials_this_run": finished, "trials_before": len(done_before), "stale_trials_failed": stale,
        "seconds_trials": time.perf_counter() - t_start,
    }

    if held_out:
        h_seeds = list(range(start + HELD_OUT_OFFSET, start + HELD_OUT_OFFSET + held_out))
        t0 = time.perf_counter()
        hf = Flights(env_id, scenario, overrides, h_seeds)
        inc_h = hf.fly(cls, held, name="incumbent")
        tuned_h = hf.fly(cls, {**held, **best_params}, name="tuned")
        hf.close()
        result["held_out"] = {
            "seeds": [h_seeds[0], h_seeds[-1]], "episodes": held_out,
            "incumbent": {m: float(np.mean([r.metrics[m] for r in inc_h])) for m in ("return", "mean_position_error_m")},
            "tuned": {m: float(np.mean([r.metrics[m] for r in tuned_h])) for m in ("return", "mean_position_error_m")},
            "difference": {m: paired_comparison(tuned_h, inc_h, metric=m) for m in ("return", "mean_position_error_m")},
            "per_seed_return_difference": [float(a.metrics["return"] - b.metrics["return"]) for a, b in zip(tuned_h, inc_h)],
            "seconds": time.perf_counter() - t0,
        }
    result["seconds"] = time.perf_counter() - t_start
    result["machine"] = {"cpu": _cpu_name(), "python": platform.python_version(),
                         "versions": versions(["optuna", "cmaes", "numpy", "numba", "gymnasium"])}

    config_path = out_dir / f"{study_name}.yaml"
    record = {"name": study_name, "storage": url, "sampler": sampler, "trials": len(complete),
              "training_seeds": result["training_seeds"], "value": result["best"]["value"],
              "value_ci95": result["best"]["training"]["ci95"], "incumbent": defaults}
    if "held_out" in result:
        h = result["held_out"]["difference"]
        record["held_out"] = {"seeds": result["held_out"]["seeds"], "return_difference": h["return"],
                              "mean_position_error_difference_m": h["mean_position_error_m"]}
    if name in HAND_WRITTEN or name in TRACK_POLICIES:
        from .policies.policy_config import write_policy_config

        write_policy_config(config_path, name, env_id, str(scenario), {**held_in_schema, **best_params}, record)
        result["config"] = str(config_path)
    else:  # a class of one's own: its parameters in a plain YAML, built by the caller
        from hale_env.config import dump_yaml

        atomic_write(config_path, dump_yaml({"policy": entry, "env_id": env_id, "scenario": str(scenario),
                                             "params": best_params, "study": record}, sort_keys=False))
        result["config"] = str(config_path)
    if make_plot:
        plot_path = out_dir / "tune.png"
        plot_study(result, plot_path)
        result["plot"] = str(plot_path)
    result["json"] = str(json_file)
    atomic_write(json_file, json.dumps(_jsonable(result), indent=2) + "\n")
    print(format_result(result))
    return result


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    return x


def format_result(result: dict) -> str:
    """The tuning's summary as text (what ``hale-env tune`` prints)."""
    b, inc = result["best"], result["incumbent"]
    lines = [f"{result['policy']} on {result['env_id']} / {result['scenario']}: study {result['study']} "
             f"({sum(t['state'] == 'COMPLETE' for t in result['trials'])} trials, {result['trials_this_run']} this run; "
             f"{result['sampler']}; training seeds {result['training_seeds'][0]}..{result['training_seeds'][1]})",
             f"  incumbent {inc['params']}: mean return {inc['mean_return']:.3f}",
             f"  best (trial {b['trial']}) {b['params']}",
             f"    paired return gain on the training seeds {b['value']:+.3f} "
             f"[{b['training']['ci95'][0]:+.3f}, {b['training']['ci95'][1]:+.3f}]"
             + ("  (the incumbent itself)" if b["is_incumbent"] else
                "" if b["training"]["excludes_zero"] else
                "  (its interval holds 0: on these seeds it is not told from the incumbent; the best of many "
                "such trials is a lucky draw as often as a better rule)")]
    if "held_out" in result:
        h = result["held_out"]
        dr, de = h["difference"]["return"], h["difference"]["mean_position_error_m"]
        lines += [f"  held out, seeds {h['seeds'][0]}..{h['seeds'][1]}: return {h['tuned']['return']:.3f} against "
                  f"{h['incumbent']['return']:.3f}, paired {dr['mean']:+.3f} [{dr['ci95'][0]:+.3f}, {dr['ci95'][1]:+.3f}]; "
                  f"mean position error {h['tuned']['mean_position_error_m']:.1f} m against "
                  f"{h['incumbent']['mean_position_error_m']:.1f} m, paired {de['mean']:+.1f} m "
                  f"[{de['ci95'][0]:+.1f}, {de['ci95'][1]:+.1f}]"]
    lines.append(f"  wrote {result['config']} (load it as {result['policy']}:config={result['config']}) and "
                 f"{result['json']}; {result['seconds']:.0f} s")
    return "\n".join(lines)


def plot_study(result: dict, path: Path) -> None:
    """The trials' values (and the best so far) against their number; the held-out paired return
    differences seed by seed with their mean and interval."""
    from hale_env.reproduce.common import pyplot

    from .evaluation.report import _save_figure

    plt = pyplot()
    has_h = "held_out" in result
    fig, axes = plt.subplots(1, 2 if has_h else 1, figsize=(11 if has_h else 6, 4), squeeze=False)
    ax = axes[0, 0]
    done = [t for t in result["trials"] if t["state"] == "COMPLETE"]
    n = [t["number"] for t in done]
    v = [t["value"] for t in done]
    ax.plot(n, v, "o", ms=4, alpha=0.7, label="trial")
    ax.plot(n, np.maximum.accumulate(v), "-", color="C3", label="best so far")
    ax.axhline(0.0, color="k", lw=0.8, ls=":")
    ax.set_xlabel("trial")
    ax.set_ylabel("paired mean return gain over the incumbent")
    ax.set_title(f"{result['policy']} on {result['env_id'].split('/')[-1]} / {result['scenario']} ({result['sampler']})",
                 fontsize=10)
    ax.legend(fontsize=8)
    if has_h:
        h = result["held_out"]
        d = np.sort(h["per_seed_return_difference"])
        ax = axes[0, 1]
        ax.bar(np.arange(d.size), d, color=np.where(d >= 0, "C2", "C3"))
        ci = h["difference"]["return"]["ci95"]
        ax.axhline(h["difference"]["return"]["mean"], color="k", lw=1.2, label="mean")
        ax.axhspan(ci[0], ci[1], color="k", alpha=0.12, label="95 % interval")
        ax.set_xlabel("held-out seed (sorted)")
        ax.set_ylabel("return, tuned - incumbent")
        ax.set_title(f"held out: seeds {h['seeds'][0]}..{h['seeds'][1]}", fontsize=10)
        ax.legend(fontsize=8)
    fig.tight_layout()
    _save_figure(fig, path)
    plt.close(fig)


__all__ = ["Flights", "HELD_OUT_OFFSET", "SAMPLERS", "defaults_of", "fail_stale_trials", "format_result",
           "parse_seeds", "plot_study", "resolve_policy", "search_space", "tune"]
