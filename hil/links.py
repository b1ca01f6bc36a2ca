"""Transports and the firmware in the loop.  Knows frames, not physics.

Every link moves DBC frames ``(can_id, bytes)`` between the emulated rig (sensors,
drives, console) and the rig controller, over a real python-can bus or a real
pyserial port:

=====================  ===========================================================
``CanInProcess``       firmware on CPython in this process, its own python-can bus
                       on the same channel (``virtual`` by default, any interface
                       by name, e.g. socketcan ``vcan0``)
``SerialInProcess``    firmware on CPython in this process behind the serial
                       framing (COBS + CRC-16), over a pair of pyserial ``loop://``
                       ports, stepping on HilSync ticks exactly like a board
``VirtualBoard``       firmware on the real MicroPython interpreter (npm WebAssembly
                       port under Node: the ``rigloop vboard`` board, flashed with the
                       rig controller), its UART a loopback socket opened with pyserial
``SerialLockstep``     an already running, flashed virtual board, by its UART URL
``BoardCan/BoardSerial`` a real board (or the virtual board free-running) on its
                       own clock: no ticks, real-time only (``rigloop hil serve``)
=====================  ===========================================================

Lockstep: :meth:`exchange` sends the step's frames, makes the firmware run exactly
one control step, and returns that step's output frames.  Link faults
(:class:`LinkFaults`) lose, corrupt or delay frames on their way to the controller -
applied by the runner to the frame list, so they act the same on every transport -
and flip bits on serial lines (byte level, serial links only).  The emulator's own
HilSync/HilSyncDone ticks are never faulted (they stand for the passage of time,
not for rig traffic).
"""
from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import can
import serial

from rigloop.boards.serial_link import FrameDecoder, encode_frame
from rigloop.codecs.secoc import TEST_KEY, TEST_KEY_ID

from .fwimport import module
from .rigio import M, setsig

Frame = tuple[int, bytes]


class LinkError(RuntimeError):
    """The link to the firmware failed (board silent, port unreachable...)."""


# ----------------------------------------------------------------------- faults
@dataclass
class LinkFault:
    kind: str             # can_loss | can_corrupt | can_delay | serial_noise
    t: float
    duration: float = float("inf")
    p: float = 1.0        # probability per frame (CAN) or per byte (serial)
    delay_s: float = 0.0

    def active(self, t: float) -> bool:
        return self.t <= t < self.t + self.duration


@dataclass
class LinkFaults:
    faults: list[LinkFault] = field(default_factory=list)
    seed: int = 0
    dropped: int = 0
    corrupted: int = 0
    delayed: int = 0
    noisy_bytes: int = 0

    def __post_init__(self) -> None:
        self.rng = random.Random(self.seed ^ 0x5EED)
        self._queue: list[tuple[float, int, Frame]] = []   # (due time, order, frame)
        self._n = 0

    def frames(self, t: float, frames: list[Frame]) -> list[Frame]:
        """Apply the frame faults active at ``t`` to the frames sent then; returns what
        arrives now (frames delayed earlier and now due first, in due order)."""
        act = [f for f in self.faults if f.kind.startswith("can_") and f.active(t)]
        out: list[Frame] = []
        for fid, data in frames:
            if any(f.kind == "can_loss" and self.rng.random() < f.p for f in act):
                self.dropped += 1
                continue
            for f in act:
                if f.kind == "can_corrupt" and data and self.rng.random() < f.p:
                    b = bytearray(data)
                    b[self.rng.randrange(len(b))] ^= 1 << self.rng.randrange(8)
                    data = bytes(b)
                    self.corrupted += 1
            delay = next((f.delay_s for f in act if f.kind == "can_delay" and self.rng.random() < f.p), None)
            if delay is not None:
                self._n += 1
                self._queue.append((t + delay, self._n, (fid, data)))
                self.delayed += 1
            else:
                out.append((fid, data))
        self._queue.sort()
        due = [q[2] for q in self._queue if q[0] <= t + 1e-12]
        self._queue = [q for q in self._queue if q[0] > t + 1e-12]
        return due + out

    def bytes(self, t: float, data: bytes) -> bytes:
        act = [f for f in self.faults if f.kind == "serial_noise" and f.active(t)]
        if not act:
            return data
        b = bytearray(data)
        for f in act:
            for i in range(len(b)):
                if self.rng.random() < f.p:
                    b[i] ^= 1 << self.rng.randrange(8)
                    self.noisy_bytes += 1
        return bytes(b)


