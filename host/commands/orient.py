"""``rigloop orient``: bit orientation from an IMU log."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.downhole import marg as M
from rigloop.downhole import orient as orient_lib
from rigloop.downhole.orient import ACC_UNITS, GYRO_UNITS, InputError, MAG_UNITS, orient


def settings_from(args) -> M.MargSettings:
    """The filter settings of the command line (unchecked; ``orient`` checks them)."""
    try:
        t = tuple(float(x) for x in args.thresholds.split(","))
    except ValueError:
        t = ()
    if len(t) != 2:
        raise InputError("--thresholds needs two numbers, e.g. 0.1,0.2")
    s = M.MargSettings(frame=args.frame, acc_gain=args.acc_gain, acc_gain_fixed=args.acc_gain_fixed,
                       mag_gain=args.mag_gain, adaptive=not args.no_adaptive, adaptive_thresholds=t,
                       lerp_threshold=args.lerp_threshold, use_mag=bool(args.mag) and not args.no_mag,
                       big_dt=args.big_dt, bias_estimation=not args.no_bias_estimation,
                       mag_ref_ut=args.mag_ref, acc_range=args.acc_range if args.acc_range else float("inf"),
                       sensor_radius_m=args.sensor_radius)
    return s                              # checked by orient()


def add_subparser(sub):
    p = sub.add_parser(
        "orient", help="inclination, azimuth and toolface from an IMU log (MARG complementary filter)",
        description=orient_lib.__doc__.split("\n\n")[0] + "\n\nexamples:\n"
        "  rigloop orient imu.csv --gyro gx,gy,gz --acc ax,ay,az --mag mx,my,mz --time t --frame ned --out o.csv\n"
        "  rigloop orient imu.npy --time 0 --gyro 1,2,3 --acc 4,5,6 --mag 7,8,9 --gyro-unit deg/s --json\n"
        "  rigloop orient log.parquet --gyro wx,wy,wz --acc fx,fy,fz --rate 1000 --no-mag --frame enu",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("file", type=Path)
    p.add_argument("--gyro", required=True, help="three gyro columns (names; indexes for NPY)")
    p.add_argument("--acc", required=True, help="three accelerometer columns")
    p.add_argument("--mag", default=None, help="three magnetometer columns (omit: no heading)")
    p.add_argument("--time", default=None, help="time column, seconds")
    p.add_argument("--rate", type=float, default=None, help="sample rate in Hz when there is no time column")
    p.add_argument("--gyro-unit", choices=list(GYRO_UNITS), default="rad/s")
    p.add_argument("--acc-unit", choices=list(ACC_UNITS), default="m/s2")
    p.add_argument("--mag-unit", choices=list(MAG_UNITS), default="uT")
    p.add_argument("--frame", choices=["ned", "enu"], default="ned", help="earth frame of q (default ned)")
    p.add_argument("--out", type=Path, default=None, help="write the per-sample CSV here")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    g = p.add_argument_group("filter settings (thesis defaults)")
    g.add_argument("--acc-gain", type=float, default=0.001, help="adaptive accelerometer gain (default 0.001)")
    g.add_argument("--acc-gain-fixed", type=float, default=0.001, help="accelerometer gain without adaptation")
    g.add_argument("--mag-gain", type=float, default=0.01, help="magnetometer gain (default 0.01)")
    g.add_argument("--no-adaptive", action="store_true", help="fixed accelerometer gain")
    g.add_argument("--thresholds", default="0.1,0.2", help="adaptive gain error thresholds (default 0.1,0.2)")
    g.add_argument("--lerp-threshold", type=float, default=0.9, help="LERP above, SLERP below (default 0.9)")
    g.add_argument("--big-dt", type=float, default=0.01, help="largest time step before a re-init, s (0.01)")
    g.add_argument("--no-mag", action="store_true", help="ignore the magnetometer")
    g.add_argument("--no-bias-estimation", action="store_true", help="no gyro bias estimation while still")
    g.add_argument("--mag-ref", type=float, default=0.0, help="reference |B| in uT (default: the first sample)")
    g.add_argument("--acc-range", type=float, default=0.0, help="accelerometer full scale, m/s2 (saturation)")
    g.add_argument("--sensor-radius", type=float, default=0.0,
                   help="accelerometer off the tool axis along x, m: centripetal compensation")
    g.add_argument("--declination", type=float, default=0.0, help="add to azimuth for true north, degrees")
    p.set_defaults(func=_do_orient)


def _do_orient(args) -> int:
    try:
        r = orient(args.file, args.gyro, args.acc, settings_from(args), mag=args.mag, time_col=args.time,
                   rate=args.rate, gyro_unit=args.gyro_unit, acc_unit=args.acc_unit, mag_unit=args.mag_unit,
                   out=args.out, declination=args.declination)
    except InputError as e:
        print(f"rigloop orient: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(r))
        return 0
    f = r["final"]
    print(f"{r['file']}: {r['samples']} samples, {r['duration_s']} s at {r['rate_hz']} Hz ({r['frame']}, "
          f"{r['kernel']} kernel, {r['wall_s']} s: {r['realtime_factor']}x real time)")
    print(f"  final: inclination {f['inclination_deg']} deg, azimuth {f['azimuth_deg']} deg "
          f"({r['azimuth_reference']}), toolface {f['toolface_deg']} deg")
    print("  status: " + ", ".join(f"{k} {v}" for k, v in r["status"].items()))
    if r["out"]:
        print(f"  wrote {r['out']}")
    return 0
