"""The generated parts of the hale-env documentation, made from the code at build time.

* One page per registered environment id (``gymnasium.registry``, every id under ``hale_env/``),
  written into ``docs/envs/`` when the build starts: a summary of the spaces, made by making the
  environment on every scenario, then the class docstring in Gymnasium's sections (Description,
  Action Space, Observation Space, Rewards, Starting State, Episode End, Arguments, Version
  History). An id registered later gets its page with no edit here; a section its docstring lacks
  is said so on its page (and listed by :func:`missing_sections`), and the page still builds.
* ``{hale-config-table} MODULE.CLASS``: every key of a pydantic config model (nested models
  dotted), its type, unit, range and default, read from the model's fields.
* ``{hale-normalised-scores}``: the reference pairs of ``configs/normalised_scores.yaml``, read
  by :mod:`agents.evaluation.normalised`.
* In the API pages, a docstring's own section titles (Gymnasium's "Action Space" and the like,
  which docutils does not allow inside a directive) become rubrics.
"""

from __future__ import annotations

import importlib
import inspect
import re
import typing
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive, directives, roles
from sphinx.util import logging

logger = logging.getLogger(__name__)
# docutils' own lookups, before Sphinx patches them while it reads (rst_problems parses with them)
_DOCUTILS_LOOKUPS = (directives.directive, roles.role)

NAMESPACE = "hale_env/"
GYMNASIUM_SECTIONS = ("Description", "Action Space", "Observation Space", "Rewards", "Starting State",
                      "Episode End", "Arguments", "Version History")
ENV_PAGE_DIR = "envs"  # under docs/, generated (git-ignored)
_TITLE_UNDERLINE = re.compile(r"^(-{3,}|={3,}|~{3,})$")


# --- the environment pages ------------------------------------------------------------------

def registered_ids() -> list[str]:
    import gymnasium

    import hale_env  # noqa: F401  (registers the ids)

    return sorted(env_id for env_id in gymnasium.registry if env_id.startswith(NAMESPACE))


def docstring_sections(text: str) -> tuple[str, dict[str, str]]:
    """(the summary before the first section, {section title: its body}) of a numpydoc-style
    docstring, whose section titles are underlined with dashes."""
    lines = inspect.cleandoc(text).splitlines()
    head: list[str] = []
    sections: dict[str, list[str]] = {}
    current = head
    k = 0
    while k < len(lines):
        line = lines[k]
        nxt = lines[k + 1] if k + 1 < len(lines) else ""
        if line.strip() and _TITLE_UNDERLINE.match(nxt.strip()) and len(nxt.strip()) >= len(line.strip()):
            current = sections.setdefault(line.strip(), [])
            k += 2
            continue
        current.append(line)
        k += 1
    return "\n".join(head).strip(), {title: "\n".join(body).strip() for title, body in sections.items()}


def sectioned_docstring(cls: type) -> tuple[type, str, dict[str, str]]:
    """The first class of ``cls``'s MRO whose docstring has sections, its summary and sections
    (an id's class may be a thin subclass that refers to its base for them)."""
    own_summary = docstring_sections(cls.__doc__ or "")[0]
    for klass in cls.__mro__:
        summary, sections = docstring_sections(klass.__doc__ or "")
        if sections:
            return klass, own_summary or summary, sections
    return cls, own_summary, {}


def _entry_point_class(spec) -> type:
    module, _, name = spec.entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


def _scenarios() -> list[str]:
    from hale_env.scenario import SCENARIO_DIR

    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def _space_text(space) -> str:
    """A space in one short line: a Box as its dtype and shape (its bounds are the table's), others as Gymnasium writes them."""
    from gymnasium import spaces

    if isinstance(space, spaces.Box):
        return f"Box({space.dtype}, {space.shape})"
    if isinstance(space, spaces.Dict):
        return "Dict(" + ", ".join(f"{k!r}: {_space_text(s)}" for k, s in space.spaces.items()) + ")"
    return " ".join(repr(space).split())


