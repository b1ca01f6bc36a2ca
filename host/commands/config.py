"""``rigloop config``: write or check the rig controller's config file."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.firmware_tools import fwconfig
from rigloop.firmware_tools import config
from rigloop.firmware_tools.config import merge, firmware_validate


def add_subparser(sub):
    p = sub.add_parser("config", help="write or check the rig controller config file",
                       description=config.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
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
                merge(eng, json.loads(args.src.read_text()))
            except (OSError, ValueError, KeyError) as e:
                print(f"{args.src}: {e}", file=sys.stderr)
                return 2
        try:
            cfg = fwconfig.to_firmware(eng)
            firmware_validate(cfg, eng)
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
