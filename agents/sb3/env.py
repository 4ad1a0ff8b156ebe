"""The environments Stable-Baselines3 trains on, and its algorithms.

* :data:`ALGOS` and :func:`algo_class`, the four algorithms that fit a discrete action space;
* :class:`FlattenMultiDiscrete`, a ``MultiDiscrete`` action space seen as one ``Discrete``
  (row-major, :class:`hale_env.envs.actions.FlatActions`), so that DQN can act on
  ``hale_env/StarNavJoint-v0``'s joint id;
* :func:`make_env_fn` and :func:`make_vec_env`, the vectorised environments every algorithm
  trains on (the native vector environment through :class:`agents.sb3.vec.HaleVecEnv`, or a
  ``SubprocVecEnv`` / ``DummyVecEnv`` of single ones).

Seed convention (see :func:`agents.sb3.train.train`): a training run with seed ``S`` and ``K``
environments resets its environments with seeds ``S ... S+K-1`` (the VecEnv's own seeding);
its evaluation environment is seeded ``S + EVAL_SEED_OFFSET`` (10 000), so that evaluation
never flies a training episode.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import hale_env  # noqa: F401  (registers the ids, also inside SubprocVecEnv workers)
from hale_env.envs.actions import FlatActions

from ..common import check_env_id

ALGOS = ("ppo", "a2c", "dqn", "maskable-ppo")
EVAL_SEED_OFFSET = 10_000
VEC_KINDS = ("native", "subproc", "dummy")
# SubprocVecEnv start method. "forkserver" starts each worker from a clean server process, so a
# worker never inherits the parent's torch or numba thread pools or locks ("fork" after torch
# has started its threads can hang). Measured on the 2-CPU development machine, two day-cruise
# StarNav-v0 workers from a parent that had used torch: start and first reset 1.6 s by fork,
# 2.6 s by forkserver, 2.6 s by spawn (each worker imports hale_env, gymnasium and sb3 itself);
# stepping then runs at the same 560-600 steps/s by all three. One second once per run buys
# the safe method. Like spawn, it needs a script's training under `if __name__ == "__main__":`.
START_METHOD = "forkserver"


class FlattenMultiDiscrete(gym.ActionWrapper):
    """A ``MultiDiscrete(nvec)`` environment seen through ``Discrete(prod(nvec))``.

    The flat index is row-major: for ``MultiDiscrete([6, 6])`` the action ``[i, j]`` is
    ``6 * i + j``. :meth:`action_masks` is the flat mask: an index is allowed when each of its
    components is allowed by the wrapped environment's ``action_masks()`` (the outer product,
    logical AND, of the component masks).
    """

    def __init__(self, env: gym.Env):
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, spaces.MultiDiscrete) or space.nvec.ndim != 1:
            raise TypeError(f"FlattenMultiDiscrete needs a one-dimensional MultiDiscrete action space, got {space}")
        if np.any(space.start != 0):
            raise TypeError(f"FlattenMultiDiscrete needs components starting at 0, got start={space.start}")
        self.flat = FlatActions(space)
        self.nvec = self.flat.nvec
        self.action_space = self.flat.flat_space

    def action(self, action) -> np.ndarray:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is outside the flat action space {self.action_space}")
        return self.flat.to_env(int(action))

    def reverse_action(self, action) -> int:
        return int(self.flat.to_flat(action))

    def action_masks(self) -> np.ndarray:
        return self.flat.mask(self.env.get_wrapper_attr("action_masks")())


# --- algorithms ---------------------------------------------------------------------------------

def algo_class(name: str):
    """The Stable-Baselines3 class of an algorithm in :data:`ALGOS`."""
    if name == "ppo":
        from stable_baselines3 import PPO
        return PPO
    if name == "a2c":
        from stable_baselines3 import A2C
        return A2C
    if name == "dqn":
        from stable_baselines3 import DQN
        return DQN
    if name == "maskable-ppo":
        from sb3_contrib import MaskablePPO
        return MaskablePPO
    raise ValueError(f"unknown algorithm {name!r}; known: {', '.join(ALGOS)}")


def needs_flattening(algo: str, action_space: spaces.Space) -> bool:
    """DQN needs one Discrete: a MultiDiscrete space is flattened for it."""
    return algo == "dqn" and isinstance(action_space, spaces.MultiDiscrete)


# --- environments -------------------------------------------------------------------------------

def _mask_of(env: gym.Env) -> np.ndarray:
    return env.get_wrapper_attr("action_masks")()


def make_env_fn(env_id: str, scenario: str, algo: str, overrides: dict | None = None,
                monitor_file: str | None = None) -> Callable[[], gym.Env]:
    """A picklable constructor of one wrapped environment: ``gymnasium.make`` -> ``Monitor``
    -> (``FlattenMultiDiscrete`` for DQN on a MultiDiscrete space) -> (``ActionMasker`` for
    maskable-ppo, giving the environment's, or the flat, ``action_masks()``)."""
    algo_class(algo)  # a bad name fails here, not inside a worker
    overrides = dict(overrides or {})

    def build() -> gym.Env:
        import multiprocessing
        import signal

        import hale_env  # noqa: F401  (a spawned worker registers the ids itself)
        from stable_baselines3.common.monitor import Monitor

        if multiprocessing.parent_process() is not None:
            # a SubprocVecEnv worker: Ctrl-C is the training's to handle (it saves the model so far
            # and closes the workers), not a KeyboardInterrupt killing the worker under it
            signal.signal(signal.SIGINT, signal.SIG_IGN)

        env = gym.make(env_id, scenario=scenario, **overrides)
        env = Monitor(env, filename=monitor_file)
        if needs_flattening(algo, env.action_space):
            env = FlattenMultiDiscrete(env)
        if algo == "maskable-ppo":
            from sb3_contrib.common.wrappers import ActionMasker
            env = ActionMasker(env, _mask_of)
        return env

    return build


def make_vec_env(env_id: str, scenario: str, n_envs: int, seed: int, algo: str, overrides: dict | None = None,
                 vec: str = "native", monitor_dir: str | Path | None = None, start_method: str | None = None):
    """``n_envs`` environments, seeded ``seed ... seed+n_envs-1`` at their first reset:

    * ``native`` (the default): the native vector environment, N flights in this process
      advanced by one numba call parallel over flights (``NUMBA_NUM_THREADS`` threads), through
      :class:`agents.sb3.vec.HaleVecEnv` in a ``VecMonitor`` (``monitor_dir/vec.monitor.csv``);
    * ``subproc``: a ``SubprocVecEnv``, one process per environment;
    * ``dummy``: a ``DummyVecEnv``, the environments one after the other in this process.

    All three fly the same episodes for the same seed. With ``subproc`` and ``dummy``,
    ``monitor_dir`` keeps each environment's episode log (``env_k.monitor.csv``)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if vec not in VEC_KINDS:
        raise ValueError(f"unknown vec {vec!r}; known: {', '.join(VEC_KINDS)}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be at least 1, got {n_envs}")
    check_env_id(env_id)
    if vec == "native":
        from .vec import HaleVecEnv

        algo_class(algo)  # a bad name fails before any flight is built
        venv = HaleVecEnv(env_id, scenario, n_envs, overrides)
        if needs_flattening(algo, venv.action_space):  # DQN on a MultiDiscrete id
            venv.close()
            venv = HaleVecEnv(env_id, scenario, n_envs, overrides, flatten=True)
        monitor_file = None
        if monitor_dir is not None:
            Path(monitor_dir).mkdir(parents=True, exist_ok=True)
            monitor_file = str(Path(monitor_dir) / "vec")
        venv = VecMonitor(venv, filename=monitor_file)
        venv.seed(seed)
        return venv
    fns = []
    for k in range(n_envs):
        monitor_file = None
        if monitor_dir is not None:
            Path(monitor_dir).mkdir(parents=True, exist_ok=True)
            monitor_file = str(Path(monitor_dir) / f"env_{k}")
        fns.append(make_env_fn(env_id, scenario, algo, overrides, monitor_file))
    if vec == "dummy":
        venv = DummyVecEnv(fns)
    else:
        try:
            venv = SubprocVecEnv(fns, start_method=start_method or START_METHOD)
        except (EOFError, ConnectionError) as exc:
            raise RuntimeError("the SubprocVecEnv workers died while starting (see their traceback above); a "
                               "script that trains with vec='subproc' must do so under "
                               "`if __name__ == '__main__':`, or use vec='dummy'") from exc
    venv.seed(seed)
    return venv


__all__ = ["ALGOS", "EVAL_SEED_OFFSET", "START_METHOD", "VEC_KINDS", "FlattenMultiDiscrete", "algo_class",
           "make_env_fn", "make_vec_env", "needs_flattening"]
