"""Twist-off margins of the lab and field rigs, from the plant parameters
(``rigloop_hil.params``) and the firmware's torque trip (``fwconfig``).

Prints, per rig: the pipe rating, the drive's motor torque limit, the slip
coupling, the firmware trip; the torsional stiffness and inertias; the top drive's
kinetic energy at drilling and at top speed against the pipe's elastic energy at
its rating; the torque rise of a hard stall at speed (k_t * w) and the time it
takes from the trip to the rating; the fastest ramp of bit torque that the
firmware's trip plus dynamic braking survive without a coupling; and the top
drive's stopping time under dynamic braking.  docs/safety.md explains them.

    python examples/twist_off_margins.py [--json] [--set lab|field]

The survivable ramp comes from a two-inertia model of the torsion (top drive,
pipe spring-damper, bit) integrated here, not from the full plant:

- the bit torque ramps at R (N*m/s) from the trip level, the rig being in steady
  rotation at the drilling speed with the pipe carrying the trip torque;
- the bit resists with that torque while it turns and sticks (Karnopp) when it
  stops, holding up to it;
- the drive stays on (DC motor at the voltage that gives the drilling speed at
  the trip torque, with its current and torque limits) for the reaction time, 2
  control samples above the trip plus 1 period for the command to reach the drive
  (3 x 10 ms), then brakes dynamically through ``td_brake_ohm``;
- the ramp survives if the pipe torque stays below the rating until the top drive
  has stopped.  R_max is found by bisection (1 % in R).
"""
from __future__ import annotations

import argparse
import json
import math

from rigloop.firmware_tools import fwconfig
from rigloop_hil.params import PlantParams, field, lab

DRILL_RPM = {"lab": 600.0, "field": 120.0}        # the bundled scenarios' drilling speeds
PERIOD_S = 0.01                                   # the firmware's control period (both rigs)
TRIP_SAMPLES = 2                                  # samples above the trip before the firmware trips
BUS_PERIODS = 1                                   # periods for the command to reach the drive
RPM = 2 * math.pi / 60


def trip_nm(name: str) -> float:
    """The firmware's torque trip (N*m) of rig ``name`` (fwconfig engineering config)."""
    cfg = fwconfig.lab_rig() if name == "lab" else fwconfig.field_rig()
    return float(cfg["limits"]["torque_trip_nm"])


def motor_limit_nm(p: PlantParams) -> float:
    """The motor torque the drive allows: min(td_imax_a * ke, td_torque_limit_nm)."""
    t = p.td_imax_a * p.td_ke_v_s
    return min(t, p.td_torque_limit_nm) if p.td_torque_limit_nm > 0 else t


def braking_tau_s(p: PlantParams) -> float:
    """Time constant (s) of the top drive coasting under dynamic braking."""
    return p.td_inertia / (p.td_ke_v_s ** 2 / (p.td_r_ohm + p.td_brake_ohm) + p.td_damping)


