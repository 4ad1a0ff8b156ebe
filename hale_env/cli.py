"""The ``hale-env`` command line (also ``python -m hale_env``)."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import time
from pathlib import Path

from .reproduce.common import DEFAULT_OUT, Options

# name -> (module, one-line description)
REPRODUCTIONS = {
    "fig10": ("hale_env.reproduce.fig10", "zenith error range against z_a (Sec. 5.1, Fig. 10)"),
    "table1": ("hale_env.reproduce.table1", "static CNS Monte Carlo, Scheme 2 (Sec. 5.2.2, Fig. 14, Table 1)"),
    "fig16": ("hale_env.reproduce.fig16", "loss landscape about the nominal zenith (Sec. 5.2.2, Fig. 16)"),
    "table3": ("hale_env.reproduce.table3", "4 h flight, corrected against uncorrected, over seeds (Sec. 5.3.2, "
                                            "Table 3, Figs. 18-22, NEES)"),
    "day24": ("hale_env.reproduce.day24", "24 h, six cycles with M = 8.0 ... 6.5 (Sec. 5.3.3, Fig. 23)"),
    "allan": ("hale_env.reproduce.allan", "Allan deviation of the IMU presets, simulated beside closed form (not "
                                          "in the paper)"),
}


def _int_at_least(minimum: int):
    """An argparse type: a whole number of at least ``minimum``, or an error saying which."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be at least {minimum}, got {value}")
        return value
    return parse


_positive_int, _non_negative_int = _int_at_least(1), _int_at_least(0)


# the choices of `hale-env train --algo`, kept equal to agents.sb3.env.ALGOS (a test checks) so that
# the CLI needs no import of agents, hence none of the [rl] extra, to build its parser
TRAIN_ALGOS = ("ppo", "a2c", "dqn", "maskable-ppo")


def _env_id(text: str) -> str:
    from .envs import ENV_IDS

    env_id = text if "/" in text else f"hale_env/{text}"
    if env_id not in ENV_IDS:
        raise argparse.ArgumentTypeError(f"unknown environment {text!r}; known: {', '.join(ENV_IDS)}")
    return env_id


def _scenario(text: str) -> str:
    from .config import ConfigError
    from .scenario import scenario_path

    try:
        scenario_path(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def _scenario_names() -> list[str]:
    from .scenario import SCENARIO_DIR

    return sorted(q.stem for q in SCENARIO_DIR.glob("*.yaml"))


def _imu_preset(text: str) -> str:
    from .sim.imu import imu_preset_names

    if text not in imu_preset_names():
        raise argparse.ArgumentTypeError(f"unknown IMU preset {text!r}; known: {', '.join(imu_preset_names())}")
    return text


# the metrics `hale-env aggregate --metric` offers, kept equal to agents.evaluation.aggregate.SCORABLE (a test checks)
AGGREGATE_METRICS = ("mean_position_error_m", "final_position_error_m", "attitude_rmse_arcsec", "return")

# the reproductions that fly the IMU (the others are static or geometric)
IMU_REPRODUCTIONS = ("table3", "day24", "allan")


def _existing_file(text: str) -> Path:
    path = Path(text)
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"no such file: {text}")
    return path


def _override(text: str) -> tuple[str, object]:
    from .config import ConfigError, excerpt, parse_yaml_value

    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (a scenario key, dotted for nested ones), "
                                         f"got {excerpt(text)}")
    try:
        return key.strip(), parse_yaml_value(value, key.strip())
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


