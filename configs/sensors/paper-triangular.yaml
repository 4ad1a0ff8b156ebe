# The paper's triple star sensor (Sec. 5.2.2 Scheme 2, Sec. 5.3, Table 2): three equivalent
# 3 x 3 deg sensors, boresights 70 deg from +Z_b and 120 deg apart, Hp <= 8.0, 2" (1 sigma) noise,
# refraction by the Almanac law with alpha_A = 1.009.
scheme: triangular
alpha_s_deg: 70.0
az0_deg: 0.0
fov_deg: 3.0
limiting_magnitude: 8.0
noise_arcsec: 2.0
refraction:
  model: paper
  alpha_A: 1.009
