"""Train a Stable-Baselines3 agent on a hale-env environment (layer 7 of DESIGN.md).

    hale-env train --algo ppo --env hale_env/StarNav-v0 --scenario day-cruise --timesteps 200000

or :func:`train` from Python. One run writes, under ``OUT/RUN`` (``RUN`` =
``ALGO_ENV_SCENARIO_seedS``, with ``_2``, ``_3`` ... when taken):

* ``final_model.zip`` and ``final_model.json`` (the metadata: algorithm, environment id,
  scenario and overrides, spaces, timesteps, seed, hyperparameters, versions, wall time, and
  the exact ``hale-env train`` command line that reproduces the run);
* ``best_model.zip`` / ``.json``, the model of best mean evaluation return so far;
* ``checkpoints/ckpt_N_steps.zip`` / ``.json`` every ``checkpoint_freq`` timesteps;
* ``eval/evaluations.npz`` (every evaluation's returns), ``monitor/`` (every training
  episode's return and length);
* TensorBoard logs in ``OUT/tb/RUN_1`` (``tensorboard --logdir OUT/tb``).

Hyperparameters come from ``configs/agents/ALGO.yaml`` (or ``config_path``), in the manner of
rl-baselines3-zoo: a ``default`` mapping and, optionally, one mapping per environment id whose
keys replace the default's. Keys are the algorithm's constructor arguments (``policy``,
``n_steps``, ``batch_size``, ``learning_rate``, ``gamma``, ``ent_coef``, ``policy_kwargs`` with
``net_arch`` and ``activation_fn`` by name, ...) and ``normalize`` (``true`` or VecNormalize
arguments; off unless asked, its statistics then saved beside every model) and ``frame_stack``
(K >= 1, default 1: the policy sees the last K observations side by side, SB3's VecFrameStack,
zeros before an episode's first; a loaded model stacks its observations itself, see
:class:`agents.sb3.SB3Policy`). An unknown key or
a value out of range is a :class:`~hale_env.config.ConfigError` naming it. The number of
environments and timesteps come from the call, not the file.

Seeds: with ``seed=S`` and ``n_envs=K`` the training environments are reset with seeds
``S, S+1, ..., S+K-1`` (the VecEnv's seeding, by Stable-Baselines3 from the model's seed) and
later episodes follow from each environment's own stream; the evaluation environment is seeded
``S + 10_000`` before every evaluation, so each evaluation flies the same ``n_eval_episodes``
episodes, none of which training sees.
"""

from __future__ import annotations

import datetime as dt
import inspect
import platform
import shlex
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from hale_env.config import CONFIG_DIR as HALE_CONFIG_DIR, ConfigError, read_yaml_mapping

from .sb3 import (ALGOS, EVAL_SEED_OFFSET, VEC_KINDS, algo_class, describe_space, make_vec_env, needs_flattening,
                  save_model, write_metadata, vecnormalize_path)

CONFIG_DIR = HALE_CONFIG_DIR / "agents"  # configs/agents, in the wheel too
DEFAULT_OUT = Path("agents") / "runs"

# set by train() itself, never by the file
_RESERVED = {"self", "env", "seed", "verbose", "device", "tensorboard_log", "_init_setup_model",
             "rollout_buffer_class", "replay_buffer_class"}
_FROM_CALL = {"n_envs": "--n-envs", "n_timesteps": "--timesteps", "n_timesteps_total": "--timesteps",
              "seed": "--seed"}
_NORMALIZE_KEYS = {"norm_obs", "norm_reward", "clip_obs", "clip_reward", "epsilon"}
_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "silu", "gelu")


# --- hyperparameters ----------------------------------------------------------------------------

def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


