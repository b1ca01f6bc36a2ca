"""rigloop build / flash / vboard: mpy-cross bundles, mpremote onto the virtual
MicroPython board (real interpreter, real mpremote), verification, idempotency,
bad input, and the HIL driving the flashed board."""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from rigloop.firmware_tools import build as B
from rigloop.boards import flash as F
from rigloop.boards import vboard as vboard_cmd
from rigloop.cli import main as cli

HERE = Path(__file__).parent
SHORT = HERE / "scenarios" / "short.toml"


@pytest.fixture(scope="module")
def _keys(tmp_path_factory):
    return tmp_path_factory.mktemp("keys")


@pytest.fixture(autouse=True)
def key_dir(_keys, monkeypatch):
    """rigloop flash provisions the default rig's key: from a key store of the tests'
    own, never the user's ~/.config/rigloop/keys."""
    monkeypatch.setenv("RIGLOOP_KEY_DIR", str(_keys))
    return _keys


@pytest.fixture
def changed_firmware(tmp_path, monkeypatch):
    """A copy of the firmware tree the build uses, with one module changed (a new
    firmware version), so the repository's files are never touched."""
    import shutil
    from rigloop.firmware_tools import paths
    root = tmp_path / "firmware"
    shutil.copytree(paths.firmware_root(), root)

    def change(module: str):
        """Change ``module``; returns a function that changes it back."""
        f = root / "lib" / module
        text = f.read_text()
        f.write_text(text + "\n_CHANGED = 1\n")
        return lambda: f.write_text(text)
    monkeypatch.setattr(paths, "firmware_root", lambda: root)
    return change


def _files(man):
    return {e["path"]: e for e in man["files"]}


# ------------------------------------------------------------------------ build
def test_build_stm32_bundle_headers_and_manifest(tmp_path, capsys):
    assert cli(["build", "rig_controller", "--out", str(tmp_path / "b"), "--json"]) == 0
    man = json.loads(capsys.readouterr().out)
    files = _files(man)
    assert "/main.py" in files and "/lib/rc_board.mpy" in files and "/lib/rc_app.mpy" in files
    assert "/lib/rc_virtual_board.mpy" not in files and "/lib/rc_conformance.mpy" not in files
    for path, e in files.items():
        data = (tmp_path / "b" / path.lstrip("/")).read_bytes()
        import hashlib
        assert hashlib.sha256(data).hexdigest() == e["sha256"] and len(data) == e["bytes"]
        if path.endswith(".mpy"):
            assert data[0] == ord("M") and data[1] == B.MPY_MAJOR == e["mpy_major"]
    assert "emitting mpy v6" in man["mpy_cross"]
    assert man["total_bytes"] == sum(e["bytes"] for e in man["files"]) and not man["over_budget"]
    assert json.loads((tmp_path / "b" / "manifest.json").read_text())["files"] == man["files"]


def test_build_vboard_profile_has_its_own_board_layer(tmp_path):
    man = B.build("rig_controller", "vboard", tmp_path / "v")
    files = _files(man)
    assert "/lib/rc_virtual_board.mpy" in files and "/lib/rc_link.mpy" in files
    assert "/lib/rc_board.mpy" not in files
    assert "rc_virtual_board.start()" in (tmp_path / "v" / "main.py").read_text()


