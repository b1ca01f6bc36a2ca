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

import argparse
import json
import sys
from pathlib import Path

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


def _merge(base: dict, over: dict, where: str = "") -> dict:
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
            _merge(base[k], v, f"{where}{k}.")
        else:
            base[k] = v
    return base


def firmware_validate(cfg: dict) -> None:
    """Run the firmware validator under CPython; raises ValueError with its message."""
    paths.firmware_module("rc_config").validate(cfg)
    paths.firmware_module("gainsched").GainSchedule(cfg["schedule"])


def add_subparser(sub):
    p = sub.add_parser("config", help="write or check the rig controller config file",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=["make", "check"])
    p.add_argument("file", nargs="?", type=Path, help="config file to check")
    p.add_argument("-o", "--out", type=Path, help="where to write (make); default stdout")
    p.add_argument("--from", dest="src", type=Path, help="engineering description (JSON) to convert")
    p.set_defaults(func=_do_config)


def _do_config(args) -> int:
    if args.action == "make":
        eng = fwconfig.lab_rig()
        if args.src:
            try:
                _merge(eng, json.loads(args.src.read_text()))
            except (OSError, ValueError, KeyError) as e:
                print(f"{args.src}: {e}", file=sys.stderr)
                return 2
        try:
            cfg = fwconfig.to_firmware(eng)
            firmware_validate(cfg)
        except (ValueError, KeyError) as e:
            print(f"cannot build config: {e}", file=sys.stderr)
            return 2
        text = json.dumps(cfg, indent=1, sort_keys=True) + "\n"
        if args.out:
            args.out.write_text(text)
            print(f"wrote {args.out}", file=sys.stderr)
        else:
            sys.stdout.write(text)
        return 0
    if not args.file:
        print("rigloop config check: give the file to check", file=sys.stderr)
        return 2
    try:
        cfg = json.loads(args.file.read_text())
    except OSError as e:
        print(f"{args.file}: cannot read: {e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"{args.file}: not JSON: {e}", file=sys.stderr)
        return 1
    try:
        firmware_validate(cfg)
    except (ValueError, KeyError, TypeError) as e:
        print(f"{args.file}: invalid: {e}", file=sys.stderr)
        return 1
    print(f"{args.file}: valid rig controller config (version {cfg['version']})")
    return 0
