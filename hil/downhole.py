"""Downhole sensors of the near-bit transmitter sub and the dysfunction physics
behind them: 13 int16 channels at 2 kHz, laid out by
``firmware/shorthop_tx/tx_sensors.py`` (the one definition of their order, signs
and scales), plus the truth labels (formation, dysfunction, severity) logged with
the samples.  See docs/shorthop.md "Downhole sensors (details)".

Use (the runner calls the same three methods per control period)::

    dh = DownholeSensors(lab_downhole(), seed=1, events=[Dysfunction("whirl", 20, 35, "severe")])
    dh.attach(plant)                 # the plant records its substeps (plant.trace)
    for k in range(steps):
        dh.drive(plant, t)           # before the step: injected/natural dysfunction drives
        plant.step(dt, ...)
        counts = dh.block(plant)     # (n, 13) int16 of the period just integrated
        labels = dh.labels           # truth at the end of the block (dict)

Frames.  Earth: x north, y east, z down.  Hole frame H: z along the hole axis
(downhole), from earth by azimuth then inclination (R_EH = Rz(A) Ry(I)).  Sensor
frame S: H turned about z by the toolface ``phi = theta_bit + toolface0``, so it
rotates with the bit; a vector is taken from H to S by Rz(phi)^T.  gyro_z > 0 for
normal (clockwise from surface) rotation; a still vertical tool reads acc_z = -g.

Dysfunctions (causes, then what the sensors see):

- stick-slip: the plant's torsional model (Stribeck weakening, Karnopp stick).  An
  injected severe stick-slip replaces the weakening law by a stickier one
  (``plant.stribeck``): the bit sticks and slips (a subcritical limit cycle, so it
  either stays smooth or stops); a mild one modulates the torque on bit at the
  string's torsional mode (``plant.tob_wave``, forced torsional vibration), so the
  bit RPM swings without stopping.  gyro_z is the true bit rate, zero while it sticks.
- whirl: :class:`rigloop_hil.lateral.LateralBit` (kinematic rolling backward whirl
  at ``f_rot * D_bit/(D_hole - D_bit)``, orbit amplitude driven by the plant's whirl
  index, wall impacts).  Injected whirl floors the plant's whirl index
  (``plant.whirl_min``), so it also costs depth of cut (bitrock).
- bit bounce: a multi-lobed bottom-hole pattern under the blades (``plant.lobes`` =
  blades, ``plant.lobe_amp_m``): the contact surface is ``hole - A/2 cos(n theta)``,
  so the WOB is excited at n x rotation, through the plant's axial dynamics (block,
  string, contact), and lifts off to zero when severe.  Natural bounce: the pattern
  grows in hard rock at high RPM (``bounce_ccs_pa``, ``bounce_rpm``); scenarios can
  inject it.  acc_z is the bit's axial acceleration from the plant (dv_bit/dt).

Sensors: accelerometer (specific force: gravity with static tilt, axial
acceleration, whirl and impact acceleration, centripetal and tangential terms of the
off-axis mount at ``sensor_radius_m``), gyro (x, y: the tilt rate of the bending
BHA; z: bit rate), magnetometer (earth field by total/dip/declination, rotated, plus
a BHA magnetisation bias fixed in the sensor frame), strain bridges (thesis 2.3.4-6:
axial eps = F/(E A), shear gamma = T r/(G J), bending eps = M c/(E I); calibrated so
counts = load / full scale * 32768).  Every channel: scale error, bias, white
Gaussian noise (seeded numpy Generator, one draw per block), int16 rounding and
saturation at the rails.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from .fwimport import module as _fw_module
from .lateral import LateralBit

tx = _fw_module("tx_sensors", "shorthop_tx")

__all__ = ["CHANNEL_NAMES", "KINDS", "SEVERITIES", "DownholeParams", "lab_downhole", "field_downhole", "SETS",
           "Dysfunction", "DownholeConfig", "parse_downhole", "strains", "DownholeSensors", "DownholeLog",
           "counts_to_units"]

G = 9.81
TWO_PI = 2 * math.pi
DEG = 180.0 / math.pi
N_CH = tx.N_CH
CHANNEL_NAMES = tuple(c[0] for c in tx.CHANNELS)
KINDS = ("whirl", "bounce", "stick_slip")
SEVERITIES = ("none", "mild", "severe")


# ============================================================================ params
@dataclass(frozen=True)
class DownholeParams:
    """Numbers of the downhole model (SI unless the name says otherwise).  Tuples of
    13 are per channel in ``tx_sensors.CHANNELS`` order, in that channel's unit."""
    name: str
    fs_hz: float = 2000.0
    full_scale: tuple = tx.FULL_SCALE_LAB
    # geometry and orientation
    hole_diameter_m: float = 0.030          # lab: 30 mm hole for the 28.6 mm bit (0.71 mm clearance)
    inclination_deg: float = 0.0
    azimuth_deg: float = 0.0
    toolface0_deg: float = 0.0              # sensor x axis from the bit's angle origin
    sensor_radius_m: float = 0.005          # accelerometer off the tool axis (along sensor x)
    # whirl (lateral.py)
    whirl_tau_s: float = 0.3
    whirl_mild: float = 0.4                 # injected orbit fraction / whirl index, mild
    whirl_severe: float = 1.0
    shock_s0: float = 0.6
    shock_per_rev: float = 0.05             # impacts per whirl revolution at full orbit
    shock_f_hz: float = 400.0               # lateral ring of the sub at an impact
    shock_zeta: float = 0.15
    shock_cv: float = 0.2                   # impact velocity / orbital speed
    bha_k_lat_n_m: float = 62.0             # BHA lateral stiffness at the bit (3EI/L^3 of the lab pipe)
    bend_lever_m: float = 0.05              # bit face to the strain section
    tilt_lever_m: float = 0.3               # length over which the bit's offset tilts the sub (gyro x/y)
    sensor_lateral_ratio: float = 0.5       # lateral displacement at the sensor / at the bit (BHA mode shape)
    # bit bounce: lobed bottom-hole pattern (lobes = the plant's blades)
    bounce_amp_mild_m: float = 40e-6        # peak-to-peak
    bounce_amp_severe_m: float = 80e-6
    bounce_ccs_pa: float = 60e6             # natural bounce: grows above this rock strength ...
    bounce_rpm: float = 600.0               # ... and above this bit speed (both ramps 0..1 over x1..x2)
    # stick-slip injection.  mild: torque on bit x (1 + a sin(w_t t)) at the string's torsional
    # mode w_t = sqrt(k_t / I_b) (forced torsional vibration, the bit keeps turning);
    # severe: a sticky Stribeck law (static/sliding ratio, decay speed rad/s): the bit stops
    stick_mild_wave: float = 0.2
    stick_severe: tuple = (2.2, 100.0)
    # magnetics (uT, deg)
    mag_total_ut: float = 50.0
    mag_dip_deg: float = 70.0
    mag_declination_deg: float = 2.0
    mag_bha_ut: tuple = (0.8, -0.5, 3.0)    # drill-string magnetisation, fixed in the sensor frame
    # strain section of the sub and what lies below it
    sub_od_m: float = 0.012
    sub_id_m: float = 0.006
    sub_e_pa: float = 69e9
    sub_g_pa: float = 26e9
    below_mass_kg: float = 0.1              # bit below the strain section
    below_inertia: float = 2e-6             # kg m^2
    # cutting texture (rock.Texture of the layer): force fluctuation seen by the strain
    # bridges, and through an effective mass by the accelerometer (axial, and a share
    # laterally: the cutters' force imbalance turns with the bit)
    texture_gain: float = 1.0               # 0: no texture
    texture_mass_kg: float = 10.0           # sub + collar moving with the bit at these frequencies
    texture_lateral: float = 0.3
    # instrument imperfections per channel (channel units)
    noise: tuple = (0.1, 0.1, 0.1, 0.2, 0.2, 0.3, 0.05, 0.05, 0.05, 1.2, 0.006, 0.004, 0.004)
    bias: tuple = (0.05, -0.03, 0.02, 0.5, -0.3, 0.2, 0.0, 0.0, 0.0, 0.5, 0.002, 0.001, -0.001)
    scale_err: tuple = (0.0,) * 13
    # labels
    window_s: float = 0.5                   # SSI / WOB-min windows
    on_bottom_n: float = 10.0               # block mean WOB above this: drilling
    on_rpm: float = 5.0
    whirl_label: tuple[float, float] = (0.15, 0.7)   # orbit fraction: mild, severe
    ssi_label: tuple[float, float] = (0.3, 0.9)     # detrended (max-min)/(2 mean) of bit rpm: mild, severe
    wob_label: tuple[float, float] = (0.6, 0.1)     # detrended WOB min/mean below: mild, severe

    def __post_init__(self) -> None:
        for k in ("full_scale", "noise", "bias", "scale_err"):
            if len(getattr(self, k)) != N_CH:
                raise ValueError(f"DownholeParams.{k} needs {N_CH} values (one per channel)")
        if not self.fs_hz > 0:
            raise ValueError("DownholeParams.fs_hz must be > 0")

    # section properties (thesis eq. 2.14)
    @property
    def sub_area(self) -> float:
        return math.pi / 4 * (self.sub_od_m ** 2 - self.sub_id_m ** 2)

    @property
    def sub_j(self) -> float:
        return math.pi / 32 * (self.sub_od_m ** 4 - self.sub_id_m ** 4)

    @property
    def sub_i(self) -> float:
        return math.pi / 64 * (self.sub_od_m ** 4 - self.sub_id_m ** 4)