def _has_table(body: str) -> bool:
    return any(re.match(r"^\s*(=+\s+)+=+\s*$", line) or line.strip().startswith("+--") for line in body.splitlines())


def _space_table(space) -> list[str]:
    """An RST list-table of an observation space: per element of a Box its bounds, per key of a Dict its space."""
    import numpy as np
    from gymnasium import spaces

    rows: list[tuple[str, str, str]] = []
    if isinstance(space, spaces.Box) and space.low.size <= 500:
        low, high = space.low.ravel(), space.high.ravel()
        rows = [(str(k), f"{low[k]:.6g}", f"{high[k]:.6g}") for k in range(low.size)]
        head = ("element", "low", "high")
    elif isinstance(space, spaces.Dict):
        rows = [(name, _space_text(sub), "") for name, sub in space.spaces.items()]
        head = ("key", "space", "")
    else:
        rows = [("", _space_text(space), str(np.prod(space.shape) if space.shape else ""))]
        head = ("", "space", "elements")
    out = [".. list-table::", "   :header-rows: 1", "", f"   * - {head[0]}", f"     - {head[1]}", f"     - {head[2]}"]
    for a, b, c in rows:
        out += [f"   * - {a}", f"     - ``{b}``" if b else "     -", f"     - {c}"]
    return out


_RULE = re.compile(r"^(\s*)(=+)((\s+=+)+)\s*$")


def _split_row(line: str, starts: list[int]) -> list[str]:
    """A simple table's row in its columns: by the rule's column starts where the text keeps them,
    else by runs of two or more spaces (a row written past its column's margin)."""
    cells = re.split(r"\s{2,}", line.strip(), maxsplit=len(starts) - 1)
    return cells + [""] * (len(starts) - len(cells))


def simple_tables_as_list_tables(body: str) -> str:
    """Every reStructuredText simple table (``====  ====`` rules) of a docstring's section as a
    list-table with the same rows: the same table, and one that builds when a row's text runs past
    its column's margin (docutils' simple tables refuse it). A line whose first columns are blank
    continues the last cell of the row above."""
    lines = body.splitlines()
    out: list[str] = []
    k = 0
    while k < len(lines):
        m = _RULE.match(lines[k])
        if not m:
            out.append(lines[k])
            k += 1
            continue
        indent = m.group(1)
        starts = [mm.start() for mm in re.finditer(r"=+", lines[k])]
        rules = [k]
        j = k + 1
        while j < len(lines) and len(rules) < 3:
            if _RULE.match(lines[j]):
                rules.append(j)
            elif not lines[j].strip():
                break
            j += 1
        if len(rules) < 2:
            out.append(lines[k])
            k += 1
            continue
        header = lines[rules[0] + 1:rules[1]] if len(rules) == 3 else []
        body_rows = lines[rules[-2] + 1:rules[-1]] if len(rules) == 3 else lines[rules[0] + 1:rules[1]]
        rows: list[list[str]] = []
        for line in body_rows:
            if rows and not line[:starts[-1]].strip():
                rows[-1][-1] = (rows[-1][-1] + " " + line.strip()).strip()
            else:
                rows.append(_split_row(line, starts))
        out += [f"{indent}.. list-table::"] + ([f"{indent}   :header-rows: 1"] if header else []) + [""]
        for row in ([_split_row(header[0], starts)] if header else []) + rows:
            for c, cell in enumerate(row):
                out.append(f"{indent}   {'* -' if c == 0 else '  -'} {cell}".rstrip())
        out.append("")
        k = rules[-1] + 1
    return "\n".join(out)


def section_text(env_id: str, title: str, body: str) -> str:
    """A docstring section as the page writes it: its simple tables as list-tables, its bars as
    text; shown as written (a literal block) if it is still no valid reStructuredText."""
    text = escape_bars(simple_tables_as_list_tables(body))
    problems = rst_problems(text.splitlines())
    if not problems:
        return text
    NOT_RST.append((f"{env_id}, {title}", problems[0]))
    return "::\n\n" + "\n".join("    " + line for line in body.splitlines())


