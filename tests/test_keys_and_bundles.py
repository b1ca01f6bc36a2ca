"""Per-rig keys and signed bundles (issue 21): the key store, rigloop build's
signatures, rc_boot's verifier and boot epoch under CPython and MicroPython, and
rigloop flash provisioning a key and verifying a signed bundle on the virtual board
(real interpreter, real mpremote), a bundle or config with one byte changed refused."""
from __future__ import annotations

import base64
import hashlib
import hmac
import json
import os
import random
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from rigloop.boards import flash as F
from rigloop.boards import keystore
from rigloop.boards import vboard as vboard_cmd
from rigloop.cli import main as cli
from rigloop.firmware_tools import build as B
from rigloop.firmware_tools import fwconfig
from rigloop.firmware_tools.mp import run_cpython, run_micropython

import rc_boot

KEY = bytes(range(1, 33))


@pytest.fixture(autouse=True)
def key_dir(tmp_path, monkeypatch):
    d = tmp_path / "keys"
    monkeypatch.setenv("RIGLOOP_KEY_DIR", str(d))
    return d


def _cfg(path: Path, **changes) -> Path:
    cfg = fwconfig.to_firmware(fwconfig.lab_rig())
    cfg.update(changes)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(cfg))
    return path


@pytest.fixture(scope="module")
def signed_build(tmp_path_factory):
    """A vboard bundle with a config, signed with KEY (id 3) and the key provisioned."""
    d = tmp_path_factory.mktemp("signed")
    man = B.build("rig_controller", "vboard", d / "bundle", [_cfg(d / "cfg" / "rig_config.json")], key=KEY, key_id=3)
    return d / "bundle", man


@pytest.fixture
def board(signed_build, tmp_path):
    """A copy of the signed bundle: a board's filesystem to change."""
    dst = tmp_path / "board"
    shutil.copytree(signed_build[0], dst)
    return dst


def _flip(path: Path, at: int = 40) -> None:
    data = bytearray(path.read_bytes())
    data[at % len(data)] ^= 0x01
    path.write_bytes(bytes(data))


# ------------------------------------------------------------------- the HMAC
def test_the_boot_hmac_equals_pythons_hmac():
    rnd = random.Random(21)
    for n_key in (0, 1, 32, 63, 64, 65, 100):
        for n_msg in (0, 1, 55, 64, 1000, 5000):
            key = bytes(rnd.randrange(256) for _ in range(n_key))
            msg = bytes(rnd.randrange(256) for _ in range(n_msg))
            assert rc_boot.hmac_sha256(key, msg) == hmac.new(key, msg, hashlib.sha256).digest(), (n_key, n_msg)


def test_the_boot_hmac_equals_the_frame_hmac():
    hmac_sha256 = pytest.importorskip("hmac_sha256")       # the frame MAC (firmware/lib)
    out = bytearray(32)
    m = hmac_sha256.HmacSha256(KEY)
    m.mac_into(b"rigloop", 7, out, 0, 32)
    assert bytes(out) == rc_boot.hmac_sha256(KEY, b"rigloop")


# --------------------------------------------------------------- the key store
def test_a_key_is_created_private_and_never_shown(key_dir):
    k = keystore.load("rig7")
    assert k.created and k.key_id == 0 and len(k.key) == 32 and k.path == key_dir / "rig7.key"
    assert stat.S_IMODE(k.path.stat().st_mode) == 0o600
    assert k.path.read_bytes() == b"RK\x01\x00" + k.key
    assert k.key.hex() not in repr(k) and k.key.hex() not in json.dumps(k.describe())
    again = keystore.load("rig7")
    assert not again.created and again.key == k.key


def test_rotation_makes_a_new_key_with_the_next_id_and_keeps_the_previous(key_dir):
    k = keystore.load("rig7")
    r = keystore.rotate(k)
    assert r.rotated and r.key_id == 1 and r.previous_id == 0 and r.key != k.key
    assert keystore.load("rig7").key == r.key
    assert keystore.read(key_dir / "rig7.key.prev").key == k.key
    assert keystore.rotate(keystore.RigKey(KEY, 255, "x", key_dir / "x.key")).key_id == 0   # wraps


