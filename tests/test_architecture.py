"""The package tree shows the layers, imports run one way, and no private name crosses a package."""

from __future__ import annotations

import ast
from pathlib import Path

import rcnav

SRC = Path(rcnav.__file__).parent
ROOT = SRC.parent.parent
#: each layer may import its own and the lower ones; layers of one rank do not import each other
LAYERS = {
    "errors": 0,
    "fileio": 1,
    "configio": 1,
    "parallel": 1,
    "progress": 1,
    "seeds": 1,
    "env": 2,
    "teacher": 3,
    "esn": 3,
    "rchc": 4,
    "experiment": 5,
    "gym": 5,
    "cli_args": 6,
    "cli_world": 7,
    "cli": 8,
}


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """(module, names) of every `from rcnav... import names` and `import rcnav...` in a file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("rcnav"):
            out.append((node.module, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.startswith("rcnav")]
    return out


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else None


def test_every_module_belongs_to_a_layer():
    top = {p.stem if p.is_file() else p.name for p in SRC.iterdir()}
    top -= {"__init__", "__pycache__", "py"}
    assert top <= set(LAYERS), top - set(LAYERS)


def test_imports_run_one_way():
    wrong = []
    for path in SRC.rglob("*.py"):
        rel = path.relative_to(SRC)
        here = rel.parts[0].removesuffix(".py")
        if here == "__init__":
            continue
        for module, _ in _imports(path):
            there = _layer(module)
            if there is None or there == here:
                continue
            if LAYERS[there] >= LAYERS[here]:
                wrong.append(f"{rel} imports {module}")
    assert not wrong, wrong


def test_nothing_outside_a_package_imports_its_private_names():
    wrong = []
    files = [*ROOT.joinpath("tests").glob("*.py"), *ROOT.joinpath("benchmarks").glob("*.py")]
    files += [p for p in SRC.rglob("*.py")]
    for path in files:
        for module, names in _imports(path):
            inside = path.is_relative_to(SRC) and _layer(module) == path.relative_to(SRC).parts[0]
            wrong += [
                f"{path.name}: {module}.{n}" for n in names if n.startswith("_") and not inside
            ]
        text = path.read_text()
        for mod in ("fileio", "readout", "evaluation", "training", "cli", "reservoir", "model"):
            if f" {mod}._" in text and f" {mod}.__" not in text and not path.is_relative_to(SRC):
                wrong.append(f"{path.name}: {mod}._...")
    assert not wrong, wrong
