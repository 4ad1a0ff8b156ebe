"""Fingerprints of flights and episodes, to check that a change leaves the numbers alone.

    python docs/diagnostics/fingerprints.py record OUT.npz     # before the change
    python docs/diagnostics/fingerprints.py record NEW.npz     # after it (numba's __pycache__ cleared)
    python docs/diagnostics/fingerprints.py compare OUT.npz NEW.npz

``record`` flies, each from fixed seeds and fixed random allowed actions: four 1 h flights
(corrected and uncorrected navigator, the ``paper-table2`` and the ``tactical`` IMU), keeping
their whole records; 120 steps of one environment of each id on ``day-cruise``; 60 steps of a
3-flight native vector environment of ``StarNavJoint-v0``; and 40 steps of 4-flight native
vector environments of ``StarNav-v0`` and ``StarNavManoeuvre-v0`` with 15-minute episodes (so
that flights end and restart inside the run), with next-step and with same-step autoreset. Of an
episode it keeps a SHA-256 of its observations, rewards, ends and every numeric info, in order.
``compare`` says, per fingerprint, SAME or DIFF (records field by field, to the byte), and exits
with 1 on any difference. A diagnostic for contributors, not a test: the tests hold the physics
to tolerances; this holds a refactoring or a speed change to the bit.
"""

from __future__ import annotations

import argparse
import hashlib
import sys

import gymnasium
import numpy as np

import hale_env  # noqa: F401  (registers the ids)
from hale_env.envs.actions import sample_allowed
from hale_env.flight import Flight, FlightConfig

IDS = ("hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0")


def _hash_info(h, info: dict) -> None:
    for key in sorted(info):
        value = info[key]
        if key == "final_info":
            for d in value:
                if isinstance(d, dict):
                    _hash_info(h, d)
        elif isinstance(value, np.ndarray) and value.dtype != object:
            h.update(key.encode())
            h.update(np.ascontiguousarray(value).tobytes())
        elif isinstance(value, (float, int, np.floating, np.integer)):
            h.update(key.encode())
            h.update(np.asarray(value).tobytes())


def record(path: str) -> None:
    out: dict[str, np.ndarray] = {}
    sensors = Flight(seed=0).sensors
    for mode in ("corrected", "uncorrected"):
        for imu in ("paper-table2", "tactical"):
            cfg = FlightConfig.from_dict({"navigator": {"mode": mode}, "imu": {"preset": imu}})
            out[f"flight_{mode}_{imu}"] = Flight(cfg, seed=3, sensors=sensors).advance(3600.0).rows.copy()
    for env_id in IDS:
        env = gymnasium.make(env_id, scenario="day-cruise")
        rng = np.random.default_rng(1)
        obs, info = env.reset(seed=11)
        h = hashlib.sha256(obs.tobytes())
        for _ in range(120):
            obs, reward, terminated, truncated, info = env.step(
                sample_allowed(env.action_space, env.unwrapped.action_masks(), rng))
            h.update(obs.tobytes())
            h.update(np.float64(reward).tobytes())
            _hash_info(h, info)
            if terminated or truncated:
                break
        out["env_" + env_id.split("/")[1]] = np.frombuffer(h.digest(), np.uint8)
    cases = [("hale_env/StarNavJoint-v0", 3, 60, {}, "next_step", 2, 5)]
    cases += [(env_id, 4, 40, {"episode_s": 900.0}, mode, 3, 7)
              for mode in ("next_step", "same_step") for env_id in IDS[:2]]
    for env_id, n, steps, overrides, mode, action_seed, seed in cases:
        envs = gymnasium.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", scenario="day-cruise",
                                  autoreset_mode=mode, **overrides)
        rng = np.random.default_rng(action_seed)
        obs, _ = envs.reset(seed=seed)
        h = hashlib.sha256(obs.tobytes())
        for _ in range(steps):
            actions = np.array([sample_allowed(envs.single_action_space, m, rng) for m in envs.action_masks()])
            obs, reward, terminated, truncated, info = envs.step(actions)
            for a in (obs, reward, terminated, truncated):
                h.update(np.ascontiguousarray(a).tobytes())
            _hash_info(h, info)
        out[f"vec_{mode}_{n}_{env_id.split('/')[1]}"] = np.frombuffer(h.digest(), np.uint8)
    np.savez(path, **out)
    print(f"wrote {path}: {', '.join(sorted(out))}")


def compare(a_path: str, b_path: str) -> bool:
    a, b = np.load(a_path), np.load(b_path)
    same_all = sorted(a.files) == sorted(b.files)
    if not same_all:
        print(f"DIFF the fingerprints differ in name: {sorted(set(a.files) ^ set(b.files))}")
    for key in sorted(set(a.files) & set(b.files)):
        x, y = a[key], b[key]
        if x.dtype.names:
            same = x.shape == y.shape and x.dtype == y.dtype and all(
                np.ascontiguousarray(x[f]).tobytes() == np.ascontiguousarray(y[f]).tobytes() for f in x.dtype.names)
        else:
            same = x.tobytes() == y.tobytes()
        same_all &= same
        print(("SAME " if same else "DIFF ") + key)
    print("all bit-identical" if same_all else "DIFFERENCES")
    return same_all


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="fly the fingerprints and write them")
    rec.add_argument("out")
    cmp = sub.add_parser("compare", help="compare two recordings, field by field")
    cmp.add_argument("a")
    cmp.add_argument("b")
    args = ap.parse_args()
    if args.command == "record":
        record(args.out)
    else:
        sys.exit(0 if compare(args.a, args.b) else 1)


if __name__ == "__main__":
    main()
