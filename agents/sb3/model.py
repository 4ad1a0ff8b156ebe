"""A Stable-Baselines3 model on disk, in a format whose loading runs no code.

A model file ``PATH.zip`` (what ``hale-env train`` saves: final, best and checkpoint models, and
the committed models of ``agents/models``) is a zip archive of plain data:

* ``hale-model.json``: ``{"format": "hale-env-model", "format_version": 1, ...}`` and the model's
  metadata: algorithm, environment id, scenario and its resolved configuration, the action space
  of the environment and the model's own spaces (``model_action_space``, ``observation_space``),
  the hyperparameters as the hyperparameter file wrote them (``policy``, ``policy_kwargs`` with
  ``net_arch`` and ``activation_fn`` by name, ...), timesteps, seed, versions and the command line
  that made it; ``vecnormalize``, the VecNormalize statistics as numbers (``obs_mean``, ``obs_var``,
  ``obs_count``, ``ret_*``, ``clip_obs``, ``epsilon``, ...) or null; ``algorithm_state``, the
  counters training resumes from (``num_timesteps``, ``n_updates``, ``episode_num``, DQN's
  ``exploration_rate``); ``optimizer``, the optimizer's settings (its tensors are in
  ``optimizer.safetensors``), when the model was saved with them;
* ``policy.safetensors``: the policy network's parameters (its ``state_dict``), safetensors being
  tensors behind a JSON header, nothing executable;
* ``optimizer.safetensors`` (optional): the optimizer's state tensors, named ``STATE_INDEX/KEY``.

Loading (:func:`load_model`) reads the JSON, builds the algorithm and its policy from it (the class
from the algorithm's name, the network from the hyperparameters, the spaces from their
descriptions; the environment it is built on is a stand-in holding the two spaces, never stepped),
and loads the weights: no pickle is opened. The environment id is read from the file itself and
checked against the environment the model is to act in.

A Stable-Baselines3 zip as ``model.save`` writes it (``data``, ``policy.pth``, ...) is not this
format: loading it unpickles its ``data`` (the learning-rate schedule, say) and torch's pickled
tensors, which runs any code the file was made to hold; so is its VecNormalize file
``PATH_vecnormalize.pkl``. Such a zip loads only with ``trust=True`` (the CLI's
``--trust-model``), its metadata read from the JSON ``PATH.json`` beside it; without, loading is
an :class:`UntrustedModelError` saying why. :func:`convert_model` rewrites one (trusted) in this
format.

* :func:`save_model` / :func:`load_model`, :func:`read_metadata`, :func:`load_vecnormalize`;
  every file written atomically (a temporary file in the same folder, then a rename);
* :func:`resolve_model_path`: ``builtin:ID`` is the committed model of an id (``agents/models``,
  shipped in the wheel), any other text a path;
* :func:`load_model` checks a model against the environment it is to act in (its action and
  observation spaces, :func:`action_space_difference`, and its id), and
  :func:`check_model_fits_its_scenario` against the scenario as it is now
  (:func:`agents.common.scenario_change`);
* :func:`frame_stack_of` and :func:`stacked_space`, the observations a frame-stacked model sees.

A damaged file (empty, cut short, not a zip, a JSON that is not an object or lacks a key) is a
:class:`ModelFileError` naming the file and what is wrong.
"""

from __future__ import annotations

import datetime as dt
import io
import json
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..common import (ModelFileError, UntrustedModelError, atomic_write, describe_space, scenario_change,
                      space_from_description)
from .env import ALGOS, algo_class

# --- does a model fit its environment and its scenario ---------------------------------------

def action_space_difference(model_space: spaces.Space, env_space: spaces.Space) -> str | None:
    if model_space == env_space:
        return None
    if (isinstance(env_space, spaces.MultiDiscrete) and isinstance(model_space, spaces.Discrete)
            and model_space.n == int(np.prod(env_space.nvec))):
        return None  # DQN's flat id of this MultiDiscrete
    return f"the model acts in {model_space}, the environment in {env_space}"


