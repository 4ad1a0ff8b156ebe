"""Stable-Baselines3 training (agents/sb3/, ``hale-env train``): every algorithm
trains, saves a model that loads back and acts validly in the environment's own space; the
joint id flattens and unflattens exactly; wrong inputs are errors that say what is wrong."""

from __future__ import annotations

import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml
from gymnasium import spaces

import hale_env  # noqa: F401
from agents.sb3 import (ALGOS, EVAL_SEED_OFFSET, FlattenMultiDiscrete, SB3Policy, algo_class, load_model, make_vec_env,
                        read_metadata)
from agents.sb3.hyperparameters import load_hyperparameters, validate_hyperparameters
from agents.sb3.model import MODEL_JSON, model_format
from agents.sb3.train import TrainConfig, train
from hale_env.envs.actions import flat_mask, flat_to_multi, multi_to_flat
from hale_env.cli import TRAIN_ALGOS, build_parser
from hale_env.cli import main as cli_main
from hale_env.config import ConfigError

SHORT = {"episode_s": 600}  # 10 decisions of 60 s per episode
SENSORS, MANOEUVRE, JOINT = "hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"

# tiny networks and rollouts: a few hundred timesteps exercise the whole pipeline in seconds
TINY = {
    "ppo": {"n_steps": 16, "batch_size": 16, "n_epochs": 2, "policy_kwargs": {"net_arch": [16, 16]}},
    "maskable-ppo": {"n_steps": 16, "batch_size": 16, "n_epochs": 2, "policy_kwargs": {"net_arch": [16, 16]}},
    "a2c": {"n_steps": 8, "normalize": True, "policy_kwargs": {"net_arch": [16, 16]}},
    "dqn": {"learning_starts": 20, "buffer_size": 500, "batch_size": 16, "train_freq": 1,
            "target_update_interval": 20, "exploration_fraction": 0.5, "policy_kwargs": {"net_arch": [16, 16]}},
}
# (algorithm, environment, vec): the joint id for DQN (through the flattening) and MaskablePPO,
# and one SubprocVecEnv run so that the workers' start method is exercised too
RUNS = [("ppo", SENSORS, "subproc"), ("a2c", MANOEUVRE, "dummy"), ("dqn", JOINT, "dummy"),
        ("maskable-ppo", JOINT, "dummy")]


def _config(tmp_path, algo: str, body: dict | None = None) -> str:
    path = tmp_path / f"{algo}.yaml"
    path.write_text(yaml.safe_dump({"default": TINY[algo] if body is None else body}))
    return str(path)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """One tiny run of each algorithm: algo -> path of the final model."""
    root = tmp_path_factory.mktemp("runs")
    out = {}
    for algo, env_id, vec in RUNS:
        out[algo] = train(algo=algo, env_id=env_id, scenario="day-cruise", timesteps=200, seed=3, n_envs=2,
                          out_dir=root, config_path=_config(root, algo), overrides=SHORT, eval_freq=100,
                          n_eval_episodes=2, checkpoint_freq=100, progress=False, vec=vec)
    return out


# --- the joint id as one Discrete ------------------------------------------------------------------

@pytest.mark.parametrize("nvec", [[6, 6], [3, 4, 2]])
def test_flattening_is_row_major_and_round_trips(nvec):
    n = int(np.prod(nvec))
    multi = flat_to_multi(np.arange(n), nvec)
    assert multi.shape == (n, len(nvec))
    assert np.array_equal(multi_to_flat(multi, nvec), np.arange(n)), "flat -> multi -> flat is not the identity"
    assert [list(m) for m in multi] == sorted(list(m) for m in multi), "the flat order is not row-major"
    assert list(flat_to_multi(nvec[-1], nvec)) == [0] * (len(nvec) - 2) + [1, 0]


@pytest.mark.parametrize("nvec", [[6, 6], [3, 4, 2]])
def test_flat_mask_allows_exactly_the_joint_actions_whose_every_component_is_allowed(nvec):
    rng = np.random.default_rng(0)
    for _ in range(20):
        mask = rng.random(sum(nvec)) < 0.6
        parts = np.split(mask, np.cumsum(nvec)[:-1])
        flat = flat_mask(mask, nvec)
        expected = [all(p[i] for p, i in zip(parts, flat_to_multi(k, nvec))) for k in range(int(np.prod(nvec)))]
        assert flat.tolist() == expected
    batch = rng.random((4, sum(nvec))) < 0.5
    assert np.array_equal(flat_mask(batch, nvec), np.stack([flat_mask(m, nvec) for m in batch]))
    with pytest.raises(ValueError, match=f"has {sum(nvec)} entries"):
        flat_mask(np.ones(sum(nvec) + 1, bool), nvec)


