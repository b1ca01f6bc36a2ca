"""Compare drilling strategies on the same rock columns and seeds (``rigloop hil
evaluate``): the MSE auto-driller against fixed parameters and a brute-force optimum.

Strategies, each a closed-loop HIL run of the same scenario (column, seed, program
limits), with the rig controller firmware in the loop:

- ``fixed``: constant set points in the middle of the auto-driller's envelope (WOB
  and RPM halfway between their min and max), auto-driller off.
- ``optimiser``: the MSE step-test auto-driller, autonomous, surface data only
  (``AdUseDownhole`` 0, and no downhole results on the rig bus).
- ``optimiser_downhole``: the same with the whole downhole chain in the loop: the
  near-bit sensors -> shorthop_tx (features, classifier) -> EM short hop ->
  shorthop_rx -> MWD uplink (10 bit/s) -> surface decoder -> DownholeResult frames on
  the rig bus -> formation envelope table and mitigation table.
- ``brute_force``: the best constant WOB/RPM per layer, found by a grid of HIL runs
  (each grid point drills the whole column at constant set points; per layer the
  point with the least time in that layer wins, among points that drilled through it
  without a fault or twist-off), then one run that switches to each layer's winner
  when the reported bit depth passes the layer's top.

Every strategy's run has the downhole sensors' truth labels (``[downhole]``, with the
chain only for ``optimiser_downhole``), so time in dysfunction is measured the same
way for all four.  Metrics per strategy (``hil/report.py``): ``time_to_target_s``,
``mse_avg_pa``, ``dysfunction_s``, ``twist_offs``, ``reopt_s_mean``, ``rop_avg_m_per_h``.

Runs are independent: they go to worker processes (``workers``, default the CPU
count); results do not depend on the number of workers.
"""
from __future__ import annotations

import copy
import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .console import AutoDrill
from .downhole import DownholeConfig
from .scenario import Scenario, engineering_config

STRATEGIES = ("fixed", "optimiser", "optimiser_downhole", "brute_force")
GRID_N = (5, 4)          # brute-force grid: WOB and RPM levels spread over the envelope, ends included
KEYS = ("time_to_target_s", "mse_avg_pa", "dysfunction_s", "twist_offs", "reopt_s_mean", "rop_avg_m_per_h",
        "final_depth_m", "reached_target", "end_reason")


@dataclass
class Trace:
    """What the plot needs of a run, at 1 Hz: time, set points in force, hole depth, layer."""
    t: list = field(default_factory=list)
    wob_sp: list = field(default_factory=list)
    rpm_sp: list = field(default_factory=list)
    depth: list = field(default_factory=list)
    layer: list = field(default_factory=list)
    dys: list = field(default_factory=list)


def envelope(sc: Scenario) -> dict:
    """The auto-driller envelope of the scenario's rig (engineering units)."""
    return engineering_config(sc.plant_set, sc.firmware)["autodrill"]


def _base(sc: Scenario, name: str) -> Scenario:
    """A copy of ``sc`` for one evaluation run: its own name, ends when the sequence
    is done, no scripted set-point changes."""
    s = copy.deepcopy(sc)
    s.name = f"{sc.name}:{name}"
    s.stop_on_done = True
    s.program.changes = []
    s.program.depth_changes = []
    return s


def _with(sc: Scenario, name: str, chain: bool) -> Scenario:
    s = _base(sc, name)
    dh = copy.deepcopy(sc.downhole) if sc.downhole is not None else DownholeConfig()
    dh.enabled = True
    dh.chain = chain
    dh.log = False
    dh.events = []            # natural dysfunctions only: what the parameters cause
    s.downhole = dh
    return s


def strategy_scenario(sc: Scenario, strategy: str, per_layer: list | None = None) -> Scenario:
    """The scenario ``sc`` set up for ``strategy`` (``per_layer``: brute force's
    [(wob_n, rpm)] per layer)."""
    env = envelope(sc)
    mid = ((env["wob_min_n"] + env["wob_max_n"]) / 2, (env["rpm_min"] + env["rpm_max"]) / 2)
    if strategy in ("fixed", "optimiser", "optimiser_downhole"):
        # fixed stays in the middle of the envelope; the optimisers start there
        dh = strategy == "optimiser_downhole"
        s = _with(sc, strategy, chain=dh)
        s.program.wob_n, s.program.rpm = mid
        s.autodrill = None if strategy == "fixed" else AutoDrill("autonomous", dh, {})
        return s
    if strategy == "brute_force":
        if per_layer is None:
            raise ValueError("brute_force needs the per-layer optimum (run the grid first)")
        s = _with(sc, strategy, chain=False)
        s.autodrill = None
        s.program.wob_n, s.program.rpm = per_layer[0]
        s.program.depth_changes = [{"depth_m": top, "wob_n": w, "rpm": r}
                                   for top, (w, r) in zip(sc.rock.tops[1:], per_layer[1:])]
        return s
    raise ValueError(f"unknown strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}")


