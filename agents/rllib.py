"""RLlib training on the hale-env environments (PPO on RLlib's new API stack).

    hale-env train --backend rllib --algo ppo --env hale_env/StarNav-v0 --scenario day-cruise \\
        --num-env-runners 1 --n-envs 8 --timesteps 200000

or :func:`train_rllib` from Python. Needs the ``[rllib]`` extra (``pip install "hale-env[rllib]"``:
``ray[rllib]`` 2.60, which pins Gymnasium 1.2.2); this module imports ``ray`` only inside its
functions, so importing it without RLlib works and the first use says what to install.

* :func:`make_env` (registered with ``ray.tune.register_env`` as :data:`ENV_NAME`) builds the
  environment from an env config ``{"env_id": ..., "scenario": ..., "overrides": {...}}`` and
  presents it the RLlib way of action masking: a Dict observation ``{"action_mask": Box(0, 1,
  (n,)), "observations": <the env's Box>}`` and one flat ``Discrete(n)`` action (a MultiDiscrete
  id is flattened row-major, :class:`hale_env.envs.actions.FlatActions`). With ``"num_envs"`` in
  the env config (RLlib's ``gym_env_vectorize_mode="vector_entry_point"``) it builds the native
  vector environment (:class:`MaskedVectorEnv`: N flights advanced by one numba call). An action out of
  the flat space or forbidden by the mask is a ValueError, never clipped or replaced.
* :class:`MaskedPPOTorchRLModule`, PPO's default torch module (after RLlib's own example
  ``ray/rllib/examples/rl_modules/classes/action_masking_rlm.py``) whose action logits get
  ``log(mask)`` (floored at RLlib's ``FLOAT_MIN``) added in every forward pass, so that a
  forbidden action has probability 0 (``exp`` of ``-3.4e38`` underflows to exactly 0 in float32);
  the value function sees the observations only, never the mask.
* :func:`train_rllib`: a run under ``OUT/RUN`` (``RUN`` = ``rllib-ppo_ENV_SCENARIO_seedS``, with
  ``_2``, ``_3`` ... when taken): the Algorithm's checkpoint ``OUT/RUN/checkpoint/`` and its
  metadata ``OUT/RUN/checkpoint.json``.
* :class:`RLlibPolicy`: a checkpoint's RL module (``RLModule.from_checkpoint`` on its module
  sub-path; torch only, no Ray cluster) behind the ``predict`` every hale-env policy answers
  (``hale-env evaluate --policies rllib=OUT/RUN --trust-model``). RLlib's checkpoint unpickles
  its module's class and constructor arguments (``class_and_ctor_args.pkl``) and its state, and
  unpickling runs whatever code the file was made to hold: a checkpoint loads only with
  ``trust=True`` (the CLI's ``--trust-model``), and the refusal says why.

Seeds: ``seed=S`` seeds RLlib (``config.debugging(seed=S)``: torch, numpy and random in the
driver and in every env runner). RLlib resets env runner ``w`` (1, 2, ...; 0 is the local one when
``num_env_runners=0``) with seed ``S + w``; the native vector env of ``K`` flights maps that to
the flights' seeds ``S + (w - 1) K ... S + w K - 1`` (``S ... S + K - 1`` on the local runner), so
that no two flights of a run share a seed. With ``vector="sync"`` or ``"async"`` Gymnasium's
vector env seeds its env ``i`` with ``S + w + i``, which overlap between runners when ``K > 1``
(RLlib's convention, not changed here).
"""

from __future__ import annotations

import datetime as dt
import json
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import hale_env  # noqa: F401  (registers the ids, also inside the env runners)
from hale_env.envs.actions import FlatActions

from .common import (UntrustedModelError, atomic_write, check_env_id, describe_space, override_words, run_dir, scenario_change,
                     space_from_description, train_command, versions)