def env_page(env_id: str) -> tuple[str, list[str]]:
    """The reStructuredText page of one id, and the Gymnasium sections its docstring lacks."""
    import gymnasium

    spec = gymnasium.registry[env_id]
    cls = _entry_point_class(spec)
    source, summary, sections = sectioned_docstring(cls)
    name = env_id.removeprefix(NAMESPACE)
    by_scenario, made = [], []
    for scenario in _scenarios():
        try:
            env = gymnasium.make(env_id, scenario=scenario, disable_env_checker=True)
        except Exception as exc:  # an id may not fly every scenario; its page says why, in the id's own words
            by_scenario.append((scenario, "not made: " + " ".join(str(exc).split()), ""))
            continue
        by_scenario.append((scenario, f"``{_space_text(env.action_space)}``", f"``{_space_text(env.observation_space)}``"))
        made.append((scenario, env))
    if not made:
        raise RuntimeError(f"{env_id} is made on none of the scenarios {', '.join(_scenarios())}")
    example, env = next(((s, e) for s, e in made if s == "day-cruise"), made[0])
    action_space, obs_space = env.action_space, env.observation_space
    for _, e in made:
        e.close()

    qual = f"{cls.__module__}.{cls.__qualname__}"
    lines = [name, "=" * len(name), ""]
    if summary:
        lines += [summary, ""]
    lines += [
        ".. list-table::", "   :stub-columns: 1", "",
        "   * - Make", f"     - ``gymnasium.make(\"{env_id}\", scenario=\"{example}\")``",
        "   * - Action Space", f"     - ``{_space_text(action_space)}`` (``{example}``)",
        "   * - Observation Space", f"     - ``{_space_text(obs_space)}``",
        "   * - Native vector environment",
        f"     - ``{spec.vector_entry_point}``" if spec.vector_entry_point else "     - none",
        "   * - Class", f"     - :class:`{qual}`",
        "",
    ]
    if source is not cls:
        lines += [f"The sections below are the docstring of :class:`{source.__module__}.{source.__qualname__}`, "
                  f"the base of ``{cls.__qualname__}``.", ""]
    lines += ["The spaces on each scenario of ``configs/scenarios`` (made at documentation build time):", "",
              ".. list-table::", "   :header-rows: 1", "", "   * - scenario", "     - action space",
              "     - observation space"]
    for scenario, act, obs in by_scenario:
        lines += [f"   * - ``{scenario}``", f"     - {act}", f"     - {obs}" if obs else "     -"]
    lines.append("")
    missing = [title for title in GYMNASIUM_SECTIONS if title not in sections]
    for title in GYMNASIUM_SECTIONS:
        lines += [title, "-" * len(title), ""]
        body = sections.get(title)
        if body is None:
            lines += [f".. note:: The class docstring has no \"{title}\" section.", ""]
        else:
            lines += [section_text(env_id, title, body), ""]
        if title == "Observation Space" and not (body and _has_table(body)):
            lines += ["The space, element by element:", ""] + _space_table(obs_space) + [""]
    extra = [title for title in sections if title not in GYMNASIUM_SECTIONS]
    for title in extra:
        lines += [title, "-" * len(title), "", section_text(env_id, title, sections[title]), ""]
    return "\n".join(lines).rstrip() + "\n", missing


def missing_sections() -> dict[str, list[str]]:
    """Per registered id, the Gymnasium sections its class docstring (or its base's) lacks."""
    return {env_id: env_page(env_id)[1] for env_id in registered_ids()}


def write_env_pages(app) -> None:
    out = Path(app.srcdir) / ENV_PAGE_DIR
    out.mkdir(exist_ok=True)
    wanted = set()
    for env_id in registered_ids():
        text, missing = env_page(env_id)
        path = out / f"{env_id.removeprefix(NAMESPACE)}.rst"
        wanted.add(path.name)
        if not path.exists() or path.read_text() != text:  # unchanged pages keep their time: no rebuild
            path.write_text(text)
        if missing:
            logger.info(f"hale_docs: {env_id}: its docstring has no section {', '.join(missing)}")
    for stale in out.glob("*.rst"):
        if stale.name not in wanted:
            stale.unlink()