def grid_scenario(sc: Scenario, wob_n: float, rpm: float) -> Scenario:
    s = _base(sc, f"grid:{wob_n:g}N:{rpm:g}rpm")
    s.stall_s = 30.0                      # a point that cannot drill a layer: stop, it is not a candidate
    s.downhole = None                     # the grid needs times only: surface-only, fast
    s.autodrill = None
    s.program.wob_n, s.program.rpm = wob_n, rpm
    return s


def _run(sc: Scenario) -> tuple[dict, Trace]:
    from .runner import Options, Run
    r = Run(sc, Options(progress=False))
    s = r.run()
    a = r.log.arrays()
    tr = Trace()
    if len(r.log):
        step = max(1, int(round(1.0 / r.dt)))
        idx = np.arange(0, len(r.log), step)
        tr.t = a["t_s"][idx].round(2).tolist()
        tr.wob_sp = a["wob_sp_n"][idx].round(1).tolist()
        tr.rpm_sp = a["rpm_sp"][idx].round(1).tolist()
        tr.depth = a["hole_depth_m"][idx].round(5).tolist()
        tr.layer = a["layer"][idx].astype(int).tolist()
        tr.dys = a["dysfunction"][idx].astype(int).tolist()
    return s, tr


def _map(runs: list[Scenario], workers: int) -> list[tuple[dict, Trace]]:
    if workers <= 1 or len(runs) == 1:
        return [_run(s) for s in runs]
    with ProcessPoolExecutor(max_workers=min(workers, len(runs))) as ex:
        return list(ex.map(_run, runs))


def grid_points(sc: Scenario, n=GRID_N) -> list[tuple[float, float]]:
    """The brute-force grid: n[0] WOB levels x n[1] RPM levels, evenly over the
    auto-driller's envelope (ends included), so brute force searches the same space."""
    env = envelope(sc)
    wobs = np.linspace(env["wob_min_n"], env["wob_max_n"], n[0]).round(1)
    rpms = np.linspace(env["rpm_min"], env["rpm_max"], n[1]).round(1)
    return [(float(w), float(r)) for w in wobs for r in rpms]


def brute_force_grid(sc: Scenario, workers: int, n=GRID_N) -> dict:
    """Per layer, the grid point with the least time in the layer among runs that
    drilled through the layer (or reached the target in it) without a fault."""
    pts = grid_points(sc, n)
    res = _map([grid_scenario(sc, w, r) for w, r in pts], workers)
    names = [lay.name for lay in sc.rock.layers]
    bottoms = sc.rock.boundaries()
    tgt = sc.program.target_depth_m
    best: list = []
    table = []
    for i, name in enumerate(names):
        top = sc.rock.tops[i]
        if top >= tgt:
            best.append(best[-1] if best else pts[0])
            continue
        need = min(bottoms[i], tgt) - 0.001
        cands = []
        for (w, r), (s, _) in zip(pts, res):
            ok = (s["final_depth_m"] >= need and not s["twist_off"] and not s["faults"]
                  and name in s["time_per_layer_s"])
            table.append({"layer": name, "wob_n": w, "rpm": r, "time_s": s["time_per_layer_s"].get(name),
                          "usable": ok})
            if ok:
                cands.append((s["time_per_layer_s"][name], w, r))
        if not cands:
            raise RuntimeError(f"brute force: no grid point drilled through layer {name!r} without a fault")
        t, w, r = min(cands)
        best.append((w, r))
    return {"per_layer": best, "grid": table, "runs": len(pts)}


def evaluate(sc: Scenario, workers: int | None = None, strategies=STRATEGIES) -> dict:
    """All strategies on one scenario; returns {"scenario", "strategies": {name: metrics},
    "brute_force_grid", "traces"}."""
    workers = workers or os.cpu_count() or 1
    out: dict = {"scenario": sc.name, "column": [lay.name for lay in sc.rock.layers],
                 "tops_m": [round(x, 4) for x in sc.rock.tops], "target_depth_m": sc.program.target_depth_m,
                 "seed": sc.seed, "strategies": {}, "traces": {}}
    bf = None
    if "brute_force" in strategies:
        bf = brute_force_grid(sc, workers)
        out["brute_force_grid"] = {"per_layer": [{"layer": lay.name, "wob_n": w, "rpm": r}
                                                 for lay, (w, r) in zip(sc.rock.layers, bf["per_layer"])],
                                   "runs": bf["runs"]}
    names = [s for s in STRATEGIES if s in strategies]
    runs = [strategy_scenario(sc, n, bf["per_layer"] if bf else None) for n in names]
    for n, (s, tr) in zip(names, _map(runs, workers)):
        m = {k: s.get(k) for k in KEYS}
        m["autodrill"] = s.get("autodrill")
        m["faults"] = [f["name"] for f in s["faults"]]
        out["strategies"][n] = m
        out["traces"][n] = tr.__dict__
    f, od = out["strategies"].get("fixed"), out["strategies"].get("optimiser_downhole")
    o, b = out["strategies"].get("optimiser"), out["strategies"].get("brute_force")
    if f and od and o and b:
        out["checks"] = checks(f, o, od, b)
    return out