def test_flatten_wrapper_on_the_joint_id():
    env = FlattenMultiDiscrete(gym.make(JOINT, scenario="day-cruise", **SHORT))
    assert env.action_space == spaces.Discrete(36)
    env.reset(seed=0)
    inner = env.unwrapped.action_masks()
    assert np.array_equal(env.action_masks(), flat_mask(inner, [6, 6]))
    assert list(env.action(6 * 2 + 5)) == [2, 5] and env.reverse_action([2, 5]) == 17
    _, _, _, _, info = env.step(6 * 3 + 4)  # sensor set 3 (I+II), manoeuvre 4 (climb)
    assert info["sensor_set"] == 3 and info["manoeuvre"] == "climb"
    with pytest.raises(ValueError, match="outside the flat action space"):
        env.step(36)
    with pytest.raises(TypeError, match="MultiDiscrete"):
        FlattenMultiDiscrete(gym.make(SENSORS, scenario="day-cruise"))


def test_vec_env_wraps_for_each_algorithm():
    venv = make_vec_env(JOINT, "day-cruise", 1, 0, "dqn", SHORT, vec="dummy")
    assert venv.action_space == spaces.Discrete(36), "DQN on the joint id must see the flat Discrete"
    venv.close()
    venv = make_vec_env(JOINT, "day-cruise", 2, 0, "maskable-ppo", SHORT, vec="dummy")
    assert venv.action_space == spaces.MultiDiscrete([6, 6])
    venv.reset()
    assert np.stack(venv.env_method("action_masks")).shape == (2, 12)
    venv.close()
    with pytest.raises(ValueError, match="unknown vec"):
        make_vec_env(SENSORS, "day-cruise", 1, 0, "ppo", vec="threads")


# --- every algorithm trains, saves, loads back and acts ------------------------------------------

@pytest.mark.parametrize("algo, env_id, vec", RUNS)
def test_a_trained_model_loads_back_and_acts_validly_in_the_environments_space(trained, algo, env_id, vec):
    path = trained[algo]
    run = path.parent
    for name in ("final_model", "best_model"):
        assert (run / f"{name}.zip").exists(), f"{name} missing in {run}"
        assert model_format(run / f"{name}.zip") == "hale", f"{name} is not in hale-env's format"
    checkpoints = sorted((run / "checkpoints").glob("ckpt_*_steps.zip"))
    assert checkpoints and all(read_metadata(p)["kind"] == "checkpoint" for p in checkpoints), \
        "checkpoints carry no metadata"
    assert not list(run.rglob("*.pkl")) and not list(run.rglob("final_model.json")), "a pickle or a sidecar was written"
    assert (run / "eval" / "evaluations.npz").exists() and list((run.parent / "tb").iterdir())
    meta = read_metadata(path)
    assert meta["algo"] == algo and meta["env_id"] == env_id and meta["timesteps"] >= 200
    assert meta["train_seeds"] == [3, 4] and meta["eval_seed"] == 3 + EVAL_SEED_OFFSET
    assert meta["flatten_multidiscrete"] == (algo == "dqn" and env_id == JOINT)
    assert (meta["vecnormalize"] is not None) == (algo == "a2c")

    env = gym.make(env_id, scenario="day-cruise", **SHORT)
    model = load_model(path, env=env)
    assert isinstance(model, algo_class(algo))
    policy = SB3Policy.load(path, env=env)
    assert policy.action_space == env.action_space
    assert (policy.vecnormalize is not None) == (algo == "a2c")
    obs, _ = env.reset(seed=100)
    for step in range(10):
        mask = env.unwrapped.action_masks()
        action, _ = policy.predict(obs, action_masks=mask)
        assert env.action_space.contains(action), f"step {step}: {action!r} not in {env.action_space}"
        chosen = [action] if isinstance(env.action_space, spaces.Discrete) else \
            [action[0], env.action_space.nvec[0] + action[1]]
        assert all(mask[k] for k in chosen), f"step {step}: {action!r} is masked ({mask})"
        free, _ = policy.predict(obs, deterministic=False)
        assert env.action_space.contains(free)
        own, _ = policy.predict(obs)
        assert np.array_equal(policy.predict(obs, action_masks=np.ones_like(mask))[0], own), \
            "with everything allowed the masked choice must be the model's own"
        obs, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            break
    batch, _ = policy.predict(np.stack([obs, obs, obs]), action_masks=np.stack([mask] * 3))
    assert batch.shape == (3,) + env.action_space.shape


