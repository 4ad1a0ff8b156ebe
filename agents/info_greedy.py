"""The information-driven sensor manager: the classic one-step rule of Stone Soup's sensor managers
(choose the action whose predicted posterior covariance is smallest), on the aircraft's own filter.

At each decision :class:`InfoGreedyPolicy` saves the environment's state and, for every candidate
action, flies the next interval from it and reads what the navigator's own Kalman filter carries
through it: its covariance P, propagated by its own F and Q and updated by the star measurements
of the running sensors (their H from the estimated attitude and position and the stars in the
fields). It scores each candidate in the reward's terms,

    position_weight * mean over the interval of sqrt(sigma_N^2 + sigma_E^2) / 1 km
    + attitude_weight * sqrt(mean over the interval of sigma_Phi_x^2 + sigma_Phi_y^2 + sigma_Phi_z^2) / 1"

(the reward's mean horizontal error and RMS attitude error, with the filter's sigmas in place
of the true errors it cannot know), plus the scenario's weights times the route cost the
corridor rule predicts (none: the manoeuvres that would leave the corridor are not tried, as
:func:`agents.policies.corridor_allowed` says), and flies the lowest (the lowest index among
equals). The state is put back, so the environment continues as if nothing had been tried.

Why the flown interval is the aircraft's own prediction: the Kalman recursion of P depends on
the estimate (through F and H) and on which stars the sensors see, not on the measured values.
What the copy's truth adds is, to second order, nothing: the stars a sensor sees are those its
own sky model predicts (the same catalogue, sky background and exclusion zones, at an attitude
arcseconds away), and the noise of the future enters P only through the estimate's small
corrections. ``tests/test_info_greedy.py`` checks it: the scores with the future's random
streams replaced by others differ by less than 1e-3 relative.

Candidates: ``StarNav-v0`` every allowed sensor set; ``StarNavManoeuvre-v0`` every allowed
manoeuvre inside the corridor (the sensors by the environment's rule); ``StarNavJoint-v0`` every
allowed set holding the route, then every allowed manoeuvre with the set that scored best (a
coordinate search: 11 intervals per decision instead of 36). Costs one interval's flight per
candidate per decision.
"""

from __future__ import annotations

import numpy as np

from hale_env.envs.actions import HOLD_ROUTE

from .policies import Policy, corridor_allowed


class InfoGreedyPolicy(Policy):
    """``predict`` like every hale-env policy; see the module docstring."""

    def __init__(self, env):
        super().__init__(env)
        w = self.unwrapped.scenario.reward
        self.position_weight, self.attitude_weight = float(w.position_weight), float(w.attitude_weight)
        self._saved = None

    # --- the prediction ----------------------------------------------------------------------------

    def score(self, action) -> float:
        """The predicted cost of ``action`` over the next interval (see the module docstring),
        flown from the saved state; the environment is left in the copy's state."""
        u = self.unwrapped
        u.set_state(self._saved)
        out = u.core.step([action], np.ones(1, dtype=bool))  # the flight alone: no observation, no info
        rec = out["records"][0, :out["written"][0]]
        sigma_h = np.hypot(rec["sigma_position_m"][:, 0], rec["sigma_position_m"][:, 1])
        sigma_att = np.sqrt(np.mean(np.sum(rec["sigma_attitude_arcsec"] ** 2, axis=1)))
        return float(self.position_weight * np.mean(sigma_h) / 1000.0 + self.attitude_weight * sigma_att)

    def _best(self, actions) -> tuple[int, float]:
        scores = [self.score(a) for a in actions]
        k = int(np.argmin(scores))
        return k, scores[k]

    def _family_action(self, s, m):
        family = self.unwrapped.action_family
        if family == "sensors":
            return int(s)
        if family == "manoeuvre":
            return int(m)
        return np.array([s, m], dtype=np.int64)

    # --- the choices -------------------------------------------------------------------------------

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True, action_masks=None):
        u = self.unwrapped
        batched = self._is_batched(observation)
        self._track_episode(episode_start)
        parts = self._split_masks(action_masks)
        self._saved = u.get_state()
        try:
            if self.family == "sensors":
                sets = np.flatnonzero(parts[0])
                action = int(sets[self._best([int(s) for s in sets])[0]])
            elif self.family == "manoeuvre":
                mans = np.flatnonzero(corridor_allowed(self.env, parts[0]))
                action = int(mans[self._best([int(m) for m in mans])[0]])
            else:
                sets, mans = np.flatnonzero(parts[0]), np.flatnonzero(corridor_allowed(self.env, parts[1]))
                hold = HOLD_ROUTE if HOLD_ROUTE in mans else int(mans[0])
                s = int(sets[self._best([self._family_action(s, hold) for s in sets])[0]])
                m = int(mans[self._best([self._family_action(s, m) for m in mans])[0]])
                action = self._family_action(s, m)
        finally:
            u.set_state(self._saved)
            self._saved = None
        if batched:
            action = np.asarray(action, dtype=np.int64)[None, ...]
        return action, state


__all__ = ["InfoGreedyPolicy"]