def observation_space_difference(model_space: spaces.Space, env_space: spaces.Space) -> str | None:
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


def check_model_fits_its_scenario(path: str | Path, meta: dict[str, Any]) -> None:
    """ValueError naming what changed when :func:`scenario_change` finds the model stale."""
    problem = scenario_change(meta)
    if problem:
        raise ValueError(f"the model {model_zip(path)} no longer fits: {problem}; retrain it "
                         f"({meta.get('command') or 'hale-env train ...'})")


# --- the format -----------------------------------------------------------------------------------

FORMAT = "hale-env-model"
FORMAT_VERSION = 1
MODEL_JSON = "hale-model.json"
POLICY_WEIGHTS = "policy.safetensors"
OPTIMIZER_WEIGHTS = "optimizer.safetensors"
BUILTIN = "builtin:"
# a model's JSON is tens of kB and its weights a few MB: an entry declaring more is refused unread
MAX_JSON_BYTES = 64 << 20
MAX_WEIGHTS_BYTES = 4 << 30
REQUIRED = {"algo": str, "env_id": str, "hyperparameters": dict, "observation_space": dict,
            "model_action_space": dict}
WHY_TRUST = ("loading a Stable-Baselines3 zip unpickles its 'data' and its tensors, and unpickling runs whatever code "
             "the file was made to hold; load it only if you trust where it came from, with --trust-model "
             "(trust=True in Python), or convert it once to hale-env's format (agents.sb3.model.convert_model)")


def model_zip(path: str | Path) -> Path:
    p = Path(path)
    return p if p.suffix == ".zip" else p.with_name(p.name + ".zip")


def metadata_path(model_path: str | Path) -> Path:
    """A Stable-Baselines3 zip's metadata beside it: ``runs/x/model.zip`` -> ``runs/x/model.json``
    (a hale-env model holds its own)."""
    return model_zip(model_path).with_suffix(".json")


def vecnormalize_path(model_path: str | Path) -> Path:
    """A Stable-Baselines3 zip's VecNormalize pickle beside it: ``model.zip`` -> ``model_vecnormalize.pkl``."""
    z = model_zip(model_path)
    return z.with_name(z.stem + "_vecnormalize.pkl")


# --- the committed models ---------------------------------------------------------------------------

def builtin_dir() -> Path:
    """``agents/models``, the committed models (package data of ``agents``: in the wheel too)."""
    from importlib.resources import files

    return Path(str(files("agents"))) / "models"


def builtin_models() -> dict[str, Path]:
    """The committed models: file stem -> path."""
    return {p.stem: p for p in sorted(builtin_dir().glob("*.zip"))}


def resolve_model_path(path: str | Path) -> Path:
    """``builtin:NAME`` -> the committed model of the environment id NAME (``StarNav-v0`` or
    ``hale_env/StarNav-v0``: the id read from each file) or of the file stem NAME; any other text
    is a path. An unknown or ambiguous NAME is a ValueError listing the committed models."""
    text = str(path)
    if not text.startswith(BUILTIN):
        return Path(path)
    name = text[len(BUILTIN):].strip()
    models = builtin_models()
    if name in models:
        return models[name]
    env_id = name if "/" in name else f"hale_env/{name}"
    found = []
    for p in models.values():
        try:
            if read_metadata(p).get("env_id") == env_id:
                found.append(p)
        except (ModelFileError, FileNotFoundError):
            continue
    if len(found) == 1:
        return found[0]
    listing = ", ".join(f"builtin:{s}" for s in models) or "none"
    if found:
        raise ValueError(f"{text}: several committed models act in {env_id} ({', '.join(p.stem for p in found)}): "
                         f"name one by its file, {listing}")
    raise ValueError(f"no committed model for {text!r}: committed are {listing} (or builtin:ID for the model of an id)")


# --- reading a model file without running it -------------------------------------------------------