class _Given(argparse.Action):
    """Store the value and remember that the flag was given (``namespace.given``), so that a
    flag of one training backend given to the other is an error rather than ignored."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        given = set(getattr(namespace, "given", None) or ())
        namespace.given = given | {self.option_strings[0]}


# the flags of `hale-env train` that only Stable-Baselines3 runs use
SB3_ONLY_TRAIN_FLAGS = ("--config", "--eval-freq", "--eval-episodes", "--checkpoint-freq")


class OneLineParser(argparse.ArgumentParser):
    """argparse with its errors as one line on stderr (``prog: error: ...``, exit status 2); the
    usage stays behind ``--help``."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _add_reproduce(sub) -> None:
    """``hale-env reproduce NAME``: a figure or table of the paper."""
    rep = sub.add_parser("reproduce", help="reproduce a figure or table of the paper",
                         description="Reproduce a figure or table of Gao et al. (2022); prints ours "
                                     "beside the paper's and writes JSON and PNG results.")
    rep.add_argument("name", choices=[*REPRODUCTIONS, "all"],
                     help="; ".join(f"{k}: {v[1]}" for k, v in REPRODUCTIONS.items()) + "; all: every one")
    rep.add_argument("--json", type=Path, default=None, dest="json_path",
                     help="write the figures to this JSON file (default OUT/NAME.json)")
    rep.add_argument("--runs", type=_positive_int, default=None,
                     help="Monte Carlo runs or seeds (table1: draws, default 200; table3: seeds, default 20; day24: seeds, "
                          "default 1; allan: hours of static record, default 55)")
    rep.add_argument("--seed", type=int, default=0, help="seed of the random draws; table3 and day24 fly seeds SEED ... SEED+RUNS-1 (default 0)")
    rep.add_argument("--imu", type=_imu_preset, default=None, metavar="NAME",
                     help="IMU preset of configs/imu/ for table3, day24 and allan (default paper-table2, for allan "
                          "every preset; results then go to OUT/NAME-IMU.json and .png)")
    rep.add_argument("--measurement", choices=("residual", "paper"), default=None,
                     help="table3 and day24: how the stars enter the filter (flight.navigator.measurement): residual, "
                          "ours (default), or paper, the CNS attitude and position minus the INS (eqs. 35-37, 44-46); "
                          "results then go to OUT/NAME[-IMU]-paper-measurement.json and .png")
    rep.add_argument("--out", type=Path, default=DEFAULT_OUT, dest="out_dir",
                     help=f"folder for JSON and PNG results (default {DEFAULT_OUT}/)")
    rep.add_argument("--no-plot", action="store_true", help="skip the PNG plots")
    rep.add_argument("--no-progress", action="store_true", help="no progress bars")
    rep.add_argument("--ray", action="store_true",
                     help="table3 and day24: fly the seeds as Ray tasks (a local Ray, or --address); the numbers are "
                          "the local run's (needs the [ray] extra)")
    rep.add_argument("--address", default=None, metavar="ADDR",
                     help="a Ray cluster to join (auto: the one `ray start --head` started here); implies --ray")


# the flags a new `hale-env train` run needs, and that `--resume RUN` takes from the run's checkpoint
TRAIN_REQUIRED = ("--algo", "--env", "--scenario", "--timesteps")


class TrainParser(OneLineParser):
    """``hale-env train``'s parser: --algo, --env, --scenario and --timesteps are required, unless
    --resume RUN names a run to go on with (which takes them from its checkpoint, and refuses
    them)."""

    def parse_known_args(self, args=None, namespace=None):
        namespace, extras = super().parse_known_args(args, namespace)
        given = [f for f in TRAIN_REQUIRED if getattr(namespace, f[2:].replace("-", "_"), None) is not None]
        if getattr(namespace, "resume", None) is not None:
            if given or namespace.backend != "sb3":
                self.error(f"--resume RUN goes on with the run as its checkpoint records it: "
                           f"{', '.join(given) or '--backend rllib'} cannot be given with it")
        else:
            missing = [f for f in TRAIN_REQUIRED if f not in given]
            if missing:
                self.error(f"the following arguments are required: {', '.join(missing)} (or --resume RUN)")
        return namespace, extras


