# An industrial MEMS IMU of the class of Analog Devices' ADIS16488A (data sheet: in-run bias
# stability 5.1 deg/h and 0.07 mg, angle random walk 0.26 deg/sqrt(h), velocity random walk
# 0.029 m/s/sqrt(h) = 49 ug/sqrt(Hz), misalignment +-0.05 deg, linear-acceleration effect on the
# gyro bias 0.009 deg/s/g), the in-run figures taken as Gauss-Markov 1-sigma values with
# tau = 200 s. Turn-on: the residual after a pre-flight calibration, 36 deg/h (0.01 deg/s) and
# 1 mg (the raw turn-on repeatability is tens of times larger); scale factor 1000 ppm (the data
# sheet's +-0.5 % is a maximum), misalignment 180 arcsec (0.05 deg), g-sensitivity 30 deg/h/g.
# With stars at 2 Hz the gyro drift is learned in seconds; the horizontal accelerometer bias
# leaves a Schuler-limited position error of the order of R x 1 mg / g = 6 km between turns.
gyro:
  turn_on_bias_deg_per_h: 36.0
  bias_instability_deg_per_h: 5.1
  bias_correlation_time_s: 200.0
  angle_random_walk_deg_per_sqrt_h: 0.26
  scale_factor_ppm: 1000.0
  misalignment_arcsec: 180.0
  g_sensitivity_deg_per_h_per_g: 30.0
accel:
  turn_on_bias_ug: 1000.0
  bias_instability_ug: 70.0
  bias_correlation_time_s: 200.0
  velocity_random_walk_ug_per_sqrt_hz: 49.0
  scale_factor_ppm: 1000.0
  misalignment_arcsec: 180.0
rate_hz: 10.0
