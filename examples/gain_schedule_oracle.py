"""What the best possible WOB gain schedule could gain over the best single fixed gain
on the default rock column, found by direct search on the HIL itself (an oracle: it
knows the rig, which no identification does).

For every PI gain set of a grid around a centre (by default the best fixed gain of
``examples/gain_schedule.py``'s report), the default column is run lockstep with
the CPython firmware ``--seeds`` times and its WOB IAE taken per layer
(``gain_schedule.iae_parts``: hil/report.py's |set point - true WOB| over the DRILL
step).  Then:

- **oracle fixed**: the grid's set with the lowest mean column IAE;
- **oracle schedule**: per layer, the set with the lowest mean IAE *in that layer*,
  switched at the layer tops (a piecewise-constant schedule: two breakpoints 1 mm
  apart at each top, since the firmware interpolates linearly between breakpoints),
  its IAE estimated as the oracle fixed set's total plus the per-layer differences
  to each layer's best, and then measured by running that schedule on the same seeds.

The schedule's gain over the fixed gain is what a per-layer PI gain schedule from
the grid could reach on this column, whatever the identification and the tuning
rule.  No robustness requirement is applied to either (the search
is about IAE alone; ``worst_ms`` over the report's models is printed for each).

usage::

    python examples/gain_schedule_oracle.py OUT_DIR [--report GS_OUT/report.json]
        [--kp-factors 0.5,0.7,1,1.4] [--ti-factors 0.18,0.25,0.5,1,2] [--seeds N] [--jobs J]
        [--plant KEY=VALUE ...] [--json]

Prints a table and writes OUT_DIR/oracle.json.  About 15 s per run, so the default
grid (20 sets, 3 seeds: 60 runs + the 3 schedule runs) takes ~7 minutes on 2 cores.
Exit 2 on bad options or a report without the needed keys.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import gain_schedule as gs  # noqa: E402  (the example next to this one)
from rigloop.control import schedule  # noqa: E402
from rigloop.control import tune as T  # noqa: E402
from rigloop_hil import scenario  # noqa: E402

STEP_GAP_M = 0.001     # m: the two breakpoints at a layer top (firmware depth LSBs are far finer)
CENTRE = {"kp": 3.938e-4, "ki": 6.975e-4}   # the soft-cement SIMC point when no report is given


def _factors(text: str, flag: str) -> list[float]:
    """Comma-separated factors > 0, repeats dropped (order kept); ValueError otherwise."""
    try:
        f = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"{flag}: expected comma-separated numbers, got {text!r}") from None
    if not f or any(not v > 0 or v == float("inf") for v in f):
        raise ValueError(f"{flag}: factors must be finite and > 0, got {text!r}")
    return list(dict.fromkeys(f))


def grid(centre: dict, kp_f: list[float], ti_f: list[float]) -> list[dict]:
    """PI sets: kp = centre kp * a, Ti = centre Ti * b (ki = kp / Ti), kd = 0."""
    ti0 = centre["kp"] / centre["ki"]
    sets = [{"name": f"kp{a:g}_ti{b:g}", "kp": centre["kp"] * a, "ki": centre["kp"] * a / (ti0 * b), "kd": 0.0}
            for a in kp_f for b in ti_f]
    names = [g["name"] for g in sets]
    if len(set(names)) != len(names):     # the name is the run directory: two sets must not share one
        raise ValueError(f"factors too close to tell apart in the set names: {sorted(names)}")
    return sets


def piecewise_schedule(per_layer: dict, path: Path, tf_s: float = 0.05) -> Path:
    """Schedule file switching to ``per_layer[layer]`` gains at each layer's top of the
    default column (depth below the tag = column depth there); above the rock the
    first layer's gains."""
    tops = scenario.load("default").rock.tops
    x, sets = [], []
    for i, layer in enumerate(gs.LAYERS):
        g = per_layer[layer]
        if i > 0:
            x.append(tops[i] - STEP_GAP_M)
            sets.append(per_layer[gs.LAYERS[i - 1]])
        x.append(tops[i])
        sets.append(g)
    x.append(max(0.5, tops[-1] + 0.1))
    sets.append(sets[-1])
    schedule.write(path, {"variable": "depth", "x": x, "kp": [g["kp"] for g in sets],
                          "ki": [g["ki"] for g in sets], "kd": [g["kd"] for g in sets],
                          "tf_s": [tf_s] * len(x)}, 0.01,
                   {"oracle": {layer: per_layer[layer]["name"] for layer in gs.LAYERS}})
    return path


