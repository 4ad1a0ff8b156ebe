"""hale-env: Gymnasium environments for the star-sensor pointing strategy of a HALE UAV
navigating by a strapdown IMU and three star sensors, over the deep-integrated navigator with
atmospheric refraction correction of Gao et al. (J. Navigation, 2022).

Layers (each imports only those above it): physical models (:mod:`hale_env.rotation`,
:mod:`hale_env.atmosphere`), the sky (:mod:`hale_env.sky`), truth and sensors
(:mod:`hale_env.sim`), the navigator (:mod:`hale_env.nav`).
"""

__version__ = "0.1.0"

from . import envs as _envs  # noqa: E402,F401  (registers the Gymnasium ids)
