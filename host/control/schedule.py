"""The WOB gain-schedule file the rig controller loads at boot (``/wob_schedule.json``).

The format is defined in ``firmware/rig_controller/rc_schedule.py`` (integers, the
scheduling variable, breakpoints, control period, CRC-16).  This module writes it from
engineering gains with the host codec (:mod:`rigloop.codecs.gain_schedule`, the
construct declaration of the canonical bytes the CRC covers) and reads it back
through the firmware's own validator, so the two cannot drift.
"""
from __future__ import annotations

import json
from pathlib import Path

from rigloop.codecs import gain_schedule as codec
from rigloop.firmware_tools import fwconfig
from rigloop.firmware_tools import paths


def _fw():
    return paths.firmware_module("rc_schedule")


def make(sched_eng: dict, dt_s: float, source: dict | None = None) -> dict:
    """Schedule file contents from engineering gains (``fwconfig.schedule_to_firmware``
    input: variable, x, kp, ki, kd, tf_s in SI).  ``source`` is kept as information
    (e.g. the models and tuning rule it came from).  Raises ValueError when a gain
    cannot be represented (``fwconfig``) or a value does not fit the file
    (``codec.ScheduleError``)."""
    fw = fwconfig.schedule_to_firmware(sched_eng, dt_s)
    info = {} if source is None else {"source": source}
    return codec.seal(fw, int(round(dt_s * 1e6)), **info)


def write(path: Path, sched_eng: dict, dt_s: float, source: dict | None = None) -> dict:
    """Write the schedule file (JSON, ``indent=1``) of :func:`make` to ``path``, once
    the firmware validator has accepted it; returns the document.  Raises ValueError
    (the validator's reason) for a schedule the board would refuse."""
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
