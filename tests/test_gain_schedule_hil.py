"""examples/gain_schedule.py's building blocks on the HIL: the set-point step that
``rigloop tune --step-n`` predicts on an identified model agrees with the HIL's
(the issue asks for agreement within 20 %), and the split of a run's WOB IAE into
the parts no gain changes.  One identification run and one step run in soft
cement, and one (short) step run in asphalt on a stiff line: about 15 s.  Also examples/gain_schedule_oracle.py's grid, its
piecewise-constant schedule (through the firmware's GainSchedule) and its
bookkeeping on synthetic run results (no HIL runs)."""
from __future__ import annotations

import csv
import importlib.util
import io
import json
import contextlib
from pathlib import Path

import pytest

from rigloop import cli

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "gain_schedule.py"
ORACLE = EXAMPLE.with_name("gain_schedule_oracle.py")


def _load(path: Path):
    """An example script as a module (examples/ is not a package)."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def ex():
    return _load(EXAMPLE)


@pytest.mark.slow
def test_predicted_step_overshoot_agrees_with_the_hil(ex, tmp_path):
    model, m, rc = ex.identify_layer(tmp_path, "soft_cement")
    assert rc == 0 and m["fit_percent"] >= ex.MIN_FIT
    assert 1.5e4 < m["params"]["K"] / m["params"]["tau"] < 2.2e4       # the line: ~18 kN/m near the top
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert cli.main(["tune", str(model), "--ms-target", str(ex.MS_TARGET), "--json"]) == 0
    p = json.loads(buf.getvalue())["points"][0]
    r = ex.compare_step(model, p, "soft_cement", tmp_path)
    assert r["same_gains"] and r["other_loops"] == [] and r["repeats"] == ex.STEP_REPEATS
    got, pred, lin = (r["measured_overshoot_reported_pct"], r["predicted_overshoot_pct"],
                      r["predicted_linear_overshoot_pct"])
    assert got > 3.0                                    # a real overshoot, not noise
    assert r["agreement_pct"] <= 20.0, r
    assert abs(lin - got) > abs(pred - got) + 2.0       # the slew limit is what makes them agree


def _write_run(path: Path, rows: list[dict]) -> None:
    path.mkdir(parents=True, exist_ok=True)
    with open(path / "timeseries.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def test_iae_parts_match_an_ideal_loop_with_a_lagging_measurement(ex, tmp_path):
    """A loop that tracks its reference perfectly, constructed: the measured WOB
    follows the set-point ramp from 10 N at the rig's rate and then holds 150 N
    exactly.  The true WOB leads it by the estimate filter's lag during the ramp
    (true = measured + L * d(measured)/dt) and sits 0.2 N above it in layer 0 and
    0.1 N below it in layer 1 (the measurement bias).  iae_parts' ideal estimate
    must be this loop's actual IAE, and must not exceed it: it is meant as what a
    perfect tracker still has, and an over-count would overstate the floor."""
    dt, rate, lag = 0.01, ex.RAMP_N_S, ex.HOOK_LAG_S
    rows = []
    for k in range(2000):
        t = k * dt
        layer = 0 if t < 10 else 1
        ramping = 10.0 + rate * t < 150.0
        meas = 10.0 + rate * t if ramping else 150.0
        true = meas + (rate * lag if ramping else 0.0) + (0.2 if layer == 0 else -0.1)
        rows.append({"t_s": f"{t:.2f}", "wob_n": true, "wob_meas_n": meas, "wob_sp_n": 150.0, "layer": layer,
                     "seq": 5, "state": 2, "selected": 1})
    rows.append(dict(rows[-1], seq=6))                  # pulled off: not DRILL, not counted
    _write_run(tmp_path / "run", rows)
    parts = ex.iae_parts(tmp_path / "run")
    actual = sum(abs(r["wob_sp_n"] - r["wob_n"]) * dt for r in rows[:-1])
    assert parts["ideal_n_s"] == pytest.approx(actual, abs=1.0)
    assert parts["ideal_n_s"] <= actual + 0.2
    assert parts["bias_signed_n"] == {"soft_cement": pytest.approx(-0.2), "sandstone": pytest.approx(0.1)}
    assert parts["measurement_bias_n_s"] == pytest.approx(0.2 * (10 - 1.4) + 0.1 * 10, abs=0.05)
    assert parts["ramp_n_s"] == pytest.approx((140.0 - rate * lag) ** 2 / (2 * rate), abs=0.2)
    assert parts["per_layer_n_s"]["sandstone"] == pytest.approx(0.1 * 10, abs=0.05)


def test_iae_parts_leave_out_time_another_loop_drove(ex, tmp_path):
    """The bias counts only while the WOB loop drives: the same run with layer 1
    torque-limited (selected = 3) has no bias there."""
    rows = []
    for k in range(2000):
        t = k * 0.01
        layer = 0 if t < 10 else 1
        rows.append({"t_s": f"{t:.2f}", "wob_n": 150.3, "wob_meas_n": 150.0, "wob_sp_n": 150.0, "layer": layer,
                     "seq": 5, "state": 2, "selected": 1 if layer == 0 else 3})
    _write_run(tmp_path / "run", rows)
    parts = ex.iae_parts(tmp_path / "run")
    assert parts["bias_signed_n"] == {"soft_cement": pytest.approx(-0.3)}
    assert parts["measurement_bias_n_s"] == pytest.approx(0.3 * 10, abs=0.05)


@pytest.fixture(scope="module")
def oracle():
    return _load(ORACLE)


def test_oracle_grid_scales_kp_and_ti(oracle):
    sets = oracle.grid({"kp": 4e-4, "ki": 8e-4}, [0.5, 2.0], [1.0, 4.0])
    assert [s["name"] for s in sets] == ["kp0.5_ti1", "kp0.5_ti4", "kp2_ti1", "kp2_ti4"]
    for s, (a, b) in zip(sets, [(0.5, 1), (0.5, 4), (2, 1), (2, 4)]):
        assert s["kp"] == pytest.approx(4e-4 * a)
        assert s["kp"] / s["ki"] == pytest.approx(0.5 * b)          # Ti = kp / ki, centre Ti 0.5 s
        assert s["kd"] == 0.0


def test_oracle_schedule_holds_each_layers_gains_inside_the_layer(oracle, tmp_path):
    """The piecewise-constant schedule, read back through the firmware's validator
    and run by the firmware's GainSchedule: in the middle of every layer of the
    default column the interpolated gains are exactly that layer's, and they change
    only within STEP_GAP_M above each top."""
    from gainsched import GainSchedule
    from rigloop.control import schedule
    from rigloop_hil import scenario
    sets = oracle.grid({"kp": 4e-4, "ki": 8e-4}, [0.5, 1.0, 1.4, 2.0, 0.7], [1.0])
    per = dict(zip(("soft_cement", "sandstone", "granular_cement", "limestone_tiles", "asphalt"), sets))
    sched = GainSchedule(schedule.read(oracle.piecewise_schedule(per, tmp_path / "o.json")))
    tops = scenario.load("default").rock.tops
    ends = tops[1:] + [tops[-1] + 0.05]

    def gains_at(depth_m):
        sched.locate(int(round(depth_m * 1e4)))                     # firmware depth: 0.1 mm
        return (sched._col(sched.kp) * 2.0 ** -sched.kp_s, sched._col(sched.ki) * 2.0 ** -sched.ki_s)

    kp0, ki0 = gains_at((tops[0] + ends[0]) / 2)
    for (layer, g), top, end in zip(per.items(), tops, ends):
        for d in (top + 0.0002, (top + end) / 2, end - oracle.STEP_GAP_M - 0.0002):
            kp, ki = gains_at(d)
            assert kp / g["kp"] == pytest.approx(kp0 / per["soft_cement"]["kp"], rel=2e-3), (layer, d)
            assert ki / g["ki"] == pytest.approx(ki0 / per["soft_cement"]["ki"], rel=2e-3), (layer, d)


def test_oracle_picks_per_layer_minima_and_drops_faulted_sets(oracle, tmp_path, monkeypatch):
    """main()'s bookkeeping on synthetic run results (the HIL runs replaced): the
    oracle fixed set is the lowest mean total among sets that never faulted; the
    schedule takes each layer's lowest mean, and above the rock the first layer's
    winner's value (the gains the schedule holds there); the improvements follow."""
    layers = ("soft_cement", "sandstone", "granular_cement", "limestone_tiles", "asphalt")
    # set name -> per-layer IAE (same on every seed)
    table = {"kp0.5_ti1": dict(above_rock=9.0, soft_cement=100.0, sandstone=20.0, granular_cement=8.0,
                               limestone_tiles=20.0, asphalt=30.0),
             "kp1_ti1": dict(above_rock=7.0, soft_cement=104.0, sandstone=15.0, granular_cement=9.0,
                             limestone_tiles=18.0, asphalt=20.0),
             "kp2_ti1": dict(above_rock=1.0, soft_cement=50.0, sandstone=1.0, granular_cement=1.0,
                             limestone_tiles=1.0, asphalt=1.0)}       # best everywhere, but it faults
    measured = 160.0
    plants = []

    def fake_run_all(jobs, n_jobs):
        out = []
        for _sched, _out, name, seed, plant in jobs:
            plants.append(plant)
            if name.startswith("oracle_schedule"):
                out.append({"name": name, "per_layer": {"above_rock": 0.0}, "ideal": 0.0, "bad": False,
                            "total": measured})
                continue
            per = table[name.rsplit("_s", 1)[0]]
            out.append({"name": name, "per_layer": per, "ideal": 120.0,
                        "bad": name.startswith("kp2") and seed == 2, "total": sum(per.values())})
        return out

    monkeypatch.setattr(oracle, "run_all", fake_run_all)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert oracle.main([str(tmp_path), "--kp-factors", "0.5,1,2,1", "--ti-factors", "1", "--seeds", "2",
                            "--plant", "line_free_m=0.02", "--json"]) == 0
    doc = json.loads(buf.getvalue())
    assert len(plants) == 3 * 2 + 2 and all(p == {"line_free_m": 0.02} for p in plants)   # repeat dropped
    assert doc["sets"]["kp2_ti1"]["faulted"] and doc["oracle_fixed"] == "kp1_ti1"     # 173 < 187
    assert doc["oracle_schedule"] == {"soft_cement": "kp0.5_ti1", "sandstone": "kp1_ti1",
                                      "granular_cement": "kp0.5_ti1", "limestone_tiles": "kp1_ti1",
                                      "asphalt": "kp1_ti1"}
    est = 9.0 + 100.0 + 15.0 + 8.0 + 18.0 + 20.0        # above the rock: the soft-cement winner's 9, not 7
    assert doc["oracle_schedule_estimated_wob_iae"] == pytest.approx(est)
    assert doc["estimated_improvement_pct"] == pytest.approx(round(100 * (1 - est / 173.0), 1))
    assert doc["measured_improvement_pct"] == pytest.approx(round(100 * (1 - measured / 173.0), 1))
    assert doc["loop_error_improvement_pct"] == pytest.approx(round(100 * (1 - (est - 120) / 53.0), 1))
    assert json.loads((tmp_path / "oracle.json").read_text()) == doc
    assert set(layers) <= set(doc["sets"]["kp1_ti1"]["per_layer_n_s"])


