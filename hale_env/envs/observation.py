"""The observation of the environments: its layout element by element (:data:`OBSERVATION_LAYOUT`,
from which the class docstring's table is generated) and :func:`observe`, which builds it from the
aircraft's own view (:class:`hale_env.onboard.OnboardModel`), never the truth."""

from __future__ import annotations

import math

import numpy as np

from .. import rotation as rot
from ..earth import radii
from ..flight import Flight, FlightRecord
from ..nav.kalman import IDX_ATT, IDX_POS
from ..onboard import OnboardModel
from ..scenario import ScenarioConfig, route_command
from ..sim.sensor_sky import SK_ELEVATION, SK_EXCLUDED, SK_MAG, SK_MOON_ANGLE, SK_SUN_ANGLE
from ..sim.star_sensor import N_SENSORS, SENSOR_NAMES
from ..units import ARCSEC, DEG

# (name, low, high, meaning)
_GLOBAL = [
    ("time_fraction", 0.0, 1.0, "time since the start / episode length"),
    ("sin_heading", -1.0, 1.0, "sin of the estimated heading psi (from North, East positive)"),
    ("cos_heading", -1.0, 1.0, "cos of the estimated heading"),
    ("pitch_rad", -0.5, 0.5, "estimated pitch theta, rad"),
    ("roll_rad", -0.8, 0.8, "estimated roll phi_r, rad"),
    ("altitude_offset", -5.0, 5.0, "(estimated altitude - 15 km) / 1 km"),
    ("sin_lat", -1.0, 1.0, "sin of the estimated latitude"),
    ("cos_lat", 0.0, 1.0, "cos of the estimated latitude"),
    ("log10_sigma_north_m", -3.0, 8.0, "log10 of the filter's 1-sigma north position error, m"),
    ("log10_sigma_east_m", -3.0, 8.0, "log10 of the filter's 1-sigma east position error, m"),
    ("log10_sigma_phi_x_arcsec", -4.0, 7.0, "log10 of the filter's 1-sigma misalignment Phi_x, arcsec"),
    ("log10_sigma_phi_y_arcsec", -4.0, 7.0, "log10 of the filter's 1-sigma misalignment Phi_y, arcsec"),
    ("log10_sigma_phi_z_arcsec", -4.0, 7.0, "log10 of the filter's 1-sigma misalignment Phi_z, arcsec"),
    ("sun_elevation_rad", -math.pi / 2, math.pi / 2, "sun elevation at the estimated position, rad (-pi/2: no sun)"),
    ("moon_elevation_rad", -math.pi / 2, math.pi / 2, "moon elevation (topocentric), rad (-pi/2: no moon)"),
    ("moon_illuminated_fraction", 0.0, 1.0, "illuminated fraction of the moon (0 without a moon)"),
    ("route_heading_offset_rad", -math.pi, math.pi, "route heading - estimated heading, wrapped, rad"),
    ("route_altitude_offset", -10.0, 10.0, "(route altitude - estimated altitude) / 1 km"),
]
_PER_SENSOR = [
    ("sun_angle", 0.0, 1.0, "angle of the boresight from the sun / pi (1: no sun)"),
    ("moon_angle", 0.0, 1.0, "angle of the boresight from the moon / pi (1: no moon)"),
    ("elevation_rad", -math.pi / 2, math.pi / 2, "boresight elevation above the horizon, rad"),
    ("limiting_magnitude", -2.0, 12.0, "predicted limiting magnitude of the sensor (sky background)"),
    ("excluded", 0.0, 1.0, "1 if the sensor is predicted inside a sun, moon or horizon exclusion zone"),
    ("log1p_predicted_stars", 0.0, 9.0, "log(1 + catalogue stars predicted in the field at the estimated attitude "
                                         "and the predicted limiting magnitude; 0 if excluded)"),
    ("stars_last", 0.0, 100.0, "mean stars the sensor saw per update in the last interval"),
    ("on_last", 0.0, 1.0, "1 if the sensor ran in the last interval"),
]
_TAIL = [
    ("log1p_nis_last", 0.0, 20.0, "log(1 + mean normalised innovation squared per measurement, last interval)"),
    ("star_update_fraction_last", 0.0, 1.0, "fraction of the last interval's updates with at least one star"),
]
OBSERVATION_LAYOUT = (_GLOBAL + [(f"sensor_{SENSOR_NAMES[j]}_{name}", lo, hi, f"sensor {SENSOR_NAMES[j]}: {doc}")
                                 for j in range(N_SENSORS) for name, lo, hi, doc in _PER_SENSOR] + _TAIL)
N_OBS = len(OBSERVATION_LAYOUT)
INDEX = {name: k for k, (name, *_rest) in enumerate(OBSERVATION_LAYOUT)}
SENSOR_BLOCK = len(_GLOBAL)  # the first element of sensor I's block
PER_SENSOR = {name: k for k, (name, *_rest) in enumerate(_PER_SENSOR)}
LOW = np.array([lo for _, lo, _, _ in OBSERVATION_LAYOUT], dtype=np.float32)
HIGH = np.array([hi for _, _, hi, _ in OBSERVATION_LAYOUT], dtype=np.float32)


