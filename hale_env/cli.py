"""The ``hale-env`` command line (also ``python -m hale_env``)."""

from __future__ import annotations

import argparse
import importlib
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
}


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="hale-env", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    rep = sub.add_parser("reproduce", help="reproduce a figure or table of the paper",
                         description="Reproduce a figure or table of Gao et al. (2022); prints ours "
                                     "beside the paper's and writes JSON and PNG results.")
    rep.add_argument("name", choices=[*REPRODUCTIONS, "all"],
                     help="; ".join(f"{k}: {v[1]}" for k, v in REPRODUCTIONS.items()) + "; all: every one")
    rep.add_argument("--json", type=Path, default=None, dest="json_path",
                     help="write the figures to this JSON file (default OUT/NAME.json)")
    rep.add_argument("--runs", type=_positive_int, default=None,
                     help="Monte Carlo runs or seeds (table1: draws, default 200; table3: seeds, default 20; day24: seeds, default 1)")
    rep.add_argument("--seed", type=int, default=0, help="seed of the random draws; table3 and day24 fly seeds SEED ... SEED+RUNS-1 (default 0)")
    rep.add_argument("--out", type=Path, default=DEFAULT_OUT, dest="out_dir",
                     help=f"folder for JSON and PNG results (default {DEFAULT_OUT}/)")
    rep.add_argument("--no-plot", action="store_true", help="skip the PNG plots")
    rep.add_argument("--no-progress", action="store_true", help="no progress bars")
    return parser


def _reproduce(args: argparse.Namespace) -> int:
    names = list(REPRODUCTIONS) if args.name == "all" else [args.name]
    if args.json_path is not None and len(names) > 1:
        print("hale-env: --json names one file; with 'all' each result goes to OUT/NAME.json", file=sys.stderr)
        return 2
    for name in names:
        opts = Options(out_dir=args.out_dir, json_path=args.json_path, runs=args.runs, seed=args.seed,
                       plot=not args.no_plot, progress=not args.no_progress)
        module = importlib.import_module(REPRODUCTIONS[name][0])
        t0 = time.perf_counter()
        module.run(opts)
        print(f"[{name} done in {time.perf_counter() - t0:.1f} s]\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "reproduce":
        return _reproduce(args)
    return 2  # pragma: no cover  (argparse requires a command)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
