"""Can a policy learn the clairvoyant bound's (or a planner's) choices from the observation? Behaviour cloning.

    python docs/diagnostics/imitate_bound.py [--env ID] [--teacher SPEC] [--sigmas] [--episodes 140]
        [--jobs 2] [--epochs 100] [--reference CSV] [--out DIR]

Flies the teacher, by default the corridor-bound lookahead (``lookahead:horizon=5,corridor=1``;
``--teacher info-greedy:horizon=10`` the planner on the aircraft's own model), on the training
seeds 0..EPISODES-1 of ``day-cruise`` (in JOBS processes, one numba thread each), keeps every
decision's observation, mask and the teacher's action, and fits a MaskablePPO policy of the
committed models' network (configs/agents/maskable-ppo.yaml's policy_kwargs) to them by maximum likelihood (Adam, lr 1e-3,
minibatches of 256; the last tenth of the episodes held out for the accuracy). Then it flies
the fitted policy on the held-out seeds 100000-100029, its manoeuvres held to the corridor rule
the teachers keep (``agents.policies.corridor_allowed_at``), and prints its mean position error,
return and route cost, with the paired differences from the policy named ``info-greedy`` in
``--reference`` (an evaluation CSV of the same seeds, e.g. ``hale-env evaluate ... --policies
info-greedy``). A diagnostic, not a test.
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from multiprocessing import get_context
from pathlib import Path

import numpy as np

HELD_OUT = 100_000


BOUND = "lookahead:horizon=5,corridor=1"


def _collect(job):
    env_id, teacher, sigmas, seeds = job
    os.environ["NUMBA_NUM_THREADS"] = "1"
    import gymnasium

    import hale_env  # noqa: F401  (registers the ids)
    from agents.policies import make_policy
    from ppo_with_sigmas import filter_sigmas

    env = gymnasium.make(env_id, scenario="day-cruise")
    bound = make_policy(teacher, env)
    obs_l, mask_l, act_l, seed_l = [], [], [], []
    for seed in seeds:
        obs, _ = env.reset(seed=int(seed))
        done = False
        while not done:
            mask = env.unwrapped.action_masks()
            action, _ = bound.predict(obs, action_masks=mask)
            obs_l.append(np.concatenate([obs, filter_sigmas(env.unwrapped.core.batch.rows)[0]]) if sigmas else obs)
            mask_l.append(mask)
            act_l.append(np.asarray(action))
            seed_l.append(seed)
            obs, _, term, trunc, _ = env.step(action)
            done = term or trunc
    return np.array(obs_l), np.array(mask_l), np.array(act_l), np.array(seed_l)


def committed_hyperparameters(env_id: str) -> dict:
    """configs/agents/maskable-ppo.yaml for ``env_id``, as ``hale-env train`` reads it (without
    observation normalisation, which these probes do not do)."""
    from agents.train import load_hyperparameters, validate_hyperparameters

    hp = validate_hyperparameters("maskable-ppo", load_hyperparameters("maskable-ppo", env_id))
    if hp.pop("normalize"):
        raise SystemExit("the probes train without VecNormalize; the config asks for it")
    return hp


def held_out_env(env_id: str, n: int = 30, sigmas: bool = False):
    """The SB3 adapter of n flights whose first episodes are the held-out seeds (with the
    filter's sigmas in the observation: ``sigmas``)."""
    from agents.vec import HaleVecEnv

    if sigmas:
        from ppo_with_sigmas import make

        return make(env_id, n, HELD_OUT)
    env = HaleVecEnv(env_id, "day-cruise", n)
    env.seed(HELD_OUT)
    return env


def corridor_masks(env) -> np.ndarray:
    """``env.action_masks()`` with the manoeuvres the corridor rule forbids each flight now
    taken out, as the teachers (the corridor-bound lookahead, the information-driven manager)
    had them taken out; the sensor family's masks unchanged."""
    from agents.policies import corridor_allowed_at
    from hale_env.envs.actions import N_MANOEUVRES, SensorActions

    masks = np.array(env.action_masks(), dtype=bool)
    core = getattr(env, "core", None) or env.venv.core
    if isinstance(core.actions, SensorActions):
        return masks
    for i in range(len(masks)):
        masks[i, -N_MANOEUVRES:] = corridor_allowed_at(core.scenario, *core.estimated_offsets(i),
                                                       core.position_sigma_m(i), masks[i, -N_MANOEUVRES:])
    return masks


def fly(model, env, corridor: bool = False):
    """(mean position error, return, intervals outside the corridor) of each flight's first
    episode of ``env`` (an SB3 VecEnv of the held-out seeds, :func:`held_out_env`); ``corridor``:
    the model's manoeuvres held to the corridor rule (:func:`corridor_masks`)."""
    n = env.num_envs
    obs = env.reset()
    alive = np.ones(n, dtype=bool)
    err = [[] for _ in range(n)]
    ret, route = np.zeros(n), np.zeros(n)
    while alive.any():
        masks = corridor_masks(env) if corridor else env.action_masks()
        action, _ = model.predict(obs, action_masks=masks, deterministic=True)
        obs, reward, done, infos = env.step(action)
        for i in np.flatnonzero(alive):
            err[i].append(infos[i]["mean_horizontal_error_m"])
            ret[i] += reward[i]
            route[i] += infos[i]["cost_route"]
            alive[i] = not done[i]
    return np.array([np.mean(e) for e in err]), ret, route


def report(name: str, err, ret, route, reference: Path | None) -> None:
    from agents.evaluate import bootstrap_ci

    rng = np.random.default_rng(0)
    lo, hi = bootstrap_ci(err, rng)
    print(f"{name}: mean position error {err.mean():.1f} m [{lo:.1f}, {hi:.1f}], return {ret.mean():.1f}, "
          f"{route.mean():.2f} intervals outside the corridor")
    if reference is None:
        return
    ref = {int(r["seed"]): r for r in csv.DictReader(open(reference)) if r["policy"] == "info-greedy"}
    seeds = range(HELD_OUT, HELD_OUT + len(err))
    if not all(s in ref for s in seeds):
        raise SystemExit(f"{reference} lacks info-greedy on seeds {seeds[0]}-{seeds[-1]}")
    for label, mine, key in (("error", err, "mean_position_error_m"), ("return", ret, "return")):
        base = np.array([float(ref[s][key]) for s in seeds])
        d = mine - base
        lo, hi = bootstrap_ci(d, rng)
        print(f"  against info-greedy, {label}: {d.mean():+.1f} [{lo:+.1f}, {hi:+.1f}] ({100 * d.mean() / abs(base.mean()):+.1f} %)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="hale_env/StarNavManoeuvre-v0")
    ap.add_argument("--teacher", default=BOUND, help=f"the policy spec imitated (default {BOUND})")
    ap.add_argument("--sigmas", action="store_true", help="the filter's sigmas in the observation as well")
    ap.add_argument("--episodes", type=int, default=140)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--epochs", type=int, default=100)
    ap.add_argument("--reference", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("results/imitate_bound"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    data = args.out / "demonstrations.npz"
    made_by = f"{args.env} {args.teacher} sigmas={args.sigmas} episodes={args.episodes}"
    if data.exists():
        d = np.load(data)
        if "made_by" not in d.files or str(d["made_by"]) != made_by:
            held = d["made_by"] if "made_by" in d.files else "an unnamed teacher"
            raise SystemExit(f"{data} holds the demonstrations of {held}, not of {made_by}: use another --out")
        obs, mask, act, seed = d["obs"], d["mask"], d["action"], d["seed"]
    else:
        t0 = time.time()
        chunks = [(args.env, args.teacher, args.sigmas, c) for c in np.array_split(np.arange(args.episodes), args.jobs)]
        with get_context("spawn").Pool(args.jobs) as pool:
            parts = pool.map(_collect, chunks)
        obs, mask, act, seed = (np.concatenate(x) for x in zip(*parts))
        np.savez(data, obs=obs, mask=mask, action=act, seed=seed, made_by=made_by)
        print(f"{args.episodes} episodes of {args.teacher}, {len(obs)} decisions, in {time.time() - t0:.0f} s")

    import gymnasium
    import torch
    from sb3_contrib import MaskablePPO

    import hale_env  # noqa: F401  (registers the ids)

    torch.set_num_threads(1)
    torch.manual_seed(0)
    hp = committed_hyperparameters(args.env)
    model = MaskablePPO(hp["policy"], held_out_env(args.env, 1, True) if args.sigmas
                        else gymnasium.make(args.env, scenario="day-cruise"), seed=0, device="cpu",
                        policy_kwargs=hp["policy_kwargs"])
    policy = model.policy
    act = act.reshape(len(act), -1)
    A = torch.as_tensor(act[:, 0] if act.shape[1] == 1 else act)
    O, M = torch.as_tensor(obs.astype(np.float32)), torch.as_tensor(mask.astype(bool))
    episodes = np.unique(seed)
    val = np.isin(seed, episodes[int(0.9 * len(episodes)):])
    train = np.flatnonzero(~val)
    counts = np.bincount(act[:, -1])
    print(f"the teacher's last action component: {counts.tolist()} (majority {counts.max() / counts.sum():.1%})")
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    rng = np.random.default_rng(0)

    def accuracy(ix):
        with torch.no_grad():
            pred = policy.get_distribution(O[ix], action_masks=mask[ix]).get_actions(deterministic=True)
            hit = pred == A[ix]
            return float((hit if hit.ndim == 1 else hit.all(-1)).float().mean())

    for epoch in range(args.epochs):
        rng.shuffle(train)
        for b in range(0, len(train), 256):
            ix = train[b:b + 256]
            _, log_prob, _ = policy.evaluate_actions(O[ix], A[ix], action_masks=M[ix])
            loss = -log_prob.mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
    print(f"after {args.epochs} epochs: accuracy {accuracy(np.flatnonzero(~val)):.3f} on the training episodes, "
          f"{accuracy(np.flatnonzero(val)):.3f} on the held-out tenth")
    model.save(args.out / "cloned")
    report("the cloned policy", *fly(model, held_out_env(args.env, sigmas=args.sigmas), corridor=True), args.reference)


if __name__ == "__main__":
    main()