@dataclass
class Foreign:
    """A frame another node (the HIL's attacker, ``attacker.py``) puts on the bus, as
    python-can has it (``msg``: extended id, remote frame, DLC as sent).  ``kind``
    names the attack; ``after``: the honest frame id it follows in the step (-1: it
    is queued at the step's start)."""
    msg: can.Message
    kind: str = "?"
    after: int = -1

    @property
    def can_id(self) -> int:
        return self.msg.arbitration_id

    def wire(self) -> bytes:
        """Its bytes on the serial line: the framing's own encoding when it can
        express the frame, else raw bytes the firmware's decoder refuses (bad_len):
        an extended id sets the id field's bit 15, a remote frame or a DLC longer
        than the data claims the DLC in the length byte."""
        m = self.msg
        data = b"" if m.is_remote_frame else bytes(m.data)
        if not m.is_extended_id and not m.is_remote_frame and m.dlc == len(data) and m.arbitration_id <= 0x7FF:
            return encode_frame(m.arbitration_id, data)
        from .attacker import serial_raw
        idf = (m.arbitration_id & 0x7FF) | (0x8000 if m.is_extended_id else 0)
        return serial_raw(idf, m.dlc, data)


def frame_bits(dlc: int, extended: bool = False) -> int:
    """Bits one classic CAN data frame takes on the wire, interframe space included,
    with worst-case bit stuffing: 47 + 8n + (34 + 8n - 1) // 4 for an 11-bit id (135
    for 8 bytes), 67 + 8n + (54 + 8n - 1) // 4 for a 29-bit id."""
    if extended:
        return 67 + 8 * dlc + (54 + 8 * dlc - 1) // 4
    return 47 + 8 * dlc + (34 + 8 * dlc - 1) // 4


