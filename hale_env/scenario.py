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

from .config import CONFIG_DIR, ConfigError, StrictModel, deep_merge, read_yaml_mapping
from .flight import FlightConfig

SCENARIO_DIR = CONFIG_DIR / "scenarios"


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


class LegConfig(StrictModel):
    """One leg of the route, relative to the drawn start heading and altitude."""

    duration_s: float = Field(gt=0.0)
    heading_offset_deg: float = Field(0.0, ge=-360.0, le=360.0)
    altitude_offset_m: float = Field(0.0, ge=-5000.0, le=5000.0)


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
    + attitude_weight * RMS attitude error of the interval in arcsec + cost_weight * cost)."""

    position_weight: float = Field(1.0, ge=0.0)
    attitude_weight: float = Field(0.0, ge=0.0)
    cost_weight: float = Field(0.0, ge=0.0)


class ScenarioConfig(StrictModel):
    """One environment scenario; see configs/scenarios/*.yaml."""

    name: str = "custom"
    description: str = ""
    flight: FlightConfig = Field(default_factory=FlightConfig)
    sky: Literal["night", "real"] = Field("night", description="night: no sun or moon (the paper's setting); "
                                                               "real: the sun and moon of the drawn date")
    magnitude_schedule: tuple[float, ...] | None = Field(
        None, description="the paper's fixed limiting magnitude per schedule period (its 24 h run), or None")
    schedule_period_s: float = Field(14400.0, gt=0.0)
    start: StartConfig = Field(default_factory=StartConfig)
    fixed_start_utc: dt.datetime | None = Field(None, description="a fixed start instead of the drawn date and hour")
    route: tuple[LegConfig, ...] = Field(default_factory=lambda: (LegConfig(duration_s=14400.0),), min_length=1)
    repeat_route: bool = Field(True, description="fly the legs again when they run out")
    episode_s: float = Field(14400.0, gt=0.0, le=7 * 86400.0)
    decision_interval_s: float = Field(60.0, gt=0.0, le=3600.0)
    max_active_sensors: int = Field(2, ge=1, le=3)
    manoeuvre: ManoeuvreConfig = Field(default_factory=ManoeuvreConfig)
    reward: RewardConfig = Field(default_factory=RewardConfig)
    altitude_min_m: float = Field(12000.0, ge=0.0, le=25000.0)
    altitude_max_m: float = Field(20000.0, ge=0.0, le=25000.0)
    divergence_m: float = Field(50000.0, gt=0.0, description="terminate when the horizontal error exceeds this")

    @model_validator(mode="after")
    def _check(self):
        steps = self.episode_s / self.decision_interval_s
        if abs(steps - round(steps)) > 1e-9:
            raise ValueError(f"episode_s ({self.episode_s}) must be a whole number of decision_interval_s "
                             f"({self.decision_interval_s})")
        upd = self.flight.navigator.update_interval_s
        if abs(self.decision_interval_s / upd - round(self.decision_interval_s / upd)) > 1e-9:
            raise ValueError(f"decision_interval_s must be a whole number of navigator.update_interval_s ({upd})")
        if self.altitude_min_m >= self.altitude_max_m:
            raise ValueError("altitude_min_m must be below altitude_max_m")
        if self.flight.sky_model == "background" and self.sky != "real":
            raise ValueError("flight.sky_model = 'background' needs sky = 'real'")
        return self

    @property
    def n_steps(self) -> int:
        return int(round(self.episode_s / self.decision_interval_s))


def scenario_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") and p.exists():
        return p
    candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
    if candidate.exists():
        return candidate
    known = ", ".join(sorted(q.stem for q in SCENARIO_DIR.glob("*.yaml")))
    raise ConfigError(f"unknown scenario {str(name_or_path)!r}; known scenarios: {known} (or a path to a .yaml file)")


def load_scenario(name_or_path: str | Path = "paper-night", **overrides: Any) -> ScenarioConfig:
    """The scenario of that name (configs/scenarios/NAME.yaml) or file, with overrides applied."""
    path = scenario_path(name_or_path)
    data = read_yaml_mapping(path)
    if overrides:
        data = deep_merge(data, overrides)
    return ScenarioConfig.from_dict(data, source=f"scenario {path.stem}" + (" with overrides" if overrides else ""))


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
    total = sum(leg.duration_s for leg in cfg.route)
    if cfg.repeat_route:
        t = math.fmod(t, total)
    acc = 0.0
    leg = cfg.route[-1]
    for candidate in cfg.route:
        if t < acc + candidate.duration_s:
            leg = candidate
            break
        acc += candidate.duration_s
    return (start["heading_deg"] + leg.heading_offset_deg) % 360.0, start["altitude_m"] + leg.altitude_offset_m


__all__ = ["ScenarioConfig", "StartConfig", "LegConfig", "ManoeuvreConfig", "RewardConfig", "load_scenario",
           "draw_start", "route_command", "solar_start_utc", "SCENARIO_DIR"]
