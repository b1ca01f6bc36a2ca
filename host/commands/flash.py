"""``rigloop flash``: copy a firmware build to a MicroPython board with mpremote."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.firmware_tools import build as B
from rigloop.boards import flash as flash_lib
from rigloop.boards import keystore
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
    k = p.add_argument_group("rig key (provisioned over the REPL only; docs/security.md)")
    k.add_argument("--rig", default=None, help=f"the rig's name in the key store (default {keystore.DEFAULT_RIG!r}; "
                   "its key is created if missing)")
    k.add_argument("--key-file", type=Path, default=None, help="a key file instead of the key store's "
                   "(created if missing)")
    k.add_argument("--rotate-key", action="store_true", help="make a new key (next key id) and provision it; "
                   "the previous key is kept as FILE.prev")
    k.add_argument("--test-key", action="store_true", help="provision the HIL's public test key (bench and "
                   "virtual boards only, never a real rig)")
    p.add_argument("--bundle", type=Path, default=None, help="flash this signed build (rigloop build --rig) as it "
                   "is instead of building")
    p.add_argument("--dry-run", action="store_true", help="report what would be copied, write nothing")
    p.add_argument("--json", action="store_true", help="machine-readable report on stdout")
    p.set_defaults(func=_do_flash)


def _key(args) -> keystore.RigKey:
    if args.test_key:
        if args.rig or args.key_file or args.rotate_key:
            raise keystore.KeyStoreError("--test-key is the fixed HIL key: not with --rig, --key-file or --rotate-key")
        return keystore.hil_test_key()
    if args.rotate_key and args.config_only:
        raise keystore.KeyStoreError("--rotate-key re-signs the whole bundle: flash without --config-only")
    k = keystore.load(args.rig, args.key_file)
    if k.created:
        print(f"rigloop flash: created a new key for rig {k.rig!r} (key id 0) in {k.path}; keep it private - "
              "every console that commands this rig needs it", file=sys.stderr)
    if args.rotate_key and not args.dry_run:
        k = keystore.rotate(k)
        print(f"rigloop flash: rotated the key of rig {k.rig!r}: key id {k.previous_id} -> {k.key_id} "
              f"(the previous key is kept in {k.path}.prev); consoles need the new key", file=sys.stderr)
    return k


def _do_flash(args) -> int:
    try:
        key = _key(args)
        r = flash(args.target, args.port, args.config, args.dry_run, args.board, args.config_only, args.baud,
                  key=key, bundle=args.bundle)
    except keystore.KeyStoreError as e:
        print(f"rigloop flash: {e}", file=sys.stderr)
        return 2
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
        if r["key"]:
            k = r["key"]
            print(f"key: rig {k['rig']!r} key id {k['key_id']}" + (" (HIL test key)" if k["test_key"] else "")
                  + (", provisioned" if k["provisioned"] else ", already on the board"))
        v = r["verification"]
        if v:
            print("board's check of the new bundle: " + (
                f"ok, {'signed with key id ' + str(v['key_id']) if v['signed'] else 'unsigned'}, "
                f"{v['files_verified']} files, configs {v['configs'] or 'none'}" if v["ok"]
                else f"REFUSED: {v['refused']}"))
        if not r["dry_run"]:
            if "refused" in r:
                print(f"rigloop flash: {r['refused']}", file=sys.stderr)
                print(f"previous firmware booted: {r['previous_booted']} {r.get('boot_banner', '')}")
            else:
                print(f"verified: {r['verified']}" + (f" (mismatched: {', '.join(r['mismatched'])})"
                                                      if r.get("mismatched") else ""))
                print(f"booted: {r['booted']} {r.get('boot_banner', '')}")
                for prob in r.get("boot_problems", []):
                    print(f"rigloop flash: {prob}", file=sys.stderr)
    if r["dry_run"]:
        return 0
    return 0 if r["verified"] and r["booted"] else 1