class BusArbiter:
    """The rig bus's capacity and CAN arbitration where the attacker's frames meet the
    honest ones (only built when a scenario has an attacker: without one the frame
    lists pass as they are).

    Per control step the bus carries ``bitrate * dt`` bits (5000 at 500 kbit/s and
    10 ms: 37 eight-byte frames).  Three transmit queues compete, each first in,
    first out: the HIL's honest nodes (the rig I/O, console and surface decoder share
    one queue, so their frames keep the order they are produced in), the attacker,
    and - after the controller has run its step on what reached it - the
    controller.  At each frame slot the lowest arbitration id among the queue heads
    that are ready wins (an 11-bit id before a 29-bit one with the same base; an
    exact tie goes to the honest node).  An attacker frame placed ``after`` an honest
    id is ready once that frame has gone.  A flood is a source that always has a
    frame ready: it takes every slot it wins and, after everything else has gone,
    the rest of the step (those trailing frames are counted, not delivered).
    Frames that do not fit in the step are **lost** (counted per node in
    :meth:`stats`): a node's frame of one period is that period's data, and its
    next frame replaces it.  The controller's frames sent before the last input of
    the step are not modelled (in lockstep it runs after its inputs)."""

    def __init__(self, bitrate: int, dt: float):
        self.capacity = int(bitrate * dt)
        self.left = self.capacity
        self.flood: Foreign | None = None
        self.sent = {"honest": 0, "attacker": 0, "controller": 0, "flood": 0}
        self.lost = {"honest": 0, "attacker": 0, "controller": 0}
        self.max_load = 0.0
        self.full_steps = 0

    @staticmethod
    def _key(can_id: int, ext: bool) -> tuple[int, int, int]:
        return (can_id >> 18, 1, can_id) if ext else (can_id, 0, 0)

    def _run(self, queues: dict[str, list], flood: Foreign | None) -> list:
        out: list = []
        gone: set[int] = set()
        heads = {n: 0 for n in queues}
        fb = frame_bits(8, flood.msg.is_extended_id) if flood is not None else 0
        fkey = self._key(flood.can_id, flood.msg.is_extended_id) if flood is not None else None
        while True:
            best, bkey = None, None
            for name, q in queues.items():
                i = heads[name]
                if i >= len(q):
                    continue
                f = q[i]
                if isinstance(f, Foreign):
                    if f.after >= 0 and f.after not in gone and any(
                            not isinstance(h, Foreign) and h[0] == f.after for h in queues.get("honest", [])[
                                heads.get("honest", 0):]):
                        continue
                    key = self._key(f.can_id, f.msg.is_extended_id)
                else:
                    key = self._key(f[0], False)
                if bkey is None or key < bkey:
                    best, bkey = name, key
            if best is None:
                break
            if fkey is not None and bkey is not None and fkey < bkey:
                if self.left < fb:
                    break
                self.left -= fb
                out.append(flood)
                self.sent["flood"] += 1
                continue
            f = queues[best][heads[best]]
            if isinstance(f, Foreign):
                bits = frame_bits(f.msg.dlc if not f.msg.is_remote_frame else 0, f.msg.is_extended_id)
            else:
                bits = frame_bits(len(f[1]))
            if self.left < bits:
                break
            self.left -= bits
            heads[best] += 1
            out.append(f)
            self.sent[best] += 1
            if not isinstance(f, Foreign):
                gone.add(f[0])
        for name, q in queues.items():
            self.lost[name] += len(q) - heads[name]
        return out

    def inputs(self, honest: list[Frame], foreign: list[Foreign], flood: Foreign | None = None) -> list:
        """A new step: the honest and the attacker's frames in the order they win the
        bus; the ones that did not fit are lost."""
        self.left = self.capacity
        self.flood = flood
        return self._run({"honest": list(honest), "attacker": list(foreign)}, flood)

    def outputs(self, ctrl: list[Frame]) -> list[Frame]:
        """The controller's frames of the step in what is left of it; then the flood
        fills the rest."""
        got = [f for f in self._run({"controller": list(ctrl)}, self.flood) if not isinstance(f, Foreign)]
        if self.flood is not None:
            n = self.left // frame_bits(8, self.flood.msg.is_extended_id)
            self.sent["flood"] += n
            self.left -= n * frame_bits(8, self.flood.msg.is_extended_id)
        load = 1.0 - self.left / self.capacity
        self.max_load = max(self.max_load, load)
        if self.left < frame_bits(0):
            self.full_steps += 1
        return got

    def stats(self) -> dict:
        return {"capacity_bits_per_step": self.capacity, "sent": dict(self.sent), "lost": dict(self.lost),
                "max_load": round(self.max_load, 3), "full_steps": self.full_steps}


def _from_ctrl(can_id: int) -> bool:
    """Frames the rig controller sends (commands 0x2xx, status 0x4xx)."""
    return 0x200 <= can_id < 0x300 or 0x400 <= can_id < 0x500


def _sync(step: int, dt_us: int) -> bytes:
    b = bytearray(M.DLC_HIL_SYNC)
    setsig(b, M.SYNC_STEP, step & 0xFFFF)
    setsig(b, M.SYNC_DT, dt_us)
    # a leading delimiter: a bit error in the previous frame's delimiter cannot swallow the tick
    return b"\x00" + encode_frame(M.ID_HIL_SYNC, bytes(b))


