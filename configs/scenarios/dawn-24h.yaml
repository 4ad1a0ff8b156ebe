# A full day through both twilights: 24 h on a racetrack (2 h legs out and back, so the aircraft
# stays near its start) from dusk (local solar 18:00) through the night, dawn, the day and the
# next dusk, at 15 km between 20 and 50 N. Real sun and moon, the sky-background model,
# exclusions, budget 2 of 3, the tactical-grade IMU of day-cruise (configs/imu/tactical.yaml). What it represents: the
# all-day endurance problem the paper is about, with the limiting magnitude following the sky
# instead of the paper's fixed schedule.
name: dawn-24h
description: 24 h from dusk through night, dawn and day, sky background, budget 2 of 3
sky: real
start:
  date_first: 2025-01-01
  date_last: 2025-12-31
  local_solar_hour: {low: 17.5, high: 18.5}
  lat_deg: {low: 20.0, high: 50.0}
  lon_deg: {low: 0.0, high: 360.0}
  heading_deg: {low: 0.0, high: 360.0}
  altitude_m: {low: 15000.0, high: 15000.0}
route:
  - {duration_s: 7200, heading_offset_deg: 0, altitude_offset_m: 0}
  - {duration_s: 7200, heading_offset_deg: 180, altitude_offset_m: 0}
episode_s: 86400
decision_interval_s: 60
max_active_sensors: 2
flight:
  sky_model: background
  navigator: {mode: corrected}
  imu: {preset: tactical}
