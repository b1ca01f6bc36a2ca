"""``rigloop hil``: the HIL rig emulator lands with the issue "HIL rig emulator";
until then the subcommand says so instead of pretending."""
from __future__ import annotations

import sys


def add_subparser(sub):
    p = sub.add_parser("hil", help="HIL rig emulator (not implemented yet)",
                       description="The closed-loop HIL drill run is not implemented yet. "
                                   "The end-to-end check available now: rigloop fw check")
    p.add_argument("rest", nargs="*")
    p.set_defaults(func=_do_hil)


def _do_hil(args) -> int:
    print("rigloop hil: not implemented yet (issue 'HIL rig emulator'). "
          "Run `rigloop fw check` for the closed-loop firmware vectors.", file=sys.stderr)
    return 2
