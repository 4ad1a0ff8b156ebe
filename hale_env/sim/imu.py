"""The IMU and altimeter error models (paper Table 2; SPEC 3.3, A14, A17).

Gyro and accelerometer: a constant bias per axis, drawn once per flight from N(0, sigma_bias^2),
plus a white sample noise of sigma per axis on every 0.1 s sample (SPEC A17: "random drift
0.005 deg/h (1 sigma)" read as the 1-sigma of the mean rate over one sample). Over a sample of
length dt the increments become

    dtheta~ = dtheta + (eps + w_g) dt,   dv~ = dv + (nabla + w_a) dt,

with eps, nabla the biases (rad/s, m/s^2) and w_g, w_a the sample noises (same units), all in b.
For the Kalman filter the white noises are a continuous process of power spectral density
q = sigma^2 dt per axis (SPEC A17): the variance of the increment noise, (sigma dt)^2, equals
q dt.

Randomness comes from a numpy Generator passed in (one stream per flight, DESIGN.md): the
biases and the noise of a whole flight are drawn in Python, outside the 10 Hz loop, which then
only adds them (``corrupt_increments``).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from pydantic import Field

from ..config import StrictModel
from ..units import DEG_PER_HOUR, MICRO_G


class IMUConfig(StrictModel):
    """The IMU grade; defaults are the paper's Table 2."""

    gyro_bias_deg_per_h: float = Field(0.01, ge=0.0, le=1000.0,
                                       description="1-sigma constant gyro drift per axis, deg/h")
    gyro_noise_deg_per_h: float = Field(0.005, ge=0.0, le=1000.0,
                                        description="1-sigma of the rate noise of each sample, deg/h")
    accel_bias_ug: float = Field(10.0, ge=0.0, le=1e5, description="1-sigma constant accelerometer bias per axis, ug")
    accel_noise_ug: float = Field(5.0, ge=0.0, le=1e5, description="1-sigma of the noise of each sample, ug")
    rate_hz: float = Field(10.0, gt=0.0, le=1000.0, description="IMU sample rate, Hz (the loop's dt = 1 / rate_hz)")

    @property
    def dt(self) -> float:
        """The sample interval, s."""
        return 1.0 / self.rate_hz

    @property
    def gyro_bias(self) -> float:
        """1-sigma gyro bias, rad/s."""
        return self.gyro_bias_deg_per_h * DEG_PER_HOUR

    @property
    def gyro_noise(self) -> float:
        """1-sigma gyro sample noise, rad/s."""
        return self.gyro_noise_deg_per_h * DEG_PER_HOUR

    @property
    def accel_bias(self) -> float:
        """1-sigma accelerometer bias, m/s^2."""
        return self.accel_bias_ug * MICRO_G

    @property
    def accel_noise(self) -> float:
        """1-sigma accelerometer sample noise, m/s^2."""
        return self.accel_noise_ug * MICRO_G


class AltimeterConfig(StrictModel):
    """The altimeter that measures h_r (SPEC eq. 36; its noise is not given, SPEC A14 takes 10 m)."""

    noise_m: float = Field(10.0, ge=0.0, le=1e4, description="1-sigma white noise of each reading, m")
    bias_m: float = Field(0.0, ge=-1e4, le=1e4, description="constant bias of the readings, m")


def draw_imu_biases(cfg: IMUConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(eps_b (3,) rad/s, nabla_b (3,) m/s^2): the constant gyro drift and accelerometer bias of
    one flight, N(0, sigma^2) per axis of b."""
    eps = rng.normal(0.0, 1.0, 3) * cfg.gyro_bias
    nabla = rng.normal(0.0, 1.0, 3) * cfg.accel_bias
    return eps, nabla


def draw_imu_noise(cfg: IMUConfig, rng: np.random.Generator, n_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """(w_g (n, 3) rad/s, w_a (n, 3) m/s^2): the white sample noise of n_steps IMU samples."""
    w_g = rng.normal(0.0, 1.0, (n_steps, 3)) * cfg.gyro_noise
    w_a = rng.normal(0.0, 1.0, (n_steps, 3)) * cfg.accel_noise
    return w_g, w_a


@njit(cache=True)
def corrupt_increments(dtheta, dv, eps, nabla, w_g, w_a, dt, dtheta_out, dv_out):
    """The measured increments of one sample: dtheta + (eps + w_g) dt and dv + (nabla + w_a) dt
    (all (3,), b frame; the outputs may alias the inputs)."""
    for i in range(3):
        dtheta_out[i] = dtheta[i] + (eps[i] + w_g[i]) * dt
        dv_out[i] = dv[i] + (nabla[i] + w_a[i]) * dt


def process_noise_psd(cfg: IMUConfig) -> tuple[float, float]:
    """(q_gyro (rad/s)^2 s, q_accel (m/s^2)^2 s): the power spectral density per axis of the
    white gyro and accelerometer noise, sigma^2 dt (SPEC A17), for Q of the Kalman filter."""
    dt = cfg.dt
    return cfg.gyro_noise ** 2 * dt, cfg.accel_noise ** 2 * dt


__all__ = [
    "IMUConfig", "AltimeterConfig", "draw_imu_biases", "draw_imu_noise", "corrupt_increments",
    "process_noise_psd",
]