def checks(f: dict, o: dict, od: dict, b: dict) -> dict:
    """The pass/fail criteria for one column, on ``time_to_target_s`` (a run that
    never reaches the target counts as infinitely slow), ``twist_offs`` and
    ``dysfunction_s`` of the strategies' metrics (``f`` fixed, ``o`` optimiser,
    ``od`` optimiser_downhole, ``b`` brute_force):

    - ``at_least_20pct_faster_than_fixed``: optimiser_downhole takes <= 0.8 x the
      fixed set points' time;
    - ``within_10pct_of_brute_force``: it takes <= 1.1 x the brute-force optimum's;
    - ``no_twist_off``: it did not twist the pipe off;
    - ``less_dysfunction_than_optimiser``: it spent less time in dysfunction than
      the optimiser on surface data alone (None counts as 0 s).

    Also the figures ``faster_than_fixed_pct`` and ``vs_brute_force_pct`` (%,
    rounded to 0.1; None when the reference never reached the target)."""
    def t(x):
        v = x["time_to_target_s"]
        return math.inf if v is None else v
    return {
        "faster_than_fixed_pct": round(100 * (1 - t(od) / t(f)), 1) if math.isfinite(t(f)) else None,
        "vs_brute_force_pct": round(100 * (t(od) / t(b) - 1), 1) if math.isfinite(t(b)) else None,
        "at_least_20pct_faster_than_fixed": t(od) <= 0.8 * t(f),
        "within_10pct_of_brute_force": t(od) <= 1.1 * t(b),
        "no_twist_off": od["twist_offs"] == 0,
        "less_dysfunction_than_optimiser": (od["dysfunction_s"] or 0) < (o["dysfunction_s"] or 0),
    }


def criteria_met(checks: dict) -> bool:
    """All of :func:`checks`' pass/fail entries pass."""
    return all(v for v in checks.values() if isinstance(v, bool))


def plot(results: list[dict], path) -> None:
    """Thesis fig. 4.9 for each column: the WOB and RPM set points in force against
    time for every strategy, layers shaded (from the optimiser_downhole run)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n = len(results)
    fig, axs = plt.subplots(2 * n, 1, figsize=(11, 4.2 * n), squeeze=False)
    styles = {"fixed": ("0.5", "--"), "optimiser": ("tab:blue", "-"), "optimiser_downhole": ("tab:red", "-"),
              "brute_force": ("tab:green", ":")}
    for k, res in enumerate(results):
        aw, ar = axs[2 * k][0], axs[2 * k + 1][0]
        ref = res["traces"].get("optimiser_downhole") or next(iter(res["traces"].values()))
        t = np.asarray(ref["t"])
        lay = np.asarray(ref["layer"])
        colors = plt.cm.Pastel1(np.linspace(0, 1, max(len(res["column"]), 2)))
        for i, name in enumerate(res["column"]):
            m = lay == i
            if m.any():
                t0, t1 = t[np.flatnonzero(m)[0]], t[np.flatnonzero(m)[-1]]
                for ax in (aw, ar):
                    ax.axvspan(t0, t1, color=colors[i % len(colors)], alpha=0.6, lw=0)
                aw.text(t0, 1.0, " " + name, fontsize=7, va="top", transform=aw.get_xaxis_transform())
        for name, tr in res["traces"].items():
            c, ls = styles.get(name, ("k", "-"))
            tt = res["strategies"][name]["time_to_target_s"]
            lab = f"{name} ({tt:.0f} s)" if tt else f"{name} (target not reached)"
            aw.plot(tr["t"], tr["wob_sp"], color=c, ls=ls, lw=1.1, label=lab)
            ar.plot(tr["t"], tr["rpm_sp"], color=c, ls=ls, lw=1.1)
        aw.set_ylabel("WOB set point (N)")
        ar.set_ylabel("RPM set point")
        ar.set_xlabel("time (s); layers shaded as the optimiser with downhole data met them")
        aw.set_title(f"{res['scenario']}: selected WOB and RPM (thesis fig. 4.9)", fontsize=10)
        aw.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
