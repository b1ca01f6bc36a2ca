"""The thesis drill plan (2.2.6) through the kinematic simulator: rotate 90 ft, slide
until 15 deg are built at toolface 45, rotate 90 ft, hold; prints the segments and
connections, plots the 3D trajectory and the measurements to a PNG, optionally writes
the samples (NPY: t, gyro, acc, mag; CSV: plus the truth), and with ``--bench`` times
the generation of one hour at 1 kHz.

    python examples/drill_plan.py [--out drill_plan.png] [--fs 50] [--sensors default|ideal|interference_10ut]
                                  [--npy run.npy] [--csv run.csv] [--seed 1] [--bench]

The whole plan takes about 11 h of drilling time (slide at 11 m/h on the motor), so the
example samples at 50 Hz by default; the filter tests use 1 kHz on shorter plans.
"""
from __future__ import annotations

import argparse
import time

from rigloop_hil.drillplan import SENSOR_SETS, DrillPlan


def thesis_plan() -> DrillPlan:
    return DrillPlan().rotate(90).slide(15, 45).rotate(90).hold()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="drill_plan.png", help="PNG to write")
    ap.add_argument("--fs", type=float, default=50.0, help="sample rate (Hz)")
    ap.add_argument("--duration", type=float, default=None, help="simulated time (s); default: the plan + 10 min")
    ap.add_argument("--sensors", default="default", choices=tuple(SENSOR_SETS))
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--npy", default=None, help="also write t, gyro, acc, mag (.npy)")
    ap.add_argument("--csv", default=None, help="also write the samples with the truth (.csv)")
    ap.add_argument("--bench", action="store_true", help="time 1 h at 1 kHz and the gyro re-integration")
    a = ap.parse_args()

    plan = thesis_plan()
    if a.duration is None:
        a.duration = plan.phases(duration_s=1e9)[-2].t1 + 600.0     # end of the last rotate + 10 min hold
    t0 = time.perf_counter()
    rec = plan.simulate(a.duration, fs_hz=a.fs, sensors=a.sensors, seed=a.seed)
    dt = time.perf_counter() - t0
    print(f"{len(rec)} samples ({rec.t[-1] / 3600:.2f} h at {a.fs:g} Hz) in {dt:.2f} s")
    for s in rec.segments():
        print(f"  segment {s['segment']} {s['kind']:7s} t {s['t_start'] / 60:7.1f} .. {s['t_end'] / 60:7.1f} min"
              f"   MD {s['md_start']:7.2f} .. {s['md_end']:7.2f} m")
    for c in rec.connections():
        print(f"  connection at MD {c['md']:7.2f} m, t {c['t_start'] / 60:7.1f} min, {c['t_end'] - c['t_start']:.0f} s")
    print(f"  end: azimuth {rec.azimuth_deg[-1]:.2f} deg, inclination {rec.inclination_deg[-1]:.2f} deg, "
          f"position N {rec.pos_ned_m[-1, 0]:.2f} E {rec.pos_ned_m[-1, 1]:.2f} TVD {rec.pos_ned_m[-1, 2]:.2f} m")
    print(f"wrote {rec.plot(a.out)}")
    if a.npy:
        print(f"wrote {rec.to_npy(a.npy)}")
    if a.csv:
        print(f"wrote {rec.to_csv(a.csv)}")
    if a.bench:
        import numpy as np

        from rigloop_hil.drillplan import integrate_gyro, quat_conj, quat_mul
        t0 = time.perf_counter()
        big = plan.simulate(3600.0, fs_hz=1000.0, seed=a.seed)
        t1 = time.perf_counter()
        _ = big.toolface_deg
        t2 = time.perf_counter()
        q = integrate_gyro(big.q_true[0], big.gyro_true, big.fs_hz)
        t3 = time.perf_counter()
        d = quat_mul(quat_conj(q), big.q_true)
        err = np.degrees(2 * np.arctan2(np.linalg.norm(d[:, 1:], axis=1), np.abs(d[:, 0]))).max()
        print(f"bench: 1 h at 1 kHz ({len(big)} samples): generate {t1 - t0:.2f} s "
              f"({len(big) / (t1 - t0) / 1e6:.2f} M samples/s), Euler angles {t2 - t1:.2f} s, "
              f"gyro re-integration {t3 - t2:.2f} s (max error {err:.1e} deg)")


if __name__ == "__main__":
    main()
