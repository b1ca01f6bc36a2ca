"""``rigloop flash``: put a firmware build on a MicroPython board with mpremote.

examples::

    rigloop flash rig_controller --port /dev/ttyACM0 --rig rig7              # key created if missing
    rigloop flash rig_controller --port socket://127.0.0.1:PORT --json     # the virtual board
    rigloop flash rig_controller --port /dev/ttyACM0 --rig rig7 --config rig_config.json --config-only
    rigloop flash rig_controller --port /dev/ttyACM0 --rig rig7 --rotate-key
    rigloop flash rig_controller --port /dev/ttyACM0 --rig rig7 --bundle build/rc-signed   # a signed build
    rigloop flash rig_controller --port /dev/ttyACM0 --dry-run

What it does, in order:

1. Takes the rig's key from the key store (``--rig NAME``, default "rig", in
   ``$RIGLOOP_KEY_DIR`` or ``~/.config/rigloop/keys/``; ``--key-file PATH``),
   creating it if missing; ``--rotate-key`` makes a new one with the next key id
   (the previous kept as ``FILE.prev``); ``--test-key`` takes the HIL's public key.
2. Connects with mpremote's transport (raw REPL, no reset) and reads the device's
   MicroPython version, ``.mpy`` version and platform; a device whose .mpy major
   version is not the build's (6) is refused before anything is written.
3. Builds the target for the device's board profile (``rigloop build``; the platform
   picks the profile unless ``--board`` is given) and signs the manifest and the
   config files with the key (``/manifest.sig``, ``/NAME.sig``) - or takes the signed
   build ``--bundle DIR`` as it is (never re-signed).
4. Compares every file's SHA-256 on the device with the build; only files that differ
   are copied (a second flash with nothing changed copies nothing).  The key goes
   over the REPL as ``/rig_key.bin`` like any other file: never on the CAN bus or the
   firmware's UART, never printed.
5. Copies each file under a temporary name (``NAME.new``) and checks its hash, then
   runs the board's own verifier (rc_boot, sent over the REPL) on the new files: the
   signature of the manifest and of each config, every listed file's SHA-256.  A
   refusal removes the ``.new`` files, soft-resets the board so the previous
   firmware runs again, and exits 1 with the reason.  Otherwise the files are
   renamed into place, ``main.py`` last - an interrupted copy leaves the previous
   firmware bootable.  Config files and their signatures keep the previous version
   as ``NAME.bak``.  ``--config-only`` touches config files only (and needs the key
   the board already holds).
6. Verifies every file's hash on the device, soft-resets the board and waits for the
   firmware to announce its version and ``bundle signed key N``.

Before writing it removes ``*.new`` files an interrupted flash left behind and
checks the free space (``os.statvfs``) against what the changed files need.

Exit codes: 0 flashed and verified (and booted); 1 the board refused the bundle, or
verification or boot failed; 2 no device / wrong port / incompatible MicroPython /
bad input / unreadable key.
"""
from __future__ import annotations

import hashlib
import json
import tempfile
import time
from pathlib import Path

from rigloop.firmware_tools import build as B
from rigloop.boards.keystore import RigKey

# each target's board layer prints its VERSION when it boots
BOOT_MARKS = {"rig_controller": b"rigloop-rc", "shorthop_tx": b"rigloop-shorthop-tx",
              "shorthop_rx": b"rigloop-shorthop-rx"}


class FlashError(RuntimeError):
    """Flashing cannot proceed; the message says what to do."""


def _transport(port: str, baud: int):
    from mpremote.transport import TransportError
    from mpremote.transport_serial import SerialTransport
    try:
        return SerialTransport(port, baudrate=baud)
    except (TransportError, OSError, ValueError) as e:
        raise FlashError(f"cannot open {port!r}: {e}. Check the port (e.g. /dev/ttyACM0, "
                         f"socket://127.0.0.1:PORT for the virtual board) and that no other program holds it") from e


def device_info(t) -> dict:
    t.exec("import sys, os")
    v = t.eval("sys.implementation.version")
    mpy = t.eval("getattr(sys.implementation, '_mpy', 0)")
    return {"micropython": ".".join(str(x) for x in v[:3]), "mpy": mpy, "mpy_major": mpy & 0xFF,
            "mpy_minor": (mpy >> 8) & 3, "platform": t.eval("sys.platform"),
            "machine": t.eval("getattr(sys.implementation, '_machine', '')")}


