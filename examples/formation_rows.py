"""Drill-off check of the auto-driller's hard-rock rows (docs/autodrill.md, "Formation
envelope table"): how much a row that caps RPM costs and saves in hard rock.

Each column is 2 cm of sandstone, a hard bed (the HIL library's porcelain, 120 MPa,
3 cm; granite, 150 MPa, 2 cm) and 3 cm of sandstone: not one of the evaluation
columns.  Each runs closed loop with the whole downhole chain (the
``optimiser_downhole`` strategy of ``rigloop hil evaluate``) under three versions of
the hard rock's row:

- ``shipped``: the lab config's row (rigloop.firmware_tools.fwconfig.lab_autodrill);
- ``cap600``: start at 280 N / 600 rpm and never above 600 rpm (the HIL's onset of
  natural bounce);
- ``climb``: start at 280 N / 900 rpm, the step test free to climb to 1200 rpm.

``min_conf`` is lowered to 0.4 in every run: the classifier reports these rocks at
about 0.4, and a row that is never applied measures nothing.

usage::

    python examples/formation_rows.py [--json] [--workers N]

Prints, per column and row: the time in the hard bed, the time to target and the
time in dysfunction (truth labels).  About 2 minutes on 2 workers.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

from rigloop_hil import evaluate, runner, scenario

COLUMNS = {"porcelain": 0.03, "granite": 0.02}        # hard bed and its thickness, m
ROWS = {
    "shipped": None,
    "cap600": {"wob_start_n": 280.0, "rpm_start": 600.0, "rpm_max": 600.0},
    "climb": {"wob_start_n": 280.0, "rpm_start": 900.0},
}


def column(hard: str, thickness_m: float) -> scenario.Scenario:
    doc = {
        "name": f"drilloff_{hard}", "seed": 5, "plant_set": "lab", "duration_s": 900.0,
        "program": {"wob_n": 150.0, "rpm": 600.0, "rop_limit_m_s": 0.005, "torque_limit_nm": 2.5,
                    "wob_limit_n": 340.0, "target_depth_m": 0.05 + thickness_m},
        "rock": [{"name": "sandstone", "thickness_m": 0.02}, {"name": hard, "thickness_m": thickness_m},
                 {"name": "sandstone", "thickness_m": 0.03}],
    }
    return scenario.parse(doc, f"<drill-off {hard}>")


def run(args: tuple[str, str]) -> dict:
    hard, row = args
    sc = evaluate.strategy_scenario(column(hard, COLUMNS[hard]), "optimiser_downhole")
    sc.firmware = dict(sc.firmware, **{"autodrill.min_conf": 0.4})
    if ROWS[row] is not None:
        sc.firmware[f"autodrill.formations.{hard}"] = ROWS[row]
    r = runner.Run(sc, runner.Options(progress=False))
    s = r.run()
    a = r.log.arrays()
    in_bed = a["layer"] == 1
    return {"column": hard, "row": row, "hard_bed_s": round(float(in_bed.sum()) * r.dt, 2),
            "time_to_target_s": s["time_to_target_s"], "dysfunction_s": s["dysfunction_s"],
            "reached_target": s["reached_target"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    o = ap.parse_args(argv)
    jobs = [(h, r) for h in COLUMNS for r in ROWS]
    with ProcessPoolExecutor(max_workers=max(1, o.workers)) as ex:
        res = list(ex.map(run, jobs))
    if o.json:
        print(json.dumps(res, indent=1))
        return 0
    print(f"{'column':<10} {'row':<8} {'hard bed':>9} {'to target':>10} {'dysfunction':>12}")
    for x in res:
        print(f"{x['column']:<10} {x['row']:<8} {x['hard_bed_s']:>8.1f}s {x['time_to_target_s']:>9.1f}s "
              f"{x['dysfunction_s']:>11.2f}s" + ("" if x["reached_target"] else "  (target not reached)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
