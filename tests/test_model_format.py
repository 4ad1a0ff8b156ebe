"""Model files whose loading runs no code (agents/sb3/model.py): a model saved by hale-env is
weights (safetensors) and JSON, loads back to the very network Stable-Baselines3's own file gives
(the same logits, values and actions, bit for bit), carries its environment id inside; a
Stable-Baselines3 zip, whose loading unpickles, loads only when trusted, and a pickled payload in
it (in ``data`` or in a VecNormalize pickle) never runs otherwise; a damaged file is an error
naming it, never a traceback."""

from __future__ import annotations

import base64
import json
import os
import pickle
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml

import hale_env  # noqa: F401
from agents.sb3 import SB3Policy, load_model, read_metadata
from agents.sb3.model import (MODEL_JSON, ModelFileError, UntrustedModelError, builtin_dir, convert_model,
                              load_vecnormalize, model_format, resolve_model_path, save_model)
from agents.sb3.train import train
from hale_env.cli import main as cli_main

SHORT = {"episode_s": 600}
SENSORS, MANOEUVRE = "hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0"


@pytest.fixture(scope="module")
def normalised(tmp_path_factory):
    """A tiny A2C run on normalised observations: the path of its final model."""
    root = tmp_path_factory.mktemp("fmt")
    config = root / "a2c.yaml"
    config.write_text(yaml.safe_dump({"default": {"n_steps": 8, "normalize": True,
                                                  "policy_kwargs": {"net_arch": [16, 16]}}}))
    return train(algo="a2c", env_id=SENSORS, scenario="day-cruise", timesteps=64, seed=2, n_envs=2, out_dir=root,
                 config_path=str(config), overrides=SHORT, eval_freq=10_000, checkpoint_freq=10_000, progress=False,
                 vec="dummy")


def _sb3_files(model_path: Path, folder: Path) -> Path:
    """The model at ``model_path`` saved the Stable-Baselines3 way: ``model.save``, its metadata
    JSON beside it and its VecNormalize pickled (what hale-env wrote before its own format)."""
    meta = read_metadata(model_path)
    model = load_model(model_path)
    out = folder / "sb3_model.zip"
    model.save(out)
    side = {k: v for k, v in meta.items() if k not in ("format", "format_version", "vecnormalize", "optimizer")}
    side["vecnormalize"] = None
    vn = load_vecnormalize(model_path, meta)
    if vn is not None:
        vn.save(str(folder / "sb3_model_vecnormalize.pkl"))
        side["vecnormalize"] = "sb3_model_vecnormalize.pkl"
    (folder / "sb3_model.json").write_text(json.dumps(side))
    return out


def _outputs(policy: SB3Policy, obs: np.ndarray, masks: np.ndarray):
    """The policy's logits, values and actions (own and masked) on a batch of observations."""
    net = policy.model.policy
    o = obs if policy.vecnormalize is None else policy.vecnormalize.normalize_obs(obs).astype(np.float32)
    with torch.no_grad():
        t, _ = net.obs_to_tensor(o)
        logits = net.get_distribution(t).distribution.logits.numpy()
        values = net.predict_values(t).numpy()
    return logits, values, policy.predict(obs)[0], policy.predict(obs, action_masks=masks)[0]


