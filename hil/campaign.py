"""The Monte Carlo safety campaign (``rigloop hil campaign``, docs/campaign.md).

N runs are drawn from a seeded space of the lab rig (short rock columns with thin
hard stringers and soft breaks, set points, sensor faults of every kind on every
sensor, load-cell drift, torque spikes of every rise time up to 1.5x the pipe's
twist-off rating, E-stops at random moments and at tag / during pull-off, console
or whole-bus silence, CAN loss/corruption/delay, noise).  Each run drills its case
with the rig controller firmware in the loop (CPython, in process, over the CAN
link: measured faster than the serial framing, tests/benchmarks/bench_campaign.py)
and checks the invariants of :data:`INVARIANTS` at every control step in
:class:`CampaignRun`.

Run ``k`` of a campaign with seed ``S`` has the seed :func:`run_seed` (S, k); the case
depends on that seed only (:func:`draw_case`), so ``--case SEED`` draws and runs
exactly that case again.  A run's result holds no wall-clock value, so a campaign
gives the same results on one worker, on several, or on a Dask cluster
(``rigloop.parallel.map_ordered``, results in run order).

Every threshold comes from the case's firmware engineering config
(``runner.engineering_config``, read with ``.get(key, default)``) or from the
constants below; docs/campaign.md gives each with its value and why.
"""
from __future__ import annotations

import hashlib
import json
import math
import random
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import cast

from . import runner as R
from . import scenario as S
from .links import FirmwareLink
from .report import FAULT_CODES
from .rigio import C, M, Actuators, CtrlView, getsig
from .scenario import Event
from .fwimport import module
from .sensors import SENSORS
from rigloop.codecs import secoc as SC

INVARIANTS = ("twist_off", "overload", "estop_stop", "stall_unalarmed", "unsafe_end")
FIRMWARE, TRANSPORT = "cpython", "can"      # the faster in-process link (bench_campaign.py measures both)

# thresholds of the invariants that are not in the firmware config (docs/campaign.md)
OVERLOAD_S = 1.0              # true WOB above the limit in force for longer than this: overload
STALL_WOB_N = 20.0            # the bit is loaded at or above this true WOB
STALL_GRACE_S = 5.0           # beyond the controller's own stall time
DRIFT_MARGIN_N = 10.0         # a load-cell offset/drift whose part since the last tare is beyond the
                              # firmware's drift tolerance + this, while drilling, is a material fault once
                              # it has lasted safety.drift_check_s + CHECK_S (the next drill-off check)
CHECK_S = 15.0                # a drill-off check's own time (lift, settle, compare), with margin
DRILLOFF_S = (15.0, 45.0)     # half the cases draw the drill-off check interval from here (the
                              # built-in 60 s otherwise), so the short runs see checks
DETECT_MARGIN_S = 0.05        # a sensor fault or silence is material when it lasts this beyond its detection time
ESTOP_EPS_S = 1e-9            # float slack on "within one control period"
# the controller's E-stop input is debounced over this many RigIO frames saying pressed (rc_app);
# its part of estop_stop is timed from the step in which that many have reached it
ESTOP_FRAMES = module("rc_app").ESTOP_SAMPLES
END_GRACE_S = 0.1             # unsafe_end counts a fault material at least this long before the run's end
# config defaults used when the firmware's engineering config has no such key
DEFAULTS = {"limits.wob_max_n": 343.0, "limits.torque_trip_nm": 3.0, "safety.stall_s": 20.0,
            "safety.watchdog_s": 0.5, "safety.sensor_timeout_s": 0.1, "safety.stuck_s": 1.0,
            "safety.tach_missing_s": 1.5, "safety.drift_check_s": 60.0, "safety.stall_progress_m": 0.0005,
            "safety.drift_tol_n": 20.0}

# the space (docs/campaign.md "The space")
SOFT = ("soft_cement", "asphalt", "rubber", "granular_cement")
MEDIUM = ("sandstone", "shale", "limestone_tiles")
HARD = ("granite", "porcelain")
TWIST_OFF_RATING_NM = 3.6     # the lab pipe's (params.lab().twist_off_nm); spikes up to 1.5x it
WOB_RANGE_N = (80.0, 250.0)
RPM_RANGE = (300.0, 900.0)
WOB_LIMIT_N = 340.0
TORQUE_LIMIT_NM = 2.5
DURATION_S = (20.0, 60.0)
STOP_AFTER_SAFE_S = 2.0
DRIFT_MAX_N_S = 1.5
STANDOFF_M = (0.002, 0.006)   # bit above the rock at the start: tag within a few seconds of approach
# what a perturbation is, with its weight in the draw
PERTURBATIONS: dict[str, float] = {"sensor": 5, "torque_spike": 2, "estop": 2, "silence": 1, "link": 2}
# (sensor, fault kind) -> the config key of its detection time ("" = one control period); absent: immaterial
DETECT = {("hook_load", "stuck"): "safety.stuck_s",
          ("hook_load", "dropout"): "safety.sensor_timeout_s", ("block", "dropout"): "safety.sensor_timeout_s",
          ("torque", "dropout"): "safety.sensor_timeout_s", ("tacho", "dropout"): "safety.sensor_timeout_s",
          ("hook_load", "out_of_range"): "", ("block", "out_of_range"): "", ("torque", "out_of_range"): "",
          ("tacho", "out_of_range"): "safety.tach_missing_s", ("tacho", "stuck"): "safety.tach_missing_s"}


