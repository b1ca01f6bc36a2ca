"""Closed-loop HIL runs: the rig controller in the loop over python-can and
pyserial, on CPython and on the MicroPython virtual board; outputs, bus log decoded
by the cantools CLI, fault scenarios ending in the safe state, bad input."""
from __future__ import annotations

import csv
import json
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from rigloop.cli import main as cli
from rigloop_hil import links, runner, scenario
from rigloop_hil.report import COLUMNS, expectation_failures, expected_ok

HERE = Path(__file__).parent
SHORT = HERE / "scenarios" / "short.toml"
DBC = Path(__file__).resolve().parents[1] / "firmware" / "lib" / "rig.dbc"
SUMMARY_KEYS = ("final_depth_m", "target_depth_m", "reached_target", "twist_off", "faults", "rop_avg_m_per_h",
                "mse_avg_pa", "wob_iae", "wob_overshoot_pct", "wob_settle_s", "time_per_layer_s",
                "realtime_factor", "command_digest")


def _run(sc, **kw):
    kw.setdefault("progress", False)
    return runner.run(sc, runner.Options(**kw))


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("short")
    s = _run(scenario.load(str(SHORT)), out=out)
    return s, out


@pytest.mark.slow
def test_short_run_reaches_target_with_no_fault(short_run):
    s, _ = short_run
    for k in SUMMARY_KEYS:
        assert k in s, k
    assert s["reached_target"] and s["end_reason"] == "done"
    assert not s["twist_off"] and s["faults"] == []
    assert s["final_state"] == "ARMED"
    assert 0.012 <= s["final_depth_m"] < 0.02
    # both layers were drilled, and the harder one is slower
    per = s["time_per_layer_s"]
    assert set(per) == {"soft_cement", "sandstone"}
    assert s["rop_avg_m_per_h"] > 0 and s["mse_avg_pa"] > 10e6
    assert s["wob_overshoot_pct"] is not None and s["wob_overshoot_pct"] < 10


