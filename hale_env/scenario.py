"""Scenarios: what an environment episode represents (configs/scenarios/*.yaml).

A scenario fixes the aircraft and its navigator (a :class:`~hale_env.flight.FlightConfig`), the
sky (night without sun and moon, or the real sky of a date from the ephemeris), how the start
is drawn from the seed (date, time of day, place, heading), the route, the decision interval, the
episode length, the sensor power budget, the reward and the termination bounds.

``load_scenario("day-cruise", **overrides)`` reads ``configs/scenarios/day-cruise.yaml`` (or any
path) and applies dotted or nested overrides (``max_active_sensors=3``,
``flight={"navigator": {"mode": "uncorrected"}}``); an unknown key or a bad value is a
:class:`~hale_env.config.ConfigError` that names it.
"""

from __future__ import annotations

import datetime as dt
import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import Field, model_validator

from .config import CONFIG_DIR, ConfigError, StrictModel, deep_merge, excerpt, read_yaml_mapping
from .flight import FlightConfig
from .sky.ephemeris import DE421_FIRST_UTC, DE421_LAST_UTC

SCENARIO_DIR = CONFIG_DIR / "scenarios"
HP_BRIGHTEST = -1.5  # brighter than the catalogue's brightest star (Sirius, Hp -1.09): a cut above it sees none
CATALOG_MIN_CUT = 8.0  # the catalogue is loaded to the sensors' faintest limit, and at least to this (StarSensors)


class RangeDeg(StrictModel):
    """A closed interval [low, high]."""

    low: float
    high: float

    @model_validator(mode="after")
    def _ordered(self):
        if not self.low <= self.high:
            raise ValueError(f"low ({self.low}) must not exceed high ({self.high})")
        return self

    def draw(self, rng: np.random.Generator) -> float:
        return float(self.low if self.low == self.high else rng.uniform(self.low, self.high))


class StartConfig(StrictModel):
    """How the start of an episode is drawn from its seed (each range may be a single value)."""

    date_first: dt.date = dt.date(2025, 1, 1)
    date_last: dt.date = dt.date(2025, 12, 31)
    local_solar_hour: RangeDeg = RangeDeg(low=9.0, high=11.0)
    lat_deg: RangeDeg = RangeDeg(low=20.0, high=50.0)
    lon_deg: RangeDeg = RangeDeg(low=0.0, high=360.0)
    heading_deg: RangeDeg = RangeDeg(low=0.0, high=360.0)
    altitude_m: RangeDeg = RangeDeg(low=15000.0, high=15000.0)

    @model_validator(mode="after")
    def _check(self):
        if self.date_last < self.date_first:
            raise ValueError("date_last must not be before date_first")
        if not (1900 <= self.date_first.year and self.date_last.year <= 2049):
            raise ValueError("dates must lie in 1900-2049 (the DE421 ephemeris)")
        for name, lo, hi in (("local_solar_hour", 0.0, 24.0), ("lat_deg", -80.0, 80.0), ("lon_deg", -360.0, 360.0),
                             ("heading_deg", -360.0, 720.0), ("altitude_m", 12000.0, 20000.0)):
            r = getattr(self, name)
            if r.low < lo or r.high > hi:
                raise ValueError(f"{name} must lie within [{lo}, {hi}], got [{r.low}, {r.high}]")
        return self


EPISODE_MAX_S = 7 * 86400.0  # the longest episode


class LegConfig(StrictModel):
    """One leg of the route, relative to the drawn start heading and altitude."""

    duration_s: float = Field(gt=0.0, le=EPISODE_MAX_S, description="at most the longest episode (a leg that "
                                                                     "outlasts the episode is flown to its end)")
    heading_offset_deg: float = Field(0.0, ge=-360.0, le=360.0)
    altitude_offset_m: float = Field(0.0, ge=-5000.0, le=5000.0)


