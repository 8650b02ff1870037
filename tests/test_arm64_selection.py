"""scripts/arm64_tests.py: the rule that picks the base package's tests for the emulated arm64 run."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def sel():
    spec = importlib.util.spec_from_file_location("arm64_tests", ROOT / "scripts" / "arm64_tests.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_base_package_tests_are_selected_and_the_simulator_tests_are_not(sel):
    files, deselect, left_out = sel.selection(ROOT / "tests")
    names = {p.name for p in files}
    for base in ("test_ecu_core.py", "test_codec_e2e.py", "test_e2e_crc.py", "test_gateway_check.py"):
        assert base in names
    assert "test_plant_model.py" not in names and "test_plant_model" in left_out
    assert "test_gateway_wheels.py" not in names  # host tool: pip against the index
    assert "tests/test_fw_cli.py::test_version_and_help" in {d.replace(str(ROOT) + "/", "") for d in deselect}


def _write(folder: Path, name: str, text: str) -> None:
    (folder / name).write_text(text)


def test_a_module_is_left_out_when_it_or_its_helper_imports_the_simulator_stack(sel, tmp_path):
    _write(tmp_path, "helper.py", "def f():\n    import numpy\n")
    _write(tmp_path, "test_via_helper.py", "from helper import f\n\ndef test_a():\n    f()\n")
    _write(tmp_path, "test_direct.py", "from sim_plant import x\n\ndef test_a():\n    pass\n")
    _write(tmp_path, "test_clean.py", "import math\n\ndef test_a():\n    assert math.pi\n")
    files, deselect, left_out = sel.selection(tmp_path)
    assert [p.name for p in files] == ["test_clean.py"] and deselect == []
    assert left_out["test_via_helper"] == "imports helper, which imports numpy"
    assert left_out["test_direct"] == "imports sim_plant"


def test_tests_that_start_processes_directly_or_through_a_helper_or_fixture_are_deselected(sel, tmp_path):
    _write(
        tmp_path,
        "test_procs.py",
        "import subprocess, sys, pytest\n\n"
        "def run(*a):\n    return subprocess.run([sys.executable, *a])\n\n"
        "@pytest.fixture\ndef child():\n    return run('-c', 'pass')\n\n"
        "def test_direct():\n    subprocess.run(['true'])\n\n"
        "def test_helper():\n    run('-V')\n\n"
        "def test_fixture(child):\n    pass\n\n"
        "def test_executable():\n    assert sys.executable\n\n"
        "def test_in_process():\n    assert 1 + 1 == 2\n",
    )
    files, deselect, _ = sel.selection(tmp_path)
    assert [p.name for p in files] == ["test_procs.py"]
    assert sorted(d.split("::")[1] for d in deselect) == [
        "test_direct",
        "test_executable",
        "test_fixture",
        "test_helper",
    ]


def test_the_cli_prints_pytest_arguments_and_refuses_a_missing_folder(sel, tmp_path, capsys):
    _write(tmp_path, "test_clean.py", "def test_a():\n    pass\n")
    assert sel.main([str(tmp_path)]) == 0
    assert capsys.readouterr().out.split() == [str(tmp_path / "test_clean.py")]
    assert sel.main([str(tmp_path / "nope")]) == 2
    assert capsys.readouterr().err.startswith("arm64_tests: ")
