"""Close the thesis's identification loop on the HIL (section 4.1.4), end to end:

1. identification runs: ``rigloop hil run ident_<layer>`` for every layer of the
   default column (PRBS on a proportional WOB loop, at the layer's depth);
2. ``rigloop sysid`` per run: an FOPDT from the drawworks command to the WOB the
   controller measures, tagged with its operating point (depth in the column);
3. ``rigloop tune`` (SIMC) over all models -> ``wob_schedule.json`` for the firmware;
4. HIL runs of the default column: the scheduled controller against every single
   fixed gain the models suggest (and the hand-tuned default), compared on WOB IAE;
5. a set-point step (150 -> 160 N) on the HIL in one layer with the scheduled gains:
   measured overshoot against the overshoot tune predicted on that layer's model.

usage::

    python examples/gain_schedule.py OUT_DIR [--json]

Prints a report (and OUT_DIR/report.json): models, gains, IAE of each controller,
the improvement of the schedule over the best fixed gain, predicted vs measured
overshoot.  Everything runs lockstep with the CPython firmware; about 2-3 minutes.
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import io
import json
import sys
from pathlib import Path

from rigloop import schedule
from rigloop.cli import main as cli
from rigloop_hil import runner, scenario

LAYERS = ("soft_cement", "sandstone", "granular_cement", "limestone_tiles", "asphalt")
ROCK_TOP_TRAVEL_M = 0.06        # block travel where the bit tags the rock in the default scenario
DELAY_S = 0.06                  # known loop delay: one step + hold + the WOB estimate's 50 ms filter
MS_TARGET = 1.6                 # SIMC tau_c chosen per point for this Ms: equal robustness everywhere
MIN_FIT = 85.0                  # models below this validation fit are left out of the schedule


def _cli_json(args: list[str]) -> tuple[int, dict]:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cli(args)
    return rc, json.loads(buf.getvalue()) if buf.getvalue().strip() else {}


def _rows(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def identify(out: Path) -> list[Path]:
    models = []
    for layer in LAYERS:
        d = out / f"ident_{layer}"
        s = runner.run(scenario.load(f"ident_{layer}"), runner.Options(out=d, progress=False))
        rows = [r for r in _rows(d / "timeseries.csv") if r["seq"] == "8"]
        depth = sum(float(r["travel_m"]) for r in rows) / len(rows) - ROCK_TOP_TRAVEL_M
        n = s["ident_samples"]
        model = out / f"model_{layer}.json"
        rc, m = _cli_json(["sysid", str(d / "ident.csv"), "--time", "t_s", "--input", "vel_cmd_m_s",
                           "--output", "wob_n", "--model", "fopdt", "--detrend", "mean",
                           "--estimate", f"0:{n // 2}", "--validate", f"{n // 2}:",
                           "--operating-point", f"depth={depth:.4f}", "--out", str(model), "--json"]
                          + (["--delay", str(DELAY_S)] if DELAY_S else []))
        fit = m.get("fit_percent", 0.0)
        print(f"  {layer:16s} depth {depth:.3f} m: K {m.get('params', {}).get('K', 0):.4g} N/(m/s), "
              f"tau {m.get('params', {}).get('tau', 0):.3f} s, theta {m.get('params', {}).get('theta', 0):.3f} s,"
              f" validation fit {fit:.1f} %" + ("" if fit >= MIN_FIT else "  -> left out (poor fit)"),
              file=sys.stderr)
        if rc == 0 and fit >= MIN_FIT:
            models.append(model)
    return models


def run_column(sched_file: Path | None, out: Path, name: str) -> dict:
    sc = scenario.load("default")
    sc.schedule_file = str(sched_file) if sched_file else None
    return runner.run(sc, runner.Options(out=out / name, progress=False))


def fixed_schedule(point: dict, path: Path, tf_s: float = 0.05) -> Path:
    """A 'schedule' with the same gains everywhere: one fixed gain."""
    schedule.write(path, {"variable": "depth", "x": [0.0, 0.5], "kp": [point["kp"]] * 2,
                          "ki": [point["ki"]] * 2, "kd": [point["kd"]] * 2, "tf_s": [tf_s] * 2}, 0.01,
                   {"fixed_from": point["at"]})
    return path


STEP_N = 10.0   # N; small, so the loop stays near its operating point


def _fixed_gains(T, p):
    """tune.Gains holding point ``p``'s parallel gains (a PI: kc = kp, ti = kp/ki)."""
    return T.Gains(p["kp"], p["kp"] / p["ki"], 0.0, "series", p.get("tau_c") or 0.0, {}, [])


