"""``rigloop hil``: placeholder until the HIL lands (see rigloop_hil)."""
from __future__ import annotations


def add_subparser(sub):
    from rigloop_hil import cli as hil_cli
    hil_cli.add_subparser(sub)
