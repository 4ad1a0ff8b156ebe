"""RLlib training (agents/rllib.py, ``hale-env train --backend rllib``, ``rllib=PATH`` policies).

Not collected by the default ``python -m pytest`` (its name does not match ``test_*.py``): RLlib
2.60 pins gymnasium==1.2.2 and needs dm-tree, lz4, ... that the default install (Gymnasium 1.4)
lacks. tests/test_gymnasium_pin.py runs this file by path in a virtual environment that has
``ray[rllib]``; by hand: ``python -m pytest -q tests/rllib_checks.py`` where RLlib imports.
"""

import json
import math

import gymnasium as gym
import numpy as np
import pytest
import ray
import torch

import hale_env  # noqa: F401
from agents.evaluation import evaluate
from agents.rllib import MaskedEnv, MaskedVectorEnv, RLlibPolicy, masked_logits, train_rllib
from hale_env.cli import main as cli_main

SENSORS, JOINT = "hale_env/StarNav-v0", "hale_env/StarNavJoint-v0"
SHORT = {"episode_s": 3600}  # 60 decisions an episode
TIMESTEPS = 2000


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    ray.init(include_dashboard=False, log_to_driver=False, num_cpus=2)  # a plain local Ray
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A short run through the command line: 1 env runner of 2 native-vector flights, 1024-step batches."""
    out = tmp_path_factory.mktemp("rllib")
    argv = ["train", "--backend", "rllib", "--algo", "ppo", "--env", "StarNav-v0", "--scenario", "day-cruise",
            "--num-env-runners", "1", "--n-envs", "2", "--timesteps", str(TIMESTEPS), "--seed", "0",
            "--out", str(out), "--override", "episode_s=3600", "--no-progress"]
    assert cli_main(argv) == 0
    return out / "rllib-ppo_StarNav-v0_day-cruise_seed0"


def test_a_short_run_writes_its_checkpoint_and_metadata(trained):
    assert (trained / "checkpoint").is_dir()
    assert (trained / "checkpoint" / "learner_group" / "learner" / "rl_module" / "default_policy").is_dir()
    meta = json.loads((trained / "checkpoint.json").read_text())
    assert meta["timesteps"] >= TIMESTEPS == meta["requested_timesteps"]
    assert (meta["backend"], meta["algo"], meta["env_id"], meta["scenario"]) == ("rllib", "ppo", SENSORS, "day-cruise")
    assert meta["overrides"] == SHORT and meta["num_env_runners"] == 1 and meta["n_envs"] == 2
    assert meta["vector"] == "native" and meta["timesteps_per_s"] > 0
    assert meta["argv"][:4] == ["hale-env", "train", "--backend", "rllib"]
    assert meta["command"].startswith("hale-env train --backend rllib --algo ppo --env hale_env/StarNav-v0")
    assert meta["versions"]["gymnasium"] == gym.__version__ and "ray" in meta["versions"]


def test_the_checkpoint_evaluates_through_the_cli(trained, tmp_path, capsys):
    out = tmp_path / "eval.json"
    assert cli_main(["evaluate", "--env", "StarNav-v0", "--scenario", "day-cruise", "--override", "episode_s=3600",
                     "--policies", f"fixed,rllib={trained}", "--episodes", "2", "--json", str(out),
                     "--out", str(tmp_path), "--no-plot", "--no-progress", "--trust-model"]) == 0
    summary = json.loads(out.read_text())
    entry = summary["policies"]["rllib"]
    assert entry["episodes"] == 2
    for m in ("mean_position_error_m", "final_position_error_m", "attitude_rmse_arcsec", "return"):
        assert math.isfinite(entry[m]), m


class Recording:
    """An RLlibPolicy whose every (mask, action) is kept."""

    def __init__(self, policy):
        self.policy, self.seen = policy, []

    def predict(self, observation, state=None, episode_start=None, deterministic=True, action_masks=None):
        action, state = self.policy.predict(observation, state, episode_start, deterministic, action_masks)
        self.seen.append((np.asarray(action_masks, dtype=bool).copy(), np.asarray(action).copy()))
        return action, state


def _allowed(space, mask, action) -> bool:
    if isinstance(space, gym.spaces.Discrete):
        return bool(mask[int(action)])
    parts = np.split(mask, np.cumsum(space.nvec)[:-1])
    return all(bool(p[int(a)]) for p, a in zip(parts, action))


def test_every_action_of_an_evaluation_is_allowed_by_its_mask(trained, tmp_path):
    recorders = []

    def factory(env):
        recorders.append(Recording(RLlibPolicy.load(trained, env, trust=True)))
        return recorders[-1]

    evaluate(SENSORS, "day-cruise", [("rllib", factory)], episodes=2, overrides=SHORT, progress=False,
             out_dir=tmp_path, make_plots=False)
    seen = recorders[-1].seen
    assert len(seen) == 2 * 60
    space = gym.make(SENSORS, scenario="day-cruise", **SHORT).action_space
    assert all(_allowed(space, m, a) for m, a in seen)
    assert any(not m.all() for m, _ in seen), "no mask forbade anything: the check would show nothing"


def test_the_masked_logits_give_forbidden_actions_zero_probability(trained):
    policy = RLlibPolicy.load(trained, trust=True)
    rng = np.random.default_rng(0)
    n = policy.flat.n
    obs = rng.uniform(policy.observation_space.low, policy.observation_space.high,
                      size=(256, *policy.observation_space.shape)).astype(np.float32)
    masks = rng.random((256, n)) < 0.5
    masks[np.arange(256), rng.integers(0, n, 256)] = True  # one allowed at least
    logits = masked_logits(policy.module, obs, masks.astype(np.float32))
    probs = torch.softmax(torch.as_tensor(logits), dim=-1).numpy()
    assert np.all(probs[~masks] == 0.0) and np.allclose(probs.sum(axis=1), 1.0)
    dist = policy.module.get_exploration_action_dist_cls().from_logits(torch.as_tensor(logits))
    samples = torch.stack([dist.sample() for _ in range(50)]).numpy()  # (50, 256)
    assert masks[np.arange(256)[None, :], samples].all()
    # predict's sampling obeys the mask too
    actions, _ = policy.predict(obs, deterministic=False, action_masks=masks)
    assert masks[np.arange(256), actions].all()


def test_the_value_function_sees_the_observations_only(trained):
    from ray.rllib.core.columns import Columns

    policy = RLlibPolicy.load(trained, trust=True)
    rng = np.random.default_rng(1)
    obs = torch.as_tensor(rng.uniform(-1, 1, size=(8, *policy.observation_space.shape)).astype(np.float32))
    values = [policy.module.compute_values({Columns.OBS: {"action_mask": torch.as_tensor(m),
                                                          "observations": obs}}).detach().numpy()
              for m in (np.ones((8, policy.flat.n), np.float32), (rng.random((8, policy.flat.n)) < 0.5).astype(np.float32))]
    assert np.array_equal(values[0], values[1])


def test_the_wrong_env_id_is_a_clear_error(trained, capsys):
    env = gym.make("hale_env/StarNavManoeuvre-v0", scenario="day-cruise", **SHORT)
    with pytest.raises(ValueError, match=r"trained on hale_env/StarNav-v0, not on hale_env/StarNavManoeuvre-v0"):
        RLlibPolicy.load(trained, env, trust=True)
    assert cli_main(["evaluate", "--env", "StarNavManoeuvre-v0", "--scenario", "day-cruise", "--policies",
                     f"rllib={trained}", "--episodes", "1", "--no-plot", "--no-progress", "--trust-model"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not on hale_env/StarNavManoeuvre-v0" in err[0]


def test_a_missing_checkpoint_is_an_error_naming_it(tmp_path, capsys):
    assert cli_main(["evaluate", "--env", "StarNav-v0", "--scenario", "day-cruise", "--policies",
                     f"rllib={tmp_path / 'nothing'}", "--episodes", "1", "--no-plot", "--no-progress"]) == 2
    assert "no RLlib checkpoint at" in capsys.readouterr().err


def test_the_joint_id_trains_and_acts_in_its_multidiscrete_space(tmp_path):
    """StarNavJoint-v0's MultiDiscrete([6, 6]) as one Discrete(36) for RLlib, MultiDiscrete back for the env."""
    ckpt = train_rllib(JOINT, "day-cruise", 256, seed=1, num_env_runners=0, out_dir=tmp_path, overrides=SHORT,
                       progress=False, n_envs=2, hyperparameters={"rollout_per_env": 128, "num_epochs": 1})
    env = gym.make(JOINT, scenario="day-cruise", **SHORT)
    policy = RLlibPolicy.load(ckpt.parent, env, trust=True)
    assert policy.module.action_space == gym.spaces.Discrete(36)
    obs, _ = env.reset(seed=5)
    for _ in range(10):
        mask = env.unwrapped.action_masks()
        action, _ = policy.predict(obs, action_masks=mask)
        assert action.shape == (2,) and env.action_space.contains(action) and _allowed(env.action_space, mask, action)
        obs, *_ = env.step(action)


