"""rl-zoo3 as the front end of training and tuning: ``python -m agents.zoo ARGS`` is rl-zoo3's
``python -m rl_zoo3.train ARGS`` with MaskablePPO registered as ``--algo ppo_mask``.

rl-zoo3 2.9.2 knows sb3-contrib's PPO variants but not MaskablePPO; this module adds it to
rl-zoo3's algorithm table, with PPO's Optuna search space (bounded, :data:`SEARCH_SPACE`) and
converter for ``-optimize``, and then
runs rl-zoo3's own ``train()`` on the command line as given::

    python -m agents.zoo --algo ppo_mask --env hale_env/StarNav-v0 --gym-packages hale_env \\
        --env-kwargs scenario:"'day-cruise'" --conf-file configs/agents/rl-zoo3.yaml \\
        -n 300000 --seed 0 -f agents/runs/zoo                      # train
    python -m agents.zoo ... -optimize --n-trials 20 --n-timesteps 100000 --sampler tpe   # an Optuna study

During training MaskablePPO takes the environments' ``action_masks()`` through rl-zoo3's
vector env (its wrappers pass the method on). An Optuna trial is scored by rl-zoo3's
TrialEvalCallback, which predicts without masks; for MaskablePPO it is replaced here by the same
callback on sb3-contrib's MaskableEvalCallback, so a trial is scored as the model is flown (with
the masks: a sensor set in an exclusion zone is never chosen). The evaluation callback of a plain
training run (not ``-optimize``) still predicts without masks (an allowed-or-not action is still a
valid one for the environments). rl-zoo3 is the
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
    hyperparams_opt.HYPERPARAMS_SAMPLER.setdefault("ppo_mask", sample_maskable_ppo_params)
    hyperparams_opt.HYPERPARAMS_CONVERTER.setdefault("ppo_mask", hyperparams_opt.HYPERPARAMS_CONVERTER["ppo"])
    from rl_zoo3 import exp_manager

    exp_manager.TrialEvalCallback = masked_trial_eval_callback()


# PPO's search space as rl-zoo3 samples it (sample_ppo_params: the same names, so its converter
# applies), bounded to what a trial can afford on a small machine: rl-zoo3's minibatches go down
# to 4 and its epochs up to 20 with 256-wide layers, some 200,000 gradient steps for a trial of
# 40,000 timesteps (a quarter of an hour here against two minutes for the rest). Here minibatches
# of 64-512, 3-10 epochs, rollouts of 128-2048 steps per environment, layers of 64.
SEARCH_SPACE = {"batch_size_pow": (6, 9), "n_steps_pow": (7, 11), "one_minus_gamma": (1e-4, 0.03),
                "one_minus_gae_lambda": (1e-3, 0.1), "learning_rate": (3e-5, 2e-3), "ent_coef": (1e-8, 0.05),
                "clip_range": (0.1, 0.2, 0.3), "n_epochs": (3, 5, 10), "max_grad_norm": (0.3, 2.0),
                "net_arch": ("tiny", "small"), "activation_fn": ("tanh", "relu")}


def sample_maskable_ppo_params(trial, n_actions: int, n_envs: int, additional_args: dict) -> dict:
    """One trial's PPO hyperparameters from :data:`SEARCH_SPACE` (rl-zoo3's sampler signature and
    parameter names, converted by rl-zoo3's own converter as its PPO sampler does; the true gamma,
    n_steps and batch size shown as the trial's attributes)."""
    sp = SEARCH_SPACE
    params = {
        "n_steps_pow": trial.suggest_int("n_steps_pow", *sp["n_steps_pow"]),
        "batch_size_pow": trial.suggest_int("batch_size_pow", *sp["batch_size_pow"]),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", *sp["one_minus_gamma"], log=True),
        "one_minus_gae_lambda": trial.suggest_float("one_minus_gae_lambda", *sp["one_minus_gae_lambda"], log=True),
        "learning_rate": trial.suggest_float("learning_rate", *sp["learning_rate"], log=True),
        "ent_coef": trial.suggest_float("ent_coef", *sp["ent_coef"], log=True),
        "clip_range": trial.suggest_categorical("clip_range", list(sp["clip_range"])),
        "n_epochs": trial.suggest_categorical("n_epochs", list(sp["n_epochs"])),
        "max_grad_norm": trial.suggest_float("max_grad_norm", *sp["max_grad_norm"]),
        "net_arch": trial.suggest_categorical("net_arch", list(sp["net_arch"])),
        "activation_fn": trial.suggest_categorical("activation_fn", list(sp["activation_fn"])),
    }
    trial.set_user_attr("gamma", 1 - params["one_minus_gamma"])
    trial.set_user_attr("n_steps", 2 ** params["n_steps_pow"])
    trial.set_user_attr("batch_size", 2 ** params["batch_size_pow"])
    from rl_zoo3 import hyperparams_opt

    return hyperparams_opt.convert_onpolicy_params(params)