def test_the_recorded_command_line_reproduces_the_call(trained):
    meta = read_metadata(trained["dqn"])
    argv = shlex.split(meta["command"])
    assert argv[:2] == ["hale-env", "train"]
    args = build_parser().parse_args(argv[1:])
    assert (args.algo, args.env, args.scenario, args.timesteps, args.seed, args.n_envs) == \
        ("dqn", JOINT, "day-cruise", 200, 3, 2)
    assert dict(args.override) == SHORT and (args.eval_freq, args.eval_episodes, args.vec) == (100, 2, "dummy")
    assert str(args.config) == meta["config_path"]


def test_a_run_config_and_its_command_line_are_the_same_run(tmp_path):
    """TrainConfig's command line, parsed by the CLI and built back (TrainConfig.from_args), is the
    same run, field for field (but argv, the command as typed, and progress, not recorded)."""
    config = TrainConfig(algo="maskable-ppo", env_id=JOINT, scenario="day-cruise", timesteps=1234, seed=9, n_envs=3,
                         out_dir=tmp_path / "runs", config_path=_config(tmp_path, "maskable-ppo"),
                         overrides={"episode_s": 600, "flight.navigator.mode": "uncorrected"},
                         eval_freq=77, n_eval_episodes=4, checkpoint_freq=500, vec="subproc")
    words = shlex.split(config.command_line())
    assert words[:2] == ["hale-env", "train"]
    back = TrainConfig.from_args(build_parser().parse_args(words[1:]))
    assert back.model_dump(exclude={"argv", "progress"}) == config.model_dump(exclude={"argv", "progress"})


@pytest.mark.parametrize("change, says", [
    ({"n_stepz": 64}, "n_stepz: unknown key"),
    ({"timesteps": 0}, "timesteps: Input should be greater than or equal to 1"),
    ({"n_envs": True}, "n_envs: True is a boolean, not a number"),
    ({"vec": "threads"}, "vec: Input should be 'native', 'subproc' or 'dummy'"),
    ({"env_id": "CartPole-v9"}, "env_id: unknown environment id 'CartPole-v9'; hale-env ids: hale_env/StarNav-v0"),
    ({"torch_threads": 0}, "torch_threads: Input should be greater than or equal to 1"),
])
def test_a_bad_run_is_a_config_error_naming_the_field(tmp_path, change, says):
    fields = {"algo": "ppo", "env_id": SENSORS, "scenario": "day-cruise", "timesteps": 10, "out_dir": tmp_path}
    with pytest.raises(ConfigError, match=re.escape(says)):
        train(**{**fields, **change})
    with pytest.raises(ConfigError, match=re.escape(says)):
        TrainConfig.from_dict({**fields, **change})
    assert not list(tmp_path.iterdir()), "a refused run left files behind"
    with pytest.raises(TypeError, match="not both"):
        train(TrainConfig(**fields), seed=1)


def test_same_seed_same_model(tmp_path):
    params = []
    for k in range(2):
        path = train(TrainConfig(algo="a2c", env_id=SENSORS, scenario="day-cruise", timesteps=64, seed=7, n_envs=2,
                                 out_dir=tmp_path, config_path=_config(tmp_path, "a2c", {"n_steps": 8}),
                                 overrides=SHORT, eval_freq=10_000, progress=False, vec="dummy"))
        params.append(load_model(path).policy.state_dict())
        assert path.parent.name == "a2c_StarNav-v0_day-cruise_seed7" + ("_2" if k else ""), "runs must not overwrite"
    assert all(np.array_equal(params[0][k].numpy(), params[1][k].numpy()) for k in params[0])


# --- wrong inputs ------------------------------------------------------------------------------------

def test_an_unknown_algorithm_is_an_error_listing_the_known_ones(tmp_path):
    with pytest.raises(ValueError, match="unknown algorithm 'sac'; known: ppo, a2c, dqn, maskable-ppo"):
        algo_class("sac")
    with pytest.raises(ValueError, match="unknown algorithm"):
        train(algo="sac", env_id=SENSORS, scenario="day-cruise", timesteps=10, out_dir=tmp_path, progress=False)
    assert not list(tmp_path.iterdir()), "a refused run left files behind"
    assert TRAIN_ALGOS == ALGOS, "hale-env train --algo choices differ from agents.sb3.env.ALGOS"


