"""Firmware under the real MicroPython interpreter (npm WebAssembly port, Node):
bit-identical to CPython on the same vectors, allocation-free per step."""
import json
import subprocess
import sys

import pytest

from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import mp

pytestmark = pytest.mark.micropython

LIB_VECTORS = r"""
import fx, crc16, canpack, pid
seed = 7
def rnd(n):
    global seed
    seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
    return (seed >> 7) % n
out = []
for i in range(3000):
    x = rnd(1 << 29) - (1 << 28)
    m = rnd(32767) - 16383
    s = rnd(45)
    out.append(fx.mulsh(x, m, s))
buf = bytearray(8)
for i in range(500):
    spec = rnd(40) | ((1 + rnd(24)) << 6) | (rnd(2) << 11)
    if (spec & 63) + ((spec >> 6) & 31) > 64:
        continue
    canpack.setsig(buf, spec, rnd(1 << 24) - (1 << 23))
    out.append(canpack.getsig(buf, spec))
    out.append(crc16.crc16(buf))
c = pid.PID(-20000, 20000)
c.set_gains(10240, 10, 15729, 19, 300, 4, 13000)
y = 0
for i in range(2000):
    u = c.step(1500, y, True)
    y += (u - y // 3) // 50
    out.append(u)
print(len(out), sum(out), out[-1])
print(" ".join(str(v) for v in out[:400]))
"""


def test_lib_functions_bit_identical_on_both_interpreters():
    a = mp.run_micropython("rig_controller", LIB_VECTORS)
    b = mp.run_cpython("rig_controller", LIB_VECTORS)
    assert a.returncode == 0, a.stderr
    assert b.returncode == 0, b.stderr
    assert a.stdout == b.stdout
    assert int(a.stdout.split()[0]) > 4000


def test_heap_lock_check_can_fail():
    """Control experiment: the heap check really detects an allocation."""
    script = ("import micropython\n"
              "def f():\n"
              "    micropython.heap_lock()\n"
              "    try:\n"
              "        x = [1, 2, 3]\n"
              "        r = 'no error'\n"
              "    except MemoryError:\n"
              "        r = 'caught'\n"
              "    micropython.heap_unlock()\n"
              "    return r\n"
              "print(f())\n")
    r = mp.run_micropython("rig_controller", script)
    assert r.stdout.strip() == "caught", r.stderr