INSTALL = 'pip install "hale-env[rllib]"'
ENV_NAME = "hale_env_rllib"
ALGOS = ("ppo",)
VECTOR_MODES = ("native", "sync", "async")  # native: the native vector env; sync/async: Gymnasium's
METADATA_NAME = "checkpoint.json"
CHECKPOINT_NAME = "checkpoint"
# the PPO hyperparameters, those of configs/agents/maskable-ppo.yaml in RLlib's names:
# rollout_per_env (SB3's n_steps) x envs per runner x runners = the train batch
DEFAULT_HYPERPARAMETERS: dict[str, Any] = {
    "rollout_per_env": 512, "minibatch_size": 128, "num_epochs": 10, "lr": 3.0e-4, "gamma": 0.99,
    "lambda_": 0.95, "clip_param": 0.2, "entropy_coeff": 0.01, "vf_loss_coeff": 0.5, "grad_clip": 0.5,
    "vf_clip_param": 10.0, "fcnet_hiddens": [64, 64], "fcnet_activation": "tanh",
}


def require_rllib():
    """``ray.rllib``, or an ImportError that says how to install it."""
    import importlib

    try:
        for name in ("ray.rllib", "ray.tune", "torch"):
            importlib.import_module(name)
    except ImportError as exc:
        raise ImportError(f"RLlib training needs the [rllib] extra ({INSTALL}; it pins gymnasium==1.2.2): "
                          f"{exc}") from exc
    return importlib.import_module("ray.rllib")


# --- the environment as RLlib's action masking wants it ------------------------------------------

def masked_observation_space(obs_space: spaces.Box, n: int) -> spaces.Dict:
    """``Dict(action_mask=Box(0, 1, (n,)), observations=obs_space)``."""
    return spaces.Dict({"action_mask": spaces.Box(0.0, 1.0, (n,), dtype=np.float32), "observations": obs_space})


def _check_actions(actions: np.ndarray, n: int, masks: np.ndarray, rows: np.ndarray | None = None) -> None:
    """ValueError for an action outside 0..n-1 or forbidden by its mask (``rows``: the envs to check)."""
    idx = np.arange(len(actions)) if rows is None else rows
    for i in idx:
        a = actions[i]
        if not (np.issubdtype(np.asarray(a).dtype, np.integer) and 0 <= a < n):
            raise ValueError(f"action {a!r} of env {i} is outside the flat action space Discrete({n})")
        if masks[i, a] == 0:
            raise ValueError(f"action {int(a)} of env {i} is forbidden by its action mask "
                             f"(allowed: {np.flatnonzero(masks[i]).tolist()})")


class MaskedEnv(gym.Env):
    """One hale-env environment with a Dict observation (``action_mask``, ``observations``) and
    one flat Discrete action; a forbidden or out-of-range action is a ValueError."""

    def __init__(self, env_id: str, scenario: str, overrides: dict | None = None):
        check_env_id(env_id)
        self.env = gym.make(env_id, scenario=scenario, **dict(overrides or {}))
        self.flat = FlatActions(self.env.action_space)
        self.action_space = spaces.Discrete(self.flat.n)
        self.observation_space = masked_observation_space(self.env.observation_space, self.flat.n)
        self.env_id = env_id
        self._mask = None

    def _obs(self, obs):
        self._mask = self.flat.mask(self.env.unwrapped.action_masks(), np.float32)
        return {"action_mask": self._mask, "observations": obs}

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        return self._obs(obs), info

    def step(self, action):
        if self._mask is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(action)
        if a.shape not in ((), (1,)):
            raise ValueError(f"expected one flat action, got shape {a.shape}")
        a = a.reshape(1)
        _check_actions(a, self.flat.n, self._mask[None])
        obs, reward, terminated, truncated, info = self.env.step(self.flat.to_env(int(a[0])))
        return self._obs(obs), reward, terminated, truncated, info

    def close(self):
        self.env.close()


