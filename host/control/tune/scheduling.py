"""From checked points to the WOB gain schedule: the most robust gain set for the
``--robust-at`` breakpoints, the engineering schedule (``fwconfig.schedule_to_firmware``
input), the gains the firmware format can hold and its rounding, and the schedule file
written through :mod:`rigloop.control.schedule` (the firmware's own validator).
"""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

from rigloop.control.tune.errors import TuneError
from rigloop.control.tune.loop import worst_ms
from rigloop.control.tune.models import VARIABLES, Model


def robust_gains(points: list[dict], models: list[Model], dt: float, tf_s: float,
                 ms_max: float) -> dict[str, Any]:
    """The tuned gain set that is most robust over *every* model: for each point's
    gains, the worst Ms (and stability) over all the models; the point with the
    smallest worst Ms wins.  Returns {"from": its operating point, "worst_ms",
    "kp", "ki", "kd", "tf_s"}.  Raises TuneError when no gain set meets the
    requirement on every model: then there are no gains to trust where no model is."""
    best: dict[str, Any] | None = None
    for p in points:
        worst = worst_ms(p["kp"], p["ki"], p["kd"], models, dt, tf_s)
        if best is None or worst < best["worst_ms"]:
            best = {"from": p["at"], "worst_ms": worst, **{k: p[k] for k in ("kp", "ki", "kd", "tf_s")}}
    assert best is not None   # run gives one point per model and load_models refuses none
    if best["worst_ms"] > ms_max:
        raise TuneError(f"--robust-at: no tuned gain set meets Ms <= {ms_max:g} on every model (the best "
                        f"reaches {best['worst_ms']:.3g}): give a smaller --ms-target or a larger --tau-c")
    return best


def schedule_eng(points: list[dict], variable: str, robust: dict[str, Any] | None = None,
                 robust_at: Sequence[float] = ()) -> tuple[dict, str | None]:
    """Engineering schedule (``fwconfig.schedule_to_firmware`` input) from the
    checked points, sorted by operating point, plus a breakpoint at each of
    ``robust_at`` holding the ``robust`` gains (see :func:`robust_gains`).  A
    single point is duplicated at x + 1 (m or N) because the firmware table needs
    two breakpoints; its gains are then constant everywhere (outside the table the
    end values hold)."""
    rows = [(p["at"], [p[k] for k in ("kp", "ki", "kd", "tf_s")]) for p in points]
    if robust_at:
        assert robust is not None   # robust_at needs the robust gains (run computes them when it is given)
        rows += [(x, [robust[k] for k in ("kp", "ki", "kd", "tf_s")]) for x in robust_at]
    rows.sort(key=lambda r: r[0])
    x = [r[0] for r in rows]
    cols = {k: [r[1][i] for r in rows] for i, k in enumerate(("kp", "ki", "kd", "tf_s"))}
    note = None
    if len(rows) == 1:
        x.append(x[0] + 1.0)
        for v in cols.values():
            v.append(v[0])
        note = (f"one operating point: duplicated at {variable} = {x[1]:g} {VARIABLES[variable]} "
                "(constant gains)")
    return {"variable": variable, "x": x, **cols}, note


def firmware_limits(dt: float, tf_s: float) -> dict:
    """Largest parallel gains the firmware format holds (SI): per-step gains from
    0.1 N to µm/s are 14-bit mantissas, so kp*1e5 < 2**14, ki*dt*1e5 < 2**14/2**8
    (the integral column keeps 8 fraction bits) and kd*1e5/(tf + dt) < 2**14."""
    return {"kp": 16384 / 1e5, "ki": 64 / 1e5 / dt, "kd": 16384 / 1e5 * (tf_s + dt)}


def _limit_error(points: list[dict], variable: str, dt: float, tf_s: float) -> str | None:
    lim = firmware_limits(dt, tf_s)
    for p in points:
        for k, unit in (("kp", "(m/s)/N"), ("ki", "(m/s)/(N*s)"), ("kd", "(m/s)*s/N")):
            if abs(p[k]) >= lim[k]:
                return (f"{variable} = {p['at']:g} ({p['model']['file']}): {k} = {p[k]:.4g} {unit} is more than the "
                        f"firmware format holds ({lim[k]:.4g} at dt = {dt:g} s). Either K = "
                        f"{p['model']['params']['K']:g} N/(m/s) is too small or in the wrong units (K must be "
                        "N per m/s), or theta is tiny and the rule asks for a very fast loop: a larger --tau-c "
                        "lowers the gains")
    return None


def quantisation(sched: dict, dt: float) -> tuple[dict, float]:
    """Firmware integers of ``sched`` and the largest relative error (%) of a gain
    rebuilt from them.  Raises TuneError when a gain does not fit the format."""
    from rigloop.firmware_tools import fwconfig
    try:
        fw = fwconfig.schedule_to_firmware(sched, dt)
    except ValueError as e:
        raise TuneError(f"the gains cannot be written for the firmware: {e}; check the model's K "
                        "(N per m/s)") from e
    worst = 0.0
    for i in range(len(sched["x"])):
        want = (sched["kp"][i] * 1e5, sched["ki"][i] * 1e5 * dt,
                sched["kd"][i] * 1e5 / (sched["tf_s"][i] + dt))
        got = (fw["kp"][i] / 2.0 ** fw["kp_shift"], fw["ki"][i] / 2.0 ** fw["ki_shift"],
               fw["kd"][i] / 2.0 ** fw["kd_shift"])
        for a, b in zip(want, got):
            if a:
                worst = max(worst, abs(b - a) / abs(a) * 100.0)
    return fw, worst


def source_of(res: dict, forced: bool) -> dict:
    """What goes into the schedule file's informational ``source``."""
    return {"tool": "rigloop tune", "rule": res["rule"], "controller": res["controller"], "form": res["form"],
            "tau_c_s": res["tau_c_s"], "tau_c_factor": res["tau_c_factor"], "ms_max": res["ms_max"],
            "tf_s": res["tf_s"], "dt_s": res["dt_s"], "all_ok": res["ok"], "forced": forced,
            "robust": res.get("robust"),
            "points": [{"at": p["at"], "file": p["model"]["file"], "model": p["model"]["type"],
                        "params": p["model"]["params"], "kp": p["kp"], "ki": p["ki"], "kd": p["kd"],
                        "ms": p["ms"], "ok": p["ok"]} for p in res["points"]]}


def write_schedule(path: Path, res: dict, forced: bool = False) -> dict:
    """Write the schedule file through ``rigloop.control.schedule.write`` (the firmware's
    own validator checks it before it is written)."""
    from rigloop.control import schedule
    try:
        return schedule.write(Path(path), res["schedule"], res["dt_s"], source_of(res, forced))
    except ValueError as e:
        raise TuneError(f"{path}: schedule refused: {e}") from e
    except OSError as e:
        raise TuneError(f"{path}: cannot write the schedule: {e.strerror or e}") from e
