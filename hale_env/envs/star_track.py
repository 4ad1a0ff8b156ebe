"""The pointing task, ``hale_env/StarTrack-v0``: a gimballed narrow-field star tracker whose next
star is the decision (docs/architecture.md: the environments).

Under it flies the same navigator as under the StarNav ids, with the wide-field sensors off and one
or two trackers (:mod:`hale_env.sim.tracker`, ``flight.trackers``); the aircraft's own view of the
candidate stars and the command of a slew are :mod:`hale_env.envs.pointing`. The single and the
native vector environment are one :class:`StarTrackCore` of 1 or N flights, as for the other ids.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ..config import ConfigError
from ..flight import Flight
from ..scenario import ScenarioConfig
from ..sim.autopilot import G_SIZE
from ..sim.tracker import PHASE_SLEWING
from ..flight.tracking import STAR_NAMES
from .actions import is_integer
from .core import StarNavCore
from .observation import N_OBS, OBSERVATION_LAYOUT, layout_table, observation_bounds
from .pointing import (C_BX, C_E, C_INTEG, C_LEAVE, C_MAG, C_SIGMA, C_SIZE, C_SLEW, C_SNR, C_STAR, LEAVE_HORIZON_S,
                       T_AZ, T_DETECTED, T_EL, T_LEAVE, T_LEFT, T_PHASE, T_SIG_ACROSS, T_SIG_LOS, T_SIZE, T_SNR,
                       T_STAR, command_batch, view_batch, view_serial)
from .star_nav import CoreEnv, make_scenario
from ..units import ARCSEC

PHASES = ("idle", "slewing", "settling", "tracking", "lost")  # the one-hot order (phase code + 1)

_TRACKER = [
    ("phase_idle", 0.0, 1.0, "1 when the tracker has no target yet"),
    ("phase_slewing", 0.0, 1.0, "1 while it slews (only keep is allowed)"),
    ("phase_settling", 0.0, 1.0, "1 while it settles after a slew (nothing is measured)"),
    ("phase_tracking", 0.0, 1.0, "1 while it tracks its target"),
    ("phase_lost", 0.0, 1.0, "1 when its target has left view (field of regard or a zone)"),
    ("time_left", 0.0, 100.0, "slew and settle time left / decision_interval_s"),
    ("sin_gimbal_az", -1.0, 1.0, "sine of the gimbal's azimuth (from forward toward right)"),
    ("cos_gimbal_az", -1.0, 1.0, "cosine of the gimbal's azimuth"),
    ("gimbal_el_rad", -math.pi / 2, math.pi / 2, "the gimbal's elevation above the X-Y plane of the body, rad"),
    ("target_detected", 0.0, 1.0, "1 when it has a target predicted detected"),
    ("target_leave", 0.0, 1.0, "the target's predicted time until it leaves view / 1800 s"),
    ("target_log10_snr", -3.0, 8.0, "log10 of the target's predicted SNR (-3: no target)"),
    ("log10_sigma_los_arcsec", -4.0, 8.0, "log10 of the filter's attitude 1-sigma about the line of sight, arcsec"),
    ("log10_sigma_across_arcsec", -4.0, 8.0, "log10 of the filter's attitude 1-sigma across it (per axis), arcsec"),
]
_CANDIDATE = [
    ("valid", 0.0, 1.0, "1 when the slot holds a candidate (the rule of hale_env.envs.pointing)"),
    ("body_x", -1.0, 1.0, "its unit direction in the body frame: right"),
    ("body_y", -1.0, 1.0, "forward"),
    ("body_z", -1.0, 1.0, "up"),
    ("local_east", -1.0, 1.0, "its unit direction in the local frame: East"),
    ("local_north", -1.0, 1.0, "North"),
    ("local_up", -1.0, 1.0, "up"),
    ("magnitude", -2.0, 6.0, "its Hipparcos magnitude Hp"),
    ("log10_snr", -3.0, 8.0, "log10 of its predicted SNR at the exposure the tracker would take"),
    ("slew_time", 0.0, 100.0, "slew plus settle time from the present pointing / decision_interval_s"),
    ("integration_s", 0.0, 100.0, "its exposure, s"),
    ("sigma_arcsec", 0.0, 1.0e4, "its predicted noise per axis, arcsec"),
    ("leave", 0.0, 1.0, "its predicted time until it leaves view / 1800 s"),
]
N_TRACKER_OBS = len(_TRACKER)
N_CANDIDATE_OBS = len(_CANDIDATE)


def track_layout(n_trackers: int, K: int) -> list[tuple[str, float, float, str]]:
    """The observation's layout element by element: StarNav-v0's, then per tracker its state, then
    per tracker its K candidates."""
    rows = list(OBSERVATION_LAYOUT)
    for k in range(n_trackers):
        rows += [(f"tracker_{k}_{name}", lo, hi, doc) for name, lo, hi, doc in _TRACKER]
    for k in range(n_trackers):
        for j in range(K):
            rows += [(f"tracker_{k}_candidate_{j}_{name}", lo, hi, doc if j == 0 else "as candidate 0's")
                     for name, lo, hi, doc in _CANDIDATE]
    return rows


def check_track_scenario(sc: ScenarioConfig) -> None:
    """The pointing task needs trackers and no wide-field sensors: a ConfigError naming the key."""
    if sc.n_trackers < 1:
        raise ConfigError(f"hale_env/StarTrack-v0 needs a scenario with trackers (n_trackers: 1 or 2); scenario "
                          f"{sc.name!r} has n_trackers = 0 (the pointing scenarios: day-track, night-track)")
    if sc.flight.trackers.wide_field_sensors:
        raise ConfigError(f"hale_env/StarTrack-v0 flies the trackers alone: scenario {sc.name!r} has "
                          "flight.trackers.wide_field_sensors = true (set it false)")


class TrackActions:
    """The pointing task's actions: per tracker ``0`` keep (the present target, or idle), ``k`` in
    1..K slew to candidate k - 1 of the observation. ``Discrete(K + 1)`` with one tracker,
    ``MultiDiscrete([K + 1] * T)`` with T."""

    def __init__(self, n_trackers: int, K: int):
        self.n_trackers, self.K = int(n_trackers), int(K)
        self.space = (spaces.Discrete(K + 1) if n_trackers == 1 else
                      spaces.MultiDiscrete(np.full(n_trackers, K + 1, dtype=np.int64)))

    def decode(self, action) -> np.ndarray:
        """(T,) ints; a ValueError for anything outside the space."""
        T = self.n_trackers
        if T == 1:
            a = np.asarray(action)
            if a.shape in ((1,),) and isinstance(action, np.ndarray):
                action = a[0]
            if not is_integer(action):
                raise ValueError(f"action {action!r} ({type(action).__name__}) is not an integer; the action space "
                                 f"{self.space} takes one")
            if not self.space.contains(int(action)):
                raise ValueError(f"action {action!r} is outside the action space {self.space}")
            return np.array([int(action)], dtype=np.int64)
        a = np.asarray(action)
        if a.shape != (T,) or a.dtype == object or not np.issubdtype(a.dtype, np.integer):
            raise ValueError(f"action {action!r} is not {T} integers; the action space is {self.space}")
        if not self.space.contains(a.astype(np.int64)):
            raise ValueError(f"action {action!r} is outside the action space {self.space}")
        return a.astype(np.int64)

    def decode_batch(self, actions, which: np.ndarray) -> np.ndarray:
        which = np.asarray(which, dtype=bool)
        N, T = which.shape[0], self.n_trackers
        out = np.zeros((N, T), dtype=np.int64)
        if actions is None or np.ndim(actions) == 0:
            raise ValueError(f"step() needs one action per env ({N}), got {actions!r}")
        if (isinstance(actions, np.ndarray) and np.issubdtype(actions.dtype, np.integer)
                and actions.shape in (((N,),) if T == 1 else ((N, T),))):
            a = actions.reshape(N, T).astype(np.int64)
            if np.all((a[which] >= 0) & (a[which] <= self.K)):  # the whole batch at once
                out[which] = a[which]
                return out
        for i in np.flatnonzero(which):
            out[i] = self.decode(actions[i])
        return out


class StarTrackCore(StarNavCore):
    """N flights of a pointing scenario (see the module docstring); the step, the masks and the
    observation are the pointing task's, the flights, the interval's end and the reward the
    StarNav ids' (their wide-field sensors do not fly)."""

    def __init__(self, scenario: ScenarioConfig, n: int = 1, parallel: bool = True):
        check_track_scenario(scenario)
        super().__init__(scenario, "sensors", n=n, parallel=parallel)
        sc = self.scenario
        self.n_trackers = int(sc.n_trackers)
        self.K = int(sc.track_candidates)
        self.track_actions = TrackActions(self.n_trackers, self.K)
        self.layout = track_layout(self.n_trackers, self.K)
        self.n_obs = len(self.layout)
        self.cands = np.zeros((self.n, self.n_trackers, self.K, C_SIZE))
        self.n_cands = np.zeros((self.n, self.n_trackers), dtype=np.int64)
        self.curs = np.zeros((self.n, self.n_trackers, T_SIZE))
        self._view_version = -1
        self._k_rec = self.batch.consts.k
        self.measured = np.zeros((self.n, self.n_trackers), dtype=np.int64)  # the last interval's measurements
        # each flight's (Phi, Qd) of its last update once read (transition), and whether its work row
        # still holds them (a step leaves them there; a reset, a set_state or another flight's dry run not)
        self.transitions: list[tuple[np.ndarray, np.ndarray] | None] = [None] * self.n
        self._work_valid = np.zeros(self.n, dtype=bool)
        self._low = np.array([r[1] for r in self.layout[N_OBS:]], dtype=np.float32).astype(np.float64)
        self._high = np.array([r[2] for r in self.layout[N_OBS:]], dtype=np.float32).astype(np.float64)

    def observation_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        low, high = observation_bounds(self.sensors.max_stars_per_sensor)
        lo = np.array([r[1] for r in self.layout[N_OBS:]], dtype=np.float32)
        hi = np.array([r[2] for r in self.layout[N_OBS:]], dtype=np.float32)
        return np.concatenate([low, lo]), np.concatenate([high, hi])

    def reset_flight(self, i: int, rng: np.random.Generator) -> dict:
        start = super().reset_flight(i, rng)
        self.measured[i] = 0
        self.transitions[i] = None
        self._work_valid[i] = False
        self._view_version = -1
        return start

    # --- the aircraft's view of its trackers -----------------------------------------------------

    def view(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(candidates (N, T, K, C_SIZE), their counts (N, T), the trackers' states (N, T, T_SIZE))
        of every flight now (:func:`hale_env.envs.pointing.view_flight`), computed once per change."""
        if self._view_version != self.batch.version:
            which = np.ones(self.n, dtype=bool)
            (view_batch if self.parallel else view_serial)(self.batch.rows, self._k_rec, self.onboard.consts,
                                                           self.n_trackers, which, self.K, self.cands, self.n_cands,
                                                           self.curs)
            self._view_version = self.batch.version
        return self.cands, self.n_cands, self.curs

    def observations(self):
        base, sky, counts = super().observations()
        cands, n_cands, curs = self.view()
        N, T, K = self.n, self.n_trackers, self.K
        trk = np.zeros((N, T, N_TRACKER_OBS))
        phase = curs[:, :, T_PHASE].astype(np.int64) + 1
        trk[np.arange(N)[:, None], np.arange(T)[None, :], phase] = 1.0
        dt = self.scenario.decision_interval_s
        trk[:, :, 5] = curs[:, :, T_LEFT] / dt
        trk[:, :, 6] = np.sin(curs[:, :, T_AZ])
        trk[:, :, 7] = np.cos(curs[:, :, T_AZ])
        trk[:, :, 8] = curs[:, :, T_EL]
        has = curs[:, :, T_STAR] >= 0
        trk[:, :, 9] = has & (curs[:, :, T_DETECTED] > 0.5)
        trk[:, :, 10] = np.where(has, curs[:, :, T_LEAVE] / LEAVE_HORIZON_S, 0.0)
        trk[:, :, 11] = np.where(has, np.log10(np.maximum(curs[:, :, T_SNR], 1e-3)), -3.0)
        trk[:, :, 12] = np.log10(np.maximum(curs[:, :, T_SIG_LOS] / ARCSEC, 1e-4))
        trk[:, :, 13] = np.log10(np.maximum(curs[:, :, T_SIG_ACROSS] / ARCSEC, 1e-4))
        cand = np.zeros((N, T, K, N_CANDIDATE_OBS))
        valid = np.arange(K)[None, None, :] < n_cands[:, :, None]
        cand[..., 0] = valid
        cand[..., 1:4] = cands[..., C_BX:C_BX + 3]
        cand[..., 4:7] = cands[..., C_E:C_E + 3]
        cand[..., 7] = cands[..., C_MAG]
        cand[..., 8] = np.where(valid, np.log10(np.maximum(cands[..., C_SNR], 1e-3)), 0.0)
        cand[..., 9] = cands[..., C_SLEW] / dt
        cand[..., 10] = cands[..., C_INTEG]
        cand[..., 11] = cands[..., C_SIGMA]
        cand[..., 12] = cands[..., C_LEAVE] / LEAVE_HORIZON_S
        obs = np.concatenate([base.astype(np.float64), trk.reshape(N, -1), cand.reshape(N, -1)], axis=1)
        tail = obs[:, N_OBS:]
        bad = ~np.isfinite(tail) | (tail < self._low) | (tail > self._high)
        if bad.any():  # a value outside its documented range is a bug to report, never clipped
            i, j = np.argwhere(bad)[0]
            name, lo, hi, _ = self.layout[N_OBS + j]
            raise FloatingPointError(f"flight {i}: observation element {N_OBS + j} ({name}) is {tail[i, j]!r}, "
                                     f"outside its range [{lo}, {hi}]")
        return obs.astype(np.float32), sky, counts

    def action_masks(self) -> np.ndarray:
        """(N, T * (K + 1)): per tracker keep (always), then candidate k when it exists and the
        tracker is not slewing."""
        _, n_cands, curs = self.view()
        N, T, K = self.n, self.n_trackers, self.K
        m = np.zeros((N, T, K + 1), dtype=bool)
        m[:, :, 0] = True
        free = curs[:, :, T_PHASE] != PHASE_SLEWING
        m[:, :, 1:] = (np.arange(K)[None, None, :] < n_cands[:, :, None]) & free[:, :, None]
        return m.reshape(N, T * (K + 1))

    def step(self, actions, which: np.ndarray) -> dict[str, Any]:
        which = np.asarray(which, dtype=bool)
        chosen = self.track_actions.decode_batch(actions, which)
        cands, n_cands, curs = self.view()
        chosen[~which] = 0
        slewed = chosen > 0
        phase, left = curs[:, :, T_PHASE], curs[:, :, T_LEFT]
        for bad, why in ((slewed & (phase == PHASE_SLEWING), "slewing"), (slewed & (chosen > n_cands), "count")):
            if bad.any():
                i, k = (int(x) for x in np.argwhere(bad)[0])
                a = int(chosen[i, k])
                if why == "slewing":
                    raise ValueError(f"flight {i}, tracker {k}: action {a} slews, but the tracker is slewing for "
                                     f"{left[i, k]:.3g} s more: only 0 (keep) is allowed (action_masks())")
                raise ValueError(f"flight {i}, tracker {k}: action {a} names candidate {a - 1}, but only "
                                 f"{n_cands[i, k]} are listed now: 0 (keep) or 1-{n_cands[i, k]} (action_masks())")
        if slewed.any():
            totals = np.empty(chosen.shape)
            command_batch(self.batch.rows, self._k_rec, self.onboard.consts, chosen, cands, totals)
            if np.any(totals < 0.0):  # the view planned these slews a moment ago on the same estimate
                i, k = (int(x) for x in np.argwhere(totals < 0.0)[0])
                star = STAR_NAMES[int(cands[i, k, chosen[i, k] - 1, C_STAR])]
                raise RuntimeError(f"flight {i}, tracker {k}: the slew to {star} the view planned is not clear now")
        out = super().step(np.zeros(self.n, dtype=np.int64), which)
        # the trackers' zones (the cost channel) and measurements of the interval
        rec = self.batch.tracker_records
        T = self.n_trackers
        in_sun = rec["trk_in_sun"][:, :, :T].astype(np.float64).mean(axis=1).sum(axis=1)
        in_moon = rec["trk_in_moon"][:, :, :T].astype(np.float64).mean(axis=1).sum(axis=1)
        self.measured[which] = rec["trk_measured"][which, :, :T].sum(axis=1)
        terms = self.scenario.reward.cost_terms
        added = np.where(which, ("sun" in terms) * in_sun + ("moon" in terms) * in_moon, 0.0)
        out["cost_sun"] = out["cost_sun"] + np.where(which, in_sun, 0.0)
        out["cost_moon"] = out["cost_moon"] + np.where(which, in_moon, 0.0)
        out["cost"] = out["cost"] + added
        out["reward"] = out["reward"] - self.scenario.reward.cost_weight * added
        out["slewed"] = slewed
        for i in np.flatnonzero(which):  # the flight's work row now holds its last update's Phi, Qd
            self.transitions[i] = None
        self._work_valid[which] = True
        return out

    def transition(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """(Phi, Qd), (n, n): the filter's transition and process noise over one update of flight i,
        those of its last update (at the episode's start, of a copy flown one update and put back):
        what :func:`hale_env.envs.pointing.predict_schedule` holds over its horizon."""
        if self.transitions[i] is None and self._work_valid[i]:
            self.transitions[i] = self.batch.last_transition(i)
        if self.transitions[i] is None:
            state = self.batch.get_state(i)
            which = np.zeros(self.n, dtype=bool)
            which[i] = True
            active = np.zeros((self.n, 3), dtype=bool)
            mags = np.broadcast_to(self.sensors.mag_limit, (self.n, 3)).copy()
            guide = np.zeros((self.n, G_SIZE))
            guide[i] = self._guidance(i, 0)
            alt_cmd, offset = float(self.alt_cmd[i]), float(self.route_alt_offset[i])
            self.batch.advance(self.scenario.flight.navigator.update_interval_s, active, mags, guide, which)
            self.transitions[i] = self.batch.last_transition(i)
            self.batch.set_state(i, state)
            self.alt_cmd[i], self.route_alt_offset[i] = alt_cmd, offset
            self._work_valid[i] = False
        return self.transitions[i]

    def info(self, i: int, out: dict[str, Any]) -> dict[str, Any]:
        info = super().info(i, out)
        for key in ("sensor_set", "manoeuvre"):
            info.pop(key)
        st = self.batch.tracker_state(i)
        info["tracker_phase"] = [s["phase"] for s in st]
        info["tracker_star"] = [s["name"] for s in st]
        info["tracker_measurements"] = self.measured[i].copy()
        info["slewed"] = out["slewed"][i].copy()
        return info

    def get_state(self, i: int) -> dict[str, Any]:
        state = super().get_state(i)
        tr = self.transition(i) if self.transitions[i] is not None or self._work_valid[i] else None
        state["transition"] = None if tr is None else (tr[0].copy(), tr[1].copy())
        state["measured"] = self.measured[i].copy()
        return state

    def set_state(self, i: int, state: dict[str, Any], rng: np.random.Generator) -> None:
        super().set_state(i, state, rng)
        tr = state["transition"]
        self.transitions[i] = None if tr is None else (tr[0].copy(), tr[1].copy())
        self._work_valid[i] = False  # the work row holds whatever was flown last, not this state's
        self.measured[i] = state["measured"]
        self._view_version = -1


class StarTrackEnv(CoreEnv):
    """The pointing task: which star a gimballed narrow-field tracker looks at next.

    Description
    -----------
    The HALE UAV of the StarNav ids (the tactical IMU, the deep-integrated navigator of Gao et al.
    2022, the route and its corridor) navigates by one (or two) gimballed star trackers instead
    of three strapdown wide-field sensors, as the astro-inertial systems of the SR-71 and the B-2
    did: a telescope of 0.6 deg on an azimuth-elevation gimbal (``configs/sensors/tracker-*.yaml``)
    looks at one bright navigation star at a time, by day as well. A star gives two measurements
    across its line of sight and none about it, so the filter's third attitude axis needs a second
    star far from the first; a slew and its settle (some 2-12 s) measure nothing, and stars pass
    behind the airframe and below the horizon as the Earth turns, predictably. Every
    ``decision_interval_s`` (10 s) the agent keeps its star or slews to another.

    Action Space
    ------------
    ``Discrete(K + 1)`` (one tracker; ``MultiDiscrete([K + 1] * 2)`` with two): ``0`` keep the
    present target (or stay idle), ``k`` (1..K) slew to candidate k - 1 of the observation.
    ``action_masks()`` (sb3-contrib convention) allows keep always and a candidate when its slot
    holds one and the tracker is not slewing; any other action is a ValueError. The candidates (the
    rule of :mod:`hale_env.envs.pointing`): the navigation stars in the field of regard (gimbal
    limits, airframe mask), out of the sun's, the moon's and the horizon's zones, predicted
    detected, reachable by a slew whose whole path keeps out of the zones, the K = ``track_candidates``
    (10) of shortest slew first, all by the aircraft's own estimate. The aircraft holds its route.

    Observation Space
    -----------------
    ``Box(float32)``: StarNav-v0's elements (the estimate, its covariance, time, the sun and the
    moon, the route; the wide-field sensors' elements are those of sensors that do not run), then
    per tracker its state (phase, time left, gimbal angles, its target's predicted time in view and
    SNR, the filter's attitude 1-sigma about the line of sight and across it), then per tracker its
    K candidates (direction in the body and the local frame, magnitude, predicted SNR, slew time,
    exposure, noise, time until it leaves view). Only what the aircraft knows. For one tracker and
    K = 10:

{OBS_TABLE}

    Rewards
    -------
    As StarNav-v0's (``scenario.reward``; ``day-track``: the interval's mean horizontal error in km,
    0.01 per arcsecond of its RMS attitude error, and 1 per interval outside the corridor).
    ``cost_sun`` and ``cost_moon`` are the fraction of the interval a tracker's boresight (on its
    target, along its slew or at rest) spent inside the sun's or the moon's zone by the truth; the
    masks and the slew planner keep them at zero.

    Starting State
    --------------
    As StarNav-v0's; the tracker idle at its highest elevation, forward, with no target.

    Episode End
    -----------
    As StarNav-v0's: ``terminated`` on divergence or leaving the envelope, ``truncated`` at
    ``episode_s`` (``day-track``: 1 h, 360 steps) or ``max_episode_steps``; a step after the end
    is a RuntimeError until ``reset()``.

    Arguments
    ---------
    ``gymnasium.make("hale_env/StarTrack-v0", scenario="day-track", render_mode=None, **overrides)``:
    ``scenario`` ``day-track``, ``night-track``, a path or a ScenarioConfig with ``n_trackers`` 1 or
    2 and ``flight.trackers.wide_field_sensors: false``; ``track_candidates=K`` sets K.
    ``render_mode``: ``"rgb_array"`` (the sky chart with the tracker's pointing, its slew path and
    the candidates).

    Version History
    ---------------
    * v0: initial release (not yet published; during its development the native vector
      environment's step infos gained ``stars_per_sensor``, the single environment's, its
      observations, rewards and ends unchanged).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, scenario: str | ScenarioConfig = "day-track", render_mode: str | None = None, **overrides: Any):
        if "action_family" in overrides:
            raise ConfigError("hale_env/StarTrack-v0: action_family is not an override: the pointing task's action is "
                              "keep or slew (the StarNav ids choose sensor sets and manoeuvres)")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}; known: {', '.join(self.metadata['render_modes'])}")
        self.scenario = make_scenario(scenario, overrides)
        self.render_mode = render_mode
        self.core = StarTrackCore(self.scenario, n=1)
        self.action_space = self.core.track_actions.space
        self.observation_space = spaces.Box(*self.core.observation_bounds(), dtype=np.float32)
        self.onboard = self.core.onboard
        self.flight: Flight | None = None
        self._ended = False
        self._renderer = None
        self._history: dict[str, list] = {}

    def _new_history(self) -> dict[str, list]:
        return {"t": [], "error": []}

    def _remember(self, info: dict) -> None:
        """What the frame's error history shows."""
        self._history["t"].append(info["time_s"])
        self._history["error"].append(info["horizontal_error_m"])

    # --- the aircraft's own view (for hand-written policies: never the truth) ---------------------

    def candidates(self) -> list[list[dict[str, Any]]]:
        """Per tracker, its candidates now as dicts (star, name, magnitude, slew_s, integration_s,
        sigma_arcsec, snr, leave_s, body and local directions)."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        cands, n_cands, _ = self.core.view()
        out = []
        for k in range(self.core.n_trackers):
            rows = []
            for j in range(int(n_cands[0, k])):
                c = cands[0, k, j]
                s = int(c[C_STAR])
                rows.append({"star": s, "name": STAR_NAMES[s], "magnitude": float(c[C_MAG]),
                             "slew_s": float(c[C_SLEW]), "integration_s": float(c[C_INTEG]),
                             "sigma_arcsec": float(c[C_SIGMA]), "snr": float(c[C_SNR]),
                             "leave_s": float(c[C_LEAVE]), "body": c[C_BX:C_BX + 3].copy(),
                             "local": c[C_E:C_E + 3].copy()})
            out.append(rows)
        return out

    def tracker_state(self) -> list[dict[str, Any]]:
        """What each tracker is doing (:meth:`hale_env.flight.Flight.tracker_state`)."""
        if self.flight is None:
            raise RuntimeError("call reset() first")
        return self.core.batch.tracker_state(0)

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from .render.track import draw_track

        if self.flight is None:
            raise RuntimeError("call reset() before render()")
        return draw_track(self)

StarTrackEnv.__doc__ = StarTrackEnv.__doc__.replace("{OBS_TABLE}", layout_table(track_layout(1, 10)))


__all__ = ["StarTrackEnv", "StarTrackCore", "TrackActions", "track_layout", "check_track_scenario", "PHASES"]
