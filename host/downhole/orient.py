"""``rigloop orient``: bit orientation (inclination, azimuth, toolface) from an IMU log
with the MARG complementary filter (``rigloop.downhole.marg``, run by its C build
``rigloop.downhole.marg_c``).

Input: CSV (header row; columns by name), Parquet (columns by name) or NPY (a 2-D
array; columns by index).  Units are converted on input: gyro rad/s or deg/s, acc
m/s2 or g, mag uT, nT or T.  Time from a column (seconds) or ``--rate``.

Output: ``--out OUT.csv`` with columns ``t, qw, qx, qy, qz, inclination_deg,
azimuth_deg, toolface_deg``; q maps sensor vectors to the earth frame chosen by
``--frame``.  The angles are always the drilling ones: inclination from vertical down,
azimuth from north towards east (magnetic, or true with ``--declination``), toolface
the 3-2-3 Euler angle about the tool axis (sensor z).  A summary (human, or
``--json``) gives the samples, status counts, final and mean angles, the gyro bias
estimate and the speed; without ``--out`` its angle statistics are taken over every
10th sample (the final angles are exact).

Bad input never gives NaN output: the filter reports each sample's status (see
``rigloop.downhole.marg``: negative or repeated timestamps, gaps over ``--big-dt`` with
re-initialisation, missing or saturated channels, magnetometer far from the field).
Exit codes: 0 ok; 2 bad input (missing file or column, wrong shape, bad option).
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from rigloop.downhole import marg as M

GYRO_UNITS = {"rad/s": 1.0, "deg/s": np.pi / 180.0}
STRIDE = 10              # summary statistics of the angles over every 10th sample when there is no --out
ACC_UNITS = {"m/s2": 1.0, "g": M.G}
MAG_UNITS = {"uT": 1.0, "nT": 1e-3, "T": 1e6}


class InputError(Exception):
    pass


def _cols(spec: str, what: str) -> list[str]:
    c = [x.strip() for x in spec.split(",")]
    if len(c) != 3 or not all(c):
        raise InputError(f"--{what} needs three columns separated by commas, got {spec!r}")
    return c


def load(path: Path, cols: list[str]) -> dict[str, np.ndarray]:
    """The named columns of a CSV/Parquet file, or the indexed columns of an NPY array,
    as float arrays."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    ext = path.suffix.lower()
    try:
        if ext == ".npy":
            a = np.load(str(path), allow_pickle=False)
            if a.ndim != 2:
                raise InputError(f"{path}: NPY must be a 2-D array (samples x columns), got shape {a.shape}")
            out = {}
            for c in cols:
                if not c.lstrip("-").isdigit():
                    raise InputError(f"{path}: NPY columns are given by index, got {c!r}")
                i = int(c)
                if not -a.shape[1] <= i < a.shape[1]:
                    raise InputError(f"{path}: column index {i} out of range (the array has {a.shape[1]} columns)")
                out[c] = a[:, i].astype(np.float64)
            return out
        if ext == ".parquet":
            import pyarrow.parquet as pq
            tab = pq.read_table(str(path))
            names = tab.column_names
            miss = [c for c in cols if c not in names]
            if miss:
                raise InputError(f"{path}: no column {', '.join(map(repr, miss))}; columns are {', '.join(names)}")
            return {c: tab.column(c).to_numpy(zero_copy_only=False).astype(np.float64) for c in cols}
        with path.open(errors="replace") as fh:
            head = [h.strip() for h in fh.readline().strip().split(",")]
        miss = [c for c in cols if c not in head]
        if miss:
            raise InputError(f"{path}: no column {', '.join(map(repr, miss))}; columns are {', '.join(head)}")
        # pyarrow's CSV reader: fast on hour-long logs; empty fields become NaN
        import pyarrow as pa
        import pyarrow.csv as pcsv
        tab = pcsv.read_csv(str(path), convert_options=pcsv.ConvertOptions(
            include_columns=list(dict.fromkeys(cols)), column_types={c: pa.float64() for c in cols}))
        return {c: tab.column(c).to_numpy(zero_copy_only=False).astype(np.float64) for c in cols}
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - any reader failure is bad input
        raise InputError(f"{path}: cannot read ({type(e).__name__}: {e})") from e


def settings_from(args) -> M.MargSettings:
    t = tuple(float(x) for x in args.thresholds.split(","))
    if len(t) != 2:
        raise InputError("--thresholds needs two numbers, e.g. 0.1,0.2")
    s = M.MargSettings(frame=args.frame, acc_gain=args.acc_gain, acc_gain_fixed=args.acc_gain_fixed,
                       mag_gain=args.mag_gain, adaptive=not args.no_adaptive, adaptive_thresholds=t,
                       lerp_threshold=args.lerp_threshold, use_mag=bool(args.mag) and not args.no_mag,
                       big_dt=args.big_dt, bias_estimation=not args.no_bias_estimation,
                       mag_ref_ut=args.mag_ref, acc_range=args.acc_range if args.acc_range else float("inf"),
                       sensor_radius_m=args.sensor_radius)
    try:
        s.check()
    except ValueError as e:
        raise InputError(str(e)) from e
    return s