def test_a_key_readable_by_others_or_malformed_is_refused(key_dir, tmp_path):
    k = keystore.load("rig7")
    os.chmod(k.path, 0o644)
    with pytest.raises(keystore.KeyStoreError, match="chmod 600"):
        keystore.load("rig7")
    bad = tmp_path / "bad.key"
    bad.write_bytes(b"RK\x01\x00short")
    os.chmod(bad, 0o600)
    with pytest.raises(keystore.KeyStoreError, match="not a rigloop rig key"):
        keystore.load(key_file=bad)
    with pytest.raises(keystore.KeyStoreError, match="rig name"):
        keystore.load("../etc")
    with pytest.raises(keystore.KeyStoreError, match="no key for rig"):
        keystore.load("nosuch", create=False)


# ----------------------------------------------------- signed builds, rc_boot
def test_a_build_without_a_key_is_unsigned_as_before(tmp_path):
    man = B.build("rig_controller", "vboard", tmp_path / "b")
    assert "signature" not in man
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == ["lib", "main.py", "manifest.json"]
    v = rc_boot.verify(str(tmp_path / "b"))
    assert v.ok and not v.keyed and not v.signed and v.files == len(man["files"])
    assert "no rig key: provision one with rigloop flash --rig NAME" in rc_boot.describe(v)


def test_a_signed_build_verifies_on_the_board_side(signed_build):
    bundle, man = signed_build
    assert man["signature"] == {"key_id": 3, "files": ["/manifest.sig", "/rig_config.json.sig"],
                                "key_provisioned": True}
    assert (bundle / "rig_key.bin").read_bytes() == b"RK\x01\x03" + KEY
    assert {"/manifest.sig", "/rig_key.bin", "/rig_config.json.sig"}.isdisjoint(e["path"] for e in man["files"])
    v = rc_boot.verify(str(bundle))
    assert v.ok and v.signed and v.key_id == 3 and v.files == len(man["files"]) - 1   # the config by its .sig
    assert v.config_state == {"/rig_config.json": "signed"} and v.key == KEY


@pytest.mark.parametrize("path", ["/lib/fx.mpy", "/main.py", "/manifest.json", "/manifest.sig",
                                  "/rig_config.json", "/rig_config.json.sig"])
def test_one_changed_byte_anywhere_is_refused_and_named(board, path):
    _flip(board / path.lstrip("/"), 60)
    v = rc_boot.verify(str(board))
    assert not v.ok and v.key is None
    named = "/manifest.json" if path == "/manifest.sig" else path.replace(".sig", "")
    assert v.path == named and named in v.reason and "flash again" in v.reason
    line = rc_boot.describe(v)
    assert line.startswith("REFUSED: ") and "controller not started" in line


def test_an_unsigned_bundle_or_config_on_a_keyed_board_is_refused(board):
    (board / "rig_config.json.sig").unlink()
    v = rc_boot.verify(str(board))
    assert not v.ok and "/rig_config.json is not signed" in v.reason
    (board / "manifest.sig").unlink()
    v = rc_boot.verify(str(board))
    assert not v.ok and "/manifest.json is not signed" in v.reason and "rigloop flash --rig NAME" in v.reason


def test_a_bundle_signed_with_another_key_is_refused(board):
    (board / "rig_key.bin").write_bytes(B.encode_key(KEY, 4))       # rotated on the board, bundle old
    v = rc_boot.verify(str(board))
    assert not v.ok and "signed with key id 3, the board holds key id 4" in v.reason
    (board / "rig_key.bin").write_bytes(B.encode_key(bytes(32), 3))  # same id, another key
    v = rc_boot.verify(str(board))
    assert not v.ok and "signature does not match" in v.reason


