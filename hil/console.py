"""The driller's console (HMI node) of the HIL: plays a scenario's set-point
program to the rig controller - limits, set points, drill plan, ARM/START_AUTO,
timed set-point changes and commands - and sends the heartbeat that feeds the
controller's watchdog (10 Hz).  Reads the controller's acknowledgements.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .rigio import M, getsig, setsig

COMMANDS = {"NONE": 0, "ARM": 1, "DISARM": 2, "START_AUTO": 3, "HOLD": 4, "RESUME": 5, "ABORT": 6,
            "RESET": 7, "TARE": 8, "MANUAL": 9, "IDENT": 10, "IDENT_STOP": 11}
# an identification run: IdentConfig at t - 0.1 s, then Command IDENT at t
IDENT_KEYS = {"t": float, "signal": str, "loop": str, "amp_m_s": float, "duration_s": float, "param": int,
              "kp": float}
IDENT_SIGNALS = {"step": 0, "prbs": 1, "chirp": 2}
IDENT_LOOPS = {"open": 0, "p": 1}
ACK_NAMES = {0: "ACCEPTED", 1: "OUT_OF_RANGE", 2: "BAD_STATE", 3: "UNKNOWN_COMMAND", 4: "BAD_LENGTH"}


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


class Console:
    def __init__(self, prog: Program, dt: float):
        self.prog = prog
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

    def silent(self, t: float) -> bool:
        return any(a <= t < b for a, b in self.silent_windows)

    def frames(self, k: int, t: float) -> list[tuple[int, bytes]]:
        """Frames the console sends in the control period starting at ``t``."""
        out: list[tuple[int, bytes]] = []
        if self.silent(t):
            while self.next_ev < len(self.events) and self.events[self.next_ev][0] <= t:
                self.next_ev += 1   # a silent console sends nothing, queued actions are lost
            return out
        while self.next_ev < len(self.events) and self.events[self.next_ev][0] <= t + 1e-9:
            _, kind, arg = self.events[self.next_ev]
            self.next_ev += 1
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

    def on_frame(self, can_id: int, data: bytes, t: float) -> None:
        if can_id == M.ID_CTRL_ACK and len(data) == M.DLC_CTRL_ACK:
            a = {"t_s": round(t, 3), "id": getsig(data, M.ACK_ID),
                 "result": ACK_NAMES.get(getsig(data, M.ACK_RESULT), "?")}
            self.acks.append(a)
            if a["result"] != "ACCEPTED":
                self.nacks.append(a)
