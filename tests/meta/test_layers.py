"""The library is built in layers (``lab.LAYERS``): a module imports only from its own layer and
the layers below it, never from a module's private names, never inside a try/except, and, where
it is not a heavy compiled kernel, at the top of the module. Every check here reads the
source with ``ast``; nothing is imported."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import lab

ROOT = Path(__file__).resolve().parents[2]
LAB = ROOT / "lab"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(LAB.rglob("*.py"))}
# imported where first needed, because importing them imports numba (a large import) and
# compiles their kernels: the one kind of import of the package allowed inside a function
LAZY = {"lab.geometry.skeleton_compiled_kernel", "lab.models.vrnn_compiled_kernel"}


def _layer_of(module: str) -> int:
    """The index in ``lab.LAYERS`` of the longest prefix of ``module`` that a layer names."""
    best, where = -1, None
    for i, (_, members) in enumerate(lab.LAYERS):
        for m in members:
            full = f"lab.{m}"
            if (module == full or module.startswith(full + ".")) and len(full) > best:
                best, where = len(full), i
    if where is None:
        raise AssertionError(f"{module} is in no layer of lab.LAYERS: add it to one")
    return where


def _imports(module: str, path: Path):
    """(target module, imported name or None, node, nested) for each import of a ``lab`` module.
    ``nested``: inside a function, class or try block rather than at the module's top level."""
    tree = ast.parse(path.read_text(), str(path))
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    top = set(map(id, tree.body))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "lab":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in MODULES:
                    yield sub, None, node, id(node) not in top
                else:
                    yield target, alias.name, node, id(node) not in top
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] == "lab":
                    yield alias.name, None, node, id(node) not in top


def test_every_module_is_in_exactly_one_layer():
    for module in MODULES:
        if module == "lab":
            continue
        _layer_of(module)
    seen = [m for _, members in lab.LAYERS for m in members]
    assert len(seen) == len(set(seen)), "a module is named in two layers"
    for m in seen:
        assert f"lab.{m}" in MODULES, f"lab.LAYERS names lab.{m}, which does not exist"


@pytest.mark.parametrize("module", [m for m in MODULES if m != "lab"])
def test_imports_go_only_down_the_layers(module):
    here = _layer_of(module)
    for target, _, node, _ in _imports(module, MODULES[module]):
        if target == "lab":
            continue
        there = _layer_of(target)
        assert there <= here, (
            f"{MODULES[module].relative_to(ROOT)}:{node.lineno}: {module} (layer {lab.LAYERS[here][0]!r}) imports "
            f"{target} (layer {lab.LAYERS[there][0]!r}, above it)")


@pytest.mark.parametrize("module", [m for m in MODULES if m != "lab"])
def test_no_private_names_from_other_modules(module):
    for target, name, node, _ in _imports(module, MODULES[module]):
        if name and name.startswith("_") and not name.startswith("__") and target != module:
            raise AssertionError(f"{MODULES[module].relative_to(ROOT)}:{node.lineno}: {module} imports the private "
                                 f"{target}.{name}: make it public or move it")


@pytest.mark.parametrize("module", [m for m in MODULES if m != "lab"])
def test_no_private_attributes_of_other_modules(module):
    """``from . import experiments as E`` then ``E._name``: a private name by another road."""
    path = MODULES[module]
    tree = ast.parse(path.read_text(), str(path))
    aliases = {}
    for target, name, node, _ in _imports(module, path):
        if name is None:
            for alias in node.names:
                bound = alias.asname or alias.name.split(".")[0]
                aliases[bound] = target
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                and node.attr.startswith("_") and not node.attr.startswith("__") and aliases[node.value.id] != module):
            raise AssertionError(f"{path.relative_to(ROOT)}:{node.lineno}: {module} reads the private "
                                 f"{aliases[node.value.id]}.{node.attr}")


@pytest.mark.parametrize("module", [m for m in MODULES if m != "lab"])
def test_the_package_imports_itself_at_the_top_and_never_in_a_try(module):
    path = MODULES[module]
    tree = ast.parse(path.read_text(), str(path))
    for node in ast.walk(tree):
        if isinstance(node, ast.Try):
            for inner in ast.walk(node):
                if isinstance(inner, (ast.Import, ast.ImportFrom)) and (
                        getattr(inner, "level", 0) or (getattr(inner, "module", None) or "").startswith("lab")
                        or any(a.name.startswith("lab") for a in inner.names)):
                    raise AssertionError(f"{path.relative_to(ROOT)}:{inner.lineno}: "
                                         "an import of the package inside try")
    nested = sorted({(node.lineno, target) for target, _, node, inside in _imports(module, path)
                     if inside and target not in LAZY})
    assert not nested, f"{path.relative_to(ROOT)}: imports of lab modules inside functions: {nested}"


def test_the_layers_are_listed_in_the_package_docstring():
    for name, _ in lab.LAYERS:
        assert name in lab.__doc__, name
