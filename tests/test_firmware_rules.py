"""Firmware rules from the conventions: compiles with mpy-cross, module names unique
across targets, hardware only in the board layer, type-checks against the
MicroPython STM32 stubs."""
import os
import subprocess
import sys
import sysconfig
import tempfile
from pathlib import Path

from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import paths
import pytest

FW = paths.firmware_root()
ALL = sorted(p for p in FW.rglob("*.py"))


@pytest.mark.slow
def test_every_firmware_module_compiles_with_mpy_cross(tmp_path):
    assert len(ALL) >= 14
    for f in ALL:
        n, err = fwcheck.compile_module(f, tmp_path)
        assert n and not err, f"{f}: {err}"


def test_module_names_unique_across_targets():
    names = [p.name for p in ALL if p.name != "main.py"]
    assert len(names) == len(set(names))


def test_only_the_board_layer_imports_hardware():
    for f in ALL:
        if f.name.endswith("_board.py"):
            continue
        src = f.read_text()
        for mod in ("import machine", "import pyb", "from machine", "from pyb"):
            assert mod not in src, f"{f} imports hardware ({mod})"


def test_logic_never_reads_a_clock():
    for f in ALL:
        if f.name.endswith(("_board.py", "_conformance.py")):
            continue
        src = f.read_text()
        for bad in ("ticks_us", "ticks_ms", "time.time", "utime"):
            assert bad not in src, f"{f} reads a clock ({bad})"


@pytest.mark.slow
def test_firmware_type_checks_against_micropython_stubs():
    sp = Path(sysconfig.get_paths()["purelib"])
    assert (sp / "pyb.pyi").exists(), "pip install -e .[test] installs micropython-stm32-stubs"
    with tempfile.TemporaryDirectory() as td:
        for f in list(sp.glob("*.pyi")) + [sp / "_mpy_shed"]:
            os.symlink(f, Path(td) / f.name)
        env = dict(os.environ)
        env["MYPYPATH"] = os.pathsep.join([td, str(FW / "lib"), str(FW / "rig_controller")])
        p = subprocess.run([sys.executable, "-m", "mypy", "--config-file", str(FW / "mypy.ini"),
                            "--custom-typeshed-dir", str(sp), "--cache-dir", str(Path(td) / "cache")]
                           # one main.py per run: mypy refuses two modules named "main"; the
                           # shorthop mains are the same two lines over their Board classes
                           + [str(f) for f in ALL if f.name != "main.py" or f.parent.name == "rig_controller"],
                           capture_output=True, text=True, env=env,
                           cwd=str(FW.parent))
    assert p.returncode == 0, p.stdout + p.stderr