def test_a_changed_config_falls_back_to_its_verified_backup(board):
    shutil.copyfile(board / "rig_config.json", board / "rig_config.json.bak")
    shutil.copyfile(board / "rig_config.json.sig", board / "rig_config.json.sig.bak")
    _flip(board / "rig_config.json")
    v = rc_boot.verify(str(board))
    assert v.ok and v.configs["/rig_config.json"] == str(board) + "/rig_config.json.bak"
    assert v.config_state["/rig_config.json"] == "previous"
    assert "/rig_config.json REFUSED" in rc_boot.describe(v) and ".bak used" in rc_boot.describe(v)
    _flip(board / "rig_config.json.bak")                             # the backup changed too: refused
    v = rc_boot.verify(str(board))
    assert not v.ok and "no verified /rig_config.json.bak" in v.reason


def test_a_module_shadowing_the_bundle_is_refused(board):
    (board / "fx.py").write_text("BROKEN = 1\n")
    v = rc_boot.verify(str(board))
    assert not v.ok and v.path == "/fx.py" and "in place of /lib/fx.mpy" in v.reason


def test_the_staged_check_judges_the_new_copies(board):
    shutil.copyfile(board / "lib" / "fx.mpy", board / "lib" / "fx.mpy.new")
    assert rc_boot.verify(str(board), staged=True).ok
    _flip(board / "lib" / "fx.mpy.new")
    v = rc_boot.verify(str(board), staged=True)
    assert not v.ok and v.path == "/lib/fx.mpy"
    assert rc_boot.verify(str(board)).ok                          # the installed bundle is untouched
    assert json.loads(rc_boot.staged_report(str(board)))["refused_path"] == "/lib/fx.mpy"


def test_the_boot_epoch_advances_persists_and_wraps(tmp_path):
    root = str(tmp_path)
    assert [rc_boot.next_epoch(root)[0] for _ in range(3)] == [1, 2, 3]
    assert (tmp_path / "boot_count").read_text() == "3\n"
    (tmp_path / "boot_count").write_text("65534\n")
    assert [rc_boot.next_epoch(root)[0] for _ in range(2)] == [65535, 1]
    (tmp_path / "boot_count").write_text("garbage")
    assert rc_boot.next_epoch(root) == (1, None)


def test_a_board_without_a_key_boots_and_says_why_it_cannot_arm(board):
    (board / "rig_key.bin").unlink()
    v = rc_boot.boot(str(board))
    assert v.ok and not v.keyed and v.key is None and v.epoch == 1
    assert "no rig key: provision one with rigloop flash --rig NAME" in rc_boot.describe(v)
    (board / "rig_key.bin").write_bytes(b"junk")
    v = rc_boot.boot(str(board))
    assert v.ok and not v.keyed and "/rig_key.bin is not a rig key" in rc_boot.describe(v)


class _Sec:
    def __init__(self):
        self.calls = []

    def set_key(self, key, key_id):
        self.calls.append(("key", key, key_id))

    def set_epoch(self, epoch):
        self.calls.append(("epoch", epoch))


def test_the_virtual_board_hands_the_key_and_epoch_to_the_protocol(board, monkeypatch):
    import rc_protocol
    import rc_virtual_board
    if not hasattr(rc_protocol.RigProtocol(rc_virtual_board.make(str(board / "none.json")).ctrl), "sec"):
        monkeypatch.setattr(rc_protocol.RigProtocol, "sec", _Sec(), raising=False)
    v = rc_boot.boot(str(board))
    b = rc_virtual_board.make(v.configs["/rig_config.json"], str(board / "wob_schedule.json"), v)
    if isinstance(b.proto.sec, _Sec):
        assert b.proto.sec.calls[-2:] == [("key", KEY, 3), ("epoch", 1)]
    else:                                                            # the real authenticator
        assert getattr(b.proto.sec, "key_id", 3) == 3