def orient(args) -> dict:
    cols = _cols(args.gyro, "gyro") + _cols(args.acc, "acc")
    if args.mag:
        cols += _cols(args.mag, "mag")
    if args.time is not None:
        cols.append(args.time)
    elif not args.rate or args.rate <= 0:
        raise InputError("give --time COL or --rate HZ")
    s = settings_from(args)
    t0 = time.perf_counter()
    d = load(args.file, cols)
    n = len(next(iter(d.values())))
    if n == 0:
        raise InputError(f"{args.file}: no samples")
    g = np.column_stack([d[c] for c in cols[0:3]]) * GYRO_UNITS[args.gyro_unit]
    a = np.column_stack([d[c] for c in cols[3:6]]) * ACC_UNITS[args.acc_unit]
    m = np.column_stack([d[c] for c in cols[6:9]]) * MAG_UNITS[args.mag_unit] if args.mag else None
    t = d[args.time] if args.time is not None else np.arange(n) / args.rate
    kernel = "c"
    # without --out the angles are only summarised: every STRIDE-th sample (and the last)
    stride = 1 if args.out is not None else STRIDE
    try:
        from rigloop.downhole import marg_c
        q, st, bias = marg_c.run(t, g, a, m, s)
        ang = marg_c.euler(q[::stride], s.frame == "ned")
        if stride > 1:
            ang = np.vstack([ang, marg_c.euler(q[-1:], s.frame == "ned")])
    except RuntimeError as e:            # no compiler: the reference, slowly
        print(f"rigloop orient: warning: {e}; using the Python reference filter (slow)", file=sys.stderr)
        kernel = "python"
        f = M.MargFilter(s)
        q, st = M.run_filter(f, t, g, a, m)
        ang = np.array([M.euler_323(tuple(x), s.frame == "ned") for x in q[::stride]] +
                       ([M.euler_323(tuple(q[-1]), s.frame == "ned")] if stride > 1 else []))
        bias = np.array(f.bias)
    if args.declination:
        ang[:, 1] = (ang[:, 1] + args.declination) % 360.0
    wall = time.perf_counter() - t0
    if args.out is not None:
        out = np.column_stack([t, q, ang])
        np.savetxt(str(args.out), out, delimiter=",", fmt="%.6f",
                   header="t,qw,qx,qy,qz,inclination_deg,azimuth_deg,toolface_deg", comments="")
    counts_all = np.bincount(st.astype(np.int64) + 400, minlength=401)   # codes are -400..0
    codes = np.flatnonzero(counts_all) - 400
    counts = counts_all[codes + 400]
    finite_t = t[np.isfinite(t)]
    dur = float(finite_t.max() - finite_t.min()) if len(finite_t) > 1 else 0.0
    ok = (st[::stride] == M.OK) if stride > 1 else (st == M.OK)
    if stride > 1:
        ok = np.append(ok, st[-1] == M.OK)

    def circ(x):
        r = np.radians(x)
        return float(np.degrees(np.arctan2(np.sin(r).mean(), np.cos(r).mean())) % 360.0) if len(x) else None
    sel = ang[ok] if ok.any() else ang
    return {
        "file": str(args.file), "samples": n, "duration_s": round(dur, 6),
        "rate_hz": round(float(1.0 / np.median(np.diff(finite_t))), 3) if len(finite_t) > 2 else None,
        "frame": s.frame, "kernel": kernel, "mag_used": s.use_mag,
        "azimuth_reference": "true north" if args.declination else "magnetic north",
        "status": {M.CODES.get(int(c), str(int(c))): int(k) for c, k in zip(codes, counts)},
        "status_codes": {str(int(c)): int(k) for c, k in zip(codes, counts)},
        "final": {"q": [round(float(x), 6) for x in q[-1]], "inclination_deg": round(float(ang[-1, 0]), 3),
                  "azimuth_deg": round(float(ang[-1, 1]), 3), "toolface_deg": round(float(ang[-1, 2]), 3)},
        "inclination_deg": {"mean": round(float(sel[:, 0].mean()), 3), "min": round(float(sel[:, 0].min()), 3),
                            "max": round(float(sel[:, 0].max()), 3)},
        "azimuth_deg_circular_mean": circ(sel[:, 1]),
        "gyro_bias_rad_s": [round(float(x), 6) for x in bias],
        "wall_s": round(wall, 4), "realtime_factor": round(dur / wall, 1) if wall > 0 and dur > 0 else None,
        "out": str(args.out) if args.out else None,
    }
