"""``rigloop decode``: short-hop, tool-bus and uplink captures to records."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.downhole import decode
from rigloop.downhole.decode import InputError, Output, decode_file, detect_layer, follow


def add_subparser(sub):
    p = sub.add_parser(
        "decode", help="decode a short-hop, tool-bus or uplink capture (or a live port)",
        description=decode.__doc__.split("\n\n")[0] + "\n\nexamples:\n"
        "  rigloop decode capture.wav --json                 short-hop samples -> packages\n"
        "  rigloop decode tx_uart.bin --out packages.csv --format csv\n"
        "  rigloop decode toolbus.asc                        tool-bus CAN log through toolbus.dbc\n"
        "  rigloop decode uplink.bits --bit-rate 10 --json   MWD uplink words\n"
        "  rigloop decode --follow --port /dev/ttyUSB0       live serial bytes\n"
        "  rigloop decode --follow --interface socketcan --channel can0",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", nargs="?", type=Path, help="capture file (omit with --follow)")
    p.add_argument("--layer", choices=["auto", "samples", "bytes", "can", "uplink"], default="auto")
    p.add_argument("--rate", type=float, default=None, help="sample rate of a samples capture, Hz "
                   "(default: the WAV header, else 8000; a carrier off 2 kHz is detected)")
    p.add_argument("--column", default=None, help="CSV column holding the samples")
    p.add_argument("--bit-rate", type=float, default=10.0, help="uplink bit rate for timestamps, bit/s")
    p.add_argument("--packed", action="store_true", help="uplink bits packed in bytes, MSB first")
    p.add_argument("--rig", choices=["lab", "field"], default="lab", help="uplink value scales")
    p.add_argument("--format", choices=["jsonl", "csv"], default="jsonl", help="record format")
    p.add_argument("--out", type=Path, default=None, help="write records here instead of stdout")
    p.add_argument("--json", action="store_true", help="print the statistics summary as the last stdout line")
    p.add_argument("--follow", action="store_true", help="decode live from --port or --interface/--channel")
    p.add_argument("--port", default=None, help="pyserial URL for --follow (bytes layer)")
    p.add_argument("--baud", type=int, default=115200)
    p.add_argument("--interface", default=None, help="python-can interface for --follow")
    p.add_argument("--channel", default=None, help="python-can channel for --follow")
    p.add_argument("--duration", type=float, default=None, help="stop --follow after this many seconds")
    p.set_defaults(func=_do_decode)


def _do_decode(args) -> int:
    out = Output(args.format, args.out)
    try:
        if args.follow:
            if args.file is not None or not (args.port or (args.interface and args.channel)):
                raise InputError("--follow needs --port URL or --interface I --channel C, and no file")
            st = follow(out.write, port=args.port, baud=args.baud, interface=args.interface,
                        channel=args.channel, duration=args.duration)
        else:
            if args.file is None:
                raise InputError("give a capture file, or --follow")
            if not args.file.is_file():
                raise InputError(f"{args.file}: no such file")
            layer = detect_layer(args.file) if args.layer == "auto" else args.layer
            st = decode_file(args.file, layer, out.write, rate=args.rate, column=args.column,
                             bit_rate=args.bit_rate, packed=args.packed, rig=args.rig)
    except InputError as e:
        print(f"rigloop decode: {e}", file=sys.stderr)
        return 2
    finally:
        out.close()
    st["records"] = out.n
    summary = {"stats": st}
    if args.json:
        print(json.dumps(summary))
    else:
        print("rigloop decode: " + ", ".join(f"{k} {v}" for k, v in st.items()), file=sys.stderr)
    return 0