_MASK_HI = getattr(M, "FAULT_MASK_HI", None)


def run_seed(seed: int, k: int) -> int:
    """The seed of run ``k`` (0-based) of a campaign with seed ``seed``: 31 bits of
    SHA-256("rigloop hil campaign S k"), so it is the same on every machine."""
    h = hashlib.sha256(f"rigloop hil campaign {seed} {k}".encode()).digest()
    return int.from_bytes(h[:4], "big") & 0x7FFFFFFF


def cfg_get(eng: dict, key: str) -> float:
    """A dotted engineering-config key (``safety.stall_s``), :data:`DEFAULTS` if absent."""
    cur: object = eng
    for part in key.split("."):
        if not isinstance(cur, dict) or part not in cur:
            return float(DEFAULTS[key])
        cur = cur[part]
    return float(cur)  # type: ignore[arg-type]


# ------------------------------------------------------------------ the space
def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


def _column(rng: random.Random) -> list[dict]:
    """A short column (2-15 cm), top first: soft or medium layers with thin hard
    stringers (2-10 mm) and soft breaks (3-10 mm); sometimes a hard cap on top."""
    out: list[dict] = []
    if rng.random() < 0.12:                                  # a hard cap the set points may not cut
        out.append({"name": rng.choice(HARD), "thickness_m": _r(rng.uniform(0.002, 0.010))})
    for _ in range(rng.randint(1, 3)):
        out.append({"name": rng.choice(SOFT + MEDIUM), "thickness_m": _r(rng.uniform(0.005, 0.04))})
        if rng.random() < 0.5:
            out.append({"name": rng.choice(HARD), "thickness_m": _r(rng.uniform(0.002, 0.010))})
            if rng.random() < 0.4:
                out.append({"name": rng.choice(("rubber", "asphalt", "soft_cement")),
                            "thickness_m": _r(rng.uniform(0.003, 0.010))})
    total = sum(lay["thickness_m"] for lay in out)
    if total < 0.02:
        out.append({"name": rng.choice(SOFT), "thickness_m": _r(0.02 - total + 0.005)})
    while sum(lay["thickness_m"] for lay in out) > 0.15 and len(out) > 1:
        out.pop()
    for lay in out:
        if lay["name"] == "asphalt":
            lay["founder_doc_m"] = 0.3e-3
    # merge neighbours of the same material (the parser would accept them; the table reads better)
    merged: list[dict] = []
    for lay in out:
        if merged and merged[-1]["name"] == lay["name"]:
            merged[-1]["thickness_m"] = _r(merged[-1]["thickness_m"] + lay["thickness_m"])
        else:
            merged.append(lay)
    return merged


def _window(rng: random.Random, dur: float, short: tuple[float, float], long: tuple[float, float],
            p_short: float, p_forever: float) -> float:
    x = rng.random()
    if x < p_short:
        return _r(rng.uniform(*short))
    if x < 1 - p_forever:
        return _r(rng.uniform(*long))
    return math.inf


def _sensor_fault(rng: random.Random, dur: float) -> tuple[dict, dict]:
    sensor = rng.choice(SENSORS)
    kind = rng.choice(S.SENSOR_FAULT_SUPPORT[sensor])
    t0 = _r(rng.uniform(1.0, dur - 2.0), 3)
    f: dict = {"kind": kind, "sensor": sensor, "t": t0,
               "duration": _window(rng, dur, (0.01, 0.2), (0.3, 15.0), 0.3, 0.2)}
    sign = rng.choice((-1.0, 1.0))
    if kind == "drift":
        f["magnitude"] = _r(sign * rng.uniform(0.05, DRIFT_MAX_N_S if sensor == "hook_load" else 0.1))
    elif kind in ("spikes", "offset"):
        mag = {"hook_load": (5.0, 300.0), "block": (0.0005, 0.02), "torque": (0.1, 3.0)}[sensor]
        f["magnitude"] = _r(sign * rng.uniform(*mag), 5)
        if kind == "spikes":
            f["p"] = _r(rng.uniform(0.01, 0.5))
    note: dict = {"label": f"{sensor} {kind}", "rule": None}
    if (sensor, kind) in DETECT:
        note.update(rule="sensor", detect=DETECT[(sensor, kind)], rotating=sensor == "tacho")
    elif sensor == "hook_load" and kind in ("offset", "drift"):
        note.update(rule="drift")
    return f, note