def _bridge_noise(p: DownholeParams, ue: float) -> tuple:
    """Strain-channel noise (N, N m) of bridges with ``ue`` microstrain RMS noise."""
    e = ue * 1e-6
    c = p.sub_od_m / 2
    return (e * p.sub_e_pa * p.sub_area, e * p.sub_g_pa * p.sub_j / c,
            e * p.sub_e_pa * p.sub_i / c, e * p.sub_e_pa * p.sub_i / c)


def lab_downhole(**overrides) -> DownholeParams:
    """The lab sub: 28.6 mm bit in a 30 mm hole, aluminium strain section 12/6 mm,
    lab full scales of tx_sensors, bridge noise 0.2 microstrain."""
    p = DownholeParams(name="lab")
    p = replace(p, noise=p.noise[:9] + _bridge_noise(p, 0.2))
    return replace(p, **overrides) if overrides else p


def field_downhole(**overrides) -> DownholeParams:
    """The field sub: 8.5 in bit in an 8.75 in hole, 6.75 in x 2.8125 in steel collar,
    field strain full scales, BHA stiffness 3EI/L^3 of the collar over 2 m."""
    od, idd = 6.75 * 0.0254, 2.8125 * 0.0254
    i_c = math.pi / 64 * (od ** 4 - idd ** 4)
    p = DownholeParams(
        name="field", full_scale=tx.FULL_SCALE_FIELD, hole_diameter_m=8.75 * 0.0254,
        sensor_radius_m=0.05, whirl_tau_s=1.0, sensor_lateral_ratio=0.8, shock_f_hz=150.0,
        bha_k_lat_n_m=3 * 210e9 * i_c / 2.0 ** 3, bend_lever_m=0.6, tilt_lever_m=3.0,
        bounce_amp_mild_m=0.6e-3, bounce_amp_severe_m=1.6e-3, bounce_ccs_pa=80e6, bounce_rpm=120.0,
        stick_mild_wave=0.1, stick_severe=(3.0, 6.0),
        sub_od_m=od, sub_id_m=idd, sub_e_pa=210e9, sub_g_pa=79.3e9,
        below_mass_kg=150.0, below_inertia=1.0, texture_mass_kg=2000.0,
        window_s=10.0, on_bottom_n=5e3)
    p = replace(p, noise=p.noise[:9] + _bridge_noise(p, 0.2))
    return replace(p, **overrides) if overrides else p


