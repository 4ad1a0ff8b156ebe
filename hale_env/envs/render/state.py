"""What a frame shows: :class:`RenderState` (angles in radians except ``*_deg``; azimuth from
North toward East; a history row i is the decision step that ends at ``hist_t_s[i]``)."""

from __future__ import annotations

import numpy as np
from dataclasses import dataclass, field

def _empty_stars():
    return [np.zeros((0, 2)) for _ in range(3)]


def _empty_mags():
    return [np.zeros(0) for _ in range(3)]


@dataclass
class RenderState:
    """Everything one frame shows. Angles in radians unless the name ends in ``_deg``.

    Sky geometry is in the aircraft's local horizon frame: azimuth from North toward East,
    elevation above the horizontal.

    Attributes:
        time_s: time since the start of the episode, s.
        episode_s: length of the episode, s (sets the time axis; <= 0: fit the history).
        title: free text after the time in the title line (scenario, policy, ...).
        sensor_az_el: (3, 2) boresight azimuth and elevation of sensors I, II, III.
        sensor_roll: (3,) rotation of each square field about its boresight; see
            :func:`az_el_roll_from_axes` for the convention and for computing it.
        fov_deg: (3,) full width of each square field, deg.
        active: (3,) bool, sensor on.
        excluded: (3,) bool, boresight inside a sun, moon or horizon exclusion zone.
        limiting_magnitude: (3,) each sensor's limiting magnitude now.
        stars_az_el: 3 arrays (k_j, 2): az, el of the stars sensor j saw in the last step.
        star_mag: 3 arrays (k_j,): their magnitudes.
        sun_az_el, moon_az_el: (2,) or None.
        exclusion_sun_deg, exclusion_moon_deg: exclusion radii (half-angles), deg.
        min_elevation_deg: the lowest elevation a boresight may have, deg.
        hist_t_s: (n,) end time of each decision step so far, s from the episode start.
        hist_error_m: (n,) horizontal navigation error at that time, m.
        hist_stars: (n, 3) stars each sensor saw in that step.
        hist_cost: (n,) safety cost of that step.
        hist_active: (n, 3) bool, sensors on in that step.
    """

    time_s: float
    episode_s: float
    title: str
    sensor_az_el: np.ndarray
    sensor_roll: np.ndarray
    fov_deg: np.ndarray
    active: np.ndarray
    excluded: np.ndarray
    limiting_magnitude: np.ndarray
    stars_az_el: list = field(default_factory=_empty_stars)
    star_mag: list = field(default_factory=_empty_mags)
    sun_az_el: np.ndarray | None = None
    moon_az_el: np.ndarray | None = None
    exclusion_sun_deg: float = 30.0
    exclusion_moon_deg: float = 15.0
    min_elevation_deg: float = 10.0
    hist_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hist_error_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hist_stars: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    hist_cost: np.ndarray = field(default_factory=lambda: np.zeros(0))
    hist_active: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), dtype=bool))

    def __post_init__(self):
        self.sensor_az_el = np.asarray(self.sensor_az_el, dtype=float).reshape(3, 2)
        self.sensor_roll = np.broadcast_to(np.asarray(self.sensor_roll, dtype=float), (3,))
        self.fov_deg = np.broadcast_to(np.asarray(self.fov_deg, dtype=float), (3,))
        self.active = np.broadcast_to(np.asarray(self.active, dtype=bool), (3,))
        self.excluded = np.broadcast_to(np.asarray(self.excluded, dtype=bool), (3,))
        self.limiting_magnitude = np.broadcast_to(
            np.asarray(self.limiting_magnitude, dtype=float), (3,)
        )
        if len(self.stars_az_el) != 3 or len(self.star_mag) != 3:
            raise ValueError("stars_az_el and star_mag must hold one array per sensor (3)")
        self.stars_az_el = [np.asarray(s, dtype=float).reshape(-1, 2) for s in self.stars_az_el]
        self.star_mag = [np.asarray(m, dtype=float).reshape(-1) for m in self.star_mag]
        for j in range(3):
            if len(self.stars_az_el[j]) != len(self.star_mag[j]):
                raise ValueError(f"sensor {j}: {len(self.stars_az_el[j])} stars but "
                                 f"{len(self.star_mag[j])} magnitudes")
        if self.sun_az_el is not None:
            self.sun_az_el = np.asarray(self.sun_az_el, dtype=float).reshape(2)
        if self.moon_az_el is not None:
            self.moon_az_el = np.asarray(self.moon_az_el, dtype=float).reshape(2)
        self.hist_t_s = np.asarray(self.hist_t_s, dtype=float).reshape(-1)
        n = len(self.hist_t_s)
        self.hist_error_m = np.asarray(self.hist_error_m, dtype=float).reshape(n)
        self.hist_stars = np.asarray(self.hist_stars, dtype=float).reshape(n, 3)
        self.hist_cost = np.asarray(self.hist_cost, dtype=float).reshape(n)
        self.hist_active = np.asarray(self.hist_active, dtype=bool).reshape(n, 3)


# ----------------------------------------------------------------------------------------------
# Renderer
# ----------------------------------------------------------------------------------------------


__all__ = ["RenderState"]
