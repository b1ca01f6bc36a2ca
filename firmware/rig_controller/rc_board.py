"""Board layer of the rig controller (STM32 pyboard-class): the only module that
touches hardware.  CAN through ``pyb.CAN`` (or UART with the serial framing when the
board has no CAN), a timer-paced control loop at ``cfg["dt_us"]``.

Everything below the board layer is pure logic (rc_app, rc_protocol), tested off
board.  Allocation-free per step: receive buffers are preallocated and ``recv`` is
given a list to fill.

At boot rc_boot verifies the bundle and the config files (signed with the rig key),
advances the boot epoch and loads the key, which goes to the protocol's
authenticator (``proto.sec``).  A refused file: the hardware is not set up and the
loop does not run (no CAN, no drive commands: the rig stays stopped); the boot line
says why.
"""
import pyb  # the board layer is the only module that imports hardware

from rc_app import RigController
from rc_protocol import RigProtocol
from rc_config import load
from rc_codes import F_CONFIG
from serial_frame import FrameCodec
import rc_schedule
import rc_boot

CONFIG_PATH = "/rig_config.json"
VERSION = "rigloop-rc 0.1.0"


class Board:
    def __init__(self, use_can=True, uart_id=2, baud=115200):
        self.boot = v = rc_boot.boot("")
        if not v.ok:
            return                             # refused: no hardware set up, run() says why
        ld = load(v.configs.get(CONFIG_PATH, CONFIG_PATH))
        cfg, self.schedule_error = rc_schedule.apply(
            ld.cfg, v.configs.get(rc_schedule.SCHEDULE_PATH, rc_schedule.SCHEDULE_PATH))
        self.ctrl = RigController(cfg, ld.source, ld.error)
        if self.schedule_error:
            self.ctrl.raise_fault(F_CONFIG)    # warning: the config's own schedule is used
        self.proto = RigProtocol(self.ctrl)
        if hasattr(self.proto, "sec"):
            if v.key is not None:
                self.proto.sec.set_key(v.key, v.key_id)
            self.proto.sec.set_epoch(v.epoch)
        self.dt_us = ld.cfg["dt_us"]
        self.use_can = use_can
        self.rx_buf = bytearray(8)
        # filled in place by recv (MicroPython >= 1.20: id, extended, rtr, fmi, data)
        self.rx_msg: list = [0, False, False, 0, memoryview(self.rx_buf)]
        self.wire = bytearray(16)
        self.codec = FrameCodec()
        self.rx_errors = 0
        if use_can:
            # 500 kbit/s from the 42 MHz APB1 clock: 42e6 / 6 / (1 + 8 + 5)
            self.can = pyb.CAN(1, pyb.CAN.NORMAL, prescaler=6, sjw=1, bs1=8, bs2=5)
            self.can.setfilter(0, pyb.CAN.MASK16, 0, (0, 0, 0, 0))
        else:
            self.uart = pyb.UART(uart_id, baud, timeout=0)
        self.tick = False
        self.timer = pyb.Timer(4, freq=1000000 // self.dt_us, callback=self._tick)
        self.led = pyb.LED(1)

    def _tick(self, _t):
        self.tick = True

    def _receive(self):
        p = self.proto
        if self.use_can:
            while self.can.any(0):
                self.can.recv(0, self.rx_msg)
                m = self.rx_msg
                # bus hygiene: an extended id or a remote frame is never read as the
                # standard data frame of the same number (secoc.F_EXTENDED, F_REMOTE)
                p.on_frame(m[0] & 0x7FF, self.rx_buf, len(m[4]), (1 if m[1] else 0) | (2 if m[2] else 0))
        else:
            u = self.uart
            c = self.codec
            while u.any():
                b = u.readchar()
                if b >= 0 and c.feed(b):
                    p.on_frame(c.can_id, c.data, c.dlc)
            e = c.errors()                  # refused frames count in CtrlDiag.BadFrames
            if e != self.rx_errors:
                p.bad_frames += e - self.rx_errors
                self.rx_errors = e

    def _transmit(self):
        p = self.proto
        n = p.collect()
        for i in range(n):
            buf = p.q_buf[i]
            if self.use_can:
                self.can.send(buf, p.q_id[i], timeout=0)
            else:
                k = self.codec.encode(p.q_id[i], buf, p.q_dlc[i], self.wire)
                self.uart.write(memoryview(self.wire)[:k])

    def run(self):
        if not self.boot.ok:
            print("%s %s" % (VERSION, rc_boot.describe(self.boot)))
            return                             # back to the REPL: reflash with rigloop flash
        print("%s ready, config %s%s, %s" % (VERSION, ("builtin", "file", "invalid file, builtin used")[self.ctrl.config_source],
                                             ", schedule REFUSED: " + self.schedule_error if self.schedule_error else "",
                                             rc_boot.describe(self.boot)))
        while True:
            if not self.tick:
                pyb.wfi()
                continue
            self.tick = False
            try:
                self._receive()
            except Exception:  # noqa: BLE001 - a bad driver read must not stop the loop
                self.proto.bad_frames += 1
            self.ctrl.step(self.dt_us)   # never raises; drives the safe state itself
            try:
                self._transmit()
            except Exception:  # noqa: BLE001
                pass
