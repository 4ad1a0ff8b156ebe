"""The hand-written heuristics: :class:`FixedSchedulePolicy` (the reference), :class:`RandomPolicy`
and :class:`GreedySkyPolicy`, each a :class:`~agents.policies.base.Policy` (``predict`` like a
Stable-Baselines3 model; see :mod:`agents.policies.base`)."""

from __future__ import annotations

import itertools
import math

import numpy as np

from hale_env import rotation as rot
from hale_env.envs.actions import HOLD_ROUTE, MANOEUVRES, N_MANOEUVRES
from hale_env.onboard import Frames, turned_about_vertical
from hale_env.scenario import route_command
from hale_env.sim.sensor_sky import SK_ELEVATION, SK_EXCLUDED, SK_MAG, SK_MOON_ANGLE, SK_SUN_ANGLE
from hale_env.units import DEG

from .base import CORRIDOR_SIGMAS, MANOEUVRE_MARGIN, Policy, corridor_allowed, prefer_hold
from .params import Param


def _finite_at_least(name: str, value, low: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or \
            not math.isfinite(value) or value < low:
        raise ValueError(f"{name} must be a finite number >= {low:g}, got {value!r}")
    return float(value)


def _finite(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) or \
            not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


def _first_allowed(order, allowed: np.ndarray) -> int | None:
    for k in order:
        if allowed[k]:
            return int(k)
    return None


class FixedSchedulePolicy(Policy):
    """The reference: a fixed rotation that never looks at the sky.

    Sensors: the sets of the full budget size, in the order of ``sensor_sets`` (a budget of 2:
    I+II, I+III, II+III; of 3: I+II+III), each run for ``period_steps`` decisions. ``rotation``
    picks another order of them: the index of the order among their permutations in
    lexicographic order (0, the default, is ``sensor_sets``' own; a budget of 2 has 6). If the
    masks forbid the scheduled set, the next allowed one in the rotation order runs; if none of
    them is allowed, the largest allowed set (lowest index among equals). Manoeuvre: hold the
    route (the first allowed manoeuvre if holding is masked).

    Tunable (:mod:`agents.policies.params`): ``period_steps`` and, with more than one set in the
    rotation, ``rotation``.
    """

    tunable = (Param("period_steps", 1, 60, integer=True, doc="decisions each set of the rotation runs"),
               Param("rotation", 0, 5, integer=True, doc="which order of the full-budget sets (their "
                     "permutations, lexicographic; 0 the listed order)", attr="rotation_index"))

    @classmethod
    def tunable_for(cls, env):
        sets = env.unwrapped.sensor_sets
        n = sum(1 for s in sets if sum(s) == max(sum(t) for t in sets))
        period, rotation = cls.tunable
        return (period,) if n == 1 else (period, Param("rotation", 0, math.factorial(n) - 1, integer=True,
                                                       doc=rotation.doc, attr="rotation_index"))

    def __init__(self, env, period_steps: int = 10, rotation: int = 0):
        super().__init__(env)
        if isinstance(period_steps, bool) or int(period_steps) != period_steps or period_steps < 1:
            raise ValueError(f"period_steps must be a positive integer, got {period_steps!r}")
        self.period_steps = int(period_steps)
        base = [k for k, s in enumerate(self.sensor_sets) if sum(s) == self.budget]
        orders = math.factorial(len(base))
        if isinstance(rotation, bool) or int(rotation) != rotation or not 0 <= rotation < orders:
            raise ValueError(f"rotation must be a whole number in 0..{orders - 1} (the orders of the {len(base)} "
                             f"full-budget sets), got {rotation!r}")
        self.rotation_index = int(rotation)
        self.rotation = list(next(itertools.islice(itertools.permutations(base), self.rotation_index, None)))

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

    The scorer's weights (0 by default: the rule above): a sensor scores its predicted stars plus
    ``sun_weight`` times its predicted angle from the sun (rad), ``moon_weight`` times its angle
    from the moon (rad), ``elevation_weight`` times its boresight's elevation (rad) and
    ``magnitude_weight`` times its predicted limiting magnitude less 7; a set scores the sum of
    its sensors' scores, and the ties break as above. (A rule of thumb such as "the pair
    farthest from the sun" is a large ``sun_weight``.) ``corridor_sigmas``: the corridor rule's
    margin (:func:`corridor_allowed`, 3 sigmas).

    Tunable (:mod:`agents.policies.params`): the four weights where the policy picks the sensors
    (``sensors`` and ``joint``), ``margin`` and ``corridor_sigmas`` where it picks the manoeuvre
    (``manoeuvre`` and ``joint``).
    """

    WEIGHTS = (("sun_weight", SK_SUN_ANGLE, 0.0), ("moon_weight", SK_MOON_ANGLE, 0.0),
               ("elevation_weight", SK_ELEVATION, 0.0), ("magnitude_weight", SK_MAG, 7.0))
    tunable = (Param("sun_weight", -3.0, 3.0, doc="stars per rad of a sensor's angle from the sun"),
               Param("moon_weight", -3.0, 3.0, doc="stars per rad of a sensor's angle from the moon"),
               Param("elevation_weight", -3.0, 3.0, doc="stars per rad of a sensor's boresight elevation"),
               Param("magnitude_weight", -3.0, 3.0, doc="stars per magnitude of a sensor's predicted limit"),
               Param("margin", 0.0, 1.0, doc="the fraction more stars a manoeuvre must predict than holding"),
               Param("corridor_sigmas", 0.0, 6.0, doc="the corridor shrunk by this many position sigmas"))

    @classmethod
    def tunable_for(cls, env):
        family = env.unwrapped.action_family
        return tuple({"sensors": cls.tunable[:4], "manoeuvre": cls.tunable[4:], "joint": cls.tunable}[family])

    def __init__(self, env, margin: float = MANOEUVRE_MARGIN, sun_weight: float = 0.0, moon_weight: float = 0.0,
                 elevation_weight: float = 0.0, magnitude_weight: float = 0.0,
                 corridor_sigmas: float = CORRIDOR_SIGMAS):
        super().__init__(env)
        self.margin = _finite_at_least("margin", margin)
        self.corridor_sigmas = _finite_at_least("corridor_sigmas", corridor_sigmas)
        self.sun_weight = _finite("sun_weight", sun_weight)
        self.moon_weight = _finite("moon_weight", moon_weight)
        self.elevation_weight = _finite("elevation_weight", elevation_weight)
        self.magnitude_weight = _finite("magnitude_weight", magnitude_weight)
        self._weights = [(getattr(self, name), col, offset) for name, col, offset in self.WEIGHTS
                         if getattr(self, name) != 0.0]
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

    def sensor_scores(self, sky: np.ndarray) -> np.ndarray:
        """Per sensor, the scorer's value (the class docstring): its predicted stars, plus the
        weighted sky terms of the weights that are not zero."""
        score = self.predicted_stars(sky=sky)
        for w, col, offset in self._weights:
            score = score + w * (sky[:, col] - offset)
        return score

    def choose_sensor_set(self, allowed):
        sky = self.unwrapped.predicted_sky()
        stars = self._set_matrix @ self.sensor_scores(sky)
        excluded = self._set_matrix @ (sky[:, SK_EXCLUDED] > 0.5)
        size = self._set_matrix.sum(axis=1)
        candidates = np.flatnonzero(allowed)
        return int(min(candidates, key=lambda k: (-stars[k], excluded[k], -size[k], k)))

    def choose_manoeuvre(self, allowed):
        allowed = corridor_allowed(self.env, allowed, self.corridor_sigmas)
        return prefer_hold(self.manoeuvre_scores(allowed), allowed, self.margin)


__all__ = ["FixedSchedulePolicy", "GreedySkyPolicy", "RandomPolicy"]
