"""The driller's console (HMI node) of the HIL: plays a scenario's set-point
program to the rig controller - limits, set points, drill plan, ARM/START_AUTO,
timed set-point changes and commands - and sends the heartbeat that feeds the
controller's watchdog (10 Hz).  Reads the controller's acknowledgements.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from rigloop.firmware_tools.fwconfig import AUTODRILL_MODES   # AdModeCmd's values (one table, tested against rig.dbc)

from .rigio import C, M, getsig, setsig

# Command.Cmd by name (NONE, ARM, ... IDENT_STOP), in rc_codes' order
COMMANDS = {k[len("CMD_"):]: v for k, v in vars(C).items() if k.startswith("CMD_")}
# an identification run: IdentConfig at t - 0.1 s, then Command IDENT at t
IDENT_KEYS = {"t": float, "signal": str, "loop": str, "amp_m_s": float, "duration_s": float, "param": int,
              "kp": float}
IDENT_SIGNALS = {"step": M.IDENT_SIGNAL_STEP, "prbs": M.IDENT_SIGNAL_PRBS, "chirp": M.IDENT_SIGNAL_CHIRP}
IDENT_LOOPS = {"open": M.IDENT_LOOP_OPEN, "p": M.IDENT_LOOP_P_WOB}
ACK_NAMES = {C.ACK_OK: "ACCEPTED", C.ACK_OUT_OF_RANGE: "OUT_OF_RANGE", C.ACK_BAD_STATE: "BAD_STATE",
             C.ACK_UNKNOWN_COMMAND: "UNKNOWN_COMMAND", C.ACK_BAD_LENGTH: "BAD_LENGTH"}   # CtrlAck.AckResult


@dataclass
class SetPoints:
    wob_n: float
    rpm: float
    rop_limit_m_s: float


@dataclass
class Program:
    wob_n: float = 150.0
    rpm: float = 600.0
    rop_limit_m_s: float = 0.003
    torque_limit_nm: float = 2.5
    wob_limit_n: float = 300.0
    target_depth_m: float = 0.02
    start_s: float = 0.5
    auto: bool = True
    changes: list[dict] = field(default_factory=list)     # {t, wob_n?, rpm?, rop_limit_m_s?}
    commands: list[dict] = field(default_factory=list)    # {t, cmd}
    ident: list[dict] = field(default_factory=list)       # identification runs, see IDENT_KEYS
    depth_changes: list[dict] = field(default_factory=list)  # {depth_m, wob_n?, rpm?, rop_limit_m_s?}: set
                                                          # points sent once the reported bit depth passes depth_m


AUTODRILL_ENV_KEYS = ("wob_min_n", "wob_max_n", "wob_step_n", "rpm_min", "rpm_max", "rpm_step", "dwell_s",
                      "max_steps")


@dataclass
class AutoDrill:
    """A scenario's [autodrill] table: what the console tells the MSE auto-driller."""
    mode: str = "off"                  # off | advisory | autonomous
    downhole: bool = True              # use the DownholeResult frames
    envelope: dict = field(default_factory=dict)   # AUTODRILL_ENV_KEYS (all of WOB or all of RPM)


