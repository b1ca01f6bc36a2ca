"""``rigloop build``: compile a firmware target with mpy-cross into a board filesystem."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.firmware_tools import paths
from rigloop.firmware_tools import build as build_lib
from rigloop.firmware_tools.build import BOARDS, BuildError, build


def add_subparser(sub):
    p = sub.add_parser("build", help="compile a firmware target with mpy-cross into a board filesystem",
                       description=build_lib.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("target", help=", ".join(paths.TARGETS))
    p.add_argument("--board", default="stm32", help=f"board profile: {', '.join(BOARDS)} (default stm32)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default build/TARGET-BOARD)")
    p.add_argument("--config", type=Path, action="append", default=[], help="config file to include (repeatable)")
    p.add_argument("--json", action="store_true", help="print the manifest as JSON")
    p.set_defaults(func=_do_build)


def _do_build(args) -> int:
    try:
        man = build(args.target, args.board, args.out, args.config)
    except BuildError as e:
        print(f"rigloop build: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(man, indent=1))
    else:
        for f in man["files"]:
            print(f"  {f['path']:32s} {f['bytes']:7d} B  {f['sha256'][:12]}" + (f"  mpy v{f['mpy_major']}"
                                                                                if "mpy_major" in f else ""))
        print(f"{man['target']} for {man['board']}: {man['total_bytes']} B of {man['budget_bytes']} B "
              f"({man['budget_used_pct']} %) in {man['out']}, firmware {man['firmware_version']} "
              f"commit {man['commit']}")
    if man["over_budget"]:
        print(f"rigloop build: {man['total_bytes']} B exceeds the {man['board']} budget of "
              f"{man['budget_bytes']} B", file=sys.stderr)
        return 1
    return 0
