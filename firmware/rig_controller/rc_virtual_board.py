"""Board layer of the virtual board: the rig controller under the real MicroPython
interpreter (npm WebAssembly port) inside a Node process, its serial port being the
process's stdin/stdout (a pty the HIL opens with pyserial).

The Node host (``host/mp/vboard.mjs``) plays the board's interrupt side: it calls
:meth:`VirtualBoard.feed` with every chunk of received bytes, and in free-running
mode :meth:`VirtualBoard.tick` from its own timer every control period.  Both return
the bytes to transmit as a hex string (the JS boundary passes text, not buffers).

Lockstep mode: steps run only on HilSync ticks (see rc_link).  Free-running mode:
the board runs on its timer like a real board, HilSync is not used.
"""
import binascii

from rc_app import RigController
from rc_protocol import RigProtocol
from rc_config import load
from rc_link import BoardLink

CONFIG_PATH = "/rig_config.json"
VERSION = "rigloop-rc 0.1.0 (virtual board)"


class VirtualBoard:
    def __init__(self, config_path=CONFIG_PATH):
        ld = load(config_path)
        self.ctrl = RigController(ld.cfg, ld.source, ld.error)
        self.proto = RigProtocol(self.ctrl)
        self.link = BoardLink(self.ctrl, self.proto)
        self.dt_us = ld.cfg["dt_us"]
        self.config_source = ld.source

    def _drain(self):
        link = self.link
        n = link.n_out
        if n == 0:
            return ""
        link.n_out = 0
        return binascii.hexlify(bytes(link.out[:n])).decode()  # I/O path, not the control step

    def feed(self, chunk):
        data = bytes(chunk)
        self.link.feed(data, len(data))
        return self._drain()

    def tick(self):
        self.link.step(self.dt_us)
        return self._drain()


def make(config_path=CONFIG_PATH):
    return VirtualBoard(config_path)