class MaskedVectorEnv(gym.vector.VectorEnv):
    """The native vector environment (``gymnasium.make_vec(..., vectorization_mode=
    "vector_entry_point")``: N flights, one numba call) with batched Dict observations and flat
    Discrete actions; Gymnasium's next-step autoreset, as RLlib's env runner expects.

    With ``worker_index`` set (RLlib's on_environment_created callback sets it) it maps
    ``reset(seed=s)`` from RLlib's env runner ``w`` (whose seed is ``S + w``) to the flights'
    seeds ``S + (w - 1) N + i`` (see the module docstring)."""

    def __init__(self, env_id: str, scenario: str, num_envs: int, overrides: dict | None = None,
                 worker_index: int | None = None):
        check_env_id(env_id)
        self.env = gym.make_vec(env_id, num_envs=int(num_envs), vectorization_mode="vector_entry_point",
                                scenario=scenario, **dict(overrides or {}))
        self.num_envs = self.env.num_envs
        self.flat = FlatActions(self.env.single_action_space)
        self.single_action_space = spaces.Discrete(self.flat.n)
        self.single_observation_space = masked_observation_space(self.env.single_observation_space, self.flat.n)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.metadata = dict(self.env.metadata)
        self.worker_index = worker_index
        self.env_id = env_id
        self._masks = None
        self._resetting = np.zeros(self.num_envs, dtype=bool)  # ended last step: this step resets them

    def _obs(self, obs):
        self._masks = self.flat.mask(self.env.unwrapped.action_masks(), np.float32)
        return {"action_mask": self._masks, "observations": obs}

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, (int, np.integer)) and self.worker_index is not None:
            w = int(self.worker_index)
            seed = int(seed) - w + max(w - 1, 0) * self.num_envs
        obs, info = self.env.reset(seed=seed, options=options)
        self._resetting[:] = False
        return self._obs(obs), info

    def step(self, actions):
        if self._masks is None:
            raise RuntimeError("call reset() before step()")
        a = np.asarray(actions)
        if a.shape != (self.num_envs,):
            raise ValueError(f"step() needs one flat action per env ({self.num_envs}), got shape {a.shape}")
        # the envs whose episode ended last step are reset by this one, their actions ignored (next-step autoreset)
        _check_actions(a, self.flat.n, self._masks, np.flatnonzero(~self._resetting))
        env_actions = self.flat.to_env(np.where(self._resetting, 0, a).astype(np.int64))
        obs, rewards, terminated, truncated, infos = self.env.step(env_actions)
        self._resetting = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        return self._obs(obs), rewards, terminated, truncated, infos

    def close_extras(self, **kwargs):
        self.env.close()


def make_env(config: dict):
    """RLlib's env creator: ``config`` = ``{"env_id", "scenario", "overrides"}`` (and
    ``num_envs`` when RLlib asks for a vector env, ``gym_env_vectorize_mode="vector_entry_point"``;
    ``numba_threads``, optional, the numba threads of this env runner). Sets torch to one thread
    in the env runner (its forward passes are a 64x64 MLP)."""
    config = dict(config)
    missing = [k for k in ("env_id", "scenario") if k not in config]
    if missing:
        raise ValueError(f"the RLlib env config needs {' and '.join(missing)}, got keys {sorted(config)}")
    unknown = set(config) - {"env_id", "scenario", "overrides", "num_envs", "numba_threads"}
    if unknown:
        raise ValueError(f"unknown RLlib env config keys {sorted(unknown)}; known: env_id, scenario, overrides, "
                         f"num_envs, numba_threads")
    import torch

    torch.set_num_threads(1)
    if config.get("numba_threads"):
        import numba
        numba.set_num_threads(int(config["numba_threads"]))
    if "num_envs" in config:
        return MaskedVectorEnv(config["env_id"], config["scenario"], config["num_envs"], config.get("overrides"))
    return MaskedEnv(config["env_id"], config["scenario"], config.get("overrides"))


def _creator(env_context):
    """The registered creator (``env_context``: RLlib's EnvContext, or a plain dict of it)."""
    return make_env(env_context)


