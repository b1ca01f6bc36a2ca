"""What ``rigloop tune`` shows of its result: the human-readable table and the PNG of
loop gain, phase, |S| and the set-point step of every point."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rigloop.control.tune.loop import SETTLE_BAND, closed_loop_poles, freq_grid, make_loop, step_horizon, step_setpoint
from rigloop.control.tune.models import Model


def plot(res: dict, path: Path, models: list[Model] | None = None) -> None:
    """One PNG: |L| and phase of L, |S| with the Ms limit, and the set-point step
    of every point, overlaid."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    dt, tf_s = res["dt_s"], res["tf_s"]
    unit = res["unit"]
    for p, m in zip(res["points"], models or [_model_of(p, res) for p in res["points"]]):
        loop = make_loop(m, p["kp"], p["ki"], p["kd"], tf_s, dt)
        w = freq_grid(m, dt, 800, lo_factor=1e-2)
        L = loop.L(w)
        lab = f"{res['variable']} = {p['at']:g} {unit}" + ("" if p["ok"] else " (fails)")
        ax[0, 0].loglog(w, np.abs(L), label=lab)
        ax[1, 0].semilogx(w, np.degrees(np.unwrap(np.angle(L))), label=lab)
        ax[0, 1].loglog(w, np.abs(1 / (1 + L)), label=lab)
        poles = closed_loop_poles(loop)
        if np.max(np.abs(poles)) < 1:
            y = step_setpoint(loop, step_horizon(poles, dt, m))
            ax[1, 1].plot(np.arange(len(y)) * dt, y, label=lab)
    ax[0, 0].axhline(1, color="k", lw=0.5)
    ax[0, 0].set(title="loop gain |L|", xlabel="rad/s")
    ax[1, 0].axhline(-180, color="k", lw=0.5)
    ax[1, 0].set(title="loop phase (deg)", xlabel="rad/s")
    ax[0, 1].axhline(res["ms_max"], color="r", ls="--", lw=0.8, label=f"Ms max {res['ms_max']:g}")
    ax[0, 1].set(title="sensitivity |S|", xlabel="rad/s")
    ax[1, 1].axhline(1 + SETTLE_BAND, color="k", lw=0.4, ls=":")
    ax[1, 1].axhline(1 - SETTLE_BAND, color="k", lw=0.4, ls=":")
    ax[1, 1].set(title="set-point step on the model (y/r)", xlabel="s")
    for a in ax.flat:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=7)
    fig.suptitle(f"rigloop tune: {res['rule']} {res['controller'].upper()}, dt = {dt:g} s, tf = {tf_s:g} s "
                 "(discrete-time loop)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _model_of(p: dict, res: dict) -> Model:
    par = p["model"]["params"]
    return Model(p["model"]["file"], p["model"]["type"], par["K"], par.get("tau", par.get("tau1")),
                 par.get("tau2", 0.0), par["theta"], p["model"]["ts"], res["variable"], p["at"])


def _fmt(v, spec: str) -> str:
    return "inf" if v is None else format(v, spec)


def table(res: dict) -> str:
    """Human-readable report."""
    lines = [f"rule {res['rule']}, {res['controller'].upper()}; kc/ti/td in {res['form'].split('(from ')[1][:-1]}; "
             f"kp/ki/kd parallel, (m/s)/N; dt {res['dt_s']:g} s, tf {res['tf_s']:g} s",
             "margins: discrete-time loop at dt (ZOH, delay in whole samples); Pade continuous check in --json",
             f"{res['variable'] + ' [' + res['unit'] + ']':>12} {'kc':>10} {'ti_s':>7} {'td_s':>7} {'kp':>10} "
             f"{'ki':>10} {'kd':>10} {'tau_c':>7} {'GM':>6} {'PM':>6} {'Ms':>6} {'OS%':>6} {'ts_s':>7}  ok"]
    for p in res["points"]:
        lines.append(f"{p['at']:12g} {p['kc']:10.4g} {p['ti_s']:7.4g} {p['td_s']:7.4g} {p['kp']:10.4g} "
                     f"{p['ki']:10.4g} {p['kd']:10.4g} {p['tau_c']:7.4g} {_fmt(p['gm'], '6.2f')} "
                     f"{_fmt(p['pm_deg'], '6.1f')} {p['ms']:6.3f} {_fmt(p['overshoot_pct'], '6.1f')} "
                     f"{_fmt(p['settling_s'], '7.3f')}  {'yes' if p['ok'] else 'NO'}")
    for p in res["points"]:
        sa = p.get("step_actuated")
        if sa:
            lines.append(f"  {res['variable']} = {p['at']:g}: a {sa['step_n']:g} N set-point step through the "
                         f"slew limit and saturation ({sa['slew_m_s_per_step'] * 1e3:g} mm/s per period, "
                         f"+-{sa['u_max_m_s'] * 1e3:g} mm/s; limited "
                         f"{sa['limited_periods']} periods): overshoot {_fmt(sa['overshoot_pct'], '.1f')} %, "
                         + (f"settles in {sa['settling_s']:.3f} s" if sa["settling_s"] is not None
                            else "not settled within the simulated time"))
        for n in p["notes"] + ([] if p["ok"] else [p["why"]]):
            lines.append(f"  {res['variable']} = {p['at']:g}: {n}")
    rb = res.get("robust")
    if rb:
        lines.append(f"  robust breakpoints at {res['variable']} = {', '.join(f'{x:g}' for x in rb['at'])} "
                     f"{res['unit']}: the gains of {res['variable']} = {rb['from']:g} (worst Ms over every model "
                     f"{rb['worst_ms']:.3f})")
    lines.extend(f"  {n}" for n in res["notes"])
    return "\n".join(lines)
