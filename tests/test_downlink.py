"""The downhole data path in a closed-loop HIL run: injected whirl and bit bounce reach
the surface decoder over the short hop, the tool bus and the 10 bit/s uplink; the
captures the run writes decode with ``rigloop decode`` to the same frames; a dead
short hop ends in 'unknown' flags, not a crash; bad [downhole]/[shorthop]/[mwd] tables."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from rigloop_hil import runner, scenario

DOWNHOLE = scenario.BUNDLED / "downhole.toml"


def _run(sc, **kw):
    kw.setdefault("progress", False)
    return runner.run(sc, runner.Options(**kw))


def _decode(path):
    p = subprocess.run([sys.executable, "-m", "rigloop.cli", "decode", str(path), "--json"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    recs = [json.loads(ln) for ln in p.stdout.splitlines() if ln.strip()]
    return recs[:-1], recs[-1]["stats"]


@pytest.fixture(scope="module")
def dh_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("downhole")
    return _run(scenario.load(str(DOWNHOLE)), out=out), out


def _flags_between(flags, kind, t0, t1):
    return [f[kind] for f in flags if t0 <= f["t_s"] <= t1]


@pytest.mark.slow
def test_surface_shows_whirl_then_bounce_within_the_latency_target(dh_run):
    s, _ = dh_run
    assert s["error"] is None and not s["twist_off"]
    d = s["downhole"]
    flags = d["surface_flags"]
    # whirl injected 20-35 s, bounce 50-65 s: flagged in those windows (plus latency), cleared after
    assert max(_flags_between(flags, "whirl", 20, 40)) >= 1
    assert max(_flags_between(flags, "bounce", 50, 70)) >= 1
    assert all(b in (0, 3) for b in _flags_between(flags, "bounce", 0, 50))
    assert flags[-1]["whirl"] == 0 and flags[-1]["bounce"] == 0
    lat = d["latency"]
    kinds = {(e["kind"], e["present"]) for e in lat["events"]}
    assert {("whirl", True), ("whirl", False), ("bounce", True), ("bounce", False)} <= kinds
    assert lat["missed"] == []
    assert lat["p95_s"] <= 5.0                        # the target at 10 bit/s
    assert all(e["latency_s"] > 2.8 for e in lat["events"])     # at least one uplink word: a real pipe


@pytest.mark.slow
def test_link_statistics_are_consistent(dh_run):
    s, _ = dh_run
    sh, ul, sf = s["downhole"]["shorthop"], s["downhole"]["uplink"], s["downhole"]["surface"]
    assert sh["packages_sent"] > 100 and sh["packages_dropped"] == 0
    assert sh["frames_ok"] >= sh["packages_sent"] - 1            # the last burst may be cut by the end
    assert sh["blocks_bad_crc"] == 0 and sh["lost_seq"] == 0
    assert sh["fec_corrections"] > 0                             # the channel is noisy, the code works
    assert sf["frames_valid"] == ul["words_sent"] and sf["crc_failures"] == 0
    assert ul["words_aborted"] <= ul["preempts"]       # an abort needs a pre-empting word
    assert s["downhole"]["toolbus"]["bad"] == 0


@pytest.mark.slow
def test_run_captures_decode_to_what_the_run_saw(dh_run):
    s, out = dh_run
    d = s["downhole"]
    recs, st = _decode(out / "shorthop.wav")
    assert st["frames_valid"] == d["shorthop"]["frames_ok"] and st["crc_failures"] == 0
    assert {r["type"] for r in recs} == {"ShInfo", "ShTxStatus"}
    assert any(r["signals"]["SevWhirl"] in ("mild", "severe") for r in recs if r["type"] == "ShInfo")
    words, st = _decode(out / "uplink.bits")
    assert st["frames_valid"] == d["surface"]["frames_valid"]
    surface = [json.loads(ln) for ln in (out / "surface.jsonl").read_text().splitlines()]
    assert [(w["word"], w["payload"]) for w in words] == [(w["word"], w["payload"]) for w in surface]
    frames, st = _decode(out / "toolbus.asc")
    assert st["frames_valid"] == st["frames_total"] > 100
    names = {f["name"] for f in frames}
    assert {"DhSeverity", "DhDrilling", "UplinkWord", "MwdStatus", "ShLinkStats"} <= names
    assert (out / "downhole.npy").stat().st_size > 1000


@pytest.mark.slow
def test_dead_short_hop_reports_unknown_not_clear(tmp_path):
    f = tmp_path / "dead.toml"
    f.write_text(DOWNHOLE.read_text().replace("duration_s = 80.0", "duration_s = 15.0")
                 .replace("ebn0_db = 8.0", "ebn0_db = -6.0"))
    s = _run(scenario.load(str(f)))
    assert s["error"] is None
    d = s["downhole"]
    assert d["shorthop"]["frames_ok"] <= 2
    # whatever reached the surface says 'unknown' (3), never a false all-clear
    assert d["surface_flags"] and all(f["whirl"] == 3 for f in d["surface_flags"])


@pytest.mark.parametrize("extra,msg", [
    ('[shorthop]\nwarp = 1\n', "[shorthop]: unknown key 'warp'"),
    ('[mwd]\nbit_rate = 50\n', "bit_rate = 50.0: must be 1..20"),
    ('[shorthop]\ncoded = 1\n', "key 'coded' must be true or false"),
    ('[shorthop.rx]\nfall_packages = 0\n', "fall_packages >= 1"),
    ('[[downhole.dysfunction]]\nkind = "wobble"\nt = 1\n', "kind"),
])
def test_bad_tables_are_named(tmp_path, extra, msg):
    base = ('name = "x"\nduration_s = 5\n[downhole]\nset = "lab"\n' if "downhole." in extra
            else 'name = "x"\nduration_s = 5\n[downhole]\n')
    f = tmp_path / "bad.toml"
    f.write_text(base + extra)
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.load(str(f))
    assert msg in str(e.value) and str(f) in str(e.value)


def test_shorthop_without_downhole_is_refused(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('name = "x"\n[mwd]\nbit_rate = 5\n')
    with pytest.raises(scenario.ScenarioError, match="need an enabled"):
        scenario.load(str(f))


PLAN_SC = '''
name = "plan"
duration_s = 25.0
stop_on_done = false
expect = "downhole"
[program]
wob_n = 150.0
rpm = 600.0
rop_limit_m_s = 0.005
target_depth_m = 0.42
[downhole]
set = "lab"
[downhole.plan]
inclination_deg = 20.0
azimuth_deg = 80.0
stand_m = 0
segments = [{kind = "slide", build_deg = 30.0, toolface_deg = 0.0, dls_deg_30m = 60.0, rop_m_h = 600.0}]
[shorthop]
ebn0_db = 10.0
'''


@pytest.mark.slow
def test_the_hole_follows_a_drill_plan_and_the_tool_bus_reports_its_inclination(tmp_path):
    """[downhole.plan]: the HIL's downhole sensors take the hole's direction from a drill
    plan; the transmitter's orientation filter sees it and the receiver forwards it."""
    f = tmp_path / "plan.toml"
    f.write_text(PLAN_SC)
    sc = scenario.load(str(f))
    s = _run(sc, out=tmp_path / "out")
    o = s["downhole"]["orientation"]
    assert o["followed_plan"] and o["hole_inclination_deg"] > 25.0      # built from 20 deg
    # the last DhClass on the tool bus (sent at most a window + a burst earlier) agrees
    # with the hole, within what the build covers in that time (1.2 deg/s at this rate)
    assert abs(o["toolbus_inclination_deg"] - o["hole_inclination_deg"]) < 2.0
    frames, _ = _decode(tmp_path / "out" / "toolbus.asc")
    got = [(f["t"], f["signals"]["DhInclination"]) for f in frames if f["name"] == "DhClass"
           and f["signals"]["DhInclination"] < 655]
    assert got[-1][1] - got[0][1] > 5.0                                   # it builds
    # against the plan's own inclination half a window earlier (the package's age)
    from rigloop_hil.drillplan import NO_VIBRATION, plan_from_table
    plan, hz = plan_from_table(sc.downhole.plan)
    rec = plan.simulate(duration_s=sc.duration_s, fs_hz=hz, sensors="ideal", vibration=NO_VIBRATION)
    err = np.array([inc - rec.inclination_deg[min(int((t - 0.5) * hz), len(rec.t) - 1)] for t, inc in got])
    assert np.median(np.abs(err)) < 0.5, err
    assert np.percentile(np.abs(err), 90) < 2.0, err     # layer changes shake the filter briefly


def test_bad_plan_tables_are_named(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('name = "x"\nduration_s = 5\n[downhole.plan]\nsegments = [{kind = "slide", build_deg = 5}]\n')
    with pytest.raises(scenario.ScenarioError, match=r"plan segment #1"):
        scenario.load(str(f))
    f.write_text('name = "x"\nduration_s = 5\n[downhole.plan]\nsegments = [{kind = "drift"}]\n')
    with pytest.raises(scenario.ScenarioError, match=r"kind = rotate, slide or hold"):
        scenario.load(str(f))
