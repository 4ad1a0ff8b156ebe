"""The documentation site (docs/): it builds with warnings as errors (a broken link, a stale
reference or bad markup fails), every registered id has its page with its spaces and its Version
History, the scenario pages list every key of the config models, and every code example of the
docs is a file of docs/examples/ that runs."""

import os
import re
import subprocess
import sys
import typing
from pathlib import Path

import gymnasium
import pytest
from pydantic import BaseModel

import hale_env  # noqa: F401  (registers the ids)
from hale_env.scenario import ScenarioConfig

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
EXAMPLES = sorted((DOCS / "examples").glob("*.py"))
HALE_IDS = sorted(i for i in gymnasium.registry if i.startswith("hale_env/"))
SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State", "Episode End",
            "Arguments", "Version History")


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built as the README says, with warnings as errors, into a temporary folder."""
    out = tmp_path_factory.mktemp("site")
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", "-q", str(DOCS),
                          str(out / "html"), "-d", str(out / "doctrees")], cwd=ROOT, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, (run.stdout[-3000:], run.stderr[-5000:])
    assert "WARNING" not in run.stderr and "ERROR" not in run.stderr, run.stderr[-5000:]
    return out / "html"


def _text(html: str) -> str:
    """The page's text, without its tags and with its entities read (what a reader sees)."""
    import html as html_lib

    return " ".join(html_lib.unescape(re.sub(r"<[^>]+>", " ", html)).split())


def test_every_page_of_the_source_is_built_and_reachable(site):
    sources = {p.relative_to(DOCS).with_suffix("") for p in DOCS.rglob("*.md")
               if "_build" not in p.parts and "examples" not in p.parts}
    for src in sources:
        assert (site / src).with_suffix(".html").is_file(), src
    index = (site / "index.html").read_text()
    for page in ("getting-started", "environments", "scenarios", "results/index", "architecture", "api/index"):
        assert f'href="{page}.html' in index, page


@pytest.mark.parametrize("env_id", HALE_IDS)
def test_every_registered_id_has_a_page_with_its_spaces_and_version_history(site, env_id):
    page = site / "envs" / f"{env_id.removeprefix('hale_env/')}.html"
    assert page.is_file(), f"no page for {env_id}"
    text = _text(page.read_text())
    for title in SECTIONS:
        assert title in text, (env_id, title)
    # the spaces as the environment has them on a scenario it flies (made here, not read from the page's source)
    env = None
    for scenario in ("day-cruise", "day-track", "paper-night"):
        try:
            env = gymnasium.make(env_id, scenario=scenario, disable_env_checker=True)
            break
        except Exception:
            continue
    assert env is not None, f"{env_id} is made on none of day-cruise, day-track, paper-night"
    action = " ".join(repr(env.action_space).split())
    box = env.observation_space
    assert action in text, (env_id, action)
    assert f"Box({box.dtype}, {box.shape})" in text, env_id
    env.close()


def _leaf_keys(model, prefix=""):
    """Every leaf key of a config model, nested models dotted, a tuple of models' items as [k]."""
    keys = []
    for name, field in model.model_fields.items():
        ann = field.annotation
        args = [a for a in typing.get_args(ann) if isinstance(a, type)]
        sub = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else next(
            (a for a in args if issubclass(a, BaseModel)), None)
        if sub is None:
            keys.append(prefix + name)
        else:
            many = typing.get_origin(ann) in (tuple, list)
            keys += _leaf_keys(sub, f"{prefix}{name}[k]." if many else f"{prefix}{name}.")
    return keys


def test_the_scenario_page_lists_every_key_with_its_range(site):
    text = _text((site / "scenarios.html").read_text())
    keys = _leaf_keys(ScenarioConfig)
    assert len(keys) > 100
    for key in keys:
        assert key in text, key
    # a range and a unit read from the model: episode_s in seconds, > 0 and at most 7 days
    row = re.search(r"episode_s float s > 0, ≤ 604800 14400\.0", text)
    assert row, "episode_s's row (type, unit, range, default)"


def test_the_normalised_scores_page_holds_every_pair(site):
    from agents.evaluation.normalised import load_references

    text = _text((site / "evaluation.html").read_text())
    for (env_id, scenario), ref in load_references().items():
        assert f"{env_id} {scenario} {ref.zero_m:.1f} fixed {ref.hundred_m:.1f} {ref.hundred_policy}" in text, env_id


