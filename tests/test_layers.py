"""The layers of docs/architecture.md: imports go one way (config/units, rotation/earth, strapdown,
atmosphere, sky, sim, nav, flight and the onboard model, scenario, envs and reproductions, the
agents in their own sub-layers, cli), and no module imports itself around a loop.

A module may import its own layer and the ones before it, never a later one; inside a layer of
branches (the two training backends, sb3 and rllib; the evaluation and rl-zoo3's front end) a
branch imports none of the others. Every import counts, those inside functions too: a
function-level import runs as surely as a top-level one, only later."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# layer of a module, by its dotted name's longest matching prefix: a number, or (number, branch)
# for one of the branches of a layer (a branch may import its own branch and the layers before)
LAYERS = [
    ("hale_env.units", 0), ("hale_env.config", 0), ("hale_env.distributed", 0),
    ("hale_env.rotation", 1), ("hale_env.earth", 1),
    ("hale_env.strapdown", 2),
    ("hale_env.atmosphere", 3),
    ("hale_env.sky", 4),
    ("hale_env.sim", 5),
    ("hale_env.nav", 6),
    ("hale_env.flight", 7), ("hale_env.onboard", 7),
    ("hale_env.scenario", 8),
    ("hale_env.envs", 9), ("hale_env.reproduce", 9),
    # the agents: common < policies < sb3 | rllib < evaluation | zoo < tuning
    ("agents.common", 10),
    ("agents.policies", 11),
    ("agents.sb3", (12, "sb3")), ("agents.rllib", (12, "rllib")),
    ("agents.evaluation", (13, "evaluation")), ("agents.zoo", (13, "zoo")),
    ("agents.tuning", 14),
    ("hale_env.cli", 15), ("hale_env.__main__", 15),
]
# packages whose own __init__ is layered by its exact name (not a prefix of their modules')
PACKAGES = {"agents": 10}


def layer_of(module: str):
    """(layer, branch or None) of one of our modules; None for a module in no layer."""
    if module in PACKAGES:
        return PACKAGES[module], None
    best = None
    for prefix, layer in LAYERS:
        if module == prefix or module.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, layer)
    if best is None:
        return None
    layer = best[1]
    return layer if isinstance(layer, tuple) else (layer, None)


def may_import(mine, theirs) -> bool:
    """A module may import a layer before its own, or its own layer's own branch."""
    return theirs[0] < mine[0] or (theirs[0] == mine[0] and theirs[1] == mine[1])


def modules() -> dict[str, Path]:
    """Every module of hale_env and agents: dotted name -> file (a package by its __init__)."""
    out = {}
    for path in sorted((ROOT / "hale_env").rglob("*.py")) + sorted((ROOT / "agents").rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


MODULES = modules()


def ours(name: str) -> str | None:
    """The module of ours that an imported dotted name lives in (the longest that is one)."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def imports_of(module: str, path: Path):
    """(the module of ours imported, line) for every import in ``path``, inside functions too:
    ``from pkg import name`` imports the module ``pkg.name`` when there is one, else ``pkg``."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            names = [f"{target}.{alias.name}" if f"{target}.{alias.name}" in MODULES else target
                     for alias in node.names]
        else:
            continue
        for name in names:
            imported = ours(name)
            if imported is not None and imported != module:
                yield imported, node.lineno


GRAPH = {m: dict(imports_of(m, p)) for m, p in MODULES.items()}  # module -> {imported: first line}

CASES = [(m, p) for m, p in MODULES.items() if m != "hale_env"]  # the package itself registers the ids


@pytest.mark.parametrize("module, path", CASES, ids=[m for m, _ in CASES])
def test_imports_go_one_way(module, path):
    mine = layer_of(module)
    assert mine is not None, (f"{module} is in no layer of docs/architecture.md (add it to tests/test_layers.py's "
                              f"LAYERS)")
    for target, line in GRAPH[module].items():
        theirs = layer_of(target)
        if theirs is None:
            continue  # the hale_env package itself: it only registers the ids
        assert may_import(mine, theirs), (f"{module} (layer {mine}) imports {target} (layer {theirs}) at "
                                          f"{path.relative_to(ROOT)}:{line}: imports must go one way")


def import_cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """The import loops of ``graph``: per strongly connected component of more than one module,
    one loop through it (a -> b -> ... -> a), found by Tarjan's algorithm and a walk inside it."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    components: list[list[str]] = []

    def connect(v: str) -> None:  # the graph is a few hundred modules: recursion is shallow enough
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, {}):
            if w not in index:
                connect(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            connect(v)
    loops = []
    for component in components:
        inside = set(component)
        start, path, seen = component[0], [component[0]], {component[0]}
        while True:  # every module of a component reaches every other: walk until the start comes back
            nxt = sorted(w for w in graph[path[-1]] if w in inside)
            back = start if start in nxt else next((w for w in nxt if w not in seen), nxt[0])
            path.append(back)
            if back == start or back in seen:
                loops.append(path[path.index(back):])
                break
            seen.add(back)
    return loops


def test_no_module_imports_itself_around_a_loop():
    loops = import_cycles(GRAPH)
    described = ["  " + " -> ".join(f"{a} ({MODULES[a].relative_to(ROOT)}:{GRAPH[a][b]})"
                                    for a, b in zip(loop, loop[1:])) + f" -> {loop[-1]}" for loop in loops]
    assert not loops, "import circles (counting imports inside functions):\n" + "\n".join(described)


def test_the_loop_finder_finds_a_loop_and_names_it():
    """The finder on a graph with a known loop (a -> b -> c -> a, d beside it) and one without."""
    graph = {"a": {"b": 1}, "b": {"c": 2}, "c": {"a": 3, "d": 4}, "d": {}}
    assert import_cycles(graph) == [["a", "b", "c", "a"]]
    assert import_cycles({"a": {"b": 1}, "b": {"c": 2}, "c": {}}) == []
    assert import_cycles({"x": {"y": 1}, "y": {"x": 2}}) == [["x", "y", "x"]]


def test_every_layer_names_modules_that_exist():
    """A layer naming no module is a typo that would leave its modules in no layer."""
    for prefix, _ in LAYERS:
        assert any(m == prefix or m.startswith(prefix + ".") for m in MODULES), f"LAYERS names {prefix}: no such module"
