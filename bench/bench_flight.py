"""Speed of the flight simulation (issue: the 4 h corrected flight in at most 2 s on one core).

    python bench/bench_flight.py [--repeats N]

Warms the numba cache with a short flight, then times whole 4 h flights of the paper's setting
in each navigator mode (best of N), and prints seconds per flight, the ratio to real time and
the IMU steps per second.
"""

from __future__ import annotations

import argparse
import os
import time

# one core, as the speed claim says
os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from hale_env.flight import Flight, FlightConfig  # noqa: E402

FLIGHT_S = 4 * 3600.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    sensors = Flight(seed=0).sensors
    Flight(seed=0, sensors=sensors).advance(10.0)  # compile or load the cache
    print(f"4 h flight of the paper's setting (144,000 IMU steps, 28,800 Kalman updates), best of {args.repeats}")
    print(f"{'mode':>12}  {'s / flight':>10}  {'x real time':>11}  {'IMU steps/s':>12}")
    for mode in ("corrected", "uncorrected", "ins_only"):
        cfg = FlightConfig.from_dict({"navigator": {"mode": mode}})
        best = float("inf")
        for k in range(args.repeats):
            f = Flight(cfg, seed=k, sensors=sensors)
            t0 = time.perf_counter()
            f.advance(FLIGHT_S)
            best = min(best, time.perf_counter() - t0)
        print(f"{mode:>12}  {best:10.3f}  {FLIGHT_S / best:11,.0f}  {FLIGHT_S / 0.1 / best:12,.0f}")
    print("target: corrected <= 2 s (>= 7,200 x real time), aim 0.5 s")


if __name__ == "__main__":
    main()
