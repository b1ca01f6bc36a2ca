"""The near-bit sub's 13 channels while the lab plant drills with whirl, then bit
bounce, then stick-slip injected; plots the channels and the truth labels to a PNG
and prints the sensor model's cost per sample.

The plant is driven directly (constant block feed and top-drive duty, no firmware):
about 135 N WOB and 560 rpm in the soft cement.

    python examples/downhole_signals.py [--out downhole_signals.png] [--log dh.npy] [--set lab|field]
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rigloop_hil import downhole as D  # noqa: E402
from rigloop_hil.params import field, lab  # noqa: E402
from rigloop_hil.plant import Plant  # noqa: E402
from rigloop_hil.rock import LIBRARY, Layer, RockColumn, thesis_sample  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="downhole_signals.png", help="PNG to write")
    ap.add_argument("--log", default=None, help="also write the samples and labels (.npy or .csv)")
    ap.add_argument("--set", default="lab", choices=("lab", "field"))
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    dt = 0.01
    if a.set == "lab":
        p = dataclasses.replace(lab(), standoff_m=0.002)
        col, feed, duty, dhp, fsc = thesis_sample(), 0.0025, 0.4, D.lab_downhole(), D.tx.FULL_SCALE_LAB
        ev = [D.Dysfunction("whirl", 6.0, 9.0, "mild"), D.Dysfunction("whirl", 9.0, 12.0, "severe"),
              D.Dysfunction("bounce", 14.0, 17.0, "mild"), D.Dysfunction("bounce", 17.0, 20.0, "severe"),
              D.Dysfunction("stick_slip", 22.0, 25.0, "severe")]
        dur = 27.0
    else:
        p = field()
        col = RockColumn([Layer("shale", 0.5, *LIBRARY["shale"]), Layer("sandstone", 5.0, *LIBRARY["sandstone"])])
        feed, duty, dhp, fsc = 0.01, 0.55, D.field_downhole(), D.tx.FULL_SCALE_FIELD
        ev = [D.Dysfunction("whirl", 40.0, 60.0, "severe"), D.Dysfunction("bounce", 70.0, 90.0, "severe"),
              D.Dysfunction("stick_slip", 100.0, 140.0, "severe")]
        dur = 150.0
    pl = Plant(p, col)
    dh = D.DownholeSensors(dhp, seed=a.seed, events=ev)
    dh.attach(pl)
    log = D.DownholeLog()
    wall_dh = wall_plant = 0.0
    nsamp = 0
    wob, rpm = [], []
    for _ in range(int(round(dur / dt))):
        dh.drive(pl, pl.t)
        t0 = time.perf_counter()
        pl.step(dt, feed, True, False, duty, True)
        t1 = time.perf_counter()
        c = dh.block(pl)
        wall_dh += time.perf_counter() - t1
        wall_plant += t1 - t0
        nsamp += len(c)
        log.add(dh.times, c, dh.labels)
        wob.append(dh.phys["wob"])
        rpm.append(dh.phys["rpm"])
        if pl.twisted_off:
            print(f"twist-off at t = {pl.t:.2f} s (pipe torque {pl.max_pipe_torque:.2f} N m)")
            break
    arr = log.array()
    print(f"max pipe torque {pl.max_pipe_torque:.2f} N m (twist-off at {p.twist_off_nm} N m)")
    print(f"{a.set}: {nsamp} samples of 13 channels at {dhp.fs_hz:.0f} Hz; sensor model "
          f"{wall_dh / nsamp * 1e6:.1f} us per sample (plant {wall_plant / nsamp * 1e6:.1f} us per sample "
          f"with its trace); wall impacts {dh.lat.impacts}")
    if a.log:
        print("wrote", log.write(a.log))
    t = arr["t"]
    x = np.stack([arr[n] for n in D.CHANNEL_NAMES], axis=1) * (np.asarray(fsc) / 32768)
    groups = [("acc (m/s2)", [0, 1, 2]), ("gyro (deg/s)", [3, 4, 5]), ("mag (uT)", [6, 7, 8]),
              ("WOB sub (N)", [9]), ("torque sub (N m)", [10]), ("bending (N m)", [11, 12])]
    fig, axs = plt.subplots(len(groups) + 2, 1, figsize=(12, 15), sharex=True)
    for ax, (title, chs) in zip(axs, groups):
        for ch in chs:
            ax.plot(t, x[:, ch], lw=0.3, label=D.CHANNEL_NAMES[ch])
        ax.set_ylabel(title, fontsize=8)
        ax.legend(loc="upper left", fontsize=7, ncol=3)
    ax = axs[len(groups)]
    ax.plot(t, np.concatenate(wob), lw=0.4, label="true WOB (N)")
    ax.plot(t, np.concatenate(rpm), lw=0.4, label="true bit rpm")
    ax.legend(loc="upper left", fontsize=7)
    ax = axs[-1]
    for k, off in (("whirl", 0.0), ("bounce", 0.05), ("stick_slip", 0.1)):
        ax.step(t, arr[k] + off, where="post", label=f"{k} severity")
    ax.set_yticks([0, 1, 2], ["none", "mild", "severe"])
    ax.set_xlabel("t (s)")
    ax.legend(loc="upper left", fontsize=7)
    for e in ev:
        for axx in axs:
            axx.axvspan(e.t, e.until, color={"whirl": "C0", "bounce": "C1", "stick_slip": "C2"}[e.kind],
                        alpha=0.06 if e.severity == "mild" else 0.12)
    fig.suptitle(f"near-bit sub, {a.set} set: injected " + ", ".join(f"{e.kind} {e.severity} {e.t:g}-{e.until:g} s"
                                                                    for e in ev), fontsize=9)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
