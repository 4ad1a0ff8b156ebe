"""Hand-written policies for the hale-env environments (layer 7 of DESIGN.md).

Every policy answers the same call as a Stable-Baselines3 model (Stone Soup's sensor managers
all answer ``choose_actions``; ours all answer ``predict``), so one harness runs all of them::

    action, state = policy.predict(observation, state=None, episode_start=None,
                                   deterministic=True, action_masks=None)

* A policy is built for one environment, ``Policy(env, ...)``; ``env`` may be wrapped. It reads
  the aircraft's own view through ``env.unwrapped`` (the navigator's estimate, the ephemeris, the
  catalogue), never the truth (``flight.truth``, the errors in ``info``). ``observation`` is
  used only for its shape: a single observation gives a single action (a Python ``int`` for
  ``Discrete``, an ``int64`` array for ``MultiDiscrete``); a batch of one (a ``VecEnv`` of one
  environment) gives a batch of one action.
* ``action_masks`` (the sb3-contrib convention; for ``MultiDiscrete`` the two masks
  concatenated) is always respected; without it the policy asks ``env.unwrapped.action_masks()``.
* ``state`` is returned unchanged (the policies are not recurrent); ``deterministic`` is accepted
  for the interface and has no effect (the random policy is random by definition, reproducible
  by its seed).
* ``episode_start=True``, or the environment's clock running back (a ``reset()`` the policy did
  not hear of), starts a new episode: the counters go back to zero.

Policies: :class:`FixedSchedulePolicy` (the reference), :class:`RandomPolicy`,
:class:`GreedySkyPolicy`; :func:`make_policy` builds one from a spec string ("fixed",
"fixed:period=20", "random:seed=3", "greedy", "greedy:margin=0.3", or ``NAME=ARG`` for a loader
registered with :func:`register_loader`).
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

from hale_env import rotation as rot
from hale_env.envs.actions import HOLD_ROUTE, MANOEUVRES, N_MANOEUVRES
from hale_env.onboard import Frames, turned_about_vertical
from hale_env.scenario import route_command
from hale_env.sim.sensor_sky import SK_EXCLUDED
from hale_env.units import DEG

#: GreedySkyPolicy leaves the route only for at least this fraction more predicted stars.
MANOEUVRE_MARGIN = 0.20


class Policy:
    """The uniform interface: ``predict`` like a Stable-Baselines3 model.

    A subclass says how it chooses each part of an action, given the boolean mask of the allowed
    choices: :meth:`choose_sensor_set` (an index into ``env.unwrapped.sensor_sets``) and
    :meth:`choose_manoeuvre` (an index into ``MANOEUVRES``). :meth:`predict` composes them for
    the environment's action family (``sensors``, ``manoeuvre`` or ``joint``), and :meth:`reset`
    clears the per-episode counters.
    """

    def __init__(self, env):
        self.env = env
        self.unwrapped = env.unwrapped
        self.action_space = env.action_space
        self.family = self.unwrapped.action_family
        self.sensor_sets = [tuple(bool(x) for x in s) for s in self.unwrapped.sensor_sets]
        self.n_sets = len(self.sensor_sets)
        self.budget = max(sum(s) for s in self.sensor_sets)
        self._mask_sizes = {"sensors": (self.n_sets,), "manoeuvre": (N_MANOEUVRES,),
                            "joint": (self.n_sets, N_MANOEUVRES)}[self.family]
        self._last_time: float | None = None
        self.decisions = 0  # decisions taken so far in this episode (distinct clock readings)

    # --- what a subclass provides ----------------------------------------------------------------

    def choose_sensor_set(self, allowed: np.ndarray) -> int:
        raise NotImplementedError

    def choose_manoeuvre(self, allowed: np.ndarray) -> int:
        raise NotImplementedError

    def reset(self) -> None:
        """Start a new episode (clears the counters)."""
        self.decisions = 0

    # --- the interface ---------------------------------------------------------------------------

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True,
                action_masks=None):
        """(action, state) for the environment's current decision; see the module docstring."""
        batched = self._is_batched(observation)
        self._track_episode(episode_start)
        masks = self._split_masks(action_masks)
        if self.family == "sensors":
            action: Any = int(self.choose_sensor_set(masks[0]))
        elif self.family == "manoeuvre":
            action = int(self.choose_manoeuvre(masks[0]))
        else:
            action = np.array([self.choose_sensor_set(masks[0]), self.choose_manoeuvre(masks[1])], dtype=np.int64)
        if batched:
            action = np.asarray(action, dtype=np.int64)[None, ...]
        return action, state

    # --- helpers ---------------------------------------------------------------------------------

    def _is_batched(self, observation) -> bool:
        shape = getattr(self.env, "observation_space", None)
        shape = getattr(shape, "shape", None)
        if observation is None or shape is None:
            return False
        obs_shape = np.shape(observation)
        if len(obs_shape) == len(shape) + 1:
            if obs_shape[0] != 1:
                raise ValueError(f"{type(self).__name__} is built for one environment; got a batch of "
                                 f"{obs_shape[0]} observations")
            return True
        return False

    def _clock(self) -> float:
        flight = self.unwrapped.flight
        if flight is None:
            raise RuntimeError("reset() the environment before asking a policy for an action")
        return float(flight.time)

    def _track_episode(self, episode_start) -> None:
        """Count decisions by distinct readings of the clock, so that asking twice at one
        decision does not advance a schedule; a clock that ran back means a new episode."""
        t = self._clock()
        started = episode_start is not None and bool(np.any(episode_start))
        if started or self._last_time is None or t < self._last_time:
            self.reset()
        elif t > self._last_time:
            self.decisions += 1
        self._last_time = t

    def _split_masks(self, action_masks) -> list[np.ndarray]:
        if action_masks is None:
            action_masks = self.unwrapped.action_masks()
        m = np.asarray(action_masks, dtype=bool).reshape(-1)
        if m.size != sum(self._mask_sizes):
            raise ValueError(f"action_masks has {m.size} elements; the {self.family} action space needs "
                             f"{sum(self._mask_sizes)} ({' + '.join(map(str, self._mask_sizes))})")
        parts = np.split(m, np.cumsum(self._mask_sizes)[:-1])
        for part in parts:
            if not part.any():
                raise ValueError(f"action_masks allows no action: {m.astype(int).tolist()}")
        return parts

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.unwrapped.scenario.name}, {self.family})"


