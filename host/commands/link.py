"""``rigloop link ber``: measured BER/FER of the firmware modem through the channel model."""
from __future__ import annotations

import argparse
import json
import sys

from rigloop.downhole import link_ber
from rigloop.downhole.link_ber import run_ber


def add_subparser(sub):
    p = sub.add_parser("link", help="short-hop link: modem + FEC + EM channel (ber)",
                       description=link_ber.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    lsub = p.add_subparsers(dest="link_command", metavar="COMMAND")
    b = lsub.add_parser("ber", help="measured BER/FER of the firmware modem through the channel model",
                        description=link_ber.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    b.add_argument("--ebn0", type=float, required=True, metavar="DB", help="Eb/N0 per information bit, dB")
    b.add_argument("--coded", action="store_true", help="K=7 r=1/2 coded blocks (default uncoded)")
    b.add_argument("--bits", type=int, default=100000, help="information bits to send (default 100000)")
    b.add_argument("--seed", type=int, default=1, help="random seed (default 1)")
    b.add_argument("--imp-rate", type=float, default=0.0, metavar="HZ", help="motor impulse bursts per second")
    b.add_argument("--imp-rel", type=float, default=10.0, metavar="X",
                   help="impulse sigma relative to the signal peak (default 10)")
    b.add_argument("--am-depth", type=float, default=0.0, metavar="M", help="rotation AM depth 0..1")
    b.add_argument("--rpm", type=float, default=120.0, help="bit rpm for the rotation AM (default 120)")
    b.add_argument("--delay", type=int, default=0, metavar="SAMPLES", help="channel delay in samples")
    b.add_argument("--json", action="store_true", help="machine-readable report on stdout")
    b.set_defaults(func=_do_ber)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _do_ber(args) -> int:
    if args.bits <= 0:
        print(f"rigloop link ber: --bits must be > 0 (got {args.bits})", file=sys.stderr)
        return 2
    if not -10.0 <= args.ebn0 <= 30.0:
        print(f"rigloop link ber: --ebn0 {args.ebn0} out of range -10..30 dB", file=sys.stderr)
        return 2
    if not 0.0 <= args.am_depth < 1.0 or args.imp_rate < 0 or args.delay < 0 or args.imp_rel < 0:
        print("rigloop link ber: --am-depth must be in [0, 1), --imp-rate, --imp-rel and --delay >= 0",
              file=sys.stderr)
        return 2
    rep = run_ber(args.ebn0, args.coded, args.bits, args.seed, args.imp_rate, args.imp_rel, args.am_depth,
                  args.rpm, args.delay)
    if args.json:
        print(json.dumps(rep, indent=2))
        return 0
    print(f"link ber  Eb/N0 {rep['ebn0_db']:g} dB  {'coded K=7 r=1/2' if rep['coded'] else 'uncoded'}  "
          f"seed {rep['seed']}")
    print(f"  bits {rep['bits']}  delivered {rep['bits_delivered']}  errors {rep['bit_errors']}  "
          f"BER {rep['ber']:.3g}  (uncoded BPSK theory {rep['theory_ber']:.3g})")
    print(f"  frames {rep['frames']}  frame errors {rep['frame_errors']}  FER {rep['fer']:.3g}  "
          f"lost (no sync) {rep['frames_lost']}  false {rep['false_frames']}")
    if rep["coded"]:
        lb = " (lower bound, no errors)" if rep["coding_gain_is_lower_bound"] else ""
        print(f"  coding gain {rep['coding_gain_db']:.2f} dB{lb}  union bound {rep['theory_ber_coded_union_bound']:.3g}"
              f"  mean FEC corrections {rep['fec_corrections_mean']}")
    print(f"  {rep['samples']} samples in {rep['elapsed_s']} s")
    return 0
