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

``horizon=K`` (``info-greedy:horizon=5``) makes it a planner over the same model: a candidate's
score is the sum of the predicted costs of K intervals, the candidate's own and then K - 1 of a
default continuation (hold the route, the sensors by the environment's rule: the two with the
faintest predicted limiting magnitude outside the exclusion zones), still flown from the saved
state and still scored by the filter's sigmas alone. It sees what a manoeuvre's learned bias is
worth a few minutes on, which the one-interval score does not (a turn costs attitude and
position uncertainty while it lasts and pays after it), and nothing of the truth's errors or the
future's noise: a policy the aircraft could fly, at K times the one-step cost. K = 1 is the
one-step manager, bit for bit. ``continuation=greedy`` continues with the greedy sky policy's
choices instead (the continuation of the lookahead bound, :mod:`agents.policies.lookahead`, so
that the two differ only in what they know).

Candidates: ``StarNav-v0`` every allowed sensor set; ``StarNavManoeuvre-v0`` every allowed
manoeuvre inside the corridor (the sensors by the environment's rule); ``StarNavJoint-v0`` every
allowed set holding the route, then every allowed manoeuvre with the set that scored best (a
coordinate search: 11 candidates per decision instead of 36). Costs ``horizon`` intervals' flight
per candidate per decision.

Its weights: ``attitude_weight`` (default the reward's) in place of the reward's attitude weight,
the position weight the reward's (a scale common to both changes no choice, so one of them is
enough to tune); ``corridor_sigmas`` the corridor rule's margin (3 sigmas). Tunable
(:mod:`agents.policies.params`): ``horizon`` (1-4), ``attitude_weight`` and, where it picks the
manoeuvre, ``corridor_sigmas``.
"""

from __future__ import annotations

import numpy as np

from hale_env.envs.actions import HOLD_ROUTE

from .base import CORRIDOR_SIGMAS, Policy, corridor_allowed
from .heuristic import GreedySkyPolicy, _finite_at_least
from .params import Param

CONTINUATIONS = ("hold", "greedy")


class InfoGreedyPolicy(Policy):
    """``predict`` like every hale-env policy; see the module docstring."""

    tunable = (Param("horizon", 1, 4, integer=True, doc="intervals each candidate is flown ahead"),
               Param("attitude_weight", 1e-4, 1.0, log=True, doc="cost per arcsecond of the attitude sigma "
                     "(the position's: the reward's weight per km)"),
               Param("corridor_sigmas", 0.0, 6.0, doc="the corridor shrunk by this many position sigmas"))

    @classmethod
    def tunable_for(cls, env):
        return cls.tunable if env.unwrapped.action_family != "sensors" else cls.tunable[:2]

    def __init__(self, env, horizon: int = 1, continuation: str = "hold", attitude_weight: float | None = None,
                 corridor_sigmas: float = CORRIDOR_SIGMAS):
        super().__init__(env)
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"info-greedy: horizon must be an integer >= 1 (intervals per candidate), got {horizon!r}")
        if continuation not in CONTINUATIONS:
            raise ValueError(f"info-greedy: continuation must be one of {', '.join(CONTINUATIONS)}, got {continuation!r}")
        self.horizon = int(horizon)
        self.continuation_rule = continuation
        self._greedy = GreedySkyPolicy(env) if continuation == "greedy" else None
        w = self.unwrapped.scenario.reward
        self.position_weight = float(w.position_weight)
        self.attitude_weight = (float(w.attitude_weight) if attitude_weight is None
                                else _finite_at_least("info-greedy: attitude_weight", attitude_weight))
        self.corridor_sigmas = _finite_at_least("info-greedy: corridor_sigmas", corridor_sigmas)
        self._saved = None

    # --- the prediction ----------------------------------------------------------------------------

    def interval_cost(self, out) -> float:
        """The predicted cost of the interval ``out`` (a core step's result) just flew: the
        reward's terms with the filter's sigmas in place of the true errors."""
        rec = out["records"][0, :out["written"][0]]
        sigma_h = np.hypot(rec["sigma_position_m"][:, 0], rec["sigma_position_m"][:, 1])
        sigma_att = np.sqrt(np.mean(np.sum(rec["sigma_attitude_arcsec"] ** 2, axis=1)))
        return float(self.position_weight * np.mean(sigma_h) / 1000.0 + self.attitude_weight * sigma_att)

    def continuation(self):
        """The default action of the planner's later intervals, now: hold the route, the sensors
        by the environment's rule; or (``continuation="greedy"``) the greedy sky policy's choice,
        the bound's continuation."""
        u = self.unwrapped
        if self._greedy is not None:
            return self._greedy.predict(None, action_masks=u.action_masks())[0]
        if self.family == "manoeuvre":  # the environment applies its sensor rule itself
            return HOLD_ROUTE
        return self._family_action(u.core.rule_set(0), HOLD_ROUTE)

    def score(self, action) -> float:
        """The predicted cost of ``action`` over the next ``horizon`` intervals (see the module
        docstring), flown from the saved state; the environment is left in the copy's state."""
        u = self.unwrapped
        u.set_state(self._saved)
        one = np.ones(1, dtype=bool)
        out = u.core.step([action], one)  # the flight alone: no observation, no info
        total = self.interval_cost(out)
        for _ in range(self.horizon - 1):
            if out["terminated"][0] or out["truncated"][0]:
                break
            out = u.core.step([self.continuation()], one)
            total += self.interval_cost(out)
        return total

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
                mans = np.flatnonzero(corridor_allowed(self.env, parts[0], self.corridor_sigmas))
                action = int(mans[self._best([int(m) for m in mans])[0]])
            else:
                sets, mans = np.flatnonzero(parts[0]), np.flatnonzero(corridor_allowed(self.env, parts[1], self.corridor_sigmas))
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
