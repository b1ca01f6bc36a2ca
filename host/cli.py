"""The ``rigloop`` command line.  One module per subcommand (``add_subparser`` +
``_do_x``), as in cantools.  Exit codes: 0 ok, 1 the thing checked failed, 2 usage or
input error."""
from __future__ import annotations

import argparse
import sys

from rigloop import __version__


def build_parser() -> argparse.ArgumentParser:
    from rigloop.firmware_tools import build
    from rigloop.boards import flash
    from rigloop.firmware_tools import fwcheck
    from rigloop.firmware_tools import codegen as gen_msgs
    from rigloop.firmware_tools import config as config_cmd
    from rigloop.commands import hil as hil_cmd
    from rigloop.control import sysid
    from rigloop.boards import vboard as vboard_cmd
    from rigloop.control import tune
    from rigloop.downhole import decode
    from rigloop.downhole import link_ber as link_cmd
    from rigloop.downhole import orient as orient_cmd
    from rigloop.classifier import train
    from rigloop.downhole import analyze
    from rigloop.classifier import dataset
    p = argparse.ArgumentParser(
        prog="rigloop",
        description="Firmware and host tools for autonomous drilling.\n\n"
                    "examples:\n  rigloop hil run            drill the default rock column with the rig controller in the loop\n"
                    "  rigloop fw check --json    mpy-cross sizes, MicroPython/CPython parity, heap and speed\n"
                    "  rigloop config make -o rig_config.json\n"
                    "  rigloop hil run downhole   dysfunctions reported to surface over the short hop and the uplink\n"
                    "  rigloop decode run/shorthop.wav --json\n"
                    "  rigloop orient imu.npy --time 0 --gyro 1,2,3 --acc 4,5,6 --mag 7,8,9 --json\n"
                    "  rigloop dataset --out data/c1   labelled feature windows from HIL runs (parallel, or Dask)\n"
                    "  rigloop train --json         train and evaluate the on-bit classifiers on held-out runs",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"rigloop {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for m in (hil_cmd, build, flash, vboard_cmd, fwcheck, config_cmd, gen_msgs, tune, sysid, decode, link_cmd, orient_cmd, train):
        m.add_subparser(sub)
    analyze.add_subparser(sub)
    dataset.add_subparser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    p = build_parser()
    args = p.parse_args(argv)
    if not getattr(args, "func", None):
        p.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
