# The paper's Table 2 read the other way: "random drift 0.005 deg/h (1 sigma)" and "random bias
# 5 ug (1 sigma)" as first-order Gauss-Markov processes (bias instability) of those 1-sigma
# values, beside the constant drift 0.01 deg/h and bias 10 ug; no white noise (the table gives
# none in that reading).
# The paper gives no correlation time. tau = 1000 s: far longer than the 0.5 s update, so the
# "random" part is a wandering bias and not noise the filter averages away (tens of seconds would
# make it white noise of PSD 2 sigma^2 tau, negligible here), and far shorter than a 1 h leg, so it
# wanders several times per leg and the filter cannot learn it once and keep it (hours would make
# it indistinguishable from the constant drift). It is also the order of the correlation times
# used for navigation-grade gyros and accelerometers (PSINS's imuerrset takes TauG, TauA; Groves,
# Principles of GNSS, Inertial, and Multisensor Integrated Navigation Systems, 2nd ed., 14.2.7).
gyro:
  turn_on_bias_deg_per_h: 0.01
  bias_instability_deg_per_h: 0.005
  bias_correlation_time_s: 1000.0
  angle_random_walk_deg_per_sqrt_h: 0.0
accel:
  turn_on_bias_ug: 10.0
  bias_instability_ug: 5.0
  bias_correlation_time_s: 1000.0
  velocity_random_walk_ug_per_sqrt_hz: 0.0
rate_hz: 10.0