def _on_environment_created(*, env_runner=None, metrics_logger=None, env=None, env_context=None, **kwargs):
    """RLlib's on_environment_created callback: tells the native vector env its env runner's index
    (RLlib passes the vector entry point a plain dict, without the EnvContext's worker index), for
    the seeding of the module docstring. Runs before the env's first reset."""
    if isinstance(env, MaskedVectorEnv):
        env.worker_index = int(getattr(env_context, "worker_index", 0) or 0)


def register() -> str:
    """Register :func:`make_env` with ``ray.tune.register_env`` as :data:`ENV_NAME` (once per driver)."""
    require_rllib()
    from ray.tune import register_env

    register_env(ENV_NAME, _creator)
    return ENV_NAME


# --- the masking RL module ------------------------------------------------------------------------

def _module_class():
    """:class:`MaskedPPOTorchRLModule`, built on first use (this file imports without RLlib; the
    name ``agents.rllib.MaskedPPOTorchRLModule``, as pickle and RLlib's checkpoints look it up,
    builds it through the module's ``__getattr__``)."""
    built = globals().get("_MASKED_MODULE")
    if built is not None:
        return built
    require_rllib()
    import torch
    from ray.rllib.algorithms.ppo.torch.default_ppo_torch_rl_module import DefaultPPOTorchRLModule
    from ray.rllib.core.columns import Columns
    from ray.rllib.utils.torch_utils import FLOAT_MIN

    class _MaskedPPOTorchRLModule(DefaultPPOTorchRLModule):
        """PPO's torch module with action masking: the env's Dict observation
        ``{"action_mask", "observations"}``; the encoder, policy and value heads are built for the
        ``observations`` Box alone, and ``log(action_mask)`` (floored at ``FLOAT_MIN``) is added to the
        action logits in inference, exploration and training, so forbidden actions get probability 0."""

        def __init__(self, *, observation_space=None, action_space=None, **kwargs):
            if not (isinstance(observation_space, spaces.Dict)
                    and set(observation_space.spaces) == {"action_mask", "observations"}):
                raise ValueError(f"the masking RL module needs a Dict observation space of action_mask and "
                                 f"observations, got {observation_space}")
            if not isinstance(action_space, spaces.Discrete):
                raise ValueError(f"the masking RL module needs a flat Discrete action space, got {action_space}")
            if observation_space["action_mask"].shape != (int(action_space.n),):
                raise ValueError(f"the action mask has shape {observation_space['action_mask'].shape}, the action "
                                 f"space {action_space} needs ({action_space.n},)")
            self._masked_space = observation_space
            super().__init__(observation_space=observation_space["observations"], action_space=action_space,
                             **kwargs)

        def setup(self):
            super().setup()  # the networks, for the observations alone
            # the module's own space (saved with a checkpoint, rebuilt from it) is the Dict one
            self.observation_space = self._masked_space

        @staticmethod
        def _split(batch):
            """(mask, the batch with the plain observations), the input batch left as it is."""
            obs = batch[Columns.OBS]
            if isinstance(obs, dict):
                inner = dict(batch)
                inner[Columns.OBS] = obs["observations"]
                return obs["action_mask"], inner
            if "action_mask" in batch:
                return batch["action_mask"], batch
            raise ValueError("the masking RL module found no action_mask in its batch")

        @staticmethod
        def _masked(out, mask):
            out[Columns.ACTION_DIST_INPUTS] = out[Columns.ACTION_DIST_INPUTS] + torch.clamp(torch.log(mask),
                                                                                             min=FLOAT_MIN)
            return out

        def _forward(self, batch, **kwargs):  # inference and exploration
            mask, inner = self._split(batch)
            return self._masked(super()._forward(inner, **kwargs), mask)

        def _forward_train(self, batch, **kwargs):
            mask, inner = self._split(batch)
            return self._masked(super()._forward_train(inner, **kwargs), mask)

        def compute_values(self, batch, embeddings=None):
            if embeddings is None:
                _, batch = self._split(batch)  # the value function sees the observations only
            return super().compute_values(batch, embeddings)

    _MaskedPPOTorchRLModule.__name__ = _MaskedPPOTorchRLModule.__qualname__ = "MaskedPPOTorchRLModule"
    _MaskedPPOTorchRLModule.__module__ = __name__
    globals()["_MASKED_MODULE"] = globals()["MaskedPPOTorchRLModule"] = _MaskedPPOTorchRLModule
    return _MaskedPPOTorchRLModule