_HASH_ALL = """
import hashlib, binascii
def _rl_h(p):
    try:
        f = open(p, 'rb')
    except OSError:
        return None
    h = hashlib.sha256()
    while True:
        b = f.read(1024)
        if not b:
            break
        h.update(b)
    f.close()
    return binascii.hexlify(h.digest()).decode()
print(repr([_rl_h(p) for p in %r]))
"""


def remote_hashes(t, paths_: list[str]) -> dict[str, str | None]:
    """SHA-256 (hex) of each path on the device, None when missing - one round trip."""
    import ast
    if not paths_:
        return {}
    out = t.exec(_HASH_ALL % (list(paths_),)).decode().strip()
    return dict(zip(paths_, ast.literal_eval(out.splitlines()[-1])))


CHUNK = 3072   # raw bytes per command (4 KB of base64): few round trips, small device buffers


def write_file(t, path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` on the device (base64 chunks through the raw REPL)."""
    import base64
    chunks = [data[i:i + CHUNK] for i in range(0, len(data), CHUNK)] or [b""]
    for i, c in enumerate(chunks):
        mode = "wb" if i == 0 else "ab"
        t.exec("import binascii\nwith open(%r, %r) as f:\n f.write(binascii.a2b_base64(%r))"
               % (path, mode, base64.b64encode(c).decode()))


def free_bytes(t) -> int:
    """Free space on the device's filesystem (os.statvfs('/'))."""
    out = t.exec("import os\ns = os.statvfs('/')\nprint(s[0] * s[4])").decode().strip()
    return int(out.splitlines()[-1])


def remove_leftovers(t, modules: list[str] | None = None) -> list[str]:
    """Delete ``*.new`` files an interrupted flash left behind, and files that would
    shadow the bundle's modules (``/lib/NAME.py`` beside ``/lib/NAME.mpy``, or
    ``/NAME.py``/``/NAME.mpy`` in the root, which comes first on sys.path); returns
    the paths removed."""
    import ast
    shadow = []
    for m in modules or []:
        shadow += [f"/lib/{m}.py", f"/{m}.py", f"/{m}.mpy"]
    out = t.exec("import os\nr = []\n"
                 "for d in ('/', '/lib'):\n try:\n  names = os.listdir(d)\n except OSError:\n  continue\n"
                 " for n in names:\n  p = (d.rstrip('/') + '/' + n)\n"
                 "  if n.endswith('.new') or p in %r:\n   os.remove(p)\n   r.append(p)\n"
                 "print(repr(r))" % (shadow,)).decode().strip()
    return ast.literal_eval(out.splitlines()[-1])


def _ensure_dirs(t, files: list[str]) -> None:
    dirs = sorted({"/".join(p.split("/")[:-1]) for p in files} - {""})
    if dirs:
        t.exec("import os\nfor d in %r:\n try:\n  os.mkdir(d)\n except OSError:\n  pass" % (dirs,))


def _replace_all(t, moves: list[tuple[str, str, str | None]]) -> None:
    """Swap each (tmp, final, backup) into place in one command.  The previous file is
    *copied* to the backup (so the final name never goes missing for a config), then
    ``os.rename(tmp, final)`` replaces it in one step where the filesystem allows it
    (littlefs); on filesystems that refuse to rename over a file (FAT) the old file
    is removed first - a window of one rename."""
    t.exec("import os\n"
           "def _rl_cp(a, b):\n try:\n  with open(a, 'rb') as f, open(b, 'wb') as g:\n"
           "   while True:\n    c = f.read(1024)\n    if not c:\n     break\n    g.write(c)\n"
           " except OSError:\n  pass\n"
           "for src, dst, bak in %r:\n"
           " if bak:\n  _rl_cp(dst, bak)\n"
           " try:\n  os.rename(src, dst)\n"
           " except OSError:\n  os.remove(dst)\n  os.rename(src, dst)\n" % (moves,))


def _soft_reset_and_wait(t, timeout: float, mark: bytes = BOOT_MARKS["rig_controller"]) -> tuple[bool, str]:
    """Soft reset from the friendly REPL (so main.py runs) and wait for the firmware's
    boot line (it starts with ``mark``, the target's BOOT_MARKS entry); returns
    (booted, that line)."""
    t.exit_raw_repl()
    t.serial.write(b"\x04")
    t.serial.timeout = 0.2
    got = b""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got += t.serial.read(t.serial.in_waiting or 1)
        i = got.find(mark)
        if i >= 0 and b"\n" in got[i:]:
            line = got[i:got.index(b"\n", i)].decode(errors="replace").strip()
            return True, line
    return False, ""


def reboot(port: str, target: str = "rig_controller", baud: int = 115200, timeout: float = 15.0,
           raw_repl_timeout: float = 5.0) -> tuple[bool, str]:
    """Interrupt the board's firmware, soft-reset it so main.py runs, and return
    (booted, the firmware's boot line) - what a bench technician sees after a power cycle."""
    t = _transport(port, baud)
    try:
        try:
            t.enter_raw_repl(soft_reset=False, timeout_overall=raw_repl_timeout)
        except Exception as e:  # noqa: BLE001 - mpremote raises its own TransportError types
            raise FlashError(f"{port}: no MicroPython raw REPL answered ({e})") from e
        return _soft_reset_and_wait(t, timeout, BOOT_MARKS[target])
    finally:
        try:
            t.close()
        except Exception:  # noqa: BLE001
            pass


KNOWN_FILES = {"rig_config.json": "the rig controller config (rigloop config make)",
               "wob_schedule.json": "the WOB gain schedule (rigloop tune --schedule-out)"}


def check_configs(configs: list[Path]) -> None:
    """Validate each file the firmware reads with the firmware's own checks, before
    anything is written; refuse names the firmware would never read."""
    import json as _json
    from rigloop.firmware_tools import config as config_cmd
    from rigloop.control import schedule
    for c in configs:
        if c.name not in KNOWN_FILES:
            raise FlashError(f"{c}: the firmware reads only {', '.join(KNOWN_FILES)}; rename the file "
                             "(or it would sit on the board unused)")
        try:
            if c.name == "rig_config.json":
                config_cmd.firmware_validate(_json.loads(c.read_text()))
            else:
                schedule.read(c)
        except (ValueError, OSError, UnicodeDecodeError) as e:
            raise FlashError(f"{c}: refused before flashing: {e}") from e


def _local_files(man: dict, bundle: Path, extra: dict[str, Path]) -> list[tuple[str, Path, str]]:
    """(board path, local file, SHA-256 of its bytes) of everything to put on the
    board: the manifest's files, the manifest, its signature and the config
    signatures present in the bundle, and ``extra`` (the key file).  The hash is of
    the bytes sent, so the board - not the host - judges them against the manifest."""
    paths_ = [e["path"] for e in man["files"]] + ["/manifest.json"]
    sigs = [B.MANIFEST_SIG] + [e["path"] + ".sig" for e in man["files"]]
    paths_ += [p for p in sigs if (bundle / p.lstrip("/")).is_file()]
    out = [(p, bundle / p.lstrip("/")) for p in paths_] + list(extra.items())
    return [(p, f, hashlib.sha256(f.read_bytes()).hexdigest()) for p, f in out]


def _verifier_source() -> str:
    """rc_boot's source, run over the raw REPL: the board's own verifier (the new
    firmware's, since its .mpy may still be a .new file)."""
    from rigloop.firmware_tools import paths
    return (paths.firmware_root() / "rig_controller" / "rc_boot.py").read_text()


def verify_staged(t) -> dict:
    """Run rc_boot's verifier on the board over the staged ``.new`` files (the
    installed file where none is staged); returns its report (``ok``, ``keyed``,
    ``key_id``, ``signed``, ``files_verified``, ``configs``, ``refused``,
    ``refused_path``, ``notes``)."""
    from mpremote.transport import TransportExecError
    try:
        out = t.exec(_verifier_source() + "\nprint(staged_report(''))\n").decode().strip()
        return json.loads(out.splitlines()[-1])
    except (TransportExecError, ValueError, IndexError) as e:
        return {"ok": False, "keyed": None, "key_id": None, "signed": False, "files_verified": 0, "configs": {},
                "refused": f"the board's verifier failed: {str(e)[-300:]}", "refused_path": None, "notes": []}


def _remove(t, paths_: list[str]) -> None:
    if paths_:
        t.exec("import os\nfor p in %r:\n try:\n  os.remove(p)\n except OSError:\n  pass" % (paths_,))


def flash(target: str, port: str, configs: list[Path] | None = None, dry_run: bool = False,
          board: str | None = None, config_only: bool = False, baud: int = 115200,
          boot_timeout: float = 15.0, raw_repl_timeout: float = 5.0, key: RigKey | None = None,
          bundle: Path | None = None) -> dict:
    """Flash ``target`` to the board on ``port``; returns the report (module docstring).

    ``key``: provision it (``/rig_key.bin``, over the REPL) and sign the bundle and
    configs with it; None: an unsigned flash (a board holding a key refuses it).
    ``bundle``: flash this signed build (rigloop build --rig) as it is instead of
    building; it is never re-signed, so a bundle changed after signing is refused by
    the board."""
    configs = configs or []
    if bundle is not None and configs:
        raise FlashError("--bundle flashes a build as it is: put the config files in it with "
                         "rigloop build --config ... --rig NAME, not --config")
    check_configs(configs)
    if bundle is not None:
        try:
            bman = json.loads((bundle / "manifest.json").read_text())
        except (OSError, ValueError) as e:
            raise FlashError(f"{bundle}/manifest.json: not a rigloop build ({e}); make one with rigloop build") from e
        if bman.get("target") != target:
            raise FlashError(f"{bundle}: a build of {bman.get('target')!r}, not {target!r}")
    t = _transport(port, baud)
    try:
        try:
            t.enter_raw_repl(soft_reset=False, timeout_overall=raw_repl_timeout)
        except Exception as e:  # noqa: BLE001 - mpremote raises its own TransportError types
            raise FlashError(f"{port}: no MicroPython raw REPL answered ({e}); is it a MicroPython board, "
                             "and is the firmware's loop interruptible with Ctrl-C?") from e
        dev = device_info(t)
        if dev["mpy_major"] != B.MPY_MAJOR:
            raise FlashError(f"{port}: the device runs MicroPython {dev['micropython']} with .mpy v"
                             f"{dev['mpy_major']}, this build is .mpy v{B.MPY_MAJOR} (mpy-cross 1.27): "
                             "update the board's MicroPython to 1.27, or build with a matching mpy-cross")
        prof = board or B.board_for_platform(dev["platform"])
        if prof is None:
            raise FlashError(f"{port}: unknown platform {dev['platform']!r}; pass --board "
                             f"({', '.join(B.BOARDS)})")
        with tempfile.TemporaryDirectory() as td:
            if bundle is None:
                man = B.build(target, prof, Path(td) / "bundle", configs)
                bdir = Path(man["out"])
                on_dev = dict(man)
                on_dev.pop("out")
                (bdir / "manifest.json").write_text(json.dumps(on_dev, indent=1) + "\n")
                if key is not None:
                    B.sign_bundle(bdir, key.key, key.key_id, ["/" + c.name for c in configs])
            else:
                man, bdir = bman, bundle
                if man.get("board") != prof:
                    raise FlashError(f"{bundle}: built for the {man.get('board')} profile, the device is "
                                     f"{prof}: rebuild with rigloop build --board {prof}")
                cfg_in = [e["path"] for e in man["files"] if e["path"].lstrip("/") in KNOWN_FILES]
                configs = [bdir / p.lstrip("/") for p in cfg_in]
            extra: dict[str, Path] = {}
            if key is not None:
                kf = Path(td) / "rig_key.bin"
                B.write_key_file(kf, key.key, key.key_id)
                extra[B.KEY_PATH] = kf
            if man["over_budget"]:
                raise FlashError(f"the build ({man['total_bytes']} B) exceeds the {prof} budget "
                                 f"({man['budget_bytes']} B)")
            cfg_names = {"/" + c.name for c in configs}
            keep_bak = cfg_names | {c + ".sig" for c in cfg_names}
            local = _local_files(man, bdir, extra)
            src = {p: f for p, f, _ in local}
            files = [(p, h) for p, _, h in local]
            if config_only:
                if not configs:
                    raise FlashError("--config-only needs at least one --config FILE")
                if key is not None:
                    have_key = remote_hashes(t, [B.KEY_PATH])[B.KEY_PATH]
                    if have_key != dict(files)[B.KEY_PATH]:
                        raise FlashError(f"{port}: the board holds {'another key' if have_key else 'no key'}, "
                                         f"not rig {key.rig!r}'s key id {key.key_id}: configs signed with it "
                                         "would not verify against the installed firmware; flash the whole "
                                         "bundle (without --config-only) to provision the key")
                files = [f for f in files if f[0] in keep_bak or f[0] == B.KEY_PATH]
            have = remote_hashes(t, [p for p, _ in files])
            todo = [(p, h) for p, h in files if have[p] != h]
            skipped = [(p, h) for p, h in files if have[p] == h]
            # main.py last: the board boots the old firmware until everything else is in place
            todo.sort(key=lambda f: f[0] == "/main.py")
            res = {"target": target, "board": prof, "port": port, "device": dev, "dry_run": dry_run,
                   "firmware_version": man["firmware_version"], "commit": man["commit"],
                   "copied": [p for p, _ in todo], "skipped": [p for p, _ in skipped],
                   "total_bytes": man["total_bytes"], "budget_bytes": man["budget_bytes"],
                   "key": dict(key.describe(), provisioned=B.KEY_PATH in dict(todo)) if key else None,
                   "verification": None}
            if dry_run:
                res.update({"verified": None, "booted": None})
                return res
            mods = [e["path"][len("/lib/"):-len(".mpy")] for e in man["files"]
                    if e["path"].startswith("/lib/") and e["path"].endswith(".mpy")]
            res["removed_leftovers"] = remove_leftovers(t, mods)
            need = sum(src[p].stat().st_size for p, _ in todo)
            free = free_bytes(t)
            if need > free:
                raise FlashError(f"{port}: filesystem full: {free} B free, the changed files need {need} B "
                                 "(the .new copies sit beside the old files until they are swapped in); "
                                 "delete files on the board (mpremote fs rm) or build a smaller bundle")
            _ensure_dirs(t, [p for p, _ in todo])
            for path, _ in todo:
                write_file(t, path + ".new", src[path].read_bytes())
            got = remote_hashes(t, [p + ".new" for p, _ in todo])
            bad_tmp = [p for p, h in todo if got[p + ".new"] != h]
            if bad_tmp:
                raise FlashError(f"{port}: {', '.join(bad_tmp)} arrived corrupted (hash mismatch); the "
                                 "previous firmware is untouched - flash again")
            # the board's own verifier judges the new bundle before anything is swapped in
            ver = verify_staged(t)
            res["verification"] = ver
            if not ver["ok"]:
                _remove(t, [p + ".new" for p, _ in todo])
                res.update({"verified": False, "mismatched": [],
                            "refused": f"the board refused the new bundle: {ver['refused']}; its .new files "
                                       "were removed and the previous firmware is left as it was"})
            else:
                if todo:
                    _replace_all(t, [(p + ".new", p, p + ".bak" if p in keep_bak else None) for p, _ in todo])
                final = remote_hashes(t, [p for p, _ in files])
                bad = [p for p, h in files if final[p] != h]
                res["verified"] = not bad
                res["mismatched"] = bad
        # (after a refusal too: the previous firmware boots again)
        booted, banner = _soft_reset_and_wait(t, boot_timeout, BOOT_MARKS[target])
        res["boot_banner"] = banner
        if "refused" in res:
            res["booted"] = None
            res["previous_booted"] = booted
            return res
        from rigloop import __version__
        res["booted"] = booted and f"rigloop-rc {__version__}" in banner
        problems = []
        if booted and not res["booted"]:
            problems.append(f"the board runs another firmware version ({banner!r}, expected {__version__})")
        for refusal in ("invalid file", "REFUSED"):
            if refusal in banner:
                problems.append(f"the firmware refused a pushed file at boot: {banner!r}")
        if booted and key is not None and target == "rig_controller" and f"bundle signed key {key.key_id}" not in banner:
            problems.append(f"the board did not report the bundle signed with key id {key.key_id} at boot: "
                            f"{banner!r}")
        res["boot_problems"] = problems
        if problems:
            res["booted"] = False
        return res
    except FlashError:
        raise
    except Exception as e:  # noqa: BLE001 - serial/transport errors from mpremote and pyserial
        from mpremote.transport import TransportError
        import serial
        if isinstance(e, (TransportError, serial.SerialException, OSError)):
            raise FlashError(f"{port}: the connection failed during the flash ({type(e).__name__}: {e}). "
                             "Reconnect and flash again: files are swapped in only after all copies are "
                             "verified, so an interrupted copy leaves the previous firmware in place") from e
        raise
    finally:
        try:
            t.close()
        except Exception:  # noqa: BLE001
            pass