class RouteConfig(StrictModel):
    """The route: its legs (a bare list of legs is read as ``legs``) and the corridor that moves
    with the planned position (hale_env.envs.route): at most ``corridor_km`` across the planned
    ground track and, if ``lag_km`` is set, at most ``lag_km`` behind or ahead of the planned
    position (a time-based corridor: the aircraft flies at constant airspeed, so a lag once run up
    stays). ``cost_route`` is the fraction of an interval the truth spends outside it; no corridor
    (None): ``cost_route`` is 0 and ``hold_route`` never turns back to the track."""

    legs: tuple[LegConfig, ...] = Field(default_factory=lambda: (LegConfig(duration_s=14400.0),), min_length=1)
    corridor_km: float | None = Field(None, gt=0.0, le=1000.0, description="half-width of the corridor, km")
    lag_km: float | None = Field(None, gt=0.0, le=10000.0, description="the most behind or ahead of the planned "
                                                                        "position, km (None: no limit)")

    @model_validator(mode="after")
    def _lag_needs_corridor(self):
        if self.lag_km is not None and self.corridor_km is None:
            raise ValueError("route.lag_km needs route.corridor_km")
        return self

    @model_validator(mode="before")
    @classmethod
    def _legs_alone(cls, data):
        return {"legs": data} if isinstance(data, (list, tuple)) else data


COST_TERMS = ("sun", "moon", "horizon", "route", "power")  # the costs a scenario may sum into ``cost``

# Each of the reward's weights is at most REWARD_WEIGHT_MAX, so that no reward and no return can
# overflow. Over one interval, by the configuration's own bounds: the mean horizontal error is below
# divergence_m <= 2e4 km (an interval whose error passes it ends the episode; its reward is checked
# finite like every other); the RMS attitude error is below sqrt(3) x 180 deg = 1.2e6 arcsec (each
# Euler-angle error is within +-180 deg); cost_power is at most 3 sensors x decision_interval_s
# <= 3600 s = 10 800 sensor-seconds, cost_route at most 1, and cost at most 3 + 3 + 3 + 1 + 10 800
# (sun, moon and horizon summed over the 3 sensors, route, power). So |reward| <= 1e6 x (2e4 +
# 1.2e6 + 1.1e4 + 1 + 1.1e4) < 1.3e12, and over the longest episode (7 days of decisions at least
# one IMU sample, 1 ms, apart: 6.05e8 of them) |return| < 8e20, far inside float32 (3.4e38, the
# learners' buffers). A weight of a million (km of error per arcsecond, say) is past any use.
REWARD_WEIGHT_MAX = 1e6


class ManoeuvreConfig(StrictModel):
    """The manoeuvre primitives (see the environment's docstring)."""

    heading_offset_deg: float = Field(30.0, gt=0.0, le=90.0)
    weave_amplitude_deg: float = Field(30.0, gt=0.0, le=90.0)
    weave_period_s: float = Field(240.0, gt=0.0, le=3600.0)
    altitude_step_m: float = Field(500.0, gt=0.0, le=4000.0)
    bank_max_deg: float = Field(10.0, gt=0.0, le=30.0)
    pitch_max_deg: float = Field(2.0, gt=0.0, le=10.0)
    roll_rate_deg_s: float = Field(1.0, gt=0.0, le=10.0)
    pitch_rate_deg_s: float = Field(0.1, gt=0.0, le=5.0)


class RewardConfig(StrictModel):
    """reward = -(position_weight * mean horizontal error of the interval in km
    + attitude_weight * RMS attitude error of the interval in arcsec + cost_weight * cost
    + route_weight * cost_route + power_weight * cost_power); ``cost`` sums the costs named by
    ``cost_terms`` (of sun, moon, horizon, route, power; each is also in ``info`` alone)."""

    position_weight: float = Field(1.0, ge=0.0, le=REWARD_WEIGHT_MAX,
                                   description="per km of mean horizontal error (at most REWARD_WEIGHT_MAX, so "
                                               "that no return overflows: see there)")
    attitude_weight: float = Field(0.0, ge=0.0, le=REWARD_WEIGHT_MAX,
                                   description="per arcsecond of RMS attitude error (at most REWARD_WEIGHT_MAX)")
    cost_weight: float = Field(0.0, ge=0.0, le=REWARD_WEIGHT_MAX,
                               description="per unit of cost (at most REWARD_WEIGHT_MAX)")
    route_weight: float = Field(0.0, ge=0.0, le=REWARD_WEIGHT_MAX,
                                description="per unit of cost_route (the fraction of the interval spent outside "
                                            "the corridor; at most REWARD_WEIGHT_MAX)")
    power_weight: float = Field(0.0, ge=0.0, le=REWARD_WEIGHT_MAX,
                                description="per sensor-second run (cost_power; at most REWARD_WEIGHT_MAX)")
    cost_terms: tuple[Literal[COST_TERMS], ...] = Field(
        ("sun", "moon"), description="the costs that ``cost`` sums")

    @model_validator(mode="after")
    def _distinct(self):
        if len(set(self.cost_terms)) != len(self.cost_terms):
            raise ValueError(f"cost_terms {list(self.cost_terms)} names a cost twice")
        return self


