"""Stable-Baselines3 on the hale-env environments (layer 7 of DESIGN.md).

* :class:`FlattenMultiDiscrete`, a ``MultiDiscrete`` action space seen as one ``Discrete``
  (row-major), so that DQN can act on ``hale_env/StarNavJoint-v0``'s joint id;
* :data:`ALGOS` and :func:`algo_class`, the four algorithms that fit a discrete action space;
* :func:`make_vec_env`, the vectorised environments every algorithm trains on;
* :func:`save_model` / :func:`load_model`, a model ``PATH.zip`` with its metadata ``PATH.json``
  beside it (algorithm, environment, spaces, timesteps, seed, the command line that made it);
* :class:`SB3Policy`, a loaded model behind the ``predict(...)`` every hale-env policy answers,
  in the environment's own action space and obeying ``action_masks``.

Seed convention (see :func:`agents.train.train`): a training run with seed ``S`` and ``K``
environments resets its environments with seeds ``S ... S+K-1`` (the VecEnv's own seeding);
its evaluation environment is seeded ``S + EVAL_SEED_OFFSET`` (10 000), so that evaluation
never flies a training episode.
"""

from __future__ import annotations

import functools
import json
import zipfile
import pickle
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import hale_env  # noqa: F401  (registers the ids, also inside SubprocVecEnv workers)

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


# --- the joint id as one Discrete --------------------------------------------------------------

def flat_to_multi(flat, nvec) -> np.ndarray:
    """Flat (row-major) indices -> MultiDiscrete actions; a batch of shape (n,) gives (n, len(nvec))."""
    flat = np.asarray(flat, dtype=np.int64)
    return np.stack(np.unravel_index(flat, tuple(int(n) for n in nvec)), axis=-1).astype(np.int64)


def multi_to_flat(action, nvec) -> np.ndarray:
    """MultiDiscrete actions (..., len(nvec)) -> flat (row-major) indices (...)."""
    action = np.asarray(action, dtype=np.int64)
    return np.ravel_multi_index(tuple(np.moveaxis(action, -1, 0)), tuple(int(n) for n in nvec)).astype(np.int64)


def flat_mask(mask, nvec) -> np.ndarray:
    """The concatenated component masks (..., sum(nvec)) of the sb3-contrib MultiDiscrete
    convention -> the mask of the flat Discrete (..., prod(nvec)): a joint action is allowed
    when every one of its components is (the outer product of the component masks)."""
    mask = np.asarray(mask, dtype=bool)
    nvec = [int(n) for n in nvec]
    if mask.shape[-1] != sum(nvec):
        raise ValueError(f"a mask for MultiDiscrete({nvec}) has {sum(nvec)} entries, got {mask.shape[-1]}")
    parts = np.split(mask, np.cumsum(nvec)[:-1], axis=-1)
    batch = mask.shape[:-1]

    def outer(a, b):
        return (a[..., :, None] & b[..., None, :]).reshape(*batch, -1)

    return functools.reduce(outer, parts)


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
        self.nvec = space.nvec.astype(np.int64)
        self.action_space = spaces.Discrete(int(np.prod(self.nvec)))

    def action(self, action) -> np.ndarray:
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is outside the flat action space {self.action_space}")
        return flat_to_multi(int(action), self.nvec)

    def reverse_action(self, action) -> int:
        return int(multi_to_flat(action, self.nvec))

    def action_masks(self) -> np.ndarray:
        return flat_mask(self.env.get_wrapper_attr("action_masks")(), self.nvec)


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
        import hale_env  # noqa: F401  (a spawned worker registers the ids itself)
        from stable_baselines3.common.monitor import Monitor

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
      :class:`agents.vec.HaleVecEnv` in a ``VecMonitor`` (``monitor_dir/vec.monitor.csv``);
    * ``subproc``: a ``SubprocVecEnv``, one process per environment;
    * ``dummy``: a ``DummyVecEnv``, the environments one after the other in this process.

    All three fly the same episodes for the same seed. With ``subproc`` and ``dummy``,
    ``monitor_dir`` keeps each environment's episode log (``env_k.monitor.csv``)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if vec not in VEC_KINDS:
        raise ValueError(f"unknown vec {vec!r}; known: {', '.join(VEC_KINDS)}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be at least 1, got {n_envs}")
    if env_id not in gym.registry:
        from hale_env.envs import ENV_IDS
        raise ValueError(f"unknown environment id {env_id!r}; hale-env ids: {', '.join(ENV_IDS)}")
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


