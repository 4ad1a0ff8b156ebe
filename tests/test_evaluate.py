"""The evaluation harness: every policy on the same seeds, honest intervals, clear errors."""

import json

import numpy as np
import pytest

from agents.evaluate import bootstrap_ci, evaluate, iqm_ci, summarise, EpisodeResult, METRICS


def test_a_two_episode_evaluation_runs_and_writes_its_files(tmp_path):
    summary = evaluate("hale_env/StarNav-v0", "day-cruise", ["fixed", "greedy", "random:seed=1"], episodes=2,
                       seed=123, overrides={"episode_s": 600.0}, progress=False, out_dir=tmp_path)
    data = json.loads((tmp_path / "evaluation.json").read_text())
    assert set(data["policies"]) == {"fixed", "greedy", "random"}
    for name, entry in data["policies"].items():
        for key in ("mean_position_error_m", "final_position_error_m", "attitude_rmse_arcsec", "return", "cost"):
            assert np.isfinite(entry[key]), (name, key)
        assert entry["seeds"] == [123, 124], "every policy must fly the same seeds"
    assert "paired_vs_fixed" in data["policies"]["greedy"]
    rows = (tmp_path / "evaluation.csv").read_text().splitlines()
    assert len(rows) == 1 + 3 * 2
    assert (tmp_path / "evaluation_time.png").stat().st_size > 5000
    assert (tmp_path / "evaluation_box.png").stat().st_size > 5000
    assert (tmp_path / "evaluation_profile.png").stat().st_size > 5000
    assert summary["policies"]["fixed"]["episodes"] == 2
    for entry in data["policies"].values():
        assert {"cost_route", "within_corridor", "power_sensor_h"} <= set(entry)
        assert entry["within_corridor"] in (0.0, 0.5, 1.0)  # the share of 2 episodes kept inside
        lo, hi = entry["iqm"]["mean_position_error_m"]["ci95"]
        assert lo <= entry["iqm"]["mean_position_error_m"]["value"] <= hi


def test_the_bootstrap_interval_covers_the_mean_and_shrinks_with_more_data():
    rng = np.random.default_rng(0)
    small = rng.normal(5.0, 1.0, 10)
    large = rng.normal(5.0, 1.0, 1000)
    lo_s, hi_s = bootstrap_ci(small, np.random.default_rng(1))
    lo_l, hi_l = bootstrap_ci(large, np.random.default_rng(1))
    assert lo_s < small.mean() < hi_s and lo_l < large.mean() < hi_l
    assert (hi_l - lo_l) < 0.3 * (hi_s - lo_s)
    # the 95 % interval of a mean of 1000 N(0, 1) draws is about +-1.96 / sqrt(1000)
    assert (hi_l - lo_l) == pytest.approx(2 * 1.96 / np.sqrt(1000), rel=0.15)


def test_the_interquartile_mean_is_the_mean_of_the_middle_half_and_ignores_outliers():
    """IQM of 1..8 is the mean of 3..6; a wild episode moves the mean, not the IQM."""
    v = np.arange(1.0, 9.0)
    iqm, lo, hi = iqm_ci(v, np.random.default_rng(0))
    assert iqm == pytest.approx(4.5) and lo < iqm < hi
    wild = v.copy()
    wild[-1] = 1e6
    assert iqm_ci(wild, np.random.default_rng(0))[0] == pytest.approx(4.5)
    # on normal draws the IQM estimates the centre, and its interval covers it
    x = np.random.default_rng(3).normal(7.0, 1.0, 400)
    iqm, lo, hi = iqm_ci(x, np.random.default_rng(1))
    assert lo < 7.0 < hi and (hi - lo) < 0.4


def test_paired_differences_are_taken_seed_by_seed():
    def ep(policy, seed, err):
        m = {k: 0.0 for k in METRICS}
        m.update(mean_position_error_m=err, terminated=False, steps=1)
        return EpisodeResult(policy, seed, m, np.zeros(1), np.zeros(1))

    # a policy 10 m better on every seed, against a reference whose seeds vary by kilometres
    ref = [ep("fixed", s, 1000.0 * (s + 1)) for s in range(20)]
    better = [ep("greedy", s, 1000.0 * (s + 1) - 10.0) for s in range(20)]
    out = summarise(ref + better)
    p = out["policies"]["greedy"]["paired_vs_fixed"]["mean_position_error_m"]
    assert p["mean"] == pytest.approx(-10.0) and p["excludes_zero"]
    assert p["ci95"][0] == pytest.approx(-10.0) and p["ci95"][1] == pytest.approx(-10.0)


@pytest.mark.parametrize("spec, error", [("oracle", ValueError), ("ppo=/no/such/model.zip", FileNotFoundError)])
def test_a_bad_policy_is_a_clear_error(spec, error, tmp_path):
    with pytest.raises(error):
        evaluate("hale_env/StarNav-v0", "day-cruise", [spec], episodes=1, progress=False, out_dir=tmp_path,
                 overrides={"episode_s": 120.0})


@pytest.mark.parametrize("env_id", ["hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"])
def test_the_committed_models_fit_their_environments_and_fly_them_within_the_masks(env_id):
    """Each shipped model (the README's tables) loads on its id / day-cruise as it is now (an
    observation or action space that moved, or a scenario that changed, since the training is a
    load error), records the command that made it, and flies within the masks."""
    from pathlib import Path

    import gymnasium

    from agents.sb3 import SB3Policy

    name = env_id.split("/")[1]
    model = Path(__file__).resolve().parents[1] / "agents" / "models" / f"maskable-ppo_{name}_day-cruise.zip"
    meta = json.loads(model.with_suffix(".json").read_text())
    assert meta["env_id"] == env_id and meta["scenario"] == "day-cruise"
    assert meta["total_timesteps"] == int(meta["command"].split("--timesteps ")[1].split()[0])
    assert meta["command"].startswith(f"hale-env train --algo maskable-ppo --env {env_id} --scenario day-cruise")
    env = gymnasium.make(env_id, scenario="day-cruise", episode_s=600.0)
    policy = SB3Policy.load(model, env)
    obs, _ = env.reset(seed=100000)
    done = False
    while not done:
        mask = env.unwrapped.action_masks()
        action, _ = policy.predict(obs, deterministic=True, action_masks=mask)
        chosen = np.zeros_like(mask)
        if np.ndim(action) == 0:
            chosen[int(action)] = True
        else:
            chosen[int(action[0])] = chosen[len(env.unwrapped.sensor_sets) + int(action[1])] = True
        assert np.all(mask[chosen]), f"the model chose the masked action {action} (mask {mask})"
        obs, reward, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    assert np.isfinite(reward)


def test_the_paired_reference_may_be_any_evaluated_policy_and_must_be_one(tmp_path):
    summary = evaluate("hale_env/StarNav-v0", "day-cruise", ["fixed", "greedy"], episodes=1, seed=5,
                       overrides={"episode_s": 120.0}, progress=False, out_dir=tmp_path, make_plots=False,
                       reference="greedy")
    assert summary["reference"] == "greedy" and "paired_vs_greedy" in summary["policies"]["fixed"]
    with pytest.raises(ValueError, match="reference policy 'info-greedy' is not among"):
        evaluate("hale_env/StarNav-v0", "day-cruise", ["fixed"], episodes=1, progress=False, out_dir=tmp_path,
                 overrides={"episode_s": 120.0}, reference="info-greedy")
