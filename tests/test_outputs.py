"""Nothing lost when a run is cut short (agents/evaluation/harness.py, journal.py, agents/sb3/train.py):
an evaluation's episodes are kept as each ends and ``--resume`` gives the uncut run's report; an
``--out`` of another run is refused unless ``--force``; a full disk or a read-only folder is one
line and exit status 2 with what was written kept; each policy's wall time per decision is
reported; training writes whole checkpoints, stops cleanly on SIGINT and resumes."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import hale_env  # noqa: F401
from agents.evaluation import OutputError, evaluate
from agents.evaluation.journal import JOURNAL_NAME, read_journal
from agents.policies import make_policy
from hale_env.cli import main as cli_main

ENV = "hale_env/StarNav-v0"
SHORT = {"episode_s": 120.0}  # two decisions an episode
TIMING = ("seconds", "mean_decision_time_s", "resumed_episodes")


class Counting:
    """A hand-written policy that counts the episodes it starts and, when armed, raises
    KeyboardInterrupt as its episode ``stop_at`` (0-based) starts, as Ctrl-C would."""

    def __init__(self, inner, stop_at: int | None = None, sleep_s: float = 0.0):
        self.inner, self.stop_at, self.sleep_s, self.started = inner, stop_at, sleep_s, 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True, action_masks=None):
        if episode_start is not None and np.all(episode_start):
            if self.stop_at is not None and self.started == self.stop_at:
                raise KeyboardInterrupt
            self.started += 1
        if self.sleep_s:
            time.sleep(self.sleep_s)
        return self.inner.predict(obs, state, episode_start, deterministic, action_masks)


def _specs(counters: dict, stop_at: int | None = None):
    def factory(name, base, stop):
        def build(env):
            counters[name] = Counting(make_policy(base, env), stop)
            return counters[name]
        return build

    return [("fixed", factory("fixed", "fixed", None)), ("flaky", factory("flaky", "greedy", stop_at))]


def _without_timing(path: Path) -> dict:
    data = json.loads(path.read_text())
    for key in TIMING:
        data.pop(key, None)
    for entry in data["policies"].values():
        entry.pop("mean_decision_time_s")
    return data


def _evaluate(out, specs, **kw):
    return evaluate(ENV, "day-cruise", specs, episodes=4, seed=7, overrides=SHORT, progress=False, out_dir=out,
                    make_plots=False, **kw)


def test_a_run_cut_short_resumes_to_the_uncut_runs_report_flying_only_what_is_missing(tmp_path):
    uncut = tmp_path / "uncut"
    _evaluate(uncut, _specs({}))
    cut = tmp_path / "cut"
    counters: dict = {}
    with pytest.raises(KeyboardInterrupt):
        _evaluate(cut, _specs(counters, stop_at=2))
    assert sorted(p.name for p in cut.iterdir()) == [JOURNAL_NAME], "a run cut short wrote more than its journal"
    _, kept, _ = read_journal(cut / JOURNAL_NAME)
    assert [(r.policy, r.seed) for r in kept] == [("fixed", s) for s in range(7, 11)] + [("flaky", 7), ("flaky", 8)]
    counters = {}
    summary = _evaluate(cut, _specs(counters), resume=True)
    assert counters["fixed"].started == 0 and counters["flaky"].started == 2, "resume flew episodes it had"
    assert summary["resumed_episodes"] == 6
    assert (cut / "evaluation.csv").read_bytes() == (uncut / "evaluation.csv").read_bytes()
    assert _without_timing(cut / "evaluation.json") == _without_timing(uncut / "evaluation.json")


def test_a_journal_line_cut_short_by_a_crash_is_dropped_and_flown_again(tmp_path):
    uncut = tmp_path / "uncut"
    _evaluate(uncut, _specs({}))
    cut = tmp_path / "cut"
    with pytest.raises(KeyboardInterrupt):
        _evaluate(cut, _specs({}, stop_at=1))
    journal = cut / JOURNAL_NAME
    journal.write_bytes(journal.read_bytes()[:-40])  # the last record half written, as a power cut leaves it
    counters: dict = {}
    _evaluate(cut, _specs(counters), resume=True)
    assert counters["flaky"].started == 4, "the half-written episode must be flown again"
    assert (cut / "evaluation.csv").read_bytes() == (uncut / "evaluation.csv").read_bytes()


def test_an_out_of_another_run_is_refused_unless_forced_and_forcing_leaves_no_mixed_files(tmp_path):
    out = tmp_path / "out"
    evaluate(ENV, "day-cruise", ["fixed"], episodes=2, overrides=SHORT, progress=False, out_dir=out)
    before = sorted(p.name for p in out.iterdir())
    assert {"evaluation.json", "evaluation.csv", "evaluation_time.png"} <= set(before)
    with pytest.raises(FileExistsError, match="holds the files of another evaluation .*--force"):
        _evaluate(out, _specs({}))
    assert sorted(p.name for p in out.iterdir()) == before, "a refused run touched the folder"
    with pytest.raises(ValueError, match="journal .* is of another run"):
        _evaluate(out, _specs({}), resume=True)
    with pytest.raises(KeyboardInterrupt):
        _evaluate(out, _specs({}, stop_at=1), force=True)
    assert sorted(p.name for p in out.iterdir()) == [JOURNAL_NAME], "the previous run's files are left beside the new"


def _cli(out, *extra):
    return ["evaluate", "--env", "StarNav-v0", "--scenario", "day-cruise", "--policies", "fixed,greedy", "--episodes",
            "2", "--seed", "3", "--override", "episode_s=120", "--out", str(out), "--no-plot", "--no-progress", *extra]


def test_a_full_disk_is_one_line_and_exit_2_keeping_the_episodes_written(tmp_path, capsys, monkeypatch):
    import agents.evaluation.journal as journal

    uncut = tmp_path / "uncut"
    assert cli_main(_cli(uncut)) == 0
    real, calls = journal.Journal.append, []

    def append(self, record):
        calls.append(record)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, record)

    monkeypatch.setattr(journal.Journal, "append", append)
    out = tmp_path / "out"
    capsys.readouterr()
    assert cli_main(_cli(out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0] and "--resume" in err[0], err
    assert [r.policy for r in read_journal(out / JOURNAL_NAME)[1]] == ["fixed", "fixed"], "what was written is lost"
    monkeypatch.setattr(journal.Journal, "append", real)
    assert cli_main(_cli(out, "--resume")) == 0
    assert (out / "evaluation.csv").read_bytes() == (uncut / "evaluation.csv").read_bytes()


@pytest.mark.parametrize("code", [errno.EROFS, errno.EACCES])
def test_a_read_only_folder_for_the_report_is_one_line_and_exit_2_keeping_every_episode(tmp_path, capsys,
                                                                                        monkeypatch, code):
    import agents.evaluation.report as report

    def refuse(path, data):
        raise OSError(code, os.strerror(code), str(path))

    monkeypatch.setattr(report, "atomic_write", refuse)
    out = tmp_path / "out"
    assert cli_main(_cli(out)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and os.strerror(code) in err[0] and "evaluation.json" in err[0], err
    assert len(read_journal(out / JOURNAL_NAME)[1]) == 4
    assert not (out / "evaluation.csv").exists() and not (out / "evaluation.json").exists()


def test_every_output_folder_is_checked_before_any_episode(tmp_path, capsys, monkeypatch):
    import agents.evaluation.harness as harness

    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert cli_main(_cli(tmp_path / "o1", "--csv", str(blocker / "x.csv"))) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "a-file is a file, not a folder" in err[0], err
    assert not (tmp_path / "o1" / JOURNAL_NAME).exists(), "episodes were flown before the outputs were checked"
    with pytest.raises(OutputError, match="--csv's folder .*a-file: a file of that name is in the way"):
        _evaluate(tmp_path / "o1", _specs({}), csv_path=blocker / "x.csv")
    assert not (tmp_path / "o1" / JOURNAL_NAME).exists(), "episodes were flown before the outputs were checked"

    def read_only(*args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied")

    monkeypatch.setattr(harness.tempfile, "mkstemp", read_only)
    assert cli_main(_cli(tmp_path / "o2")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot be written in: Permission denied" in err[0], err
    assert not (tmp_path / "o2" / JOURNAL_NAME).exists()


def test_a_csv_into_a_missing_folder_is_made_before_any_episode(tmp_path, capsys, monkeypatch):
    """--csv into folders that do not exist yet: they are made (and written to) before the first
    episode, so the CSV is written at the end rather than lost after every episode was flown."""
    import agents.evaluation.harness as harness

    target = tmp_path / "not" / "yet" / "x.csv"
    seen = []
    real = harness.rollout

    def rollout(*args, **kwargs):  # the folder must be there when the first episode starts
        seen.append(target.parent.is_dir())
        return real(*args, **kwargs)

    monkeypatch.setattr(harness, "rollout", rollout)
    assert cli_main(_cli(tmp_path / "o", "--csv", str(target))) == 0
    assert seen and all(seen), "episodes were flown before the CSV's folder was made"
    assert target.read_text().startswith("policy,seed,")


def test_a_full_disk_while_a_plot_is_written_is_one_line_and_leaves_no_broken_png(tmp_path, capsys, monkeypatch):
    """The disk fills while a figure's PNG is flushed (its temporary file's fsync fails): exit 2
    with one line naming the cause and --resume, no PNG half written nor a temporary file left,
    every episode in the journal; --resume then writes the report."""
    import agents.common as common

    real = common.os.fsync

    def full(fd):
        name = os.readlink(f"/proc/self/fd/{fd}")
        if ".png." in name and name.endswith(".tmp"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(fd)

    monkeypatch.setattr(common.os, "fsync", full)
    out = tmp_path / "out"
    argv = [a for a in _cli(out) if a != "--no-plot"]
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "No space left on device" in err[0] and "--resume" in err[0], err
    left = sorted(p.name for p in out.iterdir())
    assert not [n for n in left if n.endswith((".png", ".tmp"))], left
    assert len(read_journal(out / JOURNAL_NAME)[1]) == 4, "an episode flown is lost"
    monkeypatch.setattr(common.os, "fsync", real)
    assert cli_main([*argv, "--resume"]) == 0
    assert (out / "evaluation_time.png").stat().st_size > 0


def test_each_policys_wall_time_per_decision_is_in_the_json_and_the_table(tmp_path, capsys):
    """A policy that sleeps 20 ms a decision takes at least that per decision (time.sleep's floor);
    the fixed schedule, which looks anything up, far less."""
    def slow(env):
        return Counting(make_policy("fixed", env), sleep_s=0.02)

    evaluate(ENV, "day-cruise", ["fixed", ("slow", slow)], episodes=2, overrides=SHORT, progress=False,
             out_dir=tmp_path, make_plots=False)
    data = json.loads((tmp_path / "evaluation.json").read_text())
    slow_s, fixed_s = (data["policies"][n]["mean_decision_time_s"] for n in ("slow", "fixed"))
    assert slow_s >= 0.02 and 0 < fixed_s < slow_s
    out = capsys.readouterr().out
    assert "mean wall time per decision (policy.predict)" in out and "s/decision" in out


# --- training ------------------------------------------------------------------------------------

def _a2c_config(tmp_path) -> str:
    path = tmp_path / "a2c.yaml"
    path.write_text(yaml.safe_dump({"default": {"n_steps": 8, "normalize": True,
                                                "policy_kwargs": {"net_arch": [8, 8]}}}))
    return str(path)


def test_a_checkpoint_cut_short_while_written_leaves_no_file(tmp_path, monkeypatch):
    """SIGINT while a checkpoint is written (here: as it is flushed to disk) leaves no checkpoint,
    never a 0-byte or half one, and no temporary file."""
    import agents.common as common
    from agents.sb3.train import train

    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(common.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        train(algo="a2c", env_id=ENV, scenario="day-cruise", timesteps=64, seed=1, n_envs=2, out_dir=tmp_path,
              config_path=_a2c_config(tmp_path), overrides=SHORT, eval_freq=10_000, checkpoint_freq=16, progress=False,
              vec="dummy")
    (run,) = [p for p in tmp_path.iterdir() if p.is_dir() and p.name.startswith("a2c_")]
    left = sorted(p.name for p in (run / "checkpoints").iterdir()) if (run / "checkpoints").exists() else []
    assert left == [], f"a checkpoint cut short left {left}"


def test_sigint_saves_the_model_so_far_exits_130_and_the_run_resumes(tmp_path):
    from agents.sb3 import read_metadata

    out = tmp_path / "runs"
    cmd = [sys.executable, "-m", "hale_env", "train", "--algo", "a2c", "--env", "StarNav-v0", "--scenario",
           "day-cruise", "--timesteps", "4000", "--n-envs", "2", "--vec", "dummy", "--override", "episode_s=120",
           "--config", _a2c_config(tmp_path), "--eval-freq", "200", "--eval-episodes", "1", "--checkpoint-freq",
           "500", "--out", str(out), "--no-progress"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    run = out / "a2c_StarNav-v0_day-cruise_seed0"
    deadline = time.time() + 300
    while not list((run / "checkpoints").glob("ckpt_*_steps.zip")) and time.time() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, (stdout, stderr)
    lines = stderr.strip().splitlines()
    assert "Traceback" not in stderr and len(lines) == 1, stderr
    assert "interrupted at" in lines[0] and f"hale-env train --resume {run}" in lines[0]
    saved = max((run / "checkpoints").glob("ckpt_*_steps.zip"), key=lambda p: int(p.name.split("_")[1]))
    meta = read_metadata(saved)
    assert meta["kind"] == "interrupted" and 0 < meta["timesteps"] < 4000 and meta["vecnormalize"] is not None
    assert not (run / "final_model.zip").exists()
    resumed = subprocess.run([sys.executable, "-m", "hale_env", "train", "--resume", str(run), "--no-progress"],
                             capture_output=True, text=True, env=env, timeout=600)
    assert resumed.returncode == 0, resumed.stderr
    final = read_metadata(run / "final_model.zip")
    assert final["timesteps"] >= 4000 and final["resumed"][0]["timesteps"] == meta["timesteps"]
    assert final["command"] == meta["command"], "a resumed run records the run's own command line"
    with np.load(run / "eval" / "evaluations.npz", allow_pickle=False) as record:
        t = record["timesteps"]
    assert t.min() <= meta["timesteps"] < t.max() and np.all(np.diff(t) > 0), \
        "the evaluations before the cut are kept, those after appended"
