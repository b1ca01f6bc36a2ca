"""Authenticated frames on the rig bus: a MAC and freshness per secured frame, in the
layout of AUTOSAR SecOC's *secured PDU collection* (the authentic frame unchanged,
then a cryptographic frame that carries its truncated freshness and MAC), verified
before any effect.  The layout is defined here and in rig.dbc (messages ``*Auth``);
``host/codecs/secoc.py`` implements the same with Python's ``hmac`` and
``tests/vectors/secoc.json`` holds golden frames both must reproduce.

Why a second frame: classic CAN carries 8 data bytes and the secured messages
already use them; CAN FD would need FD transceivers and adapters on every node, a
reduced payload would change every message.  Cost: one more 8-byte frame per
secured frame (the drawworks and top-drive commands share one), i.e. about 130 bits
on the wire each; see docs/security.md for the bus load.

Auth frame (DLC 8, one CAN id per sender: RigIOAuth 0x10F, CtrlAuth 0x20F, HmiAuth
0x30F, SurfaceAuth 0x31F, CtrlStatusAuth 0x40F; each id above the ids it covers)::

    byte 0      AuthLink: the low byte of the secured frame's id (the sender's
                secured ids differ in it); CtrlAuth link 0x00 covers the pair
                DrawworksCmd 0x200 + TopDriveCmd 0x201 of the same step;
                CtrlStatusAuth 0x40F covers SecStatus (0x09) and SecFresh (0x0A)
    bytes 1-2   AuthFresh: low 16 bits of the 32-bit freshness counter, little-endian
    bytes 3-7   AuthMac: the first 5 bytes (40 bits) of the HMAC-SHA-256 tag

MAC input ("data to authenticator"), at most 29 bytes::

    id (2 bytes, big-endian), dlc (1), the dlc data bytes
    [for the pair: the same for the second frame]
    epoch (2, big-endian), counter (4, big-endian)

Freshness: ``epoch`` is the controller's boot count (its board layer persists it
and calls :meth:`SecBus.set_epoch`; SecStatus announces it, authenticated); every
sender's counter restarts at 1 in a new epoch, so frames captured before a reboot
fail the MAC after it.  The receiver rebuilds the full counter from the 16 bits on
the wire as the value nearest above its last accepted one, accepts a counter that is
new - above the last, or one of the ``WINDOW`` (16) below it not seen yet (CAN
arbitration may reorder one sender's queued frames) - and only then, after the MAC
has verified, advances its window (MAVLink 2: verify before advancing).  A sender
that restarted mid-epoch resumes from SecFresh (the controller's last accepted
counter of each stream, authenticated).

The receiver holds a secured frame until its auth frame arrives (at most one
control step later), then returns it for dispatch; anything else is dropped and
counted by reason (``rej``, sent in SecStatus):

=====  ===========  ===========================================================
index  name         what was dropped
=====  ===========  ===========================================================
0      BAD_MAC      auth frame whose MAC does not verify
1      REPLAY       freshness not new (a replay, or a counter from before a resync)
2      UNAUTH       secured frame without its auth frame (or an auth frame with no
                    frame to cover), a replaced or expired pending frame
3      HYGIENE      extended id, remote frame, DLC not the data length, CAN FD or
                    error frame: never aliased to a standard frame
4      NO_KEY       secured or auth frame while no key is provisioned
=====  ===========  ===========================================================

Small ints only (counters as 16-bit halves); allocation-free per frame and per
step.  Errors: none raised per frame - every rejection is counted.
"""
import rig_msgs as M
from canpack import setsig
from hmac_sha256 import HmacSha256, eq_const

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

MAC_BYTES = const(5)
WINDOW = const(16)
MAC_BUDGET = const(8)       # MAC checks per control step; beyond, frames are dropped (UNAUTH)

# frame flags given by the link layer to on_frame (bus hygiene)
F_EXTENDED = const(1)
F_REMOTE = const(2)
F_DLC_MISMATCH = const(4)
F_FD_OR_ERROR = const(8)

# rejection reasons (index into SecBus.rej)
R_BAD_MAC = const(0)
R_REPLAY = const(1)
R_UNAUTH = const(2)
R_HYGIENE = const(3)
R_NO_KEY = const(4)
N_REASONS = const(5)
REASON_NAMES = ("bad_mac", "replay", "unauth", "hygiene", "no_key")

