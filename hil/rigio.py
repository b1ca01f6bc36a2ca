"""Rig I/O and drives on the bus: sensor readings -> DBC frames, actuator frames ->
commands.  Layouts come from the firmware's ``rig_msgs`` (generated from rig.dbc,
checked against cantools by tests/test_can_layout.py), so the HIL and the firmware
cannot disagree about a bit.  Frames are ``(can_id, bytes)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .fwimport import module
from .sensors import Reading

M = module("rig_msgs")
C = module("rc_codes")     # the controller's states, sequencer steps, fault codes, commands (rig.dbc's tables)
FORM_UNKNOWN = module("rc_autodrill").FORM_UNKNOWN    # formation index "not known" (4-bit fields)
_cp = module("canpack")
setsig, getsig = _cp.setsig, _cp.getsig


def _frame(can_id: int, dlc: int, *signals: tuple[int, int]) -> tuple[int, bytes]:
    """A frame from (signal spec, raw value) pairs."""
    b = bytearray(dlc)
    for spec, v in signals:
        setsig(b, spec, v)
    return can_id, bytes(b)


class RigIO:
    """Packs one control period's sensor frames (with rolling sequence counters)."""

    def __init__(self) -> None:
        self.seq = 0

    def frames(self, r: Reading) -> list[tuple[int, bytes]]:
        s = self.seq = (self.seq + 1) & 0xFF
        out = []
        if r.hook_ok:
            out.append(_frame(M.ID_HOOK_LOAD, M.DLC_HOOK_LOAD, (M.HOOK_LOAD_COUNTS, r.hook_counts),
                              (M.HOOK_LOAD_ADC_STATUS, r.hook_status), (M.HOOK_LOAD_SEQ, s)))
        if r.block_ok:
            out.append(_frame(M.ID_BLOCK_POSITION, M.DLC_BLOCK_POSITION,
                              (M.BLOCK_TRAVEL, int(round(r.travel_m * 1e4))), (M.LIMIT_TOP, r.limit_top),
                              (M.LIMIT_BOTTOM, r.limit_bottom), (M.LASER_VALID, r.laser_valid),
                              (M.BLOCK_SEQ, s)))
        if r.tacho_ok:
            out.append(_frame(M.ID_TACHO, M.DLC_TACHO, (M.PULSE_COUNT, r.pulses),
                              (M.PULSE_PERIOD, int(round(r.period_s * 1e6))), (M.TACHO_SEQ, s)))
        if r.torque_ok:
            out.append(_frame(M.ID_TOP_DRIVE_FB, M.DLC_TOP_DRIVE_FB,
                              (M.SURFACE_TORQUE, int(round(r.torque_nm * 100))),
                              (M.MOTOR_CURRENT, int(round(r.current_a * 10))), (M.TOP_DRIVE_SEQ, s)))
        out.append(_frame(M.ID_RIG_IO, M.DLC_RIG_IO, (M.ESTOP, r.estop), (M.RIG_IOSEQ, s)))
        return out


@dataclass
class Actuators:
    """Last commands received from the controller (SI / per unit)."""
    vel_cmd: float = 0.0
    dw_enable: bool = False
    brake: bool = True
    duty: float = 0.0
    td_enable: bool = False
    age_s: float = 0.0        # since the last DrawworksCmd (drive-side watchdog)

    def apply(self, can_id: int, data: bytes) -> bool:
        """Take a DrawworksCmd/TopDriveCmd frame; True if it was one."""
        if can_id == M.ID_DRAWWORKS_CMD and len(data) == M.DLC_DRAWWORKS_CMD:
            self.vel_cmd = getsig(data, M.VELOCITY_CMD) * 1e-6
            self.dw_enable = bool(getsig(data, M.DRAWWORKS_ENABLE))
            self.brake = bool(getsig(data, M.BRAKE))
            self.age_s = 0.0
            return True
        if can_id == M.ID_TOP_DRIVE_CMD and len(data) == M.DLC_TOP_DRIVE_CMD:
            self.duty = getsig(data, M.DUTY_CMD) / 16384.0
            self.td_enable = bool(getsig(data, M.TOP_DRIVE_ENABLE))
            return True
        return False

    def safe(self) -> None:
        """The drives' own reaction to a silent controller: brake on, top drive off."""
        self.vel_cmd, self.dw_enable, self.brake, self.duty, self.td_enable = 0.0, False, True, 0.0, False


# what the drives receive: (vel_cmd m/s, drawworks enable, brake, top-drive duty, top-drive enable)
DriveInputs = tuple[float, bool, bool, float, bool]
DE_ENERGISED: DriveInputs = (0.0, False, True, 0.0, False)