# --- tables of the configuration ------------------------------------------------------------

# a key's unit from its name's suffix (the configs' convention: the unit is the name's tail)
UNIT_SUFFIXES = (
    ("_deg_per_h_per_sqrt_h", "deg/h/√h"), ("_deg_per_h_per_g", "deg/h/g"), ("_deg_per_sqrt_h", "deg/√h"),
    ("_deg_per_h", "deg/h"), ("_ug_per_sqrt_hz", "µg/√Hz"), ("_ug_per_sqrt_h", "µg/√h"), ("_dex_per_deg", "dex/deg"),
    ("_mag_per_deg4", "mag/deg⁴"), ("_mag_per_deg", "mag/deg"), ("_mag_per_dex", "mag/dex"),
    ("_mag_arcsec2", "mag/arcsec²"), ("_photons_m2_s", "photons/m²/s"), ("_deg_s2", "deg/s²"), ("_deg_s", "deg/s"),
    ("_e_s", "e⁻/s"), ("_mps", "m/s"), ("_arcsec", "arcsec"), ("_deg", "deg"), ("_km", "km"), ("_mm", "mm"),
    ("_um", "µm"), ("_nm", "nm"), ("_px", "px"), ("_hz", "Hz"), ("_ppm", "ppm"), ("_ug", "µg"), ("_m", "m"),
    ("_s", "s"), ("_e", "e⁻"), ("_jyear", "Julian year"), ("_utc", "UTC"),
)


def unit_of(path: str) -> str:
    """The unit a key's name states (``duration_s``: s), searched from its last part up (``lat_deg.low``: deg)."""
    for part in reversed(path.replace("[k]", "").split(".")):
        for suffix, unit in UNIT_SUFFIXES:
            if part.endswith(suffix) or part == suffix[1:]:
                return unit
    return ""


def _model_of(annotation):
    """The pydantic model an annotation holds (itself, optional, or the items of a tuple), and whether it is a list."""
    from pydantic import BaseModel

    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation, False
    args = [a for a in typing.get_args(annotation) if a is not type(None) and a is not Ellipsis]
    origin = typing.get_origin(annotation)
    for a in args:
        if isinstance(a, type) and issubclass(a, BaseModel):
            return a, origin in (tuple, list)
    return None, False


def _type_text(annotation) -> str:
    text = repr(annotation) if not isinstance(annotation, type) else annotation.__name__
    text = text.replace("typing.", "").replace("datetime.", "").replace("Optional[", "None | [")
    return re.sub(r"<class '([\w.]+)'>", r"\1", text)


def _range_text(field) -> str:
    bounds = []
    for m in field.metadata:
        for attr, sign in (("gt", ">"), ("ge", "≥"), ("lt", "<"), ("le", "≤"), ("min_length", "length ≥"),
                           ("max_length", "length ≤")):
            value = getattr(m, attr, None)
            if value is not None:
                bounds.append(f"{sign} {value:g}" if isinstance(value, float) else f"{sign} {value}")
    choices = typing.get_args(field.annotation) if typing.get_origin(field.annotation) is typing.Literal else ()
    if choices:
        bounds.append(" | ".join(repr(c) for c in choices))
    return ", ".join(bounds)


def _default_text(field) -> str:
    from pydantic import BaseModel
    from pydantic_core import PydanticUndefined

    if field.default is PydanticUndefined and field.default_factory is None:
        return "required"
    value = field.get_default(call_default_factory=True)
    if isinstance(value, BaseModel):
        return ""
    if isinstance(value, tuple) and value and isinstance(value[0], BaseModel):
        return f"{len(value)} item(s)"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def config_rows(model, prefix: str = "") -> list[tuple[str, str, str, str, str, str]]:
    """(key, type, unit, range, default, description) of every leaf key of a config model, nested
    models' keys dotted, a tuple of models' items as ``[k]``."""
    rows = []
    for name, field in model.model_fields.items():
        path = f"{prefix}{name}"
        sub, is_list = _model_of(field.annotation)
        if sub is not None:
            rows += config_rows(sub, f"{path}[k]." if is_list else f"{path}.")
            continue
        rows.append((path, _type_text(field.annotation), unit_of(path), _range_text(field), _default_text(field),
                     " ".join((field.description or "").split())))
    return rows


