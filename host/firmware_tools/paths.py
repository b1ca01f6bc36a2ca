"""Where the firmware, the DBC and the MicroPython runtime live.

The firmware tree is installed with the package as ``rigloop_firmware`` (mapped from
the repository's ``firmware/`` directory), so these paths work for editable and
regular installs alike.
"""
from __future__ import annotations

import importlib.util
import os
from pathlib import Path

TARGETS = ("rig_controller", "shorthop_tx", "shorthop_rx")


def firmware_root() -> Path:
    spec = importlib.util.find_spec("rigloop_firmware")
    if spec is not None and spec.submodule_search_locations:
        return Path(list(spec.submodule_search_locations)[0])
    here = Path(__file__).resolve().parents[2] / "firmware"
    if here.is_dir():
        return here
    raise FileNotFoundError("firmware tree not found: reinstall rigloop (pip install -e .)")


def dbc_path() -> Path:
    return firmware_root() / "lib" / "rig.dbc"


def target_dirs(target: str) -> list[Path]:
    """Directories whose modules make up ``target`` on the board (target first)."""
    if target not in TARGETS:
        raise ValueError(f"unknown firmware target {target!r}; choose one of {', '.join(TARGETS)}")
    root = firmware_root()
    return [root / target, root / "lib"]


def firmware_module(name: str, target: str = "rig_controller"):
    """Import firmware module ``name`` (flat names, as on a board) into this process:
    the target's directories go on ``sys.path``.  Module names are unique across
    targets (tests/test_firmware_rules.py), so this is safe."""
    import importlib
    import sys
    for d in target_dirs(target):
        if str(d) not in sys.path:
            sys.path.insert(0, str(d))
    return importlib.import_module(name)


def repo_root() -> Path | None:
    """The checkout this package runs from, if any (editable install)."""
    p = Path(__file__).resolve().parents[2]
    return p if (p / "pyproject.toml").is_file() else None


def node_modules() -> Path:
    """Directory holding node_modules with the pinned MicroPython WebAssembly port."""
    env = os.environ.get("RIGLOOP_NODE_MODULES")
    cands = [Path(env)] if env else []
    r = repo_root()
    if r is not None:
        cands.append(r / "node_modules")
    cands.append(Path.cwd() / "node_modules")
    for c in cands:
        if (c / "@micropython" / "micropython-webassembly-pyscript" / "micropython.mjs").is_file():
            return c
    raise FileNotFoundError(
        "MicroPython WebAssembly port not found: run `npm ci` in the repository root "
        "(or set RIGLOOP_NODE_MODULES to a node_modules directory that has "
        "@micropython/micropython-webassembly-pyscript)")