def _add_train(sub) -> None:
    """``hale-env train``: a Stable-Baselines3 or RLlib training run."""
    sub._parser_class, default_class = TrainParser, sub._parser_class  # argparse takes no class per sub-parser
    tr = sub.add_parser("train", help="train a Stable-Baselines3 agent (needs the [rl] extra) or an RLlib PPO agent "
                                      "(--backend rllib, needs the [rllib] extra)",
                        description="Train PPO, A2C, DQN or MaskablePPO on a hale-env environment with the "
                                    "hyperparameters of configs/agents/ALGO.yaml; writes OUT/RUN/final_model.zip, "
                                    "best_model.zip, checkpoints and metadata (with this command line), and "
                                    "TensorBoard logs in OUT/tb. Seeds: training SEED ... SEED+N_ENVS-1, "
                                    "evaluation SEED+10000. With --backend rllib: RLlib's PPO (new API stack, "
                                    "action masking) on --num-env-runners env runners of --n-envs environments "
                                    "each; writes OUT/RUN/checkpoint/ and OUT/RUN/checkpoint.json.")
    sub._parser_class = default_class
    tr.add_argument("--backend", choices=("sb3", "rllib"), default="sb3",
                    help="sb3: Stable-Baselines3 (default); rllib: RLlib's PPO (needs the [rllib] extra)")
    tr.add_argument("--algo", choices=TRAIN_ALGOS, help="the algorithm (with --backend rllib: ppo); required")
    tr.add_argument("--env", type=_env_id, metavar="ID",
                    help="environment id: hale_env/StarNav-v0, hale_env/StarNavManoeuvre-v0 or hale_env/StarNavJoint-v0 "
                         "(the hale_env/ prefix may be left off); required")
    tr.add_argument("--scenario", type=_scenario, metavar="NAME",
                    help=f"a scenario of configs/scenarios ({', '.join(_scenario_names())}) or a YAML path; required")
    tr.add_argument("--timesteps", type=_positive_int, metavar="N", help="environment steps to train; required")
    tr.add_argument("--resume", type=Path, default=None, metavar="RUN",
                    help="go on with the run in folder RUN (OUT/ALGO_ENV_SCENARIO_seedS) from its last checkpoint to "
                         "its timesteps, as its checkpoint records it (no --algo, --env, --scenario, --timesteps); "
                         "Ctrl-C during training saves such a checkpoint")
    tr.add_argument("--seed", type=_non_negative_int, default=0, help="seed of the run (default 0)")
    tr.add_argument("--n-envs", type=_positive_int, default=8, metavar="K",
                    help="environments stepped together (default 8; with --vec subproc, one process each: as many "
                         "as cores); with --backend rllib, the environments of each env runner")
    tr.add_argument("--num-env-runners", type=_non_negative_int, default=None, metavar="N",
                    help="--backend rllib only: RLlib env runners, one Ray actor each (default 1; 0 samples in "
                         "the driver)")
    tr.add_argument("--out", type=Path, default=Path("agents/runs"), metavar="DIR",
                    help="folder of the runs and of the TensorBoard logs (default agents/runs)")
    tr.add_argument("--config", type=_existing_file, default=None, metavar="PATH", action=_Given,
                    help="hyperparameter YAML (default configs/agents/ALGO.yaml)")
    tr.add_argument("--override", type=_override, action="append", default=None, metavar="KEY=VALUE",
                    help="a scenario override, repeatable (episode_s=3600, flight.navigator.mode=uncorrected)")
    tr.add_argument("--eval-freq", type=_positive_int, default=20_000, metavar="N", action=_Given,
                    help="evaluate every N timesteps (default 20000)")
    tr.add_argument("--eval-episodes", type=_positive_int, default=5, metavar="N", action=_Given,
                    help="episodes per evaluation (default 5)")
    tr.add_argument("--checkpoint-freq", type=_positive_int, default=50_000, metavar="N", action=_Given,
                    help="save a checkpoint every N timesteps (default 50000)")
    tr.add_argument("--vec", choices=("native", "subproc", "dummy"), default="native",
                    help="native: the native vector environment, every flight in one numba call over "
                         "NUMBA_NUM_THREADS threads (default); subproc: one process per environment; dummy: one "
                         "after the other in this process. All three fly the same episodes for the same seed. With "
                         "--backend rllib, each env runner's: native, or Gymnasium's async (subproc) or sync "
                         "(dummy) vector env")
    tr.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_evaluate(sub) -> None:
    """``hale-env evaluate``: policies on the same held-out seeds."""
    ev = sub.add_parser("evaluate", help="evaluate policies on the same held-out seeds (needs the [rl] extra)",
                        description="Run every policy on the same seeds SEED ... SEED+EPISODES-1 and print the mean "
                                    "and 95 % bootstrap interval of the mean and final position error, attitude "
                                    "RMSE, return, exclusion cost and stars seen, with paired differences from "
                                    "the fixed schedule; writes JSON, CSV and plots.")
    ev.add_argument("--env", required=True, type=_env_id, metavar="ID", help="environment id")
    ev.add_argument("--scenario", required=True, type=_scenario, metavar="NAME", help="scenario name or YAML path")
    ev.add_argument("--policies", required=True, metavar="LIST",
                    help="comma-separated: fixed, greedy, random, info-greedy, lookahead (with :key=value options, "
                         "e.g. random:seed=1, info-greedy:horizon=10, lookahead:horizon=5,corridor=1,futures=4; "
                         "LABEL=NAME:options reports a variant under its own name, plan10=info-greedy:horizon=10), "
                         "NAME=PATH for a saved model (ppo=agents/models/maskable-ppo_StarNav-v0_day-cruise.zip), "
                         "NAME=builtin:ID for the committed model of an id (ppo=builtin:StarNav-v0), rllib=PATH for "
                         "an RLlib checkpoint (its run folder OUT/RUN; needs the [rllib] extra and --trust-model)")
    ev.add_argument("--episodes", type=_positive_int, default=30, metavar="N", help="episodes per policy (default 30)")
    ev.add_argument("--reference", default=None, metavar="NAME",
                    help="the policy the paired differences are taken from (default fixed, when evaluated)")
    ev.add_argument("--seed", type=_non_negative_int, default=100_000, metavar="START",
                    help="first seed (default 100000: never a training seed)")
    ev.add_argument("--override", type=_override, action="append", default=None, metavar="KEY=VALUE",
                    help="a scenario override, repeatable")
    ev.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT}/)")
    ev.add_argument("--json", type=Path, default=None, dest="json_path", help="JSON path (default OUT/evaluation.json)")
    ev.add_argument("--csv", type=Path, default=None, dest="csv_path", help="CSV path (default OUT/evaluation.csv)")
    ev.add_argument("--no-plot", action="store_true", help="skip the plots")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.add_argument("--resume", action="store_true",
                    help="continue the run cut short in --out (the same arguments): the episodes its journal "
                         "OUT/evaluation.episodes.jsonl holds are read back, the others flown")
    ev.add_argument("--force", action="store_true",
                    help="replace the files of another evaluation in --out (removed before the first episode); "
                         "without it such an --out is refused")
    ev.add_argument("--trust-model", action="store_true",
                    help="load model files whose loading unpickles, which runs any code they hold: Stable-Baselines3 "
                         "zips (model.save's) and RLlib checkpoints; hale-env's own model files need no trust")
    ev.add_argument("--ray", action="store_true",
                    help="run the episodes as Ray tasks (a local Ray, or --address); the numbers are the local run's "
                         "(needs the [ray] extra)")
    ev.add_argument("--address", default=None, metavar="ADDR",
                    help="a Ray cluster to join (auto: the one `ray start --head` started here); implies --ray")