def _first_allowed(order, allowed: np.ndarray) -> int | None:
    for k in order:
        if allowed[k]:
            return int(k)
    return None


class FixedSchedulePolicy(Policy):
    """The reference: a fixed rotation that never looks at the sky.

    Sensors: the sets of the full budget size, in the order of ``sensor_sets`` (a budget of 2:
    I+II, I+III, II+III; of 3: I+II+III), each run for ``period_steps`` decisions. If the masks
    forbid the scheduled set, the next allowed one in the rotation order runs; if none of them is
    allowed, the largest allowed set (lowest index among equals). Manoeuvre: hold the route (the
    first allowed manoeuvre if holding is masked).
    """

    def __init__(self, env, period_steps: int = 10):
        super().__init__(env)
        if int(period_steps) != period_steps or period_steps < 1:
            raise ValueError(f"period_steps must be a positive integer, got {period_steps!r}")
        self.period_steps = int(period_steps)
        self.rotation = [k for k, s in enumerate(self.sensor_sets) if sum(s) == self.budget]

    def scheduled_set(self) -> int:
        """The set the schedule names for the current decision (before masks)."""
        return self.rotation[(self.decisions // self.period_steps) % len(self.rotation)]

    def choose_sensor_set(self, allowed):
        n = len(self.rotation)
        slot = (self.decisions // self.period_steps) % n
        k = _first_allowed([self.rotation[(slot + i) % n] for i in range(n)], allowed)
        if k is None:
            k = _first_allowed(sorted(range(self.n_sets), key=lambda i: (-sum(self.sensor_sets[i]), i)), allowed)
        return k

    def choose_manoeuvre(self, allowed):
        return _first_allowed([HOLD_ROUTE, *range(N_MANOEUVRES)], allowed)


class RandomPolicy(Policy):
    """Uniform over the allowed actions (for ``MultiDiscrete``: over the allowed pairs, i.e. each
    part uniform over its own mask), from its own ``numpy`` Generator: the same seed gives the same
    actions for the same masks. The default seed is 0, so that an evaluation is repeatable; pass
    ``seed=None`` for fresh entropy."""

    def __init__(self, env, seed: int | None = 0):
        super().__init__(env)
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    def reset_episode(self, episode_seed: int) -> None:
        """The evaluation harness calls this before each episode: the draws of an episode then
        depend on (seed, episode seed) alone, not on the episodes flown before it (so episodes
        may run in any order, on any worker, with the same actions). With ``seed=None`` the
        generator runs on."""
        if self.seed is not None:
            self.rng = np.random.default_rng([self.seed, int(episode_seed)])

    def _draw(self, allowed) -> int:
        choices = np.flatnonzero(allowed)
        return int(choices[self.rng.integers(choices.size)])

    def choose_sensor_set(self, allowed):
        return self._draw(allowed)

    def choose_manoeuvre(self, allowed):
        return self._draw(allowed)


def corridor_allowed(env, allowed: np.ndarray) -> np.ndarray:
    """``allowed`` without the manoeuvres predicted to leave the route's corridor in the next
    interval, for the environment's flight now (:func:`corridor_allowed_at` on its scenario, its
    navigator's estimated offsets from the route and its filter's position sigmas)."""
    u = env.unwrapped
    if u.scenario.route.corridor_km is None:
        return allowed
    return corridor_allowed_at(u.scenario, *u.estimated_route_offsets(), u.position_sigma_m(), allowed)


def corridor_allowed_at(sc, x: float, lag: float, sigma_m, allowed: np.ndarray) -> np.ndarray:
    """``allowed`` without the manoeuvres predicted to leave the corridor of scenario ``sc`` in the
    next interval T, by the aircraft's estimated offset x from the planned track and lag L behind the
    planned position: the offsets end at x -+ V T sin(heading_offset) and lag V T (1 -
    cos(heading_offset)) more; the weave (its heading command alternating by +-amplitude every
    half period P) swings by up to its peak-to-peak V sin(amplitude) P / 2 from x and lags
    V T (1 - cos(amplitude)) more; climb and descend fly the route heading, so x stays where it
    is (their path angle's lag, some metres an interval, is not counted): they are allowed while
    |x| is inside the limit, so that an aircraft past it is not held out there by altitude
    steps; hold_route (it steers back to the track) is always allowed. Both limits are shrunk by
    three times the navigator's own 1-sigma horizontal position error ``sigma_m`` (north, east;
    the truth's offsets differ from the estimated ones by the navigation error). No corridor:
    unchanged."""
    if sc.route.corridor_km is None:
        return allowed
    out = np.array(allowed, dtype=bool)
    m = sc.manoeuvre
    margin = 3.0 * math.hypot(*sigma_m)
    v, T, limit = sc.flight.plan.speed_mps, sc.decision_interval_s, 1000.0 * sc.route.corridor_km - margin
    lag_limit = math.inf if sc.route.lag_km is None else 1000.0 * sc.route.lag_km - margin
    off, amp = m.heading_offset_deg * DEG, m.weave_amplitude_deg * DEG
    shift = v * T * math.sin(off)
    swing = v * math.sin(amp) * m.weave_period_s / 2.0
    off_lag_ok = lag + v * T * (1.0 - math.cos(off)) <= lag_limit
    out[MANOEUVRES.index("offset_left")] &= abs(x - shift) <= limit and off_lag_ok
    out[MANOEUVRES.index("offset_right")] &= abs(x + shift) <= limit and off_lag_ok
    out[MANOEUVRES.index("weave")] &= abs(x) + swing <= limit and lag + v * T * (1.0 - math.cos(amp)) <= lag_limit
    for name in ("climb", "descend"):
        out[MANOEUVRES.index(name)] &= abs(x) <= limit
    return out


def prefer_hold(scores: np.ndarray, allowed: np.ndarray, margin: float = MANOEUVRE_MARGIN) -> int:
    """The manoeuvre to fly: the allowed one with the highest score (the lowest index among
    equals), unless hold_route is allowed and the best gains less than ``margin`` over it."""
    scores = np.asarray(scores, dtype=float)
    candidates = np.flatnonzero(allowed)
    best = int(candidates[np.argmax(scores[candidates])])
    if allowed[HOLD_ROUTE]:
        hold = scores[HOLD_ROUTE]
        if not (scores[best] > hold and scores[best] >= (1.0 + margin) * hold):
            return HOLD_ROUTE
    return best


class GreedySkyPolicy(Policy):
    """Run the sensors, and fly the manoeuvre, that the aircraft's own sky model says see most stars.

    The sky model is the aircraft's: the navigator's estimated attitude and position, the
    ephemeris, the catalogue and the sky-background model (``env.unwrapped.predicted_sky()``),
    never the truth. The predicted stars of sensor j at an attitude C_i_b are the catalogue stars
    inside its square field (C_i_s = C_b_s[j] C_i_b) brighter than its predicted limiting magnitude
    (``SK_MAG``), and 0 if it is predicted inside an exclusion zone (``SK_EXCLUDED``).

    Sensors: the allowed set with the most predicted stars; among equals, one without a sensor
    predicted excluded (a masked environment never offers one; this keeps explicit all-True masks
    from running a sensor into the sun for nothing), then the larger set, then the lower index.

    Manoeuvre: the stars of the best set are predicted after each allowed manoeuvre from the
    attitude it leads to, wings as now: the offsets turn the estimated attitude about the local
    vertical to the route heading -+ ``heading_offset_deg``, hold_route, climb and descend to the
    route heading (so climb and descend predict what holding does: the altitude change is not
    modelled), and weave scores the mean of its two extremes (route heading +- amplitude; per set,
    since one set runs through a weave). After a manoeuvre the best set is the best of all sets,
    as a sensor predicted excluded there counts no stars. The policy holds the route unless
    another manoeuvre predicts at least ``margin`` (``MANOEUVRE_MARGIN``, 20 %) more stars: the
    prediction ignores the turn itself, the estimate's error and the route's own value (leaving
    it is a deviation from the mission, and turning changes what the filter observes), so a
    small predicted gain is not worth a manoeuvre, and the margin keeps the policy from dithering
    between near-equal headings. Only manoeuvres that the aircraft's own estimate says keep it
    inside the route's corridor through the next interval are considered
    (:func:`corridor_allowed`). In the joint family the set is chosen for the attitude now (it
    runs from now on); in the manoeuvre family the environment picks the sensors by its own rule.
    """

    def __init__(self, env, margin: float = MANOEUVRE_MARGIN):
        super().__init__(env)
        if not (math.isfinite(margin) and margin >= 0.0):
            raise ValueError(f"margin must be a finite number >= 0, got {margin!r}")
        self.margin = float(margin)
        self._set_matrix = np.array(self.sensor_sets, dtype=float)  # (n_sets, 3)

    # --- the aircraft's sky model (hale_env.onboard, the environment's own) ------------------------

    def predicted_stars(self, C_i_b: np.ndarray | None = None, sky: np.ndarray | None = None) -> np.ndarray:
        """Per sensor, the predicted stars at attitude C_i_b (default: the estimated attitude,
        with the environment's own ``predicted_sky()``)."""
        u = self.unwrapped
        if C_i_b is None:
            C_i_b = u.estimated_attitude()[0]
            sky = u.predicted_sky() if sky is None else sky
        elif sky is None:
            sky = self.sky_at(C_i_b)
        return u.onboard.predicted_stars(C_i_b, sky).astype(float)

    def _frames(self) -> Frames:
        """The navigator's estimated frames (:meth:`hale_env.onboard.OnboardModel.frames`)."""
        self._clock()  # a reset environment is needed
        return self.unwrapped.estimated_frames()

    def sky_at(self, C_i_b: np.ndarray, frames: Frames | None = None) -> np.ndarray:
        """``predicted_sky()`` for a hypothetical attitude C_i_b at the estimated position and time
        (the onboard model's, the one the environment uses)."""
        u = self.unwrapped
        self._clock()
        return u.onboard.sky(u.flight, C_i_b, frames)

    def manoeuvre_headings_deg(self) -> dict[int, tuple[float, ...]]:
        """Per manoeuvre, the headings (deg) whose predicted stars score it."""
        u = self.unwrapped
        m = u.scenario.manoeuvre
        route_deg, _ = route_command(u.scenario, self._clock(), u.start)
        return {MANOEUVRES.index("hold_route"): (route_deg,),
                MANOEUVRES.index("offset_left"): (route_deg - m.heading_offset_deg,),
                MANOEUVRES.index("offset_right"): (route_deg + m.heading_offset_deg,),
                MANOEUVRES.index("weave"): (route_deg - m.weave_amplitude_deg, route_deg + m.weave_amplitude_deg),
                MANOEUVRES.index("climb"): (route_deg,),
                MANOEUVRES.index("descend"): (route_deg,)}

    def manoeuvre_scores(self, allowed: np.ndarray | None = None) -> np.ndarray:
        """Per manoeuvre, the predicted stars of the best set after it (-inf if not allowed)."""
        frames = self._frames()
        C_i_b, C_i_n = frames.C_i_b, frames.C_i_n
        psi = float(rot.euler_from_C_n_b(C_i_b @ C_i_n.T)[0])
        cache: dict[float, np.ndarray] = {}

        def stars_at(heading_deg: float) -> np.ndarray:
            dpsi = float(rot.wrap_pi(heading_deg * DEG - psi))
            if dpsi not in cache:
                C = turned_about_vertical(C_i_b, C_i_n, dpsi)
                cache[dpsi] = self.predicted_stars(C, self.sky_at(C, frames))
            return cache[dpsi]

        scores = np.full(N_MANOEUVRES, -np.inf)
        for k, headings in self.manoeuvre_headings_deg().items():
            if allowed is not None and not allowed[k]:
                continue
            per_set = np.mean([self._set_matrix @ stars_at(hd) for hd in headings], axis=0)
            scores[k] = float(per_set.max())
        return scores

    # --- the choices -----------------------------------------------------------------------------

    def choose_sensor_set(self, allowed):
        sky = self.unwrapped.predicted_sky()
        stars = self._set_matrix @ self.predicted_stars(sky=sky)
        excluded = self._set_matrix @ (sky[:, SK_EXCLUDED] > 0.5)
        size = self._set_matrix.sum(axis=1)
        candidates = np.flatnonzero(allowed)
        return int(min(candidates, key=lambda k: (-stars[k], excluded[k], -size[k], k)))

    def choose_manoeuvre(self, allowed):
        allowed = corridor_allowed(self.env, allowed)
        return prefer_hold(self.manoeuvre_scores(allowed), allowed, self.margin)


# --- building a policy from a spec -----------------------------------------------------------------

# name -> (class, {spec key: (keyword argument, type)})
HAND_WRITTEN: dict[str, tuple[type, dict[str, tuple[str, type]]]] = {
    "fixed": (FixedSchedulePolicy, {"period": ("period_steps", int)}),
    "random": (RandomPolicy, {"seed": ("seed", int)}),
    "greedy": (GreedySkyPolicy, {"margin": ("margin", float)}),
}


def _lookahead(env, horizon: int = 10, corridor: bool = False, futures: int = 0):
    from .lookahead import LookaheadPolicy  # a bound, not a policy: see agents/lookahead.py

    return LookaheadPolicy(env, horizon=horizon, corridor=corridor, futures=futures)


def flag(text: str) -> bool:
    """A policy option's boolean: 1 / true / yes or 0 / false / no (any case)."""
    t = text.strip().lower()
    if t in ("1", "true", "yes"):
        return True
    if t in ("0", "false", "no"):
        return False
    raise ValueError(f"{text!r} is not 0/1, true/false or yes/no")


HAND_WRITTEN["lookahead"] = (_lookahead, {"horizon": ("horizon", int), "corridor": ("corridor", flag),
                                          "futures": ("futures", int)})


def _info_greedy(env, **kwargs):
    from .info_greedy import InfoGreedyPolicy  # the information-driven manager (one step, or K)

    return InfoGreedyPolicy(env, **kwargs)


HAND_WRITTEN["info-greedy"] = (_info_greedy, {"horizon": ("horizon", int), "continuation": ("continuation", str)})

# name -> loader(env, arg) for specs "NAME=ARG" (e.g. a learned model "ppo=PATH"), see register_loader
LOADERS: dict[str, Callable[[Any, str], Any]] = {}


def register_loader(name: str, loader: Callable[[Any, str], Any]) -> None:
    """Let :func:`make_policy` build ``NAME=ARG`` specs: ``loader(env, ARG)`` must return an object
    with the :class:`Policy` ``predict`` (a Stable-Baselines3 model wrapper, for instance)."""
    if not name.isidentifier() or name in HAND_WRITTEN:
        raise ValueError(f"cannot register a loader named {name!r}")
    LOADERS[name] = loader


def known_policies() -> list[str]:
    return [*HAND_WRITTEN, *(f"{n}=..." for n in LOADERS)]


def _parse_value(name: str, key: str, text: str, kind: type):
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"policy {name!r}: {key}={text!r} is not a valid {kind.__name__}") from None


def unlabelled(spec: str) -> tuple[str | None, str]:
    """(label, spec) of a hand-written policy under a name of its own, ``LABEL=NAME[:options]``
    (``plan5=info-greedy:horizon=5``: two variants of one policy in one evaluation); (None, spec)
    for any other spec (``NAME=PATH`` of a model among them)."""
    head = spec.partition(":")[0]
    label, eq, rest = spec.partition("=")
    if eq and "=" in head and rest.partition(":")[0].strip() in HAND_WRITTEN and label.strip() not in LOADERS:
        if not label.strip():
            raise ValueError(f"an empty label in {spec!r}")
        return label.strip(), rest.strip()
    return None, spec


def split_policy_list(text: str) -> list[str]:
    """The specs of a comma-separated list (the CLI's ``--policies``): a piece ``key=value``
    whose key is an option of the hand-written policy before it continues that policy's options
    (``fixed,lookahead:horizon=5,corridor=1,greedy`` is three policies; so is
    ``fixed,bound=lookahead:horizon=5,corridor=1,greedy``), every other piece is a spec of its
    own."""
    specs: list[str] = []
    for piece in (p.strip() for p in text.split(",")):
        if not piece:
            continue
        key, eq, _ = piece.partition("=")
        if eq and specs:
            last = unlabelled(specs[-1])[1]
            if ":" in last.partition("=")[0]:
                name = last.partition(":")[0]
                if name in HAND_WRITTEN and key in HAND_WRITTEN[name][1]:
                    specs[-1] += "," + piece
                    continue
        specs.append(piece)
    return specs


def make_policy(spec: str, env):
    """A policy for ``env`` from a spec: ``NAME`` or ``NAME:key=value[,key=value...]`` for the
    hand-written ones (``fixed:period=20``, ``random:seed=3``, ``greedy:margin=0.3``), the same
    under a label of its own (``LABEL=NAME:options``, :func:`unlabelled`), ``NAME=ARG`` for a
    registered loader. Unknown names or keys are a ValueError listing the known ones."""
    spec = unlabelled(spec.strip())[1]
    head, sep, rest = spec.partition("=")
    if sep and ":" not in head:  # NAME=ARG
        if head not in LOADERS:
            raise ValueError(f"unknown policy {head!r} in {spec!r}; known: {', '.join(known_policies())}")
        policy = LOADERS[head](env, rest)
        if policy is None or not callable(getattr(policy, "predict", None)):
            raise TypeError(f"the loader of {head!r} returned {policy!r}, not a policy with predict()")
        return policy
    name, _, options = spec.partition(":")
    if name not in HAND_WRITTEN:
        raise ValueError(f"unknown policy {name!r}; known: {', '.join(known_policies())}")
    cls, keys = HAND_WRITTEN[name]
    kwargs = {}
    for item in filter(None, (s.strip() for s in options.split(","))):
        key, eq, text = item.partition("=")
        if not eq or key not in keys:
            raise ValueError(f"policy {name!r}: bad option {item!r}; known options: "
                             f"{', '.join(f'{k}=<{t.__name__}>' for k, (_, t) in keys.items()) or 'none'}")
        kwarg, kind = keys[key]
        kwargs[kwarg] = _parse_value(name, key, text, kind)
    return cls(env, **kwargs)


__all__ = ["Policy", "FixedSchedulePolicy", "RandomPolicy", "GreedySkyPolicy", "make_policy", "register_loader",
           "known_policies", "split_policy_list", "unlabelled", "prefer_hold", "corridor_allowed", "corridor_allowed_at", "turned_about_vertical", "MANOEUVRE_MARGIN", "HAND_WRITTEN", "LOADERS"]
