"""``rigloop build``: compile a firmware target with mpy-cross and lay out the board's
filesystem, with a manifest and the flash budget.

examples::

    rigloop build rig_controller                      # STM32 profile, into build/rig_controller-stm32
    rigloop build rig_controller --board vboard --out /tmp/bundle --json
    rigloop build rig_controller --config rig_config.json

Layout on the board::

    /main.py            thin entry point (source: MicroPython runs main.py, never main.mpy)
    /lib/<module>.mpy   the target's modules and the firmware/lib modules it imports
    /lib/<name>.bin     the target's data files as they are (model tables)
    /rig_config.json    configuration files given with --config
    /manifest.json      what was built: per file SHA-256 and size, .mpy version,
                        firmware version and git commit
    /manifest.sig       signed builds (``--rig``/``--key-file``): HMAC-SHA-256 of the
                        manifest with the rig key (rc_boot's signature file)
    /NAME.sig           signed builds: each config file's signature
    /rig_key.bin        only when the library's ``build(key=...)`` provisions the key
                        into the filesystem (the HIL's virtual board)

Signing: ``rigloop build --rig NAME`` (or ``--key-file PATH``) signs with the rig's key
from the key store (rigloop.boards.keystore; it never creates one - rigloop flash
does).  Without a key the bundle is unsigned: a board holding a key refuses it; a
board without a key boots it, but its controller cannot arm.  The signature is
symmetric (anyone with the rig key can sign); see docs/security.md.

Bytecode only: no module uses ``@micropython.native``/``viper`` yet, so no ``-march``
is passed (a native module would need its pure-Python fallback beside it).  Exit
codes: 0 built, 1 over the board's flash budget, 2 bad input (unknown target/board,
compile error, missing config file).
"""
from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from rigloop import __version__
from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import paths

MPY_MAJOR = 6          # mpy-cross 1.27 emits .mpy v6.3 (bytecode: major version must match)
MPY_MINOR = 3


@dataclass(frozen=True)
class BoardProfile:
    name: str
    flash_budget: int      # bytes of filesystem the firmware may use
    main: str              # main.py source
    platforms: tuple       # sys.platform values that identify this board


_MAIN_HW = '"""Thin entry point: boot the rig controller board layer and run the control loop."""\n' \
           "from rc_board import Board\n\nBoard().run()\n"
_MAIN_VBOARD = ('"""Thin entry point of the virtual board: attach the rig controller to the host\'s\n'
                'UART (the Node host drives it; it does not loop here)."""\n'
                "import rc_virtual_board\n\nrc_virtual_board.start()\n")

BOARDS = {
    "stm32": BoardProfile("stm32", 100 * 1024, _MAIN_HW, ("pyboard",)),    # pyboard internal flash FS
    "vboard": BoardProfile("vboard", 1000 * 4096, _MAIN_VBOARD, ("webassembly",)),
}
# rp2 and other machine-based ports need a board layer on `machine` (rc_board is pyb-only)
_MAIN_TX = ('"""Thin entry point: boot the transmitter sub\'s board layer and run its loop."""\n'
            "from tx_board import Board\n\nBoard().run()\n")
_MAIN_RX = ('"""Thin entry point: boot the receiver sub\'s board layer and run its loop."""\n'
            "from rx_board import Board\n\nBoard().run()\n")
# target -> board -> main.py; the shorthop subs have no virtual-board layer yet
MAINS = {"rig_controller": {"stm32": _MAIN_HW, "vboard": _MAIN_VBOARD},
         "shorthop_tx": {"stm32": _MAIN_TX}, "shorthop_rx": {"stm32": _MAIN_RX}}
_IMPORT = re.compile(r"^\s*(?:from\s+([A-Za-z_][A-Za-z0-9_]*)\s+import|import\s+([A-Za-z_][A-Za-z0-9_, ]*))", re.M)


class BuildError(ValueError):
    """A build that cannot be made; the message says what to do."""


def board_for_platform(platform: str) -> str | None:
    for name, b in BOARDS.items():
        if platform in b.platforms:
            return name
    return None


def _imports(src: str) -> set[str]:
    out = set()
    for m in _IMPORT.finditer(src):
        if m.group(1):
            out.add(m.group(1))
        else:
            out.update(x.strip().split(" ")[0] for x in m.group(2).split(","))
    return out