def _sb3_zip(trained, algo: str, folder: Path) -> Path:
    """The trained model of ``algo`` saved the Stable-Baselines3 way (``model.save``: pickles inside)."""
    path = folder / f"sb3-{algo}.zip"
    load_model(trained[algo]).save(path)
    return path


def test_a_bad_model_path_is_an_error_naming_it(tmp_path, trained):
    with pytest.raises(FileNotFoundError, match="nowhere/model.zip"):
        load_model(tmp_path / "nowhere" / "model")
    lone = tmp_path / "lone.zip"
    lone.write_bytes(trained["ppo"].read_bytes())  # a hale-env model holds its metadata: a copy alone loads
    assert isinstance(load_model(lone), algo_class("ppo")) and read_metadata(lone)["algo"] == "ppo"
    foreign = _sb3_zip(trained, "ppo", tmp_path)  # a Stable-Baselines3 zip without its metadata beside it
    with pytest.raises(FileNotFoundError, match="sb3-ppo.json"):
        load_model(foreign, trust=True)
    assert isinstance(load_model(foreign, algo="ppo", trust=True), algo_class("ppo"))


def test_a_model_of_another_space_is_an_error_saying_which_and_how(trained):
    joint = gym.make(JOINT, scenario="day-cruise", **SHORT)
    with pytest.raises(ValueError, match=r"action space differs: the model acts in Discrete\(6\), "
                                         r"the environment in MultiDiscrete\(\[6 6\]\)"):
        load_model(trained["ppo"], env=joint)
    with pytest.raises(ValueError, match="action space differs"):
        SB3Policy.load(trained["maskable-ppo"], env=gym.make(SENSORS, scenario="day-cruise"))

    class OtherObservation(gym.Env):
        observation_space = spaces.Box(-1.0, 1.0, (5,), np.float32)
        action_space = spaces.Discrete(6)

    with pytest.raises(ValueError, match=r"observation space differs: the model observes shape \(\d+,\), "
                                         r"the environment gives shape \(5,\)"):
        load_model(trained["ppo"], env=OtherObservation())


def test_a_model_is_refused_on_another_id_of_the_same_spaces_naming_both(trained):
    """StarNav-v0 and StarNavManoeuvre-v0 are both Discrete(6) on day-cruise: the recorded id decides."""
    with pytest.raises(ValueError, match=f"trained on {SENSORS}, not on {MANOEUVRE}"):
        load_model(trained["ppo"], env=gym.make(MANOEUVRE, scenario="day-cruise", **SHORT))


def test_a_model_whose_metadata_names_another_algorithm_than_its_zip_is_refused(trained, tmp_path):
    from agents.sb3 import metadata_path

    zip_path = _sb3_zip(trained, "ppo", tmp_path)
    metadata_path(zip_path).write_text(json.dumps({**read_metadata(trained["ppo"]), "algo": "a2c"}))
    with pytest.raises(ValueError, match="holds a ppo model, but its metadata .* says 'a2c'"):
        load_model(zip_path, trust=True)


def with_metadata(src: Path, dest: Path, meta: dict) -> Path:
    """A copy of the hale-env model file ``src`` whose JSON is ``meta``."""
    import zipfile

    with zipfile.ZipFile(src) as z, zipfile.ZipFile(dest, "w") as out:
        for name in z.namelist():
            out.writestr(name, json.dumps(meta) if name == MODEL_JSON else z.read(name))
    return dest


def test_a_model_whose_scenario_has_changed_since_training_is_refused(trained, tmp_path):
    """The metadata records the scenario as resolved at training; when the same scenario (name and
    overrides) resolves to something else now (its IMU, say), the model no longer fits and
    loading it as a policy is a ValueError naming what changed and the command to retrain."""
    src = trained["maskable-ppo"]
    env = gym.make(JOINT, scenario="day-cruise", **SHORT)
    assert SB3Policy.load(src, env).metadata["scenario_config"]["flight"]["imu"]["preset"] == "tactical"
    meta = read_metadata(src)
    for name, change, says in (
            ("stale", lambda m: m["scenario_config"]["flight"]["imu"]["gyro"].update(turn_on_bias_deg_per_h=0.01),
             r"no longer fits: scenario 'day-cruise' has changed since it was trained: "
             r"flight\.imu\.gyro\.turn_on_bias_deg_per_h; retrain it \(hale-env train --algo maskable-ppo"),
            ("old", lambda m: m.pop("scenario_config"), "records no scenario configuration")):
        m = json.loads(json.dumps(meta))
        change(m)
        with_metadata(src, tmp_path / f"{name}.zip", m)
        with pytest.raises(ValueError, match=says):
            SB3Policy.load(tmp_path / f"{name}.zip", env)


