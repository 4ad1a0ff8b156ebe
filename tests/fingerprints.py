"""Fingerprints of every environment's behaviour, committed in ``tests/data/fingerprints.json``.

    python tests/fingerprints.py record            # re-record (after a version bump, see below)
    python tests/fingerprints.py compare           # what differs from the committed file, and by how much

A fingerprint is a SHA-256 of what a user of an environment sees, in order: the observations,
rewards, ``terminated`` / ``truncated`` flags and every numeric ``info`` entry of a few episodes
flown from fixed seeds with fixed random allowed actions. Per registered id and scenario: two
30-minute episodes of the single environment. Per id: 20 steps of a 3-flight native vector
environment with 15-minute episodes (so that flights end and restart inside the run), with
next-step and with same-step autoreset. And the flight alone: four one-hour flights
(refraction-corrected and uncorrected navigator, the ``paper-table2`` and the ``tactical`` IMU),
their whole per-update records.

``tests/test_fingerprints.py`` holds the environments to these. Gymnasium's convention is that
an environment whose results change gets a new version: a change of behaviour fails the suite
until the id's version is bumped, its class docstring's "Version History" says what changed, and
the fingerprints are recorded again. A refactoring or a speed change must leave every one equal.
Beside each hash the file keeps the episode's rewards, so that a failure can say whether the
difference is at the rounding level (a platform's arithmetic) or a change of behaviour.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
from pathlib import Path

import gymnasium
import numpy as np

import hale_env  # noqa: F401  (registers the ids)
from hale_env.envs import ENV_IDS
from hale_env.envs.actions import sample_allowed
from hale_env.flight import Flight, FlightConfig
from hale_env.scenario import SCENARIO_DIR

PATH = Path(__file__).resolve().parent / "data" / "fingerprints.json"
EPISODE_SEEDS = (11, 12)
EPISODE_S = 1800.0
ACTION_SEED = 1
VECTOR_FLIGHTS, VECTOR_STEPS, VECTOR_EPISODE_S, VECTOR_SEED = 3, 20, 900.0, 5
FLIGHT_S = 3600.0


def _is_track(env_id: str) -> bool:
    return env_id == "hale_env/StarTrack-v0"


def scenarios(env_id: str | None = None) -> list[str]:
    """The scenarios of configs/scenarios an id flies: the pointing task's (those with trackers) for
    hale_env/StarTrack-v0, the others for the StarNav ids; every scenario without an id."""
    from hale_env.scenario import load_scenario

    names = sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
    if env_id is None:
        return names
    return [n for n in names if (load_scenario(n).n_trackers > 0) == _is_track(env_id)]


def vector_scenario(env_id: str) -> str:
    return "day-track" if _is_track(env_id) else "day-cruise"


def _hash_info(h, info: dict) -> None:
    for key in sorted(info):
        value = info[key]
        if key == "final_info":
            for d in value:
                if isinstance(d, dict):
                    _hash_info(h, d)
        elif isinstance(value, dict):
            _hash_info(h, value)
        elif isinstance(value, np.ndarray) and value.dtype != object:
            h.update(key.encode())
            h.update(np.ascontiguousarray(value).tobytes())
        elif isinstance(value, (bool, float, int, np.bool_, np.floating, np.integer)):
            h.update(key.encode())
            h.update(np.asarray(value).tobytes())


def episode_fingerprint(env_id: str, scenario: str) -> dict:
    """Two episodes of the single environment of ``env_id`` on ``scenario``."""
    env = gymnasium.make(env_id, scenario=scenario, episode_s=EPISODE_S)
    rng = np.random.default_rng(ACTION_SEED)
    h = hashlib.sha256()
    rewards = []
    for seed in EPISODE_SEEDS:
        obs, info = env.reset(seed=seed)
        h.update(obs.tobytes())
        _hash_info(h, info)
        while True:
            obs, reward, terminated, truncated, info = env.step(
                sample_allowed(env.action_space, env.unwrapped.action_masks(), rng))
            h.update(obs.tobytes())
            h.update(np.float64(reward).tobytes())
            h.update(np.array([terminated, truncated]).tobytes())
            _hash_info(h, info)
            rewards.append(float(reward))
            if terminated or truncated:
                break
    env.close()
    return {"sha256": h.hexdigest(), "rewards": rewards}


def vector_fingerprint(env_id: str, autoreset_mode: str) -> dict:
    """Steps of a native vector environment of ``env_id`` on ``day-cruise`` (``day-track`` for the
    pointing task)."""
    envs = gymnasium.make_vec(env_id, num_envs=VECTOR_FLIGHTS, vectorization_mode="vector_entry_point",
                              scenario=vector_scenario(env_id), autoreset_mode=autoreset_mode, episode_s=VECTOR_EPISODE_S)
    rng = np.random.default_rng(ACTION_SEED)
    obs, info = envs.reset(seed=VECTOR_SEED)
    h = hashlib.sha256(obs.tobytes())
    _hash_info(h, info)
    rewards = []
    for _ in range(VECTOR_STEPS):
        actions = np.array([sample_allowed(envs.single_action_space, m, rng) for m in envs.action_masks()])
        obs, reward, terminated, truncated, info = envs.step(actions)
        for a in (obs, reward, terminated, truncated):
            h.update(np.ascontiguousarray(a).tobytes())
        _hash_info(h, info)
        rewards.extend(float(r) for r in reward)
    envs.close()
    return {"sha256": h.hexdigest(), "rewards": rewards}


FLIGHT_CASES = [(mode, imu) for mode in ("corrected", "uncorrected") for imu in ("paper-table2", "tactical")]


def flight_fingerprint(mode: str, imu: str) -> dict:
    """A one-hour flight's whole record (every field of every update, to the byte)."""
    cfg = FlightConfig.from_dict({"navigator": {"mode": mode}, "imu": {"preset": imu}})
    rows = Flight(cfg, seed=3).advance(FLIGHT_S).rows
    h = hashlib.sha256()
    for name in rows.dtype.names:
        h.update(name.encode())
        h.update(np.ascontiguousarray(rows[name]).tobytes())
    return {"sha256": h.hexdigest(), "rewards": rows["horizontal_error_m"][::60].tolist()}


