"""The end of a decision interval, one numba pass per flight: the truth's offsets from the plan
(:mod:`hale_env.envs.route`), the interval's costs, its reward, whether the episode ends, and the
observation that follows (:func:`hale_env.envs.observation.observe_row`).

:func:`interval_end_row` is the template a step ends with, per flight: :func:`costs_row`, then
:func:`reward_row`, then :func:`terminated_row`; :class:`~hale_env.envs.core.StarNavCore` runs it
over its flights in one call (threads over flights, the GIL released, when it has more than
one) and reads the table of :data:`OUTCOME_COLUMNS` it fills.

The quantities are those of the scenario's definitions (:class:`hale_env.scenario.RewardConfig`),
summed as numpy sums them (:func:`pairwise_sum`), so the reward of a flight is the same number,
bit for bit, as the numpy expression of its definition (``tests/test_outcome.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ..onboard import OnboardConsts
from ..scenario import COST_TERMS, ScenarioConfig
from ..sim.trajectory import S_POS
from ..sky.catalog import StarIndex
from ..units import DEG
from .observation import RouteTable, observe_row
from .route import _interval_row

# the columns of the outcome table (N, O_SIZE), one row per flight
OUTCOME_COLUMNS = ("reward", "mean_horizontal_error_m", "attitude_rms_arcsec", "cost_sun", "cost_moon", "cost_horizon",
                   "cost_route", "cost_power", "cost", "diverged", "envelope_broken", "horizontal_error_m",
                   "altitude_error_m")
(O_REWARD, O_MEAN_ERR, O_ATT_RMS, O_SUN, O_MOON, O_HORIZON, O_ROUTE, O_POWER, O_COST, O_DIVERGED, O_ENVELOPE,
 O_LAST_ERR, O_LAST_ALT_ERR) = range(len(OUTCOME_COLUMNS))
O_SIZE = len(OUTCOME_COLUMNS)
O_COST_OF_TERM = (O_SUN, O_MOON, O_HORIZON, O_ROUTE, O_POWER)  # the column of each of COST_TERMS

# the scenario's numbers the pass reads (outcome_params)
(Q_POSITION_W, Q_ATTITUDE_W, Q_COST_W, Q_ROUTE_W, Q_POWER_W, Q_CORRIDOR_M, Q_LAG_M, Q_UPDATE_S, Q_DIVERGENCE_M,
 Q_ALT_LOW_M, Q_ALT_HIGH_M, Q_LAT_MAX, Q_SPEED) = range(13)
Q_SIZE = 13
ENVELOPE_MARGIN_M = 100.0  # the truth may leave the altitude envelope by this much before the episode ends
LAT_MAX_DEG = 80.0  # nor pass this latitude


def outcome_params(scenario: ScenarioConfig) -> tuple[np.ndarray, np.ndarray]:
    """(params (Q_SIZE,), the outcome columns of the cost terms ``scenario.reward.cost_terms``
    names, in its order)."""
    sc, w = scenario, scenario.reward
    q = np.zeros(Q_SIZE)
    q[Q_POSITION_W], q[Q_ATTITUDE_W], q[Q_COST_W] = w.position_weight, w.attitude_weight, w.cost_weight
    q[Q_ROUTE_W], q[Q_POWER_W] = w.route_weight, w.power_weight
    q[Q_CORRIDOR_M] = np.nan if sc.route.corridor_km is None else 1000.0 * sc.route.corridor_km
    q[Q_LAG_M] = np.inf if sc.route.lag_km is None else 1000.0 * sc.route.lag_km
    q[Q_UPDATE_S] = sc.flight.navigator.update_interval_s
    q[Q_DIVERGENCE_M] = sc.divergence_m
    q[Q_ALT_LOW_M], q[Q_ALT_HIGH_M] = sc.altitude_min_m - ENVELOPE_MARGIN_M, sc.altitude_max_m + ENVELOPE_MARGIN_M
    q[Q_LAT_MAX] = LAT_MAX_DEG * DEG
    q[Q_SPEED] = sc.flight.plan.speed_mps
    terms = np.array([O_COST_OF_TERM[COST_TERMS.index(name)] for name in w.cost_terms], dtype=np.int64)
    return q, terms


@njit(cache=True)
def _block_sum(a, lo, n):
    """numpy's pairwise summation of a[lo:lo + n] for n <= 128: eight running sums, combined in
    pairs, then the remainder."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    stop = n - n % 8
    while i < stop:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def pairwise_sum(a, lo, n):
    """The sum of a[lo:lo + n] in numpy's order (its pairwise summation: blocks of at most 128,
    and above that the halves, split at a multiple of 8, summed alone and added), so a mean
    here is numpy's mean to the bit. The halving runs on an explicit stack (numba's cache does
    not load a function that calls itself)."""
    if n <= 128:
        return _block_sum(a, lo, n)
    s_lo = np.empty(64, dtype=np.int64)
    s_n = np.empty(64, dtype=np.int64)
    s_state = np.empty(64, dtype=np.int64)  # 0: neither half summed, 1: the first, 2: both
    s_first = np.empty(64)
    s_lo[0], s_n[0], s_state[0] = lo, n, 0
    top = 1
    val = 0.0  # the sum of the segment that ended last
    while True:
        i = top - 1
        m = s_n[i]
        if m <= 128:
            val = _block_sum(a, s_lo[i], m)
            top -= 1
        else:
            half = m // 2
            half -= half % 8
            if s_state[i] == 0:
                s_state[i] = 1
                s_lo[top], s_n[top], s_state[top] = s_lo[i], half, 0
                top += 1
                continue
            if s_state[i] == 1:
                s_first[i] = val
                s_state[i] = 2
                s_lo[top], s_n[top], s_state[top] = s_lo[i] + half, m - half, 0
                top += 1
                continue
            val = s_first[i] + val
            top -= 1
        if top == 0:
            return val