def test_a_scenario_key_added_since_training_at_its_default_keeps_the_model_fitting():
    """A model records the scenario it was trained on; a key the scenarios gained since (absent from
    the record) takes its default, the behaviour the model saw, so the model still fits; the same key
    at another value than its default is a change."""
    from agents.common import scenario_change

    meta = read_metadata(Path(__file__).resolve().parents[1] / "agents/models/maskable-ppo_StarNav-v0_day-cruise.zip")
    assert scenario_change(meta) is None
    m = json.loads(json.dumps(meta))
    m["scenario_config"]["flight"]["navigator"].pop("mode")  # as if "mode" were new: its default is the record's
    assert m["scenario_config"]["flight"]["navigator"] != meta["scenario_config"]["flight"]["navigator"]
    assert scenario_change(m) is None
    m["scenario_config"]["flight"]["navigator"]["mode"] = "uncorrected"
    assert "flight.navigator.mode" in scenario_change(m)


def test_hyperparameter_files_are_validated_naming_the_key(tmp_path):
    for algo in ALGOS:  # the shipped files load for every id
        for env_id in (SENSORS, MANOEUVRE, JOINT):
            validate_hyperparameters(algo, load_hyperparameters(algo, env_id))
    with pytest.raises(ConfigError, match="n_stepz: unknown key for ppo"):
        load_hyperparameters("ppo", SENSORS, _config(tmp_path, "ppo", {"n_stepz": 64}))
    with pytest.raises(ConfigError, match=r"gamma: must be a number in \(0, 1\], got 1.5"):
        load_hyperparameters("ppo", SENSORS, _config(tmp_path, "ppo", {"gamma": 1.5}))
    with pytest.raises(ConfigError, match=r"n_envs: set by the call \(--n-envs\)"):
        load_hyperparameters("a2c", SENSORS, _config(tmp_path, "a2c", {"n_envs": 4}))
    with pytest.raises(ConfigError, match="n_epochs: unknown key for dqn"):
        load_hyperparameters("dqn", SENSORS, _config(tmp_path, "dqn", {"n_epochs": 4}))
    with pytest.raises(ConfigError, match="activation_fn: unknown 'sigmoidal'"):
        validate_hyperparameters("ppo", {"policy_kwargs": {"activation_fn": "sigmoidal"}})
    typo = tmp_path / "sections.yaml"
    typo.write_text(yaml.safe_dump({"default": {}, "hale_env/StarNav-v9": {"gamma": 0.9}}))
    with pytest.raises(ConfigError, match="unknown section 'hale_env/StarNav-v9'"):
        load_hyperparameters("ppo", SENSORS, typo)
    merged = tmp_path / "merged.yaml"
    merged.write_text(yaml.safe_dump({"default": {"gamma": 0.99, "n_steps": 64}, JOINT: {"gamma": 0.95}}))
    assert load_hyperparameters("ppo", JOINT, merged) == {"gamma": 0.95, "n_steps": 64}
    assert load_hyperparameters("ppo", SENSORS, merged) == {"gamma": 0.99, "n_steps": 64}


# --- the command line ------------------------------------------------------------------------------

def test_cli_train_parses_its_arguments():
    args = build_parser().parse_args(["train", "--algo", "maskable-ppo", "--env", "StarNavJoint-v0", "--scenario",
                                      "day-cruise", "--timesteps", "1000", "--seed", "4", "--n-envs", "1",
                                      "--override", "episode_s=600", "--override", "flight.navigator.mode=uncorrected",
                                      "--no-progress"])
    assert (args.command, args.algo, args.env, args.timesteps, args.seed, args.n_envs) == \
        ("train", "maskable-ppo", JOINT, 1000, 4, 1)
    assert args.override == [("episode_s", 600), ("flight.navigator.mode", "uncorrected")] and args.no_progress
    defaults = build_parser().parse_args(["train", "--algo", "ppo", "--env", SENSORS, "--scenario", "day-cruise",
                                          "--timesteps", "10"])
    assert (defaults.seed, defaults.n_envs, str(defaults.out), defaults.config, defaults.vec) == \
        (0, 8, "agents/runs", None, "native")


