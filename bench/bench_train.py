"""Training speed: RLlib PPO (agents/rllib.py) beside SB3 MaskablePPO, timesteps per second.

    python bench/bench_train.py [--scenario NAME] [--timesteps N] [--quick] [--json PATH]

Runs in the RLlib virtual environment (``ray[rllib]``, Gymnasium 1.2.2: ``pip install -e
".[rl,rllib]"`` or the venv of tests/test_gymnasium_pin.py), where Stable-Baselines3 runs too.
``hale_env/StarNav-v0`` on ``day-cruise`` (60 s decisions), the same hyperparameters on both
sides (configs/agents/maskable-ppo.yaml: 512 steps per env and rollout, minibatches of 128, 10
epochs, a 64x64 tanh MLP; RLlib's KL penalty off as SB3 has none), 8 flights in all, torch on
one thread. Each measurement times whole iterations (sampling and learning) after a warm-up
iteration:

* RLlib, 1 env runner of the native vector env (8 flights, one numba call, 2 numba threads);
* RLlib, 2 env runners of the native vector env (4 flights each, 1 numba thread each);
* RLlib, 2 env runners of Gymnasium's sync vector env (4 single envs each);
* SB3 MaskablePPO ``learn()`` on the native vector env, 8 flights, 2 threads
  (``bench_env.train_rate``, the figure of the README's Speed table), before and after the
  RLlib cases; the ratio uses their mean.

The RLlib learner runs in the driver (``num_learners=0``), beside the env runners on the
machine's cores. Beside each wall-clock rate, timesteps per CPU second (user and system, of the
driver and the env runners' processes; Linux's /proc): on a machine shared with other work the
wall-clock rates favour the side with more processes, the CPU figure does not. ``--json PATH`` writes ``{"rllib_timesteps_per_s": {...}, "sb3_timesteps_per_s":
.., "sb3_timesteps_per_s_runs": [..], "ratio_best_rllib_to_sb3": ..}``. From the repository's
root: ``PYTHONPATH=. python bench/bench_train.py`` when the project is not installed in that
environment (the env runners import it).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "2")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from bench_env import train_rate  # noqa: E402  (bench/bench_env.py: SB3 MaskablePPO's figure)
from common import cpu_name, write_json  # noqa: E402

ENV_ID = "hale_env/StarNav-v0"
CASES = {  # name -> (env runners, flights per runner, vector mode, numba threads per runner)
    "1 runner, native vector of 8": (1, 8, "native", 2),
    "2 runners, native vector of 4 each": (2, 4, "native", 1),
    "2 runners, sync vector of 4 each": (2, 4, "sync", 1),
}


def _cpu_seconds(pid: int) -> float:
    """User and system CPU seconds of a process, all its threads (Linux: /proc/PID/stat)."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rllib_rate(scenario: str, timesteps: int, runners: int, n_envs: int, vector: str,
               numba_threads: int) -> tuple[float, float]:
    """(timesteps per wall-clock second, timesteps per CPU second of the driver and the env runners)."""
    import ray
    import torch

    from agents.rllib import _steps_of, ppo_config

    torch.set_num_threads(1)
    config = ppo_config(ENV_ID, scenario, seed=0, num_env_runners=runners, n_envs=n_envs, vector=vector,
                        numba_threads=numba_threads)
    if not ray.is_initialized():
        ray.init(include_dashboard=False, log_to_driver=False)
    algo = config.build_algo()
    try:
        start = _steps_of(algo.train())  # warm: the env runners' first resets, numba's cache, the first update
        pids = [os.getpid()]
        if runners:
            pids += algo.env_runner_group.foreach_env_runner(lambda runner: os.getpid(), local_env_runner=False)
        cpu0 = sum(map(_cpu_seconds, pids))
        t0 = time.perf_counter()
        steps = start
        while steps - start < timesteps:
            steps = _steps_of(algo.train())
        wall = time.perf_counter() - t0
        cpu = sum(map(_cpu_seconds, pids)) - cpu0
        return (steps - start) / wall, (steps - start) / cpu
    finally:
        algo.stop()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="day-cruise")
    ap.add_argument("--timesteps", type=int, default=16384, help="timesteps timed per measurement (default 16384)")
    ap.add_argument("--quick", action="store_true", help="the first RLlib case and SB3 only")
    ap.add_argument("--json", default=None, metavar="PATH")
    args = ap.parse_args()
    import gymnasium
    import ray

    out: dict = {"env_id": ENV_ID, "scenario": args.scenario, "timesteps_timed": args.timesteps,
                 "cores": os.cpu_count(), "cpu": cpu_name(),
                 "ray": ray.__version__, "gymnasium": gymnasium.__version__, "rllib_timesteps_per_s": {}}
    print(f"{ENV_ID} on {args.scenario}, PPO with masks, 8 flights in all, torch 1 thread; {os.cpu_count()} cores")
    cases = list(CASES.items())[:1] if args.quick else list(CASES.items())
    sb3_runs = []

    def sb3_once(when: str) -> None:
        cpu0 = time.process_time()
        rate = train_rate(args.scenario, 8, args.timesteps, 2)
        if rate is not None:
            # CPU: the whole call, the warm-up learn() of one rollout (512 x 8 steps) included
            per_cpu = (args.timesteps + 512 * 8) / (time.process_time() - cpu0)
            sb3_runs.append(rate)
            out.setdefault("sb3_timesteps_per_cpu_s_runs", []).append(per_cpu)
            print(f"{'SB3 MaskablePPO learn(), native vector of 8 (' + when + ')':>52}  {rate:7.0f} timesteps/s"
                  f"  {per_cpu:6.0f} per CPU s", flush=True)

    # SB3 before and after the RLlib cases, so that a load that drifts during the bench shows
    sb3_once("before")
    for name, (runners, n_envs, vector, threads) in cases:
        rate, per_cpu = rllib_rate(args.scenario, args.timesteps, runners, n_envs, vector, threads)
        out["rllib_timesteps_per_s"][name] = rate
        out.setdefault("rllib_timesteps_per_cpu_s", {})[name] = per_cpu
        print(f"{'RLlib PPO, ' + name:>52}  {rate:7.0f} timesteps/s  {per_cpu:6.0f} per CPU s", flush=True)
        ray.shutdown()
    sb3_once("after")
    sb3 = float(sum(sb3_runs) / len(sb3_runs)) if sb3_runs else None
    out["sb3_timesteps_per_s_runs"] = sb3_runs
    out["sb3_timesteps_per_s"] = sb3
    if sb3 is None:
        print("SB3 MaskablePPO: skipped (the [rl] extra is not installed)")
    else:
        print(f"{'SB3 MaskablePPO, mean of the two':>52}  {sb3:7.0f} timesteps/s")
        best_name = max(out["rllib_timesteps_per_s"], key=out["rllib_timesteps_per_s"].get)
        best = out["rllib_timesteps_per_s"][best_name]
        out["best_rllib"] = best_name
        out["ratio_best_rllib_to_sb3"] = best / sb3
        print(f"best RLlib ({best_name}) / SB3: {best / sb3:.2f}x")
    write_json(args.json, out)


if __name__ == "__main__":
    main()