@njit(cache=True)
def costs_row(rec, cross, along, q, terms, res):
    """The Safety-Gymnasium style costs of one flight's interval (its records ``rec``, the
    truth's offsets ``cross``, ``along`` from the plan at each row): the sensor-fractions of the
    interval spent running inside the sun's, the moon's and the horizon's zones; the fraction of
    it the truth spent outside the route's corridor, across or along (``cost_route``, 0 without
    a corridor); the sensor-seconds run (``cost_power``); ``cost``, the sum of those ``terms``
    names, in its order."""
    n = rec.shape[0]
    sun = moon = horizon = on_count = outside = 0
    corridor, lag = q[Q_CORRIDOR_M], q[Q_LAG_M]
    for k in range(n):
        r = rec[k]
        for j in range(3):
            if r.sensor_on[j] != 0:
                on_count += 1
                sun += r.in_sun[j] != 0
                moon += r.in_moon[j] != 0
                horizon += r.low_elevation[j] != 0
        if not math.isnan(corridor) and (abs(cross[k]) > corridor or abs(along[k]) > lag):
            outside += 1
    res[O_SUN] = sun / n
    res[O_MOON] = moon / n
    res[O_HORIZON] = horizon / n
    res[O_ROUTE] = outside / n
    res[O_POWER] = on_count * q[Q_UPDATE_S]
    cost = 0.0
    for t in terms:
        cost += res[t]
    res[O_COST] = cost


@njit(cache=True)
def reward_row(rec, q, scratch, res):
    """-(position_weight * mean horizontal error in km + attitude_weight * RMS attitude error in
    arcsec + cost_weight * cost + route_weight * cost_route + power_weight * cost_power) over the
    interval; also its RMS attitude error and mean horizontal error (``scratch``: n floats)."""
    n = rec.shape[0]
    mean_err = pairwise_sum(rec.horizontal_error_m, 0, n) / n
    for k in range(n):
        att = rec[k].attitude_error_arcsec
        scratch[k] = (att[0] * att[0] + att[1] * att[1]) + att[2] * att[2]
    att_rms = math.sqrt(pairwise_sum(scratch, 0, n) / n)
    res[O_MEAN_ERR] = mean_err
    res[O_ATT_RMS] = att_rms
    res[O_REWARD] = -(q[Q_POSITION_W] * (mean_err / 1000.0) + q[Q_ATTITUDE_W] * att_rms + q[Q_COST_W] * res[O_COST]
                      + q[Q_ROUTE_W] * res[O_ROUTE] + q[Q_POWER_W] * res[O_POWER])


