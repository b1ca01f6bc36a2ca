"""Test helpers: a harness that talks to the rig controller firmware through the DBC
(cantools encodes every input frame, cantools decodes every output frame)."""
from __future__ import annotations

from pathlib import Path

import cantools

from rigloop.codecs import secoc

ROOT = Path(__file__).resolve().parents[1]
DB = cantools.database.load_file(str(ROOT / "firmware" / "lib" / "rig.dbc"))


class RigHarness:
    """Rig controller + protocol with a scripted rig I/O side.

    Sensor values are physical (SI, as in the DBC): ``hook_n`` hook load in N,
    ``travel_m``, ``rpm``, ``torque_nm``.  ``step()`` sends the sensor frames, a
    heartbeat (unless ``silent``), runs one control period and decodes the outputs.
    """

    def __init__(self, cfg):
        from rc_app import RigController
        from rc_protocol import RigProtocol
        self.ctrl = RigController(cfg)
        self.proto = RigProtocol(self.ctrl)
        # keyed with the HIL's test key in epoch 1; every secured frame is signed
        # by the node that sends it (``send``), as on the rig
        self.proto.sec.set_key(secoc.TEST_KEY, secoc.TEST_KEY_ID)
        self.proto.sec.set_epoch(1)
        self.signers = {a: secoc.Signer(secoc.TEST_KEY, a, epoch=1)
                        for a in (secoc.RIG_IO_AUTH, secoc.HMI_AUTH, secoc.SURFACE_AUTH)}
        self.sign = True         # False: send secured frames without their auth frame (a forger)
        self.cmd_seq = 0
        self.cfg = cfg
        self.dt_us = cfg["dt_us"]
        counts_per_dn = (1 << cfg["hookload"]["gain"][1]) / cfg["hookload"]["gain"][0]
        self.counts_per_n = counts_per_dn * 10
        self.hook_n = 400.0
        self.travel_m = 0.05
        self.rpm = 0.0
        self.torque_nm = 0.0
        self.estop = 0
        self.adc_status = 0
        self.laser_valid = 1
        self.limit_top = 0
        self.limit_bottom = 0
        self.hook_counts_override = None
        self.silent = False
        self.tach_dead = False   # tachometer stops producing pulses
        self.noise = 40          # load-cell counts of noise (a real ADC never repeats for long)
        self.pulses = 0
        self.phase = 0.0
        self.t = 0.0
        self.k = 0
        self.acks: list[dict] = []
        self.out: dict[str, dict] = {}

    def send(self, name: str, **signals) -> None:
        msg = DB.get_message_by_name(name)
        data = msg.encode(signals, scaling=True, strict=True)
        self.proto.on_frame(msg.frame_id, bytearray(data), len(data))
        a = secoc.SECURED.get(msg.frame_id)
        if a is not None and self.sign:
            auth = self.signers[a].sign(msg.frame_id, data)
            self.proto.on_frame(a, bytearray(auth), len(auth))

    def command(self, name: str) -> dict:
        self.cmd_seq = (self.cmd_seq + 1) & 0xFF
        self.send("Command", Cmd=name, CmdSeq=self.cmd_seq)
        return self._collect_acks()

    def _collect_acks(self) -> dict:
        n = self.proto.collect()
        acks = []
        for i in range(n):
            if self.proto.q_id[i] == DB.get_message_by_name("CtrlAck").frame_id:
                acks.append(DB.decode_message(self.proto.q_id[i], bytes(self.proto.q_buf[i][:self.proto.q_dlc[i]]),
                                              decode_choices=False))
        self.acks.extend(acks)
        return acks[-1] if acks else {}

    def sensors(self) -> None:
        counts = self.hook_counts_override
        if counts is None:
            counts = int(round(self.hook_n * self.counts_per_n)) + (self.k % 3 - 1) * self.noise
        self.send("HookLoad", HookLoadCounts=counts, HookLoadAdcStatus=self.adc_status, HookLoadSeq=self.k & 0xFF)
        self.send("BlockPosition", BlockTravel=round(self.travel_m, 4), LimitTop=self.limit_top,
                  LimitBottom=self.limit_bottom, LaserValid=self.laser_valid, BlockSeq=self.k & 0xFF)
        if self.rpm > 0 and not self.tach_dead:
            self.phase += self.rpm / 60.0 * self.dt_us * 1e-6
            while self.phase >= 1.0:
                self.phase -= 1.0
                self.pulses = (self.pulses + 1) & 0xFFFF
        period = round(60.0 / self.rpm, 6) if self.rpm > 0 else 0.0
        self.send("Tacho", PulseCount=self.pulses, PulsePeriod=min(period, 16.0), TachoSeq=self.k & 0xFF)
        self.send("TopDriveFb", SurfaceTorque=round(self.torque_nm, 2), MotorCurrent=0, DriveFault=0,
                  TopDriveSeq=self.k & 0xFF)
        self.send("RigIO", EStop=self.estop, RigIOSeq=self.k & 0xFF)

    def step(self, n: int = 1) -> dict:
        for _ in range(n):
            self.sensors()
            if not self.silent and self.k % 10 == 0:
                self.send("Heartbeat", HeartbeatCounter=self.k & 0xFF)
            self.ctrl.step(self.dt_us)
            nq = self.proto.collect()
            for i in range(nq):
                m = DB.get_message_by_frame_id(self.proto.q_id[i])
                d = m.decode(bytes(self.proto.q_buf[i][:self.proto.q_dlc[i]]), decode_choices=False)
                self.out[m.name] = d
                if m.name == "CtrlAck":
                    self.acks.append(d)
            self.k += 1
            self.t += self.dt_us * 1e-6
        return self.out

    def physics(self, rock_m=0.06, stiff_n_m=2.0e4, w0_n=400.0, rop_coef=5.5e-9, t0_nm=0.1,
                tq_per_n=0.0048, rpm_per_duty=1500.0):
        """A simple lab-rig response for closed-loop tests, applied after each step:
        block follows the velocity command (50 ms lag), WOB from the penetration past
        the rock face, ROP = rop_coef * WOB * RPM, torque = t0 + tq_per_n * WOB."""
        if not hasattr(self, "_v"):
            self._v, self._drilled = 0.0, 0.0
        dt = self.dt_us * 1e-6
        dw, td = self.out["DrawworksCmd"], self.out["TopDriveCmd"]
        self._v += (dw["VelocityCmd"] * dw["DrawworksEnable"] - self._v) * dt / 0.05
        self.travel_m = max(0.0, self.travel_m + self._v * dt)
        target_rpm = td["DutyCmd"] * rpm_per_duty * td["TopDriveEnable"]
        self.rpm += (target_rpm - self.rpm) * dt / 0.1
        pen = self.travel_m - rock_m - self._drilled
        wob = max(0.0, stiff_n_m * pen)
        self._drilled += rop_coef * wob * max(self.rpm, 0.0) * dt
        self.hook_n = w0_n - wob
        self.torque_nm = (t0_nm if self.rpm > 1 else 0.0) + tq_per_n * wob
        self.wob_n = wob

    def run(self, seconds, physics=True, **kw):
        """Step with the physics for ``seconds``; returns per-step records."""
        rec = []
        for _ in range(int(round(seconds / (self.dt_us * 1e-6)))):
            self.step()
            if physics:
                self.physics(**kw)
            c = self.ctrl
            rec.append({"t": self.t, "vel": c.vel_cmd_umps, "state": c.state, "seq": c.seq, "sel": c.selected,
                        "wob": c.wob_dn, "wob_true": getattr(self, "wob_n", 0.0), "drpm": c.drpm,
                        "depth": c.depth_dmm, "fault": c.fault_code, "mask": c.fault_mask})
        return rec

    @property
    def vel_m_s(self) -> float:
        return self.out["DrawworksCmd"]["VelocityCmd"]

    def safe(self) -> bool:
        """Safe state on the wire: top drive off, drawworks not lowering, brake on."""
        dw, td = self.out["DrawworksCmd"], self.out["TopDriveCmd"]
        return (td["TopDriveEnable"] == 0 and td["DutyCmd"] == 0 and dw["VelocityCmd"] <= 0
                and dw["Brake"] == 1)