def __getattr__(name):
    if name == "MaskedPPOTorchRLModule":
        return _module_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def masked_logits(module, observations, masks) -> np.ndarray:
    """The module's action logits (after masking) for a batch of plain observations (B, obs) and
    flat masks (B, n)."""
    import torch
    from ray.rllib.core.columns import Columns

    obs = torch.as_tensor(np.asarray(observations, dtype=np.float32))
    mask = torch.as_tensor(np.asarray(masks, dtype=np.float32))
    with torch.no_grad():
        out = module.forward_inference({Columns.OBS: {"action_mask": mask, "observations": obs}})
    return out[Columns.ACTION_DIST_INPUTS].cpu().numpy()


# --- training --------------------------------------------------------------------------------------

def command_line(env_id: str, scenario: str, timesteps: int, seed: int, num_env_runners: int, n_envs: int,
                 vector: str, out_dir, overrides: dict | None) -> str:
    """The ``hale-env train --backend rllib`` command that runs exactly this training."""
    vec = {"native": "native", "sync": "dummy", "async": "subproc"}[vector]
    return train_command(["--backend", "rllib", "--algo", "ppo", "--env", env_id, "--scenario", scenario,
                          "--timesteps", timesteps, "--seed", seed, "--num-env-runners", num_env_runners,
                          "--n-envs", n_envs, "--vec", vec, "--out", out_dir, *override_words(overrides)])


def _hyperparameters(given: dict | None) -> dict[str, Any]:
    hp = dict(DEFAULT_HYPERPARAMETERS)
    unknown = set(given or {}) - set(hp) - {"train_batch_size"}
    if unknown:
        raise ValueError(f"unknown RLlib PPO hyperparameters {sorted(unknown)}; known: "
                         f"{', '.join(sorted([*hp, 'train_batch_size']))}")
    hp.update(given or {})
    return hp


def ppo_config(env_id: str, scenario: str, seed: int = 0, num_env_runners: int = 1, n_envs: int = 1,
               vector: str = "native", overrides: dict | None = None, hyperparameters: dict | None = None,
               numba_threads: int | None = None):
    """The PPOConfig of a run (new API stack, torch, the masking module, one learner in the driver)."""
    require_rllib()
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    if vector not in VECTOR_MODES:
        raise ValueError(f"unknown vector mode {vector!r}; known: {', '.join(VECTOR_MODES)}")
    if num_env_runners < 0 or n_envs < 1:
        raise ValueError(f"num_env_runners must be at least 0 and n_envs at least 1, got {num_env_runners}, {n_envs}")
    hp = _hyperparameters(hyperparameters)
    batch = int(hp.pop("train_batch_size", 0)) or hp["rollout_per_env"] * n_envs * max(num_env_runners, 1)
    hp.pop("rollout_per_env")
    model_config = {"fcnet_hiddens": list(hp.pop("fcnet_hiddens")), "fcnet_activation": hp.pop("fcnet_activation"),
                    "vf_share_layers": False}
    env_config = {"env_id": env_id, "scenario": str(scenario), "overrides": dict(overrides or {})}
    if numba_threads:
        env_config["numba_threads"] = int(numba_threads)
    mode = {"native": gym.VectorizeMode.VECTOR_ENTRY_POINT, "sync": gym.VectorizeMode.SYNC,
            "async": gym.VectorizeMode.ASYNC}[vector]
    config = (
        PPOConfig()
        .api_stack(enable_rl_module_and_learner=True, enable_env_runner_and_connector_v2=True)
        .framework("torch")
        .environment(register(), env_config=env_config)
        .env_runners(num_env_runners=num_env_runners, num_envs_per_env_runner=n_envs, num_cpus_per_env_runner=1,
                     gym_env_vectorize_mode=mode, rollout_fragment_length="auto")
        .learners(num_learners=0)
        .training(train_batch_size_per_learner=batch, use_kl_loss=False, grad_clip_by="global_norm", **hp)
        .rl_module(rl_module_spec=RLModuleSpec(module_class=_module_class(), model_config=model_config))
        .callbacks(on_environment_created=_on_environment_created)
        .debugging(seed=seed)
    )
    return config


