"""``rigloop gen``: regenerate the firmware files that come from a single source."""
from __future__ import annotations

from pathlib import Path
import argparse
import sys

from rigloop.firmware_tools import paths
from rigloop.firmware_tools.codegen import GENERATED, render, target_file


def add_subparser(sub):
    p = sub.add_parser("gen", help="generate firmware files from their single sources",
                       description="Generate firmware files from their single sources.\n\n"
                                   "examples:\n  rigloop gen msgs\n  rigloop gen defaults --check\n"
                                   "  rigloop gen filters --check",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("what", choices=["msgs", "defaults", "filters", "layout"],
                   help="msgs: rig_msgs.py, tool_msgs.py and sh_msgs.py (firmware/lib) from rig.dbc, "
                        "toolbus.dbc and shorthop.dbc; defaults: firmware/rig_controller/rc_defaults.py "
                        "from rigloop.firmware_tools.fwconfig.lab_rig(); filters: firmware/shorthop_tx/tx_coeffs.py "
                        "(the transmitter's conditioning filters, designed with SciPy); layout: "
                        "firmware/shorthop_tx/tx_layout.py (the classifier feature layout's schema hash)")
    p.add_argument("--check", action="store_true", help="exit 1 if the file is out of date, write nothing")
    p.add_argument("--dbc", type=Path, default=None, help="msgs: only this DBC (named rig.dbc, toolbus.dbc or shorthop.dbc; default: all three)")
    p.set_defaults(func=_do_gen)


def _do_gen(args) -> int:
    if args.what == "filters":  # tx conditioning filters and tables (rigloop.firmware_tools.filter_design)
        from rigloop.firmware_tools import filter_design as dsp_design
        return dsp_design.do_gen(check=args.check)
    if args.what == "layout":
        from rigloop.classifier import dataset
        src = "the transmitter front end's feature names (rigloop.classifier.dataset.schema_hash)"
        text, tgt = dataset.render_layout(), paths.firmware_root() / "shorthop_tx" / "tx_layout.py"
        return _write_or_check([(src, text, tgt)], args)
    if args.what == "defaults":
        from rigloop.firmware_tools import fwconfig
        src = "rigloop.firmware_tools.fwconfig.lab_rig()"
        text = fwconfig.render_defaults(fwconfig.to_firmware(fwconfig.lab_rig()))
        tgt = fwconfig.defaults_file()
    else:
        # every DBC in firmware/lib, or the one given (which must have a known target name)
        lib = paths.firmware_root() / "lib"
        dbcs = [args.dbc] if args.dbc else [lib / n for n in GENERATED]
        jobs = []
        for dbc in dbcs:
            if dbc.name not in GENERATED:
                print(f"rigloop gen msgs: {dbc}: unknown DBC name; expected one of "
                      f"{', '.join(GENERATED)}", file=sys.stderr)
                return 2
            jobs.append((str(dbc), render(dbc), target_file(dbc.name)))
        return _write_or_check(jobs, args)
    return _write_or_check([(src, text, tgt)], args)


def _write_or_check(jobs, args) -> int:
    stale = 0
    for src, text, tgt in jobs:
        if args.check:
            cur = tgt.read_text() if tgt.exists() else ""
            if cur != text:
                print(f"{tgt} is out of date with {src}: run `rigloop gen {args.what}`", file=sys.stderr)
                stale += 1
            else:
                print(f"{tgt} matches {src}")
            continue
        tgt.write_text(text)
        print(f"wrote {tgt}")
    return 1 if stale else 0
