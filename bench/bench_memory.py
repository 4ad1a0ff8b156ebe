"""Memory per flight against the episode's length (a 7-day episode must hold no more than a 4 h one).

    python bench/bench_memory.py [--n-envs N] [--steps K] [--json PATH]

For a 4 h and a 7-day ``day-cruise`` episode, builds a native vector env of N flights, resets
it and flies K decisions (60 s each), then reports what the environment holds: the memory
traced by ``tracemalloc`` (numpy's arrays included) per flight, and the size of one flight's
pickled ``get_state()``. The ratio 7-day / 4 h is the figure (at most 1.10). K defaults to 239,
the 4 h episode's last decision, so both are measured at the same point of their flights; the
7-day episode is then flown on to K = 2,000 (33 h) to show nothing accumulates.
"""

from __future__ import annotations

import argparse
import gc
import os
import pickle
import tracemalloc

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import hale_env  # noqa: E402,F401
from hale_env.envs.actions import sample_allowed  # noqa: E402
from common import write_json  # noqa: E402  (bench/common.py)

EPISODES = {"4h": 4 * 3600.0, "7d": 7 * 86400.0}


def held(n_envs: int, episode_s: float, steps: int) -> tuple[float, int]:
    """(bytes held per flight after ``steps`` decisions, pickled state of flight 0 in bytes)."""
    gc.collect()
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    envs = gymnasium.make_vec("hale_env/StarNav-v0", num_envs=n_envs, vectorization_mode="vector_entry_point",
                              scenario="day-cruise", episode_s=episode_s)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(steps):
        masks = envs.unwrapped.action_masks()
        envs.step(np.array([sample_allowed(envs.unwrapped.single_action_space, m, rng) for m in masks]))
    gc.collect()
    now = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    state = len(pickle.dumps(envs.unwrapped.get_state(0)))
    envs.close()
    return (now - base) / n_envs, state


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-envs", type=int, default=4)
    ap.add_argument("--steps", type=int, default=239)
    ap.add_argument("--json", default=None, metavar="PATH")
    args = ap.parse_args()
    held(1, 600.0, 2)  # compile / load the numba cache, load the catalogue and DE421
    out = {}
    print(f"day-cruise, {args.n_envs} flights, after {args.steps} decisions")
    print(f"{'episode':>8}  {'kB held / flight':>16}  {'kB pickled state':>16}")
    for name, ep in EPISODES.items():
        b, s = held(args.n_envs, ep, args.steps)
        out[f"bytes_per_flight_{name}"] = int(b)
        out[f"state_bytes_{name}"] = s
        print(f"{name:>8}  {b / 1e3:16.1f}  {s / 1e3:16.1f}")
    b, s = held(args.n_envs, EPISODES["7d"], 2000)
    out["bytes_per_flight_7d_2000_steps"] = int(b)
    print(f"{'7d@2000':>8}  {b / 1e3:16.1f}  {s / 1e3:16.1f}")
    out["ratio_7d_to_4h"] = round(out["bytes_per_flight_7d"] / out["bytes_per_flight_4h"], 3)
    out["ratio_7d_2000_steps_to_4h"] = round(out["bytes_per_flight_7d_2000_steps"] / out["bytes_per_flight_4h"], 3)
    print(f"7-day / 4 h: {out['ratio_7d_to_4h']:.3f} (after 2000 steps {out['ratio_7d_2000_steps_to_4h']:.3f}); "
          f"target <= 1.10")
    write_json(args.json, out)


if __name__ == "__main__":
    main()
