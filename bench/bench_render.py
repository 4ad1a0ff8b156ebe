"""Rendering speed: ms per rgb_array frame of a day-cruise episode (StarNavJoint-v0), the
history growing as the episode runs.

    python bench/bench_render.py [--frames N] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium
import numpy as np

import hale_env  # noqa: F401


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--json", default=None, help="write the figures to this JSON file")
    args = ap.parse_args()
    env = gymnasium.make("hale_env/StarNavJoint-v0", scenario="day-cruise", render_mode="rgb_array")
    env.reset(seed=0)
    env.action_space.seed(0)
    env.render()  # the figure is built once
    times = []
    for _ in range(args.frames):
        env.step(env.action_space.sample(mask=tuple(m.astype(np.int8) for m in np.split(
            env.unwrapped.action_masks(), [len(env.unwrapped.sensor_sets)]))))
        t0 = time.perf_counter()
        frame = env.render()
        times.append(time.perf_counter() - t0)
    env.close()
    ms = 1e3 * float(np.median(times))
    print(f"{frame.shape[1]}x{frame.shape[0]} frame: median {ms:.1f} ms per frame over {args.frames} frames "
          f"({1e3 / ms:.0f} frames/s)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"ms_per_frame": ms, "frames": args.frames}, fh, indent=2)


if __name__ == "__main__":
    main()