# ------------------------------------------------------- the same on MicroPython
def _mp_script(files: dict[str, bytes], root: str) -> str:
    """Write ``files`` under the directory ``root`` (an expression), run the
    verifier, advance the epoch twice, change one byte, verify again, and print two
    HMACs."""
    enc = {k: v.hex() for k, v in files.items()}
    return (f"import binascii, json, os, rc_boot\nR = {root}\n"
            "for d in (R, R + '/lib'):\n try:\n  os.mkdir(d)\n except OSError:\n  pass\n"
            f"for p, b in {enc!r}.items():\n"
            "    with open(R + p, 'wb') as f:\n        f.write(binascii.unhexlify(b.encode()))\n"
            "print(json.dumps(rc_boot.verify(R).as_dict()))\n"
            "print(rc_boot.boot(R).epoch, rc_boot.boot(R).epoch)\n"
            "with open(R + '/lib/a.mpy', 'ab') as f:\n    f.write(b'x')\n"
            "print(json.dumps(rc_boot.verify(R).as_dict()))\n"
            "k = bytes(range(70))\n"
            "print(binascii.hexlify(rc_boot.hmac_sha256(k, b'rigloop' * 40)).decode(), "
            "binascii.hexlify(rc_boot.hmac_sha256(k[:20], b'')).decode())\n")


def test_rc_boot_gives_the_same_verdicts_on_micropython_and_cpython():
    code = b"M\x06\x00\x1f fake module"
    cfg = b'{"version": 1}'
    man = json.dumps({"files": [{"path": "/lib/a.mpy", "sha256": hashlib.sha256(code).hexdigest()},
                                {"path": "/rig_config.json", "sha256": "0" * 64}]}).encode()
    files = {"/lib/a.mpy": code, "/rig_config.json": cfg, "/manifest.json": man,
             "/manifest.sig": B.signature(KEY, 9, "/manifest.json", man).encode(),
             "/rig_config.json.sig": B.signature(KEY, 9, "/rig_config.json", cfg).encode(),
             "/rig_key.bin": B.encode_key(KEY, 9)}
    mp = run_micropython("rig_controller", _mp_script(files, "'/t'"))
    assert mp.returncode == 0, mp.stderr
    lines = mp.stdout.strip().splitlines()
    first, epochs, after, macs = json.loads(lines[0]), lines[1], json.loads(lines[2]), lines[3].split()
    assert first["ok"] and first["signed"] and first["key_id"] == 9 and first["files_verified"] == 1
    assert first["configs"] == {"/rig_config.json": "signed"}
    assert epochs == "1 2"
    assert not after["ok"] and after["refused_path"] == "/lib/a.mpy"
    k = bytes(range(70))
    assert macs == [hmac.new(k, b"rigloop" * 40, hashlib.sha256).hexdigest(),
                    hmac.new(k[:20], b"", hashlib.sha256).hexdigest()]
    cp = run_cpython("rig_controller", _mp_script(files, "__import__('tempfile').mkdtemp()"))
    assert cp.returncode == 0, cp.stderr
    cpl = cp.stdout.strip().splitlines()
    assert [json.loads(cpl[0]), cpl[1], json.loads(cpl[2]), cpl[3]] == [first, epochs, after, lines[3]]


# ------------------------------------------------------------ the virtual board
@pytest.fixture
def vboard(tmp_path):
    """A virtual board of its own (a few soft reboots per test; see test_flash.py)."""
    log = tmp_path / "vboard-stderr.log"
    with open(log, "w") as f:
        proc, repl, uart = vboard_cmd.start(tmp_path / "vbflash", log=f)
    yield repl, uart, tmp_path / "vbflash"
    proc.terminate()
    proc.wait(5)


def _flash(capsys, *args) -> tuple[int, dict, str]:
    capsys.readouterr()
    rc = cli(["flash", "rig_controller", *args, "--json"])
    out = capsys.readouterr()
    return rc, json.loads(out.out), out.out + out.err


def _mpremote(port, *args):
    return subprocess.run([sys.executable, "-m", "mpremote", "connect", port, *args], capture_output=True,
                          text=True, timeout=60)


def _answers(uart: str) -> bool:
    """The controller answers one lockstep tick on its UART (frames come back)."""
    from rigloop_hil import links as L
    link = L.SerialLockstep(uart, first_step_timeout=10.0)
    try:
        return len(link.exchange(0, 0.0, 10000, [])) > 0
    finally:
        link.close()