def _run(job: tuple[str, str, str, int, dict]) -> dict:
    """One default-column run (job: schedule file, out dir, run name ``<set>_s<seed>``,
    seed, plant overrides) -> {"name", "per_layer" (N*s, unrounded), "ideal" (iae_parts'
    perfect-tracker estimate), "bad" (faulted or short of the target), "total" (the
    run's WOB IAE)}."""
    sched, out, name, seed, plant = job
    s = gs.run_column(Path(sched), Path(out), name, seed, plant)
    parts = gs.iae_parts(Path(out) / name, ndigits=None)
    return {"name": name, "per_layer": parts["per_layer_n_s"], "ideal": parts["ideal_n_s"],
            "bad": not gs.run_ok(s), "total": s["wob_iae"]}


def run_all(jobs: list[tuple[str, str, str, int, dict]], n_jobs: int) -> list[dict]:
    if n_jobs <= 1:
        return [_run(j) for j in jobs]
    with ProcessPoolExecutor(n_jobs) as ex:
        return list(ex.map(_run, jobs))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", type=Path)
    ap.add_argument("--report", type=Path, help="gain_schedule.py's report.json: centre on its best fixed gain "
                    "and print each set's worst Ms over its models")
    ap.add_argument("--kp-factors", default="0.5,0.7,1,1.4")
    ap.add_argument("--ti-factors", default="0.18,0.25,0.5,1,2")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    gs.add_plant_arg(ap, " (on top of --report's own)")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    if a.seeds < 1 or a.jobs < 1:
        ap.error("--seeds and --jobs must be >= 1")
    try:
        kp_f, ti_f = _factors(a.kp_factors, "--kp-factors"), _factors(a.ti_factors, "--ti-factors")
        plant = gs.parse_plant(a.plant)
        grid(dict(CENTRE), kp_f, ti_f)    # clashing set names refused now, not after the runs
    except ValueError as e:
        ap.error(str(e))
    centre, models, dt_s, tf_s = dict(CENTRE), [], 0.01, 0.05   # the lab rig's period, fixed_schedule's Tf
    if a.report:
        try:
            rep = json.loads(a.report.read_text())
            best = rep["best_fixed"]
            plant = {**rep.get("plant", {}), **plant}
            points = rep["tune"]["points"]
            dt_s, tf_s = rep["tune"]["dt_s"], rep["tune"]["tf_s"]
            models = T.load_models([_model_path(Path(m), a.report) for m in rep["models"]])
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"gain_schedule_oracle: {a.report}: not a gain_schedule.py report ({e!r}); run "
                  f"examples/gain_schedule.py first or leave out --report", file=sys.stderr)
            return 2
        if not best.startswith("fixed_from_"):
            print(f"gain_schedule_oracle: {a.report}: the best fixed gain there is {best!r}, not a tuned point; "
                  f"leave out --report to centre on the default", file=sys.stderr)
            return 2
        at = float(best.removeprefix("fixed_from_").removesuffix("m"))
        p = min(points, key=lambda q: abs(q["at"] - at))
        centre = {"kp": p["kp"], "ki": p["ki"]}
    out = a.out
    out.mkdir(parents=True, exist_ok=True)
    sets = grid(centre, kp_f, ti_f)
    seeds = [s for _, s in gs.seed_runs("x", a.seeds)]
    print(f"grid: {len(sets)} PI sets around kp {centre['kp']:.4g} m/s/N, ki {centre['ki']:.4g} m/s/(N*s); "
          f"{a.seeds} seed(s), {a.jobs} job(s)" + (f", plant {plant}" if plant else ""), file=sys.stderr)
    jobs = []
    for g in sets:
        f = gs.fixed_schedule({"at": 0.0, **g}, out / f"{g['name']}.json", tf_s)
        jobs += [(str(f), str(out), f"{g['name']}_s{s}", s, plant) for s in seeds]
    by = collect(sets, run_all(jobs, a.jobs))
    ok = {k: e for k, e in by.items() if not e["bad"]}
    if not ok:
        print("every gain set faulted or missed the target", file=sys.stderr)
        return 1
    fixed = min(ok, key=lambda k: _mean(ok[k]["total"]))
    fixed_iae = _mean(ok[fixed]["total"])
    # per layer, the set with the lowest mean IAE there; above the rock the schedule
    # holds the first layer's gains (piecewise_schedule).  The estimate is the fixed
    # set's measured total plus the per-layer differences (unrounded parts), so it is
    # on the same footing as the totals it is compared with.
    winner, est = {}, fixed_iae
    for layer in gs.LAYERS:
        cand = {k: _mean(e["layers"][layer]) for k, e in ok.items() if layer in e["layers"]}
        winner[layer] = min(cand, key=cand.get) if cand else fixed     # a layer not reached: any gains
        est += cand.get(winner[layer], 0.0) - _mean(ok[fixed]["layers"].get(layer, [0.0]))
    first = ok[winner[gs.LAYERS[0]]]["layers"].get("above_rock", [0.0])
    est += _mean(first) - _mean(ok[fixed]["layers"].get("above_rock", [0.0]))
    per_layer = {layer: ok[winner[layer]]["set"] for layer in gs.LAYERS}
    for k, e in by.items():
        ms = T.worst_ms(e["set"]["kp"], e["set"]["ki"], 0.0, models, dt_s, tf_s) if models else None
        e["worst_ms"] = None if ms is None or not math.isfinite(ms) else round(ms, 3)   # None: unstable/no models
        wm = (f", worst Ms {e['worst_ms']:.2f}" if e["worst_ms"] is not None
              else ", unstable on a model" if models else "")
        print(f"  {k:14s} kp {e['set']['kp']:.3e} ki {e['set']['ki']:.3e}: IAE {_mean(e['total']):7.1f} N*s "
              f"(" + ", ".join(f"{n} {_mean(v):.1f}" for n, v in e["layers"].items()) + ")"
              + (" FAULT/NOT REACHED" if e["bad"] else "") + wm, file=sys.stderr)
    sched = piecewise_schedule(per_layer, out / "oracle_schedule.json", tf_s)
    sjobs = [(str(sched), str(out), f"oracle_schedule_s{s}", s, plant) for s in seeds]
    sres = collect([{"name": "oracle_schedule"}], run_all(sjobs, a.jobs))["oracle_schedule"]
    meas = _mean(sres["total"])
    ideal = _mean(ok[fixed]["ideal"])     # iae_parts' estimate of what a perfect tracker still has
    doc = {"plant": plant, "centre": centre, "seeds": seeds, "sets": {k: _row(e) for k, e in by.items()},
           "oracle_fixed": fixed, "oracle_fixed_wob_iae": round(fixed_iae, 2),
           "oracle_schedule": {layer: g["name"] for layer, g in per_layer.items()},
           "oracle_schedule_estimated_wob_iae": round(est, 2),
           "oracle_schedule_measured_wob_iae": round(meas, 2), "oracle_schedule_faulted": sres["bad"],
           "oracle_schedule_runs": _row(sres),
           "estimated_improvement_pct": round(100 * (1 - est / fixed_iae), 1),
           "measured_improvement_pct": round(100 * (1 - meas / fixed_iae), 1),
           "oracle_fixed_ideal_n_s": round(ideal, 2),
           "ideal_improvement_pct": round(100 * (1 - ideal / fixed_iae), 1),
           "loop_error_improvement_pct": (round(100 * (1 - (est - ideal) / (fixed_iae - ideal)), 1)
                                          if fixed_iae > ideal else None)}
    print(f"oracle fixed: {fixed} {fixed_iae:.1f} N*s; oracle schedule "
          + ", ".join(f"{n}={g['name']}" for n, g in per_layer.items())
          + f": estimated {est:.1f} N*s ({_lower(doc['estimated_improvement_pct'])}), measured {meas:.1f} N*s "
          f"({_lower(doc['measured_improvement_pct'])})" + (" FAULTED" if sres["bad"] else ""), file=sys.stderr)
    print(f"of the fixed gain's IAE, {ideal:.1f} N*s is the set-point ramp and the measurement bias "
          f"(gain_schedule.iae_parts): a perfect tracker would be {doc['ideal_improvement_pct']} % lower; of the "
          f"rest, the estimated oracle schedule removes {doc['loop_error_improvement_pct']} %", file=sys.stderr)
    (out / "oracle.json").write_text(json.dumps(doc, indent=1) + "\n")
    if a.json:
        print(json.dumps(doc, indent=1))
    return 0


