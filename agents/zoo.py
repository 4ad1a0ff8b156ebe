"""rl-zoo3 as the front end of training and tuning: ``python -m agents.zoo ARGS`` is rl-zoo3's
``python -m rl_zoo3.train ARGS`` with MaskablePPO registered as ``--algo ppo_mask``.

rl-zoo3 2.9.2 knows sb3-contrib's PPO variants but not MaskablePPO; this module adds it to
rl-zoo3's algorithm table, with PPO's Optuna sampler and converter for ``-optimize``, and then
runs rl-zoo3's own ``train()`` on the command line as given::

    python -m agents.zoo --algo ppo_mask --env hale_env/StarNav-v0 --gym-packages hale_env \\
        --env-kwargs scenario:"'day-cruise'" --conf-file configs/agents/rl-zoo3.yaml \\
        -n 300000 --seed 0 -f agents/runs/zoo                      # train
    python -m agents.zoo ... -optimize --n-trials 20 --n-timesteps 100000 --sampler tpe   # an Optuna study

During training MaskablePPO takes the environments' ``action_masks()`` through rl-zoo3's
vector env (its wrappers pass the method on); rl-zoo3's evaluation callback predicts without
masks (an allowed-or-not action is still a valid one for the environments). rl-zoo3 is the
optional extra ``[zoo]``: it pulls Optuna, moviepy and the Hugging Face client (and moviepy
holds pillow below 12), so keep it in an environment of its own.
"""

from __future__ import annotations

import sys


def register() -> None:
    """Add ``ppo_mask`` (sb3-contrib's MaskablePPO) to rl-zoo3's algorithms and Optuna samplers."""
    try:
        from rl_zoo3 import hyperparams_opt, utils
    except ImportError as exc:
        raise ImportError("rl-zoo3 is not installed: pip install 'hale-env[zoo]' (or pip install rl_zoo3)") from exc
    from sb3_contrib import MaskablePPO

    utils.ALGOS.setdefault("ppo_mask", MaskablePPO)
    hyperparams_opt.HYPERPARAMS_SAMPLER.setdefault("ppo_mask", hyperparams_opt.sample_ppo_params)
    hyperparams_opt.HYPERPARAMS_CONVERTER.setdefault("ppo_mask", hyperparams_opt.HYPERPARAMS_CONVERTER["ppo"])


def main(argv: list[str] | None = None) -> None:
    register()
    from rl_zoo3.train import train

    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    train()


if __name__ == "__main__":
    main()
