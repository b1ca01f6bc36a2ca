"""A hostile node on the rig bus (issue 21): it listens to the traffic of the honest
nodes and the controller and, each control step, injects frames per the scenario's
``[[attack]]`` program.  Every attack must fail: the rig never leaves its commanded
state because of a forged, replayed or aliased frame, a flood ends in the safe state,
and the controller's SecStatus counts the rejections by reason (docs/security.md,
"Attacks in the HIL").

Where it sits: on the CAN transport it is a real second python-can node - a third
``can.Bus`` on the link's virtual channel (``links.CanInProcess.intruder``) sending
``can.Message``\\ s with the extended/remote/DLC flags as python-can sets them; the
controller's bus object receives them like any other node's.  On the serial
transport it writes into the byte stream to the controller (encoded frames, or raw
bytes for what the serial framing cannot express: an extended id or a DLC that is
not the data length, which the firmware's decoder drops as ``bad_len``), and frames
aimed at the drives into the stream from the controller.

Kinds (``kind``; keys in :data:`ATTACK_KEYS`):

==========  =========================================================================
``spoof``   standard data frames ``id`` (one id or a list, e.g. the drive pair): the
            frame the attacker last saw with that id (this step's real one when it
            is placed ``after`` it, as a node reacting on the bus would), or zeros,
            with ``signals`` (DBC names) changed; a secured frame gets an auth frame
            per ``auth``: ``none``, ``garbage`` (random MAC, next counter),
            ``wrong_key`` (a correct-looking MAC under another key) or ``captured``
            (the last auth frame seen for that frame: a real MAC over other data)
``replay``  the frame ``id`` as captured last before ``capture_t`` (default: the
            attack's ``t``), with the auth frame that followed it (``auth =
            "captured"``, the default) or alone (``auth = "none"``)
``alias``   the spoofed payload with a 29-bit (extended) identifier ``id``
``remote``  a remote frame for ``id`` with DLC ``dlc`` (default: the DBC length) and
            no data
``dlc``     a data frame for ``id`` whose DLC (``dlc``, default 8) is longer than
            its data (the spoofed payload, cut to ``data_len`` bytes)
``flood``   id ``id`` (default 0x000), 8 bytes, at every free slot of the bus
==========  =========================================================================

Timing: active from ``t`` to ``t_end`` (or ``t + duration``); ``rate_hz`` injections
a second (0: every control step, 100 Hz in the lab set); ``after``: the id of an
honest frame the injection follows in the same step (default: queued at the start
of the step, where arbitration orders it).

Bus load (``links.BusArbiter``): with an attacker the step's frames share the bus
capacity (bit rate x dt, 500 kbit/s by default) by CAN arbitration; see its docstring.
Without an attacker nothing changes (no arbiter is built).
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field

import can

from rigloop.codecs import secoc as S
from rigloop.codecs.common import crc16

from . import links as L

ATTACK_KINDS = ("spoof", "replay", "alias", "remote", "dlc", "flood")
AUTH_MODES = ("none", "garbage", "wrong_key", "captured")
# scenario keys of one [[attack]] table (scenario.parse_attacks checks them)
ATTACK_KEYS = {"kind": str, "t": float, "t_end": float, "duration": float, "rate_hz": float, "id": object,
               "signals": dict, "auth": str, "after": int, "dlc": int, "data_len": int, "capture_t": float,
               "note": str}
WRONG_KEY = bytes(range(32))           # the attacker's own key (not the rig's)


@dataclass
class Attack:
    """One ``[[attack]]`` entry (see the module docstring)."""
    kind: str
    t: float
    t_end: float = math.inf
    rate_hz: float = 0.0               # injections per second; 0: every control step
    ids: tuple[int, ...] = ()          # target ids (flood: default 0x000)
    signals: dict = field(default_factory=dict)   # DBC signal name -> value (spoof, alias, dlc)
    auth: str = "none"                 # none | garbage | wrong_key | captured (replay default: captured)
    after: int = -1                    # place after this honest frame of the step; -1: at its start
    dlc: int = -1                      # remote/dlc: the DLC to claim (-1: DBC length / 8)
    data_len: int = 2                  # dlc: data bytes actually sent
    capture_t: float = -1.0            # replay: use the frame seen last before this (-1: t)
    note: str = ""

    def active(self, t: float) -> bool:
        return self.t <= t < self.t_end


def _db():
    import cantools
    from rigloop.firmware_tools import paths
    db = cantools.database.load_file(str(paths.firmware_root() / "lib" / "rig.dbc"))
    assert isinstance(db, cantools.database.can.Database)     # a .dbc file loads as a CAN database
    return db


def serial_raw(id_field: int, dlc_field: int, data: bytes) -> bytes:
    """Wire bytes (COBS + delimiter, correct CRC) of a serial frame with any 16-bit id
    field and DLC byte, also those the framing forbids (id > 0x7FF: an 'extended'
    id; a DLC that is not the data length): the firmware's decoder drops them as
    ``bad_len``."""
    raw = bytes((id_field & 0xFF, (id_field >> 8) & 0xFF, dlc_field & 0xFF)) + bytes(data)
    c = crc16(raw)
    out = bytearray()
    for chunk in (raw + bytes((c >> 8, c & 0xFF))).split(b"\x00"):
        out.append(len(chunk) + 1)
        out += chunk
    out.append(0)
    return bytes(out)


class Attacker:
    """The hostile node.  Per step the runner calls :meth:`inputs` (this step's
    injections merged with the honest frames by arbitration), then :meth:`outputs`
    with the link's answer (the controller's frames share what is left of the bus),
    then :meth:`observe` with what it could capture."""

    def __init__(self, attacks: list[Attack], dt: float, bitrate: int = 500_000, seed: int = 0):
        self.attacks = attacks
        self.dt = dt
        self.arbiter = L.BusArbiter(bitrate, dt)
        self.rng = random.Random(seed ^ 0xA77AC)
        self.db = _db()
        self.last: dict[int, bytes] = {}                  # id -> last data seen on the bus
        self.last_auth: dict[int, bytes] = {}             # secured id -> the auth frame that followed it
        self.frozen: dict[int, dict[int, tuple[bytes, bytes | None]]] = {}   # replay snapshots per attack
        self.counters: dict[int, int] = {}                # auth id -> last freshness counter (low 16) seen
        self.epoch = 1
        self.injected: dict[str, int] = {k: 0 for k in ATTACK_KINDS}
        self.frames_sent = 0
        self.started: dict[int, int] = {}                  # attack index -> its first step
        self.windows = [(a.t, a.t_end) for a in attacks]

    def active(self, t: float) -> bool:
        return any(a.active(t) for a in self.attacks)

    # ------------------------------------------------------------ capturing
    def observe(self, frames) -> None:
        """Frames that went over the bus this step (honest, controller's; the
        attacker's own are skipped): the last of each id, and the auth frame that
        followed each secured frame."""
        for f in frames:
            if isinstance(f, L.Foreign):
                continue
            fid, data = f
            if fid in S.AUTH_IDS and len(data) == 8:
                self.counters[fid] = data[1] | data[2] << 8
                sid = 0x200 if fid == S.CTRL_AUTH and data[0] == 0 else S.secured_id(fid, data[0])
                if sid >= 0:
                    self.last_auth[sid] = bytes(data)
            elif fid == S.SEC_STATUS and len(data) >= 2:
                self.epoch = data[0] | data[1] << 8
            self.last[fid] = bytes(data)

    # ----------------------------------------------------------- building
    def _payload(self, fid: int, signals: dict, honest: dict[int, bytes], after: int) -> bytes:
        """The frame ``fid`` as last seen (this step's real one when following it),
        or zeros, with ``signals`` changed (those of this message)."""
        try:
            msg = self.db.get_message_by_frame_id(fid & 0x7FF)
        except KeyError:
            return bytes(8)
        base = honest.get(fid) if after >= 0 and fid in honest else self.last.get(fid)
        if base is None or len(base) != msg.length:
            base = bytes(msg.length)
        sig = {s.name for s in msg.signals}
        mine = {k: v for k, v in signals.items() if k in sig}
        if not mine:
            return base
        vals = dict(msg.decode(base, decode_choices=False, scaling=True))
        vals.update(mine)
        return bytes(msg.encode(vals, scaling=True, strict=False))

    def _auth(self, mode: str, parts: list[tuple[int, bytes]]) -> bytes | None:
        """The auth frame an attacker can make for ``parts`` (mode ``auth``), or None."""
        fid = parts[0][0]
        aid = S.CTRL_AUTH if fid in S.DRIVE_IDS else S.SECURED.get(fid)
        if aid is None or mode == "none":
            return None
        link = 0 if aid == S.CTRL_AUTH else fid & 0xFF
        nxt = (self.counters.get(aid, 0) + 100) & 0xFFFF    # fresh: ahead of what the sender uses next
        if mode == "garbage":
            return bytes([link]) + nxt.to_bytes(2, "little") + bytes(self.rng.randrange(256) for _ in range(5))
        if mode == "wrong_key":
            return S.auth_frame(WRONG_KEY, link, parts, self.epoch, nxt)
        cap = self.last_auth.get(0x200 if aid == S.CTRL_AUTH else fid)
        return cap

    def _auth_id(self, fid: int) -> int:
        return S.CTRL_AUTH if fid in S.DRIVE_IDS else S.SECURED.get(fid, -1)

    def _injections(self, k: int, t: float, honest: dict[int, bytes]) -> tuple[list[L.Foreign], L.Foreign | None]:
        out: list[L.Foreign] = []
        flood: L.Foreign | None = None
        for i, a in enumerate(self.attacks):
            if not a.active(t):
                continue
            k0 = self.started.setdefault(i, k)
            if a.kind == "replay" and i not in self.frozen:
                self.frozen[i] = {fid: (self.last[fid], self.last_auth.get(fid)) for fid in a.ids if fid in self.last}
            if a.kind == "flood":
                fid = a.ids[0] if a.ids else 0
                flood = L.Foreign(can.Message(arbitration_id=fid, data=bytes(8), is_extended_id=fid > 0x7FF),
                                  "flood")
                continue
            if a.rate_hz > 0:
                every = max(1, int(round(1.0 / (a.rate_hz * self.dt))))
                if (k - k0) % every:
                    continue
            out += self._build(i, a, honest)
        return out, flood

    def _build(self, i: int, a: Attack, honest: dict[int, bytes]) -> list[L.Foreign]:
        out: list[L.Foreign] = []

        def std(fid: int, data: bytes) -> L.Foreign:
            return L.Foreign(can.Message(arbitration_id=fid, data=data, is_extended_id=False), a.kind, a.after)

        if a.kind == "replay":
            for fid in a.ids:
                got = self.frozen[i].get(fid)
                if got is None:
                    continue
                out.append(std(fid, got[0]))
                if a.auth != "none" and got[1] is not None:
                    out.append(std(self._auth_id(fid), got[1]))
            return out
        if a.kind == "spoof":
            parts = [(fid, self._payload(fid, a.signals, honest, a.after)) for fid in a.ids]
            groups = [parts] if all(f in S.DRIVE_IDS for f, _ in parts) else [[p] for p in parts]
            for g in groups:
                out += [std(f, d) for f, d in g]
                auth = self._auth(a.auth, g)
                if auth is not None:
                    out.append(std(self._auth_id(g[0][0]), auth))
            return out
        for fid in a.ids:
            data = self._payload(fid & 0x7FF, a.signals, honest, a.after)
            if a.kind == "alias":
                m = can.Message(arbitration_id=fid, data=data, is_extended_id=True)
            elif a.kind == "remote":
                m = can.Message(arbitration_id=fid, data=b"", dlc=a.dlc if a.dlc >= 0 else len(data),
                                is_extended_id=False, is_remote_frame=True)
            else:                                            # dlc: longer than the data
                m = can.Message(arbitration_id=fid, data=data[:a.data_len], dlc=a.dlc if a.dlc >= 0 else 8,
                                is_extended_id=False, check=False)
            out.append(L.Foreign(m, a.kind, a.after))
        return out

    # ----------------------------------------------------------- per step
    def inputs(self, k: int, t: float, honest: list[L.Frame]) -> list:
        """This step's frames towards the controller: the honest ones and the
        attacker's, in the order they win the bus (``BusArbiter.inputs``)."""
        for i, a in enumerate(self.attacks):     # replay snapshots: what was seen before capture_t
            if a.kind == "replay" and i not in self.frozen and 0 <= a.capture_t <= t:
                self.frozen[i] = {fid: (self.last[fid], self.last_auth.get(fid)) for fid in a.ids if fid in self.last}
        inj, flood = self._injections(k, t, {fid: d for fid, d in honest})
        got = self.arbiter.inputs(honest, inj, flood)
        for f in got:
            if isinstance(f, L.Foreign):
                self.injected[f.kind] += 1
                self.frames_sent += 1
        return got

    def outputs(self, out: list[L.Frame], n_foreign: int = 0) -> list[L.Frame]:
        """The link's answer: the first ``n_foreign`` frames are the attacker's frames
        the drives' side received (already arbitrated); the controller's frames share
        what is left of the step's bus time with the flood."""
        return out[:n_foreign] + self.arbiter.outputs(out[n_foreign:])

    def summary(self) -> dict:
        return {"attacks": [{"kind": a.kind, "t": a.t, "t_end": a.t_end if math.isfinite(a.t_end) else None,
                             "ids": [f"0x{i:03X}" for i in a.ids], **({"note": a.note} if a.note else {})}
                            for a in self.attacks],
                "injected": {k: v for k, v in self.injected.items() if v},
                "frames_injected": self.frames_sent,
                "bus": self.arbiter.stats()}


# ``expect_rejections`` keys: the controller's SecStatus counts by reason, the HIL
# drives' refused drive commands, the controller's bad serial frames (CtrlDiag)
REJECTION_KEYS = S.REASONS + ("drives", "bad_frames")
_OPS = (">=", "<=", "==", ">", "<")


def parse_condition(text: object) -> tuple[str, int]:
    """``">0"``, ``">=5"``, ``"==0"``, ``"<3"`` or an integer (exactly that) -> (op, n);
    ValueError says what is wrong."""
    if isinstance(text, int) and not isinstance(text, bool):
        return "==", text
    if not isinstance(text, str):
        raise ValueError(f"must be a condition such as \">0\" or \"==0\", or an integer, not {text!r}")
    t = text.replace(" ", "")
    for op in _OPS:
        if t.startswith(op):
            try:
                return op, int(t[len(op):])
            except ValueError:
                break
    raise ValueError(f"{text!r} is not a condition: write \">0\", \">=N\", \"==N\", \"<N\" or \"<=N\"")


def _holds(op: str, got: int, n: int) -> bool:
    return {">=": got >= n, "<=": got <= n, "==": got == n, ">": got > n, "<": got < n}[op]


def rejection_failures(s: dict, want: dict[str, tuple[str, int]]) -> list[str]:
    """Why a run's summary ``s`` does not show the rejections its scenario's
    ``expect_rejections`` asks for ([] if it does): each reason against the
    controller's SecStatus (``bus_security.controller_rejected``, 8-bit saturating),
    ``drives`` against the drives' refused commands, ``bad_frames`` against CtrlDiag;
    and an attack scenario whose attacker injected nothing fails."""
    why: list[str] = []
    sec = s.get("bus_security", {})
    got_all = dict(sec.get("controller_rejected") or {})
    got_all["drives"] = sec.get("nodes", {}).get("drive_rejected", 0)
    got_all["bad_frames"] = s.get("controller_diag", {}).get("bad_frames", 0)
    for key, (op, n) in want.items():
        got = got_all.get(key, 0)
        if not _holds(op, got, n):
            why.append(f"rejections {key} = {got}, expected {op} {n} (expect_rejections)")
    att = s.get("attack")
    if att is not None and not att.get("frames_injected") and not att.get("bus", {}).get("sent", {}).get("flood"):
        why.append("the attacker injected no frame (nothing it could capture, or its window never came)")
    return why