def test_plant_overrides_are_checked_and_reach_every_run(ex):
    assert ex.parse_plant(["line_free_m=0.02", "blades=4"]) == {"line_free_m": 0.02, "blades": 4}
    for bad in (["line_free_m"], ["nosuch=1"], ["line_free_m=soft"], ["blades=1.5"], ["name=lab"]):
        with pytest.raises(ValueError, match="--plant"):
            ex.parse_plant(bad)
    for bad in (["line_free_m=-1"], ["blades=0"], ["plant_hz=nan"]):        # ranges as a scenario file's
        with pytest.raises(ValueError, match="--plant"):
            ex.parse_plant(bad)


def test_plant_overrides_reach_every_run_of_the_chain(ex, tmp_path, monkeypatch):
    """identify_layer, run_seeds (run_column) and step_test all hand the overrides
    to the scenario they run (the HIL runner replaced by a recorder)."""
    seen = []

    class Stop(Exception):
        pass

    def fake_run(sc, opts):
        seen.append((sc.name, dict(sc.plant)))
        raise Stop

    monkeypatch.setattr(ex.runner, "run", fake_run)
    plant = {"line_free_m": 0.02}
    for call in (lambda: ex.identify_layer(tmp_path, "sandstone", plant),
                 lambda: ex.run_seeds(None, tmp_path, "x", 1, plant),
                 lambda: ex.step_test(tmp_path / "g.json", "sandstone", tmp_path, plant)):
        with pytest.raises(Stop):
            call()
    assert [n for n, _ in seen] == ["ident_sandstone", "default", "ident_sandstone"]
    assert all(p.get("line_free_m") == 0.02 for _, p in seen)
    assert ex.rock_top_travel_m(None) == pytest.approx(0.06)               # the lab rig: 0.05 + 0.01 standoff
    assert ex.rock_top_travel_m({"standoff_m": 0.02}) == pytest.approx(0.07)