def ramp_peak_nm(p: PlantParams, rate: float, w0: float, t_trip: float, t_react: float) -> float:
    """Peak pipe torque (N*m) of the two-inertia model (module docstring) for a bit
    torque ramping at ``rate`` N*m/s from ``t_trip`` with the rig at ``w0`` rad/s; the
    drive is switched off ``t_react`` s after the trip level is crossed."""
    kt, ct, ip, ib = p.string_kt, p.string_ct, p.td_inertia, p.bit_inertia
    ke, r = p.td_ke_v_s, p.td_r_ohm
    ilim = motor_limit_nm(p) / ke
    volt = ke * w0 + r * (t_trip + (p.td_damping + p.bit_damping) * w0) / ke
    h = min(2 * math.pi * math.sqrt(ib / kt) / 400, 2 * math.pi * math.sqrt(ip / kt) / 400, t_react / 30)
    wp = wb = w0
    th = (t_trip + p.bit_damping * w0) / kt
    peak, t = t_trip, 0.0
    t_end = t_react + 20 * braking_tau_s(p) + 10 * math.sqrt(ip / kt)
    stuck = False
    while t < t_end:
        if t < t_react:
            i = min(max((volt - ke * wp) / r, -ilim), ilim)
        else:
            i = -ke * wp / (r + p.td_brake_ohm)
        tp = kt * th + ct * (wp - wb)
        wp += h / ip * (ke * i - tp - p.td_damping * wp)
        tb = t_trip + rate * t                 # the bit's resisting torque
        tp = kt * (th + h * (wp - wb)) + ct * (wp - wb)
        if stuck:
            if abs(tp) > tb:
                stuck = False
        if not stuck:
            wb_new = wb + h / ib * (tp - math.copysign(tb, wb if wb != 0 else tp) - p.bit_damping * wb)
            if wb != 0 and wb_new * wb <= 0:
                wb_new, stuck = 0.0, True
            wb = wb_new
        th += h * (wp - wb)
        tp = abs(kt * th + ct * (wp - wb))
        peak = max(peak, tp)
        if peak >= p.twist_off_nm or (stuck and wp <= 0.0):
            break
        t += h
    return peak


def survivable_ramp(p: PlantParams, w0: float, t_trip: float, t_react: float) -> float:
    """The fastest bit-torque ramp (N*m/s) whose peak pipe torque stays below the
    rating (:func:`ramp_peak_nm`); inf if even a step does."""
    lo, hi = 1e-3 * p.twist_off_nm, 1e4 * p.twist_off_nm
    if ramp_peak_nm(p, hi, w0, t_trip, t_react) < p.twist_off_nm:
        return math.inf
    if ramp_peak_nm(p, lo, w0, t_trip, t_react) >= p.twist_off_nm:
        return 0.0
    while hi / lo > 1.01:
        mid = math.sqrt(lo * hi)
        if ramp_peak_nm(p, mid, w0, t_trip, t_react) < p.twist_off_nm:
            lo = mid
        else:
            hi = mid
    return lo


def margins(name: str) -> dict:
    """The figures of rig ``name`` (lab | field), SI units."""
    p = lab() if name == "lab" else field()
    trip = trip_nm(name)
    w_drill = DRILL_RPM[name] * RPM
    w_max = p.td_vmax_v / p.td_ke_v_s                     # no-load speed at full duty
    ke_drill = 0.5 * p.td_inertia * w_drill ** 2
    ke_max = 0.5 * p.td_inertia * w_max ** 2
    e_rating = p.twist_off_nm ** 2 / (2 * p.string_kt)
    rise = p.string_kt * w_drill
    t_react = (TRIP_SAMPLES + BUS_PERIODS) * PERIOD_S
    tau = braking_tau_s(p)
    r_max = survivable_ramp(p, w_drill, trip, t_react)
    return {
        "rig": name,
        "pipe_rating_nm": p.twist_off_nm,
        "drive_current_limit_torque_nm": round(p.td_imax_a * p.td_ke_v_s, 4),
        "drive_torque_limit_nm": p.td_torque_limit_nm or None,
        "motor_torque_limit_nm": round(motor_limit_nm(p), 4),
        "coupling_slip_nm": p.coupling_slip_nm or None,
        "firmware_trip_nm": trip,
        "string_kt_nm_rad": round(p.string_kt, 4),
        "td_inertia_kg_m2": p.td_inertia, "bit_inertia_kg_m2": p.bit_inertia,
        "bit_torsional_period_s": round(2 * math.pi * math.sqrt(p.bit_inertia / p.string_kt), 6),
        "td_torsional_period_s": round(2 * math.pi * math.sqrt(p.td_inertia / p.string_kt), 6),
        "drill_rpm": DRILL_RPM[name], "max_rpm": round(w_max / RPM, 1),
        "td_ke_drill_j": round(ke_drill, 4), "td_ke_max_j": round(ke_max, 4),
        "pipe_energy_at_rating_j": round(e_rating, 4),
        # the pipe torque that takes up the top drive's whole kinetic energy (bit stopped dead, drive off)
        "stall_torque_from_ke_drill_nm": round(math.sqrt(2 * p.string_kt * ke_drill), 4),
        "stall_torque_from_ke_max_nm": round(math.sqrt(2 * p.string_kt * ke_max), 4),
        "stall_rise_nm_s": round(rise, 3),
        "trip_to_rating_s": round((p.twist_off_nm - trip) / rise, 6),
        "reaction_s": t_react,
        "survivable_ramp_nm_s": None if math.isinf(r_max) else round(r_max, 4),
        "survivable_ramp_any": math.isinf(r_max),
        "braking_tau_s": round(tau, 4),
        "braking_stop_to_1rpm_s": round(tau * math.log(DRILL_RPM[name] / 1.0), 3),
    }


