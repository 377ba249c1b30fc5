"""The import contract: layers only import downwards, and no module takes another's private names.

    layer 0  physics_bridge  the core: model readers, resources, engines, registry, errors
    layer 1  urdf_tools, envs           build on the core only
    layer 2  training, sim2real         build on the layers below
    layer 3  commands                   the physics-bridge CLI; nothing imports it

Every import in every module counts, including those inside functions, since a lazy import
is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LAYERS = {"physics_bridge": 0, "urdf_tools": 1, "envs": 1, "training": 2, "sim2real": 2,
          "commands": 3}


def modules():
    for package in LAYERS:
        for path in sorted((ROOT / package).rglob("*.py")):
            yield package, path


def imports(path: Path, package: str):
    """(imported module, imported names, line) for every import statement in the file."""
    tree = ast.parse(path.read_text(), str(path))
    parts = path.relative_to(ROOT).with_suffix("").parts
    here = parts[:-1] if parts[-1] != "__init__" else parts[:-1]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, (), node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against this module's package
                base = list(here[:len(here) - node.level + 1]) if node.level > 1 else list(here)
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            yield name, tuple(a.name for a in node.names), node.lineno


@pytest.mark.parametrize("package,path", list(modules()),
                         ids=[str(p.relative_to(ROOT)) for _, p in modules()])
def test_imports_go_down_the_layers(package, path):
    level = LAYERS[package]
    for module, _names, line in imports(path, package):
        top = module.split(".")[0]
        if top not in LAYERS or top == package:
            continue
        assert LAYERS[top] < level, (
            f"{path.relative_to(ROOT)}:{line} imports {module} (layer {LAYERS[top]}) from "
            f"layer {level}; a layer imports only the layers below it")


@pytest.mark.parametrize("package,path", list(modules()),
                         ids=[str(p.relative_to(ROOT)) for _, p in modules()])
def test_no_private_names_cross_modules(package, path):
    for module, names, line in imports(path, package):
        private = [n for n in names if n.startswith("_") and not n.startswith("__")]
        assert not private, (f"{path.relative_to(ROOT)}:{line} imports private {private} from "
                             f"{module}; make it public or keep it in its module")


def test_the_contract_sees_every_package():
    found = {p.name for p in ROOT.iterdir() if (p / "__init__.py").is_file()} - {"tests"}
    assert found == set(LAYERS), f"packages without a layer: {sorted(found - set(LAYERS))}"