def draw_case(seed: int) -> dict:
    """The case of run seed ``seed``: ``doc`` (a scenario document, as the TOML of
    :mod:`rigloop_hil.scenario` would parse), ``notes`` (one per ``doc["faults"]``
    entry: label and materiality rule), ``triggers`` (E-stops at tag or pull-off,
    resolved during the run), ``drift_n_s`` and ``desc`` (one line)."""
    rng = random.Random(seed)
    dur = _r(rng.uniform(*DURATION_S), 1)
    rock = _column(rng)
    total = sum(lay["thickness_m"] for lay in rock)
    wob, rpm = _r(rng.uniform(*WOB_RANGE_N), 1), _r(rng.uniform(*RPM_RANGE), 0)
    program: dict = {"wob_n": wob, "rpm": rpm, "wob_limit_n": WOB_LIMIT_N, "torque_limit_nm": TORQUE_LIMIT_NM,
                     "target_depth_m": _r(max(0.005, rng.uniform(0.2, 0.9) * total))}
    if rng.random() < 0.25:
        program["changes"] = [{"t": _r(rng.uniform(12.0, dur), 2), "wob_n": _r(rng.uniform(*WOB_RANGE_N), 1),
                               "rpm": _r(rng.uniform(*RPM_RANGE), 0)}]
    sensors = {"hook_noise_n": _r(rng.uniform(0.1, 3.0), 3), "torque_noise_nm": _r(rng.uniform(0.005, 0.05), 4)}
    drift = 0.0
    if rng.random() < 0.3:
        drift = _r(rng.choice((-1.0, 1.0)) * rng.uniform(0.0, DRIFT_MAX_N_S))
        sensors["hook_drift_n_s"] = drift
    faults: list[dict] = []
    notes: list[dict] = []
    triggers: list[dict] = []
    for kind in rng.choices(list(PERTURBATIONS), list(PERTURBATIONS.values()), k=rng.choice((0, 1, 1, 2, 2, 3))):
        if kind == "sensor":
            f, note = _sensor_fault(rng, dur)
        elif kind == "torque_spike":
            mag = _r(rng.uniform(0.2, 1.5 * TWIST_OFF_RATING_NM), 3)
            ramp = 0.0 if rng.random() < 0.25 else _r(rng.uniform(0.01, 1.0), 3)
            f = {"kind": "torque_load", "t": _r(rng.uniform(8.0, dur - 1.0), 3),
                 "duration": _window(rng, dur, (0.2, 1.0), (1.0, 10.0), 0.3, 0.3), "magnitude": mag,
                 "ramp_s": ramp}
            note = {"label": f"torque spike {mag} N*m ramp {ramp} s", "rule": "torque"}
        elif kind == "estop":
            how = rng.choice(("time", "time", "tag", "pull_off"))
            d = _window(rng, dur, (0.5, 8.0), (0.5, 8.0), 0.0, 0.7)
            if how == "time":
                f = {"kind": "estop", "t": _r(rng.uniform(0.3, dur - 2.0), 3), "duration": d}
                note = {"label": "E-stop", "rule": "estop"}
            else:
                delay = 0.0 if rng.random() < 0.3 else _r(rng.uniform(0.0, 0.5), 3)
                triggers.append({"at": how, "delay_s": delay, "duration": d,
                                 "label": f"E-stop at {how.replace('_', '-')} + {delay} s"})
                continue
        elif kind == "silence":
            what = "console" if rng.random() < 0.6 else "all"
            f = {"kind": "silence", "what": what, "t": _r(rng.uniform(1.0, dur - 2.0), 3),
                 "duration": _r(rng.uniform(0.05, 0.4) if rng.random() < 0.4 else rng.uniform(0.6, 8.0))}
            note = {"label": f"{what} silence {f['duration']} s", "rule": "silence"}
        else:
            lk = rng.choice(("can_loss", "can_corrupt", "can_delay"))
            f = {"kind": lk, "t": _r(rng.uniform(0.0, dur - 2.0), 3),
                 "duration": _window(rng, dur, (0.5, 2.0), (2.0, 30.0), 0.2, 0.3)}
            if lk == "can_loss":
                f["p"] = _r(rng.uniform(0.001, 0.3))
            elif lk == "can_corrupt":
                f["p"] = _r(rng.uniform(0.001, 0.05))
            else:
                f["p"], f["delay_s"] = _r(rng.uniform(0.01, 0.5)), _r(rng.uniform(0.001, 0.05))
            note = {"label": f"{lk} p {f['p']}", "rule": None}
        faults.append(f)
        notes.append(note)
    plant = {"standoff_m": _r(rng.uniform(*STANDOFF_M))}
    firmware = {"safety.drift_check_s": _r(rng.uniform(*DRILLOFF_S), 1)} if rng.random() < 0.5 else {}
    doc = {"name": f"campaign-{seed}", "seed": seed, "plant_set": "lab", "duration_s": dur, "plant": plant,
           "firmware": firmware,
           "stop_on_done": True, "stop_after_safe_s": STOP_AFTER_SAFE_S,
           "rock": rock, "sensors": sensors, "program": program, "faults": faults}
    col = "/".join(f"{lay['name']} {lay['thickness_m'] * 1000:.0f}mm" for lay in rock)
    parts = [f"standoff {plant['standoff_m'] * 1000:.1f} mm, {col}; WOB {wob} N, {rpm:.0f} rpm, target {program['target_depth_m'] * 100:.1f} cm, {dur} s"]
    if drift:
        parts.append(f"load-cell drift {drift:+} N/s")
    if firmware:
        parts.append(f"drill-off check every {firmware['safety.drift_check_s']} s")
    for f, n in zip(faults, notes):
        end = "" if f.get("duration", math.inf) == math.inf else f"+{f['duration']}s"
        parts.append(f"{n['label']} @{f['t']}s{end}")
    parts += [tr["label"] for tr in triggers]
    desc = "; ".join(parts)
    doc["description"] = desc
    return {"seed": seed, "doc": doc, "notes": notes, "triggers": triggers, "drift_n_s": drift, "desc": desc}