def test_a_hale_env_model_is_the_network_stable_baselines3s_own_file_gives_bit_for_bit(normalised, tmp_path):
    """The same weights and VecNormalize statistics through both files: every logit, value and
    action equal on 300 observations, and the conversion of the SB3 files gives them again."""
    env = gym.make(SENSORS, scenario="day-cruise", **SHORT)
    assert model_format(normalised) == "hale"
    sb3 = _sb3_files(normalised, tmp_path)
    assert model_format(sb3) == "sb3"
    rng = np.random.default_rng(0)
    box = env.observation_space
    obs = rng.uniform(box.low, box.high, size=(300, box.shape[0])).astype(np.float32)
    masks = rng.random((300, env.action_space.n)) < 0.6
    ours = _outputs(SB3Policy.load(normalised, env), obs, masks)
    theirs = _outputs(SB3Policy.load(sb3, env, trust=True), obs, masks)
    assert SB3Policy.load(normalised, env).vecnormalize is not None
    for a, b in zip(ours, theirs):
        assert np.array_equal(a, b)
    converted = convert_model(sb3, tmp_path / "converted.zip")
    again = _outputs(SB3Policy.load(converted, env), obs, masks)
    for a, b in zip(ours, again):
        assert np.array_equal(a, b)
    with zipfile.ZipFile(converted) as z:
        assert sorted(z.namelist()) == [MODEL_JSON, "optimizer.safetensors", "policy.safetensors"]


def test_every_committed_model_is_in_hale_envs_format_and_reachable_by_its_id():
    models = sorted(builtin_dir().glob("*.zip"))
    assert len(models) >= 3
    ids = [read_metadata(p)["env_id"] for p in models]
    for path, env_id in zip(models, ids):
        assert model_format(path) == "hale", f"{path} is not in hale-env's format"
        assert resolve_model_path(f"builtin:{path.stem}") == path
        if ids.count(env_id) == 1:  # the id's only model: reachable by the id
            assert resolve_model_path(f"builtin:{env_id}") == path
            assert resolve_model_path(f"builtin:{env_id.split('/')[1]}") == path
        else:  # several (StarTrack-v0: MaskablePPO and the distilled planner): the id names none of them
            with pytest.raises(ValueError, match="several committed models act in"):
                resolve_model_path(f"builtin:{env_id}")
    assert not list(builtin_dir().glob("*.pkl")), "a committed model names a pickle"
    with pytest.raises(ValueError, match="no committed model for 'builtin:StarNav-v9': committed are builtin:"):
        resolve_model_path("builtin:StarNav-v9")


def test_the_env_id_is_read_from_the_model_file_itself():
    """StarNav-v0's model on StarNavManoeuvre-v0 (the same spaces) is refused by the id inside it."""
    with pytest.raises(ValueError, match=f"trained on {SENSORS}, not on {MANOEUVRE}"):
        SB3Policy.load("builtin:StarNav-v0", gym.make(MANOEUVRE, scenario="day-cruise"))


def _payload(marker: Path) -> bytes:
    class Payload:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    return pickle.dumps(Payload())


def _poisoned_sb3_zip(folder: Path, marker: Path) -> Path:
    """A Stable-Baselines3 zip whose ``data`` holds a pickled ``os.system`` as its lr_schedule,
    its metadata JSON beside it (a StarNav-v0 model, as far as the JSON says)."""
    from stable_baselines3 import PPO

    env = gym.make(SENSORS, scenario="day-cruise", **SHORT)
    clean = folder / "clean.zip"
    PPO("MlpPolicy", env, n_steps=16, batch_size=16, device="cpu").save(clean)
    path = folder / "poisoned.zip"
    with zipfile.ZipFile(clean) as z, zipfile.ZipFile(path, "w") as out:
        for name in z.namelist():
            body = z.read(name)
            if name == "data":
                data = json.loads(body)
                data["lr_schedule"][":serialized:"] = base64.b64encode(_payload(marker)).decode()
                body = json.dumps(data).encode()
            out.writestr(name, body)
    (folder / "poisoned.json").write_text(json.dumps(_sb3_sidecar("ppo")))
    return path


def _sb3_sidecar(algo: str | None) -> dict:
    """A whole Stable-Baselines3 metadata JSON of a StarNav-v0 / day-cruise model (the committed
    model's record: its scenario as resolved, its spaces), with ``algo`` (left out for None): one
    that every other check passes, so that what a test states is what refuses it."""
    meta = read_metadata(builtin_dir() / "maskable-ppo_StarNav-v0_day-cruise.zip")
    side = {k: v for k, v in meta.items() if k not in ("format", "format_version", "vecnormalize", "optimizer", "algo")}
    side["vecnormalize"] = None
    if algo is not None:
        side["algo"] = algo
    return side


