# By day: a 4 h straight westbound cruise at 15 km between 20 and 50 N, started mid-morning
# local solar time on a date of 2025, at a place and on a heading (240-300 deg) drawn from the
# seed, so the low morning sun is behind the aircraft. The sky-background model sets each
# sensor's limiting magnitude (M = 8.0 at night, 6.5 at 90 deg from a sun 30 deg high), the sun
# (30 deg), moon (10 deg) and horizon (10 deg) exclusion zones apply, and the power budget
# allows two of the three sensors at a time.
# What it represents: a HALE UAV's daytime leg with a tactical-grade IMU (1 deg/h gyro bias,
# 0.1 deg/sqrt(h) angle random walk, i.e. 20 deg/h per 0.1 s sample, 50 ug accelerometers), whose
# attitude drifts arcseconds between star updates: here how many stars the running sensors see,
# and whether one of them sits in the sun's zone, decides the navigation error. Over 10 seeds the
# best fixed pair (I+II, away from the sun) and the worst (I+III) differ by about 3 times.
# Reward: the interval's mean horizontal error in km plus 0.01 per arcsecond of its RMS attitude
# error. The position error answers a sensor choice only after tens of minutes; the attitude
# error answers it at once, and 1" of tilt leaks g x 4.8e-6 rad into the velocity, about 8.5 m of
# position in ten minutes (g t^2 / 2), so 1" is weighted as 10 m. With the position alone, PPO
# learned to run single sensors (13 % better than the fixed schedule); with this weight, 28 %.
name: day-cruise
description: a 4 h daytime cruise, sky background, exclusions, budget 2 of 3
sky: real
start:
  date_first: 2025-01-01
  date_last: 2025-12-31
  local_solar_hour: {low: 8.5, high: 11.0}
  lat_deg: {low: 20.0, high: 50.0}
  lon_deg: {low: 0.0, high: 360.0}
  heading_deg: {low: 240.0, high: 300.0}
  altitude_m: {low: 15000.0, high: 15000.0}
route:
  - {duration_s: 14400, heading_offset_deg: 0, altitude_offset_m: 0}
episode_s: 14400
decision_interval_s: 60
max_active_sensors: 2
reward: {position_weight: 1.0, attitude_weight: 0.01}
flight:
  sky_model: background
  navigator: {mode: corrected}
  imu:
    gyro_bias_deg_per_h: 1.0
    gyro_noise_deg_per_h: 20.0
    accel_bias_ug: 50.0
    accel_noise_ug: 50.0