def layout_table(rows=OBSERVATION_LAYOUT) -> str:
    """The layout as the reStructuredText table of the environments' docstring."""
    lines = ["    ====  ==============================  ===============  ==========================================",
             "    idx   name                            range            meaning",
             "    ====  ==============================  ===============  =========================================="]
    for k, (name, lo, hi, doc) in enumerate(rows):
        lines.append(f"    {k:<4}  {name:<30}  [{lo:.3g}, {hi:.3g}]".ljust(70) + f" {doc}")
    lines.append(lines[0])
    return "\n".join(lines)


def observe(onboard: OnboardModel, flight: Flight, scenario: ScenarioConfig, start: dict,
            last: FlightRecord | None) -> np.ndarray:
    """The observation now: the estimate and its covariance, time, the sun and moon seen through the
    estimated attitude and position, the route, per sensor the predicted sky and stars, and the
    last interval's stars and innovations (``last``, None before the first step)."""
    frames = onboard.frames(flight)
    lat, h, C_n_b, C_i_b = frames.lat, frames.h, frames.C_n_b, frames.C_i_b
    psi, theta, phi_r = rot.euler_from_C_n_b(C_n_b)
    sun, moon, frac = onboard.sun_moon(flight, frames)
    sky = onboard.sky(flight, frames=frames)
    R_M, R_N = radii(lat)
    R_M, R_N = R_M + h, R_N + h
    P = flight.P
    G = INDEX
    obs = np.zeros(N_OBS)
    obs[G["time_fraction"]] = min(flight.time / scenario.episode_s, 1.0)
    obs[G["sin_heading"]], obs[G["cos_heading"]] = math.sin(psi), math.cos(psi)
    obs[G["pitch_rad"]], obs[G["roll_rad"]] = theta, phi_r
    obs[G["altitude_offset"]] = (h - 15000.0) / 1000.0
    obs[G["sin_lat"]], obs[G["cos_lat"]] = math.sin(lat), math.cos(lat)
    obs[G["log10_sigma_north_m"]] = math.log10(max(math.sqrt(max(P[IDX_POS, IDX_POS], 0.0)) * R_M, 1e-3))
    obs[G["log10_sigma_east_m"]] = math.log10(max(math.sqrt(max(P[IDX_POS + 1, IDX_POS + 1], 0.0)) * R_N * math.cos(lat), 1e-3))
    for k, axis in enumerate("xyz"):
        s = math.sqrt(max(P[IDX_ATT + k, IDX_ATT + k], 0.0)) / ARCSEC
        obs[G[f"log10_sigma_phi_{axis}_arcsec"]] = math.log10(max(s, 1e-4))
    up = frames.zeta_i
    obs[G["sun_elevation_rad"]] = math.asin(float(np.clip(sun @ up, -1, 1))) if sun.any() else -math.pi / 2
    obs[G["moon_elevation_rad"]] = math.asin(float(np.clip(moon @ up, -1, 1))) if moon.any() else -math.pi / 2
    obs[G["moon_illuminated_fraction"]] = frac
    route_heading, route_alt = route_command(scenario, flight.time, start)
    obs[G["route_heading_offset_rad"]] = float(rot.wrap_pi(route_heading * DEG - psi))
    obs[G["route_altitude_offset"]] = (route_alt - h) / 1000.0
    predicted = onboard.predicted_stars(C_i_b, sky)
    p = PER_SENSOR
    for j in range(N_SENSORS):
        base = SENSOR_BLOCK + j * len(_PER_SENSOR)
        obs[base + p["sun_angle"]] = sky[j, SK_SUN_ANGLE] / math.pi
        obs[base + p["moon_angle"]] = sky[j, SK_MOON_ANGLE] / math.pi
        obs[base + p["elevation_rad"]] = sky[j, SK_ELEVATION]
        obs[base + p["limiting_magnitude"]] = sky[j, SK_MAG]
        obs[base + p["excluded"]] = sky[j, SK_EXCLUDED]
        obs[base + p["log1p_predicted_stars"]] = math.log1p(float(predicted[j]))
        if last is not None:
            obs[base + p["stars_last"]] = float(last.stars[:, j].mean())
            obs[base + p["on_last"]] = float(last.sensor_on[:, j].any())
    if last is not None:
        n_meas = max(int(last.measurements.sum()) + len(last), 1)
        obs[G["log1p_nis_last"]] = math.log1p(float(last.nis.sum()) / n_meas)
        obs[G["star_update_fraction_last"]] = float(np.mean(last.stars.sum(axis=1) > 0))
    obs = obs.astype(np.float32)
    if not np.all(np.isfinite(obs)):
        raise FloatingPointError(f"non-finite observation elements: "
                                 f"{[OBSERVATION_LAYOUT[k][0] for k in np.flatnonzero(~np.isfinite(obs))]}")
    return obs


__all__ = ["OBSERVATION_LAYOUT", "N_OBS", "INDEX", "LOW", "HIGH", "SENSOR_BLOCK", "PER_SENSOR", "layout_table",
           "observe"]