SETS = {"lab": lab_downhole, "field": field_downhole}


# ============================================================================ injection
@dataclass(frozen=True)
class Dysfunction:
    """An injected dysfunction: ``kind`` (whirl | bounce | stick_slip) forced on from
    ``t`` to ``until`` (s) with ``severity`` "mild" | "severe" or a level in (0, 1]."""
    kind: str
    t: float
    until: float = math.inf
    severity: str | float = "severe"

    def active(self, t: float) -> bool:
        return self.t <= t < self.until

    def level(self) -> float:
        """The severity as a level 0..1 (mild 0.5, severe 1)."""
        if isinstance(self.severity, str):
            return {"mild": 0.5, "severe": 1.0}[self.severity]
        return float(self.severity)


@dataclass
class DownholeConfig:
    """What a scenario's ``[downhole]`` table asks for (see :func:`parse_downhole`)."""
    enabled: bool = True
    set: str | None = None              # None: the plant set's name
    overrides: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    log: bool = True
    plan: dict | None = None            # a [downhole.plan] table: the hole follows a drill plan
    chain: bool = True                  # false: the sensors and truth labels only (no transmitter,
                                        # channel, receiver or uplink) - for runs that only need the truth

    def params(self, plant_set: str) -> DownholeParams:
        name = self.set or plant_set
        return SETS[name](**self.overrides)


_EVENT_KEYS = {"kind": str, "t": float, "until": float, "severity": (str, float)}


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def parse_downhole(table: dict, where: str = "[downhole]") -> DownholeConfig:
    """Check a scenario's ``[downhole]`` table and build a :class:`DownholeConfig`.

    Layout (TOML)::

        [downhole]
        enabled = true              # default true when the table is there
        set = "lab"                 # lab | field; default: the scenario's plant_set
        log = true                  # write downhole.npy/csv with the run's outputs
        chain = true                # false: sensors and truth labels only (no short hop,
                                    # receiver or uplink): dysfunction time of surface-only runs
        hole_diameter_m = 0.030     # any DownholeParams field by name
        noise = [0.1, ...]          # 13 numbers for per-channel tuples

        [[downhole.dysfunction]]
        kind = "whirl"              # whirl | bounce | stick_slip
        t = 20.0                    # start (s)
        until = 35.0                # end (s), default: the end of the run
        severity = "severe"         # mild | severe | a level in (0, 1]

    Raises ValueError naming ``where`` and the offending key.
    """
    if not isinstance(table, dict):
        raise ValueError(f"{where}: must be a table")
    cfg = DownholeConfig()
    known = {f.name: f for f in fields(DownholeParams)}
    known.pop("name")
    for k, v in table.items():
        if k == "enabled" or k == "log" or k == "chain":
            if not isinstance(v, bool):
                raise ValueError(f"{where}: key '{k}' must be true or false, got {v!r}")
            setattr(cfg, k, v)
        elif k == "set":
            if v not in SETS:
                raise ValueError(f"{where}: key 'set' = {v!r}; choose one of {', '.join(SETS)}")
            cfg.set = v
        elif k == "plan":
            from .drillplan import plan_from_table
            plan_from_table(v, f"{where} plan")            # checked here, built by the run
            cfg.plan = dict(v)
        elif k == "dysfunction":
            if not isinstance(v, list):
                raise ValueError(f"{where}: key 'dysfunction' must be an array of tables ([[downhole.dysfunction]])")
            for i, e in enumerate(v):
                cfg.events.append(_parse_event(e, f"{where} dysfunction #{i + 1}"))
        elif k in known:
            default = getattr(DownholeParams(name="x"), k)
            if isinstance(default, tuple):
                if not isinstance(v, list) or len(v) != len(default) or not all(_num(x) for x in v):
                    raise ValueError(f"{where}: key '{k}' must be an array of {len(default)} numbers")
                if not all(math.isfinite(x) for x in v):
                    raise ValueError(f"{where}: key '{k}' must hold finite numbers")
                cfg.overrides[k] = tuple(float(x) for x in v)
            else:
                if not _num(v) or not math.isfinite(v):
                    raise ValueError(f"{where}: key '{k}' must be a finite number, got {v!r}")
                lo_ok = k in ("inclination_deg", "azimuth_deg", "toolface0_deg", "mag_declination_deg",
                              "mag_dip_deg", "sensor_radius_m", "shock_per_rev", "bha_k_lat_n_m",
                              "below_mass_kg", "below_inertia", "sub_id_m", "bounce_amp_mild_m",
                              "bounce_amp_severe_m", "bend_lever_m")
                if (v < 0 if lo_ok else v <= 0) and k not in ("inclination_deg", "azimuth_deg", "toolface0_deg",
                                                            "mag_declination_deg", "mag_dip_deg"):
                    raise ValueError(f"{where}: key '{k}' = {v} must be {'>=' if lo_ok else '>'} 0")
                cfg.overrides[k] = float(v)
        else:
            raise ValueError(f"{where}: unknown key '{k}' (allowed: enabled, set, log, chain, dysfunction, plan, "
                             f"or a DownholeParams field: {', '.join(sorted(known))})")
    for k in ("whirl_mild", "whirl_severe", "shock_s0"):
        if k in cfg.overrides and not cfg.overrides[k] <= 1.0:
            raise ValueError(f"{where}: key '{k}' must be within 0..1")
    try:
        cfg.params(cfg.set or "lab")
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from e
    return cfg