@pytest.mark.parametrize("bad, says", [
    (["--algo", "sac"], "invalid choice: 'sac'"),
    (["--env", "CartPole-v1"], "unknown environment 'CartPole-v1'"),
    (["--scenario", "night-cruise"], "unknown scenario 'night-cruise'"),
    (["--timesteps", "0"], "must be at least 1"),
    (["--timesteps", "1e5"], "expected a whole number"),
    (["--seed", "-1"], "must be at least 0"),
    (["--n-envs", "0"], "must be at least 1"),
    (["--config", "no/such.yaml"], "no such file"),
    (["--override", "episode_s"], "expected KEY=VALUE"),
    (["--vec", "threads"], "invalid choice: 'threads'"),
])
def test_cli_train_rejects_bad_arguments(capsys, bad, says):
    argv = {"--algo": "ppo", "--env": SENSORS, "--scenario": "day-cruise", "--timesteps": "10"}
    argv.update(dict(zip(bad[::2], bad[1::2])))
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["train", *[x for kv in argv.items() for x in kv]])
    assert exc.value.code == 2
    assert says in capsys.readouterr().err


def test_cli_train_requires_algo_env_scenario_and_timesteps(capsys):
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--algo", "ppo", "--env", SENSORS, "--scenario", "day-cruise"])
    assert "--timesteps" in capsys.readouterr().err


def test_cli_train_runs_and_reports_a_bad_override_cleanly(tmp_path, capsys):
    common = ["train", "--algo", "a2c", "--env", "StarNav-v0", "--scenario", "day-cruise", "--timesteps", "32",
              "--n-envs", "1", "--out", str(tmp_path), "--eval-freq", "16", "--eval-episodes", "1", "--vec", "dummy",
              "--config", _config(tmp_path, "a2c", {"n_steps": 8}), "--no-progress"]
    assert cli_main([*common, "--override", "episode_s=600"]) == 0
    out = capsys.readouterr().out
    assert "timesteps/s" in out and "final model:" in out
    meta = read_metadata(tmp_path / "a2c_StarNav-v0_day-cruise_seed0" / "final_model.zip")
    assert meta["argv"][:2] == ["hale-env", "train"] and "--no-progress" in meta["argv"]
    assert cli_main([*common, "--override", "episode_z=600"]) == 2
    assert "episode_z" in capsys.readouterr().err