# --- spaces in the metadata ---------------------------------------------------------------------

def describe_space(space: spaces.Space) -> dict[str, Any]:
    """A JSON description of a space, enough to rebuild it (:func:`space_from_description`)."""
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start), "repr": repr(space)}
    if isinstance(space, spaces.MultiDiscrete):
        return {"type": "MultiDiscrete", "nvec": space.nvec.tolist(), "repr": repr(space)}
    if isinstance(space, spaces.Box):
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "low": space.low.tolist(), "high": space.high.tolist(), "repr": repr(space)}
    raise TypeError(f"no description for space {space}")


def space_from_description(d: dict[str, Any]) -> spaces.Space:
    if d["type"] == "Discrete":
        return spaces.Discrete(d["n"], start=d.get("start", 0))
    if d["type"] == "MultiDiscrete":
        return spaces.MultiDiscrete(d["nvec"])
    if d["type"] == "Box":
        return spaces.Box(np.array(d["low"], dtype=d["dtype"]), np.array(d["high"], dtype=d["dtype"]),
                          dtype=d["dtype"])
    raise ValueError(f"unknown space type {d['type']!r}")


def _action_space_difference(model_space: spaces.Space, env_space: spaces.Space) -> str | None:
    if model_space == env_space:
        return None
    if (isinstance(env_space, spaces.MultiDiscrete) and isinstance(model_space, spaces.Discrete)
            and model_space.n == int(np.prod(env_space.nvec))):
        return None  # DQN's flat id of this MultiDiscrete
    return f"the model acts in {model_space}, the environment in {env_space}"


def _observation_space_difference(model_space: spaces.Space, env_space: spaces.Space) -> str | None:
    if not (isinstance(model_space, spaces.Box) and isinstance(env_space, spaces.Box)):
        return None if model_space == env_space else f"the model observes {model_space}, the environment gives {env_space}"
    if model_space.shape != env_space.shape:
        return f"the model observes shape {model_space.shape}, the environment gives shape {env_space.shape}"
    if model_space.dtype != env_space.dtype:
        return f"the model observes dtype {model_space.dtype}, the environment gives {env_space.dtype}"
    differ = np.flatnonzero((model_space.low != env_space.low) | (model_space.high != env_space.high))
    if differ.size:
        return (f"the bounds of observation elements {differ.tolist()[:10]}"
                f"{' ...' if differ.size > 10 else ''} differ between the model and the environment")
    return None


# --- does a model still fit its scenario ---------------------------------------------------------

def _differences(old: Any, new: Any, prefix: str = "") -> list[str]:
    """The dotted keys at which two JSON-like values differ."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = []
        for key in sorted(set(old) | set(new), key=str):
            out += _differences(old.get(key), new.get(key), f"{prefix}{key}.")
        return out
    return [] if old == new else [prefix.rstrip(".") or "<root>"]


def scenario_change(meta: dict[str, Any]) -> str | None:
    """None if the scenario a model was trained on (its name and overrides in the metadata)
    still resolves to the configuration recorded at training; else what changed. A model trained
    before a scenario's physics changed (say its IMU) no longer fits it."""
    from hale_env.config import ConfigError
    from hale_env.scenario import load_scenario

    recorded = meta.get("scenario_config")
    name = meta.get("scenario", "?")
    if recorded is None:
        return (f"its metadata records no scenario configuration (saved before hale-env recorded it), so it cannot "
                f"be checked against scenario {name!r} as the scenario is now")
    try:
        current = load_scenario(name, **(meta.get("overrides") or {})).model_dump(mode="json")
    except ConfigError as exc:
        return f"its scenario {name!r} no longer loads: {exc}"
    changed = _differences(recorded, current)
    if changed:
        more = f" and {len(changed) - 6} more" if len(changed) > 6 else ""
        return f"scenario {name!r} has changed since it was trained: {', '.join(changed[:6])}{more}"
    return None


