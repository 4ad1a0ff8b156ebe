"""The layers of DESIGN.md: imports go one way (config/units, rotation/earth, strapdown,
atmosphere, sky, sim, nav, flight and the onboard model, scenario, envs and reproductions,
agents, cli). A module may import its own layer and the ones before it, never a later one."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# layer of a module, by its dotted name's longest matching prefix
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
    ("agents", 10),
    ("hale_env.cli", 11), ("hale_env.__main__", 11),
]


def layer_of(module: str) -> int | None:
    best = None
    for prefix, layer in LAYERS:
        if module == prefix or module.startswith(prefix + "."):
            if best is None or len(prefix) > len(best[0]):
                best = (prefix, layer)
    return None if best is None else best[1]


def modules():
    for path in sorted((ROOT / "hale_env").rglob("*.py")) + sorted((ROOT / "agents").rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def imports_of(module: str, path: Path, is_package: bool):
    tree = ast.parse(path.read_text())
    package = module if is_package else module.rsplit(".", 1)[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for alias in node.names:
                # "from . import envs" names a module; "from .x import y" names x
                yield (f"{target}.{alias.name}" if node.module is None else target), node.lineno


CASES = [(m, p) for m, p in modules() if m != "hale_env"]  # the package itself registers the ids


@pytest.mark.parametrize("module, path", CASES, ids=[m for m, _ in CASES])
def test_imports_go_one_way(module, path):
    mine = layer_of(module)
    assert mine is not None, f"{module} is in no layer of DESIGN.md (add it to tests/test_layers.py's LAYERS)"
    for target, line in imports_of(module, path, path.name == "__init__.py"):
        theirs = layer_of(target)
        if theirs is None:
            continue  # not ours
        assert theirs <= mine, (f"{module} (layer {mine}) imports {target} (layer {theirs}) at "
                                f"{path.relative_to(ROOT)}:{line}: imports must go one way")