def test_outputs_written(short_run):
    s, out = short_run
    assert json.loads((out / "summary.json").read_text())["command_digest"] == s["command_digest"]
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == COLUMNS
    assert len(rows) - 1 == s["steps"]
    assert (out / "plot.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_bus_log_decodes_with_the_cantools_cli(short_run):
    _, out = short_run
    log = (out / "bus.log").read_text().splitlines()
    assert len(log) > 1000
    p = subprocess.run([sys.executable, "-m", "cantools", "decode", "--single-line", str(DBC)],
                       input="\n".join(log) + "\n", capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    decoded = [x for x in p.stdout.splitlines() if "::" in x]
    assert len(decoded) == len(log)
    assert not any("Unknown frame id" in x for x in p.stdout.splitlines())
    names = {x.split(":: ")[1].split("(")[0] for x in decoded}
    assert {"HookLoad", "DrawworksCmd", "TopDriveCmd", "CtrlStatus", "SetPoints", "Command"} <= names


@pytest.mark.slow
def test_same_seed_same_digest_other_seed_differs(short_run):
    s, _ = short_run
    sc = scenario.load(str(SHORT))
    assert _run(sc)["command_digest"] == s["command_digest"]
    sc.seed = 12
    assert _run(sc)["command_digest"] != s["command_digest"]


@pytest.mark.slow
def test_can_serial_and_micropython_give_the_same_command_stream():
    sc = scenario.load(str(SHORT))
    a = _run(sc, max_steps=1800)
    b = _run(scenario.load(str(SHORT)), transport="serial", max_steps=1800)
    c = _run(scenario.load(str(SHORT)), firmware="micropython", max_steps=1800)
    assert a["link"] == "cpython/can" and b["link"] == "cpython/serial" and c["link"] == "micropython/serial"
    assert a["steps"] == b["steps"] == c["steps"] == 1800
    assert a["final_depth_m"] > 0.002          # drilling had started: the stream is not trivial
    assert a["command_digest"] == b["command_digest"] == c["command_digest"]


@pytest.mark.parametrize("name, state, code", [
    ("estop", "ESTOP", 1), ("watchdog", "FAULT", 2), ("stuck_loadcell", "FAULT", 5),
    ("corrupt_frames", "FAULT", None), ("torque_limit", "HOLD", 9)])
@pytest.mark.slow
def test_fault_scenarios_end_in_the_safe_state(name, state, code, tmp_path):
    sc = scenario.load(name)
    s = _run(sc, out=tmp_path)
    assert s["end_reason"] == "safe_state"
    assert s["final_state"] == state
    codes = [f["code"] for f in s["faults"]]
    if code is not None:
        assert code in codes
    else:
        assert codes, "corrupted frames went unnoticed"
    fault_t = min(f["t_s"] for f in s["faults"])
    assert fault_t >= 20.0                     # nothing tripped before the fault was injected
    assert not s["twist_off"]
    with open(tmp_path / "timeseries.csv") as fh:
        rows = [dict(zip(COLUMNS, r)) for r in list(csv.reader(fh))[1:]]
    last = rows[-50:]
    if state in ("ESTOP", "FAULT"):
        # top drive off, drawworks not lowering, the bit stopped
        assert all(float(r["duty"]) == 0.0 and float(r["vel_cmd_m_s"]) <= 0.0 for r in last)
        assert float(last[-1]["rpm_td"]) < 100.0
    else:
        # HOLD: off bottom, torque relieved, pipe intact
        assert float(last[-1]["wob_n"]) == 0.0 and abs(float(last[-1]["torque_nm"])) < 1.0


@pytest.mark.slow
def test_link_faults_are_ridden_through():
    s = _run(scenario.load("link_faults"))
    assert s["reached_target"] and s["faults"] == []
    st = s["link_stats"]
    assert st["dropped"] > 0 and st["delayed"] > 0


@pytest.mark.slow
def test_serial_noise_is_caught_by_the_frame_crc():
    sc = scenario.load(str(SHORT))
    sc.link_faults.append(links.LinkFault("serial_noise", 16.0, 4.0, 0.002))
    s = _run(sc, transport="serial")
    assert s["link_stats"]["noisy_bytes"] > 0
    # the decoder refuses the damaged frames and counts them (CtrlDiag.BadFrames); none
    # reaches the protocol as a frame (no unknown id, no bad length, no rejected value)
    assert s["controller_diag"]["bad_frames"] > 0
    assert s["controller_diag"]["unknown_ids"] == 0 and s["controller_diag"]["rejected"] == 0
    assert s["reached_target"]


def test_sudden_torque_twists_a_rigid_pipe_off_and_fails_the_run(tmp_path, capsys):
    """A 4 N*m step of junk torque at 600 rpm: no controller can save the lab's stiff
    pipe (docs/safety.md) - with a rigid coupling it twists off and the run fails."""
    p = tmp_path / "junk.toml"
    p.write_text(SHORT.read_text() + '\n[plant]\ncoupling_slip_nm = 0.0\n'
                 '\n[[faults]]\nkind = "torque_load"\nt = 18.0\nmagnitude = 4.0\n')
    rc = cli(["hil", "run", str(p), "--json", "--no-progress"])
    s = json.loads(capsys.readouterr().out)
    assert s["twist_off"] and s["end_reason"] == "twist_off" and s["max_pipe_torque_nm"] > 3.6
    assert rc == 1


def test_sudden_torque_slips_the_coupling_and_trips_without_twist_off(tmp_path, capsys):
    """The same step with the lab rig's slip coupling: the string carries at most the
    slip torque, the firmware trips TORQUE_LIMIT and the rig holds; the run still fails
    its scenario (it expected the target), with exit 1."""
    p = tmp_path / "junk.toml"
    p.write_text(SHORT.read_text() + '\n[[faults]]\nkind = "torque_load"\nt = 18.0\nmagnitude = 4.0\n')
    rc = cli(["hil", "run", str(p), "--json", "--no-progress"])
    s = json.loads(capsys.readouterr().out)
    assert not s["twist_off"] and s["max_pipe_torque_nm"] < 3.6 and s["coupling_slip_s"] > 0
    assert [f["name"] for f in s["faults"]] == ["TORQUE_LIMIT"] and s["final_state"] == "HOLD"
    assert rc == 1


@pytest.mark.slow
def test_field_scale_runs_the_same_firmware():
    s = _run(scenario.load("field"))
    assert s["end_reason"] == "done" and s["faults"] == [] and not s["twist_off"]
    assert s["final_depth_m"] > 0.2
    assert s["rop_avg_m_per_h"] > 5            # field ROP in m/h, not lab cm/min
    assert s["max_pipe_torque_nm"] > 1000      # field torques
    assert s["stick_slip_index_max"] < 0.3     # 120 rpm: the bit turns smoothly


@pytest.mark.slow
def test_field_string_stick_slips_at_low_rpm():
    """Velocity-weakening bit torque on a torsionally soft 2000 m string: at 30 rpm
    and high WOB the bit stops and spins up again while the top drive turns on."""
    s = _run(scenario.load("field_stickslip"), max_steps=12000)
    assert s["faults"] == [] and not s["twist_off"]
    assert s["stick_slip_index_max"] >= 1.0


def test_realtime_mode_reports_jitter():
    s = _run(scenario.load(str(SHORT)), realtime=True, max_steps=150)
    assert s["realtime"] and "period_jitter_ms" in s
    assert s["realtime_factor"] < 1.5          # paced to the wall clock, not lockstep speed


@pytest.mark.slow
def test_silent_board_triggers_the_rigs_safe_behaviour_and_keeps_the_log(tmp_path):
    """A board on its own clock (the virtual board free-running) that stops
    answering: the drives brake and stop, the run ends and says so, the log stays."""
    sc = scenario.load(str(SHORT))
    cfg = runner.firmware_config(sc)
    link = links.VirtualBoard(cfg, mode="free")
    killer = threading.Timer(4.0, link.kill)
    killer.start()
    try:
        s = runner.Run(sc, runner.Options(firmware="board", realtime=True, out=tmp_path, progress=False),
                       link=link).run()
    finally:
        killer.cancel()
    assert s["end_reason"] == "board_silent" and s["board_silent"]
    assert s["sim_time_s"] < 10
    with open(tmp_path / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    assert len(rows) > 300                     # the log written so far is kept
    last = dict(zip(COLUMNS, rows[-1]))
    assert float(last["duty"]) == 0.0 and float(last["vel_cmd_m_s"]) == 0.0


def test_cli_bad_input_exit_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('seed = 1\n[program]\nwob = 3\n')
    assert cli(["hil", "run", str(bad)]) == 2
    assert "unknown key 'wob'" in capsys.readouterr().err
    assert cli(["hil", "run", "no_such_scenario"]) == 2
    assert cli(["hil", "run", str(SHORT), "--interface", "nosuch"]) == 2
    assert "nosuch" in capsys.readouterr().err
    assert cli(["hil", "serve", str(SHORT), "--port", str(tmp_path / "ttyNONE")]) == 2
    assert "cannot open serial port" in capsys.readouterr().err
    assert cli(["hil", "run", str(SHORT), "--firmware", "micropython", "--transport", "can"]) == 2


def test_cli_scenarios_and_check(capsys):
    assert cli(["hil", "scenarios"]) == 0
    out = capsys.readouterr().out
    for name in ("default", "estop", "watchdog", "stuck_loadcell", "torque_limit", "field"):
        assert name in out
    assert cli(["hil", "check", str(SHORT)]) == 0


@pytest.mark.slow
def test_serve_drives_a_board_on_its_own_clock_over_a_serial_port(capsys):
    """`rigloop hil serve --port` with a board that runs on its own timer: the
    MicroPython virtual board free-running, its UART a loopback socket."""
    sc = scenario.load(str(SHORT))
    board = links.VBoardProcess(runner.firmware_config(sc), clock="free")
    try:
        rc = cli(["hil", "serve", str(SHORT), "--port", board.uart, "--duration", "4", "--json",
                  "--no-progress"])
    finally:
        board.close()
        board.cleanup()
    s = json.loads(capsys.readouterr().out)
    assert s["link"] == "board/serial" and s["realtime"]
    assert s["link_stats"]["frames_from_ctrl"] > 300        # ~100 Hz of commands and status
    assert s["faults"] == [] and not s["board_silent"]
    assert s["final_state"] == "DRILLING"                   # armed and started by the console
    assert "period_jitter_ms" in s
    assert rc == 1                                          # 4 s is not enough to reach the target


def test_serve_reports_a_board_that_never_answers(tmp_path, capsys):
    """A port that opens but where no firmware answers: a clear error, exit 2."""
    import os
    master, slave = os.openpty()
    try:
        rc = cli(["hil", "serve", str(SHORT), "--port", os.ttyname(slave), "--wait", "0.5", "--no-progress"])
    finally:
        os.close(master)
        os.close(slave)
    assert rc == 2
    assert "did not answer within" in capsys.readouterr().err


# ---- review findings: link faults on every transport, outputs kept, input checks ----

@pytest.mark.slow
def test_frame_faults_act_the_same_on_can_and_serial():
    a = _run(scenario.load("corrupt_frames"))
    b = _run(scenario.load("corrupt_frames"), transport="serial")
    assert a["faults"] and a["faults"] == b["faults"]
    assert a["command_digest"] == b["command_digest"]
    assert a["link_stats"]["corrupted"] == b["link_stats"]["corrupted"] > 0


@pytest.mark.slow
def test_heavy_serial_noise_never_loses_the_lockstep_tick():
    sc = scenario.load(str(SHORT))
    sc.link_faults.append(links.LinkFault("serial_noise", 15.0, 3.0, 0.01))
    s = _run(sc, transport="serial", max_steps=2000)
    assert s["end_reason"] != "link_error", s["error"]
    assert s["steps"] == 2000 and s["link_stats"]["noisy_bytes"] > 100


@pytest.mark.slow
def test_a_crashed_virtual_board_keeps_the_outputs(tmp_path):
    sc = scenario.load(str(SHORT))
    link = links.VirtualBoard(runner.firmware_config(sc))
    real = link.exchange

    def exchange(step, *a):
        if step == 300:
            link.kill()
        return real(step, *a)

    link.exchange = exchange
    s = runner.Run(sc, runner.Options(firmware="micropython", out=tmp_path, progress=False), link=link).run()
    assert s["end_reason"] == "link_error" and "exited" in s["error"]
    assert json.loads((tmp_path / "summary.json").read_text())["end_reason"] == "link_error"
    with open(tmp_path / "timeseries.csv") as fh:
        assert len(list(csv.reader(fh))) - 1 == 300
    assert (tmp_path / "vboard.log").exists() and (tmp_path / "bus.log").stat().st_size > 0
    last = s["steps"]
    assert last == 300


@pytest.mark.slow
def test_dead_bus_makes_the_drives_safe_on_their_own(tmp_path):
    sc = scenario.load(str(SHORT))
    sc.events.append(scenario.Event("silence", 16.0, what="all"))
    sc.duration_s = 19.0
    s = _run(sc, out=tmp_path)
    assert s["board_silent"] and s["board_silent"][0]["t_s"] >= 16.0
    with open(tmp_path / "timeseries.csv") as fh:
        last = dict(zip(COLUMNS, list(csv.reader(fh))[-1]))
    assert float(last["duty"]) == 0.0 and float(last["vel_cmd_m_s"]) == 0.0


@pytest.mark.slow
def test_drill_metrics_exclude_hold(tmp_path):
    s = _run(scenario.load("torque_limit"), out=tmp_path)
    with open(tmp_path / "timeseries.csv") as fh:
        rows = [dict(zip(COLUMNS, r)) for r in list(csv.reader(fh))[1:]]
    drilling = sum(1 for r in rows if r["seq"] == "5" and r["state"] == "2" and r["layer"] != "-1") * 0.01
    held = sum(1 for r in rows if r["seq"] == "5" and r["state"] == "3")
    assert held > 100                                       # the scenario does hold
    assert sum(s["time_per_layer_s"].values()) == pytest.approx(drilling, abs=0.02)


def _summary(**kw):
    s = {"twist_off": False, "end_reason": "safe_state", "final_state": "ESTOP", "faults": [],
         "reached_target": False, "target_depth_m": 0.42, "final_depth_m": 0.1}
    s.update(kw)
    return s


ESTOP_AT_25 = {"code": 1, "name": "ESTOP", "t_s": 25.09}
TORQUE_AT_20 = {"code": 9, "name": "TORQUE_LIMIT", "t_s": 20.09}


def test_expectation_needs_exactly_the_expected_faults():
    assert expected_ok(_summary(faults=[ESTOP_AT_25]), "safe_state", ("ESTOP",))
    # a fault raised twice (cleared and raised again) counts once; order does not matter
    assert expected_ok(_summary(faults=[TORQUE_AT_20, ESTOP_AT_25, ESTOP_AT_25]), "safe_state",
                       ("ESTOP", "TORQUE_LIMIT"))
    # a wrong extra fault fails, and says which and when
    why = expectation_failures(_summary(faults=[TORQUE_AT_20, ESTOP_AT_25]), "safe_state", ("ESTOP",))
    assert len(why) == 1 and "TORQUE_LIMIT (t = 20.09 s)" in why[0]
    # a missing fault fails
    why = expectation_failures(_summary(faults=[TORQUE_AT_20]), "safe_state", ("ESTOP",))
    assert any("unexpected fault TORQUE_LIMIT" in w for w in why) and any("ESTOP not raised" in w for w in why)
    assert not expected_ok(_summary(faults=[]), "safe_state", ("ESTOP",))
    # the safe state alone is not enough: no expected fault, so any fault fails (the old rule passed it)
    assert not expected_ok(_summary(faults=[ESTOP_AT_25]), "safe_state", ())
    # the right fault but not safe
    assert not expected_ok(_summary(faults=[ESTOP_AT_25], final_state="DRILLING"), "safe_state", ("ESTOP",))


@pytest.mark.parametrize("expect, good", [
    ("target", {"end_reason": "done", "final_state": "ARMED", "reached_target": True}),
    ("done", {"end_reason": "done", "final_state": "ARMED"}),
    ("downhole", {"end_reason": "duration", "final_state": "DRILLING",
                  "downhole": {"latency": {"delivered": 4, "missed": [], "p95_s": 3.0}}}),
    ("ident", {"end_reason": "duration", "final_state": "DRILLING", "ident_samples": 2000})])
def test_outcomes_that_expect_no_fault_fail_on_any_fault(expect, good):
    assert expected_ok(_summary(**good), expect)
    assert not expected_ok(_summary(**good, faults=[TORQUE_AT_20]), expect)
    assert not expected_ok(_summary(**good, twist_off=True), expect)


def test_outcomes_checked_besides_the_faults():
    assert not expected_ok(_summary(end_reason="done", reached_target=False), "target")
    assert not expected_ok(_summary(end_reason="duration"), "done")
    assert not expected_ok(_summary(end_reason="duration", downhole={"latency": {
        "delivered": 4, "missed": [1.0], "p95_s": 3.0}}), "downhole")
    assert not expected_ok(_summary(end_reason="duration", downhole={"latency": {
        "delivered": 4, "missed": [], "p95_s": 6.0}}), "downhole")
    assert not expected_ok(_summary(end_reason="link_error", ident_samples=10), "ident")
    assert not expected_ok(_summary(end_reason="duration"), "ident")
    # a silent board: the drives made the rig safe on their own, no fault reported
    assert expected_ok(_summary(end_reason="board_silent", final_state="DRILLING"), "safe_state")


def test_expect_faults_takes_fault_names(tmp_path):
    p = tmp_path / "x.toml"
    p.write_text('expect_faults = ["WATCHDOG", "ESTOP"]\n[[faults]]\nkind = "estop"\nt = 2.0\n')
    sc = scenario.load(str(p))
    assert sc.expect == "safe_state" and sc.expect_faults == ("ESTOP", "WATCHDOG")
    assert scenario.parse({}).expect_faults == ()          # default: no fault
    assert scenario.load("estop").expect_faults == ("ESTOP",)


@pytest.mark.parametrize("value, match", [
    ('["ESTOPP"]', r"key 'expect_faults': unknown fault 'ESTOPP'; choose from ESTOP, WATCHDOG"),
    ("[1]", r"key 'expect_faults': entry #1 = 1 must be a fault name"),
    ('["ESTOP", "ESTOP"]', r"key 'expect_faults': fault 'ESTOP' listed twice"),
    ('"ESTOP"', r"key 'expect_faults' must be list")])
def test_expect_faults_refuses_unknown_names_and_numbers(tmp_path, value, match, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(f"expect_faults = {value}\n")
    with pytest.raises(scenario.ScenarioError, match=match) as e:
        scenario.load(str(p))
    assert str(p) in str(e.value)
    assert cli(["hil", "check", str(p)]) == 2
    assert "expect_faults" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("name", scenario.bundled())
def test_every_bundled_scenario_ends_with_exactly_its_expected_faults(name):
    sc = scenario.load(name)
    s = _run(sc)
    assert sorted({f["name"] for f in s["faults"]}) == list(sc.expect_faults), s["faults"]
    assert expectation_failures(s, sc.expect, sc.expect_faults) == []
    if name.startswith("ident_"):
        # an identification run ends at duration_s, short of the target: expect = "ident"
        assert sc.expect == "ident" and s["ident_samples"] > 0


@pytest.mark.parametrize("extra", [["--duration", "-5"], ["--duration", "nan"], ["--duration", "inf"]])
def test_cli_rejects_bad_duration(extra, capsys):
    assert cli(["hil", "run", str(SHORT), "--no-progress"] + extra) == 2
    assert "--duration" in capsys.readouterr().err


def test_cli_rejects_out_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert cli(["hil", "run", str(SHORT), "--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err


def test_schema_rejects_values_that_would_break_the_plant():
    for bad in ({"plant": {"td_r_ohm": 0.0}}, {"plant": {"bit_mass_kg": 0.0}},
                {"rock": [{"name": "shale", "thickness_m": 0.1, "founder_doc_m": -1.0}]},
                {"faults": [{"kind": "spikes", "sensor": "tacho", "t": 1.0}]}):
        with pytest.raises(scenario.ScenarioError):
            scenario.parse(bad)


@pytest.mark.slow
def test_identification_to_schedule_chain(tmp_path, capsys):
    """The issue-4 tool chain on one layer: an identification run on the HIL, sysid
    on what the controller logged, tune with equal robustness, the schedule loaded
    by the firmware in a HIL run."""
    s = _run(scenario.load("ident_soft_cement"), out=tmp_path / "id")
    assert s["ident_samples"] == 2000 and s["faults"] == []
    model = tmp_path / "soft.json"
    assert cli(["sysid", str(tmp_path / "id" / "ident.csv"), "--time", "t_s", "--input", "vel_cmd_m_s",
                "--output", "wob_n", "--model", "fopdt", "--detrend", "mean", "--estimate", "0:1000",
                "--validate", "1000:", "--operating-point", "depth=0.04", "--out", str(model)]) == 0
    m = json.loads(model.read_text())
    assert m["fit_percent"] > 85
    # K/tau is the WOB loop's stiffness: the line (~17 kN/m at this depth) in series with the stiff rest
    assert 14e3 < m["params"]["K"] / m["params"]["tau"] < 20e3
    sched = tmp_path / "wob.json"
    assert cli(["tune", str(model), "--ms-target", "1.6", "--schedule-out", str(sched)]) == 0
    capsys.readouterr()
    sc = scenario.load(str(SHORT))
    sc.schedule_file = str(sched)
    r = _run(sc)
    assert r["reached_target"] and r["faults"] == []
    plain = _run(scenario.load(str(SHORT)))
    assert r["command_digest"] != plain["command_digest"]        # the schedule is what ran
    assert r["wob_iae"] < plain["wob_iae"]                        # and it tracks better than the hand tuning