@pytest.mark.slow
def test_fw_check_cli_reports_parity_zero_heap_and_sizes():
    p = subprocess.run([sys.executable, "-m", "rigloop.cli", "fw", "check", "--json", "--steps", "1500"],
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr + p.stdout[-3000:]
    rep = json.loads(p.stdout)
    rc = rep["targets"]["rig_controller"]
    assert rc["parity_ok"] is True
    assert rc["heap_bytes_per_step"] == 0 and rc["heap_locked_ok"] is True
    assert rc["mpy_bytes"] > 5000 and not rc["compile_errors"]
    assert all(v and v > 0 for v in rc["modules"].values())
    assert rc["step_us"] > 0
    assert not rep["skipped"]
    for t in ("shorthop_tx", "shorthop_rx"):
        v = rep["targets"][t]
        assert v["parity_ok"] is True and v["heap_bytes_per_step"] == 0 and v["heap_locked_ok"] is True, t
        assert v["step_us"] > 0 and "sample" in v["step_unit"], t
    # the vectors exercise the whole data path: packages sent, frames received
    assert "tx_app.py" in " ".join(rep["targets"]["shorthop_tx"]["modules"])
    # the heap each built application holds: the transmitter's includes its model tables
    # (read into arrays of their own size), the others hold only their buffers
    tx = rep["targets"]["shorthop_tx"]
    assert tx["data_bytes"] > 100_000 and tx["app_heap_bytes"] >= 0.9 * tx["data_bytes"]
    for t in ("rig_controller", "shorthop_rx"):
        assert 0 < rep["targets"][t]["app_heap_bytes"] < 100_000, t


@pytest.mark.slow
def test_fw_check_detects_a_parity_break(monkeypatch):
    """Control experiment: a CPython-only difference must be reported as a mismatch."""
    real = mp.run_cpython

    def skewed(target, script, timeout=600.0):
        r = real(target, script, timeout)
        lines = r.stdout.splitlines()
        lines[50] = lines[50] + "0"
        return mp.RunResult(r.returncode, "\n".join(lines) + "\n", r.stderr)
    monkeypatch.setattr(mp, "run_cpython", skewed)
    res = fwcheck.conformance("rig_controller", 200)
    assert res["parity_ok"] is False and res["first_mismatch"]["line"] == 50


BOARD_LINK = r"""
import gc, sys
import rig_msgs as M
from canpack import setsig
from serial_frame import FrameCodec
from rc_app import RigController
from rc_protocol import RigProtocol
from rc_defaults import BUILTIN
from rc_link import BoardLink
import secoc
KEY = b"board link test key, 32 bytes!!!"
ctrl = RigController(BUILTIN)
proto = RigProtocol(ctrl)
proto.sec.set_key(KEY, 1)
proto.sec.set_epoch(1)
link = BoardLink(ctrl, proto)
io_snd = secoc.Sender(KEY, M.ID_RIG_IOAUTH, 1)      # the rig I/O node and the console sign
hmi_snd = secoc.Sender(KEY, M.ID_HMI_AUTH, 1)
au = bytearray(8)
enc = FrameCodec()
wire = bytearray(16)
inbuf = bytearray(256)
def put(n, can_id, b, snd=None):
    k = enc.encode(can_id, b, len(b), wire)
    inbuf[n:n + k] = wire[:k]
    n += k
    if snd is not None:
        snd.sign(can_id, b, len(b), au)
        k = enc.encode(snd.auth_id, au, 8, wire)
        inbuf[n:n + k] = wire[:k]
        n += k
    return n
hl = bytearray(8); bp = bytearray(8); ta = bytearray(8); td = bytearray(8); io = bytearray(2); sy = bytearray(4)
cm = bytearray(2); hb = bytearray(1)
MP = sys.implementation.name == "micropython"
if MP:
    import micropython
def locked_feed(n):
    micropython.heap_lock()
    try:
        link.feed(inbuf, n)
    finally:
        micropython.heap_unlock()
alloc = 0
out = []
for k in range(400):
    setsig(hl, M.HOOK_LOAD_COUNTS, 3155000 + (k * 37) % 200)
    setsig(bp, M.BLOCK_TRAVEL, 500 + k // 10); setsig(bp, M.LASER_VALID, 1)
    setsig(ta, M.PULSE_COUNT, k // 10); setsig(ta, M.PULSE_PERIOD, 100000)
    setsig(td, M.SURFACE_TORQUE, 20)
    q = k & 0xFF                                    # every node counts its frames
    setsig(hl, M.HOOK_LOAD_SEQ, q); setsig(bp, M.BLOCK_SEQ, q); setsig(ta, M.TACHO_SEQ, q)
    setsig(td, M.TOP_DRIVE_SEQ, q); setsig(io, M.RIG_IOSEQ, q); setsig(hb, M.HEARTBEAT_COUNTER, k // 10)
    setsig(sy, M.SYNC_STEP, k); setsig(sy, M.SYNC_DT, 10000)
    n = put(0, M.ID_HOOK_LOAD, hl); n = put(n, M.ID_BLOCK_POSITION, bp); n = put(n, M.ID_TACHO, ta)
    n = put(n, M.ID_TOP_DRIVE_FB, td); n = put(n, M.ID_RIG_IO, io, io_snd)
    if k % 10 == 0:
        n = put(n, M.ID_HEARTBEAT, hb, hmi_snd)
    if k in (5, 10):
        setsig(cm, M.CMD, 1 if k == 5 else 3); setsig(cm, M.CMD_SEQ, k); n = put(n, M.ID_COMMAND, cm, hmi_snd)
    n = put(n, M.ID_HIL_SYNC, sy)
    if MP:
        gc.collect(); gc.disable(); a0 = gc.mem_alloc()
        locked_feed(n)
        alloc += gc.mem_alloc() - a0; gc.enable()
    else:
        link.feed(inbuf, n)
    out.append("".join("%02x" % b for b in link.out[:link.n_out]))
    link.n_out = 0
print("TICKS", link.ticks, "DROPPED", link.tx_dropped, "STATE", ctrl.state, ctrl.seq)
print("\n".join(out))
print("ALLOC", alloc if MP else 0)
"""


@pytest.mark.slow
def test_board_link_lockstep_bit_identical_and_allocation_free():
    """The virtual board's link (rc_link): HilSync ticks step the controller; the
    serial output is byte-identical on both interpreters and allocates nothing."""
    a = mp.run_micropython("rig_controller", BOARD_LINK)
    b = mp.run_cpython("rig_controller", BOARD_LINK)
    assert a.returncode == 0, a.stderr
    assert b.returncode == 0, b.stderr
    assert a.stdout.splitlines()[:-1] == b.stdout.splitlines()[:-1]
    assert a.stdout.splitlines()[0] == "TICKS 400 DROPPED 0 STATE 2 4"  # auto sequence: spun up, lowering
    assert a.stdout.splitlines()[-1] == "ALLOC 0"