def _print(m: dict) -> None:
    u = "N*m"
    print(f"{m['rig']} rig")
    print(f"  pipe rating (twist-off)          {m['pipe_rating_nm']:g} {u}")
    print(f"  firmware torque trip             {m['firmware_trip_nm']:g} {u}")
    print(f"  drive current limit x ke         {m['drive_current_limit_torque_nm']:g} {u}")
    print(f"  drive torque limit               {m['drive_torque_limit_nm'] or 'none'}"
          f"{' ' + u if m['drive_torque_limit_nm'] else ''}  -> motor limited to {m['motor_torque_limit_nm']:g} {u}")
    print(f"  slip coupling                    {m['coupling_slip_nm'] or 'none (rigid)'}"
          f"{' ' + u if m['coupling_slip_nm'] else ''}")
    print(f"  torsional stiffness k_t          {m['string_kt_nm_rad']:g} {u}/rad")
    print(f"  inertias top drive / bit         {m['td_inertia_kg_m2']:g} / {m['bit_inertia_kg_m2']:g} kg*m^2 "
          f"(torsional periods {m['td_torsional_period_s'] * 1e3:.4g} / {m['bit_torsional_period_s'] * 1e3:.4g} ms)")
    print(f"  top-drive KE at {m['drill_rpm']:g} / {m['max_rpm']:g} rpm    {m['td_ke_drill_j']:g} / "
          f"{m['td_ke_max_j']:g} J")
    print(f"  pipe elastic energy at rating    {m['pipe_energy_at_rating_j']:g} J")
    print(f"  pipe torque absorbing that KE    {m['stall_torque_from_ke_drill_nm']:g} / "
          f"{m['stall_torque_from_ke_max_nm']:g} {u}")
    print(f"  hard-stall torque rise k_t*w     {m['stall_rise_nm_s']:g} {u}/s at {m['drill_rpm']:g} rpm")
    print(f"  trip -> rating at that rise      {m['trip_to_rating_s'] * 1e3:.4g} ms "
          f"(firmware reaction {m['reaction_s'] * 1e3:g} ms)")
    ramp = "any (even a step)" if m["survivable_ramp_any"] else f"{m['survivable_ramp_nm_s']:g} {u}/s"
    print(f"  survivable bit-torque ramp       {ramp} (trip + dynamic braking, no coupling)")
    print(f"  dynamic-braking time constant    {m['braking_tau_s']:g} s; {m['drill_rpm']:g} rpm -> 1 rpm in "
          f"{m['braking_stop_to_1rpm_s']:g} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", action="store_true", help="print the figures as JSON")
    ap.add_argument("--set", choices=("lab", "field"), action="append",
                    help="only this rig (repeatable; default both)")
    a = ap.parse_args()
    out = [margins(n) for n in (a.set or ["lab", "field"])]
    if a.json:
        print(json.dumps(out, indent=1))
        return
    for m in out:
        _print(m)


if __name__ == "__main__":
    main()
