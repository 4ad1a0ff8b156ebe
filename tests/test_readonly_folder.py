"""An output folder made read-only while ``hale-env evaluate`` runs, for real: the kernel refuses
the report's files, not a stand-in for ``open``.

tests/test_outputs.py stands a refusing writer in for the report's; this test makes the folder
itself read-only (``chmod 0555``) once the run's journal holds an episode. The journal, opened
before, stays appendable, so every episode is still kept; the report's files (each written to a
temporary file beside it, then renamed) cannot be made. The run must end with exit status 2 and
one line naming the folder and the journal that keeps the episodes, and ``--resume``, once the
folder is writable again, must give the report of the uncut run.

Root ignores file modes, so under root the evaluation runs as the unprivileged user nobody
(65534) through ``setpriv``, in a folder that user owns. Where the interpreter cannot be reached
by that user (a Python installed under a home folder of mode 0700, as pyenv's under /root), the
user is given CAP_DAC_READ_SEARCH alone: it may read files and search folders whatever their
modes, and nothing else; writing still obeys them, which is what the test is about (the probe
checks that the user holds neither CAP_DAC_OVERRIDE nor CAP_FOWNER). Run by another user, the
evaluation runs as that user.

The run is caught mid-way without a clock: when the journal holds its first episode the process
is stopped (SIGSTOP), the journal read again while it is stopped, the folder made read-only and
the process continued. The report is written only after the last episode is in the journal, so a
journal that is not yet whole proves the report had not been started when the folder became
read-only; a run that had already journaled all its episodes is a failure saying so.

numba's cache for the unprivileged user is a folder of its own (NUMBA_CACHE_DIR; the package's
``__pycache__`` folders are not writable by it, and numba reads a cache only from a folder it can
write to), seeded with a copy of this process's cache files so that the kernels are not
compiled again (the uncut run, flown first, leaves the kernels cached for that user, so the cut
run's stderr holds no first-run notice).
"""

from __future__ import annotations

import errno
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from agents.evaluation.journal import JOURNAL_NAME, read_journal

ROOT = Path(__file__).resolve().parents[1]
NOBODY = 65534
POLICIES, EPISODES, SEED = ("fixed", "greedy"), 5, 3
EVERY_EPISODE = [(p, s) for p in POLICIES for s in range(SEED, SEED + EPISODES)]
REPORT = ("evaluation.json", "evaluation.csv", "evaluation_time.png", "evaluation_box.png", "evaluation_profile.png")
CAP_DAC_OVERRIDE, CAP_FOWNER = 1, 3  # linux/capability.h

PROBE = """
import os, sys
from pathlib import Path
import hale_env, agents.evaluation
caps = int(open("/proc/self/status").read().split("CapEff:")[1].split()[0], 16)
probe = Path(sys.argv[1]) / "probe"
probe.write_text("x")
probe.unlink()
print(os.geteuid(), caps, hale_env.__file__)
"""

def _evaluate_argv(out: Path, *extra: str) -> list[str]:
    """``hale-env evaluate`` (``python -m hale_env``, the console script's own entry, with the
    interpreter running this test) of a short run into ``out``, plots included."""
    return [sys.executable, "-m", "hale_env", "evaluate", "--env", "StarNav-v0", "--scenario", "day-cruise",
            "--policies", ",".join(POLICIES), "--episodes", str(EPISODES), "--seed", str(SEED),
            "--override", "episode_s=120", "--out", str(out), "--no-progress", *extra]


def _chown_tree(top: Path, uid: int, gid: int) -> None:
    os.chown(top, uid, gid)
    for folder, dirs, files in os.walk(top):
        for name in dirs + files:
            os.chown(os.path.join(folder, name), uid, gid)


def _seed_numba_cache(dest: Path) -> None:
    """Copy the package's numba cache files (this process's: in-tree ``__pycache__`` folders, or
    under its NUMBA_CACHE_DIR) into ``dest`` laid out as numba lays out a NUMBA_CACHE_DIR (its own
    function names each source folder's place)."""
    from numba.core import config as numba_config
    from numba.core.caching import UserProvidedCacheLocator

    for package in ("hale_env", "agents"):
        for source_dir in sorted({p.parent for p in (ROOT / package).rglob("*.py")}):
            where = UserProvidedCacheLocator.get_suitable_cache_subpath(str(source_dir / "x.py"))
            src = Path(numba_config.CACHE_DIR) / where if numba_config.CACHE_DIR else source_dir / "__pycache__"
            files = sorted(src.glob("*.nb[ic]")) if src.is_dir() else []
            if files:
                (dest / where).mkdir(parents=True, exist_ok=True)
                for f in files:
                    shutil.copy2(f, dest / where / f.name)