def _steps_of(result: dict) -> int:
    from ray.rllib.utils.metrics import ENV_RUNNER_RESULTS, NUM_ENV_STEPS_SAMPLED_LIFETIME

    value = result.get(ENV_RUNNER_RESULTS, {}).get(NUM_ENV_STEPS_SAMPLED_LIFETIME)
    if value is None:
        value = result.get(NUM_ENV_STEPS_SAMPLED_LIFETIME, 0)
    return int(value)


def module_path(checkpoint: str | Path) -> Path:
    """The RL module's sub-path of an Algorithm checkpoint."""
    from ray.rllib.core import COMPONENT_LEARNER, COMPONENT_LEARNER_GROUP, COMPONENT_RL_MODULE, DEFAULT_MODULE_ID

    return Path(checkpoint) / COMPONENT_LEARNER_GROUP / COMPONENT_LEARNER / COMPONENT_RL_MODULE / DEFAULT_MODULE_ID


def train_rllib(env_id: str, scenario: str, timesteps: int, seed: int = 0, num_env_runners: int = 1,
                out_dir: str | Path = Path("agents") / "runs", overrides: dict | None = None, progress: bool = True,
                n_envs: int = 1, vector: str = "native", hyperparameters: dict | None = None,
                numba_threads: int | None = None, argv: list[str] | None = None,
                ray_address: str | None = None) -> Path:
    """Train PPO with the masking module until at least ``timesteps`` env steps are sampled, on
    ``num_env_runners`` env runners (0: sampling in the driver) of ``n_envs`` environments each
    (``vector="native"``: the native vector env; ``"sync"``/``"async"``: Gymnasium's vector env of
    single envs). Writes ``OUT/RUN/checkpoint/`` and ``OUT/RUN/checkpoint.json``; returns the
    checkpoint's path. Starts a local Ray unless one is running (or joins ``ray_address``)."""
    require_rllib()
    import ray
    import torch
    from tqdm.auto import tqdm

    if timesteps < 1:
        raise ValueError(f"timesteps must be at least 1, got {timesteps}")
    check_env_id(env_id)
    overrides = dict(overrides or {})
    probe = gym.make(env_id, scenario=scenario, **overrides)  # a bad scenario or override fails here
    env_action_space, env_obs_space = probe.action_space, probe.observation_space
    scenario_config = probe.unwrapped.scenario.model_dump(mode="json")
    probe.close()
    config = ppo_config(env_id, scenario, seed, num_env_runners, n_envs, vector, overrides, hyperparameters,
                        numba_threads)
    out_dir = Path(out_dir)
    folder = run_dir(out_dir, f"rllib-ppo_{env_id.split('/')[-1]}_{Path(str(scenario)).stem}_seed{seed}")
    threads_before = torch.get_num_threads()
    torch.set_num_threads(1)
    started = False
    if not ray.is_initialized():
        ray.init(address=ray_address, include_dashboard=False, log_to_driver=False)
        started = True
    algo = None
    try:
        algo = config.build_algo()
        bar = tqdm(total=timesteps, disable=not progress, desc="training (timesteps)", unit="step")
        steps, iterations, returns = 0, 0, []
        t0 = time.perf_counter()
        while steps < timesteps:
            result = algo.train()
            iterations += 1
            new = _steps_of(result)
            bar.update(min(new, timesteps) - min(steps, timesteps))
            steps = new
            ret = result.get("env_runners", {}).get("episode_return_mean")
            if ret is not None and np.isfinite(ret):
                returns.append(float(ret))
                bar.set_postfix(episode_return_mean=f"{ret:.1f}")
        seconds = time.perf_counter() - t0
        bar.close()
        checkpoint = folder / CHECKPOINT_NAME
        algo.save_to_path(str(checkpoint.resolve()))
    finally:
        if algo is not None:
            algo.stop()
        if started:
            ray.shutdown()
        torch.set_num_threads(threads_before)
    flat = FlatActions(env_action_space)
    meta = {
        "backend": "rllib", "algo": "ppo", "env_id": env_id, "scenario": str(scenario), "overrides": overrides,
        "scenario_config": scenario_config, "action_space": describe_space(env_action_space),
        "model_action_space": describe_space(spaces.Discrete(flat.n)),
        "observation_space": describe_space(env_obs_space),
        "seed": seed, "num_env_runners": num_env_runners, "n_envs": n_envs, "vector": vector,
        "requested_timesteps": timesteps, "timesteps": steps, "iterations": iterations,
        "train_seconds": round(seconds, 2), "timesteps_per_s": round(steps / seconds, 1),
        "episode_return_mean_last": returns[-1] if returns else None,
        "hyperparameters": _hyperparameters(hyperparameters),
        "train_batch_size": config.train_batch_size_per_learner,
        "command": command_line(env_id, scenario, timesteps, seed, num_env_runners, n_envs, vector, out_dir,
                                overrides),
        "argv": list(argv) if argv is not None else None,
        "checkpoint": CHECKPOINT_NAME, "module_path": str(module_path(CHECKPOINT_NAME)),
        "saved_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "run_dir": str(folder), "torch_threads": 1, "versions": versions(("ray", "torch", "gymnasium")),
    }
    atomic_write(folder / METADATA_NAME, json.dumps(meta, indent=2, default=str) + "\n")
    return checkpoint


