"""The WOB gain-schedule file the rig controller loads at boot (``/wob_schedule.json``).

The format is defined in ``firmware/rig_controller/rc_schedule.py`` (integers, the
scheduling variable, breakpoints, control period, CRC-16); this module writes it from
engineering gains and reads it back through the firmware's own validator, so the
two cannot drift.
"""
from __future__ import annotations

import json
from pathlib import Path

from rigloop.firmware_tools import fwconfig
from rigloop.firmware_tools import paths


def _fw():
    return paths.firmware_module("rc_schedule")


def make(sched_eng: dict, dt_s: float, source: dict | None = None) -> dict:
    """Schedule file contents from engineering gains (``fwconfig.schedule_to_firmware``
    input: variable, x, kp, ki, kd, tf_s in SI).  ``source`` is kept as information
    (e.g. the models and tuning rule it came from)."""
    fw = fwconfig.schedule_to_firmware(sched_eng, dt_s)
    doc = {"format": "rigloop-wob-schedule", "version": 1, "dt_us": int(round(dt_s * 1e6)), **fw}
    doc["crc16"] = _fw().crc_of(doc)
    if source is not None:
        doc["source"] = source
    return doc


def write(path: Path, sched_eng: dict, dt_s: float, source: dict | None = None) -> dict:
    doc = make(sched_eng, dt_s, source)
    _fw().validate(doc, doc["dt_us"])
    Path(path).write_text(json.dumps(doc, indent=1) + "\n")
    return doc


def read(path: Path, dt_us: int = 10000) -> dict:
    """The controller's schedule section from ``path``; raises ValueError (the
    firmware validator's reason) if the file would be refused on the board."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: cannot read a schedule: {e}") from e
    try:
        return _fw().validate(doc, dt_us)
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from e
