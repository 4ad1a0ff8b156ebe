"""Normalised scores (agents/evaluation/normalised.py, configs/normalised_scores.yaml): the fixed
schedule scores 0 and the named reference 100 on every task, the scale is linear between and
beyond, every pair is a measured row of the results page it names, a task without a pair has no
score, and a malformed config or a bad error is refused by name."""

import doctest
import math
import re
from pathlib import Path

import pytest

from agents.evaluation import normalised
from agents.evaluation.normalised import NORMALISED_SCORES_PATH, load_references, normalised_score, reference
from hale_env.config import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_the_module_examples_hold():
    failed, attempted = doctest.testmod(normalised, raise_on_error=False)
    assert attempted >= 1 and failed == 0


def test_the_config_is_the_repositorys_and_names_six_tasks():
    assert NORMALISED_SCORES_PATH.resolve() == (ROOT / "configs" / "normalised_scores.yaml").resolve()
    refs = load_references()
    ids = {"hale_env/StarNav-v0", "hale_env/StarNavManoeuvre-v0", "hale_env/StarNavJoint-v0"}
    assert set(refs) == {(i, s) for i in ids for s in ("day-cruise", "day-cruise-south")}


@pytest.mark.parametrize("task", sorted(load_references()), ids=lambda t: f"{t[0]}/{t[1]}")
def test_fixed_scores_0_the_reference_100_and_the_scale_is_linear(task):
    env_id, scenario = task
    ref = reference(env_id, scenario)
    assert normalised_score(env_id, scenario, ref.zero_m) == 0.0
    assert normalised_score(env_id, scenario, ref.hundred_m) == pytest.approx(100.0, abs=1e-12)
    mid = 0.5 * (ref.zero_m + ref.hundred_m)
    assert normalised_score(env_id, scenario, mid) == pytest.approx(50.0, abs=1e-9)
    # beyond the pair: a quarter more gain than the reference's is 125, the fixed schedule's loss again -100
    span = ref.zero_m - ref.hundred_m
    assert normalised_score(env_id, scenario, ref.hundred_m - 0.25 * span) == pytest.approx(125.0, abs=1e-9)
    assert normalised_score(env_id, scenario, 2 * ref.zero_m - ref.hundred_m) == pytest.approx(-100.0, abs=1e-9)
    # the id's name alone, as hale-env aggregate's task names write it, is the same task
    assert normalised_score(env_id.split("/")[1], scenario, mid) == normalised_score(env_id, scenario, mid)


@pytest.mark.parametrize("task", sorted(load_references()), ids=lambda t: f"{t[0]}/{t[1]}")
def test_every_pair_is_a_measured_row_of_the_page_it_names(task):
    """The two errors are rows of the results page the config names: the fixed schedule's row and
    a row with the reference's error as its mean position error (the first column after the
    policy), both read as the tables print them (mean [lo, hi])."""
    ref = reference(*task)
    page = ROOT / ref.source.split(",")[0]
    assert page.is_file(), ref.source
    rows = [line for line in page.read_text().splitlines() if line.startswith("| ")]
    cells = [[c.strip() for c in row.strip("|").split("|")] for row in rows]
    assert any(c[0] == "fixed" and c[1].startswith(f"{ref.zero_m:.1f} [") for c in cells), (page, ref.zero_m)
    policy = {"lookahead:horizon=5": "lookahead", "lookahead:horizon=5,corridor=1": "lookahead (K = 5, corridor)",
              "info-greedy:horizon=5": "info-greedy (K = 5)"}[ref.hundred_policy]
    hits = [c for c in cells if c[1].startswith(f"{ref.hundred_m:.1f} [")]
    assert hits and all(c[0] == policy for c in hits), (page, ref.hundred_m, hits)


def test_a_task_without_a_pair_has_no_score():
    assert normalised_score("hale_env/StarNav-v0", "paper-night", 500.0) is None
    assert normalised_score("hale_env/StarTrack-v0", "day-track", 500.0) is None
    assert reference("hale_env/StarNav-v0", "dawn-24h") is None


@pytest.mark.parametrize("bad", [math.nan, math.inf, -1.0, True, "500", None, [500.0]])
def test_an_error_that_is_no_finite_number_of_metres_is_refused(bad):
    with pytest.raises(ValueError, match="mean_error_m"):
        normalised_score("hale_env/StarNav-v0", "day-cruise", bad)


@pytest.mark.parametrize("env_id, scenario, what", [("", "day-cruise", "env_id"), (None, "day-cruise", "env_id"),
                                                    ("hale_env/StarNav-v0", "", "scenario"),
                                                    ("hale_env/StarNav-v0", 3, "scenario")])
def test_a_task_that_is_no_name_is_refused(env_id, scenario, what):
    with pytest.raises(ValueError, match=what):
        normalised_score(env_id, scenario, 500.0)


GOOD = """tasks:
  - env_id: hale_env/StarNav-v0
    scenario: day-cruise
    fixed_m: 900.0
    reference_policy: "lookahead:horizon=5"
    reference_m: 700.0
    source: "a measured row"
"""


