"""The evaluation harness: every policy on the same seeds, honest intervals, clear errors."""

import json

import numpy as np
import pytest

from agents.evaluation import METRICS, EpisodeResult, bootstrap_ci, evaluate, iqm_ci, summarise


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


def ep(policy, seed, err):
    """An episode of ``policy`` on ``seed`` whose mean position error is ``err`` (every other metric 0)."""
    m = {k: 0.0 for k in METRICS}
    m.update(mean_position_error_m=err, terminated=False, steps=1)
    return EpisodeResult(policy, seed, m, np.zeros(1), np.zeros(1))


def test_paired_differences_are_taken_seed_by_seed():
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
    """Each shipped model (the tables of docs/results/) loads on its id / day-cruise as it is now (an
    observation or action space that moved, or a scenario that changed, since the training is a
    load error), records the command that made it, and flies within the masks."""
    from pathlib import Path

    import gymnasium

    from agents.sb3 import SB3Policy, read_metadata, resolve_model_path

    name = env_id.split("/")[1]
    model = Path(__file__).resolve().parents[1] / "agents" / "models" / f"maskable-ppo_{name}_day-cruise.zip"
    assert resolve_model_path(f"builtin:{name}") == resolve_model_path(f"builtin:{env_id}") == model
    meta = read_metadata(model)  # the model file's own record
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
        evaluate("hale_env/StarNav-v0", "day-cruise", ["fixed"], episodes=1, progress=False, out_dir=tmp_path / "b",
                 overrides={"episode_s": 120.0}, reference="info-greedy")


# --- the public core: rollout and paired_comparison --------------------------------------------------

SHORT = {"episode_s": 600.0}  # 10 decisions an episode


class FromTheObservation:
    """A policy for one environment or a batch: per row, the allowed action the observation picks
    (its sum, in thousandths, modulo the allowed count), so that its actions vary and depend on
    what it is given alone."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True, action_masks=None):
        obs, masks = np.atleast_2d(obs), np.atleast_2d(np.asarray(action_masks, dtype=bool))
        pick = [int(np.flatnonzero(m)[int(abs(o.sum()) * 1000) % m.sum()]) for o, m in zip(obs, masks)]
        return (pick[0] if np.ndim(action_masks) == 1 else np.array(pick)), state


def test_a_rollout_is_the_harness_episodes_and_writes_nothing(tmp_path, monkeypatch):
    import gymnasium

    from agents.evaluation import rollout, run_episode
    from agents.policies import make_policy

    monkeypatch.chdir(tmp_path)
    env = gymnasium.make("hale_env/StarNav-v0", scenario="day-cruise", **SHORT)
    policy = make_policy("random:seed=4", env)
    records = rollout(policy, env, [12, 10, 11], name="random")
    assert [(r.policy, r.seed) for r in records] == [("random", 12), ("random", 10), ("random", 11)]
    for r in records:  # each seed's episode, whatever was flown before it
        metrics, t, err = run_episode(env, policy, r.seed)
        assert r.metrics == metrics and np.array_equal(r.t_h, t) and np.array_equal(r.error_m, err)
        assert r.metrics["steps"] == 10
    assert not list(tmp_path.iterdir()), "a rollout wrote files"
    with pytest.raises(ValueError, match="twice"):
        rollout(policy, env, [1, 2, 1])
    with pytest.raises(ValueError, match="whole numbers"):
        rollout(policy, env, [1.5])


def test_a_vector_rollout_gives_each_seed_the_single_environments_episode():
    """Three seeds on a vector env of two (the last batch padded) are the three single episodes."""
    import gymnasium

    from agents.evaluation import rollout

    single = gymnasium.make("hale_env/StarNavManoeuvre-v0", scenario="day-cruise", **SHORT)
    vector = gymnasium.make_vec("hale_env/StarNavManoeuvre-v0", num_envs=2, vectorization_mode="sync",
                                scenario="day-cruise", **SHORT)
    seeds = [7, 3, 5]
    alone = rollout(FromTheObservation(), single, seeds, name="p")
    batched = rollout(FromTheObservation(), vector, seeds, name="p")
    assert [r.seed for r in batched] == seeds
    for a, b in zip(alone, batched):
        assert a.metrics == b.metrics and np.array_equal(a.t_h, b.t_h) and np.array_equal(a.error_m, b.error_m)
    assert len({r.metrics["mean_position_error_m"] for r in alone}) == 3, "the seeds must fly different episodes"
    # the native vector environment too (its infos carry every metric's source, stars_per_sensor among them)
    native = gymnasium.make_vec("hale_env/StarNavManoeuvre-v0", num_envs=2, vectorization_mode="vector_entry_point",
                                scenario="day-cruise", **SHORT)
    for a, b in zip(alone, rollout(FromTheObservation(), native, seeds, name="p")):
        assert a.metrics == b.metrics and np.array_equal(a.t_h, b.t_h) and np.array_equal(a.error_m, b.error_m)
    native.info_keys = tuple(k for k in native.info_keys if k != "stars_per_sensor")
    with pytest.raises(ValueError, match="step infos hold no stars_per_sensor"):  # a metric's source missing
        rollout(FromTheObservation(), native, [1, 2])


def test_a_paired_comparison_is_the_seed_by_seed_difference_and_refuses_unpaired_episodes():
    from agents.evaluation import paired_comparison

    ref = [ep("fixed", s, 1000.0 * (s + 1)) for s in range(20)]
    rng = np.random.default_rng(5)
    noisy = [ep("greedy", s, 1000.0 * (s + 1) + d) for s, d in zip(range(19, -1, -1), rng.normal(-30, 5, 20)[::-1])]
    p = paired_comparison(noisy, ref, "mean_position_error_m", rng=1)
    d = np.array([r.metrics["mean_position_error_m"] for r in sorted(noisy, key=lambda r: r.seed)]) - \
        np.array([r.metrics["mean_position_error_m"] for r in ref])
    assert p["mean"] == pytest.approx(d.mean(), abs=1e-9) and p["excludes_zero"]
    assert p["ci95"][0] < d.mean() < p["ci95"][1]
    assert paired_comparison(noisy, ref, "mean_position_error_m", rng=1) == p, "the same seed, the same interval"
    # the summary's paired block is this comparison, drawn from the summary's own generator
    block = summarise(ref + noisy)["policies"]["greedy"]["paired_vs_fixed"]["mean_position_error_m"]
    assert block["mean"] == p["mean"]
    with pytest.raises(ValueError, match=r"only in results \[\], only in the reference \[19\]"):
        paired_comparison(noisy[1:], ref)
    with pytest.raises(ValueError, match="seed 3 twice"):
        paired_comparison(noisy + [ep("greedy", 3, 0.0)], ref)
    with pytest.raises(ValueError, match="unknown metric 'error'"):
        paired_comparison(noisy, ref, "error")
