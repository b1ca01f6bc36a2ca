"""Import firmware modules (flat names, as on a board) into the host process.

The HIL packs and parses frames with the firmware's own generated message table
(``rig_msgs``, generated from rig.dbc and tested against cantools) and runs the
rig controller in-process on CPython.  The mechanism is
:func:`rigloop.firmware_tools.paths.firmware_module`.
"""
from __future__ import annotations

from rigloop.firmware_tools.paths import firmware_module as module

__all__ = ["module"]
