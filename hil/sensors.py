"""Rig sensors: what the rig I/O reads from the plant, with the imperfections of
real instruments and the faults a scenario injects.  Produces raw readings in the
units of the DBC (rig.dbc); packing into frames is :mod:`rigloop_hil.rigio`'s job.

- Load cell on the drawworks line: hook load + offset + drift (N/s) + Gaussian
  noise, quantised by a 24-bit ADC (``counts_per_n``), clipped at the rails with the
  ADC status OVER_RANGE / UNDER_RANGE.
- Laser on the travelling block: travel + noise, 0.1 mm resolution, valid flag.
- Optical tachometer on the top-drive shaft: one pulse per revolution; pulse times
  interpolated within the control period (µs), count and last period.
- Top drive: pipe torque (torque sub) + noise, motor current.
- E-stop input and the top/bottom limit switches.

Sensor faults (``SensorFault`` from the scenario, active for ``t..t+duration``):
``stuck`` (holds the value), ``dropout`` (no frame), ``spikes`` (adds
``magnitude`` with probability ``p`` per sample), ``out_of_range`` (the ADC's fault
code, an invalid laser, a torque at the sensor's rail, the tachometer's top period
code), ``offset`` (adds ``magnitude``), ``drift`` (load cell and torque sub: adds
``magnitude`` x (t - fault t), ``magnitude`` in N/s or N*m/s, growing for the whole
``duration``; when the fault ends the reading is true again, as after the cell is
re-zeroed).  The block laser has no drift, the tachometer has stuck, dropout and
out_of_range only (scenario.SENSOR_FAULT_SUPPORT).  Deterministic for a seed.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass

ADC_MAX = 8388607
ADC_MIN = -8388608
SENSORS = ("hook_load", "block", "tacho", "torque")


@dataclass
class SensorFault:
    kind: str           # stuck | dropout | spikes | out_of_range | offset | drift
    sensor: str         # hook_load | block | tacho | torque
    t: float
    duration: float = math.inf
    magnitude: float = 0.0
    p: float = 1.0

    def active(self, t: float) -> bool:
        return self.t <= t < self.t + self.duration


@dataclass
class SensorParams:
    hook_offset_n: float = 0.0
    hook_noise_n: float = 0.3
    hook_drift_n_s: float = 0.0
    counts_per_n: float = 0.0    # ADC counts per N; 0 = from the rig's load-cell calibration
    laser_noise_m: float = 0.00002
    torque_noise_nm: float = 0.01
    current_noise_a: float = 0.02


@dataclass
class Reading:
    hook_counts: int = 0
    hook_status: int = 0
    hook_ok: bool = True        # False: no frame this step (dropout)
    travel_m: float = 0.0
    laser_valid: int = 1
    block_ok: bool = True
    limit_top: int = 0
    limit_bottom: int = 0
    pulses: int = 0
    period_s: float = 0.0
    tacho_ok: bool = True
    torque_nm: float = 0.0
    current_a: float = 0.0
    torque_ok: bool = True
    estop: int = 0


class Sensors:
    def __init__(self, params: SensorParams, faults: list[SensorFault], seed: int, travel_max_m: float):
        if not params.counts_per_n > 0:
            raise ValueError("SensorParams.counts_per_n must be > 0 (the load cell's ADC counts per N)")
        self.p = params
        self.faults = faults
        self.rng = random.Random(seed)
        self.travel_max = travel_max_m
        self.r = Reading()
        self.pulses = 0
        self.last_pulse_t: float | None = None
        self.period = 0.0
        self.rev_prev: float | None = None
        self.estop = 0
        self._held: dict[str, Reading] = {}

    def _active(self, sensor: str, t: float) -> list[SensorFault]:
        return [f for f in self.faults if f.sensor == sensor and f.active(t)]

    def read(self, plant, t: float, dt: float) -> Reading:
        """Sample the plant at the end of the control period ending at ``t``."""
        p, rng, r = self.p, self.rng, self.r
        # ---- load cell ----
        hook = plant.tension + p.hook_offset_n + p.hook_drift_n_s * t + rng.gauss(0.0, p.hook_noise_n)
        status = 0
        r.hook_ok = True
        hook_faults = self._active("hook_load", t)
        for f in hook_faults:
            if f.kind == "spikes" and rng.random() < f.p:
                hook += f.magnitude
            elif f.kind == "offset":
                hook += f.magnitude
            elif f.kind == "drift":
                hook += f.magnitude * (t - f.t)
        counts = int(round(hook * p.counts_per_n))
        if counts >= ADC_MAX:
            counts, status = ADC_MAX, 1
        elif counts <= ADC_MIN:
            counts, status = ADC_MIN, 2
        for f in hook_faults:
            if f.kind == "stuck":
                counts = self._held.setdefault("hook", Reading(hook_counts=counts)).hook_counts
            elif f.kind == "dropout":
                r.hook_ok = False
            elif f.kind == "out_of_range":
                counts, status = ADC_MAX, 3
        if not any(f.kind == "stuck" for f in hook_faults):
            self._held.pop("hook", None)
        r.hook_counts, r.hook_status = counts, status
        # ---- laser ----
        travel = plant.x_blk + rng.gauss(0.0, p.laser_noise_m)
        r.laser_valid, r.block_ok = 1, True
        for f in self._active("block", t):
            if f.kind == "stuck":
                travel = self._held.setdefault("block", Reading(travel_m=travel)).travel_m
            elif f.kind == "dropout":
                r.block_ok = False
            elif f.kind == "out_of_range":
                r.laser_valid = 0
            elif f.kind == "spikes" and rng.random() < f.p:
                travel += f.magnitude
            elif f.kind == "offset":
                travel += f.magnitude
        r.travel_m = min(max(travel, 0.0), 1677.0)
        r.limit_top = 1 if plant.x_blk <= 0.001 else 0
        r.limit_bottom = 1 if plant.x_blk >= self.travel_max - 0.001 else 0
        # ---- tachometer: pulse at each whole revolution of the top-drive shaft ----
        rev = plant.rev_td
        if self.rev_prev is not None and rev > self.rev_prev:
            k0, k1 = math.floor(self.rev_prev), math.floor(rev)
            for k in range(k0 + 1, k1 + 1):
                tp = t - dt + dt * (k - self.rev_prev) / (rev - self.rev_prev)
                if self.last_pulse_t is not None:
                    self.period = tp - self.last_pulse_t
                self.last_pulse_t = tp
                self.pulses = (self.pulses + 1) & 0xFFFF
        self.rev_prev = rev
        r.tacho_ok = True
        pulses, period = self.pulses, self.period
        tacho_faults = self._active("tacho", t)
        for f in tacho_faults:
            if f.kind == "stuck":
                h = self._held.setdefault("tacho", Reading(pulses=pulses, period_s=period))
                pulses, period = h.pulses, h.period_s
            elif f.kind == "out_of_range":
                period = 16.777215          # the PulsePeriod field's top code: no valid period
            elif f.kind == "dropout":
                r.tacho_ok = False
        if not any(f.kind == "stuck" for f in tacho_faults):
            self._held.pop("tacho", None)
        r.pulses, r.period_s = pulses, min(period, 16.777215)
        # ---- top drive ----
        r.torque_nm = plant.pipe_torque + rng.gauss(0.0, p.torque_noise_nm)
        r.current_a = plant.current + rng.gauss(0.0, p.current_noise_a)
        r.torque_ok = True
        for f in self._active("torque", t):
            if f.kind == "stuck":
                r.torque_nm = self._held.setdefault("torque", Reading(torque_nm=r.torque_nm)).torque_nm
            elif f.kind == "dropout":
                r.torque_ok = False
            elif f.kind == "out_of_range":
                r.torque_nm = 83886.07
            elif f.kind == "spikes" and rng.random() < f.p:
                r.torque_nm += f.magnitude
            elif f.kind == "offset":
                r.torque_nm += f.magnitude
            elif f.kind == "drift":
                r.torque_nm += f.magnitude * (t - f.t)
        r.estop = self.estop
        return r