def _mean(v: list[float]) -> float:
    return sum(v) / len(v)


def _lower(pct: float) -> str:
    return f"{pct} % lower" if pct >= 0 else f"{-pct} % higher"


def _model_path(m: Path, report: Path) -> Path:
    """A model file named in ``report``: as written, else next to the report (a
    report written with a relative OUT_DIR, read from another directory)."""
    return m if m.is_file() or not (report.parent / m.name).is_file() else report.parent / m.name


def collect(sets: list[dict], results: list[dict]) -> dict:
    """:func:`_run` results grouped per set: per-layer IAE lists, totals, iae_parts'
    ideal, and whether any seed faulted or missed the target."""
    by = {g["name"]: {"set": g, "layers": {}, "total": [], "ideal": [], "bad": False} for g in sets}
    for r in results:
        e = by[r["name"].rsplit("_s", 1)[0]]
        e["bad"] |= r["bad"]
        e["ideal"].append(r["ideal"])
        e["total"].append(r["total"])
        for layer, v in r["per_layer"].items():
            e["layers"].setdefault(layer, []).append(v)
    return by


def _row(e: dict) -> dict:
    row = {"wob_iae": round(_mean(e["total"]), 2), "wob_iae_runs": e["total"],
           "per_layer_n_s": {n: round(_mean(v), 2) for n, v in e["layers"].items()}, "faulted": e["bad"]}
    if "kp" in e["set"]:
        row = {"kp": e["set"]["kp"], "ki": e["set"]["ki"], **row, "worst_ms": e.get("worst_ms")}
    return row


if __name__ == "__main__":
    sys.exit(main())