def _cell(text: str, literal: bool = False) -> nodes.entry:
    entry = nodes.entry()
    para = nodes.paragraph()
    para += nodes.literal(text, text) if literal and text else nodes.Text(text)
    entry += para
    return entry


def _table(headers: list[str], rows: list[list[str]], literal_columns: set[int]) -> nodes.table:
    table = nodes.table()
    group = nodes.tgroup(cols=len(headers))
    table += group
    for _ in headers:
        group += nodes.colspec(colwidth=1)
    head = nodes.thead()
    row = nodes.row()
    for h in headers:
        row += _cell(h)
    head += row
    group += head
    body = nodes.tbody()
    for values in rows:
        row = nodes.row()
        for k, v in enumerate(values):
            row += _cell(v, literal=k in literal_columns)
        body += row
    group += body
    return table


def _import(dotted: str):
    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


class ConfigTable(Directive):
    """``{hale-config-table} hale_env.scenario.ScenarioConfig``: the model's keys as a table."""

    required_arguments = 1

    def run(self):
        model = _import(self.arguments[0])
        rows = [list(r) for r in config_rows(model)]
        return [_table(["key", "type", "unit", "range", "default", "what"], rows, {0})]


class NormalisedScores(Directive):
    """``{hale-normalised-scores}``: the reference pairs of the normalised scores, per task."""

    def run(self):
        from agents.evaluation.normalised import load_references

        rows = []
        for (env_id, scenario), ref in sorted(load_references().items()):
            rows.append([env_id, scenario, f"{ref.zero_m:.1f}", ref.zero_policy, f"{ref.hundred_m:.1f}",
                         ref.hundred_policy, ref.source])
        return [_table(["id", "scenario", "0 (m)", "0: policy", "100 (m)", "100: policy", "where measured"], rows,
                       {0, 1})]


# --- the API pages --------------------------------------------------------------------------

def titles_to_rubrics(app, what, name, obj, options, lines) -> None:
    """A docstring's section titles (``Title`` over a line of dashes) as rubrics: docutils allows no
    section inside the directive autodoc writes."""
    k = 0
    while k + 1 < len(lines):
        title, rule = lines[k], lines[k + 1]
        if title.strip() and _TITLE_UNDERLINE.match(rule.strip()) and len(rule.strip()) >= len(title.strip()):
            indent = title[:len(title) - len(title.lstrip())]
            lines[k:k + 2] = [f"{indent}.. rubric:: {title.strip()}", ""]
        k += 1
    original = list(lines)
    converted = escape_bars(simple_tables_as_list_tables("\n".join(lines))).splitlines()
    problems = rst_problems(converted)
    if problems:
        # not valid reStructuredText (a formula written as text, say): shown as written, and listed
        NOT_RST.append((name, problems[0]))
        converted = ["::", ""] + ["    " + line for line in original] + [""]
    lines[:] = converted


NOT_RST: list[tuple[str, str]] = []  # the docstrings shown as written, with their first problem
# what plain docutils says of Sphinx's own roles and directives, which Sphinx knows
_SPHINX_MARKUP = ("Unknown interpreted text role", "No role entry", "Unknown directive type", "No directive entry",
                  'Trying "', "Unknown target name")


