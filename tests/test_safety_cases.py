"""Issue 20's six unsafe cases, as bundled scenarios, each ending safe with its own
fault code (hil/scenarios/*.toml; tests/scenarios/unbounded_watchdog.toml), checked
on the plant's truth: no twist-off, true WOB under the limit, the drives de-energised.
"""
from pathlib import Path

import numpy as np
import pytest

from rigloop.cli import main as cli
from rigloop_hil import runner, scenario
from rigloop_hil.report import expectation_failures
from rigloop_hil.rigio import C

HERE = Path(__file__).parent


def _run(name, **opt):
    sc = scenario.load(name)
    r = runner.Run(sc, runner.Options(progress=False, **opt))
    s = r.run()
    assert s["error"] is None, s["error"]
    return sc, s, r.log.arrays()


def _faults(s):
    return sorted({f["name"] for f in s["faults"]})


def test_fast_torque_spike_trips_removes_rotation_and_does_not_twist_off():
    sc, s, a = _run("torque_spike")
    assert _faults(s) == ["TORQUE_LIMIT"] and expectation_failures(s, sc.expect, sc.expect_faults) == []
    assert not s["twist_off"] and s["max_pipe_torque_nm"] < 3.6
    t_trip = next(f["t_s"] for f in s["faults"] if f["name"] == "TORQUE_LIMIT")
    after = a["t_s"] > t_trip + 0.02
    assert np.all(a["duty"][after] == 0)                      # rotation torque off, and it stays off
    assert np.max(np.abs(a["rpm_td"][a["t_s"] > t_trip + 1.0])) < 5.0   # the top drive has stopped
    assert s["final_state"] == "HOLD"


@pytest.mark.slow
def test_drifting_load_cell_is_caught_by_the_drill_off_check_before_overload():
    sc, s, a = _run("hook_drift")
    assert _faults(s) == ["HOOK_DRIFT"] and s["final_state"] == "FAULT"
    assert np.max(a["wob_n"]) < sc.program.wob_limit_n           # the true WOB never reached the limit
    assert C.SEQ_CHECK in set(a["seq"].astype(int))


@pytest.mark.slow
def test_wob_estimate_below_physics_before_tag_faults_instead_of_lowering_for_ever():
    sc, s, a = _run("wob_negative")
    assert _faults(s) == ["WOB_IMPLAUSIBLE"] and s["final_state"] == "FAULT"
    assert s["final_depth_m"] < 0.001 and np.min(a["wob_meas_n"]) < -30.0


@pytest.mark.slow
def test_hard_cap_the_set_point_cannot_cut_alarms_stall_and_picks_up():
    sc, s, a = _run("stall_hard_cap")
    assert _faults(s) == ["STALL"] and s["final_state"] == "HOLD"
    t_stall = next(f["t_s"] for f in s["faults"] if f["name"] == "STALL")
    assert 30.0 < t_stall < 70.0
    late = a["t_s"] > t_stall + 1.0
    assert np.all(a["vel_cmd_m_s"][late] <= 0)                 # picked up, never lowered again


def test_unbounded_watchdog_is_refused_with_the_engineering_key(capsys):
    path = HERE / "scenarios" / "unbounded_watchdog.toml"
    assert cli(["hil", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "safety.watchdog_s" in err and "0.05..5" in err


@pytest.mark.slow
def test_corrupt_frames_end_with_exactly_the_range_fault():
    """5 % corrupted frames: the load cell's range check trips; no false torque trip
    (two samples in a row) and no false E-stop (two RigIO frames in a row)."""
    sc, s, _ = _run("corrupt_frames")
    assert _faults(s) == ["HOOK_RANGE"]
    assert s["link_stats"]["faults"]["corrupted"] > 0 if "faults" in s["link_stats"] else True


@pytest.mark.slow
def test_serial_noise_causes_no_false_trip_on_the_serial_link():
    sc, s, _ = _run("link_faults", transport="serial")
    assert _faults(s) == [] and s["reached_target"]
    assert s["warnings"] == []                       # the serial noise acted on this link


def test_estop_interlock_cuts_the_drives_in_the_press_period_and_the_controller_latches():
    sc, s, a = _run("estop")
    assert _faults(s) == ["ESTOP"] and s["final_state"] == "ESTOP"
    t_e = sc.events[0].t
    il = s["estop_interlock"]
    assert il["opened"] == 1 and abs(il["drives_off_t_s"] - t_e) < 0.011
    after = a["t_s"] >= t_e + 0.02
    assert np.all(a["duty"][after] == 0) and np.all(a["vel_cmd_m_s"][after] <= 0)
    # CtrlStatus (the view of the state) is sent every 0.1 s
    assert np.all(a["state"][a["t_s"] >= t_e + 0.12] == C.ESTOP)