def _parse_event(e, where: str) -> Dysfunction:
    if not isinstance(e, dict):
        raise ValueError(f"{where}: must be a table")
    for k in e:
        if k not in _EVENT_KEYS:
            raise ValueError(f"{where}: unknown key '{k}' (allowed: {', '.join(_EVENT_KEYS)})")
    kind = e.get("kind")
    if kind not in KINDS:
        raise ValueError(f"{where}: key 'kind' = {kind!r}; choose one of {', '.join(KINDS)}")
    if "t" not in e:
        raise ValueError(f"{where}: key 't' (start time, s) is required")
    t = e["t"]
    if not _num(t) or not math.isfinite(t) or t < 0:
        raise ValueError(f"{where}: key 't' must be a finite number >= 0 s, got {t!r}")
    until = e.get("until", math.inf)
    if not _num(until) or math.isnan(until) or not until > t:
        raise ValueError(f"{where}: key 'until' must be a number > t = {t} s, got {until!r}")
    sev = e.get("severity", "severe")
    if isinstance(sev, str):
        if sev not in ("mild", "severe"):
            raise ValueError(f"{where}: key 'severity' = {sev!r}; choose mild, severe or a level in (0, 1]")
    elif not _num(sev) or not 0 < sev <= 1:
        raise ValueError(f"{where}: key 'severity' = {sev!r}; choose mild, severe or a level in (0, 1]")
    return Dysfunction(kind, float(t), float(until), sev if isinstance(sev, str) else float(sev))