class ScenarioConfig(StrictModel):
    """One environment scenario; see configs/scenarios/*.yaml."""

    name: str = "custom"
    description: str = ""
    flight: FlightConfig = Field(default_factory=FlightConfig)
    sky: Literal["night", "real"] = Field("night", description="night: no sun or moon (the paper's setting); "
                                                               "real: the sun and moon of the drawn date")
    magnitude_schedule: tuple[float, ...] | None = Field(
        None, min_length=1, description="the paper's fixed limiting magnitude per schedule period (its 24 h run), "
                                        "or None")
    schedule_period_s: float = Field(14400.0, gt=0.0, le=EPISODE_MAX_S,
                                     description="at most the longest episode (one period covers it)")
    start: StartConfig = Field(default_factory=StartConfig)
    fixed_start_utc: dt.datetime | None = Field(None, description="a fixed start instead of the drawn date and hour")
    route: RouteConfig = Field(default_factory=RouteConfig)
    repeat_route: bool = Field(True, description="fly the legs again when they run out")
    episode_s: float = Field(14400.0, gt=0.0, le=EPISODE_MAX_S)
    decision_interval_s: float = Field(60.0, gt=0.0, le=3600.0)
    max_active_sensors: int = Field(2, ge=1, le=3)
    manoeuvre: ManoeuvreConfig = Field(default_factory=ManoeuvreConfig)
    reward: RewardConfig = Field(default_factory=RewardConfig)
    altitude_min_m: float = Field(12000.0, ge=0.0, le=25000.0)
    altitude_max_m: float = Field(20000.0, ge=0.0, le=25000.0)
    n_trackers: int = Field(0, ge=0, le=2, description="gimballed star trackers the pointing task "
                                                       "(hale_env/StarTrack-v0) commands: 0 (the StarNav ids), 1 or 2; "
                                                       "it sets flight.trackers.n")
    track_candidates: int = Field(10, ge=1, le=32, description="candidate stars listed per tracker at each decision "
                                                              "(the pointing task's K: its action is keep or one of K)")
    divergence_m: float = Field(50000.0, gt=0.0, le=2.0e7,
                                description="terminate when the horizontal error exceeds this; at most half the "
                                            "Earth's circumference (20 000 km), past which no bound is one")

    @model_validator(mode="before")
    @classmethod
    def _trackers_from_scenario(cls, data):
        """``n_trackers`` is the scenario's key for ``flight.trackers.n``: given, it is copied
        there (a flight.trackers.n that says otherwise is an error naming both)."""
        if not isinstance(data, dict) or "n_trackers" not in data:
            return data
        n = data["n_trackers"]
        flight = data.get("flight")
        flight = dict(flight) if isinstance(flight, dict) else ({} if flight is None else flight)
        if not isinstance(flight, dict):  # a FlightConfig object: checked after validation
            return data
        trackers = flight.get("trackers")
        trackers = dict(trackers) if isinstance(trackers, dict) else ({} if trackers is None else trackers)
        if not isinstance(trackers, dict):
            return data
        if "n" in trackers and trackers["n"] != n:
            raise ValueError(f"n_trackers = {n!r} but flight.trackers.n = {trackers['n']!r}: give one (n_trackers "
                             "sets flight.trackers.n)")
        trackers["n"] = n
        flight["trackers"] = trackers
        return {**data, "flight": flight}

    @model_validator(mode="after")
    def _check(self):
        if self.n_trackers != self.flight.trackers.n:
            raise ValueError(f"n_trackers = {self.n_trackers} but flight.trackers.n = {self.flight.trackers.n}: give "
                             "one (n_trackers sets flight.trackers.n)")
        steps = self.episode_s / self.decision_interval_s
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"episode_s ({self.episode_s}) must be a whole number of decision_interval_s "
                             f"({self.decision_interval_s})")
        upd = self.flight.navigator.update_interval_s
        if abs(self.decision_interval_s / upd - round(self.decision_interval_s / upd)) > 1e-9:
            raise ValueError(f"decision_interval_s must be a whole number of navigator.update_interval_s ({upd})")
        if "route" in self.reward.cost_terms and self.route.corridor_km is None:
            raise ValueError("reward.cost_terms names route but the route has no corridor (route.corridor_km)")
        if self.reward.route_weight > 0.0 and self.route.corridor_km is None:
            raise ValueError("reward.route_weight > 0 but the route has no corridor (route.corridor_km)")
        if self.altitude_min_m >= self.altitude_max_m:
            raise ValueError("altitude_min_m must be below altitude_max_m")
        if self.flight.sky_model == "background" and self.sky != "real":
            raise ValueError("flight.sky_model = 'background' needs sky = 'real'")
        alt = self.start.altitude_m
        if not (self.altitude_min_m <= alt.low and alt.high <= self.altitude_max_m):
            raise ValueError(f"start.altitude_m [{alt.low}, {alt.high}] must lie inside the altitude envelope "
                             f"[altitude_min_m, altitude_max_m] = [{self.altitude_min_m}, {self.altitude_max_m}]")
        if self.magnitude_schedule is not None:
            cut = max(max(self.flight.sensors.limiting_magnitude), CATALOG_MIN_CUT)
            for k, m in enumerate(self.magnitude_schedule):
                if not HP_BRIGHTEST <= m <= cut:
                    raise ValueError(f"magnitude_schedule[{k}] = {m} must lie within the catalogue's magnitudes "
                                     f"[{HP_BRIGHTEST}, {cut}] (Hp; the cut is the sensors' faintest limit, at "
                                     f"least {CATALOG_MIN_CUT})")
        if self.fixed_start_utc is not None:
            t0 = self.fixed_start_utc
            t0 = t0.replace(tzinfo=dt.timezone.utc) if t0.tzinfo is None else t0.astimezone(dt.timezone.utc)
            end = t0 + dt.timedelta(seconds=self.episode_s + self.decision_interval_s)
            if not (DE421_FIRST_UTC <= t0 and end < DE421_LAST_UTC):
                raise ValueError(f"fixed_start_utc = {t0.isoformat()} with episode_s = {self.episode_s} must lie "
                                 f"inside the ephemeris, {DE421_FIRST_UTC.date()} to {DE421_LAST_UTC.date()}")
        return self

    @property
    def n_steps(self) -> int:
        return int(round(self.episode_s / self.decision_interval_s))


