"""``rigloop hil``: the HIL rig emulator with the rig controller in the loop.

examples::

    rigloop hil run                                  # default scenario, CPython firmware, lockstep
    rigloop hil run --firmware micropython --json    # the same on the MicroPython virtual board
    rigloop hil run --firmware micropython --port socket://127.0.0.1:PORT   # on a flashed `rigloop vboard`
    rigloop hil run estop --out runs/estop           # a bundled fault scenario, with outputs
    rigloop hil run my.toml --transport serial --realtime
    rigloop hil run --interface socketcan --channel vcan0     # firmware on CPython over a real CAN bus
    rigloop hil serve --port /dev/ttyACM0            # a real board on serial, real time
    rigloop hil serve --interface pcan --channel PCAN_USBBUS1 --bitrate 500000
    rigloop hil scenarios                            # list the bundled scenarios
    rigloop hil campaign --runs 200 --seed 1         # Monte Carlo safety campaign, invariants on every run
    rigloop hil check my.toml                        # schema check only
    rigloop hil evaluate --json                      # the MSE auto-driller against fixed parameters and
                                                     # a brute-force optimum on the default column and two others
    rigloop hil evaluate column_hard --plot eval.png # one column, with the thesis fig. 4.9 plot

Exit codes: 0 the run ended as the scenario expects: exactly the faults its
``expect_faults`` names (none by default - any other fault, or a missing one, fails)
and its ``expect`` outcome (target reached; safe state reached; auto sequence done;
every dysfunction change reported to surface in time for ``expect = "downhole"``), no
twist-off; 1 it did not (a wrong or missing fault, twist-off, a link error during the
run, target missed - the reasons go to stderr); 2 usage or input error
(bad scenario or option, unknown interface, unreachable port, a board that never
answers or a virtual board that does not boot - nothing was run).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def add_subparser(sub):
    p = sub.add_parser("hil", help="HIL rig emulator: drill a scenario with the firmware in the loop",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    hs = p.add_subparsers(dest="hil_command", metavar="ACTION")

    def common(q, board: bool):
        q.add_argument("scenario", nargs="?", default=None,
                       help="bundled scenario name or TOML file (default: default)")
        q.add_argument("--transport", choices=("can", "serial"), default=None,
                       help="how the firmware is attached (default: can for cpython, serial otherwise)")
        q.add_argument("--interface", default="virtual",
                       help="python-can interface for --transport can (virtual, socketcan, slcan, pcan, ...)")
        q.add_argument("--channel", default=None, help="python-can channel (e.g. vcan0, /dev/ttyACM0@115200)")
        q.add_argument("--bitrate", type=int, default=None, help="CAN bit rate for real interfaces")
        q.add_argument("--out", type=Path, default=None,
                       help="write timeseries.csv, bus.log (candump), summary.json and plot.png here")
        q.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
        q.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
        q.add_argument("--duration", type=float, default=None, help="override the scenario's duration_s")
        q.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
        if board:
            q.add_argument("--port", default=None,
                           help="the board's serial port or pyserial URL (implies --transport serial)")
            q.add_argument("--wait", type=float, default=30.0,
                           help="seconds to wait for the board's first command before giving up (default 30)")
        else:
            q.add_argument("--firmware", choices=("cpython", "micropython"), default="cpython",
                           help="cpython: in-process (default); micropython: the virtual board (Node)")
            q.add_argument("--realtime", action="store_true", help="pace to the wall clock, report jitter")
            q.add_argument("--port", default=None,
                           help="with --firmware micropython: the UART of a running, flashed virtual board "
                                "(rigloop vboard prints it), instead of starting one")

    common(hs.add_parser("run", help="run a scenario (lockstep by default)", description=__doc__,
                         formatter_class=argparse.RawDescriptionHelpFormatter), board=False)
    common(hs.add_parser("serve", help="real time with a real board on CAN or serial (the board runs "
                                       "its own clock)"), board=True)
    e = hs.add_parser("evaluate", help="compare drilling strategies (fixed, optimiser, optimiser_downhole, "
                                       "brute_force) on the same rock columns and seeds",
                      description=EVALUATE_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    e.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="bundled scenario names or TOML files (default: " + ", ".join(DEFAULT_COLUMNS) + ")")
    e.add_argument("--strategies", default=",".join(("fixed", "optimiser", "optimiser_downhole", "brute_force")),
                   help="comma-separated subset of the strategies (default: all four)")
    e.add_argument("--workers", type=int, default=None, help="worker processes (default: the CPU count)")
    e.add_argument("--plot", type=Path, default=None, help="write the selected WOB/RPM plot (PNG) here")
    e.add_argument("--out", type=Path, default=None, help="write evaluation.json (with the 1 Hz traces) here")
    e.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    e.set_defaults(evaluate=True)
    k = hs.add_parser("campaign", help="Monte Carlo safety campaign: N seeded runs with faults, invariants "
                                       "checked on every run", description=CAMPAIGN_HELP,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    k.add_argument("--runs", type=int, default=200, help="number of runs (default 200)")
    k.add_argument("--seed", type=int, default=1, help="campaign seed (default 1); run k's seed derives from it")
    k.add_argument("--workers", type=int, default=None, help="local worker processes (default: the CPU count)")
    k.add_argument("--scheduler", default=None,
                   help="a Dask scheduler address (tcp://HOST:PORT), or 'local' for a Dask LocalCluster")
    k.add_argument("--case", type=int, default=None, metavar="SEED",
                   help="run only the case of this run seed (as printed with each violation)")
    k.add_argument("--out", type=Path, default=None,
                   help="with --case: write case.toml, summary.json, timeseries.csv, bus.log, plot.png here; "
                        "otherwise campaign.json (every run's result)")
    k.add_argument("--json", action="store_true", help="print the report as JSON on stdout")
    k.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    k.set_defaults(campaign=True)
    hs.add_parser("scenarios", help="list the bundled scenarios")
    c = hs.add_parser("check", help="check a scenario file against the schema")
    c.add_argument("scenario")
    p.set_defaults(func=_do_hil, hil_parser=p)


DEFAULT_COLUMNS = ("default", "column_interbedded", "column_hard")
EVALUATE_HELP = """Compare drilling strategies on the same rock columns and seeds (docs/autodrill.md).

