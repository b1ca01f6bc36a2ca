"""Board layer of the receiver sub (STM32 pyboard-class): the only module of this
target that touches hardware.

- **Sampling.** An 8 kHz timer interrupt reads the gap amplifier's ADC into a ring of
  ``RING`` samples, as signed 16-bit counts ``(v - 2048) << 4`` from the 12-bit ADC.
  The ISR only reads and stores, so it allocates nothing. An overrun is counted. The
  ring holds 512 ms, which covers a Viterbi decode (14 ms on the WebAssembly port,
  ``tests/benchmarks/bench_link.py``).
- **Main loop.** It feeds the ring to ``RxSub.push``, in the ring's contiguous
  pieces.
- **Tool bus.** It takes the MWD's ``MwdStatus`` from ``pyb.CAN`` (500 kbit/s) and
  sends what ``RxSub.collect`` queues, at most once a millisecond.

Not testable off a board. Everything it calls is pure logic, tested on both
interpreters (``rx_conformance``).
"""
import array

import pyb  # the board layer is the only module that imports hardware

from rx_app import RxSub

VERSION = "rigloop-shorthop-rx 0.1.0"
RING = 4096                # samples (512 ms at 8 kHz)


class Board:
    def __init__(self, adc_pin="X1"):
        self.rx = RxSub()
        self.adc = pyb.ADC(pyb.Pin(adc_pin))
        self.ring = array.array("h", [0] * RING)
        self.head = 0
        self.tail = 0
        self.overruns = 0
        self.can = pyb.CAN(1, pyb.CAN.NORMAL, prescaler=6, sjw=1, bs1=8, bs2=5)
        self.can.setfilter(0, pyb.CAN.MASK16, 0, (0, 0, 0, 0))
        self.rx_buf = bytearray(8)
        self.rx_msg: list = [0, 0, 0, memoryview(self.rx_buf)]
        self.pushed = 0
        self._isr_ref = self._isr
        self.timer = pyb.Timer(4, freq=8000, callback=self._isr_ref)

    def _isr(self, _t):
        h = self.head
        nxt = (h + 1) % RING
        if nxt == self.tail:
            self.overruns += 1
            return
        self.ring[h] = (self.adc.read() - 2048) << 4
        self.head = nxt

    def run(self):
        print("%s ready" % VERSION)
        rx = self.rx
        while True:
            h = self.head
            t = self.tail
            if h == t:
                pyb.wfi()
                continue
            n = (h - t) if h > t else (RING - t)       # the contiguous piece
            rx.push(self.ring, t, n)
            self.tail = (t + n) % RING
            self.pushed += n
            while self.can.any(0):
                self.can.recv(0, self.rx_msg)
                m = self.rx_msg
                rx.on_can(m[0], self.rx_buf, len(m[3]))
            if self.pushed >= 8:                       # about once a millisecond
                self.pushed = 0
                k = rx.collect()
                for i in range(k):
                    try:
                        self.can.send(rx.q_buf[i], rx.q_id[i], timeout=0)
                    except OSError:
                        pass                           # bus off / no ack: the MWD's timeout copes
