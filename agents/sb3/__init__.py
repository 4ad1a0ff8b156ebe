"""Stable-Baselines3 on the hale-env environments:

* :mod:`~agents.sb3.env`: the algorithms (:data:`ALGOS`, :func:`algo_class`) and the vectorised
  environments they train on (:func:`make_vec_env`, :class:`FlattenMultiDiscrete` for DQN);
* :mod:`~agents.sb3.vec`: :class:`HaleVecEnv`, the native vector environment as SB3's ``VecEnv``;
* :mod:`~agents.sb3.model`: a model on disk, its metadata inside, loaded without running code
  (:func:`save_model`, :func:`load_model`, the checks that it fits its environment and its
  scenario; a Stable-Baselines3 zip only when trusted);
* :mod:`~agents.sb3.policy`: :class:`SB3Policy`, a loaded model behind the ``predict`` every
  hale-env policy answers (:class:`FrameStack` for a frame-stacked one, :class:`MlpActor` the
  numpy actor that answers its deterministic decisions);
* :mod:`~agents.sb3.hyperparameters`: the hyperparameter files ``configs/agents/ALGO.yaml``;
* :mod:`~agents.sb3.train`: a training run (:class:`TrainConfig`, :func:`agents.sb3.train.train`).

This module only hands their names on; importing it imports no learning library
(:class:`HaleVecEnv`, which builds on SB3's ``VecEnv``, is handed on when first asked for).
"""

from .env import (ALGOS, EVAL_SEED_OFFSET, START_METHOD, VEC_KINDS, FlattenMultiDiscrete, algo_class, make_env_fn,
                  make_vec_env, needs_flattening)
from .hyperparameters import (CONFIG_DIR, activation_classes, allowed_keys, load_hyperparameters,
                              validate_hyperparameters)
from .model import (ModelFileError, UntrustedModelError, check_model_fits_its_scenario, convert_model, frame_stack_of,
                    load_model, metadata_path, read_metadata, resolve_model_path, save_model, stacked_space,
                    vecnormalize_path)
from .policy import FrameStack, MlpActor, SB3Policy
from .train import TrainConfig  # not train(): the name agents.sb3.train stays the module


def __getattr__(name):
    if name == "HaleVecEnv":
        from .vec import HaleVecEnv

        return HaleVecEnv
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ALGOS", "CONFIG_DIR", "EVAL_SEED_OFFSET", "START_METHOD", "VEC_KINDS", "FlattenMultiDiscrete", "FrameStack",
           "HaleVecEnv", "MlpActor", "ModelFileError", "SB3Policy", "TrainConfig", "UntrustedModelError", "activation_classes",
           "algo_class", "allowed_keys", "check_model_fits_its_scenario", "convert_model", "frame_stack_of",
           "load_hyperparameters", "load_model", "make_env_fn", "make_vec_env", "metadata_path", "needs_flattening",
           "read_metadata", "resolve_model_path", "save_model", "stacked_space", "validate_hyperparameters",
           "vecnormalize_path"]