Strategies: fixed (mid-envelope set points), optimiser (the MSE auto-driller on
surface data), optimiser_downhole (the same with the whole downhole chain - classifier,
short hop, MWD uplink, DownholeResult on the rig bus), brute_force (the best constant
WOB/RPM per layer from a 5 x 4 grid of HIL runs over the envelope).

--json prints a list with one entry per column: {"scenario", "strategies": {name:
{time_to_target_s, mse_avg_pa, dysfunction_s, twist_offs, reopt_s_mean, ...}},
"brute_force_grid", "checks"}.  Exit codes: 0 every column meets the criteria
(optimiser_downhole >= 20 % faster than fixed, within 10 % of brute force, no
twist-off, less time in dysfunction than the optimiser without downhole data); 1 a
column does not (all results are still printed); 2 bad input.

examples:
  rigloop hil evaluate --json > eval.json
  rigloop hil evaluate default --strategies fixed,optimiser --workers 1
  rigloop hil evaluate my_column.toml --plot eval.png --out runs/eval
"""


CAMPAIGN_HELP = """Monte Carlo safety campaign (docs/campaign.md).

Draws --runs cases from a seeded space of the lab rig (short rock columns with hard
stringers and soft breaks; WOB 80-250 N, 300-900 rpm; sensor faults of every kind,
load-cell drift, torque spikes up to 1.5x the twist-off rating, E-stops at random
moments, at tag and during pull-off, console or whole-bus silence, CAN loss,
corruption and delay, noise), runs each with the CPython firmware in the loop and
checks on every control step: twist_off, overload (true WOB above the limit for
more than 1 s), estop_stop (drives and controller safe within one control period),
stall_unalarmed, unsafe_end (a material fault must end in HOLD/FAULT/ESTOP with a
fault code, or the sequence completed).  Results are the same with any --workers
or on Dask.

Exit codes: 0 no violation; 1 a violation (or a run that failed); 2 usage error or
an unreachable Dask scheduler.

