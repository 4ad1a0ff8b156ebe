"""The pooled NEES check the IMU presets and the tracker flight are read by (imported by the tests
as a module of tests/): per flight the mean NEES of position (2 dof) and of attitude (3 dof), pooled
over the flights, within 30 % of the dof."""

from __future__ import annotations

import numpy as np

NEES_BAND = 0.3  # relative to the dof


def assert_pooled_nees_within_band(records, label: str) -> None:
    """Every record's covariance valid and its errors finite, and the pooled NEES of position and
    attitude over ``records`` (FlightRecord objects) within NEES_BAND of their dof."""
    pos, att = [], []
    for r in records:
        assert r.covariance_ok.all() and np.isfinite(r.horizontal_error_m).all()
        pos.append(np.mean(r.nees_position))
        att.append(np.mean(r.nees_attitude))
    for name, value, dof in (("position", np.mean(pos), 2), ("attitude", np.mean(att), 3)):
        assert abs(value - dof) < NEES_BAND * dof, f"{label}: pooled {name} NEES {value:.2f}, expected {dof}"