def _open_zip(zip_path: Path) -> zipfile.ZipFile:
    if not zip_path.exists():
        raise FileNotFoundError(f"no model at {zip_path}")
    if zip_path.is_dir():
        raise ModelFileError(f"model {zip_path} is a folder, not a model file")
    size = zip_path.stat().st_size
    if size == 0:
        raise ModelFileError(f"model {zip_path} is empty (0 bytes): a save cut short, or not a model")
    try:
        return zipfile.ZipFile(zip_path)
    except zipfile.BadZipFile as exc:
        raise ModelFileError(f"model {zip_path} ({size} bytes) is not a readable zip archive ({exc}): cut short, "
                             f"or not a model") from None
    except OSError as exc:
        raise ModelFileError(f"model {zip_path} cannot be read: {exc}") from None


def _read_entry(z: zipfile.ZipFile, zip_path: Path, name: str, limit: int) -> bytes:
    try:
        info = z.getinfo(name)
    except KeyError:
        raise ModelFileError(f"model {zip_path} holds no {name}") from None
    if info.file_size > limit:
        raise ModelFileError(f"model {zip_path}: its {name} declares {info.file_size} bytes, more than the "
                             f"{limit} allowed") from None
    try:
        return z.read(info)
    except Exception as exc:  # zipfile's CRC error, zlib's, EOFError of a member cut short
        raise ModelFileError(f"model {zip_path}: its {name} cannot be read ({type(exc).__name__}: {exc}): the "
                             f"file is damaged") from None


def model_format(path: str | Path) -> str:
    """``"hale"`` for a hale-env model file, ``"sb3"`` for a Stable-Baselines3 zip (``model.save``'s);
    a ModelFileError for anything else (empty, cut short, another zip)."""
    zp = model_zip(path)
    with _open_zip(zp) as z:
        names = set(z.namelist())
    if MODEL_JSON in names:
        return "hale"
    if "data" in names or "policy.pth" in names:
        return "sb3"
    raise ModelFileError(f"model {zp} is a zip of neither hale-env's format (no {MODEL_JSON}) nor "
                         f"Stable-Baselines3's (no data, policy.pth); it holds {sorted(names)[:6]}")


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a finite number")


def _parse_json(raw: bytes, where: str) -> dict[str, Any]:
    try:
        value = json.loads(raw, parse_constant=_refuse_constant)
    except RecursionError:
        raise ModelFileError(f"{where}: nested too deeply to be a model's metadata") from None
    except (UnicodeDecodeError, ValueError) as exc:
        raise ModelFileError(f"{where}: not valid JSON ({exc})") from None
    if not isinstance(value, dict):
        raise ModelFileError(f"{where}: must be a JSON object (the model's metadata: algo, env_id, ...), got "
                             f"a {type(value).__name__}")
    return value


def _check_hale_metadata(meta: dict[str, Any], where: str) -> None:
    if meta.get("format") != FORMAT:
        raise ModelFileError(f"{where}: format is {meta.get('format')!r}, not {FORMAT!r}")
    version = meta.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ModelFileError(f"{where}: format_version must be a whole number >= 1, got {version!r}")
    if version > FORMAT_VERSION:
        raise ModelFileError(f"{where}: format_version {version} is newer than this hale-env reads "
                             f"({FORMAT_VERSION}): upgrade hale-env")
    for key, kind in REQUIRED.items():
        if key not in meta:
            raise ModelFileError(f"{where}: no {key!r}")
        if not isinstance(meta[key], kind):
            raise ModelFileError(f"{where}: {key} must be a {kind.__name__}, got {meta[key]!r:.80}")
    if meta["algo"] not in ALGOS:
        raise ModelFileError(f"{where}: algo {meta['algo']!r} is not one of {', '.join(ALGOS)}")
    vn = meta.get("vecnormalize")
    if vn is not None and not isinstance(vn, dict):
        raise ModelFileError(f"{where}: vecnormalize must be null or the statistics as numbers, got {vn!r:.80} (a "
                             f"hale-env model names no pickle)")


