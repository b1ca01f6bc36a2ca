"""``rigloop vboard``: a virtual MicroPython board that real tools talk to.

examples::

    rigloop vboard                              # prints its REPL port, then serves until stopped
    rigloop vboard --flash-dir ~/vboard-rc      # keep the board's filesystem between runs
    mpremote connect socket://127.0.0.1:PORT fs ls :
    rigloop flash rig_controller --port socket://127.0.0.1:PORT
    rigloop hil run --firmware micropython --port socket://127.0.0.1:UARTPORT

The real MicroPython 1.27 interpreter (npm WebAssembly port) runs under Node
(``host/boards/vboard_device.mjs``) with a filesystem kept in ``--flash-dir`` (default: a
fresh temporary directory).  Its REPL - friendly and raw, as mpremote speaks it -
is on a loopback socket; the first stdout line is that port
(``socket://127.0.0.1:PORT``).  The second line, ``uart socket://127.0.0.1:PORT``, is
the firmware's serial port: once the rig controller is flashed and has booted
(its main.py attaches it), the HIL drives it there: in lockstep by default
(``--clock lockstep``: the firmware steps on HilSync ticks only, so a run is
deterministic), or on its own 100 Hz timer (``--clock free``, like a real board,
for ``rigloop hil serve``).  This is the same virtual board that
``rigloop hil run --firmware micropython`` starts for itself.  Stops on Ctrl-C or
SIGTERM.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path

from rigloop.firmware_tools import paths
from rigloop.firmware_tools.mp import node_exe

RUNNER = Path(__file__).with_name("vboard_device.mjs")


def runner_path() -> Path:
    """The Node program, copied beside node_modules so Node resolves the package."""
    dst = paths.node_modules() / ".rigloop" / RUNNER.name
    if not dst.exists() or dst.read_text() != RUNNER.read_text():
        dst.parent.mkdir(exist_ok=True)
        shutil.copyfile(RUNNER, dst)
    return dst


def start(flash_dir: Path, repl_port: int = 0, uart_port: int = 0, log=None, clock: str = "lockstep",
          dt_ms: float = 10.0) -> tuple[subprocess.Popen, str, str]:
    """Start a virtual board; returns (process, REPL URL, UART URL)."""
    if clock not in ("lockstep", "free"):
        raise ValueError(f"clock must be lockstep or free, not {clock!r}")
    flash_dir.mkdir(parents=True, exist_ok=True)
    spec_dir = Path(tempfile.mkdtemp(prefix="rigloop-vbdev-"))
    spec = spec_dir / "spec.json"
    spec.write_text(json.dumps({"flash_dir": str(flash_dir), "repl_port": repl_port, "uart_port": uart_port,
                                "clock": clock, "dt_ms": dt_ms}))
    p = subprocess.Popen([node_exe(), str(runner_path()), str(spec)], stdout=subprocess.PIPE,
                         stderr=log if log is not None else subprocess.DEVNULL, text=True)
    assert p.stdout is not None                      # stdout=PIPE
    repl = p.stdout.readline().strip()
    uart = p.stdout.readline().strip().replace("uart ", "")
    shutil.rmtree(spec_dir, ignore_errors=True)
    if not repl.startswith("socket://") or not uart.startswith("socket://"):
        p.kill()
        p.wait()
        raise RuntimeError(f"virtual board did not start (got {repl!r}, {uart!r})")
    return p, repl, uart