# key -> (test, what is allowed)
_RULES: dict[str, tuple[Any, str]] = {
    "policy": (lambda v: v == "MlpPolicy", "'MlpPolicy' (the observation is one Box)"),
    "learning_rate": (lambda v: _is_number(v) and v > 0, "a number > 0"),
    "n_steps": (lambda v: _is_int(v) and v >= 1, "a whole number >= 1"),
    "batch_size": (lambda v: _is_int(v) and v >= 1, "a whole number >= 1"),
    "n_epochs": (lambda v: _is_int(v) and v >= 1, "a whole number >= 1"),
    "buffer_size": (lambda v: _is_int(v) and v >= 1, "a whole number >= 1"),
    "learning_starts": (lambda v: _is_int(v) and v >= 0, "a whole number >= 0"),
    "target_update_interval": (lambda v: _is_int(v) and v >= 1, "a whole number >= 1"),
    "gradient_steps": (lambda v: _is_int(v) and (v >= 1 or v == -1), "a whole number >= 1, or -1"),
    "train_freq": (lambda v: (_is_int(v) and v >= 1) or (isinstance(v, (list, tuple)) and len(v) == 2
                   and _is_int(v[0]) and v[0] >= 1 and v[1] in ("step", "episode")),
                   "a whole number >= 1 or [N, 'step'|'episode']"),
    "gamma": (lambda v: _is_number(v) and 0 < v <= 1, "a number in (0, 1]"),
    "gae_lambda": (lambda v: _is_number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "tau": (lambda v: _is_number(v) and 0 < v <= 1, "a number in (0, 1]"),
    "exploration_fraction": (lambda v: _is_number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "exploration_initial_eps": (lambda v: _is_number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "exploration_final_eps": (lambda v: _is_number(v) and 0 <= v <= 1, "a number in [0, 1]"),
    "clip_range": (lambda v: _is_number(v) and v > 0, "a number > 0"),
    "clip_range_vf": (lambda v: v is None or (_is_number(v) and v > 0), "null or a number > 0"),
    "ent_coef": (lambda v: _is_number(v) and v >= 0, "a number >= 0"),
    "vf_coef": (lambda v: _is_number(v) and v >= 0, "a number >= 0"),
    "max_grad_norm": (lambda v: _is_number(v) and v > 0, "a number > 0"),
    "target_kl": (lambda v: v is None or (_is_number(v) and v > 0), "null or a number > 0"),
    "normalize_advantage": (lambda v: isinstance(v, bool), "true or false"),
    "use_rms_prop": (lambda v: isinstance(v, bool), "true or false"),
    "use_sde": (lambda v: v is False, "false (gSDE is for continuous actions)"),
    "normalize": (lambda v: isinstance(v, bool) or (isinstance(v, dict) and set(v) <= _NORMALIZE_KEYS),
                  f"true, false or a mapping of {sorted(_NORMALIZE_KEYS)}"),
    "frame_stack": (lambda v: _is_int(v) and v >= 1, "a whole number >= 1 (the observations stacked)"),
}


def allowed_keys(algo: str) -> list[str]:
    """The hyperparameters a config may set for ``algo``."""
    params = inspect.signature(algo_class(algo).__init__).parameters
    return sorted((set(params) - _RESERVED) | {"normalize", "frame_stack"})


def activation_classes() -> dict:
    """The activation functions a config may name (``policy_kwargs.activation_fn``): name -> torch class."""
    import torch.nn as nn

    return {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU, "silu": nn.SiLU,
            "gelu": nn.GELU}


def _check_policy_kwargs(value, where: str) -> dict:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}.policy_kwargs: must be a mapping (net_arch, activation_fn, ...), got {value!r}")
    out = dict(value)
    arch = out.get("net_arch")
    if arch is not None:
        def layers(x):
            return isinstance(x, list) and all(_is_int(n) and n >= 1 for n in x)
        ok = layers(arch) or (isinstance(arch, dict) and set(arch) <= {"pi", "vf", "qf"} and all(map(layers, arch.values())))
        if not ok:
            raise ConfigError(f"{where}.policy_kwargs.net_arch: a list of layer widths ([64, 64]) or a mapping "
                              f"pi/vf (or qf) -> list, got {arch!r}")
    act = out.get("activation_fn")
    if act is not None:
        names = activation_classes()
        if act not in names:
            raise ConfigError(f"{where}.policy_kwargs.activation_fn: unknown {act!r}; known: {', '.join(_ACTIVATIONS)}")
        out["activation_fn"] = names[act]
    return out


def validate_hyperparameters(algo: str, hp: dict[str, Any], where: str = "config") -> dict[str, Any]:
    """``hp`` checked for ``algo``: unknown keys and bad values are a ConfigError naming them;
    returns a copy ready for the algorithm (``train_freq`` as a tuple, ``activation_fn`` as a class)."""
    allowed = allowed_keys(algo)
    problems = []
    for key, value in hp.items():
        if key in _FROM_CALL:
            problems.append(f"  {key}: set by the call ({_FROM_CALL[key]}), not the config")
        elif key not in allowed:
            problems.append(f"  {key}: unknown key for {algo}; known: {', '.join(allowed)}")
        elif key in _RULES and not _RULES[key][0](value):
            problems.append(f"  {key}: must be {_RULES[key][1]}, got {value!r}")
    if problems:
        raise ConfigError(f"{where}: invalid hyperparameters\n" + "\n".join(problems))
    out = dict(hp)
    if "policy_kwargs" in out:
        out["policy_kwargs"] = _check_policy_kwargs(out["policy_kwargs"], where)
    if isinstance(out.get("train_freq"), list):
        out["train_freq"] = tuple(out["train_freq"])
    out.setdefault("policy", "MlpPolicy")
    return out


def load_hyperparameters(algo: str, env_id: str, config_path: str | Path | None = None) -> dict[str, Any]:
    """The ``default`` section of the algorithm's config with the ``env_id`` section over it,
    as written in the file (validated; :func:`validate_hyperparameters` converts it)."""
    algo_class(algo)
    path = Path(config_path) if config_path is not None else CONFIG_DIR / f"{algo}.yaml"
    if not path.exists():
        raise FileNotFoundError(f"no hyperparameter file {path}")
    data = read_yaml_mapping(path, "a mapping of 'default' and environment ids to hyperparameters")
    import gymnasium as gym

    for section, body in data.items():
        if section != "default" and section not in gym.registry:
            raise ConfigError(f"{path}: unknown section {section!r}: expected 'default' or an environment id")
        if not isinstance(body, dict):
            raise ConfigError(f"{path}: section {section!r} must be a mapping of hyperparameters")
        validate_hyperparameters(algo, body, where=f"{path} [{section}]")
    hp = {**data.get("default", {}), **data.get(env_id, {})}
    if not hp:
        raise ConfigError(f"{path}: no 'default' section and none for {env_id!r}")
    return hp


# --- the run ------------------------------------------------------------------------------------

def _run_dir(out_dir: Path, name: str) -> Path:
    path, k = out_dir / name, 1
    while path.exists():
        k += 1
        path = out_dir / f"{name}_{k}"
    path.mkdir(parents=True)
    return path


def command_line(algo: str, env_id: str, scenario: str, timesteps: int, seed: int, n_envs: int, out_dir,
                 config_path, overrides: dict | None, eval_freq: int, n_eval_episodes: int, checkpoint_freq: int,
                 vec: str) -> str:
    """The ``hale-env train`` command that runs exactly this training."""
    args = ["hale-env", "train", "--algo", algo, "--env", env_id, "--scenario", str(scenario),
            "--timesteps", str(timesteps), "--seed", str(seed), "--n-envs", str(n_envs), "--out", str(out_dir)]
    if config_path is not None:
        args += ["--config", str(config_path)]
    for key, value in (overrides or {}).items():
        args += ["--override", f"{key}={yaml.safe_dump(value, default_flow_style=True).strip().removesuffix('...').strip()}"]
    args += ["--eval-freq", str(eval_freq), "--eval-episodes", str(n_eval_episodes),
             "--checkpoint-freq", str(checkpoint_freq), "--vec", vec]
    return shlex.join(args)


def _versions() -> dict[str, str]:
    import gymnasium
    import sb3_contrib
    import stable_baselines3
    import torch

    import hale_env

    return {"hale_env": hale_env.__version__, "stable_baselines3": stable_baselines3.__version__,
            "sb3_contrib": sb3_contrib.__version__, "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numpy": np.__version__, "python": platform.python_version()}


def _callbacks(base_meta: dict, run_dir: Path, eval_env, eval_seed: int, eval_freq: int, n_eval_episodes: int,
               checkpoint_freq: int, n_envs: int, maskable: bool, normalized: bool):
    from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

    def meta_for(kind: str, model) -> dict:
        return {**base_meta, "kind": kind, "saved_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
                "model_action_space": describe_space(model.action_space),
                "observation_space": describe_space(model.observation_space), "timesteps": int(model.num_timesteps)}

    class Checkpoint(CheckpointCallback):
        """CheckpointCallback that also writes the metadata (and VecNormalize) beside each checkpoint."""

        def _on_step(self) -> bool:
            result = super()._on_step()
            if self.n_calls % self.save_freq == 0:
                path = Path(self._checkpoint_path(extension="zip"))
                meta = meta_for("checkpoint", self.model)
                meta["vecnormalize"] = None
                if normalized:
                    self.model.get_vec_normalize_env().save(str(vecnormalize_path(path)))
                    meta["vecnormalize"] = vecnormalize_path(path).name
                write_metadata(path, meta)
            return result

    class BestMetadata(BaseCallback):
        """Called by the evaluation after it saved a new best model: its metadata beside it."""

        def _on_step(self) -> bool:
            parent = self.parent
            path = run_dir / "best_model.zip"
            meta = meta_for("best", self.model)
            meta["best_mean_reward"] = float(parent.best_mean_reward)
            meta["vecnormalize"] = None
            if normalized:
                self.model.get_vec_normalize_env().save(str(vecnormalize_path(path)))
                meta["vecnormalize"] = vecnormalize_path(path).name
            write_metadata(path, meta)
            return True

    class SameEpisodes:
        """Re-seed the evaluation environment before every evaluation: the same episodes each time."""

        def _init_callback(self) -> None:
            # the evaluation env is a DummyVecEnv beside a SubprocVecEnv on purpose (it runs
            # between rollouts, when the workers idle): not the mistake this warning is about
            with warnings.catch_warnings():
                warnings.filterwarnings("ignore", message="Training and eval env are not of the same type")
                super()._init_callback()

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(eval_seed)
            return super()._on_step()

    eval_base = MaskableEvalCallback if maskable else EvalCallback
    Eval = type("SameEpisodesEval", (SameEpisodes, eval_base), {})
    checkpoint = Checkpoint(save_freq=max(checkpoint_freq // n_envs, 1), save_path=str(run_dir / "checkpoints"),
                            name_prefix="ckpt")
    evaluation = Eval(eval_env, n_eval_episodes=n_eval_episodes, eval_freq=max(eval_freq // n_envs, 1),
                      log_path=str(run_dir / "eval"), best_model_save_path=str(run_dir), deterministic=True,
                      callback_on_new_best=BestMetadata(), verbose=0)
    return [checkpoint, evaluation]


def train(algo: str, env_id: str, scenario: str, timesteps: int, seed: int = 0, n_envs: int = 8,
          out_dir: str | Path = DEFAULT_OUT, config_path: str | Path | None = None, overrides: dict | None = None,
          eval_freq: int = 20_000, n_eval_episodes: int = 5, progress: bool = True, checkpoint_freq: int = 50_000,
          vec: str = "native", torch_threads: int | None = 1, argv: list[str] | None = None,
          verbose: int = 0) -> Path:
    """Train ``algo`` on ``gymnasium.make(env_id, scenario=scenario, **overrides)`` for
    ``timesteps`` steps on ``n_envs`` environments (``vec="native"``: the native vector
    environment, all flights in one numba call over ``NUMBA_NUM_THREADS`` threads;
    ``"subproc"``: one process each, as many as cores; ``"dummy"``: one after the other in this
    process; the same episodes by all three) and return the path of the final model.

    Every ``eval_freq`` timesteps the deterministic policy flies ``n_eval_episodes`` episodes on
    the evaluation seeds (``seed + 10_000``: see the module docstring) and the best so far is
    kept; a checkpoint every ``checkpoint_freq`` timesteps. ``argv``: the command line as typed,
    recorded beside the canonical one.

    With ``vec="subproc"`` the workers start by "forkserver" (see :mod:`agents.sb3`): a script
    calling this must do so under ``if __name__ == "__main__":`` (the ``hale-env`` command does).

    ``torch_threads`` (default 1; ``None`` leaves torch's own setting) is set for the run and
    restored after it. For a 64x64 MLP one thread is enough, and torch's thread pool, spinning
    between the small forward passes of a rollout, starves the environments of CPU: on the
    2-CPU development machine PPO on StarNav-v0 ran at 58 timesteps/s with torch's default of 2
    threads against 337 with one.
    """
    cls = algo_class(algo)
    if timesteps < 1 or n_envs < 1 or eval_freq < 1 or n_eval_episodes < 1 or checkpoint_freq < 1:
        raise ValueError("timesteps, n_envs, eval_freq, n_eval_episodes and checkpoint_freq must be at least 1, got "
                         f"{timesteps}, {n_envs}, {eval_freq}, {n_eval_episodes}, {checkpoint_freq}")
    if vec not in VEC_KINDS:
        raise ValueError(f"unknown vec {vec!r}; known: {', '.join(VEC_KINDS)}")
    import gymnasium as gym

    if env_id not in gym.registry:
        from hale_env.envs import ENV_IDS
        raise ValueError(f"unknown environment id {env_id!r}; hale-env ids: {', '.join(ENV_IDS)}")
    overrides = dict(overrides or {})
    raw_hp = load_hyperparameters(algo, env_id, config_path)
    hp = validate_hyperparameters(algo, raw_hp, where=str(config_path or CONFIG_DIR / f"{algo}.yaml"))
    normalize = hp.pop("normalize", False)
    frame_stack = hp.pop("frame_stack", 1)
    policy = hp.pop("policy")

    out_dir = Path(out_dir)
    scenario_name = Path(str(scenario)).stem
    run_name = f"{algo}_{env_id.split('/')[-1]}_{scenario_name}_seed{seed}"
    # a bad scenario or override fails here, in this process, before any worker starts
    probe = gym.make(env_id, scenario=scenario, **overrides)
    env_action_space = probe.action_space
    scenario_config = probe.unwrapped.scenario.model_dump(mode="json")
    probe.close()
    run_dir = _run_dir(out_dir, run_name)
    command = command_line(algo, env_id, scenario, timesteps, seed, n_envs, out_dir, config_path, overrides,
                           eval_freq, n_eval_episodes, checkpoint_freq, vec)
    base_meta = {
        "algo": algo, "env_id": env_id, "scenario": str(scenario), "overrides": overrides,
        "scenario_config": scenario_config,
        "action_space": describe_space(env_action_space),
        "flatten_multidiscrete": needs_flattening(algo, env_action_space),
        "seed": seed, "n_envs": n_envs, "vec": vec, "total_timesteps": timesteps,
        "train_seeds": list(range(seed, seed + n_envs)), "eval_seed": seed + EVAL_SEED_OFFSET,
        "eval_freq": eval_freq, "n_eval_episodes": n_eval_episodes,
        "hyperparameters": {"policy": policy, **raw_hp},
        "config_path": str(config_path) if config_path is not None else str(CONFIG_DIR / f"{algo}.yaml"),
        "command": command, "argv": list(argv) if argv is not None else None,
        "run_dir": str(run_dir), "torch_threads": torch_threads, "versions": _versions(),
    }

    import torch

    threads_before = torch.get_num_threads()
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    env = eval_env = None
    try:
        env = make_vec_env(env_id, scenario, n_envs, seed, algo, overrides, vec=vec, monitor_dir=run_dir / "monitor")
        eval_env = make_vec_env(env_id, scenario, 1, seed + EVAL_SEED_OFFSET, algo, overrides, vec="dummy",
                                monitor_dir=run_dir / "eval")
        if normalize:
            from stable_baselines3.common.vec_env import VecNormalize

            kwargs = normalize if isinstance(normalize, dict) else {}
            env = VecNormalize(env, gamma=hp.get("gamma", 0.99), **kwargs)
            eval_env = VecNormalize(eval_env, training=False, norm_reward=False,
                                    **{k: v for k, v in kwargs.items() if k != "norm_reward"})
        if frame_stack > 1:  # after the normalisation: the frames stacked are those the policy sees
            from stable_baselines3.common.vec_env import VecFrameStack

            env, eval_env = VecFrameStack(env, frame_stack), VecFrameStack(eval_env, frame_stack)
        model = cls(policy, env, seed=seed, tensorboard_log=str(out_dir / "tb"), verbose=verbose, device="cpu", **hp)
        callbacks = _callbacks(base_meta, run_dir, eval_env, seed + EVAL_SEED_OFFSET, eval_freq, n_eval_episodes,
                               checkpoint_freq, n_envs, algo == "maskable-ppo", bool(normalize))
        t0 = time.perf_counter()
        model.learn(total_timesteps=timesteps, callback=callbacks, progress_bar=progress, tb_log_name=run_name)
        seconds = time.perf_counter() - t0
        meta = {**base_meta, "kind": "final",
                "saved_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
                "train_seconds": round(seconds, 2), "timesteps_per_s": round(model.num_timesteps / seconds, 1),
                "best_mean_reward": (float(callbacks[1].best_mean_reward)
                                     if np.isfinite(callbacks[1].best_mean_reward) else None)}
        return save_model(model, run_dir / "final_model.zip", meta,
                          vecnormalize=model.get_vec_normalize_env() if normalize else None)
    finally:
        for venv in (env, eval_env):
            if venv is not None:
                venv.close()
        torch.set_num_threads(threads_before)


def main(args, argv: list[str] | None = None) -> int:
    """The ``hale-env train`` sub-command (arguments parsed by :mod:`hale_env.cli`; ``argv`` as typed)."""
    path = train(args.algo, args.env, args.scenario, args.timesteps, seed=args.seed, n_envs=args.n_envs,
                 out_dir=args.out, config_path=args.config, overrides=dict(args.override or []),
                 eval_freq=args.eval_freq, n_eval_episodes=args.eval_episodes, progress=not args.no_progress,
                 checkpoint_freq=args.checkpoint_freq, vec=args.vec, argv=argv)
    from .sb3 import read_metadata

    meta = read_metadata(path)
    best = meta.get("best_mean_reward")
    print(f"{meta['algo']} on {meta['env_id']} ({meta['scenario']}): {meta['timesteps']} timesteps in "
          f"{meta['train_seconds']:.1f} s ({meta['timesteps_per_s']:.0f} timesteps/s)"
          + (f", best mean evaluation return {best:.2f}" if best is not None else ""))
    print(f"final model: {path}")
    if (path.parent / "best_model.zip").exists():
        print(f"best model:  {path.parent / 'best_model.zip'}")
    print(f"tensorboard: tensorboard --logdir {Path(args.out) / 'tb'}")
    return 0


__all__ = ["ALGOS", "CONFIG_DIR", "allowed_keys", "command_line", "load_hyperparameters", "train",
           "validate_hyperparameters"]
