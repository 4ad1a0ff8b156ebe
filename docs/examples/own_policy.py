"""A policy of your own, evaluated beside the fixed schedule and greedy on the same seeds."""

import numpy as np

from agents.evaluation import evaluate
from hale_env.envs.star_nav import OBSERVATION_LAYOUT

SUN = [k for k, (name, *_) in enumerate(OBSERVATION_LAYOUT) if name.endswith("_sun_angle")]


class AwayFromTheSun:
    """Run the allowed sensor set farthest from the sun."""

    def __init__(self, env):
        self.sets = env.unwrapped.sensor_sets

    def predict(self, obs, state=None, episode_start=None, deterministic=True, action_masks=None):
        score = [sum(obs[SUN[j]] for j in range(3) if s[j]) if ok else -1 for s, ok in zip(self.sets, action_masks)]
        return int(np.argmax(score)), state


# Two 20-minute episodes to show the call; the held-out evaluation is episodes=30 of the full 4 h
# (drop `overrides`), and writes results/evaluation.{json,csv} and the plots.
result = evaluate("hale_env/StarNav-v0", "day-cruise", ["fixed", "greedy", ("away", AwayFromTheSun)], episodes=2,
                  overrides={"episode_s": 1200.0}, progress=False, make_plots=False, out_dir="results")
for name, stats in result["policies"].items():
    print(f"{name}: mean position error {stats['mean_position_error_m']:.1f} m")
