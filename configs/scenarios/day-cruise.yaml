# By day: a 4 h straight westbound cruise at 15 km between 20 and 50 N, started mid-morning
# local solar time on a date of 2025, at a place and on a heading (240-300 deg) drawn from the
# seed, so the low morning sun is behind the aircraft. The sky-background model sets each
# sensor's limiting magnitude (M = 8.0 at night, 6.5 at 90 deg from a sun 30 deg high), the sun
# (30 deg), moon (10 deg) and horizon (10 deg) exclusion zones apply, and the power budget
# allows two of the three sensors at a time.
# What it represents: a HALE UAV's daytime leg with the tactical-grade IMU of configs/imu/tactical.yaml
# (1 deg/h turn-on drift wandering by 0.3 deg/h with tau = 300 s, 0.1 deg/sqrt(h), 300 ppm and 20"
# on both triads, 50 ug accelerometers wandering by 20 ug), whose attitude drifts arcseconds
# between star updates and whose drift the filter must keep re-learning: here how many stars the
# running sensors see, and whether one of them sits in the sun's zone, decides the navigation
# error. Over seeds 1000-1009 the best fixed pair (I+II, 1063 m) and the worst (I+III, 1889 m)
# differ by 1.8 times.
# Reward: the interval's mean horizontal error in km plus 0.01 per arcsecond of its RMS attitude
# error. The position error answers a sensor choice only after tens of minutes; the attitude
# error answers it at once, and 1" of tilt leaks g x 4.8e-6 rad into the velocity, about 8.5 m of
# position in ten minutes (g t^2 / 2), so 1" is weighted as 10 m. With the position alone, PPO
# learned to run single sensors (13 % better than the fixed schedule); with this weight, 28 %
# (both with the earlier constant-bias IMU).
# The route and its trade: the aircraft must stay within 5 km of the planned ground track and
# within 15 km of the planned position along it (a time-based corridor: at constant airspeed a lag
# once run up stays; 15 km is about four minutes late at 60 m/s). A 30 deg offset or the weave
# loses 8 m/s along the track, so the manoeuvres that make the filter's biases observable have a
# budget of about half an hour in four hours, to be spent where they pay; hold_route turns back
# to the track past 2.5 km by the aircraft's own estimate. Every interval outside the corridor
# costs as much as 1 km of mean position error (route_weight 1.0; it is in `cost`, with the
# exclusion costs). Measured over seeds 100000-100029 on StarNavManoeuvre-v0: random manoeuvres
# reach 518 m of mean error but spend 176 intervals outside (return -355), holding the route
# 922 m (-345), the greedy sky policy 735 m (-273), the information-driven manager 546 m (-187).
# Power: the budget of two sensors is the power limit; cost_power (sensor-seconds) is reported
# and not weighted.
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
