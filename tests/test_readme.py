"""The README's example of making and stepping an environment runs, for every id it names; the
README is one screen's depth (at most 300 lines), its links into the documentation resolve, and
every figure of its "Where it stands" is a measured row of the id's results page.

(Gymnasium's ``MultiDiscrete.sample`` takes a tuple of masks, one per component, not the flat
mask ``action_masks()`` gives; the example samples through ``sample_allowed``, which takes the flat
mask for every id, so that it works on the joint id too.)"""

import re
import subprocess
import sys
from pathlib import Path

from hale_env.envs import ENV_IDS

ROOT = Path(__file__).resolve().parents[1]


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_readme_example_makes_and_steps_every_id():
    first = python_blocks((ROOT / "README.md").read_text())[0]
    assert all(env_id in first for env_id in ENV_IDS), "the example should step every registered id"
    out = subprocess.run([sys.executable, "-c", first], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.splitlines()
    assert [line.split()[0] for line in lines] == list(ENV_IDS), out.stdout
    for line in lines:
        error_m, cost = map(float, line.split()[1:3])
        assert error_m > 0.0 and cost >= 0.0, line


def test_a_first_run_says_the_kernels_are_compiling(tmp_path):
    """With numba's cache empty (a fresh install: here an empty NUMBA_CACHE_DIR), the CLI says that
    it compiles before the long wait, instead of a bar at 0 % for minutes."""
    import os

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"), NUMBA_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-m", "hale_env", "reproduce", "fig10", "--no-plot", "--out",
                          str(tmp_path / "out")], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "compiling numba's kernels" in out.stderr, out.stderr[-2000:]


README_MAX_LINES = 300
RESULTS_PAGE = {"StarNav-v0": "starnav.md", "StarNavManoeuvre-v0": "manoeuvre.md", "StarNavJoint-v0": "joint.md"}


def test_the_readme_is_one_screens_depth_and_its_links_into_the_docs_resolve():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= README_MAX_LINES
    links = re.findall(r"\]\((docs/[^)#\s]+)(?:#[^)]*)?\)", text)
    assert len(links) >= 15, links
    for link in links:
        assert (ROOT / link).exists(), link


def _table_rows(text: str, header_start: str) -> list[list[str]]:
    lines = text.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[k + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def test_the_pointing_tasks_row_is_measured_rows_of_its_results_page():
    """Each figure of the README's row of StarTrack-v0 (error (return)) is one row of its results
    page: the same mean position error and return."""
    rows = _table_rows((ROOT / "README.md").read_text(), "| pointing task | fixed schedule")
    assert [r[0].strip("`") for r in rows] == ["StarTrack-v0"]
    page = (ROOT / "docs" / "results" / "startrack.md").read_text()
    measured = [[c.strip() for c in line.strip("|").split("|")] for line in page.splitlines()
                if line.startswith("| ") and not line.startswith("| policy") and not line.startswith("| pair")]
    cells = [part for cell in rows[0][1:] for part in cell.split(", ")]
    assert len(cells) == 6
    for cell in cells:
        error, ret = re.fullmatch(r"(?:[\w-]+ )*(\d+\.\d) \((-\d+\.\d)\)", cell).groups()
        assert any(r[1].startswith(f"{error} [") and float(r[4].split()[0]) == float(ret) for r in measured), cell


def test_every_figure_where_it_stands_is_a_measured_row_of_the_results_pages():
    """Each cell of the README's "Where it stands" (error (return) / route cost) is one row of the
    id's table on its results page: the same mean position error, return and route cost."""
    rows = _table_rows((ROOT / "README.md").read_text(), "| id | fixed schedule | best heuristic")
    assert [r[0].strip("`") for r in rows] == list(RESULTS_PAGE)
    for row in rows:
        name = row[0].strip("`")
        page = ROOT / "docs" / "results" / RESULTS_PAGE[name]
        measured = [[c.strip() for c in line.strip("|").split("|")] for line in page.read_text().splitlines()
                    if line.startswith("| ") and not line.startswith("| policy")]
        for cell in row[1:]:
            m = re.fullmatch(r"(?:[\w-]+ )?(\d+\.\d) \((-\d+\.\d)\)(?: / (\d+\.\d\d))?", cell)
            assert m, cell
            error, ret, route = m.groups()
            hits = [r for r in measured if r[1].startswith(f"{error} [") and r[3].startswith(f"{ret} [")
                    and (route is None or r[4] == route)]
            assert hits, (name, cell, page.name)
