# A tactical-grade IMU (Groves, Principles of GNSS, Inertial, and Multisensor Integrated
# Navigation Systems, 2nd ed., Sec. 4.4: tactical-grade gyro biases of about 1-100 deg/h, angle
# random walk of order 0.1 deg/sqrt(h), scale-factor and cross-coupling errors of 1e-4-1e-3),
# at the good end of that range for the gyros, with navigation-class accelerometers of 50 ug:
# 1 deg/h turn-on drift, a bias instability of 0.3 deg/h with tau = 300 s (a third of the
# turn-on figure, wandering several times an hour), 0.1 deg/sqrt(h), 300 ppm and 20 arcsec on
# both triads, 0.5 deg/h/g g-sensitivity; accelerometers 50 ug turn-on, 20 ug instability
# (tau = 300 s), 16 ug/sqrt(Hz) (~50 ug per 0.1 s sample).
# The day-cruise and dawn-24h scenarios fly it: its attitude drifts arcseconds between star
# updates, its drift wanders so that the filter must keep re-observing it, and a 90 deg turn
# misreads the heading by 97" through the scale factor.
gyro:
  turn_on_bias_deg_per_h: 1.0
  bias_instability_deg_per_h: 0.3
  bias_correlation_time_s: 300.0
  angle_random_walk_deg_per_sqrt_h: 0.1
  scale_factor_ppm: 300.0
  misalignment_arcsec: 20.0
  g_sensitivity_deg_per_h_per_g: 0.5
accel:
  turn_on_bias_ug: 50.0
  bias_instability_ug: 20.0
  bias_correlation_time_s: 300.0
  velocity_random_walk_ug_per_sqrt_hz: 16.0
  scale_factor_ppm: 300.0
  misalignment_arcsec: 20.0
rate_hz: 10.0
