"""``rigloop tune``: PID gains and the WOB gain-schedule file from identified models."""
from __future__ import annotations

from pathlib import Path
import argparse
import json
import sys

from rigloop.control import tune
from rigloop.control.tune import CONTROLLERS, RULES, TuneError, actuator_from_rig, plot, run, table, write_schedule


def add_subparser(sub):
    p = sub.add_parser("tune", help="PID tuning (SIMC/IMC/lambda) and the WOB gain-schedule file from models",
                       description=tune.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("models", nargs="+", type=Path, metavar="MODEL.json", help="model files from rigloop sysid --out")
    p.add_argument("--rule", choices=RULES, default="simc", help="tuning rule (default simc)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--tau-c", type=float, default=None, metavar="SECONDS",
                   help="closed-loop time constant tau_c (lambda for imc/lambda), s")
    g.add_argument("--tau-c-factor", type=float, default=None, metavar="F", help="tau_c = F * theta")
    g.add_argument("--ms-target", type=float, default=None, metavar="MS",
                   help="choose tau_c per point so that Ms equals this (<= --ms-max): equal robustness everywhere")
    p.add_argument("--controller", choices=CONTROLLERS, default="pi", help="pi or pid (default pi)")
    p.add_argument("--ms-max", type=float, default=1.7, help="requirement Ms <= this (default 1.7)")
    p.add_argument("--tf-s", type=float, default=0.05, help="derivative filter time constant, s (default 0.05)")
    p.add_argument("--dt", type=float, default=0.01, help="control period of the firmware, s (default 0.01)")
    p.add_argument("--schedule-out", type=Path, default=None, metavar="FILE",
                   help="write the gain-schedule file (e.g. wob_schedule.json) if every point passes")
    p.add_argument("--force", action="store_true", help="write --schedule-out even if a point fails (exit is still 1)")
    p.add_argument("--plot", type=Path, default=None, metavar="OUT.png", help="Bode, |S| and step plots")
    p.add_argument("--json", action="store_true", help="machine-readable result on stdout")
    p.add_argument("--step-n", type=float, default=None, metavar="N",
                   help="also predict a set-point step of N newtons through the firmware's slew limit and "
                        "saturation (points[].step_actuated); negative for a decrease")
    p.add_argument("--slew-m-s2", type=float, default=None, metavar="A",
                   help="command slew limit for --step-n, m/s^2 (default the lab rig's limits.accel_max_m_s2)")
    p.add_argument("--u-max-m-s", type=float, default=None, metavar="V",
                   help="command saturation for --step-n, m/s (default the lab rig's limits.vel_max_m_s)")
    p.add_argument("--u0-m-s", type=float, default=0.0, metavar="V",
                   help="steady command at the operating point for --step-n, m/s (about the ROP; default 0)")
    p.add_argument("--robust-at", action="append", default=None, metavar="KEY=VALUE",
                   help="add a breakpoint here holding the tuned gains that meet the requirement on every "
                        "model (the smallest worst-case Ms): for rock or depths with no usable model, so the "
                        "schedule does not carry the nearest point's gains into them; repeatable")
    p.add_argument("--at", action="append", default=None, metavar="KEY=VALUE",
                   help="operating point per model file, in order (depth=M or wob=N); overrides the files'")
    p.set_defaults(func=_do_tune)


def _do_tune(args) -> int:
    try:
        act = None
        if args.step_n is not None:
            act = actuator_from_rig(args.step_n, args.dt, args.u0_m_s, accel_m_s2=args.slew_m_s2,
                                    u_max_m_s=args.u_max_m_s)
        elif args.slew_m_s2 is not None or args.u_max_m_s is not None or args.u0_m_s != 0.0:
            raise TuneError("--slew-m-s2, --u-max-m-s and --u0-m-s describe the --step-n prediction: give --step-n")
        res = run(args.models, args.rule, args.controller, args.tau_c, args.tau_c_factor, args.ms_max,
                  args.tf_s, args.dt, args.at, args.ms_target, act, args.robust_at)
        written = None
        if args.schedule_out and (res["ok"] or args.force) and not res["firmware_error"]:
            write_schedule(args.schedule_out, res, forced=not res["ok"])
            written = str(args.schedule_out)
        if args.plot:
            plot(res, args.plot)
    except TuneError as e:
        print(f"rigloop tune: {e}", file=sys.stderr)
        return 2
    res["schedule_file"] = written
    if args.json:
        print(json.dumps(res, indent=1))
    else:
        print(table(res))
        if written:
            print(f"schedule written to {written} ({len(res['schedule']['x'])} breakpoints, {res['variable']})")
    if res["firmware_error"]:
        print(f"rigloop tune: {res['firmware_error']}"
              + (f"; nothing written to {args.schedule_out}" if args.schedule_out else ""), file=sys.stderr)
        return 2
    if not res["ok"]:
        bad = [p for p in res["points"] if not p["ok"]]
        what = (f"nothing written to {args.schedule_out}; --force writes it anyway" if args.schedule_out and not written
                else ("written anyway (--force)" if written else "no schedule requested"))
        print(f"rigloop tune: {len(bad)} of {len(res['points'])} points fail the requirement "
              f"(Ms <= {res['ms_max']:g}, stable): {what}", file=sys.stderr)
        return 1
    return 0
