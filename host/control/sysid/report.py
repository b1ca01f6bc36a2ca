"""What ``rigloop sysid`` shows of a :class:`~rigloop.control.sysid.pipeline.Result`:
the validation plots (PNG) and the human-readable summary."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from rigloop.control.sysid.pipeline import Result


def plot(res: Result, out: Path) -> None:
    """PNG: measured vs simulated (validation), residuals, ACF and CCF with 99 % bands, step response."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    d = res.doc
    fig = Figure(figsize=(12, 10), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots(3, 2)
    fp = d["fit_percent"]
    ax[0, 0].plot(res.t_val, res.y_val, lw=0.8, label="measured")
    ax[0, 0].plot(res.t_val, res.yhat_val, lw=0.8, label=f"simulated (fit {fp:.1f} %)" if fp is not None else "simulated")
    ax[0, 0].set(title=f"validation {d['validate_range'][0]}:{d['validate_range'][1]}, init {d['init']}",
                 xlabel="t [s]", ylabel=d["output"])
    ax[0, 0].legend(loc="best", fontsize=8)
    ax[0, 1].plot(np.arange(len(res.resid_val)), res.resid_val, lw=0.6)
    ax[0, 1].set(title=f"residuals ({d['residual_tests']['residual']})", xlabel="validation sample")
    rt = d["residual_tests"]
    band = rt.get("band", 0.0)
    w = rt.get("whiteness", {})
    if "values" in w:
        lg = np.arange(1, len(w["values"]) + 1)
        ax[1, 0].stem(lg, w["values"], basefmt=" ")
        ax[1, 0].axhspan(-band, band, color="0.85")
        ax[1, 0].set(title=f"residual ACF ({'pass' if w['pass'] else 'FAIL'}, p = {w['p_value']:.3g})",
                     xlabel="lag [samples]")
    ind = rt.get("independence", {})
    if "values" in ind:
        vals = ind["negative_lags"]["values"] + ind["values"]
        m = len(ind["values"]) - 1
        ax[1, 1].stem(np.arange(-len(ind["negative_lags"]["values"]), m + 1), vals, basefmt=" ")
        ax[1, 1].axhspan(-band, band, color="0.85")
        ax[1, 1].set(title=f"input-residual CCF ({'pass' if ind['pass'] else 'FAIL'}, p = {ind['p_value']:.3g})",
                     xlabel="lag [samples] (> 0: past inputs)")
    ax[2, 0].plot(res.step_t, res.step_y)
    ax[2, 0].set(title="unit step response of the model", xlabel="t [s]", ylabel=f"{d['output']} per unit input")
    ax[2, 0].grid(True, alpha=0.3)
    ax[2, 1].axis("off")
    ax[2, 1].text(0.0, 1.0, "\n".join(_summary_lines(d)[:24]), va="top", family="monospace", fontsize=8)
    fig.savefig(out, dpi=90)


def _fmt(v) -> str:
    if v is None:
        return "-"
    if isinstance(v, list):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return f"{v:.6g}"


def _summary_lines(d: dict) -> list:
    rs = d["resampling"]
    lines = [f"model {d['order']}: {d['structure']}",
             f"data: {d['n_samples']} samples, ts = {d['ts']:.6g} s, resampling: {rs['method']}",
             f"detrend: {d['detrend']}, init: {d['init']}"]
    for k, v in d["params"].items():
        lines.append(f"  {k:6s} = {_fmt(v)}  +- {_fmt(d['stderr'].get(k))}")
    if d["model"] == "arx":
        lines.append(f"  A = {_fmt(d['A'])}")
        lines.append(f"  B = {_fmt(d['B'])}")
    fp = d["fit_percent"]
    lines.append(f"fit (validation {d['validate_range'][0]}:{d['validate_range'][1]}): "
                 + (f"{fp:.2f} %" if fp is not None else "none (diverges)")
                 + (f"   estimation: {d['fit_percent_estimate']:.2f} %" if d["fit_percent_estimate"] is not None else ""))
    rt = d["residual_tests"]
    if "band" not in rt:
        return lines + [f"residual tests: {rt.get('note', 'none')}"]
    lines.append(f"residual tests ({rt['residual']}, N = {rt['n']}, {rt['lags']} lags, 99 %, band +-{rt['band']:.3g}):")
    for key, label in (("whiteness", "whiteness (ACF)"), ("independence", "input-residual (CCF)")):
        t = rt[key]
        if "p_value" in t:
            lines.append(f"  {label:22s} {'pass' if t['pass'] else 'FAIL'}  p = {t['p_value']:.3g}, worst lag "
                         f"{t['worst_lag']}: {t['worst_value']:+.3f}, {t['n_outside_band']} outside the band")
        else:
            lines.append(f"  {label:22s} {t.get('note', '')}")
    return lines


def print_human(d: dict, out=None) -> None:
    out = out or sys.stdout
    print(f"rigloop sysid: {d['file']}  ({d['input']} -> {d['output']})", file=out)
    for ln in _summary_lines(d):
        print("  " + ln, file=out)
    if "order_search" in d:
        s = d["order_search"]
        print(f"  order search ({len(s['candidates'])} candidates, ranked by AIC; best by MDL "
              f"[{s['best_mdl']['na']} {s['best_mdl']['nb']} {s['best_mdl']['nk']}]):", file=out)
        print("    na nb nk      fit %          AIC", file=out)
        for c in s["candidates"][:10]:
            fp = f"{c['fit_percent']:9.2f}" if c["fit_percent"] is not None else "        -"
            print(f"    {c['na']:2d} {c['nb']:2d} {c['nk']:2d}  {fp}  {c['aic']:11.2f}", file=out)
    for w in d["warnings"]:
        print(f"  warning: {w}", file=out)