def test_an_invalid_action_is_an_error_never_clipped():
    env = MaskedEnv(SENSORS, "day-cruise", SHORT)
    obs, _ = env.reset(seed=0)
    assert set(obs) == {"action_mask", "observations"} and env.observation_space.contains(obs)
    with pytest.raises(ValueError, match="outside the flat action space"):
        env.step(6)
    venv = MaskedVectorEnv(JOINT, "day-cruise", 2, SHORT)
    obs, _ = venv.reset(seed=0)
    assert obs["action_mask"].shape == (2, 36) and venv.observation_space.contains(obs)
    with pytest.raises(ValueError, match="outside the flat action space"):
        venv.step(np.array([0, 36]))
    forbidden = np.flatnonzero(obs["action_mask"][0] == 0)
    if forbidden.size:
        allowed = int(np.flatnonzero(obs["action_mask"][1])[0])
        with pytest.raises(ValueError, match="forbidden by its action mask"):
            venv.step(np.array([forbidden[0], allowed]))


def test_same_seed_same_weights(tmp_path):
    """One env runner, the same seed: the same weights bit for bit (RLlib seeds torch, numpy and
    the env runner; the flights' seeds follow from it)."""
    from ray.rllib.core.rl_module.rl_module import RLModule

    from agents.rllib import module_path

    states = []
    for k in range(2):
        ckpt = train_rllib(SENSORS, "day-cruise", 256, seed=7, num_env_runners=1, out_dir=tmp_path / str(k),
                           overrides=SHORT, progress=False, n_envs=2,
                           hyperparameters={"rollout_per_env": 128, "num_epochs": 1})
        module = RLModule.from_checkpoint(str(module_path(ckpt).resolve()))
        states.append({key: v.detach().numpy() for key, v in module.state_dict().items()})
    assert states[0].keys() == states[1].keys()
    assert all(np.array_equal(states[0][key], states[1][key]) for key in states[0])
