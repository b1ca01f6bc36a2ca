"""Board layer of the virtual board: the rig controller under the real MicroPython
interpreter (npm WebAssembly port) inside a Node process (``rigloop vboard``), its
UART a loopback socket.

``main.py`` calls :func:`start`, which hands the board to the Node host
(``host/boards/vboard_device.mjs``) with ``hostio.attach`` and returns - the host plays
the board's interrupt side: it calls :meth:`VirtualBoard.feed` with every chunk of
received UART bytes, and on a free-running clock :meth:`VirtualBoard.tick` from its
own timer every control period.  Both return the bytes to transmit as a hex string
(the JS boundary passes text, not buffers).

Lockstep mode: steps run only on HilSync ticks (see rc_link).  Free-running mode:
the board runs on its timer like a real board, HilSync is not used.

At boot (:func:`start`) rc_boot verifies the bundle and the config files, advances
the boot epoch and loads the rig key; a refused file leaves the controller
unattached (the UART drops every byte: nothing moves) and the boot line says why.
The key and the epoch go to the protocol's authenticator (``proto.sec``).
"""
import binascii

from rc_app import RigController
from rc_protocol import RigProtocol
from rc_config import load
from rc_link import BoardLink
from rc_codes import F_CONFIG
import rc_schedule
import rc_boot

CONFIG_PATH = "/rig_config.json"
VERSION = "rigloop-rc 0.1.0 (virtual board)"


class VirtualBoard:
    def __init__(self, config_path=CONFIG_PATH, schedule_path=rc_schedule.SCHEDULE_PATH, boot=None):
        ld = load(config_path)
        cfg, self.schedule_error = rc_schedule.apply(ld.cfg, schedule_path)
        self.ctrl = RigController(cfg, ld.source, ld.error)
        if self.schedule_error:
            self.ctrl.raise_fault(F_CONFIG)    # warning: the config's own schedule is used
        self.schedule = cfg is not ld.cfg
        self.proto = RigProtocol(self.ctrl)
        if boot is not None and hasattr(self.proto, "sec"):
            if boot.key is not None:
                self.proto.sec.set_key(boot.key, boot.key_id)
            self.proto.sec.set_epoch(boot.epoch)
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


def make(config_path=CONFIG_PATH, schedule_path=rc_schedule.SCHEDULE_PATH, boot=None):
    return VirtualBoard(config_path, schedule_path, boot)


def start(config_path=CONFIG_PATH, root=""):
    """Boot entry of a flashed virtual board (``main.py``): verify the bundle and the
    configs (rc_boot), attach the controller to the host's UART and announce the
    firmware version on the console; a refused file: announce it, attach nothing."""
    import hostio  # provided by the Node host (host/boards/vboard_device.mjs)
    v = rc_boot.boot(root)
    if not v.ok:
        print("%s %s" % (VERSION, rc_boot.describe(v)))
        return None
    b = make(v.configs.get(config_path, config_path),
             v.configs.get(rc_schedule.SCHEDULE_PATH, rc_schedule.SCHEDULE_PATH), v)
    hostio.attach(b)
    print("%s ready, config %s, schedule %s, %s" % (
        VERSION, ("builtin", "file", "invalid file, builtin used")[b.config_source],
        "file" if b.schedule else ("REFUSED: " + b.schedule_error if b.schedule_error else "config"),
        rc_boot.describe(v)))
    return b