def test_build_over_budget_exits_1(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(B.BOARDS, "stm32", dataclasses.replace(B.BOARDS["stm32"], flash_budget=10_000))
    assert cli(["build", "rig_controller", "--out", str(tmp_path / "b")]) == 1
    assert "exceeds the stm32 budget" in capsys.readouterr().err


@pytest.mark.parametrize("args, msg", [
    (["build", "nosuch"], "unknown target"), (["build", "rig_controller", "--board", "esp99"], "unknown board"),
    (["build", "shorthop_tx", "--board", "vboard"], "no board layer"), (["build", "rig_controller", "--config", "/nonexistent.json"],
                                                 "not found")])
@pytest.mark.slow
def test_build_bad_input_exits_2(args, msg, tmp_path, capsys):
    assert cli(args + ["--out", str(tmp_path / "b")]) == 2
    assert msg in capsys.readouterr().err


@pytest.mark.slow
def test_build_rejects_a_garbage_config(tmp_path, capsys):
    bad = tmp_path / "rig_config.json"
    bad.write_bytes(b"\x00\xff{not json")
    assert cli(["build", "rig_controller", "--config", str(bad), "--out", str(tmp_path / "b")]) == 2
    assert "not valid JSON" in capsys.readouterr().err


# ---------------------------------------------------------------- virtual board
@pytest.fixture(scope="module")
def vboard(tmp_path_factory):
    flash_dir = tmp_path_factory.mktemp("vbflash")
    log = flash_dir.parent / "vboard-stderr.log"       # the board's own diagnostics, shown on failure
    with open(log, "w") as f:
        proc, repl, uart = vboard_cmd.start(flash_dir, log=f)
    yield repl, uart, flash_dir
    proc.terminate()
    proc.wait(5)


def _mpremote(port, *args):
    return subprocess.run([sys.executable, "-m", "mpremote", "connect", port, *args], capture_output=True,
                          text=True, timeout=60)


@pytest.mark.slow
def test_flash_verifies_and_mpremote_lists_the_files(vboard, capsys):
    repl, _, flash_dir = vboard
    assert cli(["flash", "rig_controller", "--port", repl, "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["verified"] is True and r["booted"] is True and "rigloop-rc" in r["boot_banner"]
    assert r["board"] == "vboard" and r["device"]["mpy_major"] == 6
    assert "/main.py" in r["copied"] and r["copied"][-1] == "/main.py"     # main.py swapped in last
    ls = _mpremote(repl, "fs", "ls", ":lib")
    assert ls.returncode == 0, ls.stderr
    assert {"rc_app.mpy", "rig_msgs.mpy", "rc_virtual_board.mpy"} <= set(ls.stdout.split())
    assert (flash_dir / "lib" / "rc_app.mpy").exists()                   # the filesystem persists on the host
    # the second flash with nothing changed copies nothing
    assert cli(["flash", "rig_controller", "--port", repl, "--json"]) == 0
    r2 = json.loads(capsys.readouterr().out)
    assert r2["copied"] == [] and r2["verified"] and r2["booted"]


def _tamper_and_reflash(repl, capsys, code: str) -> dict:
    """Flash, change the device's files with ``code`` (plain mpremote), flash again;
    returns the second flash's JSON report."""
    assert cli(["flash", "rig_controller", "--port", repl]) == 0
    p = _mpremote(repl, "exec", code)
    assert p.returncode == 0, p.stderr
    capsys.readouterr()
    assert cli(["flash", "rig_controller", "--port", repl, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.slow
def test_a_corrupted_file_on_the_device_is_found_and_replaced(vboard, capsys):
    repl, _, _ = vboard
    r = _tamper_and_reflash(repl, capsys, "f = open('/lib/fx.mpy', 'wb'); f.write(b'garbage'); f.close()")
    assert r["copied"] == ["/lib/fx.mpy"] and r["verified"]


@pytest.mark.slow
def test_config_push_is_atomic_keeps_the_previous_and_skips_code(vboard, tmp_path, capsys):
    repl, _, _ = vboard
    cfg = tmp_path / "rig_config.json"
    from rigloop.firmware_tools import fwconfig
    cfg.write_text(json.dumps(fwconfig.to_firmware(fwconfig.lab_rig())))
    assert cli(["flash", "rig_controller", "--port", repl, "--config", str(cfg), "--config-only", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["copied"] == ["/rig_config.json", "/rig_config.json.sig"] and r["verified"]   # signed config
    assert "config file" in r["boot_banner"]                              # the firmware loaded it
    cfg.write_text(cfg.read_text().replace('"dt_us": 10000', '"dt_us": 10000 '))
    assert cli(["flash", "rig_controller", "--port", repl, "--config", str(cfg), "--config-only", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["copied"] == ["/rig_config.json", "/rig_config.json.sig"]
    ls = _mpremote(repl, "fs", "ls", ":")
    assert "rig_config.json.bak" in ls.stdout and "rig_config.json.new" not in ls.stdout
    assert "rig_config.json.sig.bak" in ls.stdout                         # the previous one's signature


@pytest.mark.slow
def test_an_interrupted_flash_leaves_the_old_firmware_bootable(vboard, monkeypatch, capsys, changed_firmware):
    repl, _, _ = vboard
    assert cli(["flash", "rig_controller", "--port", repl]) == 0
    orig = F.write_file
    written = []

    def dying_write(t, path, data):
        if written:
            raise F.FlashError("simulated cable pull")
        written.append(path)
        orig(t, path, data)

    restore = changed_firmware("fx.py")                # a new firmware: fx.mpy and the manifest differ
    monkeypatch.setattr(F, "write_file", dying_write)
    assert cli(["flash", "rig_controller", "--port", repl]) == 2
    assert "simulated cable pull" in capsys.readouterr().err
    monkeypatch.setattr(F, "write_file", orig)
    assert written == ["/lib/fx.mpy.new"]
    # the device still holds the previous firmware, complete: nothing differs from its build
    restore()
    assert F.flash("rig_controller", repl, dry_run=True)["copied"] == []
    assert "fx.mpy.new" in _mpremote(repl, "fs", "ls", ":lib").stdout     # the half copy sits aside
    capsys.readouterr()
    assert cli(["flash", "rig_controller", "--port", repl, "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["booted"] and r["verified"] and r["removed_leftovers"] == ["/lib/fx.mpy.new"]


def test_a_device_with_another_mpy_version_is_refused(vboard, monkeypatch, capsys):
    repl, _, _ = vboard
    real = F.device_info
    monkeypatch.setattr(F, "device_info", lambda t: dict(real(t), mpy_major=5, micropython="1.19.1"))
    assert cli(["flash", "rig_controller", "--port", repl]) == 2
    err = capsys.readouterr().err
    assert ".mpy v5" in err and "update the board's MicroPython" in err


@pytest.mark.slow
def test_a_full_filesystem_is_refused(vboard, monkeypatch, capsys, changed_firmware):
    repl, _, _ = vboard
    monkeypatch.setattr(F, "free_bytes", lambda t: 100)
    changed_firmware("crc16.py")
    assert cli(["flash", "rig_controller", "--port", repl]) == 2
    assert "filesystem full" in capsys.readouterr().err


@pytest.mark.slow
def test_no_device_and_wrong_port(tmp_path, capsys):
    assert cli(["flash", "rig_controller", "--port", "socket://127.0.0.1:1"]) == 2
    assert "cannot open" in capsys.readouterr().err
    master, slave = os.openpty()             # a port where nothing answers
    try:
        assert cli(["flash", "rig_controller", "--port", os.ttyname(slave)]) == 2
    finally:
        os.close(master)
        os.close(slave)
    assert "no MicroPython raw REPL answered" in capsys.readouterr().err


@pytest.fixture
def fresh_vboard(tmp_path):
    """A virtual board of its own: after a dozen soft reboots in one Node process the
    WebAssembly interpreter has been seen to trap ("memory access out of bounds") in
    the UART feed, so the HIL run does not inherit the other tests' reboots."""
    log = tmp_path / "vboard-stderr.log"
    with open(log, "w") as f:
        proc, repl, uart = vboard_cmd.start(tmp_path / "vbflash", log=f)
    yield repl, uart, tmp_path / "vbflash"
    proc.terminate()
    proc.wait(5)


@pytest.mark.slow
def test_hil_drives_the_flashed_board_with_the_cpython_digest(fresh_vboard, capsys):
    repl, uart, flash_dir = fresh_vboard
    # (re)boots main.py; the HIL signs its frames with the test key, so the board holds it
    assert cli(["flash", "rig_controller", "--port", repl, "--test-key"]) == 0
    capsys.readouterr()
    rc = cli(["hil", "run", str(SHORT), "--firmware", "micropython", "--port", uart, "--json", "--no-progress"])
    board_log = (flash_dir.parent / "vboard-stderr.log").read_text()
    assert rc == 0, f"the board's log:\n{board_log}"
    on_board = json.loads(capsys.readouterr().out)
    assert cli(["hil", "run", str(SHORT), "--json", "--no-progress"]) == 0
    cpython = json.loads(capsys.readouterr().out)
    assert on_board["link"] == "micropython/serial(port)" and on_board["reached_target"]
    assert on_board["command_digest"] == cpython["command_digest"]


def test_build_refuses_to_wipe_a_directory_that_is_not_a_build(tmp_path, capsys):
    keep = tmp_path / "precious"
    keep.mkdir()
    (keep / "thesis.tex").write_text("x")
    assert cli(["build", "rig_controller", "--out", str(keep)]) == 2
    assert (keep / "thesis.tex").exists() and "not an earlier build" in capsys.readouterr().err


def test_flash_checks_pushed_files_before_writing(vboard, tmp_path, capsys):
    repl, _, _ = vboard
    odd = tmp_path / "my_config.json"
    odd.write_text("{}")
    assert cli(["flash", "rig_controller", "--port", repl, "--config", str(odd)]) == 2
    assert "reads only" in capsys.readouterr().err
    bad = tmp_path / "rig_config.json"
    bad.write_text('{"version": 1}')
    assert cli(["flash", "rig_controller", "--port", repl, "--config", str(bad)]) == 2
    assert "refused before flashing" in capsys.readouterr().err


def test_a_dropped_connection_is_a_clear_error(vboard, monkeypatch, capsys, changed_firmware):
    repl, _, _ = vboard
    changed_firmware("pid.py")

    def broken(t, path, data):
        raise OSError(32, "Broken pipe")
    monkeypatch.setattr(F, "write_file", broken)
    assert cli(["flash", "rig_controller", "--port", repl]) == 2
    err = capsys.readouterr().err
    assert "connection failed" in err and "Traceback" not in err


@pytest.mark.slow
def test_files_shadowing_the_bundle_are_removed(vboard, capsys):
    """A /lib/NAME.py beside the flashed NAME.mpy would win the import: flash removes it."""
    repl, _, _ = vboard
    r = _tamper_and_reflash(repl, capsys, "f = open('/lib/fx.py', 'w'); f.write('BROKEN = 1'); f.close()")
    assert "/lib/fx.py" in r["removed_leftovers"]
    assert "fx.py" not in _mpremote(repl, "fs", "ls", ":lib").stdout.split()
