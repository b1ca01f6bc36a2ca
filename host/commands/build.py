"""``rigloop build``: compile a firmware target with mpy-cross into a board filesystem."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.firmware_tools import paths
from rigloop.firmware_tools import build as build_lib
from rigloop.firmware_tools.build import BOARDS, BuildError, build
from rigloop.boards import keystore


def add_subparser(sub):
    p = sub.add_parser("build", help="compile a firmware target with mpy-cross into a board filesystem",
                       description=build_lib.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("target", help=", ".join(paths.TARGETS))
    p.add_argument("--board", default="stm32", help=f"board profile: {', '.join(BOARDS)} (default stm32)")
    p.add_argument("--out", type=Path, default=None, help="output directory (default build/TARGET-BOARD)")
    p.add_argument("--config", type=Path, action="append", default=[], help="config file to include (repeatable)")
    p.add_argument("--rig", default=None, help="sign with this rig's key from the key store (never created here: "
                   "rigloop flash creates it)")
    p.add_argument("--key-file", type=Path, default=None, help="sign with the key in this file")
    p.add_argument("--json", action="store_true", help="print the manifest as JSON")
    p.set_defaults(func=_do_build)


def _do_build(args) -> int:
    try:
        k = keystore.load(args.rig, args.key_file, create=False) if (args.rig or args.key_file) else None
        man = build(args.target, args.board, args.out, args.config, key=k.key if k else None,
                    key_id=k.key_id if k else 0, provision_key=False)
    except (BuildError, keystore.KeyStoreError) as e:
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
        if "signature" in man:
            print(f"signed with rig {k.rig!r}'s key id {man['signature']['key_id']}: "  # type: ignore[union-attr]
                  + ", ".join(man["signature"]["files"]))
        else:
            print("unsigned (a board holding a rig key refuses it): sign with --rig NAME or --key-file PATH")
    if man["over_budget"]:
        print(f"rigloop build: {man['total_bytes']} B exceeds the {man['board']} budget of "
              f"{man['budget_bytes']} B", file=sys.stderr)
        return 1
    return 0
