"""hale-env aggregate: evaluations of several tasks pooled with rliable (agents/aggregate.py).

The checks: the normalisation is the closed form (the baseline's task mean scores 0, half its
error scores 0.5); rliable's IQM is scipy's 25 % trimmed mean of the pooled scores, and the
harness's own one-task IQM interval (agents.evaluation.iqm_ci) agrees with rliable's stratified
bootstrap; the bootstrap is stratified (constant tasks give a point interval); the probability of
improvement is 1, 0.5 and complementary where it must be; the same inputs give the same figures;
every malformed input is an error naming what is wrong.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from agents.evaluation import METRICS, iqm_ci
from agents.evaluation.aggregate import SCORABLE, Task, aggregate, load_task, parse_task, score_matrices
from hale_env.cli import AGGREGATE_METRICS, main


def _rows(values: dict[str, np.ndarray], seeds, route=None) -> dict:
    """policy -> seed -> metrics, the position error given, the other metrics derived from it."""
    out = {}
    for p, v in values.items():
        out[p] = {s: {"mean_position_error_m": float(x), "final_position_error_m": float(x) * 1.1,
                      "attitude_rmse_arcsec": float(x) / 10.0, "return": -float(x) / 3.0,
                      "cost_route": 0.0 if route is None else float(route[p]), "within_corridor": 1.0}
                  for s, x in zip(seeds, v)}
    return out


def _task(name, values, seeds=range(100000, 100030), route=None) -> Task:
    return Task(name, _rows(values, list(seeds), route))


def _write_csv(path, values: dict[str, np.ndarray], seeds) -> None:
    rows = _rows(values, list(seeds))
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "seed", *METRICS, "terminated", "steps"])
        for p, per in rows.items():
            for s, m in per.items():
                full = {k: m.get(k, 0.0) for k in METRICS}
                w.writerow([p, s, *(full[k] for k in METRICS), False, 240])


@pytest.fixture
def two_tasks():
    rng = np.random.default_rng(7)
    a = {"fixed": 900 + 100 * rng.standard_normal(30), "greedy": 700 + 90 * rng.standard_normal(30),
         "ppo": 650 + 120 * rng.standard_normal(30)}
    b = {"fixed": 500 + 60 * rng.standard_normal(30), "greedy": 450 + 50 * rng.standard_normal(30),
         "ppo": 300 + 40 * rng.standard_normal(30)}
    return [_task("A", a), _task("B", b)]


def test_normalised_scores_are_the_fraction_of_the_baselines_mean_removed(two_tasks):
    s = score_matrices(two_tasks, ["fixed", "greedy", "ppo"], "mean_position_error_m", "fixed")
    assert s["fixed"].shape == (30, 2)
    np.testing.assert_allclose(s["fixed"].mean(axis=0), 0.0, atol=1e-12)
    for k, task in enumerate(two_tasks):
        base = np.mean([task.rows["fixed"][x]["mean_position_error_m"] for x in sorted(task.rows["fixed"])])
        e = np.array([task.rows["ppo"][x]["mean_position_error_m"] for x in sorted(task.rows["ppo"])])
        np.testing.assert_allclose(s["ppo"][:, k], 1.0 - e / base, rtol=1e-12)
    half = _task("H", {"fixed": np.full(4, 800.0), "half": np.full(4, 400.0)}, seeds=range(4))
    assert np.all(score_matrices([half], ["half"], "mean_position_error_m", "fixed")["half"] == 0.5)
    # the return is negative: removing half the baseline's penalty also scores 0.5
    assert np.all(score_matrices([half], ["half"], "return", "fixed")["half"] == 0.5)


def test_iqm_is_scipys_trimmed_mean_and_the_harness_interval_agrees_with_rliables(two_tasks):
    from rliable import metrics
    from scipy.stats import trim_mean

    from agents.evaluation.stats import seeded_interval_estimates

    summary = aggregate(two_tasks, ["fixed", "greedy", "ppo"], reps=2000, seed=3)
    for p in ("greedy", "ppo"):
        pooled = summary["_scores"][p].ravel()
        assert summary["policies"][p]["IQM"]["value"] == pytest.approx(trim_mean(pooled, 0.25), rel=1e-12)
        assert summary["policies"][p]["mean"]["value"] == pytest.approx(pooled.mean(), rel=1e-12)
        lo, hi = summary["policies"][p]["IQM"]["ci95"]
        assert lo < summary["policies"][p]["IQM"]["value"] < hi
    # one task: the harness's iqm_ci (its own resampling of the episodes) is rliable's stratified
    # bootstrap; the two intervals agree to within the Monte Carlo error of 10,000 resamples
    v = np.array([two_tasks[0].rows["ppo"][s]["mean_position_error_m"] for s in sorted(two_tasks[0].rows["ppo"])])
    ours = iqm_ci(v, np.random.default_rng(0), n=10_000)
    before = np.random.get_state()[1].copy()
    point, ci = seeded_interval_estimates({"ppo": v[:, None]}, lambda x: np.array([metrics.aggregate_iqm(x)]), 10_000, 0)
    assert np.array_equal(np.random.get_state()[1], before), "the caller's global generator was disturbed"
    assert ours[0] == pytest.approx(float(point["ppo"][0]), rel=1e-12)
    width = ours[2] - ours[1]
    assert abs(ours[1] - float(ci["ppo"][0, 0])) < 0.05 * width
    assert abs(ours[2] - float(ci["ppo"][1, 0])) < 0.05 * width


def test_the_bootstrap_is_stratified_by_task():
    """Episodes are resampled within their task: tasks each constant across episodes give the
    same pooled scores in every resample, a point interval (a bootstrap of the pooled episodes
    would mix the tasks' shares and spread)."""
    tasks = [_task("A", {"fixed": np.full(10, 1000.0), "x": np.full(10, 600.0)}, seeds=range(10)),
             _task("B", {"fixed": np.full(10, 1000.0), "x": np.full(10, 200.0)}, seeds=range(10))]
    e = aggregate(tasks, ["x"], reps=300)["policies"]["x"]
    assert e["mean"]["value"] == pytest.approx(0.6)
    assert e["mean"]["ci95"] == pytest.approx([0.6, 0.6])


def test_probability_of_improvement():
    rng = np.random.default_rng(1)
    base = 800 + 50 * rng.standard_normal(20)
    tasks = [_task("A", {"fixed": base, "better": base - 300, "worse": base + 5 + rng.uniform(0, 1, 20),
                         "same": base.copy()}, seeds=range(20))]
    out = aggregate(tasks, ["fixed", "better", "worse", "same"], reference="fixed", reps=200)["policies"]
    key = "P(better than fixed)"
    assert out["better"][key]["value"] == 1.0       # every episode of it scores above every one of fixed's
    assert out["same"][key]["value"] == 0.5         # a policy against its own scores
    assert "P(better than fixed)" not in out["fixed"]
    worse_vs_fixed = out["worse"][key]["value"]
    fixed_vs_worse = aggregate(tasks, ["fixed", "worse"], reference="worse", reps=200)["policies"]["fixed"]
    assert worse_vs_fixed + fixed_vs_worse["P(better than worse)"]["value"] == pytest.approx(1.0)


def test_same_inputs_same_figures_and_the_constraint_record(two_tasks):
    route = {"fixed": 0.0, "greedy": 2.0, "ppo": 4.0}
    tasks = [Task(t.name, _rows({p: [t.rows[p][s]["mean_position_error_m"] for s in sorted(t.rows[p])]
                                 for p in t.rows}, sorted(t.rows["fixed"]), route)) for t in two_tasks]
    a = aggregate(tasks, ["fixed", "greedy", "ppo"], reference="greedy", reps=500, seed=5)
    b = aggregate(tasks, ["fixed", "greedy", "ppo"], reference="greedy", reps=500, seed=5)
    strip = lambda s: json.dumps({k: v for k, v in s.items() if not k.startswith("_")})  # noqa: E731
    assert strip(a) == strip(b)
    assert a["policies"]["ppo"]["cost_route"] == 4.0 and a["policies"]["ppo"]["within_corridor"] == 1.0
    c = aggregate(tasks, ["fixed", "greedy", "ppo"], reference="greedy", reps=500, seed=6)
    assert strip(a) != strip(c)


def test_bad_inputs_name_what_is_wrong(tmp_path, two_tasks):
    with pytest.raises(ValueError, match="is not NAME=CSV"):
        parse_task("no-equals-sign")
    with pytest.raises(ValueError, match="no such file"):
        load_task("A", [tmp_path / "missing.csv"])
    (tmp_path / "other.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="not an evaluation CSV"):
        load_task("A", [tmp_path / "other.csv"])
    _write_csv(tmp_path / "e.csv", {"fixed": np.full(3, 900.0)}, range(3))
    _write_csv(tmp_path / "f.csv", {"fixed": np.full(3, 901.0), "greedy": np.full(3, 800.0)}, range(3))
    twice = load_task("A", [tmp_path / "e.csv", tmp_path / "e.csv"])  # the same episodes twice: kept once
    assert sorted(twice.rows["fixed"]) == [0, 1, 2]
    with pytest.raises(ValueError, match="seed 0 of policy 'fixed' appears twice with different results"):
        load_task("A", [tmp_path / "e.csv", tmp_path / "f.csv"])
    # a cell that is no finite number (a NaN row would make every mean and interval NaN): refused, named
    text = (tmp_path / "f.csv").read_text().splitlines()
    for cell, match in (("nan", r"line 3: mean_position_error_m is 'nan', not a finite number"),
                        ("inf", r"line 3: mean_position_error_m is 'inf', not a finite number"),
                        ("x", r"line 3: mean_position_error_m is 'x', not a number")):
        bad = text[:]
        fields = bad[2].split(",")
        fields[2] = cell
        bad[2] = ",".join(fields)
        (tmp_path / "nan.csv").write_text("\n".join(bad) + "\n")
        with pytest.raises(ValueError, match=f"task 'A': .*nan.csv, {match}"):
            load_task("A", [tmp_path / "nan.csv"])
    bad = text[:]
    bad[1] = bad[1].replace("fixed,0,", "fixed,1.5,", 1)
    (tmp_path / "nan.csv").write_text("\n".join(bad) + "\n")
    with pytest.raises(ValueError, match="line 2: seed is '1.5', not a whole number"):
        load_task("A", [tmp_path / "nan.csv"])
    with pytest.raises(ValueError, match="task 'A' has no policy 'dqn'"):
        score_matrices(two_tasks, ["dqn"], "mean_position_error_m", "fixed")
    shifted = _task("C", {"fixed": np.full(30, 900.0), "greedy": np.full(30, 800.0)}, seeds=range(30))
    shifted.rows["greedy"] = {s + 1: m for s, m in shifted.rows["greedy"].items()}
    with pytest.raises(ValueError, match="policy 'greedy' flew other seeds"):
        score_matrices([shifted], ["greedy"], "mean_position_error_m", "fixed")
    short = _task("D", {"fixed": np.full(10, 900.0), "greedy": np.full(10, 800.0)}, seeds=range(10))
    with pytest.raises(ValueError, match="task 'D' has 10 episodes, the first task 30"):
        score_matrices([two_tasks[0], short], ["greedy"], "mean_position_error_m", "fixed")
    with pytest.raises(ValueError, match="--metric 'stars'"):
        score_matrices(two_tasks, ["greedy"], "stars", "fixed")
    zero = _task("Z", {"fixed": np.zeros(3), "greedy": np.ones(3)}, seeds=range(3))
    with pytest.raises(ValueError, match="not of one sign"):
        score_matrices([zero], ["greedy"], "mean_position_error_m", "fixed")
    with pytest.raises(ValueError, match="task names must differ"):
        score_matrices([two_tasks[0], two_tasks[0]], ["greedy"], "mean_position_error_m", "fixed")
    with pytest.raises(ValueError, match="the reference 'dqn' is not among"):
        aggregate(two_tasks, ["fixed", "greedy"], reference="dqn", reps=100)


def test_the_command_line(tmp_path, capsys):
    assert AGGREGATE_METRICS == SCORABLE, "hale-env aggregate --metric choices differ from agents.evaluation.aggregate.SCORABLE"
    rng = np.random.default_rng(2)
    for name, scale in (("a", 900.0), ("b", 500.0)):
        _write_csv(tmp_path / f"{name}.csv", {"fixed": scale + 50 * rng.standard_normal(8),
                                              "greedy": 0.8 * scale + 50 * rng.standard_normal(8)}, range(8))
    out = tmp_path / "agg"
    rc = main(["aggregate", "--task", f"A={tmp_path / 'a.csv'}", "--task", f"B={tmp_path / 'b.csv'}",
               "--reference", "fixed", "--reps", "200", "--out", str(out)])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "P(better than fixed)" in printed and "greedy" in printed
    summary = json.loads((out / "aggregate.json").read_text())
    assert summary["tasks"] == ["A", "B"] and summary["episodes_per_task"] == 8
    assert (out / "aggregate_intervals.png").stat().st_size > 0 and (out / "aggregate_profile.png").stat().st_size > 0
    rc = main(["aggregate", "--task", f"A={tmp_path / 'a.csv'}", "--policies", "fixed,dqn", "--no-plot",
               "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "task 'A' has no policy 'dqn'" in err and len(err.strip().splitlines()) == 1