# --- a checkpoint as a hale-env policy ------------------------------------------------------------

def find_checkpoint(path: str | Path) -> tuple[Path, dict]:
    """(the checkpoint folder, its metadata) from a run folder ``OUT/RUN``, its ``checkpoint/`` or
    its ``checkpoint.json``; FileNotFoundError naming what is missing."""
    p = Path(path)
    if p.is_file() and p.name == METADATA_NAME:
        p = p.parent
    if (p / METADATA_NAME).is_file():
        run = p
    elif p.name == CHECKPOINT_NAME and (p.parent / METADATA_NAME).is_file():
        run = p.parent
    elif not p.exists():
        raise FileNotFoundError(f"no RLlib checkpoint at {p}")
    else:
        raise FileNotFoundError(f"no {METADATA_NAME} in {p} (nor beside it): pass the run folder that "
                                f"hale-env train --backend rllib wrote")
    meta = json.loads((run / METADATA_NAME).read_text())
    ckpt = run / meta.get("checkpoint", CHECKPOINT_NAME)
    if not module_path(ckpt).is_dir():
        raise FileNotFoundError(f"the RLlib checkpoint {ckpt} holds no RL module at {module_path(ckpt)}")
    return ckpt, meta


class RLlibPolicy:
    """A trained RLlib PPO checkpoint behind the ``predict`` of every hale-env policy, acting in
    the environment's own action space (a MultiDiscrete vector for a MultiDiscrete id).

    ``predict(observation, state=None, episode_start=None, deterministic=True, action_masks=None)
    -> (action, state)`` for one observation or a batch; ``action_masks`` in the environment's
    convention (for MultiDiscrete the component masks concatenated; None: every action allowed).
    Deterministic: the allowed action of highest logit; otherwise one drawn from the masked
    softmax (``seed``)."""

    def __init__(self, module, metadata: dict, action_space: spaces.Space, seed: int | None = None):
        self.module = module
        self.metadata = dict(metadata)
        self.action_space = action_space
        self.flat = FlatActions(action_space)
        self.observation_space = module.observation_space["observations"]
        if self.flat.n != int(module.action_space.n):
            raise ValueError(f"action space differs: the module acts in {module.action_space}, the environment in "
                             f"{action_space}")
        self._rng = np.random.default_rng(seed)

    name = "rllib-ppo"

    @classmethod
    def load(cls, path: str | Path, env: gym.Env | None = None, seed: int | None = None,
             check_scenario: bool = True, trust: bool = False) -> "RLlibPolicy":
        """The policy of a checkpoint written by :func:`train_rllib` (``path``: its run folder or its
        ``checkpoint/``), checked against ``env`` (its id and spaces) and, with ``check_scenario``,
        against the scenario as it is now (a stale checkpoint is refused, naming what changed).
        Loading unpickles the checkpoint (it may run code from it): refused unless ``trust=True``."""
        require_rllib()
        ckpt, meta = find_checkpoint(path)
        if not trust:
            raise UntrustedModelError(
                f"the RLlib checkpoint {ckpt} is refused: RLlib loads it by unpickling (its module's class and "
                f"constructor arguments, its state), and unpickling runs whatever code the files were made to hold; "
                f"load it only if you trust where it came from, with --trust-model (trust=True in Python)")
        if env is not None:
            spec = getattr(env, "spec", None)
            here = getattr(spec, "id", None)
            if here is not None and here != meta.get("env_id"):
                raise ValueError(f"the RLlib checkpoint {ckpt} was trained on {meta.get('env_id')}, not on {here}; "
                                 f"evaluate it on {meta.get('env_id')} or train one for {here}")
        if check_scenario:
            problem = scenario_change(meta)
            if problem:
                raise ValueError(f"the RLlib checkpoint {ckpt} no longer fits: {problem}; retrain it "
                                 f"({meta.get('command') or 'hale-env train --backend rllib ...'})")
        _module_class()  # the class the checkpoint names
        from ray.rllib.core.rl_module.rl_module import RLModule

        module = RLModule.from_checkpoint(str(module_path(ckpt).resolve()))
        module.eval()
        if env is not None:
            action_space = env.action_space
            obs = module.observation_space["observations"]
            if obs.shape != env.observation_space.shape:
                raise ValueError(f"observation space differs: the checkpoint {ckpt} observes shape {obs.shape}, "
                                 f"the environment gives {env.observation_space.shape}")
        else:
            action_space = space_from_description(meta["action_space"])
        return cls(module, meta, action_space, seed)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True, action_masks=None):
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs[None] if single else obs
        if action_masks is None:
            masks = np.ones((batch.shape[0], self.flat.n), dtype=np.float32)
        else:
            masks = self.flat.mask(np.asarray(action_masks, dtype=bool).reshape(batch.shape[0], -1), np.float32)
        if not masks.any(axis=1).all():
            raise ValueError("an action mask allows no action")
        logits = masked_logits(self.module, batch, masks)
        if deterministic:
            flat = np.argmax(np.where(masks > 0, logits, -np.inf), axis=1)
        else:
            z = np.where(masks > 0, logits - logits.max(axis=1, keepdims=True), -np.inf)
            p = np.exp(z)
            p /= p.sum(axis=1, keepdims=True)
            flat = np.array([self._rng.choice(p.shape[1], p=row) for row in p])
        action = np.asarray(self.flat.to_env(flat.astype(np.int64)), dtype=np.int64)
        return (action[0] if single else action), state


__all__ = ["ALGOS", "DEFAULT_HYPERPARAMETERS", "ENV_NAME", "INSTALL", "MaskedEnv", "MaskedVectorEnv", "RLlibPolicy",
           "VECTOR_MODES", "command_line", "find_checkpoint", "make_env", "masked_logits", "masked_observation_space",
           "module_path", "ppo_config", "register", "require_rllib", "train_rllib"]
