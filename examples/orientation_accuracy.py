"""Accuracy of the MARG filter on simulated drill plans: the issue's criteria, measured.

    python examples/orientation_accuracy.py [--minutes 10] [--json]

A drill plan (``rigloop_hil.drillplan``) starts at 30 deg inclination and 45 deg
azimuth. It rotates at 150 rpm, slides at toolface 45, then rotates
again (a 0.5 deg slide at 10 deg/30 m: the transitions, not scored). It is simulated at 1 kHz with the default sensor errors: noise, biases and
vibration. ``rigloop orient``'s filter (the C build) runs with the declination given,
so the azimuth is true north like the truth. The script reports the RMSE of
inclination, azimuth and toolface against the plan's truth, over the rotating
stretches after the first 10 s:

- the plain run (interference 0): inclination ≤ 0.5 deg, toolface ≤ 2 deg,
  azimuth ≤ 1 deg;
- the same plan with the ``interference_10ut`` sensor set (10 uT of string and BHA
  magnetisation): inclination and toolface must change by less than 0.2 deg. Only
  the azimuth may suffer.

Exit 0 when every criterion holds, 1 otherwise. ``--json`` prints the figures.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from rigloop.downhole import marg
from rigloop.downhole import marg_c
from rigloop_hil import drillplan as D

CRITERIA = {"inclination_rmse_deg": 0.5, "toolface_rmse_deg": 2.0, "azimuth_rmse_deg": 1.0,
            "interference_change_deg": 0.2}


def plan(minutes: float) -> D.DrillPlan:
    # about 25 m/h: 'minutes' of drilling cover a few metres, so the lengths are in metres
    m = minutes * 25.0 / 60.0
    return (D.DrillPlan(azimuth_deg=45.0, inclination_deg=30.0, stand_m=0.0)
            .rotate(length_m=0.45 * m, rpm=150.0).slide(0.5, 45.0, dls_deg_30m=10.0)
            .rotate(length_m=0.45 * m, rpm=150.0))


def wrap(d):
    return (np.asarray(d) + 180.0) % 360.0 - 180.0


def evaluate(rec: D.DrillRecord, declination: float, settle_s: float = 10.0) -> dict:
    q, st, _ = marg_c.run(rec.t, rec.gyro, rec.acc, rec.mag, marg.MargSettings())
    est = marg_c.euler(q)
    est[:, 1] = (est[:, 1] + declination) % 360.0
    mode = np.asarray(rec.mode)
    sel = (mode == "rotate") & (rec.t > settle_s)
    rms = lambda d: float(np.sqrt(np.mean(np.square(d[sel]))))   # noqa: E731
    return {"samples_scored": int(sel.sum()), "samples": len(rec.t),
            "inclination_rmse_deg": round(rms(est[:, 0] - rec.inclination_deg), 4),
            "azimuth_rmse_deg": round(rms(wrap(est[:, 1] - rec.azimuth_deg)), 4),
            "toolface_rmse_deg": round(rms(wrap(est[:, 2] - rec.toolface_deg)), 4),
            "status_not_ok": int(np.sum(st != 0))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the plan in minutes of drilling")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    p = plan(a.minutes)
    dec = D.sensors_default().mag_declination_deg
    clean = evaluate(p.simulate(fs_hz=1000.0, sensors="default", seed=a.seed), dec)
    inter = evaluate(p.simulate(fs_hz=1000.0, sensors="interference_10ut", seed=a.seed), dec)
    d_inc = abs(inter["inclination_rmse_deg"] - clean["inclination_rmse_deg"])
    d_tf = abs(inter["toolface_rmse_deg"] - clean["toolface_rmse_deg"])
    checks = {
        "inclination_rmse": clean["inclination_rmse_deg"] <= CRITERIA["inclination_rmse_deg"],
        "toolface_rmse": clean["toolface_rmse_deg"] <= CRITERIA["toolface_rmse_deg"],
        "azimuth_rmse": clean["azimuth_rmse_deg"] <= CRITERIA["azimuth_rmse_deg"],
        "interference_inclination": d_inc < CRITERIA["interference_change_deg"],
        "interference_toolface": d_tf < CRITERIA["interference_change_deg"],
    }
    rep = {"plan": "inc 30, az 45: rotate 150 rpm, slide 0.5 deg at toolface 45, rotate", "fs_hz": 1000.0,
           "criteria": CRITERIA, "no_interference": clean, "interference_10ut": inter,
           "interference_change_deg": {"inclination": round(d_inc, 4), "toolface": round(d_tf, 4)},
           "checks": checks, "ok": all(checks.values())}
    if a.json:
        print(json.dumps(rep, indent=1))
    else:
        for name, r in (("no interference", clean), ("10 uT interference", inter)):
            print(f"{name:20s} RMSE while rotating: inclination {r['inclination_rmse_deg']:.3f} deg, "
                  f"azimuth {r['azimuth_rmse_deg']:.3f} deg, toolface {r['toolface_rmse_deg']:.3f} deg "
                  f"({r['samples_scored']} of {r['samples']} samples)")
        print(f"interference changes inclination RMSE by {d_inc:.3f} deg, toolface RMSE by {d_tf:.3f} deg")
        print("criteria: " + ", ".join(f"{k} {'ok' if v else 'FAILED'}" for k, v in checks.items()))
    return 0 if rep["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
