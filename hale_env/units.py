"""Named unit conversions. Code works in SI and radians; these convert at the edges.

Multiply to convert *into* SI/radians (``30 * DEG`` is 30 degrees in radians), divide to
convert out of it (``angle / ARCSEC`` is the angle in arcseconds).
"""

import math

DEG = math.pi / 180.0
ARCMIN = DEG / 60.0
ARCSEC = DEG / 3600.0  # 1" = pi / 648000 rad
HOUR = 3600.0
DEG_PER_HOUR = DEG / HOUR  # gyro drift unit
G0 = 9.80665  # standard gravity, m/s^2, for micro-g accelerometer specs
MICRO_G = 1e-6 * G0
KM = 1000.0

__all__ = ["DEG", "ARCMIN", "ARCSEC", "HOUR", "DEG_PER_HOUR", "G0", "MICRO_G", "KM"]