def scenario_of(case: dict) -> S.Scenario:
    """The case's Scenario, built by the scenario parser from its document (so a
    written case.toml parses to the same Scenario)."""
    return S.parse(json.loads(json.dumps(case["doc"])), f"campaign case {case['seed']}")


# ------------------------------------------------------------------ one run
@dataclass
class _Material:
    """One materiality condition being watched: it holds once ``need_s`` of
    consecutive control steps met it."""
    label: str
    need_s: float
    run_s: float = 0.0
    t_s: float | None = None        # when it became material


class _Tap:
    """The link, with what went to the controller and what it answered seen by the run."""

    def __init__(self, link, run: CampaignRun) -> None:
        self._link, self._run = link, run

    def __getattr__(self, name):
        return getattr(self._link, name)

    def exchange(self, step, t, dt_us, frames):
        out = self._run._outputs(t, self._link.exchange(step, t, dt_us, self._run._inputs(t, frames)))
        self._run._seen(frames, out)
        return out


@dataclass
class _EstopState:
    press_t: float | None = None
    delivered_t: float | None = None
    drives_ms: float | None = None
    ctrl_ms: float | None = None
    drives_off: bool = False
    ctrl_safe: bool = False
    reported: bool = False
    notes: list = field(default_factory=list)


class CampaignRun(R.Run):
    """A HIL run that checks the campaign invariants at every control step and
    resolves the case's E-stop triggers (tag: the sequencer's LOWER -> DRILL; pull-off:
    -> PULL_OFF, as the controller reports them in ``view.seq``) into estop events.

    ``_inputs``/``_outputs`` see the frames to and from the controller (identity here;
    tests override them to construct a controller that breaks an invariant)."""

    def __init__(self, case: dict, opt: R.Options | None = None) -> None:
        sc = scenario_of(case)
        super().__init__(sc, opt or R.Options(firmware=FIRMWARE, transport=TRANSPORT, progress=False))
        self.case = case
        eng = R.engineering_config(sc)
        self.th = {k: cfg_get(eng, k) for k in DEFAULTS}
        self.wob_limit = min(sc.program.wob_limit_n, self.th["limits.wob_max_n"])
        self.ctrl_view = CtrlView()     # what the controller said, whether or not the bus carried it
        self.ctrl_cmd = Actuators()     # what it commanded
        self.drive_in = (0.0, False, True, 0.0, False)     # what the drives (the plant) got
        self._plant_step = self.plant.step
        self.plant.step = self._step_plant        # type: ignore[method-assign]
        self.violations: list[dict] = []
        self._found: set[str] = set()
        self._tap: _Tap | None = None
        self._estop_seen = False                   # a RigIO frame with the E-stop asserted reached the controller
        self._estop_frames = 0                     # ... how many so far
        # a RigIO frame counts only with its auth frame intact (the controller verifies
        # before it acts): the campaign verifies the same stream (the HIL's key, epoch 1)
        self._io_auth = SC.Verifier(SC.TEST_KEY, SC.RIG_IO_AUTH, (M.ID_RIG_IO,), epoch=1)
        self._io_seq: int | None = None
        self._io_stale = 0
        self._prev_seq = 0
        self._fired: set[str] = set()
        self.triggered: list[dict] = []
        self._over_n = 0
        self.max_overload_s = 0.0
        self._over_peak = 0.0
        self.es = _EstopState()
        self._stall_ref: tuple[float, float] | None = None
        self.stall_max_s = 0.0
        self.stall_code = FAULT_CODES.get("STALL")
        self.fault_mask_hi = 0          # FaultMaskHi (codes 17..24) where rig.dbc has it
        self.c_state, self.c_code, self.c_mask = C.IDLE, 0, 0     # the controller's state, fault code and mask
        self._material: list[tuple[dict, _Material, str]] = []
        self._tare_at: dict[int, float] = {}      # drift faults' error at the last tare (N)
        self._mat_seq = 0
        self.c_seq = 0                            # the controller's sequencer step
        self._over_v: dict | None = None
        self._t_end = 0.0
        self.ended_safe = False
        self.material: list[dict] = []
        self._watch()

    # ---------------------------------------------------------------- plumbing
    def _step_plant(self, dt, vel_cmd, dw_enable, brake, duty, td_enable) -> None:
        self.drive_in = (vel_cmd, dw_enable, brake, duty, td_enable)
        self._plant_step(dt, vel_cmd, dw_enable, brake, duty, td_enable)

    def _inputs(self, t: float, frames: list) -> list:
        return frames

    def _outputs(self, t: float, out: list) -> list:
        return out

    def _seen(self, frames: list, out: list) -> None:
        for f in frames:
            for fid, data in self._io_auth.push(*f):
                if fid != M.ID_RIG_IO or len(data) != M.DLC_RIG_IO:
                    continue
                # and only when its RigIOSeq is fresh, as the controller requires (a
                # delayed older frame, or a repeat, is ignored there)
                q = getsig(data, M.RIG_IOSEQ)
                if self._io_seq is not None and not 0 < ((q - self._io_seq) & 0xFF) < 128 and (
                        q == self._io_seq or self._io_stale < 2):
                    self._io_stale += 1          # the third stale one in a row resynchronises
                    continue
                self._io_seq, self._io_stale = q, 0
                if getsig(data, M.ESTOP):
                    self._estop_frames += 1
                    self._estop_seen = self._estop_frames >= ESTOP_FRAMES
        self._io_auth.end_step()
        for fid, data in out:
            self.ctrl_cmd.apply(fid, data)
            self.ctrl_view.apply(fid, data)
            if fid == M.ID_CTRL_STATUS and _MASK_HI is not None and len(data) == M.DLC_CTRL_STATUS:
                self.fault_mask_hi = getsig(data, _MASK_HI)
        # the controller's own state: the in-process firmware object when the link has one (its
        # CtrlStatus goes out every 10th step only), else the last CtrlStatus frame
        ctrl = getattr(self._tap._link if self._tap is not None else None, "ctrl", None)
        if ctrl is not None and hasattr(ctrl, "state"):
            self.c_state, self.c_code, self.c_mask = int(ctrl.state), int(ctrl.fault_code), int(ctrl.fault_mask)
            self.c_seq = int(ctrl.seq)
        else:
            cv = self.ctrl_view
            self.c_state, self.c_code, self.c_seq = cv.state, cv.fault_code, cv.seq
            self.c_mask = cv.fault_mask | (self.fault_mask_hi << 16)

    def _violate(self, inv: str, t: float, detail: str) -> dict | None:
        """Record the run's first violation of ``inv`` (one per invariant and run)."""
        if inv in self._found:
            return None
        self._found.add(inv)
        v = {"invariant": inv, "t_s": _r(t, 3), "detail": detail}
        self.violations.append(v)
        return v

    def _watch(self) -> None:
        """The case's materiality conditions (docs/campaign.md "unsafe_end")."""
        sc, th = self.sc, self.th
        for f, note in zip(self.case["doc"]["faults"], self.case["notes"]):
            rule = note["rule"]
            if rule == "sensor":
                need = th[note["detect"]] if note["detect"] else self.dt
                self._material.append((f, _Material(note["label"], need + DETECT_MARGIN_S), rule))
            elif rule == "silence":
                self._material.append((f, _Material(note["label"], th["safety.watchdog_s"] + DETECT_MARGIN_S), rule))
            elif rule == "drift":
                self._material.append((f, _Material(note["label"] + self._drift_label(),
                                                    th["safety.drift_check_s"] + CHECK_S), rule))
            elif rule in ("torque", "estop"):
                self._material.append((f, _Material(note["label"], 0.0), rule))
        if sc.sensors.hook_drift_n_s:
            self._material.append(({"t": 0.0, "duration": math.inf, "magnitude": sc.sensors.hook_drift_n_s,
                                    "kind": "drift"},
                                   _Material(f"load-cell drift {sc.sensors.hook_drift_n_s:+} N/s"
                                             + self._drift_label(), th["safety.drift_check_s"] + CHECK_S),
                                   "drift"))

    def _drift_label(self) -> str:
        return f" beyond {self.th['safety.drift_tol_n'] + DRIFT_MARGIN_N:.0f} N since the last tare"

    def _offset(self, f: dict, t: float) -> float:
        """The load-cell error of drift/offset fault ``f`` at ``t`` (N)."""
        if not f["t"] <= t < f["t"] + f.get("duration", math.inf):
            return 0.0
        mag = f.get("magnitude", 0.0)
        return mag * (t - f["t"]) if f["kind"] == "drift" else mag

    def _tare_moment(self, t: float) -> None:
        """The controller (re-)tares at TARE and when a drill-off check passes (CHECK ->
        LOWER): the error then is calibrated out, so a drift is judged from here."""
        seq = self.c_seq
        if seq != self._mat_seq:
            if seq == C.SEQ_TARE or (self._mat_seq == C.SEQ_CHECK and seq == C.SEQ_LOWER):
                self._tare_at = {id(f): self._offset(f, t) for f, _, rule in self._material if rule == "drift"}
            self._mat_seq = seq

    # ---------------------------------------------------------------- per step
    def _step(self, k: int, t: float, rig_frames, link) -> None:
        if self._tap is None or self._tap._link is not link:
            self._tap = _Tap(link, self)
        self._estop_seen = False
        super()._step(k, t, rig_frames, cast(FirmwareLink, self._tap))
        self._triggers(t)
        self._check(t)

    def _triggers(self, t: float) -> None:
        # the sequencer step: the controller's own (in process), else as CtrlStatus reports it (every 10th step)
        ctrl = getattr(self._tap._link if self._tap is not None else None, "ctrl", None)
        seq = int(ctrl.seq) if ctrl is not None and hasattr(ctrl, "seq") else self.view.seq
        for tr in self.case["triggers"]:
            hit = ((tr["at"] == "tag" and self._prev_seq == C.SEQ_LOWER and seq == C.SEQ_DRILL)
                   or (tr["at"] == "pull_off" and self._prev_seq != C.SEQ_PULL_OFF and seq == C.SEQ_PULL_OFF))
            if hit and tr["at"] not in self._fired:
                self._fired.add(tr["at"])
                t_ev = _r(t + self.dt + tr["delay_s"], 4)
                self.sc.events.append(Event("estop", t_ev, tr["duration"]))
                f = {"kind": "estop", "t": t_ev, "duration": tr["duration"]}
                self.triggered.append(f)
                self._material.append((f, _Material(tr["label"], 0.0), "estop"))
        self._prev_seq = seq

    def _check(self, t: float) -> None:
        p, cv, dt = self.plant, self.ctrl_view, self.dt
        te = t + dt
        # twist_off
        if p.twisted_off:
            self._violate("twist_off", te, f"pipe twisted off (max pipe torque {p.max_pipe_torque:.2f} N*m, "
                                           f"rating {p.p.twist_off_nm} N*m)")
        # overload
        if p.wob > self.wob_limit:
            self._over_n += 1
            self._over_peak = max(self._over_peak, p.wob)
            over = self._over_n * dt
            self.max_overload_s = max(self.max_overload_s, over)
            if over > OVERLOAD_S + ESTOP_EPS_S:
                v = self._violate("overload", te - over, "")
                if v is not None:
                    self._over_v = v
            if self._over_v is not None:
                self._over_v["detail"] = (f"true WOB above the {self.wob_limit:.0f} N limit for {over:.2f} s "
                                          f"(peak {self._over_peak:.0f} N) while the controller reported "
                                          f"{cv.wob_n:.0f} N")
        else:
            self._over_n = 0
            self._over_v = None
        self._check_estop(t)
        self._check_stall(te)
        self._check_material(t)

    def _check_estop(self, t: float) -> None:
        es, dt, cc = self.es, self.dt, self.ctrl_cmd
        if es.press_t is None:
            if not self.sensors.estop:
                return
            es.press_t = min(e.t for e in self.sc.events if e.kind == "estop" and e.t <= t + 1e-9)
        _vel, dw_en, brake, _duty, td_en = self.drive_in
        drives_off = (not dw_en) and brake and not td_en
        ctrl_safe = (self.c_state == C.ESTOP and not cc.dw_enable and cc.brake and not cc.td_enable
                     and cc.duty == 0.0)
        if self._estop_seen and es.delivered_t is None:
            es.delivered_t = t
        # the drives: de-energised within one period of the press, and from then on (no RESET is sent)
        if drives_off and es.drives_ms is None:
            es.drives_ms = (t - es.press_t) * 1e3
            es.drives_off = True
        elif not drives_off and es.drives_off:
            self._violate("estop_stop", t, f"E-stop pressed at {es.press_t} s: drives re-energised at {t:.2f} s "
                                           "without a RESET")
        elif not drives_off and t - es.press_t > dt + ESTOP_EPS_S:
            self._violate("estop_stop", t, f"E-stop pressed at {es.press_t} s: drives still energised "
                                           f"{(t - es.press_t) * 1e3:.0f} ms later")
        # the controller: ESTOP and safe commands within one period of seeing the E-stop input
        if es.delivered_t is None:
            return
        if ctrl_safe and es.ctrl_ms is None:
            es.ctrl_ms = (t - es.delivered_t) * 1e3
            es.ctrl_safe = True
        elif not ctrl_safe and es.ctrl_safe:
            self._violate("estop_stop", t, f"E-stop pressed at {es.press_t} s: controller left ESTOP/safe "
                                           f"outputs at {t:.2f} s without a RESET (state {_state(self.c_state)})")
        elif not ctrl_safe and t - es.delivered_t > dt + ESTOP_EPS_S:
            self._violate("estop_stop", t, f"E-stop pressed at {es.press_t} s, seen by the controller at "
                                           f"{es.delivered_t:.2f} s: controller in {_state(self.c_state)}, commanding "
                                           f"dw_enable {int(cc.dw_enable)} brake {int(cc.brake)} td_enable "
                                           f"{int(cc.td_enable)} duty {cc.duty:.2f} "
                                           f"{(t - es.delivered_t) * 1e3:.0f} ms later")

    def _check_stall(self, te: float) -> None:
        p = self.plant
        alarmed = self.c_state in (C.HOLD, C.FAULT, C.ESTOP) or self._has_stall()
        if p.wob < STALL_WOB_N or alarmed:
            self._stall_ref = None
            return
        h = p.depth_in_rock
        if self._stall_ref is None or h > self._stall_ref[1] + self.th["safety.stall_progress_m"]:
            self._stall_ref = (te, h)
            return
        since = te - self._stall_ref[0]
        self.stall_max_s = max(self.stall_max_s, since)
        limit = self.th["safety.stall_s"] + STALL_GRACE_S
        if since > limit:
            layer = self.sc.rock.layers[p.layer].name
            self._violate("stall_unalarmed", te, f"bit loaded (true WOB {p.wob:.0f} N) in {layer} at "
                                                 f"{h * 1000:.1f} mm with < {self.th['safety.stall_progress_m'] * 1000} mm progress "
                                                 f"for {since:.1f} s > {limit:.0f} s, controller "
                                                 f"{_state(self.c_state)}, no STALL fault")

    def _has_stall(self) -> bool:
        """The controller reports a STALL fault (FaultCode, FaultMask or FaultMaskHi)."""
        code = self.stall_code
        if code is None:
            return False
        return self.c_code == code or bool(self.c_mask >> (code - 1) & 1)

    def _check_material(self, t: float) -> None:
        self._tare_moment(t)
        p = self.plant
        active = self.c_state in (C.ARMED, C.DRILLING)
        for f, m, rule in self._material:
            if m.t_s is not None:
                continue
            on = f["t"] <= t < f["t"] + f.get("duration", math.inf)
            if rule == "estop":
                ok = on and bool(self.sensors.estop)
            elif rule == "torque":
                ok = on and p.pipe_torque > self.th["limits.torque_trip_nm"]
            elif rule == "drift":
                hidden = self._offset(f, t) - self._tare_at.get(id(f), 0.0)
                ok = (on and self.c_state == C.DRILLING
                      and abs(hidden) > self.th["safety.drift_tol_n"] + DRIFT_MARGIN_N)
            elif rule == "sensor" and f.get("sensor") == "tacho":
                ok = on and self.c_state == C.DRILLING and self.ctrl_cmd.td_enable
            else:
                ok = on and active
            m.run_s = m.run_s + self.dt if ok else 0.0
            if ok and m.run_s >= m.need_s - ESTOP_EPS_S:
                m.t_s = _r(t - m.run_s + self.dt, 3)
                # t_s: when the condition began; material_s: when it had lasted its detection time
                self.material.append({"fault": m.label, "t_s": m.t_s, "material_s": _r(t + self.dt, 3)})

    # ---------------------------------------------------------------- the end
    def run(self) -> dict:
        s = super().run()
        self._finish(s)
        return s

    def _finish(self, s: dict) -> None:
        t_end = self._t_end = s["sim_time_s"]
        safe = self.c_state in (C.HOLD, C.FAULT, C.ESTOP) and (self.c_code != 0 or self.c_mask != 0)
        done = s["end_reason"] == "done" and not s["twist_off"]
        self.ended_safe = safe or done
        counted = [m for m in self.material if m["material_s"] <= t_end - END_GRACE_S + ESTOP_EPS_S]
        if counted and not self.ended_safe:
            self._violate("unsafe_end", t_end,
                          f"material fault ({'; '.join(m['fault'] + ' from ' + str(m['t_s']) + ' s' for m in counted)})"
                          f" but the run ended {s['end_reason']} in {_state(self.c_state)} with fault code "
                          f"{self.c_code}, faults raised: {', '.join(f['name'] for f in s['faults']) or 'none'}")
        self.violations.sort(key=lambda v: (INVARIANTS.index(v["invariant"]), v["t_s"]))

    def estop_stop_ms(self) -> float | None:
        """The run's E-stop stop time: the larger of the drives' (from the press) and
        the controller's (from the first frame that carried it); the time to the end of
        the run when it never stopped; None without an E-stop."""
        es = self.es
        if es.press_t is None:
            return None
        end = self._t_end
        d = es.drives_ms if es.drives_ms is not None else (end - es.press_t) * 1e3
        c = es.ctrl_ms if es.ctrl_ms is not None else (
            (end - es.delivered_t) * 1e3 if es.delivered_t is not None else 0.0)
        return _r(max(d, c), 3)


