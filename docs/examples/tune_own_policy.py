"""A rule of thumb of your own, its two numbers tuned on paired flights (hale-env tune's Python side)."""

import numpy as np

from agents.policies import Policy
from agents.policies.params import Param
from agents.tuning import tune


class SunShy(Policy):
    """Run the allowed sensor set with the most predicted stars, each sensor nearer the sun than
    ``sun_deg`` counting ``penalty`` stars less."""

    # what a tuner may fit: a keyword of __init__ each, with its range
    tunable = (Param("penalty", 0.0, 5.0, doc="stars a sensor near the sun costs"),
               Param("sun_deg", 20.0, 90.0, doc="within this angle of the sun a sensor is near it"))

    def __init__(self, env, penalty=1.0, sun_deg=45.0):
        super().__init__(env)
        self.penalty, self.sun_deg = float(penalty), float(sun_deg)

    def choose_sensor_set(self, allowed):
        u = self.unwrapped  # the aircraft's own view: its estimate and its sky model, never the truth
        near = np.degrees(u.predicted_sky()[:, 0]) < self.sun_deg
        per_set = np.array(self.sensor_sets, dtype=float) @ (u.predicted_stars() - self.penalty * near)
        return int(max(np.flatnonzero(allowed), key=lambda k: (per_set[k], -k)))


# Four trials on four 20-minute flights to show the call (a study worth the name: trials=40,
# seeds=(0, 16) of the full 4 h, drop `overrides`). Every trial flies the same seeds, all four in
# one vector call; its value is its mean return gain over the defaults seed by seed. The study is in
# results/tune/study.db: run this again and it goes on from where it stopped.
result = tune("hale_env/StarNav-v0", "day-cruise", SunShy, trials=4, seeds=(0, 4), held_out=4, sampler="tpe",
              overrides={"episode_s": 1200.0}, out="results/tune", progress=False)
print("best:", result["best"]["params"], "held-out return gain:", result["held_out"]["difference"]["return"])
