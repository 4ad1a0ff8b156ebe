"""Train a Stable-Baselines3 agent on a hale-env environment.

    hale-env train --algo ppo --env hale_env/StarNav-v0 --scenario day-cruise --timesteps 200000

or :func:`train` from Python, given a :class:`TrainConfig` (or its fields as keywords). One run
writes, under ``OUT/RUN`` (``RUN`` = ``ALGO_ENV_SCENARIO_seedS``, with ``_2``, ``_3`` ... when
taken):

* ``final_model.zip``, in hale-env's model format (:mod:`agents.sb3.model`: weights as
  safetensors, the metadata inside as JSON: algorithm, environment id, scenario and overrides,
  spaces, timesteps, seed, hyperparameters, versions, wall time, and the exact ``hale-env train``
  command line that reproduces the run; loading it runs no code);
* ``best_model.zip``, the model of best mean evaluation return so far;
* ``checkpoints/ckpt_N_steps.zip`` every ``checkpoint_freq`` timesteps (with the optimizer's
  state: :func:`resume` goes on from the last);
* ``eval/evaluations.npz`` (every evaluation's returns), ``monitor/`` (every training
  episode's return and length);
* TensorBoard logs in ``OUT/tb/RUN_1`` (``tensorboard --logdir OUT/tb``).

Every model file is written atomically (a temporary file beside it, then a rename): a run cut
short leaves the last whole checkpoint, never a 0-byte one. SIGINT (Ctrl-C) stops the run at
the next environment step: the model so far is saved as a checkpoint and
:class:`TrainingInterrupted` raised (``hale-env train`` says where, exit status 130);
``hale-env train --resume OUT/RUN`` (:func:`resume`) goes on from the last checkpoint to the
run's timesteps. A resumed run is not the uncut one bit for bit: its environments start fresh
episodes (seeded ``S + timesteps done``), and a DQN's replay buffer starts empty.

Hyperparameters come from ``configs/agents/ALGO.yaml`` (or ``config_path``), read and validated
by :mod:`agents.sb3.hyperparameters`; the number of environments and timesteps come from the
run's :class:`TrainConfig`, not the file.

Seeds: with ``seed=S`` and ``n_envs=K`` the training environments are reset with seeds
``S, S+1, ..., S+K-1`` (the VecEnv's seeding, by Stable-Baselines3 from the model's seed) and
later episodes follow from each environment's own stream; the evaluation environment is seeded
``S + 10_000`` before every evaluation, so each evaluation flies the same ``n_eval_episodes``
episodes, none of which training sees.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import re
import signal
import threading
import time
import warnings
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, field_validator

from hale_env.config import StrictModel

from ..common import atomic_open, check_env_id, describe_space, override_words, run_dir, train_command, versions
from .env import ALGOS, EVAL_SEED_OFFSET, algo_class, make_vec_env, needs_flattening
from .hyperparameters import hyperparameter_file, load_hyperparameters, validate_hyperparameters
from .model import ModelFileError, apply_vecnormalize_statistics, load_for_training, read_metadata, save_model

DEFAULT_OUT = Path("agents") / "runs"


class TrainConfig(StrictModel):
    """One training run, validated as it is built: an unknown key or a bad value is a
    :class:`~hale_env.config.ConfigError` naming it (through ``TrainConfig.from_dict`` and
    :func:`train`; pydantic's ValidationError when built directly). :meth:`command_line` is the
    ``hale-env train`` command that runs exactly this training (the model records it), and
    :meth:`from_args` builds one from that command's parsed arguments.

    ``vec="native"``: the native vector environment, all flights in one numba call over
    ``NUMBA_NUM_THREADS`` threads; ``"subproc"``: one process each, as many as cores (their
    workers start by "forkserver", :data:`agents.sb3.env.START_METHOD`: a script training so must
    do it under ``if __name__ == "__main__":``, as the ``hale-env`` command does); ``"dummy"``:
    one after the other in this process; the same episodes by all three.

    ``torch_threads`` (default 1; ``None`` leaves torch's own setting) is set for the run and
    restored after it. For a 64x64 MLP one thread is enough, and torch's thread pool, spinning
    between the small forward passes of a rollout, starves the environments of CPU: on the
    2-CPU development machine PPO on StarNav-v0 ran at 58 timesteps/s with torch's default of 2
    threads against 337 with one. ``argv``: the command line as typed, recorded beside the
    canonical one.
    """

    algo: str
    env_id: str
    scenario: str
    timesteps: int = Field(ge=1)
    seed: int = Field(0, ge=0)
    n_envs: int = Field(8, ge=1)
    out_dir: Path = DEFAULT_OUT
    config_path: Path | None = None
    overrides: dict[str, Any] = Field(default_factory=dict)
    eval_freq: int = Field(20_000, ge=1)
    n_eval_episodes: int = Field(5, ge=1)
    checkpoint_freq: int = Field(50_000, ge=1)
    vec: Literal["native", "subproc", "dummy"] = "native"
    progress: bool = True
    torch_threads: int | None = Field(1, ge=1)
    argv: tuple[str, ...] | None = None
    verbose: int = Field(0, ge=0)

    @field_validator("algo")
    @classmethod
    def _known_algorithm(cls, value: str) -> str:
        if value not in ALGOS:
            raise ValueError(f"unknown algorithm {value!r}; known: {', '.join(ALGOS)}")
        return value

    @field_validator("env_id")
    @classmethod
    def _registered_id(cls, value: str) -> str:
        check_env_id(value)
        return value

    @field_validator("scenario", mode="before")
    @classmethod
    def _scenario_text(cls, value):
        return str(value) if isinstance(value, Path) else value

    @classmethod
    def from_args(cls, args, argv: list[str] | None = None) -> "TrainConfig":
        """The run of ``hale-env train``'s parsed arguments (:func:`hale_env.cli.build_parser`);
        ``argv``: the command line as typed."""
        return cls.from_dict({
            "algo": args.algo, "env_id": args.env, "scenario": args.scenario, "timesteps": args.timesteps,
            "seed": args.seed, "n_envs": args.n_envs, "out_dir": args.out, "config_path": args.config,
            "overrides": dict(args.override or []), "eval_freq": args.eval_freq,
            "n_eval_episodes": args.eval_episodes, "checkpoint_freq": args.checkpoint_freq, "vec": args.vec,
            "progress": not args.no_progress, "argv": argv}, source="hale-env train")

    @property
    def run_name(self) -> str:
        """``ALGO_ENV_SCENARIO_seedS``, the run's folder (and TensorBoard log) name."""
        return f"{self.algo}_{self.env_id.split('/')[-1]}_{Path(self.scenario).stem}_seed{self.seed}"

    @property
    def hyperparameter_file(self) -> Path:
        return hyperparameter_file(self.algo, self.config_path)

    def command_line(self) -> str:
        """The ``hale-env train`` command that runs exactly this training."""
        words: list[Any] = ["--algo", self.algo, "--env", self.env_id, "--scenario", self.scenario,
                            "--timesteps", self.timesteps, "--seed", self.seed, "--n-envs", self.n_envs,
                            "--out", self.out_dir]
        if self.config_path is not None:
            words += ["--config", self.config_path]
        words += override_words(self.overrides)
        words += ["--eval-freq", self.eval_freq, "--eval-episodes", self.n_eval_episodes,
                  "--checkpoint-freq", self.checkpoint_freq, "--vec", self.vec]
        return train_command(words)


# --- the run's callbacks --------------------------------------------------------------------------

class TrainingInterrupted(KeyboardInterrupt):
    """A run stopped by SIGINT: ``path``, the checkpoint of the model so far; ``run``, its folder."""

    def __init__(self, path: Path, run: Path, timesteps: int):
        super().__init__(f"interrupted at {timesteps} timesteps; the model so far: {path}")
        self.path, self.run, self.timesteps = path, run, timesteps


class _StopFlag:
    """SIGINT sets the flag (the run stops at the next step, its state whole); a second SIGINT
    raises KeyboardInterrupt at once. Installed in the main thread only."""

    def __init__(self):
        self.set = False
        self._previous = None

    def _handler(self, signum, frame):
        if self.set:
            raise KeyboardInterrupt
        self.set = True

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
        return False


def _callbacks(config: TrainConfig, base_meta: dict, folder: Path, eval_env, normalized: bool, stop: _StopFlag,
               start_timesteps: int = 0, best_so_far: float | None = None):
    """The run's checkpoints and its evaluations on the same episodes each time (the best model
    kept), every model in hale-env's format and written atomically; a callback that stops the
    run when ``stop`` is set."""
    from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    eval_seed = config.seed + EVAL_SEED_OFFSET

    def meta_for(kind: str, model) -> dict:
        return {**base_meta, "kind": kind, "saved_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")}

    def save(path: Path, meta: dict, model) -> Path:
        return save_model(model, path, meta, vecnormalize=model.get_vec_normalize_env() if normalized else None)

    class Checkpoint(BaseCallback):
        """A checkpoint every ``checkpoint_freq`` timesteps: ``checkpoints/ckpt_N_steps.zip``."""

        def __init__(self):
            super().__init__()
            self.next_at = (start_timesteps // config.checkpoint_freq + 1) * config.checkpoint_freq

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next_at:
                meta = meta_for("checkpoint", self.model)
                meta["best_mean_reward_so_far"] = evaluation.best_so_far()
                save(folder / "checkpoints" / f"ckpt_{self.num_timesteps}_steps.zip", meta, self.model)
                while self.next_at <= self.num_timesteps:
                    self.next_at += config.checkpoint_freq
            return True

    class Stop(BaseCallback):
        """Ends the run at the next step once SIGINT has set the flag."""

        def _on_step(self) -> bool:
            return not stop.set

    class BestModel(BaseCallback):
        """Called by the evaluation when it finds a new best: the model saved as ``best_model.zip``."""

        def _on_step(self) -> bool:
            meta = meta_for("best", self.model)
            meta["best_mean_reward"] = float(self.parent.best_mean_reward)
            save(folder / "best_model.zip", meta, self.model)
            return True

    class SameEpisodes:
        """Re-seed the evaluation environment before every evaluation: the same episodes each time;
        the evaluations' record ``eval/evaluations.npz`` rewritten whole after each."""

        def _init_callback(self) -> None:
            # the evaluation env is a DummyVecEnv beside a SubprocVecEnv on purpose (it runs
            # between rollouts, when the workers idle): not the mistake this warning is about
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
                super()._init_callback()
            self._load_record()

        def _load_record(self) -> None:
            """A resumed run's evaluations so far (np.load without pickles)."""
            path = folder / "eval" / "evaluations.npz"
            if start_timesteps and path.exists():
                with np.load(path, allow_pickle=False) as old:
                    keep = old["timesteps"] <= start_timesteps
                    self.evaluations_timesteps = old["timesteps"][keep].tolist()
                    self.evaluations_results = old["results"][keep].tolist()
                    self.evaluations_length = old["ep_lengths"][keep].tolist()
            if best_so_far is not None:
                self.best_mean_reward = best_so_far

        def best_so_far(self):
            return float(self.best_mean_reward) if np.isfinite(self.best_mean_reward) else None

        def _on_step(self) -> bool:
            evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
            if evaluating:
                self.eval_env.seed(eval_seed)
            result = super()._on_step()
            if evaluating and self.evaluations_timesteps:
                with atomic_open(folder / "eval" / "evaluations.npz", "wb") as fh:
                    np.savez(fh, timesteps=self.evaluations_timesteps, results=self.evaluations_results,
                             ep_lengths=self.evaluations_length)
                scratch = Path(str(self.log_path) + ".npz")
                if scratch.exists():
                    scratch.unlink()
            return result

    eval_base = MaskableEvalCallback if config.algo == "maskable-ppo" else EvalCallback
    Eval = type("SameEpisodesEval", (SameEpisodes, eval_base), {})
    (folder / "eval").mkdir(parents=True, exist_ok=True)
    # SB3 writes its own record, in place, to this scratch name; the whole one is written after it
    evaluation = Eval(eval_env, n_eval_episodes=config.n_eval_episodes,
                      eval_freq=max(config.eval_freq // config.n_envs, 1),
                      log_path=str(folder / "eval" / ".sb3-scratch"), best_model_save_path=None,
                      deterministic=True, callback_on_new_best=BestModel(), verbose=0)
    return [Stop(), Checkpoint(), evaluation]


def _checked(config, fields) -> "TrainConfig":
    if config is None:
        return TrainConfig.from_dict(fields, source="train()")
    if fields:
        raise TypeError(f"train() takes a TrainConfig or its fields as keywords, not both (got {sorted(fields)})")
    if not isinstance(config, TrainConfig):
        raise TypeError(f"train() takes a TrainConfig, got {type(config).__name__}")
    return config


def train(config: TrainConfig | None = None, /, **fields) -> Path:
    """Train the run ``config`` (a :class:`TrainConfig`, or its fields as keywords, validated the
    same way): ``algo`` on ``gymnasium.make(env_id, scenario=scenario, **overrides)`` for
    ``timesteps`` steps on ``n_envs`` environments; return the path of the final model.

    Every ``eval_freq`` timesteps the deterministic policy flies ``n_eval_episodes`` episodes on
    the evaluation seeds (``seed + 10_000``: see the module docstring) and the best so far is
    kept; a checkpoint every ``checkpoint_freq`` timesteps. SIGINT saves the model so far as a
    checkpoint and raises :class:`TrainingInterrupted` (:func:`resume` goes on from it).
    """
    c = _checked(config, fields)
    algo_class(c.algo)
    import gymnasium as gym

    overrides = dict(c.overrides)
    raw_hp = load_hyperparameters(c.algo, c.env_id, c.config_path)
    hp = validate_hyperparameters(c.algo, raw_hp, where=str(c.hyperparameter_file))
    policy = hp.pop("policy")

    # a bad scenario or override fails here, in this process, before any worker starts
    probe = gym.make(c.env_id, scenario=c.scenario, **overrides)
    env_action_space = probe.action_space
    scenario_config = probe.unwrapped.scenario.model_dump(mode="json")
    probe.close()
    folder = run_dir(c.out_dir, c.run_name)
    base_meta = {
        "algo": c.algo, "env_id": c.env_id, "scenario": c.scenario, "overrides": overrides,
        "scenario_config": scenario_config,
        "action_space": describe_space(env_action_space),
        "flatten_multidiscrete": needs_flattening(c.algo, env_action_space),
        "seed": c.seed, "n_envs": c.n_envs, "vec": c.vec, "total_timesteps": c.timesteps,
        "train_seeds": list(range(c.seed, c.seed + c.n_envs)), "eval_seed": c.seed + EVAL_SEED_OFFSET,
        "eval_freq": c.eval_freq, "n_eval_episodes": c.n_eval_episodes, "checkpoint_freq": c.checkpoint_freq,
        "hyperparameters": {"policy": policy, **raw_hp},
        "config_path": str(c.hyperparameter_file),
        "command": c.command_line(), "argv": list(c.argv) if c.argv is not None else None,
        "run_dir": str(folder), "torch_threads": c.torch_threads,
        "versions": versions(("stable_baselines3", "sb3_contrib", "torch", "gymnasium")),
    }
    return _learn(c, folder, base_meta)


# the keys of a model's metadata that belong to one save, not to the run
_PER_SAVE = {"format", "format_version", "kind", "saved_utc", "model_action_space", "observation_space", "timesteps",
             "algorithm_state", "vecnormalize", "optimizer", "best_mean_reward", "best_mean_reward_so_far",
             "train_seconds", "timesteps_per_s"}


def last_checkpoint(run: str | Path) -> Path:
    """The checkpoint of most timesteps in ``RUN/checkpoints`` that reads whole; FileNotFoundError
    when there is none."""
    folder = Path(run) / "checkpoints"
    found = []
    for p in folder.glob("ckpt_*_steps.zip"):
        m = re.fullmatch(r"ckpt_(\d+)_steps\.zip", p.name)
        if m:
            found.append((int(m.group(1)), p))
    for _, p in sorted(found, reverse=True):
        try:
            read_metadata(p)
            return p
        except ModelFileError as exc:  # cannot happen to a file written atomically; said, not hidden
            warnings.warn(f"skipping a damaged checkpoint: {exc}", stacklevel=2)
    raise FileNotFoundError(f"no checkpoint in {folder} to resume from (a run writes one every checkpoint_freq "
                            f"timesteps, and one when Ctrl-C stops it)")


def resume(run: str | Path, progress: bool = True) -> Path:
    """Go on with the run in folder ``run`` (``OUT/RUN``) from its last checkpoint
    (:func:`last_checkpoint`: its weights, optimizer state, counters and VecNormalize statistics)
    to the run's timesteps, in the same folder; return the path of the final model. The run's
    configuration is the checkpoint's own record (its hyperparameters as recorded, not the file as
    it is now); a scenario that has changed since is a ValueError naming what changed."""
    from ..common import scenario_change

    run = Path(run)
    if not run.is_dir():
        raise FileNotFoundError(f"no run folder {run}")
    ckpt = last_checkpoint(run)
    meta = read_metadata(ckpt)
    problem = scenario_change(meta)
    if problem:
        raise ValueError(f"the run {run} cannot resume: {problem}")
    c = TrainConfig.from_dict({
        "algo": meta["algo"], "env_id": meta["env_id"], "scenario": meta["scenario"],
        "timesteps": meta["total_timesteps"], "seed": meta["seed"], "n_envs": meta["n_envs"], "out_dir": run.parent,
        "config_path": meta.get("config_path"), "overrides": meta.get("overrides") or {},
        "eval_freq": meta["eval_freq"], "n_eval_episodes": meta["n_eval_episodes"],
        "checkpoint_freq": meta.get("checkpoint_freq", 50_000), "vec": meta["vec"], "progress": progress,
        "torch_threads": meta.get("torch_threads", 1)}, source=f"the checkpoint {ckpt}")
    done = int(meta["timesteps"])
    if done >= c.timesteps:
        raise ValueError(f"the run {run} has done its {c.timesteps} timesteps already (its last checkpoint {ckpt} "
                         f"is at {done})")
    base_meta = {k: v for k, v in meta.items() if k not in _PER_SAVE}
    base_meta["run_dir"] = str(run)
    base_meta["resumed"] = [*(meta.get("resumed") or []), {
        "from": str(ckpt), "timesteps": done, "utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")}]
    return _learn(c, run, base_meta, start=(ckpt, meta))


def _learn(c: TrainConfig, folder: Path, base_meta: dict, start: tuple[Path, dict] | None = None) -> Path:
    """The training of a new run (``start`` None) or of one resumed from the checkpoint
    ``start = (path, metadata)``."""
    hp = validate_hyperparameters(c.algo, dict(base_meta["hyperparameters"]), where=f"{folder}: hyperparameters")
    normalize = hp.pop("normalize", False)
    frame_stack = hp.pop("frame_stack", 1)
    policy = hp.pop("policy")
    overrides = dict(c.overrides)
    done = 0 if start is None else int(start[1]["timesteps"])
    tag = "" if start is None else f"resumed_{done}"

    import torch

    threads_before = torch.get_num_threads()
    if c.torch_threads is not None:
        torch.set_num_threads(c.torch_threads)
    env = eval_env = None
    stop = _StopFlag()
    try:
        env = make_vec_env(c.env_id, c.scenario, c.n_envs, c.seed + done, c.algo, overrides, vec=c.vec,
                           monitor_dir=folder / "monitor" / tag)
        eval_env = make_vec_env(c.env_id, c.scenario, 1, c.seed + EVAL_SEED_OFFSET, c.algo, overrides, vec="dummy",
                                monitor_dir=folder / "eval" / tag)
        if normalize:
            from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

            # the evaluation's wrappers as the training's (SB3 syncs the statistics wrapper by
            # wrapper): the native env comes in a VecMonitor, the evaluation's DummyVecEnv not
            if isinstance(env, VecMonitor) and not isinstance(eval_env, VecMonitor):
                eval_env = VecMonitor(eval_env)
            kwargs = normalize if isinstance(normalize, dict) else {}
            env = VecNormalize(env, gamma=hp.get("gamma", 0.99), **kwargs)
            eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                    **{k: v for k, v in kwargs.items() if k != "norm_reward"})
            if start is not None and start[1].get("vecnormalize"):
                apply_vecnormalize_statistics(env, start[1]["vecnormalize"], f"model {start[0]}")
        if frame_stack > 1:  # after the normalisation: the frames stacked are those the policy sees
            from stable_baselines3.common.vec_env import VecFrameStack

            env, eval_env = VecFrameStack(env, frame_stack), VecFrameStack(eval_env, frame_stack)
        common = {"tensorboard_log": str(c.out_dir / "tb"), "verbose": c.verbose}
        if start is None:
            model = algo_class(c.algo)(policy, env, seed=c.seed, device="cpu", **common, **hp)
        else:
            model = load_for_training(start[0], env, seed=c.seed + done, **common)
        best = None if start is None else start[1].get("best_mean_reward_so_far")
        callbacks = _callbacks(c, base_meta, folder, eval_env, bool(normalize), stop, done, best)
        t0 = time.perf_counter()
        with stop:
            model.learn(total_timesteps=c.timesteps - done, callback=callbacks, progress_bar=c.progress,
                        tb_log_name=c.run_name, reset_num_timesteps=start is None)
        seconds = time.perf_counter() - t0
        best = callbacks[2].best_so_far()
        vecnormalize = model.get_vec_normalize_env() if normalize else None
        now = dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")
        if stop.set:
            meta = {**base_meta, "kind": "interrupted", "saved_utc": now, "best_mean_reward_so_far": best}
            path = save_model(model, folder / "checkpoints" / f"ckpt_{model.num_timesteps}_steps.zip", meta,
                              vecnormalize=vecnormalize)
            raise TrainingInterrupted(path, folder, int(model.num_timesteps))
        meta = {**base_meta, "kind": "final", "saved_utc": now, "train_seconds": round(seconds, 2),
                "timesteps_per_s": round((model.num_timesteps - done) / seconds, 1), "best_mean_reward": best}
        return save_model(model, folder / "final_model.zip", meta, vecnormalize=vecnormalize)
    finally:
        for venv in (env, eval_env):
            if venv is not None:
                venv.close()
        torch.set_num_threads(threads_before)
        with contextlib.suppress(OSError):  # SB3's scratch folder of its own evaluation record, empty by now
            (folder / "eval" / ".sb3-scratch").rmdir()


def main(args, argv: list[str] | None = None) -> int:
    """The ``hale-env train`` sub-command (arguments parsed by :mod:`hale_env.cli`; ``argv`` as typed);
    ``--resume RUN`` goes on with a run (:func:`resume`)."""
    if getattr(args, "resume", None) is not None:
        path = resume(args.resume, progress=not args.no_progress)
    else:
        path = train(TrainConfig.from_args(args, argv))
    meta = read_metadata(path)
    best = meta.get("best_mean_reward")
    print(f"{meta['algo']} on {meta['env_id']} ({meta['scenario']}): {meta['timesteps']} timesteps in "
          f"{meta['train_seconds']:.1f} s ({meta['timesteps_per_s']:.0f} timesteps/s)"
          + (f", best mean evaluation return {best:.2f}" if best is not None else ""))
    print(f"final model: {path}")
    if (path.parent / "best_model.zip").exists():
        print(f"best model:  {path.parent / 'best_model.zip'}")
    print(f"tensorboard: tensorboard --logdir {path.parent.parent / 'tb'}")
    return 0


__all__ = ["DEFAULT_OUT", "TrainConfig", "TrainingInterrupted", "last_checkpoint", "main", "resume", "train"]