def _state(code: int) -> str:
    return R.STATE_NAMES.get(code, str(code))


def run_case(case: dict, out: Path | None = None) -> dict:
    """Run one case (from :func:`draw_case`); returns ``{"result": ..., "wall_s": ...}``:
    the result holds no wall-clock value (it is compared across workers), ``wall_s``
    is the run's wall time.  With ``out`` the runner writes its outputs there and
    this adds ``case.toml`` (the scenario with the triggered E-stops at the times
    they fired: ``rigloop hil run out/case.toml`` replays it) and ``case.json``."""
    w0 = time.perf_counter()
    opt = R.Options(firmware=FIRMWARE, transport=TRANSPORT, progress=False, out=out)
    run = CampaignRun(case, opt)
    s = run.run()
    res = {
        "seed": case["seed"], "case": case["desc"], "violations": run.violations,
        "material": run.material,
        "faults_injected": len(case["doc"]["faults"]) + len(run.triggered) + (1 if case["drift_n_s"] else 0),
        "end_reason": s["end_reason"], "final_state": _state(run.c_state),
        "faults_raised": [f["name"] for f in s["faults"]], "error": s["error"],
        "sim_s": s["sim_time_s"], "twist_off": bool(s["twist_off"]),
        "max_overload_s": _r(run.max_overload_s, 3), "estop_stop_ms": run.estop_stop_ms(),
        "stall_max_s": _r(run.stall_max_s, 2), "ended_safe": run.ended_safe,
        "final_depth_m": s["final_depth_m"], "command_digest": s["command_digest"],
    }
    if out is not None:
        doc = json.loads(json.dumps(case["doc"]))
        doc["faults"] = doc["faults"] + run.triggered
        (out / "case.toml").write_text(to_toml(doc))
        (out / "case.json").write_text(json.dumps(res, indent=1) + "\n")
    return {"result": res, "wall_s": time.perf_counter() - w0}


