# The paper's Scheme 1 (Sec. 3.1, 5.2.1): sensor I on +Z_b for "non-refracted" stars, sensors II
# and III at 70 deg to the right and left for refracted ones.
scheme: coplanar
alpha_s_deg: 70.0
fov_deg: [3.0, 3.0, 3.0]
limiting_magnitude: [8.0, 8.0, 8.0]
noise_arcsec: 2.0
refraction:
  model: paper
  alpha_A: 1.009