def _add_aggregate(sub) -> None:
    """``hale-env aggregate``: evaluations of several tasks pooled with rliable."""
    ag = sub.add_parser("aggregate", help="pool evaluations of several tasks with rliable: IQM, stratified bootstrap "
                                          "intervals, probability of improvement, performance profile (needs the [rl] extra)",
                        description="Pool the evaluation CSVs of several tasks (an id on a scenario family each) with "
                                    "rliable: per policy the IQM, mean and median of the scores normalised per task "
                                    "(1 - value / the baseline's task mean; higher is better) with 95 % stratified "
                                    "bootstrap intervals, the probability of improvement over a reference, the route "
                                    "cost and the share of episodes inside the corridor; writes OUT/aggregate.json "
                                    "and two plots.")
    ag.add_argument("--task", required=True, action="append", metavar="NAME=CSV[+CSV]",
                    help="a task and its evaluation CSV (hale-env evaluate's evaluation.csv; CSV+CSV joins runs of other "
                         "seeds or other policies, an episode found in two runs being the same result), repeatable: "
                         "--task StarNav-v0/day-cruise=results/evaluation.csv")
    ag.add_argument("--policies", default=None, metavar="LIST",
                    help="comma-separated policies to compare (default: those every task holds)")
    ag.add_argument("--metric", default="mean_position_error_m",
                    choices=AGGREGATE_METRICS,
                    help="the per-episode metric scored (default mean_position_error_m)")
    ag.add_argument("--baseline", default="fixed", metavar="NAME",
                    help="the policy whose task mean normalises the scores (default fixed)")
    ag.add_argument("--reference", default=None, metavar="NAME",
                    help="report each policy's probability of improvement over this one")
    ag.add_argument("--reps", type=_int_at_least(100), default=10_000, metavar="N",
                    help="bootstrap resamples (default 10000)")
    ag.add_argument("--seed", type=_non_negative_int, default=0, help="seed of the resampling (default 0)")
    ag.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT}/)")
    ag.add_argument("--no-plot", action="store_true", help="skip the plots")