def rst_problems(lines: list[str]) -> list[str]:
    """docutils' warnings and errors of a docstring parsed alone, but for Sphinx's own roles and
    directives (``:class:``, ``.. autoclass::``), which plain docutils does not know."""
    import io

    from docutils.core import publish_doctree

    stream = io.StringIO()
    # roles as literals: Sphinx's roles, registered with docutils while it reads, need its environment
    text = re.sub(r":[\w.:+-]+:`([^`]*)`", lambda m: "``" + m.group(1).replace("`", "") + "``", "\n".join(lines))
    # plain docutils: its own lookups and registries, not Sphinx's (restored after)
    saved = (directives.directive, roles.role, directives._directives, roles._roles)
    directives.directive, roles.role = _DOCUTILS_LOOKUPS
    directives._directives, roles._roles = {}, {}
    try:
        publish_doctree(text, settings_overrides={
            "report_level": 2, "halt_level": 5, "warning_stream": stream, "file_insertion_enabled": False,
            "raw_enabled": False})
    finally:
        directives.directive, roles.role, directives._directives, roles._roles = saved
    found = []
    for line in stream.getvalue().splitlines():
        if re.search(r"\((WARNING|ERROR|SEVERE)/\d\)", line) and not any(s in line for s in _SPHINX_MARKUP):
            found.append(" ".join(line.split())[:160])
    return found


def escape_bars(text: str) -> str:
    """``|x|`` (an absolute value, a norm) is a substitution reference in reStructuredText; the
    project defines no substitutions, so a bar outside an inline literal and outside a grid table
    is written as text."""
    out = []
    for line in text.splitlines():
        stripped = line.strip()
        if (stripped.startswith("|") and stripped.endswith("|") and len(stripped) > 2) or stripped.startswith(("+-", "+=")):
            out.append(line)
            continue
        parts = re.split(r"(``.*?``)", line)
        out.append("".join(part if part.startswith("``") else part.replace("|", "\\|") for part in parts))
    return "\n".join(out)


def report_not_rst(app, exception) -> None:
    if NOT_RST:
        logger.info(f"hale_docs: {len(NOT_RST)} docstrings are not valid reStructuredText and are shown as written:")
        for name, problem in NOT_RST:
            logger.info(f"  {name}: {problem}")


# --- links to the repository's files -------------------------------------------------------

_REPO_LINK = re.compile(r"(!?)\[([^\]]+)\]\(((?:\.\./)+[^)#\s]+)\)")


def documented_modules(srcdir: Path) -> set[str]:
    """The modules the API pages document (their ``automodule`` lines)."""
    found = set()
    for page in (srcdir / "api").glob("*.md"):
        found |= set(re.findall(r"^\.\. automodule:: (\S+)", page.read_text(), flags=re.M))
    return found


def repository_links(app, docname, source) -> None:
    """A Markdown link to a file of the repository outside docs/ (``[`units`](../hale_env/units.py)``,
    which a repository browser follows) becomes, in the built site, a reference to the module's API
    page when there is one, else the path as code: a source file is no page of the site. Links and
    images inside docs/ are left alone."""
    srcdir = Path(app.srcdir).resolve()
    here = (srcdir / docname).parent
    modules = documented_modules(srcdir)

    def replace(m: re.Match) -> str:
        if m.group(1):  # an image
            return m.group(0)
        text, target = m.group(2), m.group(3)
        resolved = (here / target).resolve()
        if resolved == srcdir or srcdir in resolved.parents:
            return m.group(0)
        rel = resolved.relative_to(srcdir.parent).as_posix()
        label = text.strip("`")
        module = rel.removesuffix(".py").removesuffix("/__init__").replace("/", ".")
        if module in modules:
            return f"{{py:mod}}`{label} <{module}>`"
        shown = rel + ("/" if resolved.is_dir() else "")
        return f"`{shown}`" if label.rstrip("/") in (rel, Path(rel).name) else f"{text} (`{shown}`)"

    source[0] = _REPO_LINK.sub(replace, source[0])


def setup(app):
    app.connect("source-read", repository_links)
    app.connect("builder-inited", write_env_pages)
    app.connect("autodoc-process-docstring", titles_to_rubrics)
    app.connect("build-finished", report_not_rst)
    app.add_directive("hale-config-table", ConfigTable)
    app.add_directive("hale-normalised-scores", NormalisedScores)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