def test_a_pickled_payload_in_a_models_data_never_runs_without_the_trust_flag(tmp_path, capsys):
    marker = tmp_path / "ran"
    path = _poisoned_sb3_zip(tmp_path, marker)
    env = gym.make(SENSORS, scenario="day-cruise", **SHORT)
    with pytest.raises(UntrustedModelError, match="unpickles its 'data'.*runs whatever code.*--trust-model"):
        load_model(path)
    with pytest.raises(UntrustedModelError, match="--trust-model"):
        SB3Policy.load(path, env, check_scenario=False)
    # the scenario as the sidecar records it (no override), so that no other check stands in the way
    argv = ["evaluate", "--env", "StarNav-v0", "--scenario", "day-cruise", "--policies", f"fixed,ppo={path}",
            "--episodes", "1", "--out", str(tmp_path / "out"), "--no-plot", "--no-progress"]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Stable-Baselines3 zip, refused" in err[0] and "--trust-model" in err[0], err
    assert not marker.exists(), "the payload ran without the trust flag"
    # the payload is real: trusted, Stable-Baselines3 unpickles it and it runs
    try:
        load_model(path, trust=True)
    except Exception:  # the schedule it returns is not a schedule; the code has run by then
        pass
    assert marker.exists(), "the test's payload did not run even when trusted: it proves nothing"


def test_a_pickled_vecnormalize_never_runs_without_the_trust_flag(normalised, tmp_path):
    marker = tmp_path / "ran"
    sb3 = _sb3_files(normalised, tmp_path)
    (tmp_path / "sb3_model_vecnormalize.pkl").write_bytes(_payload(marker))
    meta = read_metadata(sb3)
    with pytest.raises(UntrustedModelError, match="VecNormalize statistics .* are a pickle, refused"):
        load_vecnormalize(sb3, meta)
    with pytest.raises(UntrustedModelError):
        SB3Policy.load(sb3, gym.make(SENSORS, scenario="day-cruise", **SHORT))
    assert not marker.exists()
    # a hale-env model naming a pickle is refused whatever the trust: its format opens none
    hale_meta = read_metadata(normalised)
    hale_meta["vecnormalize"] = "sb3_model_vecnormalize.pkl"
    evil = tmp_path / "evil.zip"
    with zipfile.ZipFile(normalised) as z, zipfile.ZipFile(evil, "w") as out:
        for name in z.namelist():
            out.writestr(name, json.dumps(hale_meta) if name == MODEL_JSON else z.read(name))
    for trust in (False, True):
        with pytest.raises(ModelFileError, match="vecnormalize must be null or the statistics as numbers"):
            SB3Policy.load(evil, trust=trust)
    assert not marker.exists(), "a VecNormalize pickle ran"
    with pytest.raises(AttributeError):  # trusted, the pickle runs; what it returns is no VecNormalize
        load_vecnormalize(sb3, meta, trust=True)
    assert marker.exists(), "the test's payload did not run even when trusted: it proves nothing"


