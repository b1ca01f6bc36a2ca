"""Authenticated rig-bus frames on the host: sign and verify with Python's ``hmac``.

The layout is defined in ``firmware/lib/secoc.py`` (its docstring) and rig.dbc
(``*Auth``, ``SecStatus``, ``SecFresh``); this is an independent implementation
(Python's ``hmac``/``hashlib``, not the firmware's small-int SHA-256), held to the
firmware by the golden vectors ``tests/vectors/secoc.json`` in tests/test_secoc.py.

Who uses it: the HIL's console, rig I/O node and surface decoder sign their secured
frames (:class:`Signer`), the HIL's drives verify the controller's drive commands
(:class:`Verifier`), and every host tool that sends commands signs them.

Freshness: a :class:`Signer` needs the controller's epoch (its boot count, in
SecStatus) before it can sign; :meth:`Signer.on_frame` takes it from the
controller's authenticated SecStatus and SecFresh frames (a new epoch restarts the
counter at 1; a SecFresh of the signer's own stream moves the counter above the
controller's last accepted value, for a tool that starts while the controller runs).
"""
from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass, field

# The HIL's key: public, for the emulator and tests only - never provision it on a real rig.
TEST_KEY: bytes = hashlib.sha256(b"rigloop HIL test key - never on a real rig").digest()
TEST_KEY_ID = 0

MAC_BYTES = 5            # 40-bit truncated tag (bytes 3..7 of the auth frame)
WINDOW = 16              # receive window below the last accepted counter

# auth frame id of each sender, and the base of its secured ids (secured = base | link)
RIG_IO_AUTH, CTRL_AUTH, HMI_AUTH, SURFACE_AUTH = 0x10F, 0x20F, 0x30F, 0x31F
CTRL_STATUS_AUTH = 0x40F   # SecStatus/SecFresh's (the controller's counter, like CtrlAuth)
AUTH_IDS = (RIG_IO_AUTH, CTRL_AUTH, HMI_AUTH, SURFACE_AUTH, CTRL_STATUS_AUTH)
BASE = {RIG_IO_AUTH: 0x100, CTRL_AUTH: 0x200, HMI_AUTH: 0x300, SURFACE_AUTH: 0x300, CTRL_STATUS_AUTH: 0x400}
STREAM = {RIG_IO_AUTH: 0, HMI_AUTH: 1, SURFACE_AUTH: 2}     # SecFresh's FreshStream
SECURED = {0x104: RIG_IO_AUTH, **{i: HMI_AUTH for i in range(0x300, 0x30A)}, 0x30A: SURFACE_AUTH}
DRIVE_IDS = (0x200, 0x201)       # DrawworksCmd + TopDriveCmd, one CtrlAuth (link 0x00)
SEC_STATUS, SEC_FRESH = 0x409, 0x40A
REASONS = ("bad_mac", "replay", "unauth", "hygiene", "no_key")


CTRL_LINKS = {SEC_STATUS & 0xFF: SEC_STATUS, SEC_FRESH & 0xFF: SEC_FRESH}


def secured_id(auth_id: int, link: int) -> int:
    """The secured frame an auth frame's link names (CtrlAuth: 0x09 SecStatus, 0x0A
    SecFresh; link 0x00 is the drive pair)."""
    if auth_id == CTRL_STATUS_AUTH:
        return CTRL_LINKS.get(link, -1)
    if auth_id == CTRL_AUTH:
        return -1                        # CtrlAuth covers only the drive pair (link 0x00)
    return BASE[auth_id] | link


def mac_input(parts: list[tuple[int, bytes]], epoch: int, counter: int) -> bytes:
    """The MAC's input: each (id, data) as id (2 bytes BE), dlc, data; then the
    epoch (2 BE) and the 32-bit counter (4 BE)."""
    out = bytearray()
    for can_id, data in parts:
        out += can_id.to_bytes(2, "big") + bytes([len(data)]) + bytes(data)
    return bytes(out + epoch.to_bytes(2, "big") + counter.to_bytes(4, "big"))


def auth_frame(key: bytes, link: int, parts: list[tuple[int, bytes]], epoch: int, counter: int) -> bytes:
    """The 8-byte auth frame: link, counter's low 16 bits (LE), 40-bit tag."""
    tag = hmac.new(key, mac_input(parts, epoch, counter), hashlib.sha256).digest()[:MAC_BYTES]
    return bytes([link & 0xFF]) + (counter & 0xFFFF).to_bytes(2, "little") + tag


@dataclass
class Signer:
    """One sender's stream: ``sign(can_id, data)`` -> the auth frame to send after it.

    ``epoch`` None: not yet known (no SecStatus seen): :meth:`sign` raises
    :class:`NoEpoch` and the caller waits (a frame signed for the wrong epoch would
    only be refused)."""
    key: bytes
    auth_id: int
    epoch: int | None = None
    counter: int = 0

    def sign(self, can_id: int, data: bytes) -> bytes:
        if self.epoch is None:
            raise NoEpoch("the controller's epoch is not known yet: wait for its SecStatus frame")
        if can_id & ~0xFF != BASE[self.auth_id] & ~0xFF:
            raise ValueError(f"0x{can_id:03X} is not a frame of auth stream 0x{self.auth_id:03X}")
        self.counter += 1
        return auth_frame(self.key, can_id & 0xFF, [(can_id, bytes(data))], self.epoch, self.counter)

    def on_verified(self, can_id: int, data: bytes) -> None:
        """Follow the controller's epoch and resync frames: call with the SecStatus
        and SecFresh frames a CtrlAuth :class:`Verifier` returned."""
        if can_id == SEC_STATUS:
            e = int.from_bytes(data[0:2], "little")
            if e != self.epoch:
                self.epoch = e
                self.counter = 0
        elif can_id == SEC_FRESH and data[0] == STREAM.get(self.auth_id, -1):
            e = int.from_bytes(data[1:3], "little")
            last = (int.from_bytes(data[3:5], "little") << 16) | int.from_bytes(data[5:7], "little")
            if e == self.epoch and last >= self.counter:
                self.counter = last + 1