class Console:
    def __init__(self, prog: Program, dt: float, autodrill: AutoDrill | None = None):
        self.prog = prog
        self.autodrill = autodrill
        self.dt = dt
        self.sp = SetPoints(prog.wob_n, prog.rpm, prog.rop_limit_m_s)
        self.events: list[tuple[float, str, dict]] = []
        t0 = prog.start_s
        self.events.append((t0, "limits", {}))
        self.events.append((t0, "setpoints", {}))
        self.events.append((t0, "plan", {}))
        self.events.append((t0 + 0.1, "cmd", {"cmd": "ARM"}))
        if prog.auto:
            self.events.append((t0 + 0.2, "cmd", {"cmd": "START_AUTO"}))
        if autodrill is not None:
            # envelope first (refusals are acknowledged), then the mode, once drilling has started
            if autodrill.envelope:
                self.events.append((t0 + 0.15, "ad_env", {}))
            self.events.append((t0 + 0.25, "ad_cmd", {}))
        for c in prog.changes:
            self.events.append((float(c["t"]), "setpoints", c))
        for c in prog.commands:
            self.events.append((float(c["t"]), "cmd", c))
        for c in prog.ident:
            self.events.append((float(c["t"]) - 0.1, "ident", c))
            self.events.append((float(c["t"]), "cmd", {"cmd": "IDENT"}))
        self.events.sort(key=lambda e: e[0])
        self.next_ev = 0
        self.silent_windows: list[tuple[float, float]] = []
        self.acks: list[dict] = []
        self.nacks: list[dict] = []
        self.cmd_seq = 0
        self.hb = 0
        self.depth_m = 0.0               # bit depth the controller reports (CtrlMeas)
        self.depth_pending = sorted(prog.depth_changes, key=lambda c: float(c["depth_m"]))

    def silent(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.silent_windows)

    def frames(self, k: int, t: float) -> list[tuple[int, bytes]]:
        """Frames the console sends in the control period starting at ``t``."""
        out: list[tuple[int, bytes]] = []
        if self.silent(t):
            while self.next_ev < len(self.events) and self.events[self.next_ev][0] <= t:
                self.next_ev += 1   # a silent console sends nothing, queued actions are lost
            return out
        due = []
        while self.depth_pending and self.depth_m >= float(self.depth_pending[0]["depth_m"]):
            due.append((t, "setpoints", self.depth_pending.pop(0)))
        while self.next_ev < len(self.events) and self.events[self.next_ev][0] <= t + 1e-9:
            due.append(self.events[self.next_ev])
            self.next_ev += 1
        for _, kind, arg in due:
            if kind == "limits":
                b = bytearray(M.DLC_LIMITS)
                setsig(b, M.TORQUE_LIMIT, int(round(self.prog.torque_limit_nm * 100)))
                setsig(b, M.WOB_LIMIT, int(round(self.prog.wob_limit_n * 10)))
                out.append((M.ID_LIMITS, bytes(b)))
            elif kind == "setpoints":
                for key in ("wob_n", "rpm", "rop_limit_m_s"):
                    if key in arg:
                        setattr(self.sp, key, float(arg[key]))
                b = bytearray(M.DLC_SET_POINTS)
                setsig(b, M.WOB_SP, int(round(self.sp.wob_n * 10)))
                setsig(b, M.RPM_SP, int(round(self.sp.rpm * 10)))
                setsig(b, M.ROP_LIMIT, int(round(self.sp.rop_limit_m_s * 1e6)))
                out.append((M.ID_SET_POINTS, bytes(b)))
            elif kind == "plan":
                b = bytearray(M.DLC_DRILL_PLAN)
                setsig(b, M.TARGET_DEPTH, int(round(self.prog.target_depth_m * 1e4)))
                out.append((M.ID_DRILL_PLAN, bytes(b)))
            elif kind == "ident":
                b = bytearray(M.DLC_IDENT_CONFIG)
                setsig(b, M.IDENT_SIGNAL, IDENT_SIGNALS[arg.get("signal", "prbs")])
                setsig(b, M.IDENT_LOOP, IDENT_LOOPS[arg.get("loop", "p")])
                setsig(b, M.IDENT_AMP, int(round(float(arg.get("amp_m_s", 0.0005)) * 1e6)))
                setsig(b, M.IDENT_DURATION, int(round(float(arg.get("duration_s", 60.0)) * 100)))
                setsig(b, M.IDENT_PARAM, int(arg.get("param", 5)))
                setsig(b, M.IDENT_KP, int(round(float(arg.get("kp", 1e-4)) / 3.90625e-08)))
                out.append((M.ID_IDENT_CONFIG, bytes(b)))
            elif kind == "ad_env":
                assert self.autodrill is not None    # ad_* events are queued only with an [autodrill] table
                out.extend(self._ad_env(self.autodrill.envelope))
            elif kind == "ad_cmd":
                assert self.autodrill is not None
                b = bytearray(M.DLC_AUTO_DRILL_CMD)
                setsig(b, M.AD_MODE_CMD, AUTODRILL_MODES[self.autodrill.mode])
                setsig(b, M.AD_USE_DOWNHOLE, 1 if self.autodrill.downhole else 0)
                out.append((M.ID_AUTO_DRILL_CMD, bytes(b)))
            elif kind == "cmd":
                self.cmd_seq = (self.cmd_seq + 1) & 0xFF
                b = bytearray(M.DLC_COMMAND)
                setsig(b, M.CMD, COMMANDS[arg["cmd"]])
                setsig(b, M.CMD_SEQ, self.cmd_seq)
                out.append((M.ID_COMMAND, bytes(b)))
        if k % 10 == 0:
            self.hb = (self.hb + 1) & 0xFF
            b = bytearray(M.DLC_HEARTBEAT)
            setsig(b, M.HEARTBEAT_COUNTER, self.hb)
            out.append((M.ID_HEARTBEAT, bytes(b)))
        return out

    @staticmethod
    def _ad_env(env: dict) -> list[tuple[int, bytes]]:
        out = []
        if "wob_min_n" in env:
            b = bytearray(M.DLC_AUTO_DRILL_WOB_ENV)
            setsig(b, M.ENV_WOB_MIN, int(round(env["wob_min_n"] * 10)))
            setsig(b, M.ENV_WOB_MAX, int(round(env["wob_max_n"] * 10)))
            setsig(b, M.ENV_WOB_STEP, int(round(env["wob_step_n"] * 10)))
            out.append((M.ID_AUTO_DRILL_WOB_ENV, bytes(b)))
        if "rpm_min" in env:
            b = bytearray(M.DLC_AUTO_DRILL_RPM_ENV)
            setsig(b, M.ENV_RPM_MIN, int(round(env["rpm_min"] * 10)))
            setsig(b, M.ENV_RPM_MAX, int(round(env["rpm_max"] * 10)))
            setsig(b, M.ENV_RPM_STEP, int(round(env["rpm_step"] * 10)))
            setsig(b, M.ENV_DWELL, int(env["dwell_s"]))
            setsig(b, M.ENV_MAX_STEPS, int(env["max_steps"]))
            out.append((M.ID_AUTO_DRILL_RPM_ENV, bytes(b)))
        return out

    def on_frame(self, can_id: int, data: bytes, t: float) -> None:
        if can_id == M.ID_CTRL_MEAS and len(data) == M.DLC_CTRL_MEAS:
            self.depth_m = getsig(data, M.BIT_DEPTH) * 1e-4
            return
        if can_id == M.ID_CTRL_ACK and len(data) == M.DLC_CTRL_ACK:
            a = {"t_s": round(t, 3), "id": getsig(data, M.ACK_ID),
                 "result": ACK_NAMES.get(getsig(data, M.ACK_RESULT), "?")}
            self.acks.append(a)
            if a["result"] != "ACCEPTED":
                self.nacks.append(a)
