"""The packages form layers and every import points down: fidelity < models < training < evaluation <
transfer (a lower package never imports a higher one, at module level or inside a function)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = ("fidelity", "models", "training", "evaluation", "transfer")
# validation cases that drive the whole env (FishFastStart-v0 with the baseline controller): applications on
# top of every layer, like a CLI, that import training and models inside their functions
ON_TOP = {"fidelity/lbm/cases/fish_convergence.py"}


def imported_packages(path: Path) -> set[str]:
    """The top-level names of every absolute import in `path`."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("layer", LAYERS)
def test_no_package_imports_a_layer_above_it(layer):
    above = set(LAYERS[LAYERS.index(layer) + 1:])
    upward = {str(p.relative_to(ROOT)): sorted(imported_packages(p) & above)
              for p in sorted((ROOT / layer).rglob("*.py")) if str(p.relative_to(ROOT)) not in ON_TOP}
    assert {path: names for path, names in upward.items() if names} == {}
