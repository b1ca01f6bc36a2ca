"""The rigloop CLI: help, version, generated files up to date, config make/check."""
import json
import subprocess
import sys

from rigloop import __version__
import pytest


def rigloop(*args, **kw):
    return subprocess.run([sys.executable, "-m", "rigloop.cli", *args], capture_output=True, text=True, **kw)


@pytest.mark.slow
def test_help_and_version():
    p = rigloop("--help")
    assert p.returncode == 0 and "fw" in p.stdout and "config" in p.stdout
    p = rigloop("--version")
    assert p.returncode == 0 and __version__ in p.stdout


@pytest.mark.slow
def test_generated_files_are_up_to_date():
    assert rigloop("gen", "msgs", "--check").returncode == 0
    assert rigloop("gen", "defaults", "--check").returncode == 0


@pytest.mark.slow
def test_config_make_then_check(tmp_path):
    out = tmp_path / "rig_config.json"
    assert rigloop("config", "make", "-o", str(out)).returncode == 0
    assert rigloop("config", "check", str(out)).returncode == 0
    eng = tmp_path / "eng.json"
    eng.write_text(json.dumps({"defaults": {"wob_sp_n": 200.0}}))
    assert rigloop("config", "make", "--from", str(eng), "-o", str(out)).returncode == 0
    assert json.loads(out.read_text())["defaults"]["wob_sp_dn"] == 2000


@pytest.mark.slow
def test_config_errors_name_the_problem(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{ not json")
    p = rigloop("config", "check", str(bad))
    assert p.returncode == 1 and "not JSON" in p.stderr
    cfg = json.loads(rigloop("config", "make").stdout)
    cfg["limits"]["torque_op_max_cnm"] = 99999
    bad.write_text(json.dumps(cfg))
    p = rigloop("config", "check", str(bad))
    assert p.returncode == 1 and "torque_op_max_cnm" in p.stderr
    eng = tmp_path / "eng.json"
    eng.write_text(json.dumps({"limitz": {}}))
    p = rigloop("config", "make", "--from", str(eng))
    assert p.returncode == 2 and "limitz" in p.stderr
    assert rigloop("config", "check", str(tmp_path / "nope.json")).returncode == 2
