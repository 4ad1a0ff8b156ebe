"""One episode of a policy and what the evaluation records of it.

Per episode (:data:`METRICS`): the mean and the final horizontal position error (m), the attitude
RMSE (arcsec), the return, the cost (the sum of the scenario's named costs,
``reward.cost_terms``), the route's cost (intervals spent outside the corridor), whether the
episode stayed inside the corridor throughout (1 or 0; its mean is the share of episodes that
kept the constraint), the sensor-hours run and the stars seen per update; besides them, whether
the episode ended by termination and its number of decisions. :class:`EpisodeRecorder` builds
them from the steps' rewards and infos, so that an episode flown alone (:func:`run_episode`) and
one flown as a row of a vector environment (:func:`agents.evaluation.harness.rollout`) are
recorded alike. Each record also carries the wall time its policy took to decide
(``decision_s``, the sum over the episode's calls of ``policy.predict``; a vector environment's
call, deciding for every live row at once, shared equally between them), of which the
evaluation reports the mean per decision.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

METRICS = ("mean_position_error_m", "final_position_error_m", "attitude_rmse_arcsec", "return", "cost", "cost_route",
           "within_corridor", "power_sensor_h", "stars")
# the keys of a step's info the metrics are made of
STEP_INFO = ("time_s", "horizontal_error_m", "mean_horizontal_error_m", "attitude_rms_arcsec", "cost", "cost_route",
             "cost_power", "stars_per_sensor")


@dataclass
class EpisodeResult:
    """One policy's episode from one seed: its :data:`METRICS` (and ``terminated``, ``steps``),
    the decisions' times (h), the horizontal position error at each (m) and the wall time the
    policy took over its decisions (s; None when not measured)."""

    policy: str
    seed: int
    metrics: dict
    t_h: np.ndarray
    error_m: np.ndarray
    decision_s: float | None = None


class EpisodeRecorder:
    """The steps of one episode (:meth:`step`) and its metrics (:meth:`result`)."""

    def __init__(self):
        self.t: list[float] = []
        self.err: list[float] = []
        self.mean_err: list[float] = []
        self.att: list[float] = []
        self.rew: list[float] = []
        self.cost: list[float] = []
        self.route: list[float] = []
        self.power: list[float] = []
        self.stars: list[float] = []
        self.decision_s = 0.0

    def step(self, reward: float, info: Mapping[str, Any]) -> None:
        """One decision's reward and info (the keys :data:`STEP_INFO`)."""
        self.t.append(info["time_s"] / 3600.0)
        self.err.append(info["horizontal_error_m"])
        self.mean_err.append(info["mean_horizontal_error_m"])
        self.att.append(info["attitude_rms_arcsec"])
        self.rew.append(reward)
        self.cost.append(info["cost"])
        self.route.append(info["cost_route"])
        self.power.append(info["cost_power"])
        self.stars.append(float(np.sum(info["stars_per_sensor"])))

    def result(self, terminated: bool) -> tuple[dict, np.ndarray, np.ndarray]:
        """(metrics, decision times in h, horizontal errors in m) of the episode recorded."""
        if not self.t:
            raise ValueError("an episode of no steps has no metrics")
        metrics = {
            "mean_position_error_m": float(np.mean(self.mean_err)),
            "final_position_error_m": float(self.err[-1]),
            "attitude_rmse_arcsec": float(np.sqrt(np.mean(np.square(self.att)))),
            "return": float(np.sum(self.rew)),
            "cost": float(np.sum(self.cost)),
            "cost_route": float(np.sum(self.route)),
            "within_corridor": float(np.sum(self.route) == 0.0),
            "power_sensor_h": float(np.sum(self.power)) / 3600.0,
            "stars": float(np.mean(self.stars)),
            "terminated": bool(terminated),
            "steps": len(self.t),
        }
        return metrics, np.asarray(self.t), np.asarray(self.err)


def run_episode(env, policy, seed: int, timing: list | None = None) -> tuple[dict, np.ndarray, np.ndarray]:
    """One episode of ``policy`` from ``env.reset(seed=seed)``: (metrics, decision times in h,
    horizontal errors in m). A policy with ``reset_episode`` (the random one) is reset to this
    seed first, so an episode depends on its seed alone. ``timing``: a list given gets the wall
    time (s) of the episode's calls of ``policy.predict`` appended."""
    if hasattr(policy, "reset_episode"):
        policy.reset_episode(seed)
    obs, _ = env.reset(seed=seed)
    state, start = None, True
    record = EpisodeRecorder()
    done = False
    while not done:
        mask = env.unwrapped.action_masks()
        t0 = time.perf_counter()
        action, state = policy.predict(obs, state=state, episode_start=start, deterministic=True, action_masks=mask)
        record.decision_s += time.perf_counter() - t0
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        record.step(reward, info)
    if timing is not None:
        timing.append(record.decision_s)
    return record.result(terminated)


__all__ = ["METRICS", "STEP_INFO", "EpisodeRecorder", "EpisodeResult", "run_episode"]