class NoEpoch(RuntimeError):
    """The signer does not know the controller's epoch yet."""


@dataclass
class Verifier:
    """The receiving side of one auth stream (the HIL's drives, or a console that
    checks the controller's SecStatus): holds each secured frame until its auth
    frame and returns the frames that verified.

    ``push(can_id, data)`` returns a list of verified (id, data) frames (empty while
    waiting, or on a rejection, which is counted in ``rejected[reason]``)."""
    key: bytes
    auth_id: int
    ids: tuple[int, ...]               # secured ids of this stream
    epoch: int | None = None
    extra_auth: tuple[int, ...] = ()   # more auth ids on the same counter (CtrlStatusAuth)
    last: int = 0
    seen: int = 0xFFFF
    pending: dict[int, bytes] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=lambda: {r: 0 for r in REASONS})
    accepted: int = 0
    step_no: int = 0                   # end_step() counts control steps, as the firmware's SecBus
    adv_step: int = 0
    pending_step: dict[int, int] = field(default_factory=dict)

    def end_step(self) -> None:
        """After a control step: held frames older than one step expire (UNAUTH), and
        the window below the last counter closes one step after it advanced - the
        firmware's rules (call it once per step to mirror them)."""
        self.step_no += 1
        for i in [i for i, st in self.pending_step.items() if self.step_no - st > 1 and i in self.pending]:
            del self.pending[i]
            self.rejected["unauth"] += 1

    def push(self, can_id: int, data: bytes) -> list[tuple[int, bytes]]:
        if can_id in self.ids:
            if can_id in self.pending:
                self.rejected["unauth"] += 1
            self.pending[can_id] = bytes(data)
            self.pending_step[can_id] = self.step_no
            return []
        if can_id != self.auth_id and can_id not in self.extra_auth:
            return []
        auth_id = can_id
        if len(data) != 8:
            self.rejected["hygiene"] += 1
            return []
        link = data[0]
        pair = auth_id == CTRL_AUTH and link == 0
        if pair:
            parts = [(i, self.pending[i]) for i in DRIVE_IDS if i in self.pending]
        else:
            sid = secured_id(auth_id, link)
            parts = [(sid, self.pending[sid])] if sid in self.pending else []
        if not parts or (pair and len(parts) != 2):
            self.rejected["unauth"] += 1
            return []
        lo = int.from_bytes(data[1:3], "little")
        if parts[0][0] == SEC_STATUS and newer(int.from_bytes(parts[0][1][0:2], "little"), self.epoch):
            # the controller restarted: verify in its new epoch, from a fresh window
            e = int.from_bytes(parts[0][1][0:2], "little")
            want = auth_frame(self.key, link, parts, e, lo)
            if not hmac.compare_digest(want[3:], bytes(data[3:8])):
                self.rejected["bad_mac"] += 1
                return []
            self.new_epoch(e)
            self._advance(lo)
            del self.pending[SEC_STATUS]
            self.accepted += 1
            return parts
        if self.epoch is None:
            self.pending.clear()                  # nothing is verifiable before the first SecStatus:
            return []                             # waiting, not a rejection
        counter = self._candidate(lo)
        if counter is None:
            self.rejected["replay"] += 1
            return []
        want = auth_frame(self.key, link, parts, self.epoch, counter)
        if not hmac.compare_digest(want[3:], bytes(data[3:8])):
            self.rejected["bad_mac"] += 1
            for i, _ in parts:                    # one MAC check per held frame
                self.pending.pop(i, None)
            return []
        self._advance(counter)
        for i, _ in parts:
            del self.pending[i]
        self.accepted += 1
        return parts

    def _candidate(self, lo: int) -> int | None:
        delta = (lo - self.last) & 0xFFFF
        if delta == 0:
            return None
        if delta > 0xFFFF - WINDOW + 1:
            back = 0x10000 - delta
            c = self.last - back
            late = self.step_no - self.adv_step > 1       # reordering only, not a held-back frame
            return None if c < 0 or late or (self.seen >> back) & 1 else c
        return self.last + delta

    def _advance(self, counter: int) -> None:
        if counter < self.last:
            self.seen |= 1 << (self.last - counter)
        else:
            d = counter - self.last
            self.seen = ((self.seen << d) | 1) & 0xFFFF if d < WINDOW else 1
            self.last = counter
            self.adv_step = self.step_no

    def new_epoch(self, epoch: int) -> None:
        """The controller restarted (a verified SecStatus with a newer epoch): the
        window restarts.  Only a newer epoch is followed (:func:`newer`): an older
        one would let frames captured in it be replayed."""
        self.epoch = epoch
        self.last, self.seen = 0, 0xFFFF


def newer(epoch: int, current: int | None) -> bool:
    """``epoch`` is after ``current`` in the 16-bit boot count (serial-number
    arithmetic: up to 32767 boots ahead), or there is no current epoch."""
    return current is None or 0 < ((epoch - current) & 0xFFFF) < 0x8000
