"""The scripts in scripts/ run: each answers ``--help`` naming its options, and a tiny case of each
runs to completion, writes only to the folder it is given, and prints (or writes) what it
promises. Their full runs are the figures of docs/results/; these are their smoke tests."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from agents.evaluation import EpisodeResult, METRICS, summarise, write_report

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ROOT / "scripts"
TIMEOUT = 600
OPTIONS = {
    "ars_sky_scorer": ["--iterations", "--directions", "--top", "--seeds-per-candidate", "--sigma", "--step",
                       "--validate-every", "--validation-seeds", "--episodes", "--episode-s", "--seed", "--check",
                       "--out"],
    "imitate_bound": ["--env", "--teacher", "--sigmas", "--episodes", "--jobs", "--epochs", "--held-out",
                      "--episode-s", "--reference", "--out"],
    "nees_seed_sets": ["--first", "--seeds", "--hours", "--redraw", "--matched"],
    "pair_rows": ["--seeds"],
    "paper_measurement_noise": ["--seed", "--hours", "--every", "--imu", "--min-fields"],
    "ppo_with_sigmas": ["--env", "--timesteps", "--n-steps", "--held-out", "--episode-s", "--reference", "--out"],
}
NUMBER = r"[-+]?\d+(?:\.\d+)?"


def run(name, *args, cwd=ROOT):
    """``python scripts/NAME.py ARGS`` from the repository, one numba thread; its stdout."""
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "PYTHONHASHSEED": "0"}
    p = subprocess.run([sys.executable, str(SCRIPTS / f"{name}.py"), *map(str, args)], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=TIMEOUT)
    assert p.returncode == 0, f"{name} {' '.join(map(str, args))} failed:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}"
    return p.stdout


def files_under(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}


def test_every_script_is_listed_here():
    assert {p.stem for p in SCRIPTS.glob("*.py")} == set(OPTIONS)


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_help_exits_zero_and_names_every_option(name):
    out = run(name, "--help")
    assert out.startswith("usage:")
    for option in OPTIONS[name]:
        assert re.search(rf"{re.escape(option)}\b", out), f"{name} --help does not name {option}"


INTERNALS = ("core", "batch")  # the environments' engine and its flights' rows: behind their public methods


@pytest.mark.parametrize("name", sorted(OPTIONS))
def test_a_script_uses_the_public_api_only(name):
    """No ``from X import _name`` (nor a private module), no ``obj._name`` but of the script's own
    definitions, and nothing reached through the environments' internals (``env.unwrapped.core``,
    ``flight.batch``)."""
    import ast

    tree = ast.parse((SCRIPTS / f"{name}.py").read_text())
    own = {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.ClassDef))}
    own |= {t.attr for n in ast.walk(tree) if isinstance(n, ast.Assign) for t in n.targets
            if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "self"}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            assert not any(part.startswith("_") and part != "__future__" for part in (node.module or "").split(".")), \
                f"{name} imports the private module {node.module}"
            assert not [a.name for a in node.names if a.name.startswith("_")], \
                f"{name} imports a private name from {node.module}"
        if isinstance(node, ast.Attribute):
            private = node.attr.startswith("_") and not node.attr.startswith("__") and node.attr not in own
            assert not private, f"{name} reaches into {ast.unparse(node)}"
            assert node.attr not in INTERNALS, f"{name} reaches into the environment's internals: {ast.unparse(node)}"


def test_pair_rows_pairs_two_csvs_with_the_harness_statistics(tmp_path):
    """Two policies written to separate CSVs by the harness's writer: the script prints each one's
    means and the paired difference, which is the mean of the seed-by-seed differences (and the
    harness's summary of the two, the same statistics, to the printed digit)."""
    rng = np.random.default_rng(4)
    seeds = range(100_000, 100_006)

    def records(policy, offset):
        out = []
        for s in seeds:
            m = {k: float(v) for k, v in zip(METRICS, rng.normal(100.0 + offset, 10.0, len(METRICS)))}
            m.update(terminated=False, steps=5)
            out.append(EpisodeResult(policy, s, m, np.zeros(0), np.zeros(0)))
        return out

    a, b = records("fixed", 0.0), records("greedy", -20.0)
    for name, rows in (("a", a), ("b", b)):
        write_report(summarise(rows), rows, tmp_path / name, make_plots=False)
    specs = f"A=fixed@{tmp_path / 'a' / 'evaluation.csv'}", f"B=greedy@{tmp_path / 'b' / 'evaluation.csv'}"
    out = run("pair_rows", *specs)
    lines = out.strip().splitlines()
    assert len(lines) == 3 and lines[0].startswith("A: 6 episodes") and lines[1].startswith("B: 6 episodes")
    for line, rows in ((lines[0], a), (lines[1], b)):
        err = float(re.search(rf"mean position error ({NUMBER}) m", line).group(1))
        assert err == round(np.mean([r.metrics["mean_position_error_m"] for r in rows]), 1)
    d = np.mean([y.metrics["mean_position_error_m"] - x.metrics["mean_position_error_m"] for x, y in zip(a, b)])
    m = re.match(rf"B - A: mean position error ({NUMBER}) m \[({NUMBER}), ({NUMBER})\]", lines[2])
    assert m and float(m.group(1)) == round(d, 1) and float(m.group(2)) <= float(m.group(1)) <= float(m.group(3))
    relabelled = [EpisodeResult("A", r.seed, r.metrics, r.t_h, r.error_m) for r in a] + \
                 [EpisodeResult("B", r.seed, r.metrics, r.t_h, r.error_m) for r in b]
    lo, hi = summarise(relabelled, reference="A")["policies"]["B"]["paired_vs_A"]["mean_position_error_m"]["ci95"]
    assert (float(m.group(2)), float(m.group(3))) == (round(lo, 1), round(hi, 1))
    sub = run("pair_rows", *specs, "--seeds", "100000-100002")
    assert sub.splitlines()[0].startswith("A: 3 episodes")


def test_nees_seed_sets_prints_the_nees_against_its_chi_square_bands(tmp_path):
    out = run("nees_seed_sets", "paper-table2", "--seeds", "2", "--hours", "0.05", "--redraw", cwd=tmp_path)
    lines = out.strip().splitlines()
    assert len(lines) == 3
    assert re.match(rf"paper-table2 redrawn, seeds 0-1: horizontal accelerometer turn-on z\^2 sum {NUMBER} "
                    rf"\(chi-square 4 dof: 95 % below {chi2.ppf(0.95, 4):.1f}\)", lines[0]), lines[0]
    for line, name, dof in ((lines[1], "position", 2), (lines[2], "attitude", 3)):
        m = re.match(rf"  {name} NEES ({NUMBER}) \(dof {dof}\), ({NUMBER}) % of epochs inside "
                     rf"\[({NUMBER}), ({NUMBER})\]", line)
        assert m, line
        lo, hi = chi2.ppf([0.025, 0.975], 2 * dof) / 2
        assert (float(m.group(3)), float(m.group(4))) == (round(lo, 2), round(hi, 2))
        assert 0.0 <= float(m.group(2)) <= 100.0 and float(m.group(1)) > 0.0
    assert files_under(tmp_path) == set()  # it writes nothing


def test_ars_sky_scorer_searches_validates_and_evaluates_a_tiny_case(tmp_path):
    out_dir = tmp_path / "ars"
    out = run("ars_sky_scorer", "--iterations", "2", "--directions", "1", "--top", "1", "--seeds-per-candidate", "1",
              "--validate-every", "1", "--validation-seeds", "2", "--episodes", "2", "--episode-s", "180",
              "--out", out_dir)
    assert re.search(r"^iteration 2/2 .*validation", out, re.M) and "chosen: iteration" in out
    assert files_under(tmp_path) == {"ars/ars.json", "ars/evaluation.json", "ars/evaluation.csv",
                                     "ars/evaluation.episodes.jsonl"}  # the evaluation's per-episode journal
    log = json.loads((out_dir / "ars.json").read_text())
    assert [it["iteration"] for it in log["iterations"]] == [0, 1]
    assert [v["iteration"] for v in log["validations"]] == [-1, 0, 1] and log["validations"][0]["minus_start"] == 0.0
    best = max(log["validations"], key=lambda v: v["mean_return"])  # the first of the best, as chosen
    assert log["chosen"]["iteration"] == best["iteration"] and log["chosen"]["theta"] == best["theta"]
    summary = json.loads((out_dir / "evaluation.json").read_text())
    assert summary["policies"]["greedy"]["seeds"] == summary["policies"]["ars"]["seeds"] == [100_000, 100_001]
    assert summary["reference"] == "greedy" and "paired_vs_greedy" in summary["policies"]["ars"]


def test_ars_sky_scorers_start_flies_greedys_episodes_bit_for_bit(tmp_path):
    out = run("ars_sky_scorer", "--check", "--episode-s", "120", "--out", tmp_path / "ars")
    assert "the start flies greedy's episodes, every metric bit for bit: True" in out


REFERENCE_SEEDS = [100_000, 100_001]


@pytest.fixture(scope="module")
def reference_csv(tmp_path_factory):
    """The information-driven manager on the held-out seeds of the tiny case, by the harness."""
    from agents.evaluation import evaluate

    out = tmp_path_factory.mktemp("reference")
    evaluate("hale_env/StarNavManoeuvre-v0", "day-cruise", ["info-greedy"], episodes=len(REFERENCE_SEEDS),
             overrides={"episode_s": 120.0}, progress=False, out_dir=out, make_plots=False)
    return out / "evaluation.csv"


def reference_mean(csv_path, key):
    import csv

    rows = [r for r in csv.DictReader(open(csv_path)) if r["policy"] == "info-greedy"]
    assert sorted(int(r["seed"]) for r in rows) == REFERENCE_SEEDS
    return float(np.mean([float(r[key]) for r in rows]))


def check_report(out, name, csv_path):
    """The script's report: its figures and the paired differences from info-greedy, which are
    its mean less the reference's (to the printed digit)."""
    m = re.search(rf"^{re.escape(name)}: mean position error ({NUMBER}) m \[({NUMBER}), ({NUMBER})\], return "
                  rf"({NUMBER}), ({NUMBER}) intervals outside the corridor$", out, re.M)
    assert m, out
    err, lo, hi, ret = (float(m.group(k)) for k in (1, 2, 3, 4))
    assert lo <= err <= hi
    for label, mine, key in (("error", err, "mean_position_error_m"), ("return", ret, "return")):
        d = re.search(rf"^  against info-greedy, {label}: ({NUMBER}) \[({NUMBER}), ({NUMBER})\] \(({NUMBER}) %\)$", out,
                      re.M)
        assert d, out
        assert abs(float(d.group(1)) - (mine - reference_mean(csv_path, key))) <= 0.1 + 1e-9
        assert float(d.group(2)) <= float(d.group(1)) <= float(d.group(3))


def test_imitate_bound_clones_a_teacher_and_flies_it_held_out(tmp_path, reference_csv):
    out_dir = tmp_path / "imitate"
    out = run("imitate_bound", "--teacher", "greedy", "--episodes", "2", "--jobs", "1", "--epochs", "1",
              "--held-out", "2", "--episode-s", "120", "--reference", reference_csv, "--out", out_dir)
    assert re.search(r"^2 episodes of greedy, 4 decisions", out, re.M), out
    assert re.search(rf"^after 1 epochs: accuracy {NUMBER} on the training episodes, {NUMBER} on the held-out tenth$",
                     out, re.M), out
    check_report(out, "the cloned policy", reference_csv)
    assert files_under(tmp_path) == {"imitate/demonstrations.npz", "imitate/cloned.zip"}
    d = np.load(out_dir / "demonstrations.npz")
    assert d["obs"].shape[0] == d["mask"].shape[0] == d["action"].shape[0] == 4 and sorted(set(d["seed"])) == [0, 1]


def test_ppo_with_sigmas_trains_on_the_filters_sigmas_and_flies_held_out(tmp_path, reference_csv):
    out_dir = tmp_path / "ppo"
    out = run("ppo_with_sigmas", "--timesteps", "64", "--n-steps", "8", "--held-out", "2", "--episode-s", "120",
              "--reference", reference_csv, "--out", out_dir)
    assert re.search(r"^64 timesteps in \d+ s$", out, re.M), out
    check_report(out, "MaskablePPO with the filter's sigmas", reference_csv)
    assert files_under(tmp_path) == {"ppo/model.zip"}


def test_paper_measurement_noise_prints_an_hour_of_the_papers_measurement(tmp_path):
    """One hour at M = 8.0: the stars per sensor of the table's first hour (8.0, within the draw),
    no epoch without a CNS solution there, and R's position sigmas in metres (km-level: the
    scatter of a mean zenith from 3 x 8 stars at 2")."""
    out = run("paper_measurement_noise", "--hours", "1", "--every", "40", cwd=tmp_path)
    lines = out.strip().splitlines()
    assert lines[0].startswith("seed 0, IMU paper-table2, every 40th epoch"), lines[0]
    row = lines[-1].split()
    assert row[0] == "1" and row[1] == "8.0", lines[-1]
    stars, no_fix, sd_lat, sd_lon = float(row[2]), float(row[3]), float(row[6]), float(row[7])
    assert 6.0 < stars < 10.0 and no_fix == 0.0, lines[-1]
    assert 1e3 < sd_lat < 1e5 and 1e3 < sd_lon < 1e5, lines[-1]
    assert files_under(tmp_path) == set()  # it writes nothing