def test_the_cli_needs_no_rl_extra_until_train_runs():
    code = ("import sys, hale_env.cli as c; c.build_parser().parse_args(['train', '--algo', 'ppo', '--env', "
            "'StarNav-v0', '--scenario', 'day-cruise', '--timesteps', '5']); "
            "bad = [m for m in ('agents', 'stable_baselines3', 'sb3_contrib', 'torch') if m in sys.modules]; "
            "sys.exit(f'imported {bad}' if bad else 0)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


# --- the RLlib backend's command line (RLlib itself runs in tests/rllib_checks.py, on its pins) ---

RLLIB = ["train", "--backend", "rllib", "--algo", "ppo", "--env", "StarNav-v0", "--scenario", "day-cruise",
         "--timesteps", "64"]


def test_cli_train_backend_defaults_to_sb3_and_parses_rllibs_flags():
    args = build_parser().parse_args(["train", "--algo", "ppo", "--env", SENSORS, "--scenario", "day-cruise",
                                      "--timesteps", "10"])
    assert (args.backend, args.num_env_runners) == ("sb3", None)
    args = build_parser().parse_args([*RLLIB, "--num-env-runners", "2", "--n-envs", "4"])
    assert (args.backend, args.num_env_runners, args.n_envs) == ("rllib", 2, 4)
    with pytest.raises(SystemExit):
        build_parser().parse_args([*RLLIB, "--backend", "ray"])


def _fails_with(capsys, argv, says) -> None:
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err


def test_cli_train_num_env_runners_is_an_error_with_sb3(capsys):
    _fails_with(capsys, ["train", "--algo", "ppo", "--env", "StarNav-v0", "--scenario", "day-cruise", "--timesteps",
                         "10", "--num-env-runners", "2"], "--num-env-runners applies to --backend rllib only")


@pytest.mark.parametrize("algo", ["a2c", "dqn", "maskable-ppo"])
def test_cli_train_rllib_trains_ppo_only(capsys, algo):
    _fails_with(capsys, [*RLLIB, "--algo", algo], f"--backend rllib trains --algo ppo only, got '{algo}'")


def test_cli_train_rllib_refuses_the_sb3_only_flags_naming_them(capsys, tmp_path):
    _fails_with(capsys, [*RLLIB, "--eval-freq", "100"], "--eval-freq applies to --backend sb3 only")
    _fails_with(capsys, [*RLLIB, "--checkpoint-freq", "100", "--config", _config(tmp_path, "ppo")],
                "--config, --checkpoint-freq apply to --backend sb3 only")


def _without_rllib(monkeypatch):
    import agents.rllib

    def missing():
        try:
            raise ModuleNotFoundError("No module named 'tree'")
        except ModuleNotFoundError as exc:
            raise ImportError(f"RLlib training needs the [rllib] extra ({agents.rllib.INSTALL}): {exc}") from exc

    monkeypatch.setattr(agents.rllib, "require_rllib", missing)


def test_cli_train_rllib_without_rllib_is_one_line_saying_what_to_install(capsys, monkeypatch, tmp_path):
    _without_rllib(monkeypatch)
    _fails_with(capsys, [*RLLIB, "--out", str(tmp_path)], 'needs the [rllib] extra (pip install -e ".[rllib]"')
    assert not any(tmp_path.iterdir()), "nothing is written before RLlib is there"


def test_cli_evaluate_an_rllib_policy_without_rllib_is_one_line(capsys, monkeypatch, tmp_path):
    _without_rllib(monkeypatch)
    _fails_with(capsys, ["evaluate", "--env", "StarNav-v0", "--scenario", "day-cruise", "--policies",
                         f"fixed,rllib={tmp_path}", "--episodes", "1", "--out", str(tmp_path), "--no-plot",
                         "--no-progress"], 'hale-env[rllib]')


def test_the_rllib_module_imports_without_rllib():
    """agents.rllib imports ray only inside its functions: importing it needs no [rllib] extra."""
    code = ("import sys, agents.rllib as r; bad = [m for m in ('ray.rllib', 'ray.tune') if m in sys.modules]; "
            "sys.exit(f'imported {bad}' if bad else 0)")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_every_committed_agent_config_validates_for_every_id():
    """configs/agents/*.yaml (but rl-zoo3's own format) load and validate for each id, the
    algorithm named by the file's stem (maskable-ppo-stack4.yaml and maskable-ppo-tuned.yaml are
    MaskablePPO's)."""
    from agents.sb3.hyperparameters import CONFIG_DIR

    files = sorted(p for p in CONFIG_DIR.glob("*.yaml") if p.stem != "rl-zoo3")
    assert {p.stem for p in files} >= {"ppo", "a2c", "dqn", "maskable-ppo", "maskable-ppo-tuned", "maskable-ppo-stack4"}
    for path in files:
        algo = next(a for a in sorted(ALGOS, key=len, reverse=True) if path.stem == a or path.stem.startswith(a + "-"))
        for env_id in (SENSORS, MANOEUVRE, JOINT):
            hp = load_hyperparameters(algo, env_id, path)
            validate_hyperparameters(algo, hp, where=str(path))


def test_a_normalised_run_on_the_native_vector_env_evaluates_and_keeps_its_statistics(tmp_path):
    """VecNormalize over the native vector env (which comes in a VecMonitor) with the periodic
    evaluation on a DummyVecEnv: the two chains are synchronised wrapper by wrapper, and the model
    file carries the statistics."""
    body = {**TINY["maskable-ppo"], "normalize": True}
    path = train(algo="maskable-ppo", env_id=SENSORS, scenario="day-cruise", timesteps=128, seed=1, n_envs=2,
                 out_dir=tmp_path, config_path=_config(tmp_path, "maskable-ppo", body), overrides=SHORT, eval_freq=32,
                 n_eval_episodes=1, checkpoint_freq=1000, progress=False, vec="native")
    meta = read_metadata(path)
    assert meta["vecnormalize"] is not None and len(meta["vecnormalize"]["obs_mean"]) == meta["observation_space"]["shape"][0]