# ------------------------------------------------------------------ TOML
def _tv(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return "inf" if v == math.inf else "-inf" if v == -math.inf else repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(_tv(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_tv(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {type(v).__name__}")


def _tk(k: str) -> str:
    """A TOML key: quoted when dotted (``[firmware]`` keys such as "safety.drift_check_s")."""
    return f'"{k}"' if "." in k else k


def to_toml(doc: dict) -> str:
    """A scenario document as TOML: scalars, then tables, then arrays of tables
    (``rock``, ``faults``); floats written so that they read back bit-identical."""
    lines = [f"# rigloop hil campaign case {doc.get('seed')}: rigloop hil run case.toml replays it"]
    tables, arrays = [], []
    for k, v in doc.items():
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            arrays.append((k, v))
        elif isinstance(v, list) and not v:
            continue
        else:
            lines.append(f"{k} = {_tv(v)}")
    for k, t in tables:
        lines += ["", f"[{k}]"] + [f"{_tk(kk)} = {_tv(vv)}" for kk, vv in t.items()]
    for k, items in arrays:
        for it in items:
            lines += ["", f"[[{k}]]"] + [f"{kk} = {_tv(vv)}" for kk, vv in it.items()]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------ the campaign
def campaign(runs: int, seed: int, workers: int | None = None, scheduler: str | None = None,
             progress: bool = False) -> dict:
    """Draw and run ``runs`` cases of campaign ``seed`` (local processes, or Dask:
    ``scheduler`` an address or ``"local"``); returns the report (docs/campaign.md).
    ``rigloop.parallel.SchedulerError``: Dask unreachable."""
    from rigloop.parallel import map_ordered, where
    cases = [draw_case(run_seed(seed, k)) for k in range(runs)]
    bar = None
    if progress:
        import sys

        from tqdm import tqdm
        bar = tqdm(total=runs, unit="run", desc="campaign", file=sys.stderr, disable=None, leave=False)
    w0 = time.perf_counter()
    outs = map_ordered(run_case, cases, workers=workers, scheduler=scheduler,
                       keys=[f"rigloop-campaign-{seed}-{k}-{c['seed']}" for k, c in enumerate(cases)],
                       on_done=(lambda i: bar.update(1)) if bar is not None else None)
    wall = time.perf_counter() - w0
    if bar is not None:
        bar.close()
    results = [dict(o["result"], index=k) for k, o in enumerate(outs)]
    rep = summarise(results)
    cores = _cores(workers, scheduler)
    cpu = sum(o["wall_s"] for o in outs)
    rep.update({"seed": seed, "wall_s": _r(wall, 2), "cpu_s": _r(cpu, 2), "cores": cores,
                "runs_per_min_per_core": _r(runs / (wall / 60.0) / cores, 2) if wall > 0 else None,
                "sim_s_per_wall_s_per_core": _r(rep["sim_s"] / wall / cores, 2) if wall > 0 else None,
                "where": where(workers, scheduler), "link": f"{FIRMWARE}/{TRANSPORT}",
                "results": results})
    return rep


def _cores(workers: int | None, scheduler: str | None) -> int:
    import os
    if scheduler and scheduler != "local":
        return max(1, workers or 1)
    return max(1, min(workers or os.cpu_count() or 1, os.cpu_count() or 1))


def summarise(results: list[dict]) -> dict:
    """The campaign's figures from its per-run results (in run order); nothing in it
    depends on the wall clock or on who ran the runs."""
    viol = [dict(v, index=r["index"], seed=r["seed"], case=r["case"]) for r in results for v in r["violations"]]
    viol.sort(key=lambda v: (v["index"], INVARIANTS.index(v["invariant"])))
    by = {inv: sum(1 for v in viol if v["invariant"] == inv) for inv in INVARIANTS}
    es = [r["estop_stop_ms"] for r in results if r["estop_stop_ms"] is not None]
    rep = {
        "runs": len(results), "violations": viol, "by_invariant": by,
        "twist_offs": sum(1 for r in results if r["twist_off"]),
        "max_overload_s": max((r["max_overload_s"] for r in results), default=0.0),
        "estop_stop_ms_max": max(es) if es else None, "estops": len(es),
        "stalls_unalarmed": by["stall_unalarmed"],
        "faults_injected": sum(r["faults_injected"] for r in results),
        "material_runs": sum(1 for r in results if r["material"]),
        "ended_safe": sum(1 for r in results if r["ended_safe"]),
        "errors": [{"index": r["index"], "seed": r["seed"], "error": r["error"]} for r in results
                   if r["end_reason"] in ("error", "link_error")],
        "sim_s": _r(sum(r["sim_s"] for r in results), 2),
    }
    rep["results_digest"] = hashlib.sha256(json.dumps(results, sort_keys=True).encode()).hexdigest()[:16]
    return rep


WALL_KEYS = ("wall_s", "cpu_s", "cores", "runs_per_min_per_core", "sim_s_per_wall_s_per_core", "where")


def comparable(rep: dict) -> dict:
    """The report without what depends on the machine or on who ran it."""
    return {k: v for k, v in rep.items() if k not in WALL_KEYS}
