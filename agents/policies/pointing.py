"""Hand-written policies of the pointing task (``hale_env/StarTrack-v0``): the classic
astro-inertial schedule, the myopic rule of sensor tasking, and a planner on the filter's own
covariance. Each reads the aircraft's own view (the candidates of :mod:`hale_env.envs.pointing`,
the filter's P and its last transition), never the truth, and answers ``predict`` as every
hale-env policy does.

* :class:`TrackFixedPolicy` (``fixed``): two bright stars some 90 deg apart in azimuth, dwelt on
  in turn for ``dwell`` decisions each (60 s by default), each replaced when it leaves view: the
  brightest candidate whose local azimuth lies 60-120 deg from its partner's (the brightest of all
  when none does).
* :class:`TrackGreedyPolicy` (``greedy``): per candidate, the filter's covariance carried through
  its slew, settle and exposure (no measurement) and one dwell of ``decision_interval_s`` on it
  (its measurements), and the candidate of most predicted information per second: (J(P now) -
  J(P after)) / (slew + settle + exposure + dwell), J the reward's terms of the filter's sigmas
  (:func:`hale_env.envs.pointing.update_cost`); keep is scored the same over one dwell. The myopic
  rule of sensor tasking, with the slew's cost in it. Its parameters: ``attitude_weight`` (J's
  weight per arcsecond; default the reward's, the position's weight the reward's: one common
  scale changes no choice), ``dwell`` (the dwell counted, in decisions; 1) and ``keep_margin``
  (a slew must promise this fraction more than keeping; 0), all tunable.
* :class:`TrackPlannerPolicy` (``planner``): beam search over sequences of ``depth`` decisions
  (keep, or slew to one of the candidates, between candidates by their pairwise slews), each
  sequence scored by the sum over its decisions of the mean predicted cost of their updates, the
  covariance carried exactly in the filter's model (:func:`hale_env.envs.pointing.predict_schedule`:
  it does not depend on the values measured), a star measured only while it is predicted in view.
  Beam search rather than Monte Carlo tree search: the model is deterministic (no chance nodes to
  sample), so the tree's value needs no rollouts, and a beam bounds the time of a decision by
  ``beam x (K + 1) x depth`` predicted intervals, which sets the 50 ms budget directly. Tunable:
  ``depth`` (1-6), ``beam`` (1-6) and ``attitude_weight``.
"""

from __future__ import annotations

import math

import numpy as np

from hale_env.envs.pointing import (C_E, C_INTEG, C_LEAVE, C_MAG, C_SIGMA, C_SLEW, C_STAR, T_DETECTED, T_INTEG,
                                    T_LEAVE, T_LEFT, T_PHASE, T_SIGMA, T_STAR, PredictWork, predict_schedule,
                                    slew_table, update_cost)
from hale_env.sim.tracker import PHASE_SLEWING
from hale_env.units import ARCSEC

from .heuristic import _finite_at_least
from .params import Param

_ATTITUDE_WEIGHT = Param("attitude_weight", 1e-4, 1.0, log=True, doc="cost per arcsecond of the attitude sigma "
                         "(the position's: the reward's weight per km)", attr="w_att")


def is_track_env(env) -> bool:
    """True for an environment of the pointing task (``hale_env/StarTrack-v0``)."""
    return hasattr(getattr(env.unwrapped, "core", None), "track_actions")