def read_metadata(model_path: str | Path) -> dict[str, Any]:
    """A model's metadata: a hale-env model's own JSON, or the JSON ``PATH.json`` beside a
    Stable-Baselines3 zip (FileNotFoundError naming it when missing). Reading it runs nothing; a
    damaged file or a JSON that is not an object, or names no known ``algo``, is a
    :class:`ModelFileError` naming the file."""
    zp = model_zip(resolve_model_path(model_path))
    if model_format(zp) == "hale":
        with _open_zip(zp) as z:
            raw = _read_entry(z, zp, MODEL_JSON, MAX_JSON_BYTES)
        where = f"model {zp} ({MODEL_JSON})"
        meta = _parse_json(raw, where)
        _check_hale_metadata(meta, where)
        return meta
    path = metadata_path(zp)
    if not path.exists():
        raise FileNotFoundError(f"no metadata {path} beside the Stable-Baselines3 zip {zp}; pass algo= to load a "
                                f"model saved otherwise")
    meta = _parse_json(path.read_bytes(), f"the model's metadata {path}")
    if "algo" not in meta:
        raise ModelFileError(f"the model's metadata {path}: no 'algo' (the algorithm, one of {', '.join(ALGOS)})")
    if meta["algo"] not in ALGOS:
        raise ModelFileError(f"the model's metadata {path}: algo {meta['algo']!r} is not one of {', '.join(ALGOS)}")
    return meta


def require_trust(path: str | Path, trust: bool) -> None:
    """UntrustedModelError, saying why, when the model at ``path`` is a Stable-Baselines3 zip and
    ``trust`` is False."""
    zp = model_zip(path)
    if not trust and model_format(zp) == "sb3":
        raise UntrustedModelError(f"model {zp} is a Stable-Baselines3 zip, refused: {WHY_TRUST}")


# --- the parts of a model as plain data ----------------------------------------------------------

def _tensors(state: dict) -> dict:
    return {k: v.detach().cpu().contiguous() for k, v in state.items()}


def _json_value(value):
    if isinstance(value, tuple):
        return [_json_value(v) for v in value]
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    return value


def _optimizer_parts(optimizer) -> tuple[dict, dict]:
    """(the optimizer's settings and non-tensor state as JSON, its state tensors by ``INDEX/KEY``)."""
    import torch

    sd = optimizer.state_dict()
    tensors, state = {}, {}
    for index, entry in sd["state"].items():
        plain = {}
        for key, value in entry.items():
            if torch.is_tensor(value):
                tensors[f"{index}/{key}"] = value.detach().cpu().contiguous()
            else:
                plain[key] = _json_value(value)
        state[str(index)] = plain
    return {"class": type(optimizer).__name__, "param_groups": _json_value(sd["param_groups"]), "state": state}, tensors


def _optimizer_state_dict(settings: dict, tensors: dict) -> dict:
    state: dict = {}
    for index, plain in settings["state"].items():
        state[int(index)] = dict(plain)
    for name, value in tensors.items():
        index, _, key = name.partition("/")
        state.setdefault(int(index), {})[key] = value
    groups = []
    for group in settings["param_groups"]:
        g = dict(group)
        if isinstance(g.get("betas"), list):
            g["betas"] = tuple(g["betas"])
        groups.append(g)
    return {"state": state, "param_groups": groups}


def _algorithm_state(model) -> dict[str, Any]:
    out = {"num_timesteps": int(model.num_timesteps), "n_updates": int(getattr(model, "_n_updates", 0)),
           "episode_num": int(getattr(model, "_episode_num", 0))}
    if hasattr(model, "exploration_rate"):
        out["exploration_rate"] = float(model.exploration_rate)
    return out