def _overrides_of(args: argparse.Namespace) -> dict:
    """The ``--override KEY=VALUE`` items as one dict of scenario overrides."""
    overrides: dict = {}
    for item in args.override or []:
        overrides.update(item if isinstance(item, dict) else dict([item]))
    return overrides


def _add_tune(sub) -> None:
    """``hale-env tune``: fit a hand-written policy's parameters on paired flights (Optuna)."""
    tu = sub.add_parser("tune", help="tune a hand-written policy's parameters on common random numbers (Optuna, "
                                     "CMA-ES or TPE; needs the [tune] extra)",
                        description="Fit the tunable parameters of a hand-written policy (its class's schema): every "
                                    "trial flies the same K training seeds in one native vector environment and is "
                                    "scored by its paired mean return gain over the untuned incumbent; the study "
                                    "lives in SQLite (cut short, the same command goes on); the best trial is "
                                    "written as a policy config (NAME:config=PATH) and flown against the incumbent "
                                    "on held-out seeds S+100000 ..., with the paired interval.")
    tu.add_argument("--env", required=True, type=_env_id, metavar="ID", help="environment id")
    tu.add_argument("--scenario", required=True, type=_scenario, metavar="NAME", help="scenario name or YAML path")
    tu.add_argument("--policy", required=True, metavar="SPEC",
                    help="a hand-written policy, its options held fixed (greedy, greedy:margin=0.3, fixed, info-greedy, "
                         "planner on StarTrack-v0), or module:Class of your own (with a 'tunable' schema)")
    tu.add_argument("--trials", required=True, type=_positive_int, metavar="N",
                    help="finished trials to add to the study (a continued study keeps its earlier ones)")
    tu.add_argument("--seeds", default="0:16", metavar="S:K",
                    help="the K training seeds S ... S+K-1 every trial flies (default 0:16)")
    tu.add_argument("--held-out", type=_non_negative_int, default=30, metavar="H",
                    help="held-out seeds S+100000 ... for the tuned policy against the incumbent (default 30; 0: none)")
    tu.add_argument("--sampler", default="cmaes", choices=("cmaes", "tpe"), help="Optuna's sampler (default cmaes)")
    tu.add_argument("--sampler-seed", type=_non_negative_int, default=0, metavar="N",
                    help="the sampler's seed (default 0; a second process sharing a study needs another)")
    tu.add_argument("--params", default=None, metavar="LIST",
                    help="comma-separated: tune these of the policy's parameters only (default all its tunable ones)")
    tu.add_argument("--storage", default=None, metavar="URL", help="Optuna storage (default sqlite:///OUT/study.db)")
    tu.add_argument("--study", default=None, metavar="NAME", help="the study's name (default POLICY_ID_SCENARIO)")
    tu.add_argument("--jobs", type=_positive_int, default=1, metavar="J", help="trials flown at once, one process each "
                                                                              "(default 1)")
    tu.add_argument("--ray", action="store_true", help="fly the trials as Ray tasks (needs the [ray] extra)")
    tu.add_argument("--address", default=None, metavar="ADDR", help="a Ray cluster to join; implies --ray")
    tu.add_argument("--override", type=_override, action="append", default=None, metavar="KEY=VALUE",
                    help="a scenario override, repeatable")
    tu.add_argument("--out", type=Path, default=Path(DEFAULT_OUT) / "tune", metavar="DIR",
                    help=f"output folder (default {DEFAULT_OUT}/tune/)")
    tu.add_argument("--json", type=Path, default=None, dest="json_path", help="JSON path (default OUT/tune.json)")
    tu.add_argument("--no-plot", action="store_true", help="skip the figure")
    tu.add_argument("--no-progress", action="store_true", help="no progress bar")


