"""The WOB gain-schedule file (rigloop tune -> /wob_schedule.json -> firmware):
one format, written by the host, validated by the firmware's own code on CPython
and MicroPython, applied by the board at boot, used by the HIL."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from rigloop.firmware_tools import fwconfig
from rigloop.firmware_tools import mp
from rigloop.control import schedule
from rigloop_hil import links, runner, scenario

SHORT = Path(__file__).parent / "scenarios" / "short.toml"


def _eng():
    e = dict(fwconfig.lab_rig()["wob_pid"])
    e["kp"] = [2.0e-4, 1.5e-4, 1.0e-4]
    e["ki"] = [6.0e-5, 4.0e-5, 3.0e-5]
    return e


def test_round_trip_and_integers(tmp_path):
    doc = schedule.write(tmp_path / "s.json", _eng(), 0.01, {"rule": "test"})
    back = schedule.read(tmp_path / "s.json")
    assert back == {k: doc[k] for k in back}
    assert back == fwconfig.schedule_to_firmware(_eng(), 0.01)
    assert doc["dt_us"] == 10000 and doc["source"] == {"rule": "test"}


@pytest.mark.parametrize("edit, why", [
    (lambda d: d["kp"].__setitem__(0, d["kp"][0] + 1), "checksum mismatch"),
    (lambda d: d.__setitem__("dt_us", 5000), "dt_us=5000"),
    (lambda d: d.__setitem__("format", "other"), "not a rigloop WOB schedule"),
    (lambda d: d["x"].reverse(), "increase"),
    (lambda d: d.__setitem__("kp", d["kp"][:2]), "kp must be a list"),
])
def test_firmware_refuses_bad_files(tmp_path, edit, why):
    doc = schedule.make(_eng(), 0.01)
    edit(doc)
    p = tmp_path / "s.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=why):
        schedule.read(p)


def test_garbage_file_is_refused(tmp_path):
    p = tmp_path / "s.json"
    p.write_bytes(b"\x00\x01garbage\xff")
    with pytest.raises(ValueError, match="cannot read"):
        schedule.read(p)


def test_checksum_identical_on_micropython(tmp_path):
    doc = schedule.make(_eng(), 0.01)
    script = ("import json, rc_schedule\n"
              f"d = json.loads({json.dumps(json.dumps(doc))})\n"
              "print(rc_schedule.crc_of(d), rc_schedule.validate(d, 10000)['kp'])\n")
    a = mp.run_micropython("rig_controller", script)
    b = mp.run_cpython("rig_controller", script)
    assert a.returncode == 0, a.stderr
    assert a.stdout == b.stdout == f"{doc['crc16']} {doc['kp']}\n"


def test_board_apply_missing_bad_and_good(tmp_path):
    from rigloop_hil.fwimport import module
    rs = module("rc_schedule")
    cfg = fwconfig.to_firmware(fwconfig.lab_rig())
    assert rs.apply(cfg, str(tmp_path / "none.json")) == (cfg, None)
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    out, err = rs.apply(cfg, str(bad))
    assert out is cfg and "bad.json" in err
    good = tmp_path / "good.json"
    schedule.write(good, _eng(), 0.01)
    out, err = rs.apply(cfg, str(good))
    assert err is None and out["schedule"]["kp"] == schedule.read(good)["kp"] and out is not cfg


def _sched_scenario(tmp_path, path):
    text = SHORT.read_text().replace('duration_s = 90.0', f'duration_s = 30.0\nschedule_file = "{path}"')
    p = tmp_path / "sched.toml"
    p.write_text(text)
    return scenario.load(str(p))


@pytest.mark.slow
def test_hil_runs_the_schedule_on_cpython_and_micropython(tmp_path):
    schedule.write(tmp_path / "wob.json", _eng(), 0.01)
    sc = _sched_scenario(tmp_path, tmp_path / "wob.json")
    a = runner.run(sc, runner.Options(progress=False))
    b = runner.run(_sched_scenario(tmp_path, tmp_path / "wob.json"), runner.Options(firmware="micropython",
                                                                                   progress=False))
    plain = scenario.load(str(SHORT))
    plain.duration_s = 30.0
    c = runner.run(plain, runner.Options(progress=False))
    assert a["faults"] == [] and b["faults"] == []
    assert a["command_digest"] == b["command_digest"] != c["command_digest"]


@pytest.mark.slow
def test_a_board_with_a_corrupted_schedule_warns_and_keeps_drilling(tmp_path):
    doc = schedule.make(_eng(), 0.01)
    doc["ki"][1] += 7
    bad = tmp_path / "wob.json"
    bad.write_text(json.dumps(doc))
    sc = scenario.load(str(SHORT))
    sc.duration_s = 20.0
    cfg = runner.firmware_config(sc)
    link = links.VirtualBoard(cfg, files={"wob_schedule.json": bad})
    s = runner.Run(sc, runner.Options(firmware="micropython", progress=False), link=link).run()
    assert [f["code"] for f in s["faults"]] == [14]          # F_CONFIG: a warning, nothing stops
    assert s["final_state"] == "DRILLING"
    # the HIL itself refuses the same file up front, with the firmware's reason
    with pytest.raises(ValueError, match="checksum mismatch"):
        runner.firmware_config(_sched_scenario(tmp_path, bad))


def test_a_file_the_controller_would_refuse_is_refused_by_validate(tmp_path):
    """More breakpoints than the controller's table holds: validate must refuse it
    (rather than let the board raise at boot)."""
    e = {"variable": "depth", "x": [i * 0.01 for i in range(17)], "kp": [1e-4] * 17, "ki": [3e-5] * 17,
         "kd": [0.0] * 17, "tf_s": [0.05] * 17}
    with pytest.raises(ValueError):
        schedule.write(tmp_path / "s.json", e, 0.01)
