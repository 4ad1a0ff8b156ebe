"""Make each StarNav id on a scenario and fly one short episode with allowed random actions."""

import gymnasium
import numpy as np

import hale_env  # noqa: F401  registers the ids (also: gymnasium.make("hale_env:hale_env/StarNav-v0"))
from hale_env.envs.actions import sample_allowed

rng = np.random.default_rng(0)
for env_id in ("hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"):
    # a 10-minute episode (10 decisions of 60 s); day-cruise's own is 4 h (240 decisions)
    env = gymnasium.make(env_id, scenario="day-cruise", episode_s=600.0)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    steps = 0
    while True:
        mask = env.unwrapped.action_masks()  # one flat mask (sb3-contrib's layout), for Discrete and MultiDiscrete
        obs, reward, terminated, truncated, info = env.step(sample_allowed(env.action_space, mask, rng))
        steps += 1
        if terminated or truncated:
            break
    print(f"{env_id}: {steps} steps, error {info['horizontal_error_m']:.1f} m, cost {info['cost']:.3f}")