class TrackPolicy:
    """Base of the pointing policies: one environment, one choice per tracker from its mask."""

    def __init__(self, env):
        if not is_track_env(env):
            raise ValueError(f"{type(self).__name__} is a policy of hale_env/StarTrack-v0; got {env.spec.id if env.spec else env}")
        self.env = env
        self.unwrapped = env.unwrapped
        self.core = self.unwrapped.core
        self.T, self.K = self.core.n_trackers, self.core.K
        self.action_space = env.action_space
        self.dt = float(self.core.scenario.decision_interval_s)
        self.upd = float(self.core.scenario.flight.navigator.update_interval_s)
        self.n_upd = int(round(self.dt / self.upd))
        rw = self.core.scenario.reward
        self.w_pos, self.w_att = float(rw.position_weight), float(rw.attitude_weight)
        self._last_time: float | None = None

    def reset(self) -> None:
        pass

    def choose(self, k: int, mask: np.ndarray) -> int:
        raise NotImplementedError

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True, action_masks=None):
        t = float(self.unwrapped.flight.time)
        if (episode_start is not None and bool(np.any(episode_start))) or self._last_time is None or t < self._last_time:
            self.reset()
        self._last_time = t
        m = np.asarray(self.unwrapped.action_masks() if action_masks is None else action_masks, dtype=bool).reshape(-1)
        if m.size != self.T * (self.K + 1):
            raise ValueError(f"action_masks has {m.size} elements; the pointing task's needs {self.T * (self.K + 1)}")
        masks = m.reshape(self.T, self.K + 1)
        acts = [int(self.choose(k, masks[k])) for k in range(self.T)]
        action = acts[0] if self.T == 1 else np.array(acts, dtype=np.int64)
        batched = np.ndim(observation) == 2
        return (np.asarray([action]) if batched else action), state

    # the aircraft's view
    def view(self, k: int):
        cands, n_cands, curs = self.core.view()
        return cands[0, k], int(n_cands[0, k]), curs[0, k]

    def geometry(self):
        fr = self.unwrapped.onboard.frames(self.unwrapped.flight.row)
        return fr

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.core.scenario.name})"


def _local_azimuth(c) -> float:
    return math.atan2(c[C_E], c[C_E + 1])


class TrackFixedPolicy(TrackPolicy):
    """The classic schedule (module docstring); ``dwell`` decisions on each star of the pair."""

    def __init__(self, env, dwell: int = 6):
        super().__init__(env)
        if isinstance(dwell, bool) or not isinstance(dwell, int) or dwell < 1:
            raise ValueError(f"dwell must be an integer >= 1 (decisions), got {dwell!r}")
        self.dwell = dwell
        self.reset()

    def reset(self) -> None:
        self.pair = [[None, None] for _ in range(self.T)]  # per tracker: the two stars (indices) and
        self.on = [0] * self.T  # which of them it dwells on
        self.count = [0] * self.T

    def _pick(self, cands, n, partner_az):
        best, best_key = None, None
        for j in range(n):
            c = cands[j]
            az = _local_azimuth(c)
            off = 0.0 if partner_az is None else abs((az - partner_az + math.pi) % (2 * math.pi) - math.pi)
            ok = partner_az is None or (math.radians(60) <= off <= math.radians(120))
            key = (not ok, c[C_MAG], j)
            if best_key is None or key < best_key:
                best, best_key = j, key
        return best

    def _azimuth(self, s: int) -> float:
        """The local azimuth (from North toward East) of navigation star s, by the estimate."""
        v = self.geometry().C_i_n @ self.core.batch.navigation_stars.u[s]
        return math.atan2(float(v[0]), float(v[1]))

    def choose(self, k, mask):
        cands, n, cur = self.view(k)
        if cur[T_PHASE] == PHASE_SLEWING or n == 0:
            return 0
        listed = {int(cands[j, C_STAR]): j for j in range(n)}
        pair = self.pair[k]
        here = int(cur[T_STAR])
        lost = here < 0 or cur[T_PHASE] == 3 or cur[T_DETECTED] < 0.5
        self.count[k] += 1
        if not lost and self.count[k] < self.dwell:
            return 0
        if lost:  # the present star is gone: replace it, 90 deg or so from its partner
            slot, ref = self.on[k], pair[1 - self.on[k]]
        else:  # the dwell is over: to the partner, replaced when it is not in view
            slot, ref = 1 - self.on[k], here
        target = pair[slot]
        if target is None or target not in listed or target == here:
            j = self._pick(cands, n, None if ref is None else self._azimuth(ref))
            pair[slot] = int(cands[j, C_STAR])
        else:
            j = listed[target]
        self.on[k] = slot
        self.count[k] = 0
        return j + 1 if mask[j + 1] else 0