examples:
  rigloop hil campaign --runs 200 --seed 1
  rigloop hil campaign --runs 2000 --seed 1 --workers 2 --json > campaign.json
  rigloop hil campaign --runs 200 --scheduler local
  rigloop hil campaign --case 123456789 --out runs/case    # then: rigloop hil run runs/case/case.toml
"""


def _do_campaign(args) -> int:
    from rigloop.parallel import SchedulerError
    from rigloop_hil import campaign as K
    err = None
    if args.runs < 1:
        err = f"--runs must be >= 1, got {args.runs}"
    elif args.workers is not None and args.workers < 1:
        err = f"--workers must be >= 1, got {args.workers}"
    elif args.case is not None and not 0 <= args.case < 2 ** 63:
        err = f"--case must be a run seed (a non-negative integer), got {args.case}"
    elif args.out is not None and args.out.exists() and not args.out.is_dir():
        err = f"--out {args.out} exists and is not a directory"
    if err:
        print(f"rigloop hil campaign: {err}", file=sys.stderr)
        return 2
    if args.case is not None:
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
        res = K.run_case(K.draw_case(args.case), args.out)["result"]
        rep = K.summarise([dict(res, index=0)])
        rep["results"] = [res]
    else:
        try:
            rep = K.campaign(args.runs, args.seed, args.workers, args.scheduler, progress=not args.no_progress)
        except SchedulerError as e:
            print(f"rigloop hil campaign: {e}", file=sys.stderr)
            return 2
        if args.out is not None:
            args.out.mkdir(parents=True, exist_ok=True)
            (args.out / "campaign.json").write_text(json.dumps(rep, indent=1) + "\n")
    results = rep.pop("results")
    if args.json:
        print(json.dumps(rep if args.case is None else dict(rep, result=results[0]), indent=1))
    else:
        _print_campaign(rep, results if args.case is not None else None)
    if args.case is not None and args.out is not None:
        print(f"rigloop hil campaign: case {args.case} written to {args.out} (replay: rigloop hil run "
              f"{args.out / 'case.toml'})", file=sys.stderr)
    return 1 if rep["violations"] or rep["errors"] else 0


def _print_campaign(rep: dict, results: list | None) -> None:
    if results is not None:
        r = results[0]
        print(f"case {r['seed']}: {r['case']}")
        print(f"  ended {r['end_reason']} in {r['final_state']} after {r['sim_s']} s; faults raised: "
              f"{', '.join(r['faults_raised']) or 'none'}; material: "
              f"{', '.join(m['fault'] + ' @' + str(m['t_s']) + 's' for m in r['material']) or 'none'}")
    else:
        print(f"campaign seed {rep['seed']}: {rep['runs']} runs on {rep['where']} ({rep['link']}), "
              f"{rep['sim_s']} s simulated in {rep['wall_s']} s wall: {rep['runs_per_min_per_core']} runs/min/core")
        print(f"  faults injected {rep['faults_injected']}, runs with a material fault {rep['material_runs']}, "
              f"ended safe or done {rep['ended_safe']}")
    print(f"  twist-offs {rep['twist_offs']}, max overload {rep['max_overload_s']} s, E-stop stop max "
          f"{rep['estop_stop_ms_max']} ms ({rep['estops']} E-stops), unalarmed stalls {rep['stalls_unalarmed']}")
    print("  violations by invariant: " + ", ".join(f"{k} {v}" for k, v in rep["by_invariant"].items()))
    for e in rep["errors"]:
        print(f"  run {e['index']} (seed {e['seed']}) failed: {e['error']}")
    if rep["violations"]:
        print(f"  {'seed':>10s}  {'invariant':15s} {'t (s)':>7s}  detail / case")
        for v in rep["violations"]:
            print(f"  {v['seed']:>10d}  {v['invariant']:15s} {v['t_s']:>7.2f}  {v['detail']}")
            print(f"  {'':>10s}  {'':15s} {'':>7s}  case: {v['case']}")
        print("  rerun one: rigloop hil campaign --case SEED --out DIR")


def _do_evaluate(args) -> int:
    from rigloop_hil import evaluate as E
    from rigloop_hil import scenario as S
    names = args.scenarios or list(DEFAULT_COLUMNS)
    strategies = [x.strip() for x in args.strategies.split(",") if x.strip()]
    bad = [x for x in strategies if x not in E.STRATEGIES]
    if bad or not strategies:
        print(f"rigloop hil evaluate: unknown strategy {', '.join(bad) or '(none given)'}; choose from "
              f"{', '.join(E.STRATEGIES)}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print("rigloop hil evaluate: --workers must be >= 1", file=sys.stderr)
        return 2
    try:
        scs = [S.load(n) for n in names]
    except S.ScenarioError as e:
        print(f"rigloop hil evaluate: {e}", file=sys.stderr)
        return 2
    results = []
    from tqdm import tqdm
    for sc in tqdm(scs, desc="evaluate", unit="column", disable=None, leave=False):
        try:
            results.append(E.evaluate(sc, args.workers, strategies))
        except (ValueError, RuntimeError) as e:
            print(f"rigloop hil evaluate: {sc.name}: {e}", file=sys.stderr)
            return 2
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "evaluation.json").write_text(json.dumps(results, indent=1) + "\n")
    if args.plot is not None:
        E.plot(results, args.plot)
    slim = [{k: v for k, v in r.items() if k != "traces"} for r in results]
    if args.json:
        print(json.dumps(slim, indent=1))
    else:
        for r in slim:
            print(f"{r['scenario']}: {' / '.join(r['column'])}, target {r['target_depth_m']} m, seed {r['seed']}")
            print(f"  {'strategy':20s} {'time (s)':>9s} {'MSE (MPa)':>10s} {'dysfunction (s)':>16s} "
                  f"{'twist-offs':>10s} {'re-opt (s)':>10s}")
            for name, m in r["strategies"].items():
                tt = m["time_to_target_s"]
                mse = m["mse_avg_pa"]
                print(f"  {name:20s} {('%.1f' % tt) if tt else 'not reached':>9s} "
                      f"{('%.1f' % (mse / 1e6)) if mse else '-':>10s} {str(m['dysfunction_s']):>16s} "
                      f"{m['twist_offs']:>10d} {str(m['reopt_s_mean']):>10s}")
            if "checks" in r:
                c = r["checks"]
                print(f"  optimiser_downhole: {c['faster_than_fixed_pct']} % faster than fixed, "
                      f"{c['vs_brute_force_pct']:+} % vs brute force; criteria "
                      + ("met" if E.criteria_met(c) else "NOT met"))
    ok = all(E.criteria_met(r["checks"]) for r in results if "checks" in r)
    return 0 if ok else 1


def _print_human(s: dict) -> None:
    ok = "reached" if s["reached_target"] else "NOT reached"
    print(f"scenario {s['scenario']} ({s['plant_set']} rig), firmware {s['firmware']} via {s['link']}")
    print(f"  depth {s['final_depth_m']:.4f} m of {s['target_depth_m']} m target: {ok}; "
          f"end: {s['end_reason']}; final state {s['final_state']}")
    if s.get("error"):
        print(f"  error: {s['error']}")
    print(f"  ROP {s['rop_avg_m_per_h']} m/h, MSE {s['mse_avg_pa']} Pa, WOB IAE {s['wob_iae']} N*s, "
          f"overshoot {s['wob_overshoot_pct']} %, settle {s['wob_settle_s']} s")
    print(f"  twist-off: {s['twist_off']} (max pipe torque {s['max_pipe_torque_nm']} N*m)")
    print("  faults: " + (", ".join(f"{f['name']}({f['code']})@{f['t_s']}s" for f in s["faults"]) or "none"))
    print("  time per layer: " + ", ".join(f"{k} {v} s" for k, v in s["time_per_layer_s"].items()))
    print(f"  time to target {s.get('time_to_target_s')} s, time in dysfunction {s.get('dysfunction_s')} s")
    if s.get("autodrill"):
        a = s["autodrill"]
        print(f"  auto-driller ({a['mode']}, downhole {a['downhole_state']}): {a['searches']} searches, "
              f"{a['restarts']} restarts, last reason {a['last_reason']}, founder WOB {a['founder_wob_n']} N, "
              f"re-optimised {s.get('reopt_s')} s after the layer changes")
    print(f"  {s['sim_time_s']} s simulated in {s['wall_time_s']} s: real-time factor {s['realtime_factor']}")
    if "period_jitter_ms" in s:
        j = s["period_jitter_ms"]
        print(f"  period jitter: mean {j['mean']} ms, p99 {j['p99']} ms, max {j['max']} ms")
    if "downhole" in s:
        d = s["downhole"]
        sh, ul, lat = d["shorthop"], d["uplink"], d["latency"]
        print(f"  short hop: {sh['packages_sent']} packages sent ({sh['packages_dropped']} dropped), "
              f"{sh['frames_ok']} received, {sh['blocks_bad_crc']} CRC failures, {sh['lost_seq']} lost, "
              f"{sh['fec_corrections']} FEC corrections")
        print(f"  uplink {ul['bit_rate']} bit/s: {ul['words_sent']} words ({ul['words_aborted']} aborted for "
              f"severity changes); surface decoded {d['surface']['frames_valid']}")
        names = ("none", "mild", "severe", "unknown")
        for f in d["surface_flags"]:
            print(f"    {f['t_s']:8.1f} s  stick-slip {names[f['stick_slip']]}, whirl {names[f['whirl']]}, "
                  f"bounce {names[f['bounce']]}, shock {names[f['shock']]}")
        print(f"  surface latency of {lat['changes']} dysfunction changes: p50 {lat['p50_s']} s, "
              f"p95 {lat['p95_s']} s, max {lat['max_s']} s, {len(lat['missed'])} missed")
    print(f"  command digest {s['command_digest']}")


def _do_hil(args) -> int:
    from rigloop_hil import scenario as S
    act = args.hil_command
    if act is None:
        args.hil_parser.print_help()
        return 2
    if act == "evaluate":
        return _do_evaluate(args)
    if act == "campaign":
        return _do_campaign(args)
    if act == "scenarios":
        for name in S.bundled():
            sc = S.load(name)
            print(f"{name:18s} {sc.description}")
        return 0
    try:
        sc = S.load(args.scenario)
    except S.ScenarioError as e:
        print(f"rigloop hil: {e}", file=sys.stderr)
        return 2
    if act == "check":
        n = len(sc.sensor_faults) + len(sc.link_faults) + len(sc.events)
        print(f"{sc.source}: ok ({len(sc.rock.layers)} layers, {n} faults)")
        return 0
    from rigloop_hil import links, runner
    if args.duration is not None:
        if not (args.duration > 0 and math.isfinite(args.duration)):
            print(f"rigloop hil: --duration must be a positive number of seconds, got {args.duration}",
                  file=sys.stderr)
            return 2
        sc.duration_s = args.duration
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        print(f"rigloop hil: --out {args.out} exists and is not a directory", file=sys.stderr)
        return 2
    if args.seed is not None:
        sc.seed = args.seed
    opt = runner.Options(transport=args.transport, out=args.out, interface=args.interface,
                         channel=args.channel, bitrate=args.bitrate, progress=not args.no_progress)
    if act == "serve":
        opt.firmware = "board"
        opt.realtime = True
        opt.serial_url = args.port
        opt.board_wait_s = args.wait
        if args.port:
            opt.transport = "serial"
        elif opt.transport is None:
            opt.transport = "can"
    else:
        opt.firmware = args.firmware
        opt.realtime = args.realtime
        if args.port:
            if args.firmware != "micropython":
                print("rigloop hil: --port needs --firmware micropython (a board on its own clock: "
                      "rigloop hil serve --port)", file=sys.stderr)
                return 2
            opt.serial_url = args.port
    try:
        s = runner.run(sc, opt)
    except (ValueError, links.LinkError) as e:
        print(f"rigloop hil: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        _print_human(s)
    if s["end_reason"] in ("link_error", "error"):
        print(f"rigloop hil: {s['end_reason'].replace('_', ' ')}: {s['error']}" + (f" (outputs so far kept in {args.out})" if args.out
                                                          else ""), file=sys.stderr)
    from rigloop_hil.report import expectation_failures
    why = expectation_failures(s, sc.expect, sc.expect_faults)
    why += s.get("attack", {}).get("failures", [])      # [[attack]] scenarios: expect_rejections, attack happened
    for w in why:
        print(f"rigloop hil: not as expected ({sc.expect}): {w}", file=sys.stderr)
    return 0 if not why else 1
