"""Import firmware modules (flat names, as on a board) into the host process.

The HIL packs and parses frames with the firmware's own generated message table
(``rig_msgs``, generated from rig.dbc and tested against cantools) and runs the
rig controller in-process on CPython.  Firmware module names are unique across
targets (tests/test_firmware_rules.py), so putting the target's directories on
``sys.path`` is safe.
"""
from __future__ import annotations

import importlib
import sys

from rigloop import paths


def add_target(target: str = "rig_controller") -> None:
    for d in paths.target_dirs(target):
        s = str(d)
        if s not in sys.path:
            sys.path.insert(0, s)


def module(name: str, target: str = "rig_controller"):
    add_target(target)
    return importlib.import_module(name)