def frame_flags(m: can.Message) -> int:
    """The firmware's bus-hygiene flags (``secoc.F_*``) of a python-can message:
    extended id, remote frame, DLC not the data length, CAN FD or error frame.  The
    controller drops such frames and counts them; it never reads them as standard
    data frames (an extended 0x303 is not the Command)."""
    return ((1 if m.is_extended_id else 0) | (2 if m.is_remote_frame else 0)
            | (4 if m.dlc != len(m.data) else 0) | (8 if (m.is_fd or m.is_error_frame) else 0))


def _controller(cfg: dict, key: bytes | None = TEST_KEY, epoch: int = 1):
    """RigController + RigProtocol on CPython, config validated like on a board, keyed
    with ``key`` (the HIL's test key; None: unkeyed, it refuses to arm) in epoch
    ``epoch`` (the boot count a board keeps)."""
    rc_app, rc_protocol, rc_config = module("rc_app"), module("rc_protocol"), module("rc_config")
    try:
        rc_config.validate(cfg)
        module("gainsched").GainSchedule(cfg["schedule"])
    except ValueError as e:
        raise ValueError(f"firmware config invalid: {e}") from e
    ctrl = rc_app.RigController(cfg, 1, None)
    proto = rc_protocol.RigProtocol(ctrl)
    if key is not None:
        proto.sec.set_key(key, TEST_KEY_ID if key == TEST_KEY else 1)
    proto.sec.set_epoch(epoch)
    return ctrl, proto


class FirmwareLink:
    name = "?"
    lockstep = True

    def __init__(self, faults: LinkFaults | None = None):
        self.faults = faults or LinkFaults()
        self.frames_to_ctrl = 0
        self.frames_from_ctrl = 0
        self.io_errors = 0
        self.last_io_error: str | None = None
        self.n_foreign = 0           # exchange(): frames at the front of its answer that another node sent
        self.foreign_dropped = 0     # other nodes' frames the drives' side dropped (extended, remote, DLC)

    def exchange(self, step: int, t: float, dt_us: int, frames: list[Frame]) -> list[Frame]:
        raise NotImplementedError

    def poll(self, t: float, frames: list[Frame]) -> list[Frame]:
        """Free-running boards: send ``frames``, return whatever has arrived."""
        raise NotImplementedError

    def close(self) -> None:
        pass

    def stats(self) -> dict:
        f = self.faults
        return {"frames_to_ctrl": self.frames_to_ctrl, "frames_from_ctrl": self.frames_from_ctrl,
                "dropped": f.dropped, "corrupted": f.corrupted, "delayed": f.delayed,
                "noisy_bytes": f.noisy_bytes, "io_errors": self.io_errors, "last_io_error": self.last_io_error}


# -------------------------------------------------------------------------- CAN
def open_bus(interface: str, channel: str | None, bitrate: int | None = None) -> can.BusABC:
    """A python-can bus; a clear LinkError when the interface or channel is unusable."""
    kw: dict = {"interface": interface, "channel": channel}
    if bitrate:
        kw["bitrate"] = bitrate
    if interface == "virtual":
        kw["receive_own_messages"] = False
    try:
        return can.Bus(**kw)
    except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as e:
        known = ", ".join(sorted(can.interfaces.VALID_INTERFACES))
        raise LinkError(f"cannot open CAN interface {interface!r} channel {channel!r}: {e} "
                        f"(python-can interfaces: {known})") from e