def _damaged(tmp_path: Path, normalised: Path) -> list[tuple[Path, str]]:
    whole = normalised.read_bytes()
    cases = []
    empty = tmp_path / "empty.zip"
    empty.write_bytes(b"")
    cases.append((empty, r"is empty \(0 bytes\)"))
    half = tmp_path / "half.zip"
    half.write_bytes(whole[: len(whole) // 2])
    cases.append((half, "is not a readable zip archive"))
    text = tmp_path / "text.zip"
    text.write_text("not a model")
    cases.append((text, "is not a readable zip archive"))
    other = tmp_path / "other.zip"
    with zipfile.ZipFile(other, "w") as z:
        z.writestr("readme.txt", "hello")
    cases.append((other, "neither hale-env's format"))
    for name, body, says in (("list", [1, 2], "must be a JSON object .* got a list"),
                             ("noenv", {k: v for k, v in read_metadata(normalised).items() if k != "env_id"},
                              "no 'env_id'"),
                             ("notjson", None, "not valid JSON")):
        p = tmp_path / f"{name}.zip"
        with zipfile.ZipFile(normalised) as z, zipfile.ZipFile(p, "w") as out:
            for entry in z.namelist():
                out.writestr(entry, (b"{oops" if body is None else json.dumps(body).encode()) if entry == MODEL_JSON
                             else z.read(entry))
        cases.append((p, says))
    # a Stable-Baselines3 zip whose metadata JSON lacks its algorithm, or is a list
    for name, side, says in (("noalgo", _sb3_sidecar(None), "no 'algo'"),
                             ("sidelist", ["ppo"], "must be a JSON object .* got a list")):
        p = tmp_path / f"{name}.zip"
        load_model(normalised).save(p)
        p.with_suffix(".json").write_text(json.dumps(side))
        cases.append((p, says))
    return cases


def test_a_damaged_model_or_metadata_is_an_error_naming_the_file(normalised, tmp_path, capsys):
    for path, says in _damaged(tmp_path, normalised):
        with pytest.raises(ModelFileError, match=says) as exc:
            SB3Policy.load(path, trust=True)
        assert path.stem in str(exc.value), exc.value  # the model file, or the metadata beside it
        argv = ["evaluate", "--env", "StarNav-v0", "--scenario", "day-cruise", "--policies", f"ppo={path}",
                "--episodes", "1", "--out", str(tmp_path / f"out-{path.stem}"), "--no-plot", "--no-progress",
                "--trust-model"]
        assert cli_main(argv) == 2, path
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and path.stem in err[0], err


def test_a_builtin_model_flies_from_the_cli(tmp_path, capsys):
    argv = ["evaluate", "--env", "StarNav-v0", "--scenario", "day-cruise", "--policies", "ppo=builtin:StarNav-v0",
            "--episodes", "1", "--override", "episode_s=300", "--out", str(tmp_path), "--no-plot", "--no-progress"]
    assert cli_main(argv) == 0, capsys.readouterr().err
    data = json.loads((tmp_path / "evaluation.json").read_text())
    assert data["policies"]["ppo"]["episodes"] == 1


def test_an_rllib_checkpoint_is_refused_without_the_trust_flag(tmp_path, monkeypatch):
    """RLlib loads a checkpoint by unpickling: refused, saying why, before RLlib opens any file."""
    import agents.rllib as rl

    monkeypatch.setattr(rl, "require_rllib", lambda: None)  # RLlib's layout stood in for: no RLlib here
    monkeypatch.setattr(rl, "module_path", lambda ckpt: Path(ckpt) / "learner_group" / "learner" / "rl_module")
    run = tmp_path / "run"
    rl.module_path(run / rl.CHECKPOINT_NAME).mkdir(parents=True)
    (run / rl.METADATA_NAME).write_text(json.dumps({"env_id": SENSORS, "checkpoint": rl.CHECKPOINT_NAME}))
    with pytest.raises(UntrustedModelError, match="RLlib loads it by unpickling.*--trust-model"):
        rl.RLlibPolicy.load(run)


def test_saving_a_model_is_atomic_and_keeps_the_old_file_when_writing_fails(normalised, tmp_path, monkeypatch):
    import agents.common as common

    dest = tmp_path / "m.zip"
    model, meta = load_model(normalised), read_metadata(normalised)
    save_model(model, dest, meta)
    before = dest.read_bytes()

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(common.os, "fsync", full_disk)
    with pytest.raises(OSError, match="No space left"):
        save_model(model, dest, meta)
    assert dest.read_bytes() == before, "a failed save touched the model"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.zip"], "a failed save left a temporary file"