def vecnormalize_statistics(vecnormalize) -> dict[str, Any]:
    """VecNormalize's statistics and settings as numbers (JSON): what evaluation and a resumed
    training need of it, no pickle."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    if not isinstance(vecnormalize.obs_rms, RunningMeanStd):
        raise TypeError("VecNormalize of a Dict observation space is not supported")
    obs, ret = vecnormalize.obs_rms, vecnormalize.ret_rms
    return {"shape": list(np.shape(obs.mean)), "obs_mean": np.asarray(obs.mean, float).ravel().tolist(),
            "obs_var": np.asarray(obs.var, float).ravel().tolist(), "obs_count": float(obs.count),
            "ret_mean": float(np.asarray(ret.mean).ravel()[0]), "ret_var": float(np.asarray(ret.var).ravel()[0]),
            "ret_count": float(ret.count), "norm_obs": bool(vecnormalize.norm_obs),
            "norm_reward": bool(vecnormalize.norm_reward), "clip_obs": float(vecnormalize.clip_obs),
            "clip_reward": float(vecnormalize.clip_reward), "gamma": float(vecnormalize.gamma),
            "epsilon": float(vecnormalize.epsilon)}


def _checked_statistics(stats: dict, where: str) -> dict[str, Any]:
    keys = ("shape", "obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var", "ret_count", "norm_obs",
            "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon")
    missing = [k for k in keys if k not in stats]
    if missing:
        raise ModelFileError(f"{where}: vecnormalize lacks {', '.join(missing)}")
    try:
        shape = tuple(int(n) for n in stats["shape"])
        mean = np.array(stats["obs_mean"], dtype=np.float64).reshape(shape)
        var = np.array(stats["obs_var"], dtype=np.float64).reshape(shape)
        scalars = {k: float(stats[k]) for k in ("obs_count", "ret_mean", "ret_var", "ret_count", "clip_obs",
                                                 "clip_reward", "gamma", "epsilon")}
    except (TypeError, ValueError) as exc:
        raise ModelFileError(f"{where}: vecnormalize's statistics are not numbers of its shape ({exc})") from None
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var)) and np.all(var >= 0)):
        raise ModelFileError(f"{where}: vecnormalize's obs_mean and obs_var must be finite, obs_var >= 0")
    return {"shape": shape, "obs_mean": mean, "obs_var": var, "norm_obs": bool(stats["norm_obs"]),
            "norm_reward": bool(stats["norm_reward"]), **scalars}


def apply_vecnormalize_statistics(vecnormalize, stats: dict, where: str = "vecnormalize") -> None:
    """Set a VecNormalize's running statistics to the saved ``stats`` (:func:`vecnormalize_statistics`)."""
    s = _checked_statistics(stats, where)
    vecnormalize.obs_rms.mean, vecnormalize.obs_rms.var, vecnormalize.obs_rms.count = \
        s["obs_mean"].copy(), s["obs_var"].copy(), s["obs_count"]
    vecnormalize.ret_rms.mean, vecnormalize.ret_rms.var, vecnormalize.ret_rms.count = \
        np.float64(s["ret_mean"]), np.float64(s["ret_var"]), s["ret_count"]


class _SpacesOnly(gym.Env):
    """A stand-in environment holding two spaces, on which an algorithm is built to load weights
    into; it is never reset nor stepped."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space):
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed=None, options=None):
        raise RuntimeError("a stand-in for a loaded model's spaces, not an environment")

    def step(self, action):
        raise RuntimeError("a stand-in for a loaded model's spaces, not an environment")


def _vecnormalize_from_statistics(stats: dict, where: str):
    """A frozen VecNormalize (``training=False``) of the saved statistics, for evaluation."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    s = _checked_statistics(stats, where)
    box = spaces.Box(-np.inf, np.inf, s["shape"], np.float32)
    vn = VecNormalize(DummyVecEnv([lambda: _SpacesOnly(box, spaces.Discrete(1))]), training=False,
                      norm_obs=s["norm_obs"], norm_reward=s["norm_reward"], clip_obs=s["clip_obs"],
                      clip_reward=s["clip_reward"], gamma=s["gamma"], epsilon=s["epsilon"])
    apply_vecnormalize_statistics(vn, stats, where)
    return vn


# --- saving and loading ----------------------------------------------------------------------------

def _zip_bytes(entries: dict[str, bytes]) -> bytes:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as z:
        for name, data in entries.items():
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data)
    return buffer.getvalue()