class CanInProcess(FirmwareLink):
    name = "cpython/can"

    def __init__(self, cfg: dict, interface: str = "virtual", channel: str | None = None,
                 bitrate: int | None = None, faults: LinkFaults | None = None):
        super().__init__(faults)
        self.ctrl, self.proto = _controller(cfg)
        channel = channel or f"rigloop-{os.getpid()}-{id(self)}"
        self.rig = open_bus(interface, channel, bitrate)
        try:
            self.fw = open_bus(interface, channel, bitrate)
        except LinkError:
            self.rig.shutdown()
            raise
        self._bus_args = (interface, channel, bitrate)
        self.intruder: can.BusABC | None = None     # a third node on the channel (attacker.py), on demand

    def open_intruder(self) -> can.BusABC:
        """A third python-can bus on the link's channel: another node, whose frames the
        controller's bus object receives like the rig's (the HIL's attacker)."""
        if self.intruder is None:
            self.intruder = open_bus(*self._bus_args)
        return self.intruder

    def sniff(self) -> list[Frame] | None:
        """What the third node received since the last call (everyone else's frames),
        or None without one."""
        if self.intruder is None:
            return None
        got: list[Frame] = []
        while True:
            m = self.intruder.recv(0)
            if m is None:
                return got
            if not (m.is_extended_id or m.is_remote_frame or m.dlc != len(m.data)):
                got.append((m.arbitration_id, bytes(m.data)))

    def exchange(self, step, t, dt_us, frames):
        try:
            for f in frames:
                if isinstance(f, Foreign):       # the other node's frame, from its own bus object
                    self.open_intruder().send(f.msg)
                    continue
                fid, data = f
                self.rig.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
                self.frames_to_ctrl += 1
        except can.CanError as e:
            raise LinkError(f"step {step}: CAN send failed: {e}") from e
        # the drives' side hears the other node too: its drive-range frames (a forged
        # DrawworksCmd) come first in the answer; extended/remote/DLC frames are dropped
        # by the drives' acceptance filters
        foreign: list[Frame] = []
        if self.intruder is not None:
            while True:
                m = self.rig.recv(0)
                if m is None:
                    break
                if frame_flags(m):
                    self.foreign_dropped += 1
                elif _from_ctrl(m.arbitration_id):
                    foreign.append((m.arbitration_id, bytes(m.data)))
        self.n_foreign = len(foreign)
        p = self.proto
        while True:
            m = self.fw.recv(0)
            if m is None:
                break
            d = bytearray(m.data)
            p.on_frame(m.arbitration_id & 0x7FF, d, len(d), frame_flags(m))
        self.ctrl.step(dt_us)
        n = p.collect()
        for i in range(n):
            self.fw.send(can.Message(arbitration_id=p.q_id[i], data=bytes(p.q_buf[i][:p.q_dlc[i]]),
                                     is_extended_id=False))
        out: list[Frame] = []
        deadline = time.monotonic() + 1.0
        while len(out) < n:
            try:
                m = self.rig.recv(max(0.0, deadline - time.monotonic()))
            except can.CanError as e:
                raise LinkError(f"step {step}: CAN receive failed: {e}") from e
            if m is None:
                raise LinkError(f"step {step}: {len(out)}/{n} controller frames arrived on the bus")
            if _from_ctrl(m.arbitration_id) and not frame_flags(m):   # other nodes on a real bus are not ours
                out.append((m.arbitration_id, bytes(m.data)))
        self.frames_from_ctrl += len(out)
        return foreign + out

    def close(self):
        for b in (self.rig, self.fw, self.intruder):
            if b is None:
                continue
            try:
                b.shutdown()
            except Exception:  # noqa: BLE001 - closing must not mask the run's result
                pass


class BoardCan(FirmwareLink):
    """A board on a real CAN interface, on its own clock."""
    name = "board/can"
    lockstep = False

    def __init__(self, interface: str, channel: str | None, bitrate: int | None = None,
                 faults: LinkFaults | None = None):
        super().__init__(faults)
        self.bus = open_bus(interface, channel, bitrate)

    def poll(self, t, frames):
        out = []
        try:
            for fid, data in frames:
                self.bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
                self.frames_to_ctrl += 1
            while True:
                m = self.bus.recv(0)
                if m is None:
                    break
                if _from_ctrl(m.arbitration_id):
                    out.append((m.arbitration_id, bytes(m.data)))
        except (can.CanError, OSError) as e:     # a bus that fails is a silent board: the drives react
            self.io_errors += 1
            self.last_io_error = str(e)
        self.frames_from_ctrl += len(out)
        return out

    def close(self):
        self.bus.shutdown()


