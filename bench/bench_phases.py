"""Where a flight's time goes: the 10 Hz loop's phases timed cumulatively on the paper's 4 h
flight (corrected navigator, one core).

    python bench/bench_phases.py [--repeats N] [--preset NAME] [--scenario NAME] [--json PATH]

Each line runs the loop with one more phase than the line before (the truth and IMU; + the INS
and the transition matrix; + the covariance propagation; + the star epoch with the altimeter's
update and the feedback, without which the filter would not stay sane; + the record: the whole
flight), best of N, so the differences are each phase's cost.
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from numba import njit  # noqa: E402

from hale_env.flight import FlightBatch, FlightConfig  # noqa: E402
from hale_env.flight.phases import (altimeter_and_feedback, ins_and_transition, propagate_covariance,  # noqa: E402
                                    matrices, star_epoch, truth_and_imu, write_record)

FLIGHT_S = 4 * 3600.0
PHASES = ("truth and IMU", "INS and transition", "covariance propagation", "star epoch, altimeter, feedback",
          "record")


@njit(cache=True)
def _run(f, w, records, consts, n_steps, rng_imu, rng_star, rng_alt, depth):
    c = consts.k[0]
    seg, index = consts.seg, consts.index
    P, F, F_sum, Phi, Qd, work, L = matrices(f, w)
    n_rows = 0
    for _ in range(n_steps):
        truth_and_imu(f, w, c, seg, rng_imu)
        if depth < 2:
            continue
        if not ins_and_transition(f, w, c, F, F_sum):
            continue
        if depth >= 3:
            propagate_covariance(f, w, c, P, F_sum, Phi, Qd, work)
        if depth >= 4:
            star_epoch(f, w, c, index, rng_star, P)
            altimeter_and_feedback(f, w, c, rng_alt, P)
        if depth >= 5:
            write_record(f, w, c, records[n_rows], c.check_every_update != 0, P, L)
            n_rows += 1
    return n_rows


def time_depth(cfg, depth: int, repeats: int, sensors, ephemeris=None) -> float:
    best = float("inf")
    for k in range(repeats):
        b = FlightBatch(cfg, 1, sensors=sensors, sky=ephemeris is not None)
        b.start(0, k, ephemeris=ephemeris)
        b.rows["cmd_active"] = 1
        b.rows["cmd_guide_mode"] = 0
        b.rows["cmd_mag"] = b.sensors.mag_limit
        n_steps = b.steps_for(FLIGHT_S)
        records = np.zeros(n_steps // b.update_every + 1, dtype=__import__("hale_env").flight.RECORD_DTYPE)
        g = b._typed_lists()
        t0 = time.perf_counter()
        _run(b.rows[0], b._work[0], records, b.consts, n_steps, g[0][0], g[1][0], g[2][0], depth)
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--preset", default="paper-table2", help="IMU preset (paper-table2: 15 states; tactical: 21)")
    ap.add_argument("--scenario", default=None,
                    help="fly a scenario's flight configuration (its IMU, sky model and sensors) under its real sky on "
                         "a fixed date, instead of the paper's night (e.g. day-cruise)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    ephemeris = None
    if args.scenario:
        import datetime as dt

        from hale_env.scenario import load_scenario
        from hale_env.sky.ephemeris import compute_ephemeris

        sc = load_scenario(args.scenario)
        cfg = sc.flight
        ephemeris = compute_ephemeris(dt.datetime(2025, 6, 1, 7, tzinfo=dt.timezone.utc), FLIGHT_S + 60.0)
        args.preset = cfg.imu.preset or "custom"
    else:
        cfg = FlightConfig.from_dict({"imu": {"preset": args.preset}})
    sensors = FlightBatch(cfg, 1, sky=ephemeris is not None).sensors
    time_depth(cfg, 5, 1, sensors, ephemeris)  # compile
    cumulative = [time_depth(cfg, d, args.repeats, sensors, ephemeris) for d in range(1, 6)]
    steps, updates = FLIGHT_S / 0.1, FLIGHT_S / 0.5
    where = f"scenario {args.scenario} (real sky)" if args.scenario else "the paper's night"
    print(f"4 h corrected flight, {where}, IMU {args.preset}, one core, best of {args.repeats}: cumulative and per phase")
    print(f"{'phase':>30}  {'cumulative s':>12}  {'phase s':>8}  {'us per call':>11}")
    out = {}
    prev = 0.0
    for k, (name, t) in enumerate(zip(PHASES, cumulative)):
        per = (t - prev) / (steps if k < 2 else updates) * 1e6
        print(f"{name:>30}  {t:12.3f}  {t - prev:8.3f}  {per:11.2f}")
        out[name] = {"cumulative_s": t, "phase_s": t - prev, "us_per_call": per}
        prev = t
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"preset": args.preset, "phases": out}, fh, indent=2)


if __name__ == "__main__":
    main()