def save_model(model, path: str | Path, metadata: dict[str, Any], vecnormalize=None, optimizer: bool = True) -> Path:
    """Save ``model`` in hale-env's format (the module docstring) to ``PATH.zip``, atomically;
    the metadata gains the model's spaces, its timesteps so far, its counters and, when given, the
    VecNormalize statistics; ``optimizer``: keep the optimizer's state too (what resuming the
    training needs). ``metadata`` must name ``algo``, ``env_id`` and ``hyperparameters``."""
    from safetensors.torch import save as safetensors_bytes

    missing = [k for k in ("algo", "env_id", "hyperparameters") if k not in metadata]
    if missing:
        raise ValueError(f"save_model: the metadata names no {', '.join(missing)}")
    zp = model_zip(path)
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION,
            **{k: v for k, v in metadata.items() if k not in ("format", "format_version")}}
    meta["model_action_space"] = describe_space(model.action_space)
    meta["observation_space"] = describe_space(model.observation_space)
    meta["timesteps"] = int(model.num_timesteps)
    meta["algorithm_state"] = _algorithm_state(model)
    meta["vecnormalize"] = None if vecnormalize is None else vecnormalize_statistics(vecnormalize)
    entries = {POLICY_WEIGHTS: safetensors_bytes(_tensors(model.policy.state_dict()))}
    meta["optimizer"] = None
    if optimizer and getattr(model.policy, "optimizer", None) is not None:
        meta["optimizer"], tensors = _optimizer_parts(model.policy.optimizer)
        entries[OPTIMIZER_WEIGHTS] = safetensors_bytes(tensors)
    text = json.dumps(_json_value(meta), indent=2, default=str, allow_nan=False) + "\n"
    entries = {MODEL_JSON: text.encode(), **entries}
    zp.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(zp, _zip_bytes(entries))
    return zp