# receive streams (senders the controller verifies) and their auth ids
S_RIG_IO = const(0)
S_HMI = const(1)
S_SURFACE = const(2)
N_RX = const(3)
AUTH_IDS = (M.ID_RIG_IOAUTH, M.ID_HMI_AUTH, M.ID_SURFACE_AUTH)
STREAM_OF_AUTH = {M.ID_RIG_IOAUTH: 0, M.ID_HMI_AUTH: 1, M.ID_SURFACE_AUTH: 2}
STREAM_BASE = (0x100, 0x300, 0x300)      # secured id = base | AuthLink

# every secured id the controller receives -> its stream (its sender)
SECURED = {
    M.ID_RIG_IO: S_RIG_IO,
    M.ID_SET_POINTS: S_HMI, M.ID_LIMITS: S_HMI, M.ID_DRILL_PLAN: S_HMI, M.ID_COMMAND: S_HMI,
    M.ID_MANUAL_CMD: S_HMI, M.ID_HEARTBEAT: S_HMI, M.ID_IDENT_CONFIG: S_HMI,
    M.ID_AUTO_DRILL_CMD: S_HMI, M.ID_AUTO_DRILL_WOB_ENV: S_HMI, M.ID_AUTO_DRILL_RPM_ENV: S_HMI,
    M.ID_DOWNHOLE_RESULT: S_SURFACE,
}
# pending slot of each secured id
SLOT = {}
for _i, _k in enumerate(sorted(SECURED)):
    SLOT[_k] = _i
N_SLOTS = len(SLOT)

# CtrlAuth links of the controller's own secured frames (SecStatus/SecFresh go with
# CtrlStatusAuth 0x40F, an id above theirs: a CAN controller that sends its mailboxes
# lowest id first must not send an auth frame before the frame it covers)
LINK_DRIVES = const(0x00)      # DrawworksCmd + TopDriveCmd of one step
LINK_SEC_STATUS = M.ID_SEC_STATUS & 0xFF
LINK_SEC_FRESH = M.ID_SEC_FRESH & 0xFF


def mac_input(m, off, can_id, d, dlc):
    """Append id, dlc and data to the MAC input ``m`` at ``off``; returns the new end."""
    m[off] = can_id >> 8
    m[off + 1] = can_id & 0xFF
    m[off + 2] = dlc
    off += 3
    i = 0
    while i < dlc:
        m[off + i] = d[i]
        i += 1
    return off + dlc


def put_fresh(m, off, epoch, hi, lo):
    """Append epoch and the 32-bit counter (as halves hi, lo), big-endian."""
    m[off] = epoch >> 8
    m[off + 1] = epoch & 0xFF
    m[off + 2] = hi >> 8
    m[off + 3] = hi & 0xFF
    m[off + 4] = lo >> 8
    m[off + 5] = lo & 0xFF
    return off + 6


