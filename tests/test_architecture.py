"""The package's layers (ARCHITECTURE.md): each module imports only its own layer and the layers before it."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "mjhop"
LAYERS = (
    "errors",
    "fileio",
    "executor",
    "data",
    "model",
    "solution",
    "ocp",
    "verify",
    "sim",
    "studies",
    "present",
    "cli",
)
"""In data-flow order; errors, fileio and executor are the infrastructure every layer may use, data the
package's own tables (motor data)."""
INFRASTRUCTURE = {"errors", "fileio", "executor"}


def _layer(module: str) -> str:
    """'mjhop.sim.lqr' -> 'sim'; 'mjhop.fileio' -> 'fileio'; 'mjhop' -> ''."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> set[str]:
    """Every mjhop module that the file imports, at the top or inside a function."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mjhop"):
            if node.module == "mjhop":
                out.update(f"mjhop.{alias.name}" for alias in node.names)
            else:
                out.add(node.module)
        elif isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith("mjhop"))
    return out


def _module(path: Path) -> str:
    rel = path.relative_to(PACKAGE.parent).with_suffix("")
    return ".".join(rel.parts[:-1] if rel.name == "__init__" else rel.parts)


def test_every_import_goes_to_the_same_or_an_earlier_layer():
    """Data flows one way: params -> model -> solution -> validation -> report. An import of a later layer
    (say the optimiser importing MuJoCo's simulation) fails here with the module and what it imports."""
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = _module(path)
        if module == "mjhop":
            continue
        here = LAYERS.index(_layer(module))
        for target in _imports(path):
            layer = _layer(target)
            if layer and layer not in INFRASTRUCTURE and LAYERS.index(layer) > here:
                wrong.append(f"{module} imports {target}")
    assert not wrong, wrong


def test_no_module_imports_another_modules_private_names():
    """A leading underscore means private to its module: another module that needs it should have it public."""
    wrong = []
    for path in sorted(PACKAGE.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mjhop"):
                wrong += [f"{_module(path)}: {node.module}.{a.name}" for a in node.names if a.name.startswith("_")]
    assert not wrong, wrong


def test_the_public_names_resolve_and_only_they_do():
    """`mjhop.NAME` imports its module on first use; an unknown name is an AttributeError."""
    import pytest

    import mjhop

    for name in mjhop.__all__:
        assert getattr(mjhop, name) is not None
    with pytest.raises(AttributeError, match="no attribute"):
        _ = mjhop.no_such_name