# ============================================================================ model
def _rot_eh(inc: float, azi: float) -> np.ndarray:
    ca, sa, ci, si = math.cos(azi), math.sin(azi), math.cos(inc), math.sin(inc)
    rz = np.array([[ca, -sa, 0.0], [sa, ca, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[ci, 0.0, si], [0.0, 1.0, 0.0], [-si, 0.0, ci]])
    return rz @ ry


def strains(p: DownholeParams, axial_n, torque_nm, bend_x_nm, bend_y_nm) -> tuple:
    """Thesis 2.3.4-2.3.6 on the sub's section: axial strain F/(E A) (compression
    positive, as the WOB channel), shear strain T r/(G J), bending strain M c/(E I)."""
    c = p.sub_od_m / 2
    return (np.asarray(axial_n) / (p.sub_e_pa * p.sub_area), np.asarray(torque_nm) * c / (p.sub_g_pa * p.sub_j),
            np.asarray(bend_x_nm) * c / (p.sub_e_pa * p.sub_i), np.asarray(bend_y_nm) * c / (p.sub_e_pa * p.sub_i))


def _level_of(x: float, mild: float, severe: float, below: bool = False) -> int:
    if below:
        return 2 if x < severe else 1 if x < mild else 0
    return 2 if x >= severe else 1 if x >= mild else 0


class DownholeSensors:
    """The sub's 13 channels and the truth labels, from the plant's substeps.

    Parameters
    ----------
    params : DownholeParams
    seed : int
        Seeds the numpy Generator of the noise and the wall impacts.
    events : list of Dysfunction
        Injected dysfunctions (applied by :meth:`drive`).
    """

    def __init__(self, params: DownholeParams, seed: int = 0, events: list | None = None):
        self.p = params
        self.events = list(events or [])
        self.rng = np.random.default_rng(seed)
        self.rng_tex = np.random.default_rng(seed + 7919)   # own stream: the texture leaves the noise as it was
        self._tex_y: float | None = None          # chip-event filter state
        p = params
        fs = np.asarray(p.full_scale, dtype=float)
        self.gain = (1.0 + np.asarray(p.scale_err)) * 32768.0 / fs          # counts per unit
        self.noise = np.asarray(p.noise, dtype=float) * 32768.0 / fs        # counts RMS
        self.bias = np.asarray(p.bias, dtype=float) * 32768.0 / fs          # counts
        dip, dec = math.radians(p.mag_dip_deg), math.radians(p.mag_declination_deg)
        self.b_e = p.mag_total_ut * np.array([math.cos(dip) * math.cos(dec), math.cos(dip) * math.sin(dec),
                                              math.sin(dip)])
        self.set_attitude(p.inclination_deg, p.azimuth_deg)
        self.tf0 = math.radians(p.toolface0_deg)
        self.plant = None
        self.lat: LateralBit | None = None
        self.k = 0                  # samples produced
        self.t_last = 0.0
        self._prev: tuple | None = None           # last substep (for differences and interpolation)
        self.times = np.zeros(0)
        self.phys: dict = {}
        self.labels: dict = {}
        # label windows: per block stats
        self._ring: np.ndarray | None = None      # per block: t, rpm mean/min/max, WOB mean/min/max
        self._nblk = 0
        self._drilling_s = 0.0
        self._wob_ema = 0.0
        self.natural_bounce = 0.0

    # ------------------------------------------------------------------ setup
    def set_attitude(self, inclination_deg: float, azimuth_deg: float) -> None:
        """The hole's direction at the sub (NED, 3-2-3: inclination from vertical down,
        azimuth from north): gravity and the earth field in the hole frame.  Static from
        the parameters, or following a drill plan (``rigloop_hil.drillplan``) per control
        period; the toolface comes from the plant's bit rotation."""
        self.attitude = (float(inclination_deg), float(azimuth_deg))
        reh = _rot_eh(math.radians(inclination_deg), math.radians(azimuth_deg))
        self.g_h = reh.T @ np.array([0.0, 0.0, G])                           # gravity in the hole frame
        self.b_h = reh.T @ self.b_e

    def attach(self, plant) -> None:
        """Start recording the plant's substeps (``plant.trace``) and take the bit's
        geometry from its parameters."""
        p = self.p
        self.plant = plant
        plant.trace = []
        bp = plant.p
        self.lat = LateralBit(bp.bit_diameter_m, p.hole_diameter_m, p.whirl_tau_s, p.fs_hz, p.shock_s0,
                              p.shock_per_rev, p.shock_f_hz, p.shock_zeta, p.shock_cv, self.rng)
        self.blades = bp.blades
        self.t_last = plant.t
        self.k = int(round(plant.t * p.fs_hz))
        self._prev = (plant.wob, plant.tob, plant.w_bit, plant.rev_bit, plant.x_bit, plant.v_bit,
                      plant.whirl, plant.w_td)
        self._a_prev = 0.0
        self._alpha_prev = 0.0
        self._win_blocks = None

    def active_levels(self, t: float) -> dict:
        """Injected level (0..1, 0 = off) of each kind at ``t``; "mild"/"severe" kept."""
        out = {k: None for k in KINDS}
        for e in self.events:
            if e.active(t):
                cur = out[e.kind]
                if cur is None or e.level() > cur.level():
                    out[e.kind] = e
        return out

    def drive(self, plant, t: float) -> None:
        """Set the plant's dysfunction drives for the control period starting at ``t``:
        injected events, and the natural bounce of hard rock at high RPM.  With no event
        and no natural bounce the drives stay at the plant's defaults (no effect)."""
        p = self.p
        act = self.active_levels(t)
        w = act["whirl"]
        plant.whirl_min = 0.0 if w is None else (
            p.whirl_mild if w.severity == "mild" else p.whirl_severe if w.severity == "severe"
            else w.level() * p.whirl_severe)
        # bounce: injected amplitude or the natural one, whichever is larger
        b = act["bounce"]
        amp = 0.0 if b is None else (
            p.bounce_amp_mild_m if b.severity == "mild" else p.bounce_amp_severe_m if b.severity == "severe"
            else b.level() * p.bounce_amp_severe_m)
        nat = 0.0
        if plant.wob > 0.0 and plant.depth_in_rock > 0.0:
            ccs = plant.col.layers[plant.layer].ccs_pa
            x = min(1.0, max(0.0, (ccs - p.bounce_ccs_pa) / p.bounce_ccs_pa))
            y = min(1.0, max(0.0, (abs(plant.rpm_bit) - p.bounce_rpm) / p.bounce_rpm))
            nat = x * y * p.bounce_amp_severe_m
        self.natural_bounce = nat
        amp = max(amp, nat)
        plant.lobe_amp_m = amp
        plant.lobes = self.blades if amp > 0.0 else 0
        s = act["stick_slip"]
        plant.stribeck = None
        plant.tob_wave = None
        if s is not None:
            x = s.level()
            if x < 0.75:        # mild (a level below 0.75 scales the forcing: 0.5 = mild)
                bp = plant.p
                plant.tob_wave = (2.0 * x * p.stick_mild_wave, math.sqrt(bp.string_kt / bp.bit_inertia))
            else:
                plant.stribeck = tuple(p.stick_severe)

    # ------------------------------------------------------------------ sampling
    def block(self, plant=None) -> np.ndarray:
        """Counts (n, 13) int16 of the samples that fall in the control period the plant
        just integrated (sample times k/fs in (t_prev, plant.t]); sets :attr:`times`,
        :attr:`phys` (the physical quantities, hole frame) and :attr:`labels`."""
        plant = plant if plant is not None else self.plant
        p = self.p
        tr = plant.trace
        prev, latbit = self._prev, self.lat
        if tr is None or prev is None or latbit is None:
            raise RuntimeError("DownholeSensors.block: call attach(plant) first")
        if tr:
            arr = np.array(tr)
            tr.clear()
        else:               # the plant stepped without a trace: its end-of-step state
            arr = np.array([(plant.wob, plant.tob, plant.w_bit, plant.rev_bit, plant.x_bit, plant.v_bit,
                             plant.whirl, plant.w_td)])
        t0, t1 = self.t_last, plant.t
        nsub = arr.shape[0]
        hsub = (t1 - t0) / nsub
        self._prev = tuple(arr[-1])
        # substep-rate derived quantities: axial and angular acceleration (backward differences)
        v = arr[:, 5]
        w = arr[:, 2]
        a_ax = np.empty(nsub)
        a_ax[0] = v[0] - prev[5]
        np.subtract(v[1:], v[:-1], out=a_ax[1:])
        a_ax /= hsub
        alpha = np.empty(nsub)
        alpha[0] = w[0] - prev[2]
        np.subtract(w[1:], w[:-1], out=alpha[1:])
        alpha /= hsub
        k1 = int(math.floor(t1 * p.fs_hz + 1e-6))
        ks = np.arange(self.k + 1, k1 + 1)
        self.k = k1
        self.t_last = t1
        ts = ks / p.fs_hz
        self.times = ts
        n = ts.size
        if n == 0:
            return np.zeros((0, N_CH), dtype=np.int16)
        if nsub == n and abs(p.fs_hz * hsub - 1.0) < 1e-6:
            wob, tob, wb, rev = arr[:, 0], arr[:, 1], w, arr[:, 3]
            wh, wtd, az, al = arr[:, 6], arr[:, 7], a_ax, alpha
        else:               # linear interpolation between substeps (e.g. the field plant at 500 Hz)
            tsub = t0 + hsub * np.arange(0, nsub + 1)
            full = np.vstack([np.asarray(prev)[None, :], arr])

            def ip(col):
                return np.interp(ts, tsub, full[:, col])
            wob, tob, wb, rev, wh, wtd = ip(0), ip(1), ip(2), ip(3), ip(6), ip(7)
            az = np.interp(ts, tsub, np.concatenate(([self._a_prev], a_ax)))
            al = np.interp(ts, tsub, np.concatenate(([self._alpha_prev], alpha)))
        self._a_prev, self._alpha_prev = float(a_ax[-1]), float(alpha[-1])
        theta = TWO_PI * rev
        # ---- whirl ----
        rotating = float(np.abs(wb).sum()) > n
        s_target = float(wh.sum()) / wh.size if rotating else 0.0
        if plant.whirl_min > s_target and rotating:
            s_target = plant.whirl_min
        lat = latbit.block(theta, wb, al, s_target)
        # ---- hole-frame vectors ----
        phi = theta + self.tf0
        c, s = np.cos(phi), np.sin(phi)
        q = p.sensor_lateral_ratio
        fx = q * lat["ax"] - self.g_h[0]
        fy = q * lat["ay"] - self.g_h[1]
        fz = az - self.g_h[2]
        # bending BHA: tilt rate of the sub, beta' = z x r' / L
        L = p.tilt_lever_m
        gx, gy = -lat["vy"] / L, lat["vx"] / L
        # bending moment at the strain section: (W + k_lat * lever) * (z x r)
        mk = wob + p.bha_k_lat_n_m * p.bend_lever_m
        mx, my = -mk * lat["ry"], mk * lat["rx"]
        axial = wob - p.below_mass_kg * self.g_h[2] + p.below_mass_kg * az
        torque = tob + p.below_inertia * al
        tex = self._texture(plant, wb)
        if tex is not None:
            u, layer_tex = tex
            cv = p.texture_gain * layer_tex.force_cv
            dw = cv * wob * u
            dtq = cv * layer_tex.torque_ratio * tob * u
            axial = axial + dw
            torque = torque + dtq
            fz = fz + dw / p.texture_mass_kg
            fx = fx + p.texture_lateral * dw / p.texture_mass_kg
        else:
            dw = dtq = np.zeros(n)
        bx, by = p.mag_bha_ut[0], p.mag_bha_ut[1]
        rs = p.sensor_radius_m
        phys = np.empty((n, N_CH))
        phys[:, 0] = c * fx + s * fy - wb * wb * rs
        phys[:, 1] = -s * fx + c * fy + al * rs
        phys[:, 2] = fz
        phys[:, 3] = (c * gx + s * gy) * DEG
        phys[:, 4] = (-s * gx + c * gy) * DEG
        phys[:, 5] = wb * DEG
        phys[:, 6] = c * self.b_h[0] + s * self.b_h[1] + bx
        phys[:, 7] = -s * self.b_h[0] + c * self.b_h[1] + by
        phys[:, 8] = self.b_h[2] + p.mag_bha_ut[2]
        phys[:, 9] = axial
        phys[:, 10] = torque
        phys[:, 11] = c * mx + s * my
        phys[:, 12] = -s * mx + c * my
        self.phys = {"values": phys, "wob": wob, "rpm": wb * 60 / TWO_PI, "s": lat["s"],
                     "a_axial": az, "n_impacts": lat["n_impacts"], "texture_wob_n": dw, "texture_torque_nm": dtq}
        counts = self.to_counts(phys)
        self._label(plant, t1, wob, wb, wtd, lat["s"])
        return counts

    def _texture(self, plant, wb: np.ndarray):
        """(unit-variance cutting-force fluctuation of the block's samples, the layer's
        rock.Texture), or None when the bit does not cut (above the rock or not turning).

        Shot noise of chip events (rock.Texture): per sample a Poisson number of chips
        at the rate blades * v / chip (v = |omega| * 2/3 * bit radius, the block's mean),
        each of a log-normal size (mean 1, sigma = brittleness), through a one-pole decay
        of time constant chip / v; normalised by the process's exact mean and variance.
        """
        p = self.p
        n = wb.size
        if p.texture_gain <= 0.0 or plant.depth_in_rock <= 0.0:
            self._tex_y = None
            return None
        w = float(np.abs(wb).sum()) / n
        if w < 0.5:                          # rad/s: the bit does not cut
            self._tex_y = None
            return None
        tex = plant.col.layers[plant.layer].cutting_texture()
        v = w * plant.p.bit_radius_m * 2.0 / 3.0
        lam = tex.chip_mm * 1e-3
        per_sample = self.blades * v / lam / p.fs_hz
        a = math.exp(-v / lam / p.fs_hz)
        sig = tex.brittleness
        rng = self.rng_tex
        k = rng.poisson(per_sample, n)
        x = k * rng.lognormal(-0.5 * sig * sig, sig, n)
        # x: mean m1, variance (E[k^2] E[A^2] - m1^2) with E[A^2] = exp(sig^2)
        m1 = per_sample
        var_x = (per_sample + per_sample * per_sample) * math.exp(sig * sig) - m1 * m1
        mean_y = m1 / (1.0 - a)
        y0 = mean_y if self._tex_y is None else self._tex_y
        y, zf = lfilter([1.0], [1.0, -a], x, zi=[a * y0])
        self._tex_y = float(y[-1])
        return (y - mean_y) / math.sqrt(var_x / (1.0 - a * a)), tex

    def to_counts(self, phys: np.ndarray) -> np.ndarray:
        """Engineering values (n, 13) -> int16 counts: scale error, bias, white noise,
        rounding, saturation at the rails."""
        x = phys * self.gain + self.bias + self.rng.standard_normal(phys.shape) * self.noise
        np.rint(x, out=x)
        np.clip(x, tx.ADC_MIN, tx.ADC_MAX, out=x)
        return x.astype(np.int16)

    def sample(self, plant, t: float | None = None) -> np.ndarray:
        """One sample (13,) int16 at the plant's current state (for a plant stepped at the
        sensor rate).  ``t`` defaults to ``plant.t``."""
        if plant.trace is None:
            raise RuntimeError("DownholeSensors.sample: call attach(plant) first")
        plant.trace.clear()
        plant.trace.append((plant.wob, plant.tob, plant.w_bit, plant.rev_bit, plant.x_bit, plant.v_bit,
                            plant.whirl, plant.w_td))
        tt = plant.t if t is None else t
        self.k = int(math.floor(tt * self.p.fs_hz + 1e-6)) - 1
        self.t_last = tt - 1.0 / self.p.fs_hz
        c = self.block(plant)
        return c[-1] if len(c) else self.to_counts(np.zeros((1, N_CH)))[0]

    # ------------------------------------------------------------------ labels
    def _label(self, plant, t: float, wob, wb, wtd, s) -> None:
        p = self.p
        n = len(wob)
        rpm = np.abs(wb) * 60 / TWO_PI
        wob_mean = float(wob.sum()) / n
        td_rpm = float(np.abs(wtd).sum()) / wtd.size * 60 / TWO_PI
        dt_blk = n / p.fs_hz
        # drilling: the WOB averaged over a quarter window (a bouncing bit lifts off for
        # whole blocks) is on bottom and the top drive turns
        a = min(1.0, 4.0 * dt_blk / p.window_s)
        self._wob_ema += a * (wob_mean - self._wob_ema)
        drilling = self._wob_ema > p.on_bottom_n and td_rpm > p.on_rpm
        self._drilling_s = self._drilling_s + dt_blk if drilling else 0.0
        nwin = max(1, int(round(p.window_s / dt_blk)))
        ring = self._ring
        if ring is None or ring.shape[0] != nwin:
            ring = self._ring = np.zeros((nwin, 7))
            self._nblk = 0
        ring[self._nblk % nwin] = (t, rpm.sum() / n, rpm.min(), rpm.max(), wob_mean, wob.min(), wob.max())
        self._nblk += 1
        b = ring if self._nblk >= nwin else ring[:self._nblk]
        nb = b.shape[0]
        tt = b[:, 0] - b[:, 0].sum() / nb
        den = float(tt @ tt)

        def detrended(mean, lo, hi):
            m = float(mean.sum()) / nb
            slope = float(tt @ (mean - m)) / den if den > 0 else 0.0
            tr = slope * tt
            return m, float((lo - tr).min()), float((hi - tr).max())
        rm, rlo, rhi = detrended(b[:, 1], b[:, 2], b[:, 3])
        wm, wlo, whi = detrended(b[:, 4], b[:, 5], b[:, 6])
        ssi_raw = (float(b[:, 3].max()) - float(b[:, 2].min())) / (2 * rm) if rm > 1e-9 else 0.0
        ssi = (rhi - rlo) / (2 * rm) if rm > 1e-9 else 0.0
        wob_ratio = max(0.0, wlo) / wm if wm > 1e-9 else 1.0
        settled = self._drilling_s >= p.window_s
        sev_ss = _level_of(ssi, *p.ssi_label) if settled else 0
        if settled and rlo <= 0.01 * rm and rm > p.on_rpm:
            sev_ss = 2                            # the bit stopped in the window
        sev_b = _level_of(wob_ratio, *p.wob_label, below=True) if settled else 0
        s_now = float(s.max())
        sev_w = _level_of(s_now, *p.whirl_label)
        sev = {"whirl": sev_w, "bounce": sev_b, "stick_slip": sev_ss}
        top = max(sev.values())
        cls = "none" if top == 0 else next(k for k in ("stick_slip", "whirl", "bounce") if sev[k] == top)
        inrock = plant.depth_in_rock > 0
        self.labels = {
            "t": t, "layer": plant.layer if inrock else -1,
            "formation": plant.col.layers[plant.layer].name if inrock else "above_rock",
            "dysfunction": cls, "whirl": sev_w, "bounce": sev_b, "stick_slip": sev_ss,
            "whirl_s": s_now, "ssi": ssi, "ssi_raw": ssi_raw, "wob_min_over_mean": wob_ratio,
            "wob_mean_n": wm, "rpm_mean": rm, "drilling": drilling,
        }

    def truth(self, plant=None, t: float | None = None) -> dict:
        """The labels of the last block: formation (layer index, -1 above the rock, and
        name), the dysfunction class (the most severe; ties: stick_slip, whirl, bounce)
        and each severity 0 none / 1 mild / 2 severe, with the physics behind them (orbit
        fraction, SSI detrended and raw, WOB min/mean, means)."""
        return dict(self.labels)


# ============================================================================ log
LABEL_COLS = ("layer", "dysfunction", "whirl", "bounce", "stick_slip")
DYS_CODES = {"none": 0, "whirl": 1, "bounce": 2, "stick_slip": 3}


class DownholeLog:
    """Samples and labels of a run, written as NPY (structured array) or CSV."""

    def __init__(self) -> None:
        self._t: list = []
        self._c: list = []
        self._l: list = []
        self.formations: dict[int, str] = {-1: "above_rock"}

    def add(self, times: np.ndarray, counts: np.ndarray, labels: dict) -> None:
        if len(times) == 0:
            return
        self._t.append(np.asarray(times, dtype=float))
        self._c.append(np.asarray(counts, dtype=np.int16))
        row = (labels.get("layer", -1), DYS_CODES[labels.get("dysfunction", "none")], labels.get("whirl", 0),
               labels.get("bounce", 0), labels.get("stick_slip", 0))
        self._l.append(np.tile(np.asarray(row, dtype=np.int8), (len(times), 1)))
        self.formations[labels.get("layer", -1)] = labels.get("formation", "?")

    def array(self) -> np.ndarray:
        dt = [("t", "f8")] + [(n, "i2") for n in CHANNEL_NAMES] + [(n, "i1") for n in LABEL_COLS]
        if not self._t:
            return np.zeros(0, dtype=dt)
        t = np.concatenate(self._t)
        c = np.concatenate(self._c)
        lab = np.concatenate(self._l)
        out = np.zeros(t.size, dtype=dt)
        out["t"] = t
        for i, n in enumerate(CHANNEL_NAMES):
            out[n] = c[:, i]
        for i, n in enumerate(LABEL_COLS):
            out[n] = lab[:, i]
        return out

    def write(self, path: str | Path) -> Path:
        """``.npy``: the structured array; ``.csv``: a header line (t, the 13 channels in
        counts, layer, formation, dysfunction, whirl, bounce, stick_slip severities 0-2)."""
        path = Path(path)
        a = self.array()
        if path.suffix == ".npy":
            np.save(path, a)
            return path
        inv = {v: k for k, v in DYS_CODES.items()}
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(("t",) + CHANNEL_NAMES + ("layer", "formation", "dysfunction", "whirl", "bounce",
                                                 "stick_slip"))
            for r in a:
                w.writerow([f"{r['t']:.4f}"] + [int(r[n]) for n in CHANNEL_NAMES]
                           + [int(r["layer"]), self.formations.get(int(r["layer"]), "?"),
                              inv[int(r["dysfunction"])], int(r["whirl"]), int(r["bounce"]), int(r["stick_slip"])])
        return path


def counts_to_units(counts: np.ndarray, full_scale=tx.FULL_SCALE_LAB) -> np.ndarray:
    """int16 counts (n, 13) -> engineering units (one count = full_scale / 32768)."""
    return np.asarray(counts, dtype=float) * (np.asarray(full_scale) / 32768.0)
