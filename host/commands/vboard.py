"""``rigloop vboard``: a virtual MicroPython board on TCP ports."""
from __future__ import annotations

from pathlib import Path
import argparse
import signal
import subprocess
import sys
import tempfile

from rigloop.boards import vboard
from rigloop.boards.vboard import start


def add_subparser(sub):
    p = sub.add_parser("vboard", help="virtual MicroPython board (REPL for mpremote/rigloop flash, firmware UART)",
                       description=vboard.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--target", default="rig_controller", help="the firmware this board is for (informational)")
    p.add_argument("--flash-dir", type=Path, default=None, help="host directory holding the board's filesystem")
    p.add_argument("--repl-port", type=int, default=0, help="TCP port of the REPL (default: any free)")
    p.add_argument("--uart-port", type=int, default=0, help="TCP port of the firmware UART (default: any free)")
    p.add_argument("--clock", choices=("lockstep", "free"), default="lockstep",
                   help="lockstep (default): the firmware steps on the HIL's ticks only; free: also on its "
                        "own 100 Hz timer, like a real board (for rigloop hil serve)")
    p.set_defaults(func=_do_vboard)


def _do_vboard(args) -> int:
    flash_dir = args.flash_dir or Path(tempfile.mkdtemp(prefix="rigloop-vboard-flash-"))
    try:
        # the board's diagnostics are held back until the ports are printed: the first
        # stdout line must be the port, even with 2>&1
        proc, repl, uart = start(flash_dir, args.repl_port, args.uart_port, log=subprocess.PIPE, clock=args.clock)
    except (RuntimeError, FileNotFoundError) as e:
        print(f"rigloop vboard: {e}", file=sys.stderr)
        return 2
    print(repl, flush=True)
    print(f"uart {uart}", flush=True)
    import threading

    def relay():
        for line in proc.stderr:          # text mode (start() opens the pipes as text)
            sys.stderr.write(line)
            sys.stderr.flush()
    threading.Thread(target=relay, daemon=True).start()
    print(f"rigloop vboard: {args.target} board, filesystem in {flash_dir}; stop with Ctrl-C", file=sys.stderr)

    def stop(*_a):
        # no wait here: the main thread is inside proc.wait(); SystemExit ends it
        proc.terminate()
        sys.exit(0)

    signal.signal(signal.SIGTERM, stop)
    try:
        return proc.wait()
    except KeyboardInterrupt:
        stop()
    return 0