def masked_trial_eval_callback():
    """rl-zoo3's TrialEvalCallback (evaluate every eval_freq calls, report the mean reward to the
    Optuna trial, prune if the pruner says so) on sb3-contrib's MaskableEvalCallback: MaskablePPO
    is evaluated with the environments' action masks, any other algorithm without, as before."""
    from sb3_contrib import MaskablePPO
    from sb3_contrib.common.maskable.callbacks import MaskableEvalCallback

    class MaskableTrialEvalCallback(MaskableEvalCallback):
        def __init__(self, eval_env, trial, n_eval_episodes: int = 5, eval_freq: int = 10000,
                     deterministic: bool = True, verbose: int = 0, best_model_save_path=None, log_path=None):
            super().__init__(eval_env=eval_env, n_eval_episodes=n_eval_episodes, eval_freq=eval_freq,
                             deterministic=deterministic, verbose=verbose,
                             best_model_save_path=best_model_save_path, log_path=log_path)
            self.trial = trial
            self.eval_idx = 0
            self.is_pruned = False

        def _init_callback(self) -> None:
            super()._init_callback()
            self.use_masking = isinstance(self.model, MaskablePPO)

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                super()._on_step()
                self.eval_idx += 1
                self.trial.report(self.last_mean_reward, self.eval_idx)
                if self.trial.should_prune():
                    self.is_pruned = True
                    return False
            return True

    return MaskableTrialEvalCallback


# --- a study's best trial as a hale-env config -----------------------------------------------------

def _value(text: str):
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def read_report(report_csv) -> list[dict]:
    """The trials of an rl-zoo3 study report (``report_*.csv``, Optuna's trials table): number,
    value (the mean evaluation return of the trial's last evaluation), state and the sampled
    parameters."""
    import csv
    from pathlib import Path

    path = Path(report_csv)
    if not path.is_file():
        raise FileNotFoundError(f"no study report at {path}")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or "value" not in rows[0] or "state" not in rows[0]:
        raise ValueError(f"{path} is not an rl-zoo3 study report (no value and state columns)")
    return [{"number": int(r["number"]), "state": r["state"],
             "value": float(r["value"]) if r["value"] not in ("", "nan") else None,
             "params": {k[len("params_"):]: _value(v) for k, v in r.items() if k.startswith("params_") and v != ""}}
            for r in rows]


def best_trial(trials: list[dict]) -> dict:
    """The completed trial of the highest value (the earliest of equals)."""
    done = [t for t in trials if t["state"] == "COMPLETE" and t["value"] is not None]
    if not done:
        raise ValueError("the study has no completed trial")
    return max(done, key=lambda t: (t["value"], -t["number"]))


def tuned_hyperparameters(params: dict) -> dict:
    """A trial's sampled parameters as the hyperparameters of configs/agents (rl-zoo3's own
    converter, then the activation function by name)."""
    register()
    from rl_zoo3 import hyperparams_opt

    from .sb3.hyperparameters import activation_classes

    hp = hyperparams_opt.HYPERPARAMS_CONVERTER["ppo_mask"](dict(params))
    kwargs = dict(hp.get("policy_kwargs") or {})
    if "activation_fn" in kwargs:
        kwargs["activation_fn"] = {cls: name for name, cls in activation_classes().items()}[kwargs["activation_fn"]]
    hp["policy_kwargs"] = kwargs
    return hp


def export_best(report_csv, env_id: str, config_path, record_path, command: str = "") -> dict:
    """Write the best trial of a study into ``config_path`` (configs/agents format: the section
    ``env_id`` of a file whose ``default`` is maskable-ppo.yaml's) and the whole study into the JSON
    ``record_path`` (kept beside the model it tuned)."""
    import json
    from pathlib import Path

    from hale_env.config import dump_yaml, parse_yaml_value, read_yaml_mapping

    from .sb3.hyperparameters import CONFIG_DIR

    trials = read_report(report_csv)
    best = best_trial(trials)
    hp = tuned_hyperparameters(best["params"])
    config_path, record_path = Path(config_path), Path(record_path)
    if config_path.exists():
        doc = parse_yaml_value(config_path.read_text(), str(config_path)) or {}
    else:
        doc = {"default": read_yaml_mapping(CONFIG_DIR / "maskable-ppo.yaml")["default"]}
    doc[env_id] = hp
    from .common import atomic_write

    atomic_write(config_path, "# MaskablePPO with the hyperparameters of each id's Optuna study (rl-zoo3 -optimize),\n"
                              "# written by python -m agents.zoo export-best; the studies are recorded beside the\n"
                              "# models (agents/models/*.study.json). default: maskable-ppo.yaml's.\n"
                              + dump_yaml(doc, sort_keys=False))
    record = {"env_id": env_id, "report": Path(report_csv).name, "command": command,
              "objective": "mean evaluation return of the trial's last evaluation (rl-zoo3, with the action masks)",
              "n_trials": len(trials), "completed": sum(t["state"] == "COMPLETE" for t in trials),
              "pruned": sum(t["state"] == "PRUNED" for t in trials), "best": best, "hyperparameters": hp,
              "trials": trials}
    atomic_write(record_path, json.dumps(record, indent=2) + "\n")
    return record


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["export-best"]:
        import argparse

        ap = argparse.ArgumentParser(prog="python -m agents.zoo export-best",
                                     description="the best trial of an rl-zoo3 study into a hale-env config")
        ap.add_argument("--report", required=True, help="the study's report_*.csv")
        ap.add_argument("--env", required=True, help="the environment id the study tuned")
        ap.add_argument("--config", required=True, help="the configs/agents YAML to write the id's section into")
        ap.add_argument("--record", required=True, help="the JSON to record the study in")
        ap.add_argument("--command", default="", help="the command that ran the study")
        a = ap.parse_args(argv[1:])
        rec = export_best(a.report, a.env, a.config, a.record, a.command)
        print(f"{a.env}: best of {rec['n_trials']} trials: #{rec['best']['number']}, value {rec['best']['value']:.2f}; "
              f"wrote {a.config} and {a.record}")
        return
    register()
    from rl_zoo3.train import train

    sys.argv = [sys.argv[0], *argv]
    train()


if __name__ == "__main__":
    main()
