"""A hand-written planner distilled into a network: behaviour cloning with DAgger (Ross, Gordon and
Bagnell 2011, "A reduction of imitation learning and structured prediction to no-regret online
learning").

The student is a MaskablePPO policy network of the environment's hyperparameters
(``configs/agents/maskable-ppo.yaml``), so the result is a hale-env model file like any that
``hale-env train`` saves, evaluable as ``NAME=PATH``. Iteration 0 flies the teacher's own
episodes; iteration j >= 1 flies episodes in which each decision is the teacher's with probability
``beta0 ** j`` and the student's (its most probable allowed action) otherwise, and the teacher
labels every state visited either way: the student learns the teacher's answers on the states its
own mistakes lead to. After each iteration the student is fitted on everything gathered so far:
cross-entropy of the teacher's action under the student's masked action distribution, minibatches
of ``batch_size``, ``epochs`` passes, Adam. The observations are normalised by the mean and
variance of everything gathered (kept in the model file as VecNormalize statistics, so the model
acts on raw observations as a trained one does). Episodes fly the training seeds ``seed + 1000 j
+ e``, never the evaluation's held-out seeds (100000 onward).

``python -m agents.sb3.distill --env hale_env/StarTrack-v0 --scenario day-track --teacher planner
--iterations 4 --episodes 4 --out agents/models/distilled_StarTrack-v0_day-track.zip``
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ..common import describe_space, versions
from ..policies.registry import make_policy
from .env import make_vec_env
from .hyperparameters import load_hyperparameters, validate_hyperparameters
from .model import save_model

ALGO = "maskable-ppo"


def _episode(env, teacher, student, beta: float, seed: int, rng: np.random.Generator, vn_stats):
    """One episode: (observations, masks, the teacher's actions) of every decision; the action
    flown is the teacher's with probability beta, else the student's."""
    import torch

    obs, _ = env.reset(seed=seed)
    xs, ms, ys = [], [], []
    done = False
    while not done:
        mask = env.unwrapped.action_masks()
        label, _ = teacher.predict(obs, action_masks=mask)
        xs.append(obs.copy())
        ms.append(mask.copy())
        ys.append(int(label))
        action = int(label)
        if student is not None and rng.random() >= beta:
            x = torch.as_tensor(((obs - vn_stats[0]) / np.sqrt(vn_stats[1] + 1e-8)).clip(-10, 10)[None], dtype=torch.float32)
            with torch.no_grad():
                action = int(student.policy.get_distribution(x, action_masks=mask[None]).distribution.probs.argmax())
        obs, _, term, trunc, _ = env.step(action)
        done = term or trunc
    return np.array(xs), np.array(ms), np.array(ys)


def _fit(model, X, M, Y, mean, var, epochs: int, batch_size: int, lr: float, rng: np.random.Generator) -> float:
    """Fit the policy's action head on the data; returns the agreement with the labels after."""
    import torch

    Xn = torch.as_tensor(((X - mean) / np.sqrt(var + 1e-8)).clip(-10, 10), dtype=torch.float32)
    Mt, Yt = np.asarray(M, dtype=bool), torch.as_tensor(Y, dtype=torch.long)
    opt = torch.optim.Adam(model.policy.parameters(), lr=lr)
    n = len(Y)
    for _ in range(epochs):
        order = rng.permutation(n)
        for s in range(0, n, batch_size):
            idx = order[s:s + batch_size]
            dist = model.policy.get_distribution(Xn[idx], action_masks=Mt[idx])
            loss = -dist.log_prob(Yt[idx]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        probs = model.policy.get_distribution(Xn, action_masks=Mt).distribution.probs
    return float((probs.argmax(dim=1) == Yt).float().mean())


def distill(env_id: str, scenario: str, out: str | Path, teacher: str = "planner", iterations: int = 4,
            episodes: int = 4, beta0: float = 0.5, epochs: int = 20, batch_size: int = 256, lr: float = 1e-3,
            seed: int = 0, overrides: dict | None = None, progress: bool = True, argv: list[str] | None = None) -> Path:
    """Distil the hand-written ``teacher`` (a policy spec) into a MaskablePPO network by DAgger
    (module docstring); writes the model to ``out`` and returns its path."""
    import torch
    from stable_baselines3.common.vec_env import VecNormalize

    for name, v in (("iterations", iterations), ("episodes", episodes), ("epochs", epochs), ("batch_size", batch_size)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    if not 0.0 <= beta0 <= 1.0:
        raise ValueError(f"beta0 must lie in [0, 1], got {beta0!r}")
    if not (lr > 0.0 and np.isfinite(lr)):
        raise ValueError(f"lr must be a positive finite number, got {lr!r}")
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    overrides = dict(overrides or {})
    env = gym.make(env_id, scenario=scenario, **overrides)
    teacher_policy = make_policy(teacher, env)
    raw_hp = load_hyperparameters(ALGO, env_id)
    hp = validate_hyperparameters(ALGO, dict(raw_hp))
    hp.pop("normalize", None)
    hp.pop("frame_stack", None)
    policy = hp.pop("policy")
    venv = make_vec_env(env_id, scenario, 1, seed, ALGO, overrides)
    from sb3_contrib import MaskablePPO

    model = MaskablePPO(policy, venv, seed=seed, device="cpu", **hp)
    rng = np.random.default_rng(seed)
    X = M = Y = None
    stats = None
    log = []
    t0 = time.perf_counter()
    for it in range(iterations):
        beta = 1.0 if it == 0 else beta0 ** it
        for e in range(episodes):
            x, m, y = _episode(env, teacher_policy, model if it else None, beta, seed + 1000 * it + e, rng, stats)
            X = x if X is None else np.concatenate([X, x])
            M = m if M is None else np.concatenate([M, m])
            Y = y if Y is None else np.concatenate([Y, y])
        stats = (X.mean(axis=0), X.var(axis=0))
        agree = _fit(model, X, M, Y, stats[0], stats[1], epochs, batch_size, lr, rng)
        log.append({"iteration": it, "beta": beta, "samples": int(len(Y)), "agreement": round(agree, 4),
                    "seconds": round(time.perf_counter() - t0, 1)})
        if progress:
            print(f"DAgger iteration {it + 1}/{iterations}: beta {beta:.3g}, {len(Y)} labelled decisions, "
                  f"agreement with the teacher {100 * agree:.1f} %, {time.perf_counter() - t0:.0f} s", flush=True)
    vn = VecNormalize(venv, training=False, norm_obs=True, norm_reward=False, clip_obs=10.0, epsilon=1e-8)
    vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = stats[0].astype(np.float64), stats[1].astype(np.float64), float(len(Y))
    meta: dict[str, Any] = {
        "algo": ALGO, "env_id": env_id, "scenario": scenario, "overrides": overrides,
        "scenario_config": env.unwrapped.scenario.model_dump(mode="json"),
        "action_space": describe_space(env.action_space),
        "hyperparameters": {"policy": policy, **raw_hp, "normalize": True},
        "kind": "distilled", "teacher": teacher, "dagger": log, "seed": seed,
        "command": "python -m agents.sb3.distill " + " ".join(argv if argv is not None else sys.argv[1:]),
        "saved_utc": dt.datetime.now(dt.timezone.utc).isoformat(timespec="seconds"),
        "versions": versions(("stable_baselines3", "sb3_contrib", "torch", "gymnasium")),
    }
    path = save_model(model, out, meta, vecnormalize=vn, optimizer=False)
    venv.close()
    env.close()
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", required=True, help="environment id")
    ap.add_argument("--scenario", required=True)
    ap.add_argument("--teacher", default="planner", help="the policy spec distilled (default planner)")
    ap.add_argument("--iterations", type=int, default=4)
    ap.add_argument("--episodes", type=int, default=4, help="episodes per iteration")
    ap.add_argument("--beta0", type=float, default=0.5, help="the teacher's share at iteration j: beta0 ** j")
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True, type=Path, help="the model file to write (PATH.zip)")
    args = ap.parse_args(argv)
    try:
        path = distill(args.env, args.scenario, args.out, teacher=args.teacher, iterations=args.iterations,
                       episodes=args.episodes, beta0=args.beta0, epochs=args.epochs, seed=args.seed,
                       argv=argv if argv is not None else sys.argv[1:])
    except ValueError as exc:
        print(f"distill: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
