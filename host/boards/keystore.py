"""The host's rig keys: one 32-byte random key per rig, in a key store directory.

examples::

    rigloop flash rig_controller --port /dev/ttyACM0 --rig rig7          # creates rig7's key if missing
    rigloop flash rig_controller --port /dev/ttyACM0 --rig rig7 --rotate-key
    rigloop build rig_controller --rig rig7                               # sign with rig7's key

The store is ``$RIGLOOP_KEY_DIR`` or ``~/.config/rigloop/keys/``; a rig's key is
``<store>/<rig>.key`` (``--key-file PATH`` names a file anywhere instead).  A key
file is the board's ``/rig_key.bin`` byte for byte (36 bytes: b"RK", format 1, key
id, 32 key bytes; rc_boot is the definition), mode 0600, in a directory of mode
0700.  A key file readable by others is refused (chmod 600 it, or rotate the key).
Rotation writes a new random key with the next key id (mod 256) and keeps the
previous one as ``<file>.prev``, before the board is flashed: an interrupted flash
is healed by flashing again, and nothing the board may hold is ever lost.

A key is never printed, logged or put in a report; it reaches the board only over
the USB/serial REPL (rigloop flash), never on the CAN bus or the firmware's UART.
"""
from __future__ import annotations

import os
import re
import secrets
import stat
from dataclasses import dataclass, field
from pathlib import Path

from rigloop.firmware_tools import build as B

DEFAULT_RIG = "rig"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")


class KeyStoreError(ValueError):
    """A key that cannot be read or written; the message names the file and what to do."""


@dataclass(frozen=True)
class RigKey:
    """A rig key and where it came from.  ``key`` is secret: it is left out of repr."""
    key: bytes = field(repr=False)
    key_id: int
    rig: str
    path: Path | None            # None: the HIL test key
    created: bool = False
    rotated: bool = False
    previous_id: int | None = None

    def describe(self) -> dict:
        """What a report may say about the key (never the key)."""
        return {"rig": self.rig, "key_id": self.key_id, "file": str(self.path) if self.path else None,
                "created": self.created, "rotated": self.rotated, "previous_key_id": self.previous_id,
                "test_key": self.path is None}


def store_dir() -> Path:
    env = os.environ.get("RIGLOOP_KEY_DIR")
    return Path(env).expanduser() if env else Path.home() / ".config" / "rigloop" / "keys"


def key_path(rig: str) -> Path:
    if not _NAME.match(rig):
        raise KeyStoreError(f"rig name {rig!r}: use letters, digits, '_', '.', '-' (at most 64), e.g. --rig rig7")
    return store_dir() / f"{rig}.key"


def read(path: Path, rig: str | None = None) -> RigKey:
    try:
        st = path.stat()
        data = path.read_bytes()
    except OSError as e:
        raise KeyStoreError(f"{path}: cannot read the rig key ({e.strerror})") from e
    if st.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyStoreError(f"{path}: the rig key is readable by others (mode {stat.S_IMODE(st.st_mode):o}): "
                            f"chmod 600 {path}, and rotate the key (--rotate-key) if others may have read it")
    try:
        key, kid = B.decode_key(data, str(path))
    except B.BuildError as e:
        raise KeyStoreError(str(e)) from e
    return RigKey(key, kid, rig or path.stem, path)


def _write(path: Path, key: bytes, key_id: int) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True, mode=0o700)
        B.write_key_file(path, key, key_id)
    except OSError as e:
        raise KeyStoreError(f"{path}: cannot write the rig key ({e.strerror}); check the directory "
                            "(RIGLOOP_KEY_DIR) is writable") from e


def load(rig: str | None = None, key_file: Path | None = None, create: bool = True) -> RigKey:
    """The key of ``rig`` (default "rig") or in ``key_file``; with ``create`` a
    missing one is made (32 random bytes, key id 0) and ``created`` is set."""
    if rig is not None and key_file is not None:
        raise KeyStoreError("give --rig NAME or --key-file PATH, not both")
    name = rig or DEFAULT_RIG
    path = key_file if key_file is not None else key_path(name)
    if path.exists():
        return read(path, name if key_file is None else None)
    if not create:
        raise KeyStoreError(f"no key for rig {name!r} ({path}): flashing the rig's board creates it "
                            f"(rigloop flash ... --rig {name}), or copy the rig's key file there")
    key = secrets.token_bytes(B.KEY_LEN)
    _write(path, key, 0)
    return RigKey(key, 0, name if key_file is None else path.stem, path, created=True)


def rotate(current: RigKey) -> RigKey:
    """A new random key with the next key id, written in place of ``current`` (which
    is kept as ``<file>.prev``)."""
    if current.path is None:
        raise KeyStoreError("the HIL test key cannot be rotated: it is fixed (rigloop.codecs.secoc)")
    prev = current.path.with_name(current.path.name + ".prev")
    _write(prev, current.key, current.key_id)
    key = secrets.token_bytes(B.KEY_LEN)
    new_id = (current.key_id + 1) % 64     # SecStatus reports 6 bits of it
    _write(current.path, key, new_id)
    return RigKey(key, new_id, current.rig, current.path, created=current.created, rotated=True,
                  previous_id=current.key_id)


def hil_test_key() -> RigKey:
    """The HIL's public test key (rigloop.codecs.secoc): for the emulator and bench
    boards only, never a real rig."""
    from rigloop.codecs import secoc
    return RigKey(secoc.TEST_KEY, secoc.TEST_KEY_ID, "hil-test", None)