def _tune(args: argparse.Namespace) -> int:
    try:
        from agents.tuning import _need_optuna, tune

        _need_optuna()
    except ImportError as exc:
        print(f"hale-env tune: {exc}", file=sys.stderr)
        return 2
    overrides = _overrides_of(args)
    params = None if args.params is None else [p.strip() for p in args.params.split(",") if p.strip()]
    import signal

    def _terminated(signum, frame):  # a scheduler's SIGTERM ends the study as Ctrl-C does: trials kept
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _terminated)
    try:
        tune(args.env, args.scenario, args.policy, trials=args.trials, seeds=args.seeds, sampler=args.sampler,
             storage=args.storage, study=args.study, jobs=args.jobs, ray=args.ray, ray_address=args.address,
             out=args.out, json_path=args.json_path, held_out=args.held_out, overrides=overrides, params=params,
             sampler_seed=args.sampler_seed, progress=not args.no_progress, make_plot=not args.no_plot)
    except ImportError as exc:  # --ray without the [ray] extra, a class of one's own that does not import
        print(f"hale-env tune: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hale-env tune: interrupted; the finished trials are kept in the study's storage: the same command "
              "goes on", file=sys.stderr)
        return 130
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The ``hale-env`` parser: one sub-command per ``_add_*`` function."""
    parser = OneLineParser(prog="hale-env", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    for add in (_add_reproduce, _add_train, _add_evaluate, _add_aggregate, _add_tune):
        add(sub)
    return parser


def _aggregate(args: argparse.Namespace) -> int:
    try:
        from agents.evaluation.aggregate import run
    except ImportError as exc:
        print(f"hale-env aggregate needs the [rl] extra (pip install -e \".[rl]\"): {exc}", file=sys.stderr)
        return 2
    policies = None if args.policies is None else [p.strip() for p in args.policies.split(",") if p.strip()]
    try:
        run(args.task, policies, metric=args.metric, baseline=args.baseline, reference=args.reference, reps=args.reps,
            seed=args.seed, out_dir=args.out, make_plots=not args.no_plot)
    except ImportError as exc:  # rliable itself missing
        print(f"hale-env aggregate needs rliable (the [rl] extra): {exc}", file=sys.stderr)
        return 2
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    try:
        from agents.evaluation import evaluate
    except ImportError as exc:
        print(f"hale-env evaluate needs the [rl] extra (pip install -e \".[rl]\"): {exc}", file=sys.stderr)
        return 2
    from .config import ConfigError

    overrides = _overrides_of(args)
    from agents.policies import split_policy_list

    policies = split_policy_list(args.policies)
    try:
        evaluate(args.env, args.scenario, policies, episodes=args.episodes, seed=args.seed, overrides=overrides,
                 progress=not args.no_progress, out_dir=args.out, json_path=args.json_path, csv_path=args.csv_path,
                 make_plots=not args.no_plot, ray=args.ray, ray_address=args.address, reference=args.reference,
                 resume=args.resume, force=args.force, trust_model=args.trust_model)
    except (ConfigError, FileNotFoundError, FileExistsError, ValueError, ImportError, OSError) as exc:
        # ImportError: rllib=PATH without [rllib]; OSError: a full disk, a read-only folder (OutputError)
        print(f"hale-env evaluate: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        from agents.evaluation.journal import journal_path

        print(f"hale-env evaluate: interrupted; the episodes that ended are kept in {journal_path(args.out)}: "
              f"the same command with --resume goes on", file=sys.stderr)
        return 130
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    names = list(REPRODUCTIONS) if args.name == "all" else [args.name]
    if args.json_path is not None and len(names) > 1:
        print("hale-env: --json names one file; with 'all' each result goes to OUT/NAME.json", file=sys.stderr)
        return 2
    if (args.ray or args.address) and not set(names) <= {"table3", "day24"}:
        print("hale-env: --ray and --address apply to table3 and day24 only", file=sys.stderr)
        return 2
    if args.imu is not None and not set(names) & set(IMU_REPRODUCTIONS):
        print(f"hale-env: --imu applies to {' and '.join(IMU_REPRODUCTIONS)} only", file=sys.stderr)
        return 2
    if args.measurement is not None and not set(names) <= {"table3", "day24"}:
        print("hale-env: --measurement applies to table3 and day24 only", file=sys.stderr)
        return 2
    for name in names:
        opts = Options(out_dir=args.out_dir, json_path=args.json_path, runs=args.runs, seed=args.seed,
                       plot=not args.no_plot, progress=not args.no_progress, imu=args.imu or "paper-table2",
                       extra={"imu_given": args.imu is not None}, ray=args.ray or args.address is not None,
                       ray_address=args.address, measurement=args.measurement or "residual")
        module = importlib.import_module(REPRODUCTIONS[name][0])
        t0 = time.perf_counter()
        module.run(opts)
        print(f"[{name} done in {time.perf_counter() - t0:.1f} s]\n")
    return 0


def _train(args: argparse.Namespace, argv: list[str]) -> int:
    if args.backend == "rllib":
        return _train_rllib(args, argv)
    if args.num_env_runners is not None:
        print("hale-env train: --num-env-runners applies to --backend rllib only", file=sys.stderr)
        return 2
    try:
        import sb3_contrib  # noqa: F401  (agents.sb3.train imports these only when it trains)
        import stable_baselines3  # noqa: F401

        from agents.sb3.train import main as train_main
    except ImportError as exc:  # the [rl] extra is missing
        print(f"hale-env train needs the [rl] extra (pip install -e \".[rl]\"): {exc}", file=sys.stderr)
        return 2
    from .config import ConfigError

    from agents.sb3.train import TrainingInterrupted

    try:
        return train_main(args, argv=["hale-env", *argv])
    except (ConfigError, FileNotFoundError, ValueError, OSError) as exc:  # OSError: a full disk, say
        print(f"hale-env train: {_one_line(exc)}", file=sys.stderr)
        return 2
    except TrainingInterrupted as exc:
        print(f"hale-env train: {exc}; go on with: hale-env train --resume {exc.run}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("hale-env train: interrupted (a second Ctrl-C: the model since the last checkpoint is lost; "
              "hale-env train --resume RUN goes on from that checkpoint)", file=sys.stderr)
        return 130


def _train_rllib(args: argparse.Namespace, argv: list[str]) -> int:
    if args.algo != "ppo":
        print(f"hale-env train: --backend rllib trains --algo ppo only, got {args.algo!r}", file=sys.stderr)
        return 2
    sb3_only = [f for f in SB3_ONLY_TRAIN_FLAGS if f in (getattr(args, "given", None) or ())]
    if sb3_only:
        print(f"hale-env train: {', '.join(sb3_only)} appl{'y' if len(sb3_only) > 1 else 'ies'} to --backend sb3 "
              f"only", file=sys.stderr)
        return 2
    try:
        from agents.rllib import require_rllib, train_rllib

        require_rllib()
    except ImportError as exc:  # the [rllib] extra is missing
        cause = exc.__cause__ or exc
        print(f"hale-env train --backend rllib needs the [rllib] extra (pip install -e \".[rllib]\"; it pins "
              f"gymnasium==1.2.2): {_one_line(cause)}", file=sys.stderr)
        return 2
    import json

    vector = {"native": "native", "dummy": "sync", "subproc": "async"}[args.vec]
    runners = 1 if args.num_env_runners is None else args.num_env_runners
    path = train_rllib(args.env, args.scenario, args.timesteps, seed=args.seed, num_env_runners=runners,
                       out_dir=args.out, overrides=dict(args.override or []), progress=not args.no_progress,
                       n_envs=args.n_envs, vector=vector, argv=["hale-env", *argv])
    meta = json.loads((path.parent / "checkpoint.json").read_text())
    print(f"rllib ppo on {meta['env_id']} ({meta['scenario']}): {meta['timesteps']} timesteps in "
          f"{meta['train_seconds']:.1f} s ({meta['timesteps_per_s']:.0f} timesteps/s), "
          f"{runners} env runner{'s' if runners != 1 else ''} of {args.n_envs} env{'s' if args.n_envs != 1 else ''}")
    print(f"checkpoint: {path}")
    import shlex

    words = shlex.split(meta["command"])
    overrides = "".join(f" --override {shlex.quote(value)}" for flag, value in zip(words, words[1:])
                        if flag == "--override")
    print(f"evaluate:   hale-env evaluate --env {meta['env_id']} --scenario {shlex.quote(meta['scenario'])}{overrides} "
          f"--policies {shlex.quote(f'fixed,rllib={path.parent}')}")
    return 0


def _one_line(exc: BaseException) -> str:
    """An error as one line: a multi-line ConfigError's lines joined by '; '."""
    return "; ".join(line.strip() for line in str(exc).splitlines() if line.strip()) or type(exc).__name__