class TrackGreedyPolicy(TrackPolicy):
    """The myopic rule of sensor tasking on the filter's own model (module docstring)."""

    tunable = (_ATTITUDE_WEIGHT,
               Param("dwell", 1, 6, integer=True, doc="the dwell on a candidate its score counts, decisions"),
               Param("keep_margin", 0.0, 1.0, doc="the fraction more information per second a slew must "
                     "promise than keeping"))

    def __init__(self, env, attitude_weight: float | None = None, dwell: int = 1, keep_margin: float = 0.0):
        super().__init__(env)
        if attitude_weight is not None:
            self.w_att = _finite_at_least("attitude_weight", attitude_weight)
        if isinstance(dwell, bool) or not isinstance(dwell, (int, np.integer)) or dwell < 1:
            raise ValueError(f"dwell must be an integer >= 1 (decisions), got {dwell!r}")
        self.dwell = int(dwell)
        self.keep_margin = _finite_at_least("keep_margin", keep_margin)
        self._work = None

    def _prepare(self):
        row = self.unwrapped.flight.row
        n = int(row["n_x"])
        if self._work is None or self._work.x.shape[0] != n:
            self._work = PredictWork(n)
        Phi, Qd = self.core.transition(0)
        fr = self.geometry()
        P0 = row["P"][:n * n].reshape(n, n).copy()
        return n, P0, Phi, Qd, fr

    def _run(self, P, Phi, Qd, n, fr, segs, costs):
        """Carry P through the segments (updates, star or -1, variance, every) in place, each
        update's cost into ``costs`` (as long as the schedule at least); returns the updates."""
        w = self._work
        upd = np.array([s[0] for s in segs], dtype=np.int64)
        if costs.shape[0] < int(upd.sum()):  # predict_schedule writes one cost per update, unchecked
            raise ValueError(f"a schedule of {int(upd.sum())} updates needs a cost buffer as long, got "
                             f"{costs.shape[0]}")
        star = np.array([s[1] for s in segs], dtype=np.int64)
        sig2 = np.array([s[2] for s in segs], dtype=np.float64)
        every = np.array([s[3] for s in segs], dtype=np.int64)
        return predict_schedule(P, Phi, Qd, n, fr.C_i_b, fr.C_n_b, fr.lat, fr.h, upd, star, sig2, every,
                                self.core.batch.navigation_stars.u, self.w_pos, self.w_att, w.x, w.work, w.h, w.kwork,
                                w.theta, w.scratch, w.order, w.M, w.Y, w.u_r, w.v, costs)

    def _every(self, integ: float) -> int:
        return max(1, int(math.ceil(integ / self.upd - 1e-9)))

    def choose(self, k, mask):
        cands, n_c, cur = self.view(k)
        if cur[T_PHASE] == PHASE_SLEWING:
            return 0
        n, P0, Phi, Qd, fr = self._prepare()
        J0 = update_cost(P0, n, fr.lat, fr.h, self.w_pos, self.w_att)
        longest = max([float(cur[T_LEFT])] + [float(cands[j, C_SLEW]) for j in range(n_c)])
        n_dwell = self.n_upd * self.dwell
        costs = np.empty(int(math.ceil(longest / self.upd)) + n_dwell + 1)
        # keep
        here = int(cur[T_STAR])
        measuring = here >= 0 and cur[T_PHASE] != 3 and cur[T_DETECTED] > 0.5
        left = float(cur[T_LEFT])
        u_left = int(math.ceil(left / self.upd - 1e-9))
        if measuring:
            segs = [(u_left, -1, 0.0, 1), (n_dwell, here, (cur[T_SIGMA] * ARCSEC) ** 2, self._every(cur[T_INTEG]))]
        else:
            segs = [(n_dwell, -1, 0.0, 1)]
        m = self._run(P0.copy(), Phi, Qd, n, fr, segs, costs)
        keep_score = (J0 - costs[m - 1]) / (m * self.upd)
        best, best_score = 0, keep_score + self.keep_margin * abs(keep_score)
        for j in range(n_c):
            if not mask[j + 1]:
                continue
            c = cands[j]
            u_slew = int(math.ceil(c[C_SLEW] / self.upd - 1e-9))
            segs = [(u_slew, -1, 0.0, 1), (n_dwell, int(c[C_STAR]), (c[C_SIGMA] * ARCSEC) ** 2,
                                           self._every(c[C_INTEG]))]
            m = self._run(P0.copy(), Phi, Qd, n, fr, segs, costs)
            score = (J0 - costs[m - 1]) / (m * self.upd)
            if score > best_score:
                best, best_score = j + 1, score
        return best