# ----------------------------------------------------------------------- serial
def read_available(port) -> bytes:
    """Everything the port has received so far, without waiting.  (pyserial's
    ``in_waiting`` is a byte count on a serial device but only 0/1 on ``socket://``,
    so read in large non-blocking chunks until nothing is left.)"""
    out = b""
    while port.in_waiting:
        chunk = port.read(4096)
        if not chunk:
            break
        out += chunk
    return out


def open_serial(url: str, baud: int = 1_000_000) -> serial.SerialBase:
    try:
        return serial.serial_for_url(url, baudrate=baud, timeout=0, write_timeout=2.0)
    except (serial.SerialException, ValueError, OSError) as e:
        raise LinkError(f"cannot open serial port {url!r}: {e} (pyserial URLs: loop://, "
                        f"socket://HOST:PORT, rfc2217://..., or a device such as /dev/ttyACM0)") from e


class _SerialRig:
    """Rig side of a serial link: write frames, read frames until HilSyncDone."""

    def __init__(self, faults: LinkFaults):
        self.dec = FrameDecoder()
        self.faults = faults
        self.to_drives = b""         # another node's drive-range frames (wire bytes), for the HIL's side

    def wire(self, t: float, frames: list) -> bytes:
        """The bytes to the controller; another node's frames (:class:`Foreign`) go in
        as they are on the line, except those aimed at the drives (``to_drives``)."""
        parts: list[bytes] = []
        drives: list[bytes] = []
        for f in frames:
            if isinstance(f, Foreign):
                (drives if _from_ctrl(f.can_id) else parts).append(f.wire())
            else:
                parts.append(encode_frame(f[0], f[1]))
        self.to_drives = b"".join(drives)
        return self.faults.bytes(t, b"".join(parts))

    def foreign_frames(self) -> list[Frame]:
        """The drive-range frames of another node in this step's ``wire``, decoded
        by the HIL's side (the controller's stream)."""
        if not self.to_drives:
            return []
        got, self.to_drives = self.dec.feed(self.to_drives), b""
        return got

    def read_until_done(self, port, step: int, timeout: float) -> list[Frame]:
        out: list[Frame] = []
        deadline = time.monotonic() + timeout
        while True:
            try:
                chunk = read_available(port)
                if not chunk:
                    chunk = port.read(1)     # timeout 0: returns at once when nothing came
            except (serial.SerialException, OSError) as e:
                raise LinkError(f"step {step}: reading from the board failed: {e}") from e
            if chunk:
                for fid, data in self.dec.feed(chunk):
                    if fid == M.ID_HIL_SYNC_DONE:
                        got = data[0] | data[1] << 8
                        if got == step & 0xFFFF:
                            return out
                        continue   # an old step's echo (cannot happen in lockstep)
                    out.append((fid, data))
            elif time.monotonic() > deadline:
                raise LinkError(f"step {step}: the board did not finish the step within {timeout:.1f} s "
                                f"(silent or crashed); {len(out)} frames received")


def _poll_serial(link, t: float, frames: list[Frame]) -> list[Frame]:
    """Free-running board on a serial port.  A port that fails (board unplugged, pty
    closed) is not an exception: nothing arrives, the drives' watchdog reacts, and
    the error is counted in ``io_errors``."""
    try:
        link.port.write(link.side.wire(t, frames))
        link.frames_to_ctrl += len(frames)
        out = link.side.dec.feed(read_available(link.port))
    except (serial.SerialException, OSError) as e:
        link.io_errors += 1
        link.last_io_error = str(e)
        return []
    link.frames_from_ctrl += len(out)
    return out


