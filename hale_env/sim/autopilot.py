"""The truth's autopilot: the command that flies the aircraft toward a heading and an altitude as
coordinated manoeuvres (the environments' manoeuvres; the paper's route is a segment table,
:mod:`hale_env.sim.trajectory`).

:class:`Guidance` is the command in user units; :meth:`Guidance.vector` packs it into the float64
vector the numba loop reads (``G_*`` indices), and :func:`autopilot` turns it into the bank and
pitch targets of :func:`hale_env.sim.trajectory.truth_step`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..units import DEG, G0
from .trajectory import S_EULER, S_POS, S_T

# the guidance vector of the autopilot
G_PSI, G_H, G_WEAVE_AMP, G_WEAVE_PERIOD, G_WEAVE_T0, G_BANK_MAX, G_PITCH_MAX, G_ROLL_RATE, G_PITCH_RATE, G_K_PSI, G_K_H = range(11)
G_SIZE = 11


@dataclass(frozen=True)
class Guidance:
    """A command for the truth's autopilot: fly ``heading_deg`` at ``altitude_m`` as coordinated
    manoeuvres (bank at most ``bank_max_deg``, pitch at most ``pitch_max_deg``, roll and pitch
    rates limited), optionally weaving: the heading command alternates by +-``weave_amplitude_deg``
    every half ``weave_period_s``. Heading rate command ``k_psi`` times the heading error, climb
    rate ``k_h`` times the altitude error, both limited."""

    heading_deg: float
    altitude_m: float
    weave_amplitude_deg: float = 0.0
    weave_period_s: float = 240.0
    weave_t0_s: float = 0.0
    bank_max_deg: float = 10.0
    pitch_max_deg: float = 2.0
    roll_rate_deg_s: float = 1.0
    pitch_rate_deg_s: float = 0.1
    k_psi: float = 0.05
    k_h: float = 1.0 / 60.0

    def vector(self) -> np.ndarray:
        """The float64[G_SIZE] guidance vector the autopilot reads (validated)."""
        return with_command(self.limits_vector(), self.heading_deg, self.altitude_m, self.weave_amplitude_deg)

    def limits_vector(self) -> np.ndarray:
        """The guidance vector but for its command (heading, altitude, weave amplitude, zero):
        the limits and gains, validated; :func:`with_command` completes a copy of it, so a
        caller that flies the same limits every decision validates them once."""
        for name in ("bank_max_deg", "pitch_max_deg", "roll_rate_deg_s", "pitch_rate_deg_s", "k_psi", "k_h",
                     "weave_period_s"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"Guidance.{name} = {value!r} must be positive")
        if not 0.0 < self.bank_max_deg < 60.0 or not 0.0 < self.pitch_max_deg < 20.0:
            raise ValueError("Guidance: bank_max_deg must be in (0, 60) and pitch_max_deg in (0, 20)")
        g = np.zeros(G_SIZE)
        g[G_WEAVE_PERIOD] = self.weave_period_s
        g[G_WEAVE_T0] = self.weave_t0_s
        g[G_BANK_MAX] = self.bank_max_deg * DEG
        g[G_PITCH_MAX] = self.pitch_max_deg * DEG
        g[G_ROLL_RATE] = self.roll_rate_deg_s * DEG
        g[G_PITCH_RATE] = self.pitch_rate_deg_s * DEG
        g[G_K_PSI] = self.k_psi
        g[G_K_H] = self.k_h
        return g


def with_command(limits: np.ndarray, heading_deg: float, altitude_m: float,
                 weave_amplitude_deg: float = 0.0) -> np.ndarray:
    """A copy of ``limits`` (:meth:`Guidance.limits_vector`) with the command set: fly
    ``heading_deg`` at ``altitude_m``, weaving by +-``weave_amplitude_deg``."""
    if not np.isfinite(heading_deg) or not (0.0 <= altitude_m <= 25000.0):
        raise ValueError(f"Guidance: heading_deg must be finite and altitude_m within 0-25000 m, got "
                         f"{heading_deg!r}, {altitude_m!r}")
    g = limits.copy()
    g[G_PSI] = heading_deg * DEG
    g[G_H] = altitude_m
    g[G_WEAVE_AMP] = weave_amplitude_deg * DEG
    return g


@njit(cache=True)
def autopilot(truth, guide, speed, dt):
    """(bank target, pitch target) that steer the truth toward the commanded heading and altitude
    as coordinated manoeuvres inside the limits of ``guide`` (see :class:`Guidance`)."""
    psi_c = guide[G_PSI]
    if guide[G_WEAVE_AMP] > 0.0 and guide[G_WEAVE_PERIOD] > 0.0:
        phase = math.sin(2.0 * math.pi * (truth[S_T] - guide[G_WEAVE_T0]) / guide[G_WEAVE_PERIOD])
        psi_c += guide[G_WEAVE_AMP] if phase >= 0.0 else -guide[G_WEAVE_AMP]
    e = psi_c - truth[S_EULER]
    e -= 2.0 * math.pi * math.floor(e / (2.0 * math.pi) + 0.5)
    rate_max = G0 * math.tan(guide[G_BANK_MAX]) / speed
    rate = min(max(guide[G_K_PSI] * e, -rate_max), rate_max)
    bank = math.atan(speed * rate / G0)
    climb_max = speed * math.sin(guide[G_PITCH_MAX])
    climb = min(max(guide[G_K_H] * (guide[G_H] - truth[S_POS + 2]), -climb_max), climb_max)
    pitch = math.asin(climb / speed)
    return bank, pitch


__all__ = ["Guidance", "with_command", "autopilot", "G_SIZE", "G_PSI", "G_H", "G_WEAVE_AMP", "G_WEAVE_PERIOD", "G_WEAVE_T0",
           "G_BANK_MAX", "G_PITCH_MAX", "G_ROLL_RATE", "G_PITCH_RATE", "G_K_PSI", "G_K_H"]
