"""Which tests `make test-arm64` runs in the emulated arm64 userland: the base package's.

    python scripts/arm64_tests.py [TESTS_DIR]     # prints pytest arguments, one a line

The rule, read from the sources (ast, nothing is imported or run):

- a test module is left out when it, or a helper module of tests/ it imports, imports numpy,
  scipy, numba, matplotlib or sim_plant: the gateway install has none of them;
- in the modules kept, a test is deselected when it starts a process (it names ``subprocess``,
  ``multiprocessing``, ``os.fork``/``os.exec*`` or ``sys.executable``, itself or through a
  module-level function or fixture of its module): under qemu-user without binfmt_misc the
  emulated interpreter cannot start another ARM program;
- tests marked ``vcan`` are left out by the marker (-m "not vcan"), as on the host;
- WALL_CLOCK names the tests that judge a thread by wall-clock time (they feed frames with real
  pauses and wait a fixed number of seconds for an answer), which emulation is too slow for;
- HOST_ONLY names the modules that test host tools rather than the package (the wheel guard runs
  pip on the host against the package index).

New test files are classified by the same rule, with no list to keep up.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

NOT_ON_GATEWAY = {"numpy", "scipy", "numba", "matplotlib", "sim_plant"}
HOST_ONLY = {"test_gateway_wheels": "tests the host's wheel guard (pip download against the index)"}
WALL_CLOCK = {
    "test_ecu_runloop.py::test_stop_from_another_thread_sends_the_failsafe_frame": (
        "feeds a run loop thread one cycle per 0.5 s recv and needs Running within 10 s of wall clock"
    ),
}
PROCESS_NAMES = {"subprocess", "multiprocessing"}
PROCESS_ATTRS = {("sys", "executable"), ("os", "fork"), ("os", "execv"), ("os", "execvp"), ("os", "spawnv")}


def _imports(tree: ast.AST) -> set[str]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def _starts_processes(node: ast.AST) -> bool:
    for n in ast.walk(node):
        if isinstance(n, ast.Name) and n.id in PROCESS_NAMES:
            return True
        if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name):
            if (n.value.id, n.attr) in PROCESS_ATTRS or n.value.id in PROCESS_NAMES:
                return True
    return False


def _names_used(node: ast.AST) -> set[str]:
    used = {n.id for n in ast.walk(node) if isinstance(n, ast.Name)}
    if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
        used.update(a.arg for a in node.args.args)  # fixtures by parameter name
    return used


def heavy_modules(tests_dir: Path) -> dict[str, str]:
    """Module name -> reason, for the modules of tests_dir the gateway cannot import."""
    trees = {p.stem: ast.parse(p.read_text(), str(p)) for p in sorted(tests_dir.glob("*.py"))}
    direct = {name: _imports(tree) for name, tree in trees.items()}
    heavy = {
        name: f"imports {', '.join(sorted(imps & NOT_ON_GATEWAY))}"
        for name, imps in direct.items()
        if imps & NOT_ON_GATEWAY
    }
    changed = True
    while changed:  # through the helper modules of tests/
        changed = False
        for name, imps in direct.items():
            if name not in heavy:
                helpers = sorted(imps & set(heavy))
                if helpers:
                    heavy[name] = f"imports {helpers[0]}, which {heavy[helpers[0]]}"
                    changed = True
    heavy.update((name, why) for name, why in HOST_ONLY.items() if name in trees)
    return heavy


def process_tests(path: Path) -> list[str]:
    """Names of the test functions of a module that start a process."""
    tree = ast.parse(path.read_text(), str(path))
    defs = {
        n.name: n for n in tree.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
    }
    spawning = {name for name, d in defs.items() if _starts_processes(d)}
    changed = True
    while changed:
        changed = False
        for name, d in defs.items():
            if name not in spawning and _names_used(d) & spawning:
                spawning.add(name)
                changed = True
    return sorted(name for name in spawning if name.startswith("test"))


def selection(tests_dir: Path) -> tuple[list[Path], list[str], dict[str, str]]:
    """(test files to run, node ids to deselect, left-out module -> reason)."""
    heavy = heavy_modules(tests_dir)
    files, deselect = [], []
    for p in sorted(tests_dir.glob("test_*.py")):
        if p.stem in heavy:
            continue
        files.append(p)
        deselect += [f"{p.as_posix()}::{name}" for name in process_tests(p)]
        deselect += [
            f"{p.as_posix()}::{k.split('::', 1)[1]}" for k in WALL_CLOCK if k.split("::")[0] == p.name
        ]
    left_out = {name: why for name, why in heavy.items() if name.startswith("test_")}
    return files, deselect, left_out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    tests_dir = Path(args[0]) if args else Path("tests")
    if not tests_dir.is_dir():
        print(f"arm64_tests: {tests_dir}: no such folder", file=sys.stderr)
        return 2
    files, deselect, left_out = selection(tests_dir)
    for name, why in sorted(left_out.items()):
        print(f"arm64_tests: left out {name}.py: {why}", file=sys.stderr)
    for node in deselect:
        key = f"{Path(node.split('::')[0]).name}::{node.split('::', 1)[1]}"
        why = WALL_CLOCK.get(key, "starts a process")
        print(f"arm64_tests: deselected {key}: {why}", file=sys.stderr)
    print(*(str(p) for p in files), sep="\n")
    for node in deselect:
        print(f"--deselect={node}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