def record_all() -> dict:
    out: dict = {"envs": {}, "vector": {}, "flight": {}}
    for env_id in sorted(ENV_IDS):
        out["envs"][env_id] = {sc: episode_fingerprint(env_id, sc) for sc in scenarios(env_id)}
        out["vector"][env_id] = {mode: vector_fingerprint(env_id, mode) for mode in ("next_step", "same_step")}
    for mode, imu in FLIGHT_CASES:
        out["flight"][f"{mode}/{imu}"] = flight_fingerprint(mode, imu)
    return out


def reward_difference(old: dict, new: dict) -> str:
    """How the rewards of two fingerprints differ, in words (for a failure's message)."""
    a, b = np.asarray(old.get("rewards", [])), np.asarray(new.get("rewards", []))
    if a.shape != b.shape:
        return f"the episodes differ in length ({a.size} rewards against {b.size})"
    if a.size == 0:
        return "no rewards to compare"
    rel = float(np.max(np.abs(a - b) / np.maximum(np.abs(a), 1e-300)))
    if rel == 0.0:
        return "the rewards are equal to the bit (observations or infos differ)"
    return f"the rewards differ by up to {rel:.3g} relative ({'rounding level' if rel < 1e-9 else 'a change of behaviour'})"


def compare(committed: dict, now: dict) -> list[str]:
    lines = []
    for group in ("envs", "vector", "flight"):
        old, new = committed.get(group, {}), now.get(group, {})
        for key in sorted(set(old) | set(new)):
            a, b = old.get(key), new.get(key)
            if group == "flight":
                a, b = {"": a} if a else {}, {"": b} if b else {}
            for sub in sorted(set(a or {}) | set(b or {})):
                x, y = (a or {}).get(sub), (b or {}).get(sub)
                name = f"{group} {key} {sub}".rstrip()
                if x is None or y is None:
                    lines.append(f"DIFF {name}: {'new' if x is None else 'gone'}")
                elif x["sha256"] != y["sha256"]:
                    lines.append(f"DIFF {name}: {reward_difference(x, y)}")
                else:
                    lines.append(f"SAME {name}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("command", choices=("record", "compare"))
    ap.add_argument("--path", type=Path, default=PATH, help=f"the fingerprint file (default {PATH})")
    args = ap.parse_args(argv)
    now = record_all()
    if args.command == "record":
        args.path.parent.mkdir(parents=True, exist_ok=True)
        args.path.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"wrote {args.path}")
        return 0
    lines = compare(json.loads(args.path.read_text()), now)
    print("\n".join(lines))
    return 1 if any(line.startswith("DIFF") for line in lines) else 0


if __name__ == "__main__":
    sys.exit(main())
