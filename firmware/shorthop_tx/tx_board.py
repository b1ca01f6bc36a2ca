"""Board layer of the near-bit transmitter sub (STM32 pyboard-class): the only module
of this target that touches hardware.

- **Sensing.** A 2 kHz timer interrupt reads the 13 analog front-end channels
  (``CH_PINS``, in ``tx_sensors`` order) into a ring of ``RING`` samples. The ISR
  allocates nothing: it only calls ``ADC.read`` and stores small ints. The main loop
  converts each sample to signed 16-bit counts, ``(v - 2048) << 4`` from the 12-bit
  ADC, and calls ``TxSub.step``. The ring holds 256 ms, so it carries the sampling
  through the feature computation at the end of a window (about 73 ms on the
  WebAssembly port, see ``tests/benchmarks/bench_tx_dsp.py``). An overrun is counted
  and the oldest samples are dropped.
- **Transmitting.** When a window queues a burst, the whole burst (``TxSub.fill``) is
  converted to the 12-bit DAC's offset code. It is written by DMA at 8 kHz
  (``DAC.write_timed``, one shot) to the gap driver, so sending costs the CPU
  nothing.
- **Debug UART.** Each block sent also goes out on the debug UART as
  ``sh_packet.SYNC_BYTES`` + the 40 bytes, so ``rigloop decode`` reads a serial
  capture of it.

Not testable off a board. Everything it calls is pure logic, tested on both
interpreters (``tx_conformance``).
"""
import array

import pyb  # the board layer is the only module that imports hardware

import sh_packet as P
import sh_phy
from tx_app import TxSub

VERSION = "rigloop-shorthop-tx 0.1.0"
CH_PINS = ("X1", "X2", "X3", "X4", "X5", "X6", "X7", "X8", "X11", "X12", "X19", "X20", "X21")
RING = 512                 # samples per channel (256 ms at 2 kHz)
BURST = sh_phy.MAX_BURST_SYMS * sh_phy.SPS


class Board:
    def __init__(self, uart_id=1, baud=115200):
        self.tx = TxSub()
        self.adc = [pyb.ADC(pyb.Pin(p)) for p in CH_PINS]
        self.ring = array.array("h", [0] * (RING * 13))
        self.head = 0          # written by the ISR
        self.tail = 0          # read by the loop
        self.overruns = 0
        self.raw = array.array("h", [0] * 13)
        self.burst16 = array.array("h", [0] * BURST)
        self.burst12 = array.array("H", [0] * BURST)
        self.dac = pyb.DAC(1, bits=12)
        self.dac_timer = pyb.Timer(6, freq=sh_phy.FS_MODEM_HZ)
        self.uart = pyb.UART(uart_id, baud, timeout=0)
        self.sync = bytearray(P.SYNC_BYTES)
        self.sent = 0
        self._isr_ref = self._isr                     # bound once: the ISR must not allocate
        self.timer = pyb.Timer(4, freq=2000, callback=self._isr_ref)

    def _isr(self, _t):
        h = self.head
        nxt = (h + 1) % RING
        if nxt == self.tail:
            self.overruns += 1         # the loop fell behind: this sample is lost
            return
        base = h * 13
        adc = self.adc
        ring = self.ring
        for c in range(13):
            ring[base + c] = (adc[c].read() - 2048) << 4
        self.head = nxt

    def _send_burst(self):
        n = self.tx.fill(self.burst16, BURST)          # the whole burst at once
        b16 = self.burst16
        b12 = self.burst12
        for i in range(n):
            b12[i] = (b16[i] >> 4) + 2048
        self.dac.write_timed(memoryview(b12)[:n], self.dac_timer, mode=pyb.DAC.NORMAL)
        self.uart.write(self.sync)
        self.uart.write(self.tx.block)

    def run(self):
        print("%s ready, window %d ms" % (VERSION, self.tx.window_ms))
        raw = self.raw
        ring = self.ring
        while True:
            if self.tail == self.head:
                pyb.wfi()
                continue
            base = self.tail * 13
            for c in range(13):
                raw[c] = ring[base + c]
            self.tail = (self.tail + 1) % RING
            if self.tx.step(raw) and self.tx.sent != self.sent:
                self.sent = self.tx.sent
                self._send_burst()
