"""``rigloop sysid``: system identification from a logged experiment."""
from __future__ import annotations

from pathlib import Path
import argparse
import math
import json
import sys

from rigloop.control import sysid
from rigloop.control.sysid import DEFAULT_LAGS, SysidError, identify, plot, print_human


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: must be > 0")
    return v


def add_subparser(sub):
    p = sub.add_parser("sysid", help="system identification: FOPDT/SOPDT/ARX/TF from logged input and output",
                       description=sysid.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", type=Path, help="CSV, Parquet, HIL timeseries.csv, or a CAN log (.log/.asc/.blf)")
    p.add_argument("--input", required=True, help="input column (CAN: Message.Signal, e.g. DrawworksCmd.VelocityCmd)")
    p.add_argument("--output", required=True, help="output column (CAN: e.g. CtrlMeas.Wob)")
    p.add_argument("--time", default=None, help="time column in s (e.g. t_s of the HIL log)")
    p.add_argument("--ts", type=_positive, default=None,
                   help="sampling period in s: of uniform rows without --time, else the resampling period")
    p.add_argument("--model", default=None, help="fopdt | sopdt | arx:NA,NB,NK | tf:NP,NZ")
    p.add_argument("--delay", default="auto", help="dead time in s (fixed) or auto (estimated; default)")
    p.add_argument("--max-delay", type=_positive, default=None,
                   help="delay search bound in s (default a quarter of the estimation record)")
    p.add_argument("--estimate", default=None, metavar="A:B", help="estimation samples (default all)")
    p.add_argument("--validate", default=None, metavar="A:B", help="validation samples (default the estimation ones)")
    p.add_argument("--detrend", default="none", choices=("none", "mean", "linear"),
                   help="remove the estimation range's mean or line from the record (default none)")
    p.add_argument("--order-search", default=None, metavar="arx:NA1-NA2,NB1-NB2,NK1-NK2",
                   help="rank ARX orders by AIC (fits the best one unless --model is given)")
    p.add_argument("--init", default="estimate", choices=("zero", "estimate"),
                   help="simulation initial conditions: zero (at rest) or estimate (default)")
    p.add_argument("--operating-point", nargs="+", action="extend", default=[], metavar="KEY=VALUE",
                   help="tags stored in the model JSON, e.g. depth=0.15 (or wob=150, as rigloop tune "
                        "schedules on) layer=sandstone")
    p.add_argument("--lags", type=int, default=DEFAULT_LAGS, help=f"lags of the residual tests (default {DEFAULT_LAGS})")
    p.add_argument("--min-fit", type=float, default=None, metavar="PERCENT", help="exit 1 if the validation fit is below")
    p.add_argument("--dropna", action="store_true", help="drop samples with NaN/empty values instead of failing")
    p.add_argument("--dbc", type=Path, default=None, help="DBC for CAN logs (default the rig's firmware/lib/rig.dbc)")
    p.add_argument("--format", default=None, choices=("csv", "parquet", "can"), help="override detection by file name")
    p.add_argument("--max-nfev", type=int, default=None, help="evaluation budget of the nonlinear fit")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="write the validation plots")
    p.add_argument("--json", action="store_true", help="print the model as JSON on stdout")
    p.add_argument("--out", type=Path, default=None, metavar="MODEL.json", help="write the model JSON to a file")
    p.set_defaults(func=_do_sysid)


def _do_sysid(args) -> int:
    try:
        if args.lags < 1:
            raise SysidError(f"--lags {args.lags}: give at least 1")
        res = identify(args.file, args.input, args.output, args.model, time=args.time, ts=args.ts, delay=args.delay,
                       max_delay=args.max_delay, estimate=args.estimate, validate=args.validate,
                       detrend_method=args.detrend, order=args.order_search, init=args.init,
                       operating_point=args.operating_point, dropna=args.dropna, lags=args.lags, dbc=args.dbc,
                       fmt=args.format, max_nfev=args.max_nfev)
        text = json.dumps(res.doc, indent=1)
        if args.out:
            try:
                args.out.write_text(text + "\n")
            except OSError as e:
                raise SysidError(f"--out {args.out}: cannot write: {e.strerror}") from None
        if args.plot:
            try:
                plot(res, args.plot)
            except OSError as e:
                raise SysidError(f"--plot {args.plot}: cannot write: {e.strerror}") from None
    except SysidError as e:
        print(f"rigloop sysid: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(text)
    else:
        print_human(res.doc)
    for w in res.doc["warnings"]:
        if args.json:
            print(f"rigloop sysid: warning: {w}", file=sys.stderr)
    fp = res.doc["fit_percent"]
    if args.min_fit is not None and (fp is None or fp < args.min_fit):
        print(f"rigloop sysid: validation fit {'none' if fp is None else f'{fp:.2f} %'} is below --min-fit "
              f"{args.min_fit:g} %", file=sys.stderr)
        return 1
    return 0
