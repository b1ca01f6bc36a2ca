"""The HIL's honest bus nodes, keyed: the rig I/O node, the console and the surface
decoder sign their secured frames; the drives obey only drive commands that verify.

The layout and the signing are ``rigloop.codecs.secoc`` (Python's ``hmac``); the
controller verifies with the firmware's ``secoc``.  Keys: the HIL's public
:data:`~rigloop.codecs.secoc.TEST_KEY` unless a scenario gives another.

Epoch: the nodes learn the controller's epoch from its authenticated SecStatus (the
controller sends one on its first step and every second).  Until then a node cannot
sign: its secured frames wait in a queue and go out, signed, as soon as the epoch is
known (one control step after the start in the HIL), in order; nothing is lost.
"""
from __future__ import annotations

from rigloop.codecs import secoc as S

Frame = tuple[int, bytes]
PERIODIC = (0x104, 0x305)      # RigIO and Heartbeat: a newer one replaces a waiting one


class SecureNodes:
    """Signs what the HIL's nodes send; verifies what the drives receive.

    ``outgoing(frames)``: each secured frame followed by its auth frame (RigIOAuth,
    HmiAuth or SurfaceAuth); unsecured frames (the sensors) pass as they are.
    ``incoming(frames)``: the controller's frames with its drive commands kept only
    when their CtrlAuth verified (an unverified pair is dropped and counted in
    ``drive_rejected``; the drives' own watchdog then stops them), SecStatus and
    SecFresh verified and followed."""

    def __init__(self, key: bytes = S.TEST_KEY):
        self.key = key
        self.signers = {a: S.Signer(key, a) for a in (S.RIG_IO_AUTH, S.HMI_AUTH, S.SURFACE_AUTH)}
        self.ctrl = S.Verifier(key, S.CTRL_AUTH, S.DRIVE_IDS + (S.SEC_STATUS, S.SEC_FRESH),
                               extra_auth=(S.CTRL_STATUS_AUTH,))
        self.waiting: list[Frame] = []
        self.drive_rejected = 0
        self.epoch: int | None = None

    def outgoing(self, frames: list[Frame]) -> list[Frame]:
        out: list[Frame] = []
        if self.epoch is None:
            for f in frames:
                if f[0] not in S.SECURED:
                    out.append(f)
                    continue
                if f[0] in PERIODIC:           # only the newest of a periodic frame matters
                    self.waiting = [w for w in self.waiting if w[0] != f[0]]
                self.waiting.append(f)
            return out
        if self.waiting:
            frames, self.waiting = self.waiting + frames, []
        for fid, data in frames:
            out.append((fid, data))
            a = S.SECURED.get(fid)
            if a is not None:
                out.append((a, self.signers[a].sign(fid, data)))
        return out

    def incoming(self, frames: list[Frame]) -> list[Frame]:
        """One control step's frames from the controller (call once per step)."""
        self.ctrl.end_step()
        out: list[Frame] = []
        for fid, data in frames:
            if fid in S.DRIVE_IDS:
                self.ctrl.push(fid, data)
                continue
            if fid in (S.SEC_STATUS, S.SEC_FRESH):
                self.ctrl.push(fid, data)
                out.append((fid, data))           # the console's view shows it either way
                continue
            if fid in (S.CTRL_AUTH, S.CTRL_STATUS_AUTH):
                before = self.ctrl.rejected.copy()
                for vid, vdata in self.ctrl.push(fid, data):
                    if vid in S.DRIVE_IDS:
                        out.append((vid, vdata))
                    else:
                        for sg in self.signers.values():
                            sg.on_verified(vid, vdata)
                        self.epoch = self.ctrl.epoch
                if fid == S.CTRL_AUTH and self.ctrl.rejected != before:
                    self.drive_rejected += 1      # a drive pair refused (not a SecStatus/SecFresh)
                continue
            out.append((fid, data))
        return out

    def stats(self) -> dict:
        return {"epoch": self.epoch, "ctrl_frames_verified": self.ctrl.accepted,
                "ctrl_rejected": dict(self.ctrl.rejected), "drive_rejected": self.drive_rejected,
                "signed": {f"0x{a:03X}": s.counter for a, s in self.signers.items()}}