def test_every_figure_of_the_old_readme_is_on_a_page(site):
    figures = sorted(p.name for p in (DOCS / "figures").glob("*.png"))
    built = {p.name for p in (site / "_images").glob("*.png")}
    assert set(figures) <= built, set(figures) - built


def test_the_docs_hold_no_code_block_that_is_not_a_running_example():
    """A Python example is a file of docs/examples/ included into its page (run below), never a
    block of its own that could drift from the code."""
    for page in DOCS.rglob("*.md"):
        if "_build" in page.parts:
            continue
        assert "```python" not in page.read_text(), page
    included = set()
    for page in DOCS.rglob("*.md"):
        included |= set(re.findall(r"```\{literalinclude\} (examples/\S+\.py)", page.read_text()))
        included |= set(re.findall(r"```\{literalinclude\} \.\./(examples/\S+\.py)", page.read_text()))
    assert {f"examples/{p.name}" for p in EXAMPLES} <= included, "an example no page shows"
    assert included <= {f"examples/{p.name}" for p in EXAMPLES}, "a page includes an example that does not exist"


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_every_example_runs(example, tmp_path):
    """Each example runs to completion from a folder of its own (what it writes stays there) and
    prints what it shows."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
               NUMBA_NUM_THREADS="1")
    run = subprocess.run([sys.executable, str(example)], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert run.stdout.strip(), "an example prints what it shows"
    if example.name == "own_policy.py":  # the evaluation's report, in the folder it ran from
        assert (tmp_path / "results" / "evaluation.json").is_file() and "away: mean position error" in run.stdout


class _Probe(gymnasium.Env):
    """A probe of the page generator.

    Description
    -----------
    Flies nothing.

    Observation Space
    -----------------
    One number.
    """

    def __init__(self, scenario="paper-night", **kwargs):
        if scenario != "paper-night":
            raise ValueError(f"the probe flies paper-night only, not {scenario}")
        self.action_space = gymnasium.spaces.Discrete(2)
        self.observation_space = gymnasium.spaces.Box(-1.0, 1.0, (1,))


def test_an_id_registered_later_gets_its_page_and_a_missing_section_is_said():
    """A new id under hale_env/ gets a page with no edit of the generator; the Gymnasium sections
    its docstring lacks are named on the page and listed, the page is valid reStructuredText, and
    a space without a table in the docstring gets the generated one."""
    sys.path.insert(0, str(DOCS / "_ext"))
    import hale_docs

    env_id = "hale_env/DocProbe-v0"
    gymnasium.register(id=env_id, entry_point=f"{__name__}:_Probe")
    try:
        assert env_id in hale_docs.registered_ids()
        page, missing = hale_docs.env_page(env_id)
    finally:
        del gymnasium.registry[env_id]
    assert missing == ["Action Space", "Rewards", "Starting State", "Episode End", "Arguments", "Version History"]
    for title in missing:
        assert f'The class docstring has no "{title}" section.' in page
    assert "Flies nothing." in page and "``Discrete(2)``" in page and "``Box(float32, (1,))``" in page
    assert "The space, element by element:" in page  # the docstring's Observation Space has no table
    assert "not made: the probe flies paper-night only, not day-cruise" in page
    assert hale_docs.rst_problems(page.splitlines()) == []


def test_every_module_of_the_packages_is_on_an_api_page():
    documented = set()
    for page in (DOCS / "api").glob("*.md"):
        documented |= set(re.findall(r"^\.\. automodule:: (\S+)", page.read_text(), flags=re.M))
    modules = set()
    for package in ("hale_env", "agents"):
        for path in (ROOT / package).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            if rel.name == "__main__":
                continue
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            modules.add(".".join(parts))
    # a package's page documents what its __init__ hands on; its private and command-line modules aside
    covered = {m for m in modules if any(m == d or m.startswith(d + ".") for d in documented)}
    # a package whose every module is documented needs no page of its own
    covered |= {m for m in modules if (subs := {s for s in modules if s.startswith(m + ".")}) and subs <= covered}
    undocumented = sorted(m for m in modules - covered if m not in ("hale_env", "agents", "hale_env.cli"))
    assert not undocumented, undocumented