def scenario_path(name_or_path: str | Path) -> Path:
    """The YAML file of a scenario name (configs/scenarios/NAME.yaml) or path; a ConfigError
    that says what is wrong otherwise."""
    if not isinstance(name_or_path, (str, Path)) or not str(name_or_path).strip():
        raise ConfigError(f"scenario must be a scenario name, a path to a .yaml file or a ScenarioConfig, "
                          f"got {excerpt(name_or_path, 120)}")
    p = Path(name_or_path)
    try:
        if p.is_dir():
            raise ConfigError(f"scenario {excerpt(str(name_or_path), 120)} is a folder; give a scenario name or a "
                              f".yaml file")
        if p.suffix in (".yaml", ".yml"):
            if not p.is_file():
                raise ConfigError(f"scenario file {excerpt(str(p), 120)} does not exist")
            return p
        candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
        if candidate.exists():
            return candidate
    except OSError as exc:  # a name no file system takes (too long, a NUL byte)
        raise ConfigError(f"scenario {excerpt(str(name_or_path), 120)}: not a name or a path "
                          f"({exc.strerror})") from None
    known = ", ".join(sorted(q.stem for q in SCENARIO_DIR.glob("*.yaml")))
    raise ConfigError(f"unknown scenario {excerpt(str(name_or_path), 120)}; known scenarios: {known} (or a path to "
                      f"a .yaml file)")


def load_scenario(name_or_path: str | Path = "paper-night", **overrides: Any) -> ScenarioConfig:
    """The scenario of that name (configs/scenarios/NAME.yaml) or file, with overrides applied; an
    error names the file."""
    path = scenario_path(name_or_path)
    data = read_yaml_mapping(path, what="a scenario (a mapping of its keys, configs/scenarios/*.yaml)")
    if overrides:
        data = deep_merge(data, overrides)
    return ScenarioConfig.from_dict(data, source=f"scenario {path}" + (" with overrides" if overrides else ""))