class TrackPlannerPolicy(TrackGreedyPolicy):
    """Beam search on the filter's own covariance (module docstring): ``depth`` decisions,
    ``beam`` sequences kept per level."""

    tunable = (Param("depth", 1, 6, integer=True, doc="decisions each sequence looks ahead"),
               Param("beam", 1, 6, integer=True, doc="sequences kept per level"),
               _ATTITUDE_WEIGHT)

    def __init__(self, env, depth: int = 4, beam: int = 3, attitude_weight: float | None = None):
        super().__init__(env, attitude_weight=attitude_weight)
        for name, v in (("depth", depth), ("beam", beam)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        self.depth, self.beam = depth, beam

    def choose(self, k, mask):
        cands, n_c, cur = self.view(k)
        if cur[T_PHASE] == PHASE_SLEWING or n_c == 0:
            return 0
        n, P0, Phi, Qd, fr = self._prepare()
        table = np.empty((n_c, n_c))
        slew_table(self.unwrapped.flight.row, self.core._k_rec[0], self.core.onboard.consts, cands, n_c, table)
        costs = np.empty(self.n_upd)  # a level is n_upd updates (its slew part capped at them)
        here = int(cur[T_STAR])
        here_ok = here >= 0 and cur[T_PHASE] != 3 and cur[T_DETECTED] > 0.5
        # a node: (cost so far, P, pointing j (-1 the present target), slew time left s, first action)
        nodes = [(0.0, P0, -1, float(cur[T_LEFT]), None)]
        star = [int(cands[j, C_STAR]) for j in range(n_c)]
        sig2 = [(cands[j, C_SIGMA] * ARCSEC) ** 2 for j in range(n_c)]
        every = [self._every(cands[j, C_INTEG]) for j in range(n_c)]
        leave = [float(cands[j, C_LEAVE]) for j in range(n_c)]
        first_slew = [float(cands[j, C_SLEW]) for j in range(n_c)]
        for level in range(self.depth):
            t0 = level * self.dt
            children = []
            for cost, P, j, left, first in nodes:
                options = [None] + ([b for b in range(n_c) if b != j] if left <= 0.0 else [])
                if level == 0:
                    options = [None] + [b for b in range(n_c) if mask[b + 1]]
                for b in options:
                    if b is None:  # keep
                        pj, slew = j, left
                    else:
                        pj = b
                        slew = first_slew[b] if j < 0 else table[j, b]
                        if not np.isfinite(slew):
                            continue
                    u_slew = min(int(math.ceil(slew / self.upd - 1e-9)), self.n_upd)
                    if pj < 0:
                        ok = here_ok and t0 < float(cur[T_LEAVE])
                        s_id, s2, ev = here, (cur[T_SIGMA] * ARCSEC) ** 2, self._every(cur[T_INTEG])
                    else:
                        ok = t0 < leave[pj]
                        s_id, s2, ev = star[pj], sig2[pj], every[pj]
                    segs = [(u_slew, -1, 0.0, 1), (self.n_upd - u_slew, s_id if ok else -1, s2, ev)]
                    Pc = P.copy()
                    m = self._run(Pc, Phi, Qd, n, fr, segs, costs)
                    c_new = cost + float(costs[:m].mean())
                    children.append((c_new, Pc, pj, max(slew - self.dt, 0.0),
                                     (0 if b is None else b + 1) if first is None else first))
            children.sort(key=lambda x: (x[0], x[4]))
            nodes = children[:self.beam]
        return int(nodes[0][4])


__all__ = ["TrackPolicy", "TrackFixedPolicy", "TrackGreedyPolicy", "TrackPlannerPolicy", "is_track_env"]
