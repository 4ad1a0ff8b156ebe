"""Speed of the flight simulation: a 4 h flight of the paper's setting on one core.

    python bench/bench_flight.py [--repeats N] [--json PATH]

Warms the numba cache with a short flight, then times whole 4 h flights of the paper's setting
in each navigator mode (best of N: this machine's timings scatter by tens of per cent), and
prints seconds per flight, the ratio to real time and the IMU steps per second. ``--json PATH``
writes ``{"corrected_s_per_4h": .., "uncorrected_s_per_4h": .., "ins_only_s_per_4h": ..,
"repeats": ..}`` (the README's speed table is made from it).
"""

from __future__ import annotations

import argparse
import os
import time

# one core, as the speed claim says
os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from common import write_json  # noqa: E402  (bench/common.py)
from hale_env.flight import Flight, FlightConfig  # noqa: E402

FLIGHT_S = 4 * 3600.0
TARGET_S = 0.25  # the target for the corrected flight


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--json", default=None, metavar="PATH", help="write the figures to this JSON file")
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be at least 1, got {args.repeats}")
    sensors = Flight(seed=0).sensors
    Flight(seed=0, sensors=sensors).advance(10.0)  # compile or load the cache
    print(f"4 h flight of the paper's setting (144,000 IMU steps, 28,800 Kalman updates), best of {args.repeats}")
    print(f"{'mode':>12}  {'s / flight':>10}  {'x real time':>11}  {'IMU steps/s':>12}")
    out: dict[str, float | int] = {}
    for mode in ("corrected", "uncorrected", "ins_only"):
        cfg = FlightConfig.from_dict({"navigator": {"mode": mode}})
        best = float("inf")
        for k in range(args.repeats):
            f = Flight(cfg, seed=k, sensors=sensors, keep_history=False)
            t0 = time.perf_counter()
            f.advance(FLIGHT_S)
            best = min(best, time.perf_counter() - t0)
        out[f"{mode}_s_per_4h"] = round(best, 4)
        print(f"{mode:>12}  {best:10.3f}  {FLIGHT_S / best:11,.0f}  {FLIGHT_S / 0.1 / best:12,.0f}")
    out["repeats"] = args.repeats
    print(f"target: corrected <= {TARGET_S} s; measured {out['corrected_s_per_4h']:.3f} s "
          f"({out['corrected_s_per_4h'] / TARGET_S:.2f} x the target)")
    write_json(args.json, out)


if __name__ == "__main__":
    main()
