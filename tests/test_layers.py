"""sim_plant's rooms depend one way: physics <- offline <- closedloop <- report <- cli.

Every import of every module (top level or inside a function) is read from the source, so a
new module or a late import that goes the wrong way fails here.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "sim_plant"
LAYERS = ("physics", "offline", "closedloop", "report", "cli")


def _modules():
    return sorted(p for p in ROOT.rglob("*.py") if p.parent != ROOT)


def _room(path: Path) -> str:
    return path.relative_to(ROOT).parts[0]


def _imports(path: Path, package: str | None = None) -> list[tuple[int, str]]:
    """(line, dotted module) of every import in the file, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    package = package or ".".join(("sim_plant", *path.relative_to(ROOT).parent.parts))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join([*base, node.module] if node.module else base)
            else:
                name = node.module or ""
            out.append((node.lineno, name))
            if name == "sim_plant":  # from sim_plant import physics
                out += [(node.lineno, f"sim_plant.{a.name}") for a in node.names]
    return out


def test_every_module_lives_in_a_room():
    assert {_room(p) for p in _modules()} <= set(LAYERS)


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(ROOT)))
def test_a_module_imports_only_its_own_room_or_the_rooms_below(path):
    room = LAYERS.index(_room(path))
    wrong = []
    for line, name in _imports(path):
        parts = name.split(".")
        if parts[0] != "sim_plant" or len(parts) < 2 or parts[1] not in LAYERS:
            continue
        if LAYERS.index(parts[1]) > room:
            wrong.append(f"line {line}: {name}")
    assert not wrong, f"{path.relative_to(ROOT)} imports a room above its own ({_room(path)}): {wrong}"


@pytest.mark.parametrize("path", [p for p in _modules() if _room(p) == "physics"], ids=lambda p: p.name)
def test_the_physics_imports_nothing_of_the_firmware_or_the_bus(path):
    names = [n for _, n in _imports(path)]
    assert not [n for n in names if n.split(".")[0] in ("firmware_py", "can_dbc", "can")]


def test_the_check_sees_a_wrong_way_import(tmp_path):
    bad = tmp_path / "mod.py"
    bad.write_text(
        "import math\n\ndef f():\n    from ..cli.options import ROADS\n    from sim_plant import report\n"
    )
    found = _imports(bad, "sim_plant.offline")
    assert (4, "sim_plant.cli.options") in found
    assert (5, "sim_plant.report") in found


def test_no_library_code_lives_in_a_cli_module():
    """A cli module defines parsers and printing: add_parser, run, and private helpers, plus the
    shared option helpers of options.py."""
    allowed = {"add_parser", "run", "main", "build_parser"}
    for path in (ROOT / "cli").glob("*.py"):
        if path.name in ("options.py", "__init__.py"):
            continue
        tree = ast.parse(path.read_text())
        public = [
            n.name
            for n in tree.body
            if isinstance(n, (ast.FunctionDef, ast.ClassDef)) and not n.name.startswith("_")
        ]
        assert set(public) <= allowed, f"{path.name} defines {sorted(set(public) - allowed)}"