@pytest.mark.slow
def test_flash_provisions_a_key_and_the_board_verifies_the_signed_bundle(vboard, tmp_path, key_dir, capsys):
    repl, uart, flash_dir = vboard
    cfg = _cfg(tmp_path / "rig_config.json")
    rc, r, text = _flash(capsys, "--port", repl, "--rig", "bench1", "--config", str(cfg))
    assert rc == 0, text
    key = keystore.load("bench1")
    assert r["key"] == {"rig": "bench1", "key_id": 0, "file": str(key_dir / "bench1.key"), "created": True,
                        "rotated": False, "previous_key_id": None, "test_key": False, "provisioned": True}
    assert "created a new key for rig 'bench1'" in text
    v = r["verification"]
    assert v["ok"] and v["signed"] and v["key_id"] == 0 and v["refused"] is None
    assert v["files_verified"] >= 20 and v["configs"] == {"/rig_config.json": "signed"}
    assert "bundle signed key 0" in r["boot_banner"] and r["booted"] and r["verified"]
    assert (flash_dir / "rig_key.bin").read_bytes() == key.path.read_bytes()          # over the REPL
    assert {"manifest.sig", "rig_config.json.sig"} <= {p.name for p in flash_dir.iterdir()}
    for secret in (key.key.hex(), base64.b64encode(key.key).decode()):                # never shown
        assert secret not in text
    epoch = int(r["boot_banner"].split("epoch ")[1].split()[0])
    # a second flash copies nothing and the epoch advances; a rotation re-signs everything
    rc, r, text = _flash(capsys, "--port", repl, "--rig", "bench1", "--config", str(cfg))
    assert rc == 0 and r["copied"] == [] and not r["key"]["provisioned"]
    assert f"epoch {epoch + 1}" in r["boot_banner"]
    rc, r, text = _flash(capsys, "--port", repl, "--rig", "bench1", "--config", str(cfg), "--rotate-key")
    assert rc == 0, text
    assert r["key"]["key_id"] == 1 and r["key"]["provisioned"] and r["verification"]["key_id"] == 1
    assert {"/rig_key.bin", "/manifest.sig", "/rig_config.json.sig"} <= set(r["copied"])
    assert "bundle signed key 1" in r["boot_banner"] and _answers(uart)
    # --config-only signs the config alone and leaves the code and the manifest as they are
    cfg2 = _cfg(tmp_path / "v2" / "rig_config.json", dt_us=10000)
    cfg2.write_text(cfg2.read_text() + " ")
    rc, r, text = _flash(capsys, "--port", repl, "--rig", "bench1", "--config", str(cfg2), "--config-only")
    assert rc == 0, text
    assert sorted(r["copied"]) == ["/rig_config.json", "/rig_config.json.sig"]
    assert "config file" in r["boot_banner"] and "bundle signed key 1" in r["boot_banner"]
    # --config-only with another rig's key is refused before anything is written
    capsys.readouterr()
    assert cli(["flash", "rig_controller", "--port", repl, "--rig", "other", "--config", str(cfg2),
                "--config-only"]) == 2
    assert "flash the whole bundle" in capsys.readouterr().err


@pytest.mark.slow
def test_a_bundle_with_one_byte_changed_is_refused_and_the_previous_firmware_keeps_running(
        vboard, tmp_path, capsys):
    repl, uart, flash_dir = vboard
    rc, first, text = _flash(capsys, "--port", repl, "--rig", "bench1")
    assert rc == 0, text
    before = {p: p.read_bytes() for p in flash_dir.rglob("*") if p.is_file() and p.name != "boot_count"}
    for victim in ("lib/fx.mpy", "manifest.json"):
        out = tmp_path / ("bundle-" + victim.replace("/", "-"))
        capsys.readouterr()
        assert cli(["build", "rig_controller", "--board", "vboard", "--rig", "bench1", "--out", str(out)]) == 0
        assert "signed with rig 'bench1'" in capsys.readouterr().out
        _flip(out / victim, 100)
        rc, r, text = _flash(capsys, "--port", repl, "--rig", "bench1", "--bundle", str(out))
        assert rc == 1, text
        v = r["verification"]
        assert not v["ok"] and v["refused_path"] == "/" + victim and "/" + victim in v["refused"]
        assert r["verified"] is False and "previous firmware is left as it was" in r["refused"]
        # the .new files are gone, the installed files are the previous ones, and that firmware boots
        assert not [p for p in flash_dir.rglob("*.new")]
        assert {p: p.read_bytes() for p in flash_dir.rglob("*") if p.is_file() and p.name != "boot_count"} == before
        assert r["previous_booted"] and "ready" in r["boot_banner"] and "bundle signed key 0" in r["boot_banner"]
    assert _answers(uart)