def _build_model(zp: Path, meta: dict[str, Any], device: str, env=None, optimizer: bool = False, **extra):
    """The algorithm of a hale-env model file, its policy's weights loaded (and, with
    ``optimizer``, its optimizer's state): built on ``env`` (to train on) or on a stand-in of the
    model's spaces."""
    from safetensors import SafetensorError
    from safetensors.torch import load as safetensors_load

    from hale_env.config import ConfigError

    from .hyperparameters import validate_hyperparameters

    where = f"model {zp}"
    algo = meta["algo"]
    raw = dict(meta["hyperparameters"])
    policy = raw.pop("policy", "MlpPolicy")
    try:
        hp = validate_hyperparameters(algo, raw, where=f"{where}: hyperparameters")
    except ConfigError as exc:
        raise ModelFileError(" ".join(str(exc).split())) from None
    for key in ("normalize", "frame_stack", "policy"):
        hp.pop(key, None)
    if env is None:
        try:
            observation_space = space_from_description(meta["observation_space"])
            action_space = space_from_description(meta["model_action_space"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"{where}: a space it describes cannot be rebuilt ({type(exc).__name__}: {exc})") \
                from None
        env = _SpacesOnly(observation_space, action_space)
        if algo == "dqn":
            hp["buffer_size"] = 1  # the replay buffer is never saved; acting needs none
    model = algo_class(algo)(policy, env, device=device, **extra, **hp)
    with _open_zip(zp) as z:
        weights = _read_entry(z, zp, POLICY_WEIGHTS, MAX_WEIGHTS_BYTES)
        opt = None
        if optimizer and meta.get("optimizer") and OPTIMIZER_WEIGHTS in z.namelist():
            opt = _read_entry(z, zp, OPTIMIZER_WEIGHTS, MAX_WEIGHTS_BYTES)
    try:
        state = safetensors_load(weights)
    except (SafetensorError, ValueError) as exc:
        raise ModelFileError(f"{where}: its {POLICY_WEIGHTS} is damaged ({exc})") from None
    try:
        model.policy.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise ModelFileError(f"{where}: its weights do not fit the network its JSON describes "
                             f"({' '.join(str(exc).split())[:300]})") from None
    counters = meta.get("algorithm_state") or {}
    model.num_timesteps = int(counters.get("num_timesteps", meta.get("timesteps", 0)))
    model._n_updates = int(counters.get("n_updates", 0))
    model._episode_num = int(counters.get("episode_num", 0))
    if "exploration_rate" in counters:
        model.exploration_rate = float(counters["exploration_rate"])
    if opt is not None:
        try:
            model.policy.optimizer.load_state_dict(_optimizer_state_dict(meta["optimizer"], safetensors_load(opt)))
        except (SafetensorError, ValueError, KeyError, TypeError, RuntimeError) as exc:
            raise ModelFileError(f"{where}: its optimizer state does not load ({exc})") from None
    return model


def load_model(path: str | Path, env: gym.Env | Any | None = None, algo: str | None = None, device: str = "cpu",
               trust: bool = False):
    """Load a model of any algorithm in :data:`ALGOS`: a hale-env model file (no code run), or,
    with ``trust=True`` only, a Stable-Baselines3 zip (its algorithm from its metadata ``PATH.json``
    beside it, or ``algo``); ``path`` may be ``builtin:ID`` (:func:`resolve_model_path`).

    ``env`` (a gymnasium Env or a VecEnv), when given, is checked against the model: a different
    action or observation space is a ValueError saying which space differs and how (a DQN model
    on the flat id of a MultiDiscrete space fits that MultiDiscrete), and so is another
    environment id than the one the model records. The model is returned without an environment
    attached (``model.set_env(...)`` to train on, or :func:`load_for_training`).
    """
    zip_path = model_zip(resolve_model_path(path))
    if not zip_path.exists():
        raise FileNotFoundError(f"no model at {zip_path}")
    if model_format(zip_path) == "hale":
        meta = read_metadata(zip_path)
        if algo is not None and algo != meta["algo"]:
            raise ValueError(f"model {zip_path} holds a {meta['algo']} model, but algo= says {algo!r}")
        model = _build_model(zip_path, meta, device)
        model.env = None
    else:
        require_trust(zip_path, trust)
        meta = read_metadata(zip_path) if algo is None else {"algo": algo}
        saved = zip_algorithm(zip_path)
        if saved is not None and saved != meta["algo"]:
            raise ValueError(f"model {zip_path} holds a {saved} model, but "
                             f"{'its metadata ' + str(metadata_path(zip_path)) + ' says' if algo is None else 'algo='} "
                             f"{meta['algo']!r}")
        model = algo_class(meta["algo"]).load(zip_path, env=None, device=device)
    if env is not None:
        where = f"model {zip_path} ({meta['algo']}" + (f" on {meta['env_id']})" if "env_id" in meta else ")")
        problem = action_space_difference(model.action_space, env.action_space)
        if problem:
            raise ValueError(f"action space differs: {problem}; {where}")
        problem = observation_space_difference(model.observation_space,
                                                stacked_space(env.observation_space, frame_stack_of(meta)))
        if problem:
            raise ValueError(f"observation space differs: {problem}; {where}")
        here = env_id_of(env)
        if "env_id" in meta and here is not None and here != meta["env_id"]:
            raise ValueError(f"model {zip_path} was trained on {meta['env_id']}, not on {here}; "
                             f"evaluate it on {meta['env_id']} or train one for {here}")
    return model


def load_for_training(path: str | Path, venv, device: str = "cpu", **kwargs):
    """A hale-env model file's algorithm built on ``venv`` (the VecEnv to go on training on, its
    spaces the model's), its weights, optimizer state and counters loaded: training resumes where
    it was saved. ``kwargs`` go to the algorithm's constructor (``seed``, ``tensorboard_log``, ...)."""
    zp = model_zip(path)
    meta = read_metadata(zp)
    if model_format(zp) != "hale":
        raise ModelFileError(f"model {zp} is not a hale-env model file: a run resumes from its own checkpoints")
    return _build_model(zp, meta, device, env=venv, optimizer=True, **kwargs)


def load_vecnormalize(path: str | Path, meta: dict[str, Any], trust: bool = False):
    """The VecNormalize statistics of the model ``path`` (``meta``: its metadata), frozen for
    evaluation (``training=False``); None for a model trained without. A hale-env model holds them
    as numbers; a Stable-Baselines3 zip's pickle beside it (its metadata names the file) is
    unpickled only with ``trust=True``."""
    stats = meta.get("vecnormalize")
    if not stats:
        return None
    zp = model_zip(resolve_model_path(path))
    if isinstance(stats, dict):
        return _vecnormalize_from_statistics(stats, f"model {zp}")
    if meta.get("format") == FORMAT:
        raise ModelFileError(f"model {zp}: vecnormalize names a file ({stats!r:.80}); a hale-env model holds its "
                             f"statistics as numbers and opens no pickle")
    pickle_path = zp.with_name(Path(str(stats)).name)
    if not trust:
        raise UntrustedModelError(f"model {zp}: its VecNormalize statistics {pickle_path} are a pickle, refused: "
                                  f"{WHY_TRUST}")
    import pickle

    with open(pickle_path, "rb") as fh:
        vecnormalize = pickle.load(fh)  # trusted by the caller
    vecnormalize.training = False
    return vecnormalize


def convert_model(src: str | Path, dest: str | Path | None = None, algo: str | None = None) -> Path:
    """Rewrite the Stable-Baselines3 zip ``src`` (trusted: it is unpickled) and its metadata and
    VecNormalize pickle beside it in hale-env's format at ``dest`` (default: ``src`` itself, the
    metadata JSON and the pickle then removed). The metadata records the conversion."""
    from hale_env import __version__

    zp = model_zip(src)
    if model_format(zp) != "sb3":
        raise ModelFileError(f"model {zp} is already in hale-env's format")
    meta = read_metadata(zp) if algo is None else {"algo": algo}
    model = load_model(zp, algo=algo, trust=True)
    vecnormalize = load_vecnormalize(zp, meta, trust=True)
    sidecars = [metadata_path(zp)] + ([zp.with_name(Path(str(meta["vecnormalize"])).name)]
                                      if meta.get("vecnormalize") else [])
    meta = {k: v for k, v in meta.items() if k not in ("vecnormalize",)}
    meta["converted"] = {"from": "a Stable-Baselines3 zip and its metadata JSON", "hale_env": __version__,
                         "utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds")}
    out = save_model(model, zp if dest is None else dest, meta, vecnormalize=vecnormalize)
    if dest is None or model_zip(dest) == zp:
        for p in sidecars:
            if p.exists():
                p.unlink()
    return out


