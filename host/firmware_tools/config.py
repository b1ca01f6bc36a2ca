"""``rigloop config``: write or check the rig controller's ``rig_config.json``.

examples::

    rigloop config make -o rig_config.json           # the lab-rig defaults
    rigloop config make --from my_rig.json -o rig_config.json
    rigloop config check rig_config.json

``--from`` takes an engineering description (SI units, the shape of
``rigloop.firmware_tools.fwconfig.lab_rig()``; keys left out keep the lab-rig value).  ``check``
runs the firmware's own validator (rc_config.validate + GainSchedule) on the file.
"""
from __future__ import annotations


from rigloop.firmware_tools import fwconfig
from rigloop.firmware_tools import paths


# the one section whose keys are optional by design: an override may add a formation
# row (a table) or a row's keys (numbers); fwconfig.autodrill_to_firmware checks the rest
FORMATIONS = "autodrill.formations."


def _kind(v) -> str:
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, bool):
        return "true/false"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    return type(v).__name__


def merge(base: dict, over: dict, where: str = "") -> dict:
    """Apply ``over`` to ``base`` in place.  KeyError names a key that ``base`` does
    not have (outside FORMATIONS) or a value of another kind than the default's
    (a table for a number, a string for a number, ...)."""
    for k, v in over.items():
        if k not in base and where.startswith(FORMATIONS):
            if where == FORMATIONS and not isinstance(v, dict):          # a whole row
                raise KeyError(f"{where}{k} must be a table of {', '.join(fwconfig.FORMATION_ROW_KEYS)}")
            if where != FORMATIONS and _kind(v) != "a number":          # a row's key
                raise KeyError(f"{where}{k} must be a number, not {_kind(v)}")
            if not isinstance(v, dict):
                base[k] = v
                continue
            base[k] = {}
        if k not in base:
            raise KeyError(f"unknown key {where}{k!r}")
        if base[k] is not None and _kind(base[k]) != _kind(v):
            raise KeyError(f"{where}{k} must be {_kind(base[k])}, not {_kind(v)} ({v!r})")
        if isinstance(base[k], dict):
            merge(base[k], v, f"{where}{k}.")
        else:
            base[k] = v
    return base


def firmware_validate(cfg: dict) -> None:
    """Run the firmware validator under CPython; raises ValueError with its message."""
    paths.firmware_module("rc_config").validate(cfg)
    paths.firmware_module("gainsched").GainSchedule(cfg["schedule"])