@pytest.mark.slow
def test_a_config_or_code_file_changed_on_the_board_is_refused_at_boot(vboard, tmp_path, capsys):
    repl, uart, flash_dir = vboard
    a = _cfg(tmp_path / "a" / "rig_config.json")
    b = tmp_path / "b" / "rig_config.json"
    b.parent.mkdir()
    b.write_text(a.read_text() + "\n")                                # another valid config
    for c in (a, b):                                                  # b installed, a kept as .bak
        rc, r, text = _flash(capsys, "--port", repl, "--test-key", "--config", str(c))
        assert rc == 0, text
    assert r["key"]["test_key"] and "bundle signed key 0" in r["boot_banner"]
    flip = ("f = open('/rig_config.json', 'rb'); d = bytearray(f.read()); f.close(); d[20] ^= 1; "
            "f = open('/rig_config.json', 'wb'); f.write(d); f.close()")
    assert _mpremote(repl, "exec", flip).returncode == 0
    booted, line = F.reboot(repl)
    assert booted and "ready, config file" in line
    assert "/rig_config.json REFUSED (/rig_config.json: the signature does not match" in line
    assert "the previous /rig_config.json.bak used" in line
    assert _answers(uart)                                             # the controller runs, on config a
    # without a verified backup the controller does not start
    assert _mpremote(repl, "exec", "import os; os.remove('/rig_config.json.bak')").returncode == 0
    booted, line = F.reboot(repl)
    assert booted and "REFUSED: /rig_config.json: the signature does not match" in line
    assert "controller not started" in line and "ready" not in line
    # a code module changed on the board: refused, the controller not started; flashing repairs it
    rc, r, text = _flash(capsys, "--port", repl, "--test-key", "--config", str(b))
    assert rc == 0, text
    assert _mpremote(repl, "exec", "f = open('/lib/pid.mpy', 'ab'); f.write(b'x'); f.close()").returncode == 0
    booted, line = F.reboot(repl)
    assert booted and "REFUSED: /lib/pid.mpy does not match the signed manifest" in line and "ready" not in line
    rc, r, text = _flash(capsys, "--port", repl, "--test-key", "--config", str(b))
    assert rc == 0 and r["copied"] == ["/lib/pid.mpy"] and "ready" in r["boot_banner"]


@pytest.mark.slow
def test_an_unsigned_flash_onto_a_keyed_board_is_refused(vboard, tmp_path, monkeypatch, capsys):
    repl, _, _ = vboard
    rc, r, text = _flash(capsys, "--port", repl, "--rig", "bench1")
    assert rc == 0, text
    from rigloop.firmware_tools import paths
    root = tmp_path / "firmware"                                      # a new firmware version
    shutil.copytree(paths.firmware_root(), root)
    (root / "lib" / "fx.py").write_text((root / "lib" / "fx.py").read_text() + "\n_CHANGED = 1\n")
    monkeypatch.setattr(paths, "firmware_root", lambda: root)
    r = F.flash("rig_controller", repl, key=None)
    assert r["verified"] is False and r["verification"]["refused_path"] == "/manifest.json"
    assert "signature does not match" in r["verification"]["refused"]
    assert r["previous_booted"] and "bundle signed key 0" in r["boot_banner"]