class Interlock:
    """The hardwired E-stop chain, the one place that decides what the drives get.

    Wiring assumption (docs/safety.md): the E-stop circuit opens the drives'
    enable / safe-torque-off input directly, through a safety relay; the controller
    only reads the circuit (RigIO's ``Estop`` signal) and has no way to override it.
    While the circuit is open the drawworks is disabled with its brake set and the
    top drive is disabled (dynamic braking through ``td_brake_ohm``), whatever the
    controller commands and whatever DrawworksCmd/TopDriveCmd frames arrive: the
    commanded values in :class:`Actuators` are kept (they are the controller's) but
    do not reach the drives.  Closing the circuit (the end of the scenario's
    ``estop`` event) stands for the safety relay's manual reset: the drives take the
    latest commands again.

    ``opened`` counts the openings, ``t_first_s`` is the start of the first control
    period with the circuit open, ``drives_off_t_s`` the plant time from which the
    drives were first de-energised (the same period: the interlock acts before the
    plant integrates it), ``open_s`` the total time de-energised.
    """

    def __init__(self) -> None:
        self.opened = 0
        self.t_first_s: float | None = None
        self.drives_off_t_s: float | None = None
        self.open_s = 0.0
        self._open = False

    def drive_inputs(self, acts: Actuators, estop_open: bool, t: float, dt: float) -> DriveInputs:
        """What the drives get for the control period from ``t`` (s, ``dt`` long):
        :data:`DE_ENERGISED` while ``estop_open``, else the commands in ``acts``."""
        if estop_open:
            if not self._open:
                self.opened += 1
                if self.t_first_s is None:
                    self.t_first_s = round(t, 4)
                    self.drives_off_t_s = round(t, 4)
            self._open = True
            self.open_s += dt
            return DE_ENERGISED
        self._open = False
        return acts.vel_cmd, acts.dw_enable, acts.brake, acts.duty, acts.td_enable

    def summary(self) -> dict:
        return {"opened": self.opened, "t_first_s": self.t_first_s, "drives_off_t_s": self.drives_off_t_s,
                "open_s": round(self.open_s, 4)}


@dataclass
class CtrlView:
    """What the controller reports about itself (CtrlStatus / CtrlMeas / CtrlDiag)."""
    state: int = 0
    seq: int = 0
    mode: int = 0
    selected: int = 0
    fault_code: int = 0
    fault_mask: int = 0
    wob_n: float = 0.0
    rpm: float = 0.0
    depth_m: float = 0.0
    bad_frames: int = 0
    unknown_ids: int = 0
    rejected: int = 0
    status_frames: int = 0
    # the MSE auto-driller (AutoDrillStatus / AutoDrillMse / AutoDrillInfo)
    ad_mode: int = 0
    ad_phase: int = 0
    ad_reason: int = 0
    ad_downhole: int = 0
    ad_wob_n: float = 0.0
    ad_rpm: float = 0.0
    ad_mse_pa: float = 0.0
    ad_founder_n: float = 0.0
    ad_formation: int = FORM_UNKNOWN
    ad_mitigating: int = 0
    ad_searches: int = 0
    ad_restarts: int = 0
    ad_frames: int = 0
    # bus security (SecStatus): the epoch, the key, the controller's rejections by reason
    sec_epoch: int = 0
    sec_keyed: int = 0
    sec_key_id: int = 0
    sec_rejected: dict = field(default_factory=dict)

    def apply(self, can_id: int, data: bytes) -> None:
        if can_id == M.ID_CTRL_STATUS and len(data) == M.DLC_CTRL_STATUS:
            self.state = getsig(data, M.STATE)
            self.seq = getsig(data, M.SEQ_STEP)
            self.mode = getsig(data, M.MODE)
            self.selected = getsig(data, M.SELECTED_LOOP)
            self.fault_code = getsig(data, M.FAULT_CODE)
            self.fault_mask = getsig(data, M.FAULT_MASK) | getsig(data, M.FAULT_MASK_HI) << 16
            self.status_frames += 1
        elif can_id == M.ID_CTRL_MEAS and len(data) == M.DLC_CTRL_MEAS:
            self.wob_n = getsig(data, M.WOB) * 0.1
            self.rpm = getsig(data, M.BIT_RPM) * 0.1
            self.depth_m = getsig(data, M.BIT_DEPTH) * 1e-4
        elif can_id == M.ID_AUTO_DRILL_STATUS and len(data) == M.DLC_AUTO_DRILL_STATUS:
            self.ad_mode = getsig(data, M.AD_MODE)
            self.ad_phase = getsig(data, M.AD_PHASE)
            self.ad_reason = getsig(data, M.AD_REASON)
            self.ad_downhole = getsig(data, M.AD_DOWNHOLE)
            self.ad_wob_n = getsig(data, M.REC_WOB) * 0.1
            self.ad_rpm = getsig(data, M.REC_RPM) * 0.1
            self.ad_frames += 1
        elif can_id == M.ID_AUTO_DRILL_MSE and len(data) == M.DLC_AUTO_DRILL_MSE:
            self.ad_mse_pa = getsig(data, M.AD_MSE) * 1000.0
        elif can_id == M.ID_AUTO_DRILL_INFO and len(data) == M.DLC_AUTO_DRILL_INFO:
            self.ad_founder_n = getsig(data, M.AD_FOUNDER_WOB) * 0.1
            self.ad_formation = getsig(data, M.AD_FORMATION)
            self.ad_mitigating = getsig(data, M.AD_MITIGATING)
            self.ad_searches = getsig(data, M.AD_SEARCHES)
            self.ad_restarts = getsig(data, M.AD_RESTARTS)
        elif can_id == M.ID_SEC_STATUS and len(data) == M.DLC_SEC_STATUS:
            self.sec_epoch = getsig(data, M.SEC_EPOCH)
            self.sec_keyed = getsig(data, M.SEC_KEYED)
            self.sec_key_id = getsig(data, M.SEC_KEY_ID)
            self.sec_rejected = {"bad_mac": getsig(data, M.REJ_BAD_MAC), "replay": getsig(data, M.REJ_REPLAY),
                                 "unauth": getsig(data, M.REJ_UNAUTH), "hygiene": getsig(data, M.REJ_HYGIENE),
                                 "no_key": getsig(data, M.REJ_NO_KEY)}
        elif can_id == M.ID_CTRL_DIAG and len(data) == M.DLC_CTRL_DIAG:
            self.bad_frames = getsig(data, M.BAD_FRAMES)
            self.unknown_ids = getsig(data, M.UNKNOWN_IDS)
            self.rejected = getsig(data, M.REJECTED)