def _writable_dir(path: Path | None, what: str) -> None:
    """ValueError now, before any long work, when ``path`` (a folder to write in) cannot be one."""
    if path is None:
        return
    for p in (path, *path.parents):
        if p.exists():
            if not p.is_dir():
                raise ValueError(f"{what} {path}: {p} is a file, not a folder")
            if not os.access(p, os.W_OK):
                raise ValueError(f"{what} {path}: {p} is not writable")
            return


def _check_outputs(args: argparse.Namespace) -> None:
    if args.command in ("evaluate", "aggregate", "tune"):
        _writable_dir(args.out, "--out")
    if args.command == "tune" and args.json_path is not None:
        if args.json_path.is_dir():
            raise ValueError(f"--json {args.json_path} is a folder, not a file")
        _writable_dir(args.json_path.parent, "--json")
    if args.command == "evaluate":
        for flag, path in (("--json", args.json_path), ("--csv", args.csv_path)):
            if path is not None:
                if path.is_dir():
                    raise ValueError(f"{flag} {path} is a folder, not a file")
                _writable_dir(path.parent, flag)
    elif args.command == "reproduce":
        _writable_dir(args.out_dir, "--out")
        if args.json_path is not None:
            if args.json_path.is_dir():
                raise ValueError(f"--json {args.json_path} is a folder, not a file")
            _writable_dir(args.json_path.parent, "--json")
    elif args.command == "train":
        if args.resume is not None:
            if not args.resume.is_dir():
                raise FileNotFoundError(f"--resume {args.resume}: no such run folder")
            _writable_dir(args.resume, "--resume")
        else:
            _writable_dir(Path(args.out), "--out")


