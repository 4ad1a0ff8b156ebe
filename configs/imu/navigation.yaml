# An inertial-grade (navigation-grade) IMU: the example figures of PSINS (Yan Gongmin's toolbox)
# imuerrset(eb, db, web, wdb, ...): 0.01 deg/h gyro drift, 50 ug accelerometer bias,
# 0.001 deg/sqrt(h) angle random walk, 10 ug/sqrt(Hz) velocity random walk, with 10 ppm
# scale-factor and 10 arcsec installation errors (dKGii, dKAii, dKGij, dKAij). Its correlated
# biases (sqrtR0G, TauG; sqrtR0A, TauA) are taken at half the drift and a fifth of the bias with
# tau = 1000 s. Gauss-Markov 1-sigma values: their Allan deviation peaks at 0.62 sigma near
# tau_A = 1.9 tau.
gyro:
  turn_on_bias_deg_per_h: 0.01
  bias_instability_deg_per_h: 0.005
  bias_correlation_time_s: 1000.0
  angle_random_walk_deg_per_sqrt_h: 0.001
  scale_factor_ppm: 10.0
  misalignment_arcsec: 10.0
accel:
  turn_on_bias_ug: 50.0
  bias_instability_ug: 10.0
  bias_correlation_time_s: 1000.0
  velocity_random_walk_ug_per_sqrt_hz: 10.0
  scale_factor_ppm: 10.0
  misalignment_arcsec: 10.0
rate_hz: 10.0