def check_model_fits_its_scenario(path: str | Path, meta: dict[str, Any]) -> None:
    """ValueError naming what changed when :func:`scenario_change` finds the model stale."""
    problem = scenario_change(meta)
    if problem:
        raise ValueError(f"the model {_zip_path(path)} no longer fits: {problem}; retrain it "
                         f"({meta.get('command') or 'hale-env train ...'})")


# --- saving and loading -------------------------------------------------------------------------

def _zip_path(path: str | Path) -> Path:
    p = Path(path)
    return p if p.suffix == ".zip" else p.with_name(p.name + ".zip")


def metadata_path(model_path: str | Path) -> Path:
    """``runs/x/final_model.zip`` -> ``runs/x/final_model.json``."""
    return _zip_path(model_path).with_suffix(".json")


def vecnormalize_path(model_path: str | Path) -> Path:
    """``runs/x/final_model.zip`` -> ``runs/x/final_model_vecnormalize.pkl``."""
    z = _zip_path(model_path)
    return z.with_name(z.stem + "_vecnormalize.pkl")


def write_metadata(model_path: str | Path, metadata: dict[str, Any]) -> Path:
    path = metadata_path(model_path)
    path.write_text(json.dumps(metadata, indent=2, default=str) + "\n")
    return path


def read_metadata(model_path: str | Path) -> dict[str, Any]:
    """The metadata saved beside a model; FileNotFoundError naming the missing file."""
    zip_path = _zip_path(model_path)
    if not zip_path.exists():
        raise FileNotFoundError(f"no model at {zip_path}")
    path = metadata_path(zip_path)
    if not path.exists():
        raise FileNotFoundError(f"no metadata {path} beside the model {zip_path} (agents.train writes it); "
                                f"pass algo= to load a model saved otherwise")
    return json.loads(path.read_text())


def save_model(model, path: str | Path, metadata: dict[str, Any], vecnormalize=None) -> Path:
    """Save ``model`` to ``PATH.zip``, its metadata to ``PATH.json`` and, when given, the
    VecNormalize statistics to ``PATH_vecnormalize.pkl``; the metadata gains the model's
    spaces, its timesteps so far and the statistics' file name."""
    zip_path = _zip_path(path)
    zip_path.parent.mkdir(parents=True, exist_ok=True)
    model.save(zip_path)
    meta = dict(metadata)
    meta["model_action_space"] = describe_space(model.action_space)
    meta["observation_space"] = describe_space(model.observation_space)
    meta["timesteps"] = int(model.num_timesteps)
    meta["vecnormalize"] = None
    if vecnormalize is not None:
        vecnormalize.save(str(vecnormalize_path(zip_path)))
        meta["vecnormalize"] = vecnormalize_path(zip_path).name
    write_metadata(zip_path, meta)
    return zip_path


def zip_algorithm(zip_path: str | Path) -> str | None:
    """The algorithm of :data:`ALGOS` a saved SB3 zip holds, read from its ``data`` (the policy's
    module and the algorithm's own parameters); None when it cannot tell."""
    try:
        with zipfile.ZipFile(zip_path) as z:
            data = json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    if "maskable" in module:
        return "maskable-ppo"
    if "exploration_rate" in data or "exploration_schedule" in data or ".dqn." in module:
        return "dqn"
    if "clip_range" in data:
        return "ppo"
    if "vf_coef" in data:
        return "a2c"
    return None