# what a key that is not a scenario key but is often given as one is
_NOT_SCENARIO_KEYS = {
    "action_family": "fixed by the environment id (hale_env/StarNav-v0: sensors, hale_env/StarNavManoeuvre-v0: "
                     "manoeuvre, hale_env/StarNavJoint-v0: joint); choose the id instead",
    "scenario": "the scenario itself (--scenario NAME or PATH), not one of its keys",
    "render_mode": "an argument of gymnasium.make, not a scenario key",
    "max_episode_steps": "an argument of gymnasium.make (its TimeLimit), not a scenario key; the scenario's "
                         "episode_s sets the episode's length",
    "disable_env_checker": "an argument of gymnasium.make, not a scenario key",
    "num_envs": "an argument of gymnasium.make_vec, not a scenario key",
    "autoreset_mode": "an argument of the vector environment, not a scenario key",
}


def check_override_key(key: str) -> None:
    """A ConfigError unless ``key`` (an override's, dotted for a nested one:
    ``flight.navigator.mode``) starts with a key of :class:`ScenarioConfig`; it says what a
    gymnasium.make argument or the id's action family is when one is given as an override (passed
    on to ``gymnasium.make``, it would change the run instead of the scenario, or fail there).
    The rest of a dotted key is checked when the scenario is validated."""
    head = key.split(".", 1)[0].strip() if isinstance(key, str) else key
    if head in ScenarioConfig.model_fields:
        return
    why = _NOT_SCENARIO_KEYS.get(head) if isinstance(head, str) else None
    if why is None:
        why = f"not a scenario key; the scenario keys: {', '.join(ScenarioConfig.model_fields)}"
    raise ConfigError(f"override {excerpt(head, 80)}: {why}")


def solar_start_utc(date: dt.date, lon_deg: float, local_solar_hour: float) -> dt.datetime:
    """The UTC instant at which the mean solar time at longitude lon is local_solar_hour."""
    utc_hour = (local_solar_hour - lon_deg / 15.0) % 24.0
    base = dt.datetime(date.year, date.month, date.day, tzinfo=dt.timezone.utc)
    return base + dt.timedelta(hours=utc_hour)


def draw_start(cfg: ScenarioConfig, rng: np.random.Generator) -> dict:
    """The start of one episode: utc, lat_deg, lon_deg, heading_deg, altitude_m."""
    s = cfg.start
    days = (s.date_last - s.date_first).days
    date = s.date_first + dt.timedelta(days=int(rng.integers(0, days + 1)))
    lat = s.lat_deg.draw(rng)
    lon = s.lon_deg.draw(rng) % 360.0
    hour = s.local_solar_hour.draw(rng)
    heading = s.heading_deg.draw(rng) % 360.0
    alt = s.altitude_m.draw(rng)
    utc = cfg.fixed_start_utc or solar_start_utc(date, lon, hour)
    if utc.tzinfo is None:
        utc = utc.replace(tzinfo=dt.timezone.utc)
    return {"utc": utc, "lat_deg": lat, "lon_deg": lon, "heading_deg": heading, "altitude_m": alt}


def route_command(cfg: ScenarioConfig, t: float, start: dict) -> tuple[float, float]:
    """The route's (heading_deg, altitude_m) at time t since the start."""
    legs = cfg.route.legs
    total = sum(leg.duration_s for leg in legs)
    if cfg.repeat_route:
        t = math.fmod(t, total)
    acc = 0.0
    leg = legs[-1]
    for candidate in legs:
        if t < acc + candidate.duration_s:
            leg = candidate
            break
        acc += candidate.duration_s
    return (start["heading_deg"] + leg.heading_offset_deg) % 360.0, start["altitude_m"] + leg.altitude_offset_m


__all__ = ["ScenarioConfig", "StartConfig", "LegConfig", "RouteConfig", "COST_TERMS", "ManoeuvreConfig", "RewardConfig", "load_scenario",
           "check_override_key", "draw_start", "route_command", "solar_start_utc", "SCENARIO_DIR", "REWARD_WEIGHT_MAX",
           "EPISODE_MAX_S"]
