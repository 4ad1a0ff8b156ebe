# The pointing task by night (hale_env/StarTrack-v0): day-cruise's aircraft, IMU (configs/imu/
# tactical.yaml), sky, route, corridor and reward, with one gimballed narrow-field tracker
# (configs/sensors/tracker-astro-inertial.yaml) in place of the three wide-field sensors, which do
# not fly. A decision every 10 s: keep the present star, or slew to one of the K = 10 candidates
# the aircraft's own model lists (hale_env/envs/pointing.py). A slew and its settle take some 2-12 s
# with no measurement (median 6 s between two detected stars), so a slew's cost and its benefit
# fall in different decisions. One star gives two measurements across its line of sight and none
# about it: the filter learns the third attitude axis only from a second star far from the first.
# The episode is day-cruise's first hour (360 decisions), where the choice of stars sets how fast
# the filter's attitude, and through it the position, settles from the start's errors.
# Reward: as day-cruise's, the interval's mean horizontal error in km plus 0.01 per arcsecond of
# its RMS attitude error, plus the route's cost (an interval outside the corridor weighs as 1 km).
name: night-track
description: a 1 h night cruise with one gimballed star tracker, sky background, exclusions
sky: real
start:
  date_first: 2025-01-01
  date_last: 2025-12-31
  local_solar_hour: {low: 20.0, high: 23.0}
  lat_deg: {low: 20.0, high: 50.0}
  lon_deg: {low: 0.0, high: 360.0}
  heading_deg: {low: 240.0, high: 300.0}
  altitude_m: {low: 15000.0, high: 15000.0}
route:
  legs:
    - {duration_s: 14400, heading_offset_deg: 0, altitude_offset_m: 0}
  corridor_km: 5.0
  lag_km: 15.0
episode_s: 3600
decision_interval_s: 10
n_trackers: 1
track_candidates: 10
reward: {position_weight: 1.0, attitude_weight: 0.01, route_weight: 1.0, cost_terms: [sun, moon, route]}
flight:
  sky_model: background
  navigator: {mode: corrected}
  imu: {preset: tactical}
  trackers: {preset: astro-inertial, wide_field_sensors: false}
