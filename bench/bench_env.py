"""Environment speed on one machine: steps per second at the scenario's 60 s decisions.

    python bench/bench_env.py [--steps N] [--num-envs N] [--scenario NAME] [--train-timesteps N]
                              [--rounds N] [--train-repeats N] [--quick] [--json PATH]

Measures, each after a warm-up (numba's cache, the first resets), with random masked actions
and the episodes' resets included:

* one environment (``gymnasium.make``) of each id;
* the native vector environment (``gymnasium.make_vec(..., vectorization_mode=
  "vector_entry_point")``, N flights in one numba call) on 1 and on 2 threads
  (``numba.set_num_threads``), env-steps per second, and the ratio: one environment, the thread
  counts taking turns in ``--rounds`` rounds of blocks, the best block's rate kept (as
  bench_flight.py keeps the best flight: this shared machine's timings scatter by tens of per
  cent; the medians are printed and written beside it); its actions drawn for all flights at
  once (:func:`hale_env.envs.actions.sample_allowed_batch`);
* Gymnasium's process-based ``AsyncVectorEnv`` with 2 workers, for comparison;
* MaskablePPO (``configs/agents/maskable-ppo.yaml``, torch on one thread) training on the native
  vector environment through :class:`agents.sb3.vec.HaleVecEnv`: timesteps per second of
  ``learn()``, rollouts and gradient steps together, the best of ``--train-repeats`` calls
  (needs the ``[rl]`` extra; skipped without it, and said so).

``--json PATH`` writes ``{"single_steps_per_s": .., "vector_steps_per_s": {"1": .., "2": ..},
"vector_steps_per_s_median": {..}, "vector_thread_ratio": .., "vector_thread_ratio_median": ..,
"async_steps_per_s": .., "train_timesteps_per_s": .., ...}``; the README's speed table comes
from it. Targets (issue "One flight state, many flights at once"): vector >= 1000 env-steps/s
per core, >= 1.8x from 1 to 2 threads, training >= 1000 timesteps/s.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "2")  # the vector env's threads; set per measurement below
os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium  # noqa: E402
import numba  # noqa: E402
import numpy as np  # noqa: E402

import hale_env  # noqa: E402,F401
from common import cpu_name, write_json  # noqa: E402  (bench/common.py)
from hale_env.envs.actions import sample_allowed, sample_allowed_batch  # noqa: E402

IDS = ("hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0")


def single(env_id: str, scenario: str, steps: int) -> float:
    env = gymnasium.make(env_id, scenario=scenario)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    for _ in range(5):  # warm: the numba cache, the first steps
        env.step(sample_allowed(env.action_space, env.unwrapped.action_masks(), rng))
    env.reset(seed=1)
    n, t0 = 0, time.perf_counter()
    while n < steps:
        _, _, term, trunc, _ = env.step(sample_allowed(env.action_space, env.unwrapped.action_masks(), rng))
        n += 1
        if term or trunc:
            env.reset()
    rate = n / (time.perf_counter() - t0)
    env.close()
    return rate


def _native_env(env_id: str, scenario: str, num_envs: int):
    envs = gymnasium.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", scenario=scenario)
    rng = np.random.default_rng(0)
    envs.reset(seed=0)
    space = envs.single_action_space

    def step():  # random allowed actions, all flights' drawn at once (the action source costs little)
        masks = envs.unwrapped.action_masks() if hasattr(envs, "unwrapped") else envs.action_masks()
        envs.step(sample_allowed_batch(space, masks, rng))  # next-step autoreset: the resets are inside

    for _ in range(5):
        step()
    return envs, step


def native(env_id: str, scenario: str, steps: int, num_envs: int, threads: int) -> float:
    numba.set_num_threads(threads)
    envs, step = _native_env(env_id, scenario, num_envs)
    n, t0 = 0, time.perf_counter()
    while n < steps:
        step()
        n += num_envs
    rate = n / (time.perf_counter() - t0)
    envs.close()
    return rate


def native_threads(env_id: str, scenario: str, steps: int, num_envs: int, threads: int, rounds: int) -> dict:
    """Env-steps/s of one native vector env on 1, ..., ``threads`` threads, measured in
    ``rounds`` rounds of blocks of ``steps`` env-steps, the thread counts taking turns (so a
    slow spell of this shared machine falls on all of them alike): per thread count the best
    block's rate and the median block's."""
    envs, step = _native_env(env_id, scenario, num_envs)
    blocks: dict[int, list[float]] = {k: [] for k in range(1, threads + 1)}
    for _ in range(rounds):
        for k in blocks:
            numba.set_num_threads(k)
            step()  # the first step on a new thread count: not timed
            n, t0 = 0, time.perf_counter()
            while n < steps:
                step()
                n += num_envs
            blocks[k].append(n / (time.perf_counter() - t0))
    envs.close()
    return {str(k): {"best": max(v), "median": float(np.median(v))} for k, v in blocks.items()}


def process_based(scenario: str, steps: int, num_envs: int = 2) -> float:
    envs = gymnasium.make_vec("hale_env/StarNav-v0", num_envs=num_envs, vectorization_mode="async", scenario=scenario)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        envs.step(rng.integers(0, envs.single_action_space.n, size=num_envs))
    n, t0 = 0, time.perf_counter()
    while n < steps:
        envs.step(rng.integers(0, envs.single_action_space.n, size=num_envs))
        n += num_envs
    rate = n / (time.perf_counter() - t0)
    envs.close()
    return rate


def train_rate(scenario: str, num_envs: int, timesteps: int, threads: int, repeats: int = 1,
               env_id: str = "hale_env/StarNav-v0") -> float | None:
    try:
        import torch
        from sb3_contrib import MaskablePPO
    except ImportError:
        return None
    from agents.sb3 import make_vec_env
    from agents.sb3.hyperparameters import load_hyperparameters, validate_hyperparameters

    numba.set_num_threads(threads)
    torch.set_num_threads(1)
    hp = validate_hyperparameters("maskable-ppo", load_hyperparameters("maskable-ppo", env_id))
    hp.pop("normalize", None)
    policy = hp.pop("policy")
    env = make_vec_env(env_id, scenario, num_envs, 0, "maskable-ppo", vec="native")
    model = MaskablePPO(policy, env, seed=0, device="cpu", **hp)
    model.learn(hp.get("n_steps", 512) * num_envs)  # warm: the first rollout and update
    rate = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        model.learn(timesteps, reset_num_timesteps=False)
        rate = max(rate, timesteps / (time.perf_counter() - t0))
    env.close()
    return rate


def pointing_task(args) -> dict:
    """The pointing task's targets: StarTrack-v0's native vector env (``day-track``, 10 s a step)
    against StarNav-v0's (``day-cruise``, 60 s) on one thread, in alternating rounds of blocks
    (the best block's rate of each), its 2-thread rate, and MaskablePPO's timesteps/s on it."""
    blocks = {"track_1": [], "nav_1": [], "track_2": []}
    cases = {"track_1": ("hale_env/StarTrack-v0", "day-track", 1), "nav_1": ("hale_env/StarNav-v0", "day-cruise", 1),
             "track_2": ("hale_env/StarTrack-v0", "day-track", 2)}
    envs = {k: _native_env(e, sc, args.num_envs) for k, (e, sc, _) in cases.items()}
    block = max(args.steps // 2, 20 * args.num_envs)
    for _ in range(args.rounds):
        for k, (_, _, threads) in cases.items():
            numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
            step = envs[k][1]
            n, t0 = 0, time.perf_counter()
            while n < block:
                step()
                n += args.num_envs
            blocks[k].append(n / (time.perf_counter() - t0))
    out = {k: max(v) for k, v in blocks.items()}
    out["track_over_nav_1_thread"] = out["track_1"] / out["nav_1"]
    print(f"pointing task: {args.rounds} rounds of {block} env-steps, taking turns; best block")
    print(f"{'StarTrack-v0 (day-track, 10 s), native vector, 1 thread':>60}  {out['track_1']:9.0f}")
    print(f"{'StarNav-v0 (day-cruise, 60 s), native vector, 1 thread':>60}  {out['nav_1']:9.0f}")
    print(f"{'StarTrack-v0 / StarNav-v0, 1 thread (target >= 3x)':>60}  {out['track_over_nav_1_thread']:9.2f}x")
    print(f"{'StarTrack-v0, native vector, 2 threads':>60}  {out['track_2']:9.0f}")
    rate = train_rate("day-track", args.num_envs, args.train_timesteps, 2, args.train_repeats,
                      env_id="hale_env/StarTrack-v0")
    out["train_timesteps_per_s"] = rate
    if rate is not None:
        out["train_over_env_2_threads"] = rate / out["track_2"]
        print(f"{'MaskablePPO learn() on it, 2 threads (target >= half the env)':>60}  {rate:9.0f}  "
              f"({out['train_over_env_2_threads']:.2f} of the env's 2-thread rate)")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000, help="steps per single-env measurement (default 3000)")
    ap.add_argument("--num-envs", type=int, default=8, help="flights of the native vector env (default 8)")
    ap.add_argument("--scenario", default="day-cruise")
    ap.add_argument("--train-timesteps", type=int, default=32768, help="MaskablePPO timesteps timed (default 32768)")
    ap.add_argument("--rounds", type=int, default=10, help="rounds of the 1-vs-2-thread blocks (default 10)")
    ap.add_argument("--train-repeats", type=int, default=2, help="timed learn() calls, the best kept (default 2)")
    ap.add_argument("--quick", action="store_true", help="StarNav-v0 only, and no training")
    ap.add_argument("--track", action="store_true", help="the pointing task's measurement only (StarTrack-v0 "
                                                            "against StarNav-v0, and MaskablePPO on it)")
    ap.add_argument("--json", default=None, metavar="PATH")
    args = ap.parse_args()
    for name in ("steps", "num_envs", "train_timesteps", "rounds", "train_repeats"):
        if getattr(args, name) < 1:
            ap.error(f"--{name.replace('_', '-')} must be at least 1, got {getattr(args, name)}")
    cores = os.cpu_count()
    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    if args.track:
        out = {"cpu": cpu_name(), "cores": cores, **pointing_task(args)}
        write_json(args.json, out)
        return
    out: dict = {"scenario": args.scenario, "decision_interval_s": 60, "num_envs": args.num_envs,
                 "cpu": cpu_name(), "cores": cores}
    print(f"scenario {args.scenario}, 60 s per step, random masked actions, resets included; {cores} cores")
    print(f"{'what':>52}  {'steps/s':>9}  {'x real time':>11}")

    def row(what, rate):
        print(f"{what:>52}  {rate:9.0f}  {rate * 60:11,.0f}")

    ids = IDS[:1] if args.quick else IDS
    out["single_steps_per_s_by_id"] = {}
    for env_id in ids:
        rate = single(env_id, args.scenario, args.steps)
        out["single_steps_per_s_by_id"][env_id] = rate
        row(f"{env_id}, 1 env", rate)
    out["single_steps_per_s"] = out["single_steps_per_s_by_id"][IDS[0]]
    vec_steps = max(args.steps * 2, 40 * args.num_envs)
    block = max(vec_steps // args.rounds, 20 * args.num_envs)
    by_threads = native_threads(IDS[0], args.scenario, block, args.num_envs, threads, args.rounds)
    out["vector_steps_per_s"] = {k: v["best"] for k, v in by_threads.items()}
    out["vector_steps_per_s_median"] = {k: v["median"] for k, v in by_threads.items()}
    out["vector_rounds"], out["vector_block_steps"] = args.rounds, block
    print(f"native vector: {args.rounds} rounds of {block} env-steps per thread count, taking turns; "
          f"best block (median block)")
    for k, v in by_threads.items():
        print(f"{f'StarNav-v0, native vector, {args.num_envs} envs, {k} thread' + ('s' if int(k) > 1 else ''):>52}  "
              f"{v['best']:9.0f}  {v['best'] * 60:11,.0f}  ({v['median']:.0f})")
    if threads >= 2:
        out["vector_thread_ratio"] = out["vector_steps_per_s"]["2"] / out["vector_steps_per_s"]["1"]
        out["vector_thread_ratio_median"] = (out["vector_steps_per_s_median"]["2"]
                                             / out["vector_steps_per_s_median"]["1"])
        print(f"{'native vector, 2 threads / 1 thread':>52}  {out['vector_thread_ratio']:9.2f}x  "
              f"(medians {out['vector_thread_ratio_median']:.2f}x)")
    if not args.quick:
        for env_id in IDS[1:]:
            rate = native(env_id, args.scenario, vec_steps, args.num_envs, threads)
            out.setdefault("vector_steps_per_s_by_id", {})[env_id] = rate
            row(f"{env_id.split('/')[1]}, native vector, {threads} threads", rate)
    rate = process_based(args.scenario, args.steps)
    out["async_steps_per_s"] = rate
    row("StarNav-v0, AsyncVectorEnv, 2 processes", rate)
    if not args.quick:
        rate = train_rate(args.scenario, args.num_envs, args.train_timesteps, threads, args.train_repeats)
        out["train_timesteps_per_s"] = rate
        if rate is None:
            print("MaskablePPO training: skipped (the [rl] extra is not installed)")
        else:
            print(f"{f'MaskablePPO learn(), native vector, {args.num_envs} envs, {threads} threads':>52}  "
                  f"{rate:9.0f}  timesteps/s")
    print("targets: native vector >= 1000 env-steps/s per core and >= 1.8x on 2 threads; training >= 1000 "
          "timesteps/s")
    write_json(args.json, out)


if __name__ == "__main__":
    main()
