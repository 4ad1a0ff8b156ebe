# The held-out family: no training run sees it (agents/ trains on day-cruise only). The same
# aircraft, IMU, sensors, budget, corridor and reward as day-cruise, on another part of the sky:
# the southern hemisphere (20-50 S), the afternoon (13:00-15:30 local solar time) and eastbound
# headings (60-120 deg): the sun is again behind the aircraft (north-west of it), but the stars
# that pass the fields, the season of a date and the sun's path are others. A policy that learned day-cruise's
# sky by heart rather than the trade of stars, sun and route fails here; the README's tables
# evaluate every policy on it (seeds 100000-100029).
name: day-cruise-south
description: the held-out family - a 4 h afternoon cruise in the southern hemisphere, eastbound
sky: real
start:
  date_first: 2025-01-01
  date_last: 2025-12-31
  local_solar_hour: {low: 13.0, high: 15.5}
  lat_deg: {low: -50.0, high: -20.0}
  lon_deg: {low: 0.0, high: 360.0}
  heading_deg: {low: 60.0, high: 120.0}
  altitude_m: {low: 15000.0, high: 15000.0}
route:
  legs:
    - {duration_s: 14400, heading_offset_deg: 0, altitude_offset_m: 0}
  corridor_km: 5.0
  lag_km: 15.0
episode_s: 14400
decision_interval_s: 60
max_active_sensors: 2
reward: {position_weight: 1.0, attitude_weight: 0.01, route_weight: 1.0, cost_terms: [sun, moon, route]}
flight:
  sky_model: background
  navigator: {mode: corrected}
  imu: {preset: tactical}