def dependencies(target: str, main_src: str) -> list[Path]:
    """The firmware modules reachable from ``main_src`` by imports (target first,
    then firmware/lib), so a board gets only what it runs."""
    avail: dict[str, Path] = {}
    for d in reversed(paths.target_dirs(target)):
        for f in d.glob("*.py"):
            if f.name != "main.py":
                avail[f.stem] = f
    todo, seen = list(_imports(main_src)), set()
    while todo:
        name = todo.pop()
        if name in seen or name not in avail:
            continue
        seen.add(name)
        todo.extend(_imports(avail[name].read_text()))
    return sorted((avail[n] for n in seen), key=lambda p: (p.parent.name != target, p.name))


def data_files(target: str) -> list[Path]:
    """The target's data files shipped as they are (``*.bin``: model tables that
    ``tx_model`` loads from /lib)."""
    return sorted(f for d in paths.target_dirs(target) if d.name == target for f in d.glob("*.bin"))


def git_commit() -> str | None:
    root = paths.repo_root()
    if root is None:
        return None
    try:
        p = subprocess.run(["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True,
                           text=True, timeout=10)
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--", "firmware"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        return None
    return (p.stdout.strip() + ("-dirty" if dirty else "")) if p.returncode == 0 else None


def mpy_header(path: Path) -> tuple[int, int, int]:
    """(major version, arch/minor byte, small-int bits) of a .mpy file."""
    h = path.read_bytes()[:4]
    if len(h) < 4 or h[0] != ord("M"):
        raise BuildError(f"{path}: not a .mpy file")
    return h[1], h[2], h[3]


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# the rig key and signature files (the one definition is firmware/rig_controller/rc_boot.py)
KEY_PATH = "/rig_key.bin"
KEY_MAGIC = b"RK"
KEY_FORMAT = 1
KEY_LEN = 32
MANIFEST_SIG = "/manifest.sig"
SIG_FORMAT = "rigloop-sig"


def encode_key(key: bytes, key_id: int) -> bytes:
    """The 36 bytes of a rig key file (``/rig_key.bin`` and the host's key store):
    b"RK", format 1, key id, 32 key bytes."""
    if len(key) != KEY_LEN:
        raise BuildError(f"a rig key is {KEY_LEN} bytes, not {len(key)}")
    if not 0 <= key_id <= 255:
        raise BuildError(f"key id {key_id} out of range 0..255")
    return KEY_MAGIC + bytes((KEY_FORMAT, key_id)) + key


def decode_key(data: bytes, source: str) -> tuple[bytes, int]:
    """(key, key id) of a key file's bytes; raises BuildError naming ``source``."""
    if len(data) != 4 + KEY_LEN or data[:2] != KEY_MAGIC or data[2] != KEY_FORMAT:
        raise BuildError(f"{source}: not a rigloop rig key ({4 + KEY_LEN} bytes starting b'RK', format "
                         f"{KEY_FORMAT}); make a new one with rigloop flash --rotate-key")
    return bytes(data[4:]), data[3]


def signature(key: bytes, key_id: int, name: str, data: bytes) -> str:
    """The signature file text for ``data`` stored as board path ``name``:
    HMAC-SHA-256(key, name + NUL + data) in rc_boot's JSON format."""
    import hmac
    mac = hmac.new(key, name.encode() + b"\x00" + data, hashlib.sha256).hexdigest()
    return json.dumps({"format": SIG_FORMAT, "version": 1, "alg": "hmac-sha256", "key_id": key_id,
                       "file": name, "mac": mac})


def sign_bundle(out: Path, key: bytes, key_id: int, configs: list[str]) -> list[str]:
    """Sign the bundle in ``out`` as it is now: ``/manifest.sig`` over the bytes of
    ``/manifest.json``, and ``NAME.sig`` for each config board path in ``configs``;
    returns the signature files' board paths."""
    encode_key(key, key_id)                          # checks the key's size and id
    written = []
    for name in ["/manifest.json"] + list(configs):
        sig = MANIFEST_SIG if name == "/manifest.json" else name + ".sig"
        (out / sig.lstrip("/")).write_text(signature(key, key_id, name, (out / name.lstrip("/")).read_bytes()))
        written.append(sig)
    return written


def write_key_file(path: Path, key: bytes, key_id: int) -> None:
    """Write a key file readable by its owner only (mode 0600 from the start)."""
    import os
    data = encode_key(key, key_id)
    tmp = path.with_name(path.name + ".tmp")
    tmp.unlink(missing_ok=True)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def build(target: str, board: str = "stm32", out: Path | None = None, configs: list[Path] | None = None,
          key: bytes | None = None, key_id: int = 0, provision_key: bool = True) -> dict:
    """Build ``target`` for ``board`` into ``out``; returns the manifest (+ budget).

    ``key`` (32 bytes, id ``key_id``): sign the manifest and the config files, and
    with ``provision_key`` also put the key itself in the filesystem as
    ``/rig_key.bin`` (for the HIL's virtual board; a real board gets its key over the
    REPL from rigloop flash).  The returned dict then has ``signature``:
    ``{"key_id", "files", "key_provisioned"}``.  Without a key the build is what it
    always was (unsigned)."""
    if target not in paths.TARGETS:
        raise BuildError(f"unknown target {target!r}; choose one of {', '.join(paths.TARGETS)}")
    if board not in BOARDS:
        raise BuildError(f"unknown board {board!r}; choose one of {', '.join(BOARDS)}")
    if target not in MAINS:
        raise BuildError(f"{target}: no firmware to build yet (only a README); build rig_controller")
    if key is not None:
        encode_key(key, key_id)                      # a bad key is refused before anything is built
    prof = BOARDS[board]
    out = out or Path("build") / f"{target}-{board}"
    if out.exists():
        if not out.is_dir() or (any(out.iterdir()) and not (out / "manifest.json").exists()):
            raise BuildError(f"--out {out} exists and is not an earlier build (no manifest.json): "
                             "choose an empty or new directory")
        shutil.rmtree(out)
    (out / "lib").mkdir(parents=True)
    if board not in MAINS[target]:
        raise BuildError(f"{target}: no board layer for {board!r} yet; build it for "
                         f"{', '.join(MAINS[target])}")
    main_src = MAINS[target][board]
    (out / "main.py").write_text(main_src)
    for src in dependencies(target, main_src):
        n, err = fwcheck.compile_module(src, out / "lib")
        if err:
            raise BuildError(f"{src}: mpy-cross failed: {err}")
    for src in data_files(target):
        shutil.copyfile(src, out / "lib" / src.name)
    for c in configs or []:
        if not c.is_file():
            raise BuildError(f"config file {c} not found")
        if c.suffix == ".json":
            try:
                json.loads(c.read_text())
            except (ValueError, UnicodeDecodeError) as e:
                raise BuildError(f"config file {c} is not valid JSON: {e}") from e
        shutil.copyfile(c, out / c.name)
    files: list[dict] = []
    for f in sorted(p for p in out.rglob("*") if p.is_file() and p.name != "manifest.json"):
        rel = "/" + f.relative_to(out).as_posix()
        entry: dict = {"path": rel, "sha256": sha256(f), "bytes": f.stat().st_size}
        if f.suffix == ".mpy":
            major, arch, bits = mpy_header(f)
            if major != MPY_MAJOR:
                raise BuildError(f"{f}: .mpy version {major}, expected {MPY_MAJOR}: install mpy-cross 1.27 "
                                 "(pip install -e .)")
            entry.update({"mpy_major": major, "mpy_arch": arch >> 2, "small_int_bits": bits})
        files.append(entry)
    total = sum(entry["bytes"] for entry in files)
    man = {"target": target, "board": board, "firmware_version": __version__, "commit": git_commit(),
           "mpy_version": f"{MPY_MAJOR}.{MPY_MINOR}", "mpy_cross": fwcheck.mpy_cross_version(),
           "files": files, "total_bytes": total, "budget_bytes": prof.flash_budget,
           "budget_used_pct": round(100.0 * total / prof.flash_budget, 1), "over_budget": total > prof.flash_budget,
           "out": str(out)}
    (out / "manifest.json").write_text(json.dumps(man, indent=1) + "\n")
    if key is not None:
        sigs = sign_bundle(out, key, key_id, ["/" + c.name for c in configs or []])
        if provision_key:
            write_key_file(out / KEY_PATH.lstrip("/"), key, key_id)
        man = dict(man, signature={"key_id": key_id, "files": sigs, "key_provisioned": provision_key})
    return man
