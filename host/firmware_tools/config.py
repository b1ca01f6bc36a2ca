"""``rigloop config``: write or check the rig controller's ``rig_config.json``.

examples::

    rigloop config make -o rig_config.json           # the lab-rig defaults
    rigloop config make --from my_rig.json -o rig_config.json
    rigloop config check rig_config.json

``--from`` takes an engineering description (SI units, the shape of
``rigloop.firmware_tools.fwconfig.lab_rig()``; keys left out keep the lab-rig value).  ``check``
runs the firmware's own validator (rc_config.validate + GainSchedule) on the file.
Both refuse a safety key outside its range (rc_config.SAFETY_BOUNDS, the cross-key
rules SAFETY_ORDER and SAFETY_PERIODS; table in firmware/README.md) and name the
engineering key, e.g. ``safety.watchdog_s = 100000.0 out of range 0.05..5 s``.
Exit codes: check 1 for an invalid config, 2 for a file that cannot be read;
make 2 for an engineering description that cannot be converted or is out of range.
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


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _eng(fw_key: str, cfg: dict, eng: dict | None) -> tuple[str, str, float, str]:
    """(engineering key, its value as text, firmware units per engineering unit, unit)
    of firmware key ``fw_key``: the user's own value from ``eng`` when given, else the
    file's value converted back."""
    name, factor, unit, per_step = fwconfig.ENG_KEYS[fw_key]
    if per_step:
        factor *= cfg["dt_us"] / 1e6
    sec, k = fw_key.split(".")
    if eng is not None:
        esec, ek = name.split(".")
        return name, repr(eng[esec][ek]), factor, unit
    return name, repr(round(cfg[sec][k] / factor, 9)), factor, unit


def bounds_error(cfg: dict, eng: dict | None = None) -> str | None:
    """The firmware's safety-bound verdict (rc_config.check_bounds, its tables
    SAFETY_BOUNDS, SAFETY_ORDER, SAFETY_PERIODS) as a message naming the engineering
    key (fwconfig.ENG_KEYS), e.g. ``safety.watchdog_s = 100000.0 out of range 0.05..5 s``;
    None when every bound holds.  ``eng``: the engineering description the config was
    made from (its values are quoted); without it the firmware values are converted
    back and the firmware key is named too."""
    rc = paths.firmware_module("rc_config")
    hit = rc.check_bounds(cfg)
    if hit is None:
        return None
    t, i = hit
    if t == rc.T_BOUNDS:
        sec, k, lo, hi = rc.SAFETY_BOUNDS[i]
        name, val, f, unit = _eng(f"{sec}.{k}", cfg, eng)
        msg = f"{name} = {val} out of range {_fmt(lo / f)}..{_fmt(hi / f)} {unit}"
    elif t == rc.T_ORDER:
        sa, ka, sb, kb, strict = rc.SAFETY_ORDER[i]
        na, va, _, unit = _eng(f"{sa}.{ka}", cfg, eng)
        nb, vb, _, _ = _eng(f"{sb}.{kb}", cfg, eng)
        msg = f"{na} = {va} must be {'<' if strict else '<='} {nb} = {vb} {unit}"
    else:
        sec, k, n = rc.SAFETY_PERIODS[i]
        name, val, f, unit = _eng(f"{sec}.{k}", cfg, eng)
        dt = cfg["dt_us"] / 1e6
        msg = (f"{name} = {val} must span at least {n} control periods "
               f"({n} x dt_s {_fmt(dt)} = {_fmt(n * dt)} s)")
    if eng is None:
        msg += f" (firmware key {rc.bounds_message(cfg, hit)})"
    return msg


def firmware_validate(cfg: dict, eng: dict | None = None) -> None:
    """Run the firmware validator under CPython; raises ValueError with its message,
    a safety bound's named by the engineering key (see :func:`bounds_error`)."""
    rc = paths.firmware_module("rc_config")
    try:
        rc.validate(cfg)
    except ValueError as e:
        hit = rc.check_bounds(cfg) if isinstance(cfg, dict) else None
        # only the validator's own verdict is translated (not an earlier error)
        if hit is None or str(e) != rc.bounds_message(cfg, hit):
            raise
        raise ValueError(bounds_error(cfg, eng)) from e
    paths.firmware_module("gainsched").GainSchedule(cfg["schedule"])
