"""Gymnasium's and Stable-Baselines3's environment checkers on each StarNav id, warnings as errors."""

import warnings

import gymnasium
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import hale_env  # noqa: F401

for env_id in ("hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gymnasium.make(env_id, scenario="day-cruise", episode_s=600.0)
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=True)
    print(env_id, "passes both checkers")