def _as_unprivileged_user(work: Path, env: dict) -> tuple[list[str], str]:
    """(the argv prefix that runs a command as the unprivileged user, who it is), checked by a
    probe: the user imports this repository's package, writes in ``work`` and holds neither
    CAP_DAC_OVERRIDE nor CAP_FOWNER. A missing setpriv or a user who cannot run the package is a
    failure saying what is missing."""
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        if setpriv is None:
            pytest.fail("the test runs as root, which ignores file modes: it needs setpriv (util-linux) to run "
                        f"hale-env as the unprivileged user nobody ({NOBODY}), and there is no setpriv on PATH")
        plain = [setpriv, f"--reuid={NOBODY}", f"--regid={NOBODY}", "--clear-groups"]
        candidates = [(plain, f"nobody ({NOBODY})"),
                      ([*plain, "--inh-caps=+dac_read_search", "--ambient-caps=+dac_read_search"],
                       f"nobody ({NOBODY}) with CAP_DAC_READ_SEARCH")]
    else:
        candidates = [([], f"uid {os.getuid()}")]
    failures = []
    for prefix, who in candidates:
        probe = subprocess.run([*prefix, sys.executable, "-c", PROBE, str(work)], capture_output=True, text=True,
                               env=env, cwd=work, timeout=300)
        if probe.returncode == 0:
            uid, caps, package = probe.stdout.split()
            assert int(uid) != 0, f"the probe ran as root: {probe.stdout}"
            assert not int(caps) & (1 << CAP_DAC_OVERRIDE | 1 << CAP_FOWNER), \
                f"{who} may write whatever the modes say (CapEff {int(caps):#x}): the folder would not be read-only"
            assert Path(package).resolve() == (ROOT / "hale_env" / "__init__.py").resolve(), \
                f"{who} imports hale_env from {package}, not from {ROOT}"
            return prefix, who
        failures.append(f"{who}: exit {probe.returncode}: {probe.stderr.strip()[-400:]}")
    pytest.fail(f"no unprivileged user can run hale-env here ({sys.executable} importing the package from {ROOT} "
                "and writing in a folder of its own): " + " | ".join(failures))


def _stopped(pid: int) -> bool:
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] in ("T", "t")


def _records(journal: Path) -> list[tuple[str, int]]:
    _, kept, _ = read_journal(journal)
    return [(r.policy, r.seed) for r in kept]


@pytest.fixture
def work():
    """A new folder for the unprivileged user, in the system's temporary folder: pytest's own
    (mode 0700, root's under root) cannot be searched by that user, and the CLI's check of --out
    (os.access) counts no capability. Removed afterwards, made writable first."""
    folder = Path(tempfile.mkdtemp(prefix="hale-env-readonly-"))
    yield folder
    for p in (folder, *folder.rglob("*")):
        if p.is_dir() and not p.is_symlink():
            p.chmod(0o755)
    shutil.rmtree(folder)


def test_a_folder_made_read_only_mid_run_is_one_line_and_exit_2_and_resume_gives_the_report(work):
    (work / "home" / "matplotlib").mkdir(parents=True)
    cache = work / "numba-cache"
    cache.mkdir()
    _seed_numba_cache(cache)
    uid, gid = (NOBODY, NOBODY) if os.geteuid() == 0 else (os.getuid(), os.getgid())
    if os.geteuid() == 0:
        _chown_tree(work, uid, gid)
    env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_CACHE_DIR", "PYTEST_"))}
    env.update(PYTHONPATH=str(ROOT), NUMBA_CACHE_DIR=str(cache), HOME=str(work / "home"),
               MPLCONFIGDIR=str(work / "home" / "matplotlib"))
    prefix, who = _as_unprivileged_user(work, env)
    # the uncut run, the report the resumed run must give (and numba's cache warm for the user)
    uncut = work / "uncut"
    done = subprocess.run([*prefix, *_evaluate_argv(uncut)], capture_output=True, text=True, env=env, cwd=work,
                          timeout=900)
    assert done.returncode == 0, f"the uncut run as {who}: {done.stderr[-2000:]}"
    assert all((uncut / name).is_file() for name in REPORT), sorted(p.name for p in uncut.iterdir())

    out = work / "out"
    journal = out / JOURNAL_NAME
    proc = subprocess.Popen([*prefix, *_evaluate_argv(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, cwd=work)
    try:
        deadline = time.monotonic() + 300
        while not (journal.is_file() and _records(journal)):
            if proc.poll() is not None:
                pytest.fail(f"the run ended (exit {proc.returncode}) before its journal held an episode: "
                            f"{proc.communicate()[1][-2000:]}")
            assert time.monotonic() < deadline, "no episode in the journal after 300 s"
            time.sleep(0.005)
        os.kill(proc.pid, signal.SIGSTOP)
        while not _stopped(proc.pid):
            time.sleep(0.001)
        before = _records(journal)
        assert len(before) < len(EVERY_EPISODE), (
            f"the run had journaled all its {len(before)} episodes when it was stopped: its report may have been "
            "started before the folder became read-only; the run is too quick to catch mid-way")
        assert not any((out / name).exists() for name in REPORT)
        out.chmod(0o555)
        os.kill(proc.pid, signal.SIGCONT)
        stdout, stderr = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.kill()
            proc.wait()
        if out.exists():
            out.chmod(0o755)

    assert proc.returncode == 2, f"exit {proc.returncode}; stderr: {stderr[-2000:]}"
    assert "Traceback" not in stderr, stderr[-3000:]
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr[-3000:]
    line = lines[0]
    assert line.startswith(f"hale-env evaluate: cannot write the report ({out}"), line
    assert os.strerror(errno.EACCES) in line, line
    assert f"every episode is kept in {journal}" in line and "--resume" in line, line
    assert _records(journal) == EVERY_EPISODE, "the journal lost episodes"
    assert sorted(p.name for p in out.iterdir()) == [JOURNAL_NAME], "a report file or a temporary file was left"

    resumed = subprocess.run([*prefix, *_evaluate_argv(out, "--resume")], capture_output=True, text=True, env=env,
                             cwd=work, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert all((out / name).is_file() for name in REPORT), sorted(p.name for p in out.iterdir())
    assert (out / "evaluation.csv").read_bytes() == (uncut / "evaluation.csv").read_bytes()