def kernels_cached() -> bool | None:
    """Whether numba's cache holds the flight's kernels compiled for this machine (None: cannot tell).

    The flight's loop is the largest of them; with no cache for it (a fresh install, a new CPU, a
    changed kernel) the first run compiles them all, which takes minutes before a bar moves. A
    single environment flies the serial loop, a vector environment the parallel one: either cached
    means the kernels have been compiled here (a run that needs the other compiles that one alone)."""
    try:
        from .flight.loop import advance_batch, advance_serial

        return any(Path(k._cache._cache_file._index_path).exists() for k in (advance_serial, advance_batch))
    except Exception:  # numba's cache layout is its own: if it changes, say nothing rather than fail
        return None


def _say_if_compiling() -> None:
    if kernels_cached() is False:
        print("hale-env: compiling numba's kernels for this machine (first run only: a few minutes, about 2-3 here; "
              "later runs load them from numba's cache)", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    """The command line; a bad argument or configuration is one line on stderr and exit status 2
    (checked before any long work where it can be), never a traceback."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    from .config import ConfigError
    from .scenario import check_override_key

    try:
        _check_outputs(args)
        # in main, not in _override: argparse would exit there instead of the one line and status 2
        for key, _ in getattr(args, "override", None) or []:
            check_override_key(key)
        if args.command in ("reproduce", "train", "evaluate", "tune"):
            _say_if_compiling()
        if args.command == "reproduce":
            return _reproduce(args)
        if args.command == "train":
            return _train(args, argv)
        if args.command == "evaluate":
            return _evaluate(args)
        if args.command == "aggregate":
            return _aggregate(args)
        if args.command == "tune":
            return _tune(args)
    except (ConfigError, ValueError, FileNotFoundError, FileExistsError, NotADirectoryError, PermissionError,
            TypeError, OSError) as exc:
        print(f"hale-env {args.command}: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hale-env {args.command}: interrupted", file=sys.stderr)
        return 130
    return 2  # pragma: no cover  (argparse requires a command)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