def test_a_config_of_ones_own_is_read(tmp_path):
    path = tmp_path / "scores.yaml"
    path.write_text(GOOD)
    assert normalised_score("hale_env/StarNav-v0", "day-cruise", 800.0, path=path) == pytest.approx(50.0)


@pytest.mark.parametrize("change, match", [
    (("fixed_m: 900.0", "fixed_m: .nan"), "fixed_m"),
    (("fixed_m: 900.0", "fixed_m: -900.0"), "fixed_m"),
    (("fixed_m: 900.0", "fixed_m: yes"), "fixed_m"),
    (("fixed_m: 900.0", "fixed_m: '900'"), "fixed_m"),
    (("reference_m: 700.0", "reference_m: 950.0"), "reference_m .* must be below fixed_m"),
    (("reference_m: 700.0", "reference_m: 900.0"), "reference_m .* must be below fixed_m"),
    (("    source: \"a measured row\"\n", ""), "source"),
    (("scenario: day-cruise", "scenario: day-cruise\n    scenery: day"), "scenery: unknown key"),
    (("env_id: hale_env/StarNav-v0", "env_id: StarNav-v0"), "env_id"),
    (("tasks:", "task:"), "task"),
])
def test_a_malformed_config_is_an_error_that_names_the_key(tmp_path, change, match):
    path = tmp_path / "scores.yaml"
    path.write_text(GOOD.replace(*change))
    with pytest.raises(ConfigError, match=match) as info:
        load_references(path)
    assert str(path) in str(info.value)


def test_a_task_given_twice_is_an_error(tmp_path):
    path = tmp_path / "scores.yaml"
    path.write_text(GOOD + GOOD.split("\n", 1)[1])
    with pytest.raises(ConfigError, match=r"tasks\[1\]: hale_env/StarNav-v0 on day-cruise is given twice"):
        load_references(path)


@pytest.mark.parametrize("text, match", [("", "empty"), ("tasks: []\n", "tasks"), ("- 1\n", "top level"),
                                         ("tasks: &a [1]\nmore: *a\n", "anchor")])
def test_an_empty_or_unreadable_config_is_an_error(tmp_path, text, match):
    path = tmp_path / "scores.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_references(path)


def test_the_readme_and_the_results_page_print_the_scores_of_their_errors():
    """The normalised-score tables of the README and of the results index are the scores of the
    error tables beside them, cell by cell (to the 0.1 they print)."""
    for path in (ROOT / "README.md", ROOT / "docs" / "results" / "index.md"):
        text = path.read_text()
        tables = re.findall(r"((?:^\|.*\|\n)+)", text, flags=re.M)
        errors = next(t for t in tables if "clairvoyant bound, corridor rule" in t and " (-" in t)
        scores = next(t for t in tables if "clairvoyant bound, corridor rule" in t and " (-" not in t)
        err_rows = [[c.strip() for c in r.strip("|").split("|")] for r in errors.strip().splitlines()[2:]]
        score_rows = [[c.strip() for c in r.strip("|").split("|")] for r in scores.strip().splitlines()[2:]]
        assert [r[0] for r in err_rows] == [r[0] for r in score_rows] and len(err_rows) == 3, path
        for er, sr in zip(err_rows, score_rows):
            env_id = "hale_env/" + er[0].strip("`")
            for e_cell, s_cell in zip(er[1:], sr[1:]):
                error_m = float(re.search(r"(\d+\.\d) \(", e_cell).group(1))
                shown = float(s_cell.split()[-1])
                assert shown == round(normalised_score(env_id, "day-cruise", error_m), 1), (path, er[0], e_cell, s_cell)


def test_evaluate_and_aggregate_carry_each_policys_normalised_score():
    """The evaluation's summary and the aggregate carry ``normalised_score`` per policy from the
    task's pair: 0 at the pair's fixed error, 100 at its reference; none for a task without a pair
    or one changed by overrides."""
    from agents.evaluation.aggregate import Task, add_task_normalised_scores
    from agents.evaluation.harness import add_normalised_scores
    from agents.evaluation.normalised import reference

    ref = reference("hale_env/StarNav-v0", "day-cruise")
    summary = {"policies": {"a": {"mean_position_error_m": ref.zero_m}, "b": {"mean_position_error_m": ref.hundred_m}}}
    add_normalised_scores(summary, "hale_env/StarNav-v0", "day-cruise", {})
    assert summary["policies"]["a"]["normalised_score"] == 0.0
    assert abs(summary["policies"]["b"]["normalised_score"] - 100.0) < 1e-9
    assert summary["normalised_reference"]["hundred_m"] == ref.hundred_m
    add_normalised_scores(summary, "hale_env/StarNav-v0", "day-cruise", {"episode_s": 600.0})
    assert summary["normalised_reference"] is None and summary["policies"]["a"]["normalised_score"] is None
    tasks = [Task("StarNav-v0/day-cruise", {"a": {1: {"mean_position_error_m": ref.zero_m}}}),
             Task("something-else", {"a": {1: {"mean_position_error_m": 5.0}}})]
    out = {"policies": {"a": {}}}
    add_task_normalised_scores(out, tasks, ["a"])
    assert out["policies"]["a"]["normalised_score"] == {"tasks": {"StarNav-v0/day-cruise": 0.0, "something-else": None},
                                                       "mean": 0.0}