def env_id_of(env) -> str | None:
    """The registered id of a gymnasium Env, an SB3 VecEnv of them or agents.vec.HaleVecEnv."""
    spec = getattr(env, "spec", None)
    if spec is not None and getattr(spec, "id", None):
        return spec.id
    inner = getattr(env, "venv", None)
    if inner is not None and inner is not env:
        return env_id_of(inner)
    try:
        specs = env.get_attr("spec", [0])
        return specs[0].id if specs and specs[0] is not None else None
    except Exception:  # not a VecEnv, or one whose workers hold no spec
        return None


def load_model(path: str | Path, env: gym.Env | Any | None = None, algo: str | None = None, device: str = "cpu"):
    """Load a model of any algorithm in :data:`ALGOS` from ``PATH.zip``, the algorithm read from
    the metadata ``PATH.json`` beside it (or given as ``algo``).

    ``env`` (a gymnasium Env or a VecEnv), when given, is checked against the model: a different
    action or observation space is a ValueError saying which space differs and how (a DQN model
    on the flat id of a MultiDiscrete space fits that MultiDiscrete). The model is returned
    without an environment attached (``model.set_env(...)`` to train on).
    """
    zip_path = _zip_path(path)
    if not zip_path.exists():
        raise FileNotFoundError(f"no model at {zip_path}")
    meta = read_metadata(zip_path) if algo is None else {"algo": algo}
    saved = zip_algorithm(zip_path)
    if saved is not None and saved != meta["algo"]:
        raise ValueError(f"model {zip_path} holds a {saved} model, but "
                         f"{'its metadata ' + str(metadata_path(zip_path)) + ' says' if algo is None else 'algo='} "
                         f"{meta['algo']!r}")
    model = algo_class(meta["algo"]).load(zip_path, env=None, device=device)
    if env is not None:
        where = f"model {zip_path} ({meta['algo']}" + (f" on {meta['env_id']})" if "env_id" in meta else ")")
        problem = _action_space_difference(model.action_space, env.action_space)
        if problem:
            raise ValueError(f"action space differs: {problem}; {where}")
        problem = _observation_space_difference(model.observation_space,
                                                stacked_space(env.observation_space, frame_stack_of(meta)))
        if problem:
            raise ValueError(f"observation space differs: {problem}; {where}")
        here = env_id_of(env)
        if "env_id" in meta and here is not None and here != meta["env_id"]:
            raise ValueError(f"model {zip_path} was trained on {meta['env_id']}, not on {here}; "
                             f"evaluate it on {meta['env_id']} or train one for {here}")
    return model


# --- frame stacking ------------------------------------------------------------------------------

def frame_stack_of(meta: dict[str, Any]) -> int:
    """The number of observations a model sees side by side (its hyperparameter ``frame_stack``, 1
    if it has none)."""
    return int((meta.get("hyperparameters") or {}).get("frame_stack", 1))


def stacked_space(space: spaces.Space, k: int) -> spaces.Space:
    """The observation space of ``k`` stacked observations, as SB3's VecFrameStack makes it."""
    if k == 1:
        return space
    from stable_baselines3.common.vec_env.stacked_observations import StackedObservations

    return StackedObservations(1, k, space).stacked_observation_space


class FrameStack:
    """The last ``k`` observations of each of a batch of episodes side by side, oldest first, as
    SB3's VecFrameStack gives them in training: an episode's first observation sits after
    ``k - 1`` frames of zeros. ``episode_start`` marks the rows whose episode starts with this
    observation; None means none does (as SB3's recurrent ``predict`` reads it), except on the
    first call or a new batch size, which start every row."""

    def __init__(self, k: int):
        self.k = k
        self.stacked: np.ndarray | None = None

    def __call__(self, obs: np.ndarray, episode_start) -> np.ndarray:
        n, width = obs.shape
        fresh = self.stacked is None or self.stacked.shape[0] != n
        if episode_start is None:
            starts = np.full(n, fresh)
        else:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=bool), (n,))
        if fresh:
            if not starts.all():
                raise ValueError(f"a frame-stacked model ({self.k} observations) must be told where its episodes "
                                 f"start: pass episode_start=True with the first observation of each episode")
            self.stacked = np.zeros((n, width * self.k), dtype=obs.dtype)
        self.stacked = np.roll(self.stacked, -width, axis=1)
        self.stacked[starts] = 0
        self.stacked[:, -width:] = obs
        return self.stacked.copy()


