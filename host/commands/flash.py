"""``rigloop flash``: copy a firmware build to a MicroPython board with mpremote."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.firmware_tools import build as B
from rigloop.boards import flash as flash_lib
from rigloop.boards.flash import BOOT_MARKS, FlashError, flash


def add_subparser(sub):
    p = sub.add_parser("flash", help="copy a firmware build to a MicroPython board with mpremote",
                       description=flash_lib.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("target", help=", ".join(BOOT_MARKS))
    p.add_argument("--port", required=True, help="serial device or pyserial URL of the board")
    p.add_argument("--config", type=Path, action="append", default=[], help="config file to push (repeatable)")
    p.add_argument("--config-only", action="store_true", help="push the config files only, no code")
    p.add_argument("--board", default=None, help=f"board profile ({', '.join(B.BOARDS)}); default: from the device")
    p.add_argument("--baud", type=int, default=115200)
    p.add_argument("--dry-run", action="store_true", help="report what would be copied, write nothing")
    p.add_argument("--json", action="store_true", help="machine-readable report on stdout")
    p.set_defaults(func=_do_flash)


def _do_flash(args) -> int:
    try:
        r = flash(args.target, args.port, args.config, args.dry_run, args.board, args.config_only, args.baud)
    except (FlashError, B.BuildError) as e:
        print(f"rigloop flash: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(r, indent=1))
    else:
        d = r["device"]
        print(f"device: MicroPython {d['micropython']} (.mpy v{d['mpy_major']}.{d['mpy_minor']}), "
              f"{d['platform']} -> board profile {r['board']}")
        print(f"{'would copy' if r['dry_run'] else 'copied'} {len(r['copied'])} file(s), "
              f"{len(r['skipped'])} up to date" + (": " + ", ".join(r["copied"]) if r["copied"] else ""))
        if not r["dry_run"]:
            print(f"verified: {r['verified']}" + (f" (mismatched: {', '.join(r['mismatched'])})"
                                                  if r.get("mismatched") else ""))
            print(f"booted: {r['booted']} {r.get('boot_banner', '')}")
    if r["dry_run"]:
        return 0
    return 0 if r["verified"] and r["booted"] else 1