class SerialInProcess(FirmwareLink):
    name = "cpython/serial"

    def __init__(self, cfg: dict, faults: LinkFaults | None = None):
        super().__init__(faults)
        self.ctrl, self.proto = _controller(cfg)
        self.link = module("rc_link").BoardLink(self.ctrl, self.proto)
        self.to_fw = open_serial("loop://")
        self.from_fw = open_serial("loop://")
        self.side = _SerialRig(self.faults)

    def exchange(self, step, t, dt_us, frames):
        self.to_fw.write(self.side.wire(t, frames) + _sync(step, dt_us))
        self.frames_to_ctrl += len(frames)
        data = read_available(self.to_fw)
        lk = self.link
        lk.feed(data, len(data))
        foreign = self.side.to_drives             # the other node on the controller's line
        self.side.to_drives = b""
        self.from_fw.write(foreign + bytes(lk.out[:lk.n_out]))
        lk.n_out = 0
        out = self.side.read_until_done(self.from_fw, step, 1.0)
        self.n_foreign = len(FrameDecoder().feed(foreign)) if foreign else 0
        self.frames_from_ctrl += len(out) - self.n_foreign
        return out

    def close(self):
        self.to_fw.close()
        self.from_fw.close()


class VBoardProcess:
    """The virtual board (``rigloop vboard``: the real MicroPython interpreter, npm
    WebAssembly port, under Node) with the rig controller flashed and booted.

    Its filesystem is laid out by ``rigloop build rig_controller --board vboard``
    with ``cfg`` as ``/rig_config.json`` - exactly what ``rigloop flash`` leaves on
    it - and its ``main.py`` attaches the controller to the board's UART, a loopback
    socket (``uart``, a pyserial URL).  ``clock="lockstep"``: the firmware steps on
    HilSync ticks only; ``"free"``: also on its own timer, like a real board."""

    def __init__(self, cfg: dict, clock: str = "lockstep", log_path: Path | None = None,
                 files: dict[str, Path] | None = None):
        from rigloop.firmware_tools import build as B
        from rigloop.boards import vboard as vboard_cmd
        self.tmp = Path(tempfile.mkdtemp(prefix="rigloop-vboard-"))
        cfg_path = self.tmp / "rig_config.json"
        cfg_path.write_text(json.dumps(cfg))
        extra = []
        for name, src in (files or {}).items():      # e.g. wob_schedule.json
            dst = self.tmp / name
            shutil.copyfile(src, dst)
            extra.append(dst)
        self.flash_dir = self.tmp / "flash"
        B.build("rig_controller", "vboard", self.flash_dir, [cfg_path] + extra, key=TEST_KEY, key_id=TEST_KEY_ID)
        self.log_path = log_path or (self.tmp / "vboard.log")
        self._log = open(self.log_path, "wb")
        try:
            self.proc, self.repl, self.uart = vboard_cmd.start(self.flash_dir, log=self._log, clock=clock,
                                                               dt_ms=cfg["dt_us"] / 1000)
        except (RuntimeError, OSError) as e:
            self._log.close()
            msg = f"virtual board did not start: {e}: {self.log_tail()}"
            self.cleanup()
            raise LinkError(msg) from e
        deadline = time.monotonic() + 5.0
        while b"vboard ready" not in self.log_path.read_bytes() and time.monotonic() < deadline:
            time.sleep(0.02)
        if b"firmware attached" not in self.log_path.read_bytes():
            msg = f"the rig controller did not boot on the virtual board: {self.log_tail()}"
            self.close()
            self.cleanup()
            raise LinkError(msg)

    def log_tail(self) -> str:
        """The board's last diagnostic lines (minified JS lines left out)."""
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return "(no log)"
        return " | ".join(x.strip() for x in lines if x.strip() and len(x) < 300)[-1500:] or "(no output)"

    def cleanup(self) -> None:
        """Remove the board's temporary files (after close; copy vboard.log first if wanted)."""
        shutil.rmtree(self.tmp, ignore_errors=True)

    def kill(self) -> None:
        """Stop the board process abruptly (a board that stops answering)."""
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(5)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        if not self._log.closed:
            self._log.close()