class SecBus:
    """The controller's side: verify the three receive streams, sign its own frames."""

    def __init__(self):
        self.mac = HmacSha256()
        self.key_id = 0
        self.epoch = 0
        self.m = bytearray(64)            # MAC input
        self.tag = bytearray(32)
        self.rej = [0] * N_REASONS        # saturating counts by reason
        self.accepted = 0
        # receive window per stream: last accepted counter (halves) and the bitmap of
        # the WINDOW counters at and below it already accepted (bit k = last - k)
        self.last_hi = [0] * N_RX
        self.last_lo = [0] * N_RX
        self.seen = [0xFFFF] * N_RX
        self.adv_step = [0] * N_RX        # step of the last advance: the back window is open
                                          # only in that step and the next (reordering, not delay)
        self.macs = 0                     # MAC checks this step (budget MAC_BUDGET)
        # pending secured frames, one slot per secured id
        self.p_buf = [bytearray(8) for _ in range(N_SLOTS)]
        self.p_dlc = [0] * N_SLOTS
        self.p_step = [-1] * N_SLOTS      # step it arrived in; -1 empty
        self.p_id = [0] * N_SLOTS
        for k in SLOT:
            self.p_id[SLOT[k]] = k
        self.step_no = 0
        # the frame to dispatch after a verified auth frame
        self.out_id = 0
        self.out_buf = self.p_buf[0]
        self.out_dlc = 0
        # transmit counter (CtrlAuth stream)
        self.tx_hi = 0
        self.tx_lo = 0

    @property
    def keyed(self):
        return self.mac.keyed

    def set_key(self, key, key_id=0):
        """Provision the rig key (boot time: allocates).  ``key_id`` 0..63 names it in
        SecStatus (rotation increments it)."""
        self.mac.set_key(key)
        self.key_id = key_id & 0x3F

    def set_epoch(self, epoch):
        """Start epoch ``epoch`` (1..65535, the board's boot count): every stream's
        window restarts, the transmit counter restarts at 0."""
        self.epoch = epoch & 0xFFFF
        i = 0
        while i < N_RX:
            self.last_hi[i] = 0
            self.last_lo[i] = 0
            self.seen[i] = 0xFFFF
            i += 1
        self.tx_hi = 0
        self.tx_lo = 0

    def _count(self, reason):
        if self.rej[reason] < 0x3FFFFFFF:
            self.rej[reason] += 1

    # ----------------------------------------------------------------- receive
    def receive(self, can_id, d, dlc, flags):
        """Classify one received frame.  Returns 0: not secured, dispatch it now;
        1: held or dropped (counted); 2: an auth frame verified - dispatch
        ``out_id``/``out_buf``/``out_dlc``."""
        if flags:
            self._count(R_HYGIENE)
            return 1
        s = SECURED.get(can_id, -1)
        if s >= 0:
            if not self.mac.keyed:
                self._count(R_NO_KEY)
                return 1
            k = SLOT[can_id]
            if self.p_step[k] >= 0:
                self._count(R_UNAUTH)          # replaced before its auth frame came
            b = self.p_buf[k]
            i = 0
            while i < dlc:
                b[i] = d[i]
                i += 1
            self.p_dlc[k] = dlc
            self.p_step[k] = self.step_no
            return 1
        s = STREAM_OF_AUTH.get(can_id, -1)
        if s < 0:
            return 0
        if not self.mac.keyed:
            self._count(R_NO_KEY)
            return 1
        if dlc != M.DLC_HMI_AUTH:
            self._count(R_HYGIENE)
            return 1
        sid = STREAM_BASE[s] | d[0]
        k = SLOT.get(sid, -1)
        if k < 0 or SECURED[sid] != s or self.p_step[k] < 0:
            self._count(R_UNAUTH)
            return 1
        if self.macs >= MAC_BUDGET:
            # a burst of auth frames must not stretch the control step: drop, count
            self.p_step[k] = -1
            self._count(R_UNAUTH)
            return 1
        lo = d[1] | (d[2] << 8)
        last_lo = self.last_lo[s]
        last_hi = self.last_hi[s]
        delta = (lo - last_lo) & 0xFFFF
        back = 0
        if delta == 0:
            self._count(R_REPLAY)
            return 1
        if delta > 0xFFFF - WINDOW + 1:        # within the window below the last
            back = 0x10000 - delta
            # only right after the window advanced: one node's queued frames reordered
            # by arbitration, not a frame held back (suppressed, then replayed later)
            if (self.seen[s] >> back) & 1 or ((self.step_no - self.adv_step[s]) & 0x3FFFFFFF) > 1:
                self._count(R_REPLAY)
                return 1
            hi = last_hi - 1 if lo > last_lo else last_hi
            if hi < 0:
                self._count(R_REPLAY)
                return 1
        else:
            hi = last_hi + 1 if lo < last_lo else last_hi
            if hi > 0xFFFF:
                self._count(R_REPLAY)          # counter exhausted: needs a new epoch
                return 1
        m = self.m
        n = mac_input(m, 0, sid, self.p_buf[k], self.p_dlc[k])
        n = put_fresh(m, n, self.epoch, hi, lo)
        self.macs += 1
        self.mac.mac_into(m, n, self.tag, 0, MAC_BYTES)
        if not eq_const(self.tag, 0, d, 3, MAC_BYTES):
            self.p_step[k] = -1                # one MAC check per held frame
            self._count(R_BAD_MAC)
            return 1
        # verified: advance the window, release the frame
        if back:
            self.seen[s] |= 1 << back
        else:
            self.last_hi[s] = hi
            self.last_lo[s] = lo
            self.adv_step[s] = self.step_no
            # mask before the shift: the bitmap stays below 2**16 (small ints)
            self.seen[s] = ((self.seen[s] & (0xFFFF >> delta)) << delta) | 1 if delta < WINDOW else 1
        self.p_step[k] = -1
        self.out_id = sid
        self.out_buf = self.p_buf[k]
        self.out_dlc = self.p_dlc[k]
        if self.accepted < 0x3FFFFFFF:
            self.accepted += 1
        return 2

    def end_step(self):
        """After a control step: a secured frame still without its auth frame one
        step after it arrived is dropped (UNAUTH)."""
        self.step_no = (self.step_no + 1) & 0x3FFFFFFF
        self.macs = 0
        k = 0
        while k < N_SLOTS:
            st = self.p_step[k]
            if st >= 0 and ((self.step_no - st) & 0x3FFFFFFF) > 1:
                self.p_step[k] = -1
                self._count(R_UNAUTH)
            k += 1

    # ---------------------------------------------------------------- transmit
    def sign(self, link, id1, b1, n1, id2, b2, n2, out):
        """Fill the CtrlAuth frame ``out`` (8 bytes) for the frame ``id1`` (and, with
        ``id2`` >= 0, the frame ``id2`` sent with it).  Without a key: a zero MAC
        (receivers refuse it).  Advances the transmit counter."""
        lo = (self.tx_lo + 1) & 0xFFFF
        if lo == 0:
            if self.tx_hi >= 0xFFFF:
                lo = 0xFFFF                    # counter exhausted (2**32 frames): never reuse -
                self.mac.keyed = False         # stop signing, the receivers refuse; a reboot starts an epoch
            else:
                self.tx_hi += 1
        self.tx_lo = lo
        out[0] = link
        out[1] = lo & 0xFF
        out[2] = lo >> 8
        if not self.mac.keyed:
            i = 3
            while i < 8:
                out[i] = 0
                i += 1
            return
        m = self.m
        n = mac_input(m, 0, id1, b1, n1)
        if id2 >= 0:
            n = mac_input(m, n, id2, b2, n2)
        n = put_fresh(m, n, self.epoch, self.tx_hi, lo)
        self.mac.mac_into(m, n, out, 3, MAC_BYTES)

    def fill_status(self, b):
        """SecStatus: epoch, key, and the rejection counts (8-bit, saturating)."""
        setsig(b, M.SEC_EPOCH, self.epoch)
        setsig(b, M.SEC_KEY_ID, self.key_id)
        setsig(b, M.SEC_KEYED, 1 if self.mac.keyed else 0)
        r = self.rej
        setsig(b, M.REJ_BAD_MAC, r[0] if r[0] < 255 else 255)
        setsig(b, M.REJ_REPLAY, r[1] if r[1] < 255 else 255)
        setsig(b, M.REJ_UNAUTH, r[2] if r[2] < 255 else 255)
        setsig(b, M.REJ_HYGIENE, r[3] if r[3] < 255 else 255)
        setsig(b, M.REJ_NO_KEY, r[4] if r[4] < 255 else 255)

    def fill_fresh(self, b, s):
        """SecFresh of stream ``s``: its last accepted counter, for a sender that
        restarted mid-epoch to resume above it."""
        setsig(b, M.FRESH_STREAM, s)
        setsig(b, M.FRESH_EPOCH, self.epoch)
        setsig(b, M.FRESH_HI, self.last_hi[s])
        setsig(b, M.FRESH_LO, self.last_lo[s])


class Sender:
    """One sender's signing side (any node: the rig I/O, the console, the surface
    decoder, the controller's own CtrlAuth stream is in :class:`SecBus`): used by
    the firmware conformance vectors; the host has its own in host/codecs/secoc.py."""

    def __init__(self, key, auth_id, epoch):
        self.mac = HmacSha256(key)
        self.auth_id = auth_id
        self.epoch = epoch
        self.hi = 0
        self.lo = 0
        self.m = bytearray(64)

    def sign(self, can_id, d, dlc, out):
        """Fill the auth frame ``out`` (8 bytes) for frame ``can_id``; next counter."""
        lo = (self.lo + 1) & 0xFFFF
        if lo == 0:
            self.hi = (self.hi + 1) & 0xFFFF
        self.lo = lo
        out[0] = can_id & 0xFF
        out[1] = lo & 0xFF
        out[2] = lo >> 8
        n = mac_input(self.m, 0, can_id, d, dlc)
        n = put_fresh(self.m, n, self.epoch, self.hi, lo)
        self.mac.mac_into(self.m, n, out, 3, MAC_BYTES)
