"""Safety bounds of the rig controller config (issue 20): one table in the firmware
(rc_config.SAFETY_BOUNDS / SAFETY_ORDER / SAFETY_PERIODS) enforced by the firmware's
validator, reported by `rigloop config` under the engineering key."""
from __future__ import annotations

import copy
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import rc_config
from rc_app import RigController
import rc_codes as C
from rigloop.firmware_tools import config, fwconfig, mp

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = sorted((ROOT / "hil" / "scenarios").glob("*.toml"))


def rigloop(*args):
    return subprocess.run([sys.executable, "-m", "rigloop.cli", *args], capture_output=True, text=True)


def fw(rig="lab"):
    return fwconfig.to_firmware(fwconfig.RIGS[rig]())


def with_value(cfg, sec, key, v):
    c = copy.deepcopy(cfg)
    c[sec][key] = v
    return c


def eng_key(sec, key):
    return fwconfig.ENG_KEYS[f"{sec}.{key}"][0]


BOUNDS = [pytest.param(i, id=f"{r[0]}.{r[1]}") for i, r in enumerate(rc_config.SAFETY_BOUNDS)]


def test_every_bounded_key_has_an_engineering_name_that_to_firmware_fills():
    lab = fwconfig.lab_rig()
    keys = {f"{r[0]}.{r[1]}" for r in rc_config.SAFETY_BOUNDS}
    keys |= {f"{r[0]}.{r[1]}" for r in rc_config.SAFETY_ORDER} | {f"{r[2]}.{r[3]}" for r in rc_config.SAFETY_ORDER}
    keys |= {f"{r[0]}.{r[1]}" for r in rc_config.SAFETY_PERIODS}
    assert keys <= set(fwconfig.ENG_KEYS)
    for k in keys:
        esec, ek = fwconfig.ENG_KEYS[k][0].split(".")
        assert ek in lab[esec], k
    # the safety-relevant keys the issue names are all bounded
    for k in ("safety.watchdog_ms", "safety.sensor_timeout_ms", "limits.torque_trip_cnm", "safety.stuck_ms",
              "safety.hook_min_dn", "safety.hook_max_dn", "limits.torque_op_max_cnm", "limits.vel_max_umps",
              "limits.wob_max_dn", "limits.rpm_max_drpm", "limits.rop_max_umps", "limits.duty_max_q14",
              "limits.vel_slew_umps", "sequence.pulloff_dmm", "limits.travel_max_dmm"):
        assert k in {f"{r[0]}.{r[1]}" for r in rc_config.SAFETY_BOUNDS}, k


@pytest.mark.parametrize("rig", sorted(fwconfig.RIGS))
def test_every_rig_set_is_inside_the_bounds(rig):
    cfg = fw(rig)
    assert rc_config.check_bounds(cfg) is None
    config.firmware_validate(cfg)


@pytest.mark.parametrize("i", BOUNDS)
def test_each_bound_refuses_just_outside_and_admits_the_bound(i):
    sec, key, lo, hi = rc_config.SAFETY_BOUNDS[i]
    base = fw()
    for v in (lo - 1, hi + 1):
        c = with_value(base, sec, key, v)
        assert rc_config.check_bounds(c) == (rc_config.T_BOUNDS, i)
        with pytest.raises(ValueError, match=f"{sec}.{key} = {v} out of range {lo}..{hi}"):
            rc_config.validate(c)
        with pytest.raises(ValueError) as ei:
            config.firmware_validate(c)
        msg = str(ei.value)
        assert msg.startswith(eng_key(sec, key) + " = ") and "out of range" in msg, msg
    for v in (lo, hi):
        hit = rc_config.check_bounds(with_value(base, sec, key, v))
        assert hit is None or hit[0] != rc_config.T_BOUNDS, (v, hit)


@pytest.mark.parametrize("i", BOUNDS)
def test_config_make_names_the_engineering_key_and_the_users_value(i):
    sec, key, lo, hi = rc_config.SAFETY_BOUNDS[i]
    name, factor, unit, per_step = fwconfig.ENG_KEYS[f"{sec}.{key}"]
    eng = fwconfig.lab_rig()
    if per_step:
        factor *= eng["dt_s"]
    esec, ek = name.split(".")
    v = (hi + 1) / factor
    if isinstance(eng[esec][ek], int):
        v = int(v)
    eng[esec][ek] = v
    with pytest.raises(ValueError) as ei:
        config.firmware_validate(fwconfig.to_firmware(eng), eng)
    msg = str(ei.value)
    assert msg.startswith(f"{name} = {v!r} out of range"), msg
    assert key not in msg or key == ek, msg        # the firmware key is not shown for make


