"""Decision time of the committed learned agents and of the pointing task's planner, one machine.

    python bench/bench_decision.py [--decisions N] [--batch N] [--rounds N] [--json PATH]

The planner's wall time per decision over ``--decisions`` decisions of a day-track flight of
StarTrack-v0 (seed 100000). On the observations of a flight of its own id (the same seed and
length, its own decisions flown), each committed model's ``SB3Policy.predict`` on one observation
with the environment's mask: through the numpy actor
(:class:`agents.sb3.policy.MlpActor`, the default) and through Stable-Baselines3's torch path
(``fast=False``), the two taking turns in ``--rounds`` rounds, the best round kept (this shared
machine's timings scatter by tens of per cent); then a batch of ``--batch`` observations at once
(the best round), decisions per second. Printed: microseconds per decision, the numpy path's speed-up over torch,
and the distilled planner's time as a fraction of the planner's (the pointing task's goal: at
most 1 %). Torch on one thread, as in training. ``--json PATH`` writes the figures.
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium  # noqa: E402
import numpy as np  # noqa: E402

import hale_env  # noqa: E402,F401
from common import cpu_name, write_json  # noqa: E402  (bench/common.py)

TRACK = ("hale_env/StarTrack-v0", "day-track")


def _flown(env, policy, decisions: int):
    """(observations, masks, the policy's mean seconds per decision) of a flight of ``env`` from
    seed 100000 with ``policy``'s own decisions flown."""
    obs, _ = env.reset(seed=100000)
    xs, ms, spent = [], [], 0.0
    for _ in range(decisions):
        mask = env.unwrapped.action_masks()
        t0 = time.perf_counter()
        action, _ = policy.predict(obs, action_masks=mask)
        spent += time.perf_counter() - t0
        xs.append(obs)
        ms.append(mask)
        obs, _, term, trunc, _ = env.step(action)
        if term or trunc:
            break
    return np.stack(xs), np.stack(ms), spent / len(xs)


def _per_decision(policy, obs: np.ndarray, masks: np.ndarray) -> float:
    t0 = time.perf_counter()
    for o, m in zip(obs, masks):
        policy.predict(o, action_masks=m)
    return (time.perf_counter() - t0) / len(obs)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--decisions", type=int, default=120, help="decisions of the flight (default 120)")
    ap.add_argument("--batch", type=int, default=256, help="observations of the batch call (default 256)")
    ap.add_argument("--rounds", type=int, default=5, help="rounds, the paths taking turns (default 5)")
    ap.add_argument("--json", default=None, metavar="PATH")
    args = ap.parse_args()
    for name in ("decisions", "batch", "rounds"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} must be at least 1, got {getattr(args, name)}")
    import torch

    from agents.policies.registry import make_policy
    from agents.sb3.model import builtin_dir, read_metadata
    from agents.sb3.policy import SB3Policy

    torch.set_num_threads(1)
    track = gymnasium.make(TRACK[0], scenario=TRACK[1])
    _, _, planner_s = _flown(track, make_policy("planner", track), args.decisions)
    track.close()
    cpu = cpu_name()
    print(f"decision time, {cpu}, {os.cpu_count()} cores; {TRACK[0]} {TRACK[1]}, flights from seed 100000")
    print(f"{'planner (beam search, its defaults), per decision':>58}  {planner_s * 1e6:10.1f} us")
    out: dict = {"cpu": cpu, "cores": os.cpu_count(), "decisions": args.decisions, "planner_s": planner_s, "models": {}}
    for path in sorted(builtin_dir().glob("*.zip")):
        meta = read_metadata(path)
        env = gymnasium.make(meta["env_id"], scenario=meta["scenario"])
        fast, slow = SB3Policy.load(path, env), SB3Policy.load(path, env, fast=False)
        x, m, _ = _flown(env, slow, args.decisions)  # the model's own flight (its torch answers)
        rows = np.arange(args.batch) % len(x)  # the flight's observations repeated to the batch's size
        xb, mb = x[rows], m[rows]
        times = {"numpy": [], "torch": [], "batch": []}
        for _ in range(args.rounds):
            times["numpy"].append(_per_decision(fast, x, m))
            times["torch"].append(_per_decision(slow, x, m))
            t0 = time.perf_counter()
            fast.predict(xb, action_masks=mb)
            times["batch"].append(time.perf_counter() - t0)
        best = {k: min(v) for k, v in times.items()}
        batch_rate = args.batch / best["batch"]
        entry = {"numpy_s": best["numpy"], "torch_s": best["torch"], "speedup": best["torch"] / best["numpy"],
                 "batch_decisions_per_s": batch_rate}
        if meta["env_id"] == TRACK[0]:
            entry["over_planner"] = best["numpy"] / planner_s
        out["models"][path.name] = entry
        extra = f", {entry['over_planner'] * 100:.2f} % of the planner" if "over_planner" in entry else ""
        print(f"{path.stem:>58}  {best['numpy'] * 1e6:10.1f} us numpy, {best['torch'] * 1e6:.1f} us torch "
              f"({entry['speedup']:.1f}x){extra}; batch of {args.batch}: {batch_rate:,.0f} decisions/s")
        env.close()
    write_json(args.json, out)


if __name__ == "__main__":
    main()