# --- a loaded model as a hale-env policy --------------------------------------------------------

class SB3Policy:
    """A trained model behind the ``predict`` of every hale-env policy, acting in the
    environment's own action space.

    ``predict(observation, state=None, episode_start=None, deterministic=True,
    action_masks=None) -> (action, state)`` for one observation or a batch:

    * a DQN model on the flat id of a MultiDiscrete space answers MultiDiscrete actions;
    * observations are normalised by the model's VecNormalize statistics if it was trained so;
    * a model trained on stacked observations (hyperparameter ``frame_stack`` K) is given the
      last K observations of each episode, stacked here as in training (:class:`FrameStack`):
      pass ``episode_start=True`` with an episode's first observation (the evaluation harness
      does, as SB3's ``evaluate_policy`` does);
    * ``action_masks`` (the environment's convention: for MultiDiscrete the component masks
      concatenated) go to MaskablePPO as they are. PPO and A2C, which learned without masks,
      choose the highest-probability allowed action of their action distribution (per component
      for MultiDiscrete, whose components are independent), or sample from that distribution
      renormalised over the allowed actions when ``deterministic=False``; DQN chooses the
      allowed action with the highest Q-value (epsilon-greedy among the allowed actions, with
      the model's final exploration rate, when ``deterministic=False``). Where the model's own
      choice is allowed it is the one returned.
    """

    def __init__(self, model, action_space: spaces.Space | None = None, vecnormalize=None,
                 metadata: dict[str, Any] | None = None, seed: int | None = None):
        from sb3_contrib import MaskablePPO
        from stable_baselines3 import DQN

        self.model = model
        self.action_space = action_space if action_space is not None else model.action_space
        self.metadata = dict(metadata or {})
        k = frame_stack_of(self.metadata)
        self._stack = FrameStack(k) if k > 1 else None
        self.observation_space = model.observation_space
        if k > 1:  # the environment's observation, one frame of the model's; VecFrameStack builds the
            # stacked bounds by np.repeat (each element's bound k times in a row), so every k-th is one frame's
            low, high = model.observation_space.low, model.observation_space.high
            self.observation_space = spaces.Box(low[..., ::k], high[..., ::k], dtype=model.observation_space.dtype)
        self.vecnormalize = vecnormalize
        self._maskable = isinstance(model, MaskablePPO)
        self._dqn = isinstance(model, DQN)
        self._flat = isinstance(self.action_space, spaces.MultiDiscrete) and isinstance(model.action_space, spaces.Discrete)
        problem = _action_space_difference(model.action_space, self.action_space)
        if problem:
            raise ValueError(f"action space differs: {problem}")
        self._rng = np.random.default_rng(seed)

    @classmethod
    def load(cls, path: str | Path, env: gym.Env | None = None, seed: int | None = None,
             check_scenario: bool = True) -> "SB3Policy":
        """The policy of a model saved by :func:`save_model`, checked against ``env`` if given
        (its spaces) and, with ``check_scenario``, against the scenario it was trained on: a
        model whose scenario has changed since is refused (:func:`scenario_change`)."""
        meta = read_metadata(path)
        if check_scenario:
            check_model_fits_its_scenario(path, meta)
        model = load_model(path, env=env)
        if env is not None:
            action_space = env.action_space
        elif "action_space" in meta:
            action_space = space_from_description(meta["action_space"])
        else:
            action_space = model.action_space
        vecnormalize = None
        if meta.get("vecnormalize"):
            with open(_zip_path(path).with_name(meta["vecnormalize"]), "rb") as fh:
                vecnormalize = pickle.load(fh)  # our own file, written by save_model
            vecnormalize.training = False
        return cls(model, action_space, vecnormalize, meta, seed)

    @property
    def name(self) -> str:
        return f"sb3-{self.metadata.get('algo', type(self.model).__name__.lower())}"

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True,
                action_masks=None):
        from stable_baselines3.common.utils import is_vectorized_observation

        obs = np.asarray(observation, dtype=self.observation_space.dtype)
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs).astype(self.observation_space.dtype)
        vectorized = is_vectorized_observation(obs, self.observation_space)
        if self._stack is not None:
            stacked = self._stack(obs if vectorized else obs[None], episode_start)
            obs, vectorized = (stacked, True) if vectorized else (stacked[0], False)
        if self._maskable:
            action, state = self.model.predict(obs, state, episode_start, deterministic, action_masks=action_masks)
        elif action_masks is None:
            action, state = self.model.predict(obs, state, episode_start, deterministic)
            if self._flat:
                action = flat_to_multi(action, self.action_space.nvec)
        else:
            batch = obs if vectorized else obs[None]
            masks = np.asarray(action_masks, dtype=bool).reshape(batch.shape[0], -1)
            action = self._dqn_masked(batch, masks, deterministic) if self._dqn else self._ac_masked(batch, masks, deterministic)
            if not vectorized:
                action = action[0]
        return np.asarray(action, dtype=np.int64), state

    # masked choices for the algorithms that learned without masks

    def _choose(self, probs: np.ndarray, mask: np.ndarray, deterministic: bool) -> np.ndarray:
        """Per row, the allowed action of highest probability, or one drawn from the allowed ones
        (a row with nothing allowed counts as all allowed)."""
        mask = mask | ~mask.any(axis=1, keepdims=True)
        p = np.where(mask, probs, 0.0)
        if deterministic:
            return np.argmax(np.where(mask, probs, -np.inf), axis=1)
        p = p / p.sum(axis=1, keepdims=True)
        return np.array([self._rng.choice(p.shape[1], p=row) for row in p])

    def _ac_masked(self, obs: np.ndarray, masks: np.ndarray, deterministic: bool) -> np.ndarray:
        import torch as th

        policy = self.model.policy
        policy.set_training_mode(False)
        obs_t, _ = policy.obs_to_tensor(obs)
        with th.no_grad():
            dist = policy.get_distribution(obs_t).distribution
        if isinstance(self.action_space, spaces.Discrete):
            return self._choose(dist.probs.cpu().numpy(), masks, deterministic) + int(self.action_space.start)
        nvec = self.action_space.nvec
        parts = np.split(masks, np.cumsum(nvec)[:-1], axis=1)
        return np.stack([self._choose(d.probs.cpu().numpy(), m, deterministic) for d, m in zip(dist, parts)], axis=1)

    def _dqn_masked(self, obs: np.ndarray, masks: np.ndarray, deterministic: bool) -> np.ndarray:
        import torch as th

        policy = self.model.policy
        policy.set_training_mode(False)
        obs_t, _ = policy.obs_to_tensor(obs)
        with th.no_grad():
            q = policy.q_net(obs_t).cpu().numpy()
        mask = flat_mask(masks, self.action_space.nvec) if self._flat else masks
        mask = mask | ~mask.any(axis=1, keepdims=True)
        best = np.argmax(np.where(mask, q, -np.inf), axis=1)
        if not deterministic:
            explore = self._rng.random(len(best)) < self.model.exploration_rate
            for k in np.flatnonzero(explore):
                best[k] = self._rng.choice(np.flatnonzero(mask[k]))
        if self._flat:
            return flat_to_multi(best, self.action_space.nvec)
        return best + int(getattr(self.action_space, "start", 0))


__all__ = ["ALGOS", "EVAL_SEED_OFFSET", "START_METHOD", "VEC_KINDS", "FlattenMultiDiscrete", "FrameStack", "SB3Policy",
           "frame_stack_of", "stacked_space",
           "algo_class", "check_model_fits_its_scenario", "scenario_change", "describe_space", "flat_mask", "flat_to_multi", "load_model", "make_env_fn", "make_vec_env",
           "metadata_path", "multi_to_flat", "needs_flattening", "read_metadata", "save_model",
           "space_from_description", "vecnormalize_path", "write_metadata"]