def test_cross_key_rules():
    base = fw()
    for i, (sa, ka, sb, kb, strict) in enumerate(rc_config.SAFETY_ORDER):
        b = base[sb][kb]
        bad = with_value(base, sa, ka, b if strict else b + 1)
        if rc_config.check_bounds(bad) != (rc_config.T_ORDER, i):
            # a's own bound is tighter than b: move b inside a's range instead
            bad = with_value(base, sb, kb, base[sa][ka] if strict else base[sa][ka] - 1)
        assert rc_config.check_bounds(bad) == (rc_config.T_ORDER, i), (ka, kb)
        with pytest.raises(ValueError) as ei:
            config.firmware_validate(bad)
        msg = str(ei.value)
        assert msg.startswith(eng_key(sa, ka)) and eng_key(sb, kb) in msg, msg
        assert ("must be <" if strict else "must be <=") in msg
    # the equal case is allowed exactly where the rule is not strict
    assert rc_config.check_bounds(with_value(base, "limits", "torque_op_max_cnm",
                                             base["limits"]["torque_trip_cnm"])) is None
    c = with_value(base, "safety", "hook_min_dn", base["safety"]["hook_max_dn"])
    assert rc_config.check_bounds(c) == (rc_config.T_ORDER, 0)


def _period_case(i, d):
    """Lab config at the longest control period (dt_us 100000), the other timeouts at
    their upper bounds, timeout i set to n periods + d ms (None when its lower bound
    already implies the rule)."""
    sec, key, n = rc_config.SAFETY_PERIODS[i]
    c = fw()
    c["dt_us"] = 100000
    for s2, k2, _lo2, hi2 in rc_config.SAFETY_BOUNDS:
        if any(k2 == r[1] for r in rc_config.SAFETY_PERIODS):
            c[s2][k2] = hi2
    v = n * c["dt_us"] // 1000 + d
    lo = [r[2] for r in rc_config.SAFETY_BOUNDS if r[1] == key][0]
    if v < lo:
        return None
    c[sec][key] = v
    return c


def test_timeouts_span_control_periods():
    fired = 0
    for i, (sec, key, n) in enumerate(rc_config.SAFETY_PERIODS):
        c = _period_case(i, -1)
        if c is None:
            lo = [r[2] for r in rc_config.SAFETY_BOUNDS if r[1] == key][0]
            assert lo * 1000 >= n * 100000, key           # implied by the lower bound
            continue
        fired += 1
        assert rc_config.check_bounds(c) == (rc_config.T_PERIODS, i), key
        with pytest.raises(ValueError, match=eng_key(sec, key) + ".*control periods"):
            config.firmware_validate(c)
        assert rc_config.check_bounds(_period_case(i, 0)) is None, key
    assert fired >= 2


def test_the_issues_examples_are_refused():
    base = fw()
    for sec, key, v in (("safety", "watchdog_ms", 100000 * 1000), ("safety", "watchdog_ms", 0),
                        ("safety", "watchdog_ms", -500), ("limits", "torque_trip_cnm", 268000000 - 1),
                        ("safety", "stuck_ms", 0), ("safety", "sensor_timeout_ms", -100)):
        with pytest.raises(ValueError, match=eng_key(sec, key)):
            config.firmware_validate(with_value(base, sec, key, v))
    c = with_value(base, "safety", "hook_min_dn", 9000)
    c["safety"]["hook_max_dn"] = 1000
    with pytest.raises(ValueError, match="hook_min_n = 900.0 must be < safety.hook_max_n = 100.0"):
        config.firmware_validate(c)
    eng = fwconfig.lab_rig()
    eng["safety"]["watchdog_s"] = 100000.0
    with pytest.raises(ValueError, match=r"^safety.watchdog_s = 100000.0 out of range 0.05..5 s$"):
        config.firmware_validate(fwconfig.to_firmware(eng), eng)
    for sec, k in (("limits", "accel_max_m_s2"), ("sequence", "wob_ramp_n_s"), ("sequence", "rpm_ramp_rpm_s")):
        for v in (0.0, -1.0):
            eng = fwconfig.lab_rig()
            eng[sec][k] = v
            with pytest.raises(ValueError, match=f"{sec}.{k} = {v!r} must be > 0"):
                fwconfig.to_firmware(eng)


def test_an_earlier_error_is_not_replaced_by_a_bound(builtin_cfg):
    c = with_value(builtin_cfg, "safety", "watchdog_ms", 0)
    c["version"] = 2
    with pytest.raises(ValueError, match="version must be 1"):
        config.firmware_validate(c)