def step_test(sched_file: Path, layer: str, out: Path) -> float:
    """Measured overshoot (% of the step) of a 150 -> 160 N set-point step in ``layer``
    (the true WOB: the prediction is for the plant output, not the filtered estimate)."""
    sc = scenario.load(f"ident_{layer}")
    sc.program.ident = []
    sc.program.changes = [{"t": 30.0, "wob_n": 150.0 + STEP_N}]
    sc.duration_s = 45.0
    sc.schedule_file = str(sched_file)
    # a true step, as tune predicts it, and no ROP limit taking over (a linear test)
    sc.firmware = {"sequence.wob_ramp_n_s": 1e5, "limits.rop_max_m_s": 0.02}
    sc.program.rop_limit_m_s = 0.02
    runner.run(sc, runner.Options(out=out / f"step_{layer}", progress=False))
    rows = _rows(out / f"step_{layer}" / "timeseries.csv")
    w = [float(r["wob_n"]) for r in rows if 30.0 <= float(r["t_s"]) < 45.0]
    sel = {r["selected"] for r in rows if 30.0 <= float(r["t_s"]) < 45.0}
    if sel != {"1"}:
        print(f"  note: loops other than WOB drove during the step ({sorted(sel)}): not a linear test",
              file=sys.stderr)
    return max(0.0, (max(w) - 150.0 - STEP_N) / STEP_N * 100.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    out = a.out
    out.mkdir(parents=True, exist_ok=True)
    print("1-2. identification runs and sysid per layer", file=sys.stderr)
    models = identify(out)
    print("3. tune (SIMC) -> wob_schedule.json", file=sys.stderr)
    sched = out / "wob_schedule.json"
    rc, tune = _cli_json(["tune", *map(str, models), "--rule", "simc", "--ms-target", str(MS_TARGET),
                          "--schedule-out", str(sched), "--json"])
    if not sched.exists():
        print(f"tune wrote no schedule (exit {rc}): {json.dumps(tune)[:400]}", file=sys.stderr)
        return 1
    print("4. HIL runs of the default column", file=sys.stderr)
    results = {"scheduled": run_column(sched, out, "scheduled")}
    results["default_gains"] = run_column(None, out, "default_gains")
    for p in tune["points"]:
        f = fixed_schedule(p, out / f"fixed_{p['at']:.3f}.json")
        results[f"fixed_from_{p['at']:.3f}m"] = run_column(f, out, f"fixed_{p['at']:.3f}")
    table = {k: {"wob_iae": v["wob_iae"], "reached_target": v["reached_target"], "faults": v["faults"],
                 "twist_off": v["twist_off"], "time_s": v["sim_time_s"]} for k, v in results.items()}
    # a fixed gain competes only if it meets the same requirement (Ms <= 1.7) on every model
    from rigloop import tune as T
    mods = T.load_models(models)
    for p in tune["points"]:
        worst = max(T.check(m, _fixed_gains(T, p), 0.01, 0.05, 1.7)["ms"] or float("inf") for m in mods)
        table[f"fixed_from_{p['at']:.3f}m"]["worst_ms"] = round(worst, 3)
        table[f"fixed_from_{p['at']:.3f}m"]["robust"] = worst <= 1.7
    fixed = {k: v for k, v in table.items() if k != "scheduled" and v["reached_target"] and not v["faults"]
             and v.get("robust", True)}
    best = min(fixed, key=lambda k: fixed[k]["wob_iae"])
    sched_iae = table["scheduled"]["wob_iae"]
    gain = 100.0 * (1 - sched_iae / fixed[best]["wob_iae"])
    for k, v in table.items():
        print(f"  {k:24s} WOB IAE {v['wob_iae']:9.1f} N*s, reached {v['reached_target']}, faults "
              f"{[f['code'] for f in v['faults']]}" + (f", worst Ms over the models {v['worst_ms']}"
                                                      if "worst_ms" in v else ""), file=sys.stderr)
    print(f"  schedule vs best fixed ({best}): {gain:.1f} % lower IAE", file=sys.stderr)
    print("5. set-point step on the HIL vs tune's prediction", file=sys.stderr)
    soft = min(tune["points"], key=lambda p: p["at"])
    measured = step_test(sched, "soft_cement", out)
    rep = {"models": [str(m) for m in models], "tune": tune, "runs": table, "best_fixed": best,
           "scheduled_wob_iae": sched_iae, "best_fixed_wob_iae": fixed[best]["wob_iae"],
           "iae_improvement_pct": round(gain, 1),
           "step": {"layer": "soft_cement", "at": soft["at"], "predicted_overshoot_pct": soft["overshoot_pct"],
                    "measured_overshoot_pct": round(measured, 2)}}
    print(f"  soft cement: predicted overshoot {soft['overshoot_pct']:.1f} %, measured {measured:.1f} %",
          file=sys.stderr)
    (out / "report.json").write_text(json.dumps(rep, indent=1) + "\n")
    if a.json:
        print(json.dumps(rep, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