@njit(cache=True)
def terminated_row(f, rec, q, res):
    """(diverged, envelope broken) as 1.0 / 0.0: the true horizontal error of a row past
    ``divergence_m`` or a non-finite reward; the truth (row ``f`` now) outside the altitude
    envelope with its margin, or past LAT_MAX_DEG of latitude."""
    worst = -np.inf
    for k in range(rec.shape[0]):
        e = rec[k].horizontal_error_m
        if math.isnan(e) or math.isnan(worst):
            worst = np.nan
        elif e > worst:
            worst = e
    reward = res[O_REWARD]
    res[O_DIVERGED] = 1.0 if (worst > q[Q_DIVERGENCE_M] or not math.isfinite(reward)) else 0.0
    h, lat = f.truth[S_POS + 2], f.truth[S_POS]
    inside = q[Q_ALT_LOW_M] <= h and h <= q[Q_ALT_HIGH_M]
    res[O_ENVELOPE] = 1.0 if (not inside or abs(lat) > q[Q_LAT_MAX]) else 0.0


@njit(cache=True)
def interval_end_row(f, rec, plan, rt, start_heading_deg, start_altitude_m, q, terms, cross, along, res):
    """One flight's interval ends (its n rows of records ``rec``, all of them the interval's):
    the plan advances through it and the truth's offsets go to ``cross``, ``along``; then the
    costs, the reward and the ends into ``res`` (O_SIZE), with the last row's errors."""
    n = rec.shape[0]
    _interval_row(plan, rec.t, rec.truth_position, n, rt, start_heading_deg, start_altitude_m, q[Q_SPEED], cross,
                  along)
    costs_row(rec, cross, along, q, terms, res)
    reward_row(rec, q, np.empty(n), res)
    terminated_row(f, rec, q, res)
    res[O_LAST_ERR] = rec[n - 1].horizontal_error_m
    res[O_LAST_ALT_ERR] = rec[n - 1].altitude_error_m


@njit(cache=True)
def _end_and_observe(k, rows, records, written, which, plans, rt, start_heading_deg, start_altitude_m, q, terms,
                     cross, along, res, oc, n_last, obs, sky, counts):
    if which[k]:
        n = written[k]
        n_last[k] = n
        interval_end_row(rows[k], records[k, :n], plans[k], rt, start_heading_deg[k], start_altitude_m[k], q, terms,
                         cross[k], along[k], res[k])
    observe_row(rows[k], oc, rt, start_heading_deg[k], start_altitude_m[k], plans[k], records[k], n_last[k], obs[k],
                sky[k], counts[k])


@njit(cache=True, nogil=True)
def end_serial(rows, records, written, which, plans, rt, start_heading_deg, start_altitude_m, q, terms, cross, along,
               res, oc, n_last, obs, sky, counts):
    """:func:`end_batch` without threads (a batch of one: a process that has run no parallel
    region stays safe to fork)."""
    for k in range(rows.shape[0]):
        _end_and_observe(k, rows, records, written, which, plans, rt, start_heading_deg, start_altitude_m, q, terms,
                         cross, along, res, oc, n_last, obs, sky, counts)


@njit(cache=True, parallel=True, nogil=True)
def end_batch(rows, records, written, which, plans, rt, start_heading_deg, start_altitude_m, q, terms, cross, along,
              res, oc, n_last, obs, sky, counts):
    """For each flight ``which`` selects (N,): :func:`interval_end_row` over its ``written``
    rows of ``records`` (N, R), which become its last interval (``n_last``); then for every
    flight its observation, predicted sky and stars (:func:`observe_row`) into ``obs``, ``sky``,
    ``counts``. In parallel over flights."""
    # a parallel region takes arrays and scalars, not tuples that hold arrays: put together per flight
    (index, C_b_s, tan_half_fov, mag_limit, schedule, schedule_period_s, use_background, bg_params, excl_params,
     sky_on) = oc
    (u, mag, hip, catalog_row, band_first_cell, band_n_ra, cell_start, band_height_rad) = index
    (episode_s, leg_s, leg_heading_deg, leg_altitude_m, repeat) = rt
    for i in prange(rows.shape[0]):
        k = np.int64(i)
        oci = OnboardConsts(StarIndex(u, mag, hip, catalog_row, band_first_cell, band_n_ra, cell_start,
                                      band_height_rad), C_b_s, tan_half_fov, mag_limit, schedule, schedule_period_s,
                            use_background, bg_params, excl_params, sky_on)
        rti = RouteTable(episode_s, leg_s, leg_heading_deg, leg_altitude_m, repeat)
        _end_and_observe(k, rows, records, written, which, plans, rti, start_heading_deg, start_altitude_m, q, terms,
                         cross, along, res, oci, n_last, obs, sky, counts)


__all__ = ["OUTCOME_COLUMNS", "O_SIZE", "outcome_params", "pairwise_sum", "costs_row", "reward_row", "terminated_row",
           "interval_end_row", "end_serial", "end_batch"]
