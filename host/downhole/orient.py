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
from rigloop.io import tables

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
    """The named columns of a CSV/Parquet file (or a CAN log, a WAV), or the indexed
    columns of an NPY array, as float64 arrays (through ``rigloop.io.tables``).

    Raises InputError naming the file and the column (missing ones: the available)."""
    try:
        return tables.read_table(path, cols).columns
    except tables.TableError as e:
        raise InputError(str(e)) from e


def orient(file: Path, gyro: str, acc: str, settings: M.MargSettings, *, mag: str | None = None,
           time_col: str | None = None, rate: float | None = None, gyro_unit: str = "rad/s",
           acc_unit: str = "m/s2", mag_unit: str = "uT", out: Path | None = None,
           declination: float = 0.0) -> dict:
    """Run the MARG filter over an IMU log and summarise it.

    Parameters
    ----------
    file : Path
        The log (any ``rigloop.io.tables`` format; NPY columns by index).
    gyro, acc, mag : str
        Three column names (indexes for NPY) separated by commas; ``mag`` None: no
        magnetometer columns are read (``settings.use_mag`` should then be false).
    settings : MargSettings
        The filter settings; checked here (``MargSettings.check``).
    time_col : str, optional
        Time column, s; else ``rate`` (Hz, > 0) spaces the samples uniformly.
    gyro_unit, acc_unit, mag_unit : str
        Keys of ``GYRO_UNITS`` (rad/s, deg/s), ``ACC_UNITS`` (m/s2, g), ``MAG_UNITS`` (uT, nT, T).
    out : Path, optional
        Write the per-sample CSV (t, q, angles in degrees) here; without it the summary's
        angle statistics use every ``STRIDE``-th sample.
    declination : float
        Degrees added to the azimuth (true north when non-zero).

    Returns the summary dict of ``rigloop orient --json``.  Raises InputError (bad
    columns, no time base, bad settings, unreadable file, no samples).
    """
    cols = _cols(gyro, "gyro") + _cols(acc, "acc")
    if mag:
        cols += _cols(mag, "mag")
    if time_col is not None:
        cols.append(time_col)
    elif not rate or rate <= 0:
        raise InputError("give --time COL or --rate HZ")
    s = settings
    try:
        s.check()
    except ValueError as e:
        raise InputError(str(e)) from e
    t0 = time.perf_counter()
    d = load(file, cols)
    n = len(next(iter(d.values())))
    if n == 0:
        raise InputError(f"{file}: no samples")
    g = np.column_stack([d[c] for c in cols[0:3]]) * GYRO_UNITS[gyro_unit]
    a = np.column_stack([d[c] for c in cols[3:6]]) * ACC_UNITS[acc_unit]
    m = np.column_stack([d[c] for c in cols[6:9]]) * MAG_UNITS[mag_unit] if mag else None
    if time_col is not None:
        t = d[time_col]
    else:
        assert rate is not None  # checked above: no --time means a --rate > 0
        t = np.arange(n) / rate
    # without --out the angles are only summarised: every STRIDE-th sample (and the last)
    stride = 1 if out is not None else STRIDE
    q, st, bias, ang, kernel = _filter(t, g, a, m, s, stride)
    if declination:
        ang[:, 1] = (ang[:, 1] + declination) % 360.0
    wall = time.perf_counter() - t0
    if out is not None:
        np.savetxt(str(out), np.column_stack([t, q, ang]), delimiter=",", fmt="%.6f",
                   header="t,qw,qx,qy,qz,inclination_deg,azimuth_deg,toolface_deg", comments="")
    r = {"file": str(file), "samples": n, "kernel": kernel,
         "azimuth_reference": "true north" if declination else "magnetic north"}
    r.update(_summary(t, q, st, bias, ang, s, stride, wall))
    order = ("file", "samples", "duration_s", "rate_hz", "frame", "kernel", "mag_used", "azimuth_reference",
             "status", "status_codes", "final", "inclination_deg", "azimuth_deg_circular_mean", "gyro_bias_rad_s",
             "wall_s", "realtime_factor")
    r = {k: r[k] for k in order}             # the JSON's key order
    r["out"] = str(out) if out else None
    return r


def _filter(t, g, a, m, s: M.MargSettings, stride: int) -> tuple:
    """(q (n, 4), status (n,), gyro bias (3,) rad/s, angles (k, 3) deg, kernel name): the C
    kernel, or the Python reference when there is no compiler.  The angles are those of
    every ``stride``-th sample, plus the last one when ``stride > 1``."""
    try:
        from rigloop.downhole import marg_c
        q, st, bias = marg_c.run(t, g, a, m, s)
        ang = marg_c.euler(q[::stride], s.frame == "ned")
        if stride > 1:
            ang = np.vstack([ang, marg_c.euler(q[-1:], s.frame == "ned")])
        return q, st, bias, ang, "c"
    except RuntimeError as e:            # no compiler: the reference, slowly
        print(f"rigloop orient: warning: {e}; using the Python reference filter (slow)", file=sys.stderr)
        f = M.MargFilter(s)
        q, st = M.run_filter(f, t, g, a, m)
        ang = np.array([M.euler_323(tuple(x), s.frame == "ned") for x in q[::stride]] +
                       ([M.euler_323(tuple(q[-1]), s.frame == "ned")] if stride > 1 else []))
        return q, st, np.array(f.bias), ang, "python"


def _circular_mean_deg(x) -> float | None:
    r = np.radians(x)
    return float(np.degrees(np.arctan2(np.sin(r).mean(), np.cos(r).mean())) % 360.0) if len(x) else None


def _summary(t, q, st, bias, ang, s: M.MargSettings, stride: int, wall: float) -> dict:
    """Duration, rate, status counts, final and mean angles of a filtered log."""
    counts_all = np.bincount(st.astype(np.int64) + 400, minlength=401)   # codes are -400..0
    codes = np.flatnonzero(counts_all) - 400
    counts = counts_all[codes + 400]
    finite_t = t[np.isfinite(t)]
    dur = float(finite_t.max() - finite_t.min()) if len(finite_t) > 1 else 0.0
    ok = (st[::stride] == M.OK) if stride > 1 else (st == M.OK)
    if stride > 1:
        ok = np.append(ok, st[-1] == M.OK)
    sel = ang[ok] if ok.any() else ang
    return {
        "duration_s": round(dur, 6),
        "rate_hz": round(float(1.0 / np.median(np.diff(finite_t))), 3) if len(finite_t) > 2 else None,
        "frame": s.frame, "mag_used": s.use_mag,
        "status": {M.CODES.get(int(c), str(int(c))): int(k) for c, k in zip(codes, counts)},
        "status_codes": {str(int(c)): int(k) for c, k in zip(codes, counts)},
        "final": {"q": [round(float(x), 6) for x in q[-1]], "inclination_deg": round(float(ang[-1, 0]), 3),
                  "azimuth_deg": round(float(ang[-1, 1]), 3), "toolface_deg": round(float(ang[-1, 2]), 3)},
        "inclination_deg": {"mean": round(float(sel[:, 0].mean()), 3), "min": round(float(sel[:, 0].min()), 3),
                            "max": round(float(sel[:, 0].max()), 3)},
        "azimuth_deg_circular_mean": _circular_mean_deg(sel[:, 1]),
        "gyro_bias_rad_s": [round(float(x), 6) for x in bias],
        "wall_s": round(wall, 4), "realtime_factor": round(dur / wall, 1) if wall > 0 and dur > 0 else None,
    }