def zip_algorithm(zip_path: str | Path) -> str | None:
    """The algorithm of :data:`ALGOS` a saved SB3 zip holds, read from its ``data`` as JSON (the
    policy's module and the algorithm's own parameters; nothing unpickled); None when it cannot tell."""
    try:
        with zipfile.ZipFile(zip_path) as z:
            data = json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None
    if not isinstance(data, dict):
        return None
    policy_class = data.get("policy_class")
    module = str(policy_class.get("__module__", "")) if isinstance(policy_class, dict) else ""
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
    """The registered id of a gymnasium Env, an SB3 VecEnv of them or agents.sb3.vec.HaleVecEnv."""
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


__all__ = ["BUILTIN", "FORMAT", "FORMAT_VERSION", "MODEL_JSON", "ModelFileError", "POLICY_WEIGHTS",
           "UntrustedModelError", "action_space_difference", "apply_vecnormalize_statistics", "builtin_dir",
           "builtin_models", "check_model_fits_its_scenario", "convert_model", "env_id_of", "frame_stack_of",
           "load_for_training", "load_model", "load_vecnormalize", "metadata_path", "model_format", "model_zip",
           "observation_space_difference", "read_metadata", "require_trust", "resolve_model_path", "save_model",
           "stacked_space", "vecnormalize_path", "vecnormalize_statistics", "zip_algorithm"]