class SerialLockstep(FirmwareLink):
    """A virtual board that is already running and flashed (``rigloop vboard`` +
    ``rigloop flash``), driven in lockstep over its UART, any pyserial URL
    (``socket://127.0.0.1:PORT``).  The board steps on HilSync ticks."""
    name = "micropython/serial(port)"

    def __init__(self, url: str, faults: LinkFaults | None = None, step_timeout: float = 5.0,
                 first_step_timeout: float = 20.0):
        super().__init__(faults)
        self.url = url
        self.port = open_serial(url)
        self.side = _SerialRig(self.faults)
        self.step_timeout = step_timeout
        # the first step also waits for a board that is still starting (just reset or
        # flashed, loading its modules); later steps get the normal allowance
        self.first_step_timeout = max(step_timeout, first_step_timeout)
        self._answered = False

    def exchange(self, step, t, dt_us, frames):
        try:
            self.port.write(self.side.wire(t, frames) + _sync(step, dt_us))
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"step {step}: writing to {self.url} failed: {e}") from e
        self.frames_to_ctrl += len(frames)
        foreign = self.side.foreign_frames()
        self.n_foreign = len(foreign)
        try:
            out = foreign + self.side.read_until_done(self.port, step, self.step_timeout if self._answered
                                                      else self.first_step_timeout)
            self._answered = True
        except LinkError as e:
            raise LinkError(f"{e}. Is the rig controller flashed and booted on {self.url} "
                            "(rigloop flash rig_controller --port <REPL port>)?") from e
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"step {step}: reading from {self.url} failed: {e}") from e
        self.frames_from_ctrl += len(out) - self.n_foreign
        return out

    def close(self):
        self.port.close()


class VirtualBoard(SerialLockstep):
    """The rig controller on the real MicroPython interpreter: a fresh
    :class:`VBoardProcess`, driven over its UART in lockstep (``mode="free"``: the
    board on its own timer, polled in real time like a real board)."""
    name = "micropython/serial"

    def __init__(self, cfg: dict, faults: LinkFaults | None = None, mode: str = "lockstep",
                 log_path: Path | None = None, files: dict[str, Path] | None = None):
        self.board = VBoardProcess(cfg, "free" if mode == "free" else "lockstep", log_path, files)
        self.proc = self.board.proc
        try:
            super().__init__(self.board.uart, faults, step_timeout=5.0)
        except LinkError:
            self.board.close()
            self.board.cleanup()
            raise
        self.lockstep = mode == "lockstep"

    def log_tail(self) -> str:
        return self.board.log_tail()

    def exchange(self, step, t, dt_us, frames):
        if self.proc.poll() is not None:
            raise LinkError(f"step {step}: the virtual board exited (code {self.proc.returncode}): "
                            f"{self.log_tail()}")
        return super().exchange(step, t, dt_us, frames)

    def poll(self, t, frames):
        return _poll_serial(self, t, frames)

    def kill(self) -> None:
        """Stop the board process (the 'board stops answering' test)."""
        self.board.kill()

    def close(self):
        try:
            self.port.close()
        except Exception:  # noqa: BLE001
            pass
        self.board.close()


class BoardSerial(FirmwareLink):
    """A board on a serial port (any pyserial URL), on its own clock."""
    name = "board/serial"
    lockstep = False

    def __init__(self, url: str, baud: int = 1_000_000, faults: LinkFaults | None = None):
        super().__init__(faults)
        self.port = open_serial(url, baud)
        self.side = _SerialRig(self.faults)

    def poll(self, t, frames):
        return _poll_serial(self, t, frames)

    def close(self):
        self.port.close()