def test_boot_with_an_out_of_range_file_keeps_the_builtin_config(tmp_path, builtin_cfg):
    f = tmp_path / "rig_config.json"
    f.write_text(json.dumps(with_value(builtin_cfg, "safety", "watchdog_ms", 100000000)))
    ld = rc_config.load(str(f))
    assert ld.source == rc_config.SOURCE_INVALID and ld.cfg is rc_config.BUILTIN
    assert "safety.watchdog_ms = 100000000 out of range 50..5000" in ld.error
    ctrl = RigController(ld.cfg, ld.source, ld.error)
    assert ctrl.fault_code == C.F_CONFIG and ctrl.watchdog_us == builtin_cfg["safety"]["watchdog_ms"] * 1000


@pytest.mark.slow
def test_cli_exit_codes_and_messages(tmp_path):
    good = fw()
    f = tmp_path / "c.json"
    f.write_text(json.dumps(with_value(good, "safety", "watchdog_ms", 100000000)))
    p = rigloop("config", "check", str(f))
    assert p.returncode == 1 and "safety.watchdog_s = 100000.0 out of range 0.05..5 s" in p.stderr, p.stderr
    e = tmp_path / "eng.json"
    e.write_text(json.dumps({"limits": {"vel_max_m_s": 5.0}}))
    p = rigloop("config", "make", "--from", str(e))
    assert p.returncode == 2 and "limits.vel_max_m_s = 5.0 out of range 0.0001..0.2 m/s" in p.stderr, p.stderr
    assert "vel_max_umps" not in p.stderr
    f.write_text(json.dumps(good))
    assert rigloop("config", "check", str(f)).returncode == 0
    assert rigloop("config", "check", str(tmp_path / "missing.json")).returncode == 2


def _vectors():
    """(dt_us or None, [(section, key, value), ...]) cases around every rule."""
    base = fw()
    out = [(None, [])]
    for sec, key, lo, hi in rc_config.SAFETY_BOUNDS:
        for v in (lo - 1, lo, hi, hi + 1):
            out.append((None, [(sec, key, v)]))
    for sa, ka, sb, kb, _ in rc_config.SAFETY_ORDER:
        for d in (-1, 0, 1):
            out.append((None, [(sa, ka, base[sb][kb] + d)]))
    for i in range(len(rc_config.SAFETY_PERIODS)):
        for d in (-1, 0):
            c = _period_case(i, d)
            if c is not None:
                out.append((c["dt_us"], [(s, k, c[s][k]) for s, k, _ in rc_config.SAFETY_PERIODS]))
    return out


PARITY = r"""
import json
import re
import rc_config
from rc_defaults import BUILTIN
base = json.dumps(BUILTIN)
for dt, edits in VECTORS:
    c = json.loads(base)
    if dt is not None:
        c["dt_us"] = dt
    for sec, key, v in edits:
        c[sec][key] = v
    hit = rc_config.check_bounds(c)
    try:
        rc_config.validate(c)
        r = "ok"
    except ValueError as e:
        r = str(e)
    print(hit, r)
print("done", len(VECTORS))
"""


@pytest.mark.micropython
def test_validator_verdicts_identical_on_cpython_and_micropython():
    vec = _vectors()
    script = "VECTORS = " + repr(vec) + "\n" + PARITY
    a = mp.run_micropython("rig_controller", script)
    b = mp.run_cpython("rig_controller", script)
    assert a.returncode == 0, a.stderr
    assert b.returncode == 0, b.stderr
    assert b.stdout.strip().endswith(f"done {len(vec)}")
    lines = b.stdout.splitlines()
    assert sum(1 for x in lines if "out of range" in x) >= 2 * len(rc_config.SAFETY_BOUNDS)
    assert any(x.endswith(" ok") for x in lines) and any("control periods" in x for x in lines)
    # MicroPython prints a tuple the same way; compare verdicts line by line
    assert a.stdout.splitlines() == lines


@pytest.mark.slow
def test_bundled_scenarios_still_validate(capsys):
    from rigloop.cli import main as cli
    assert len(SCENARIOS) >= 10
    from rigloop_hil import runner, scenario
    for path in SCENARIOS:
        assert cli(["hil", "check", str(path)]) == 0, (path, capsys.readouterr())
        # the firmware config the HIL boots with passes the firmware's validator
        config.firmware_validate(runner.firmware_config(scenario.load(str(path))))


def test_the_readme_table_is_the_safety_bounds():
    # firmware/README.md's "Safety bounds" table is written by hand: it must list exactly
    # the firmware's SAFETY_BOUNDS, with the same firmware ranges
    text = (Path(__file__).resolve().parents[1] / "firmware" / "README.md").read_text()
    rows = re.findall(r"^\| `([\w.]+)` \| `([\w.]+)` \| [^|]+ \| (-?\d+)\.\.(-?\d+) \|", text, re.M)
    assert rows
    assert {(fk, int(lo), int(hi)) for _, fk, lo, hi in rows} == \
        {(f"{s}.{k}", lo, hi) for s, k, lo, hi in rc_config.SAFETY_BOUNDS}
