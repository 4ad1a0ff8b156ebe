"""Environment speed: steps per second at the default 60 s decision interval with random
(masked) actions, for one environment and through SyncVectorEnv and AsyncVectorEnv with 2 envs.

    python bench/bench_env.py [--steps N] [--scenario NAME]

Target (issue): at least 200 steps/s on one core for a single environment (12,000 x real time).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import hale_env  # noqa: E402,F401


def single(env_id: str, scenario: str, steps: int) -> tuple[float, float]:
    env = gymnasium.make(env_id, scenario=scenario)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(5):  # warm: numba cache, first render-free steps
        env.step(env.action_space.sample())
    env.reset(seed=1)
    n, resets, t0 = 0, 0, time.perf_counter()
    while n < steps:
        mask = env.unwrapped.action_masks()
        action = env.action_space.sample(mask=mask.astype(np.int8)) if mask.ndim == 1 and hasattr(env.action_space, "n") \
            else env.action_space.sample()
        _, _, term, trunc, _ = env.step(action)
        n += 1
        if term or trunc:
            env.reset()
            resets += 1
    dt = time.perf_counter() - t0
    env.close()
    return n / dt, resets


def vector(mode: str, scenario: str, steps: int, num_envs: int = 2) -> float:
    envs = gymnasium.make_vec("hale_env/StarNav-v0", num_envs=num_envs, vectorization_mode=mode, scenario=scenario)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        envs.step(rng.integers(0, envs.single_action_space.n, size=num_envs))
    t0 = time.perf_counter()
    n = 0
    while n < steps:
        envs.step(rng.integers(0, envs.single_action_space.n, size=num_envs))
        n += num_envs
    dt = time.perf_counter() - t0
    envs.close()
    return n / dt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--scenario", default="day-cruise")
    args = parser.parse_args()
    print(f"scenario {args.scenario}, 60 s per step, random masked actions, {args.steps} steps (env resets included)")
    print(f"{'what':>40}  {'steps/s':>9}  {'x real time':>11}")
    for env_id in ("hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"):
        rate, _ = single(env_id, args.scenario, args.steps)
        print(f"{env_id + ', 1 env':>40}  {rate:9.0f}  {rate * 60:11,.0f}")
    for mode in ("sync", "async"):
        rate = vector(mode, args.scenario, args.steps)
        print(f"{'StarNav-v0, ' + mode + ' vector, 2 envs':>40}  {rate:9.0f}  {rate * 60:11,.0f}")
    print("target: >= 200 steps/s for one environment on one core")


if __name__ == "__main__":
    main()
