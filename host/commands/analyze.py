"""``rigloop analyze``: the transmitter's window indicators over a recorded time series."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.downhole.orient import InputError
from rigloop.downhole import analyze as analyze_lib
from rigloop.downhole.analyze import CHANNELS, CLASSES, AnalyzeSettings, analyze, parse_pairs


# ------------------------------------------------------------------ CLI
def add_subparser(sub):
    p = sub.add_parser(
        "analyze", help="firmware dysfunction indicators and stick-slip severity over a recorded time series",
        description=analyze_lib.__doc__.split("\n\n")[0] + "\n\n" + analyze_lib.__doc__.split("\n\n")[1] + "\n\nexamples:\n"
        "  rigloop analyze run/downhole.npy --time t --channel bit_rpm=gyro_z --channel wob=wob "
        "--channel torque=torque \\\n      --channel acc_x=acc_x --channel acc_y=acc_y --channel acc_z=acc_z "
        "--unit bit_rpm=counts --unit wob=counts \\\n      --unit torque=counts --unit acc_x=counts "
        "--unit acc_y=counts --unit acc_z=counts --json\n"
        "  rigloop analyze run/timeseries.csv --time t_s --channel bit_rpm=rpm_bit --channel wob=wob_n "
        "--channel torque=tob_nm --window 30\n"
        "  rigloop analyze log.parquet --rate 1000 --channel bit_rpm=RPM_RAD_S --unit bit_rpm=rad/s "
        "--plot ssi.png\n"
        "  rigloop analyze log.csv --time t --time-unit ms --resample --channel bit_rpm=rpm --fail-on severe\n\n"
        "exit codes: 0 ok; 1 --fail-on class reached; 2 bad input",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", type=Path)
    p.add_argument("--channel", action="append", metavar="NAME=COLUMN",
                   help="map a column to a channel (repeat): " + ", ".join(CHANNELS) + " (NPY 2-D: column index)")
    p.add_argument("--unit", action="append", metavar="NAME=UNIT",
                   help="unit of a channel (repeat); bit_rpm rpm|rad/s|deg/s|rev/s, torque N*m|kN*m|ft*lbf, "
                        "wob N|kN|lbf, acc_* m/s2|g; any: counts (the firmware's int16 counts). "
                        "Default: rpm, N*m, N, m/s2")
    p.add_argument("--time", default=None, help="time column")
    p.add_argument("--time-unit", choices=("s", "ms", "us"), default="s", help="unit of --time (default s)")
    p.add_argument("--rate", type=float, default=None, help="sample rate in Hz when there is no time column")
    p.add_argument("--time-tol", type=float, default=0.01,
                   help="a step differing from the median step by more than this fraction is non-uniform (0.01)")
    p.add_argument("--resample", action="store_true",
                   help="interpolate non-uniform time onto a uniform grid at the median rate (else refused)")
    p.add_argument("--window", type=float, default=8.0,
                   help="analysis window, s (default 8): up to 2.048 s the nearest firmware window "
                        "(0.256/0.512/1.024/2.048 s), longer: a whole number of 2.048 s firmware windows")
    p.add_argument("--sub", choices=("auto", "lab", "field"), default="auto",
                   help="full scales of the lab or field sub (auto: field if WOB/torque exceed the lab's)")
    p.add_argument("--stuck-rpm", type=float, default=5.0,
                   help="|bit rpm| below this is stuck (also the firmware's rpm_stop; default 5)")
    p.add_argument("--on-bottom-wob", type=float, default=None,
                   help="WOB mean below this (N) is off bottom, not graded (default: lab 20 N, field 2000 N)")
    p.add_argument("--fmin", type=float, default=0.0,
                   help="lowest dominant frequency searched, Hz (default and at least 1.5 / window)")
    p.add_argument("--fmax", type=float, default=None, help="highest dominant frequency searched, Hz")
    p.add_argument("--model", type=Path, action="append", default=None,
                   help="generated classifier module (rigloop.classifier.export; repeat for formation and dysfunction): "
                        "class per window (needs the model's --window)")
    p.add_argument("--plot", type=Path, default=None, help="write a PNG: bit rpm and SSI per window, classes shaded")
    p.add_argument("--fail-on", choices=CLASSES[1:], default=None,
                   help="exit 1 if a graded window reaches this class")
    p.add_argument("--no-unit-check", action="store_true", help="skip the unit-mismatch heuristics")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.set_defaults(func=_do_analyze)


def settings_from(args) -> AnalyzeSettings:
    """The command line's options as ``AnalyzeSettings`` (InputError on a bad NAME=VALUE)."""
    return AnalyzeSettings(
        channels=parse_pairs(args.channel, "channel"), units=parse_pairs(args.unit, "unit"), time=args.time,
        time_unit=args.time_unit, rate=args.rate, time_tol=args.time_tol, resample=args.resample,
        window_s=args.window, sub=args.sub, stuck_rpm=args.stuck_rpm, on_bottom_wob_n=args.on_bottom_wob,
        fmin_hz=args.fmin, fmax_hz=args.fmax, models=list(args.model or []), plot=args.plot,
        unit_check=not args.no_unit_check, progress=not args.no_progress)


def _do_analyze(args) -> int:
    try:
        r = analyze(args.file, settings_from(args))
    except InputError as e:
        print(f"rigloop analyze: {e}", file=sys.stderr)
        return 2
    s = r["summary"]
    fail = (args.fail_on is not None and s["worst_class"] is not None
            and CLASSES.index(s["worst_class"]) >= CLASSES.index(args.fail_on))
    if args.json:
        print(json.dumps(r))
        return 1 if fail else 0
    for wmsg in r["warnings"]:
        print(f"rigloop analyze: warning: {wmsg}", file=sys.stderr)
    fw = r["firmware"]
    print(f"{r['file']}: {r['samples']} samples, {r['duration_s']} s at {r['rate_hz']} Hz; "
          f"{s['windows']} windows of {r['window']['used_s']} s ({fw['sub']} sub"
          + (f", resampled {fw['resampled_from_hz']} Hz -> 2000 Hz" if fw["resampled_from_hz"] else "") + ")")
    print("  window    t0      ssi  class     stuck  f_dom Hz")
    for w in r["windows"]:
        print(f"  {w['i']:5d} {w['t0_s']:8.2f} {('%.3f' % w['ssi']) if w['ssi'] is not None else '   -':>8}  "
              f"{w['class'] or '-':9s} {('%.2f' % w['stuck_fraction']) if w['stuck_fraction'] is not None else '-':>5}"
              f"  {w['dominant_freq_hz'] if w['dominant_freq_hz'] is not None else '-'}")
    sf = s["severity_fraction"]
    print(f"  summary: SSI mean {s['ssi_mean']}, max {s['ssi_max']}; worst {s['worst_class']}; "
          + ", ".join(f"{k} {v}" for k, v in sf.items()))
    print(f"  dominant frequency: median {s['dominant_freq_hz_median']} Hz, record {s['dominant_freq_hz_record']} Hz;"
          f" stuck fraction {s['stuck_fraction']}")
    for k, v in r["missing"].items():
        print(f"  {k}: absent ({v})")
    if r.get("plot"):
        print(f"  wrote {r['plot']}")
    return 1 if fail else 0