@pytest.mark.slow
def test_a_step_run_that_ends_early_is_reported_not_averaged(ex, tmp_path):
    """With a stiff line (line_free_m 0.02) the asphalt step run drills through its
    sample before the fourth step is over: a StepTestError naming the layer and the
    time, not an IndexError or an average over missing samples."""
    p = {"at": 0.37, "kp": 3.9e-4, "ki": 7e-4, "kd": 0.0}
    with pytest.raises(ex.StepTestError, match=r"asphalt ended at \d+\.\d s"):
        ex.step_test(ex.fixed_schedule(p, tmp_path / "g.json"), "asphalt", tmp_path, {"line_free_m": 0.02})


def test_oracle_centres_on_the_reports_best_fixed_gain_and_keeps_its_plant(oracle, tmp_path, monkeypatch):
    """--report: the grid is centred on the report's best fixed point, the plant
    overrides come from the report (a --plant on top wins), a model path relative to
    another directory is found next to the report, and a report whose best is not a
    tuned point, or that is not a report at all, exits 2."""
    rep_dir = tmp_path / "gs"
    rep_dir.mkdir()
    (rep_dir / "model_soft_cement.json").write_text(json.dumps(
        {"model": "fopdt", "params": {"K": 4.4e4, "tau": 2.4, "theta": 0.06}, "stderr": {}, "ts": 0.01,
         "input": "vel_cmd_m_s", "output": "wob_n", "fit_percent": 92.0, "operating_point": {"depth": 0.043}}))
    rep = {"plant": {"line_free_m": 0.02, "blades": 4}, "models": ["elsewhere/gs/model_soft_cement.json"],
           "best_fixed": "fixed_from_0.043m",
           "tune": {"dt_s": 0.01, "tf_s": 0.05, "points": [{"at": 0.0426, "kp": 2e-4, "ki": 4e-4},
                                                           {"at": 0.19, "kp": 5e-4, "ki": 9e-4}]}}
    (rep_dir / "report.json").write_text(json.dumps(rep))
    seen = {}

    def fake_run_all(jobs, n_jobs):
        seen.setdefault("sched", [j[0] for j in jobs])
        seen.setdefault("plant", jobs[0][4])
        per = dict(above_rock=1.0, soft_cement=1.0, sandstone=1.0, granular_cement=1.0, limestone_tiles=1.0,
                   asphalt=1.0)
        return [{"name": name, "per_layer": per, "ideal": 0.5, "bad": False, "total": 6.0}
                for _, _, name, _, _ in jobs]

    monkeypatch.setattr(oracle, "run_all", fake_run_all)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert oracle.main([str(tmp_path / "o"), "--report", str(rep_dir / "report.json"), "--kp-factors", "2",
                            "--ti-factors", "1", "--seeds", "1", "--plant", "blades=3", "--json"]) == 0
    doc = json.loads(buf.getvalue())
    assert doc["centre"] == {"kp": 2e-4, "ki": 4e-4}
    assert doc["sets"]["kp2_ti1"]["kp"] == pytest.approx(4e-4) and doc["sets"]["kp2_ti1"]["ki"] == pytest.approx(8e-4)
    assert seen["plant"] == {"line_free_m": 0.02, "blades": 3}
    assert isinstance(doc["sets"]["kp2_ti1"]["worst_ms"], float)          # the model was found and used
    rep["best_fixed"] = "default_gains"
    (rep_dir / "report.json").write_text(json.dumps(rep))
    assert oracle.main([str(tmp_path / "o"), "--report", str(rep_dir / "report.json")]) == 2
    (rep_dir / "report.json").write_text("not json")
    assert oracle.main([str(tmp_path / "o"), "--report", str(rep_dir / "report.json")]) == 2
