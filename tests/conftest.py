"""Shared test setup: firmware modules importable under CPython, helpers to drive the
rig controller through its real protocol with cantools-encoded frames."""
from __future__ import annotations

import copy
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FW = ROOT / "firmware"
for d in (FW / "lib", FW / "rig_controller"):
    if str(d) not in sys.path:
        sys.path.insert(0, str(d))

from helpers import RigHarness  # noqa: E402


@pytest.fixture
def builtin_cfg():
    import rc_defaults
    return copy.deepcopy(rc_defaults.BUILTIN)


@pytest.fixture
def rig(builtin_cfg):
    return RigHarness(builtin_cfg)
