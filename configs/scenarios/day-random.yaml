# The randomised daytime family the learned agents may train on (the issue's "any heading, hour,
# latitude, season"): the aircraft, IMU, sensors, budget, corridor and reward of day-cruise, started
# at any hour between 08:00 and 16:00 local solar time on any date of 2025, anywhere between 20 S
# and 60 N, on any heading. It contains day-cruise (20-50 N, 08:30-11:00, headings 240-300) and
# leaves out the held-out family day-cruise-south (20-50 S), which no training run may see: a
# policy trained here has met the low winter sun, the sun overhead in the tropics, the sun ahead
# and abeam, and skies day-cruise never shows, but not the southern mid-latitudes.
name: day-random
description: randomised daytime family for training - any heading, hour 08-16, 20 S to 60 N, any date
sky: real
start:
  date_first: 2025-01-01
  date_last: 2025-12-31
  local_solar_hour: {low: 8.0, high: 16.0}
  lat_deg: {low: -20.0, high: 60.0}
  lon_deg: {low: 0.0, high: 360.0}
  heading_deg: {low: 0.0, high: 360.0}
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
