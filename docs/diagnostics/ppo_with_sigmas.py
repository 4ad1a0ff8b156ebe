"""Does MaskablePPO learn more when it sees the filter's bias uncertainties?

    python docs/diagnostics/ppo_with_sigmas.py [--env ID] [--timesteps 500000] [--reference CSV] [--out DIR]

Trains MaskablePPO (the committed models' hyperparameters, configs/agents/maskable-ppo.yaml's
defaults; 8 flights of the native vector env, training seeds 0-7, torch on one thread) on
``day-cruise`` with 15 numbers appended to the observation: log10 of the filter's 1-sigma of
the velocity errors, the turn-on biases and the Gauss-Markov biases (states 0-2 and 9-20 of the
21-state filter), which the environment's observation leaves out (it carries position and
attitude sigmas only) and on which the information-driven manager's choices depend. Then it
flies the policy on the held-out seeds 100000-100029 and prints its figures beside the
``info-greedy`` rows of ``--reference``, as ``imitate_bound.py`` does. The appended sigmas of a
finished episode's last observation are the next episode's (the flight resets in the step that
ends it), which touches only the value bootstrap of the time limit. A diagnostic, not a test.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces
from sb3_contrib import MaskablePPO
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor

from agents.vec import HaleVecEnv

SIGMA_STATES = [0, 1, 2] + list(range(9, 21))  # velocity, turn-on biases, Gauss-Markov biases


def filter_sigmas(rows) -> np.ndarray:
    """(N, 15) float32: log10 of the filter's 1-sigma of SIGMA_STATES, clipped to [-15, 5], of
    each flight of ``rows`` (a flight batch's rows; the 21-state filter)."""
    n = int(rows[0]["n_x"])
    if n < 21:
        raise ValueError(f"the scenario's filter has {n} states; this probe needs the 21-state (wandering-bias) one")
    var = np.diagonal(rows["P"][:, :n * n].reshape(-1, n, n), axis1=1, axis2=2)[:, SIGMA_STATES]
    return np.clip(0.5 * np.log10(np.maximum(var, 1e-30)), -15.0, 5.0).astype(np.float32)


class WithSigmas(VecEnvWrapper):
    """The adapter's observations with the filter's log10 sigmas of SIGMA_STATES appended."""

    def __init__(self, venv: HaleVecEnv):
        self.adapter = venv
        self.core = venv.venv.core
        n = len(SIGMA_STATES)
        low = np.concatenate([venv.observation_space.low, np.full(n, -15.0, np.float32)])
        high = np.concatenate([venv.observation_space.high, np.full(n, 5.0, np.float32)])
        super().__init__(venv, observation_space=spaces.Box(low, high, dtype=np.float32))

    def _with_sigmas(self, obs):
        return np.concatenate([obs, filter_sigmas(self.core.batch.rows)], axis=1)

    def reset(self):
        return self._with_sigmas(self.venv.reset())

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        obs = self._with_sigmas(obs)
        for i in np.flatnonzero(dones):
            infos[i]["terminal_observation"] = obs[i]
        return obs, rewards, dones, infos

    def action_masks(self):
        return self.adapter.action_masks()

    def env_method(self, method_name, *args, indices=None, **kwargs):
        if method_name == "action_masks":
            return list(self.adapter.action_masks())
        return self.venv.env_method(method_name, *args, indices=indices, **kwargs)


def make(env_id: str, n: int, seed: int) -> WithSigmas:
    adapter = HaleVecEnv(env_id, "day-cruise", n)
    adapter.seed(seed)
    return WithSigmas(adapter)


def main() -> None:
    from imitate_bound import HELD_OUT, committed_hyperparameters, fly, report

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="hale_env/StarNavManoeuvre-v0")
    ap.add_argument("--timesteps", type=int, default=500_000)
    ap.add_argument("--reference", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("results/ppo_with_sigmas"))
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(1)
    hp = committed_hyperparameters(args.env)
    model = MaskablePPO(hp.pop("policy"), VecMonitor(make(args.env, 8, 0)), seed=0, device="cpu", **hp)
    t0 = time.time()
    model.learn(args.timesteps)
    print(f"{args.timesteps} timesteps in {time.time() - t0:.0f} s")
    model.save(args.out / "model")
    report("MaskablePPO with the filter's sigmas", *fly(model, make(args.env, 30, HELD_OUT)), args.reference)

if __name__ == "__main__":
    main()
