"""The MSE auto-driller in the closed loop: the rig controller firmware with its
supervisory loop on the HIL, the downhole results on the rig bus, advisory and
autonomous modes, refused envelopes, stale downhole data, and the strategy
evaluation (``rigloop hil evaluate``)."""
from __future__ import annotations

import copy
import csv
from pathlib import Path

import cantools
import can
import pytest

from rigloop.cli import main as cli
from rigloop_hil import evaluate as E
from rigloop_hil import runner, scenario
from rigloop_hil.console import AutoDrill
from rigloop_hil.downhole import DownholeConfig

HERE = Path(__file__).parent
AD = HERE / "scenarios" / "autodrill_short.toml"
DBC = Path(__file__).resolve().parents[1] / "firmware" / "lib" / "rig.dbc"


def _run(sc, **kw):
    kw.setdefault("progress", False)
    r = runner.Run(sc, runner.Options(**kw))
    return r.run(), r


def _rows(out: Path) -> list[dict]:
    with open(out / "timeseries.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def autonomous(tmp_path_factory):
    out = tmp_path_factory.mktemp("ad")
    s, r = _run(scenario.load(str(AD)), out=out)
    return s, r, out


@pytest.mark.slow
def test_autonomous_run_optimises_and_reaches_target(autonomous):
    s, r, out = autonomous
    assert s["reached_target"] and s["faults"] == [] and s["twist_offs"] == 0
    ad = s["autodrill"]
    assert ad["mode"] == "autonomous" and ad["status_frames"] > 20
    assert ad["searches"] >= 1 and ad["downhole_state"] == "not_used"
    rows = _rows(out)
    drill = [x for x in rows if x["seq"] == "5" and x["state"] == "2"]
    wsp = {float(x["wob_sp_n"]) for x in drill}
    rsp = {float(x["rpm_sp"]) for x in drill}
    # it stepped both parameters away from the driller's 150 N / 600 rpm, inside the envelope
    assert len(wsp) >= 3 and len(rsp) >= 3
    assert max(wsp) > 150 and max(rsp) > 600
    assert min(wsp) >= 40 and max(wsp) <= 280 and min(rsp) >= 300 and max(rsp) <= 1200
    assert {x["ad_phase"] for x in drill} >= {"2", "3"}
    # and it is faster than the same run at the driller's fixed set points
    sc = scenario.load(str(AD))
    sc.autodrill = None
    f, _ = _run(sc)
    assert s["time_to_target_s"] < f["time_to_target_s"]


def test_status_frames_decode_with_cantools(autonomous):
    _, _, out = autonomous
    db = cantools.database.load_file(str(DBC))
    seen = {}
    with can.LogReader(str(out / "bus.log")) as rd:
        for m in rd:
            if m.arbitration_id in (0x406, 0x407, 0x408):
                seen.setdefault(m.arbitration_id, db.decode_message(m.arbitration_id, m.data))
    assert set(seen) == {0x406, 0x407, 0x408}
    st = seen[0x406]
    assert str(st["AdMode"]) in ("OFF", "AUTONOMOUS")


@pytest.mark.slow
def test_advisory_mode_recommends_but_does_not_drive():
    sc = scenario.load(str(AD))
    sc.autodrill = AutoDrill("advisory", False, {})
    s, r = _run(sc)
    a = r.log.arrays()
    drill = (a["seq"] == 5) & (a["state"] == 2)
    # the set points in force stay the driller's ...
    assert set(a["wob_sp_n"][drill]) == {150.0} and set(a["rpm_sp"][drill]) == {600.0}
    # ... while the auto-driller, in advisory mode, recommends something else
    assert s["autodrill"]["status_frames"] > 0
    assert r.view.ad_mode == 1
    assert (r.view.ad_wob_n, r.view.ad_rpm) != (150.0, 600.0)


@pytest.mark.slow
def test_driller_set_point_overrides_autonomous():
    sc = scenario.load(str(AD))
    sc.program.changes = [{"t": 30.0, "wob_n": 120.0, "rpm": 500.0}]
    s, r = _run(sc)
    a = r.log.arrays()
    late = (a["t_s"] > 32) & (a["seq"] == 5) & (a["state"] == 2)
    assert late.any()
    assert set(a["wob_sp_n"][late]) == {120.0} and set(a["rpm_sp"][late]) == {500.0}
    # the status reports advisory with reason DRILLER from the next 1 Hz status frame on
    assert set(a["ad_mode"][late]) == {1} and set(a["ad_reason"][late]) == {8}
    assert r.view.ad_mode == 1 and s["autodrill"]["last_reason"] == "driller"


def test_inverted_envelope_is_refused_and_logged():
    sc = scenario.load(str(AD))
    sc.autodrill = AutoDrill("autonomous", False, {"wob_min_n": 250.0, "wob_max_n": 100.0, "wob_step_n": 20.0,
                                                   "rpm_min": 300.0, "rpm_max": 2000.0, "rpm_step": 100.0,
                                                   "dwell_s": 4.0, "max_steps": 5.0})
    sc.duration_s = 20.0
    s, _ = _run(sc)
    refused = {n["id"] for n in s["nacks"] if n["result"] == "OUT_OF_RANGE"}
    assert {0x308, 0x309} <= refused          # inverted WOB; RPM above the rig's 1200 rpm
    assert s["faults"] == []


def test_scenario_schema_refuses_half_an_envelope(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text('[autodrill]\nmode = "autonomous"\nwob_min_n = 50.0\n')
    with pytest.raises(scenario.ScenarioError, match="wob_max_n"):
        scenario.load(str(p))
    p.write_text('[autodrill]\nmode = "pilot"\n')
    with pytest.raises(scenario.ScenarioError, match="mode"):
        scenario.load(str(p))


@pytest.mark.slow
def test_missing_downhole_results_degrade_to_surface_only():
    # downhole use asked for, but only the truth sensors run: no DownholeResult ever arrives
    sc = scenario.load(str(AD))
    sc.autodrill = AutoDrill("autonomous", True, {})
    sc.downhole = DownholeConfig(chain=False, log=False)
    s, r = _run(sc)
    assert s["autodrill"]["downhole_state"] == "stale"
    assert s["reached_target"] and s["faults"] == []
    assert s["dysfunction_s"] is not None
    a = r.log.arrays()
    drill = (a["seq"] == 5) & (a["state"] == 2)
    assert a["wob_sp_n"][drill].max() <= 280 and a["rpm_sp"][drill].max() <= 1200


@pytest.mark.slow
def test_downhole_results_reach_the_controller_over_the_rig_bus(tmp_path):
    sc = scenario.load(str(AD))
    sc.autodrill = AutoDrill("autonomous", True, {})
    sc.downhole = DownholeConfig(log=False)
    sc.program.target_depth_m = 0.04
    s, r = _run(sc, out=tmp_path)
    assert s["downhole"]["rig_bus"]["downhole_results_sent"] > 5
    assert s["autodrill"]["downhole_state"] == "fresh"
    db = cantools.database.load_file(str(DBC))
    got = []
    with can.LogReader(str(tmp_path / "bus.log")) as rd:
        for m in rd:
            if m.arbitration_id == 0x30A:
                got.append(db.decode_message(m.arbitration_id, m.data, decode_choices=False))
    assert len(got) >= 5
    # the classifier's soft-cement id (its class order) reached the controller
    from rigloop.firmware_tools.fwconfig import formation_classes
    forms = {g["DhFormation"] for g in got}
    assert formation_classes().index("soft_cement") in forms
    assert s["reached_target"] and s["faults"] == []


@pytest.mark.slow
def test_whirl_at_the_rop_limit_is_ended_by_the_downhole_results():
    """Rubber at 1200 rpm and the ROP limit: the bit whirls with about 30 N on it.  With
    the whole downhole chain the whirl severity reaches the controller and the whirl
    row, asked of RPM at the ROP limit, drops the RPM far in one action; the whirl ends
    and the run spends less time in it than the surface-only optimiser, at the same
    ROP (the limit) and so about the same time to target."""
    base = scenario.load(str(HERE / "scenarios" / "autodrill_rubber_whirl.toml"))
    res = {}
    for dh in (False, True):
        sc = copy.deepcopy(base)
        sc.autodrill = AutoDrill("autonomous", dh, {})
        sc.downhole = DownholeConfig(chain=dh, log=False)
        s, r = _run(sc)
        assert s["reached_target"] and s["faults"] == [] and s["twist_offs"] == 0
        a = r.log.arrays()
        drill = (a["seq"] == 5) & (a["state"] == 2)
        res[dh] = (s, a["rpm_sp"][drill], a["whirl"][drill])
    (s0, rpm0, wh0), (s1, rpm1, wh1) = res[False], res[True]
    assert s0["dysfunction_s"] > 5.0                      # surface-only: it whirls on
    assert s1["dysfunction_s"] < 0.5 * s0["dysfunction_s"]
    assert rpm1.min() <= 800 < rpm0.min()                 # one action, far below the table's -50 rpm steps
    assert wh1[-20:].max() < wh0[-20:].min()
    assert abs(s1["time_to_target_s"] - s0["time_to_target_s"]) < 0.1 * s0["time_to_target_s"]
    assert s1["autodrill"]["downhole_state"] == "fresh"


# --------------------------------------------------------------------- evaluate
def test_strategy_scenarios():
    sc = scenario.load(str(AD))
    env = E.envelope(sc)
    f = E.strategy_scenario(sc, "fixed")
    assert f.autodrill is None and f.downhole.chain is False
    assert f.program.wob_n == (env["wob_min_n"] + env["wob_max_n"]) / 2
    o = E.strategy_scenario(sc, "optimiser")
    assert o.autodrill.mode == "autonomous" and not o.autodrill.downhole and o.downhole.chain is False
    od = E.strategy_scenario(sc, "optimiser_downhole")
    assert od.autodrill.downhole and od.downhole.chain is True
    b = E.strategy_scenario(sc, "brute_force", [(100.0, 600.0), (250.0, 1200.0)])
    assert b.program.depth_changes == [{"depth_m": sc.rock.tops[1], "wob_n": 250.0, "rpm": 1200.0}]
    with pytest.raises(ValueError):
        E.strategy_scenario(sc, "brute_force")
    with pytest.raises(ValueError):
        E.strategy_scenario(sc, "nosuch")
    pts = E.grid_points(sc, (3, 2))
    assert pts[0] == (env["wob_min_n"], env["rpm_min"]) and pts[-1] == (env["wob_max_n"], env["rpm_max"])
    assert sc.program.depth_changes == []          # the base scenario is untouched


def test_checks_apply_the_issue_criteria():
    m = lambda t, d, tw=0: {"time_to_target_s": t, "dysfunction_s": d, "twist_offs": tw}  # noqa: E731
    c = E.checks(m(200, 5), m(150, 10), m(150, 4), m(140, 8))
    assert all(v for k, v in c.items() if isinstance(v, bool))
    c = E.checks(m(200, 5), m(150, 10), m(170, 4), m(140, 8))       # 15 % faster only, 21 % off brute force
    assert not c["at_least_20pct_faster_than_fixed"] and not c["within_10pct_of_brute_force"]
    c = E.checks(m(200, 5), m(150, 3), m(150, 4, 1), m(140, 8))
    assert not c["no_twist_off"] and not c["less_dysfunction_than_optimiser"]
    c = E.checks(m(None, 5), m(150, 3), m(None, 4), m(140, 8))      # target never reached
    assert not c["within_10pct_of_brute_force"]


@pytest.mark.slow
def test_brute_force_grid_picks_the_fastest_point_per_layer():
    sc = scenario.load(str(AD))
    sc.program.target_depth_m = 0.035
    bf = E.brute_force_grid(sc, workers=1, n=(2, 2))
    assert bf["runs"] == 4 and len(bf["per_layer"]) == 2
    for layer in ("soft_cement", "sandstone"):
        usable = [g for g in bf["grid"] if g["layer"] == layer and g["usable"]]
        best = min(usable, key=lambda g: g["time_s"])
        i = [lay.name for lay in sc.rock.layers].index(layer)
        assert bf["per_layer"][i] == (best["wob_n"], best["rpm"])
    # in sandstone, more WOB and more RPM drill faster (below the founder point)
    assert bf["per_layer"][1] == (280.0, 1200.0)


def test_evaluate_cli_bad_input(capsys):
    assert cli(["hil", "evaluate", "nosuch_column"]) == 2
    assert "no scenario" in capsys.readouterr().err
    assert cli(["hil", "evaluate", "--strategies", "fixed,bogus"]) == 2
    assert cli(["hil", "evaluate", "--workers", "0"]) == 2


@pytest.mark.slow
def test_evaluate_cli_json(tmp_path, capsys):
    import json
    sc = tmp_path / "col.toml"
    sc.write_text(AD.read_text().replace("target_depth_m = 0.06", "target_depth_m = 0.035"))
    rc = cli(["hil", "evaluate", str(sc), "--strategies", "fixed,optimiser", "--workers", "1", "--json",
              "--plot", str(tmp_path / "e.png"), "--out", str(tmp_path / "o")])
    assert rc == 0
    d = json.loads(capsys.readouterr().out)
    assert isinstance(d, list) and len(d) == 1
    st = d[0]["strategies"]
    assert set(st) == {"fixed", "optimiser"}
    for k in ("time_to_target_s", "mse_avg_pa", "dysfunction_s", "twist_offs"):
        assert k in st["fixed"] and k in st["optimiser"]
    assert st["optimiser"]["time_to_target_s"] < st["fixed"]["time_to_target_s"]
    assert (tmp_path / "e.png").stat().st_size > 10000
    full = json.loads((tmp_path / "o" / "evaluation.json").read_text())
    assert len(full[0]["traces"]["optimiser"]["t"]) > 10


@pytest.mark.slow
def test_micropython_board_drills_the_same_with_the_auto_driller():
    """The auto-driller in the loop on the MicroPython virtual board gives the command
    stream of the CPython firmware, step for step (lockstep, same scenario and seed),
    with the DownholeResult frames crossing the serial link."""
    sc = scenario.load(str(AD))
    sc.autodrill = AutoDrill("autonomous", True, {})
    sc.downhole = DownholeConfig(log=False)
    sc.program.target_depth_m = 0.02
    a, _ = _run(copy.deepcopy(sc))
    b, _ = _run(copy.deepcopy(sc), firmware="micropython")
    assert b["link"] == "micropython/serial" and a["reached_target"] and b["reached_target"]
    assert a["autodrill"]["status_frames"] > 5 and a["autodrill"]["downhole_state"] == "fresh"
    assert a["command_digest"] == b["command_digest"]
    assert a["autodrill"] == b["autodrill"]
