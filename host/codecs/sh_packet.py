"""The 40-byte short-hop block (and its sync-prefixed form on a debug UART), declared
with construct.

The format is defined in ``firmware/lib/sh_packet.py`` (the block framing; the
firmware keeps its own allocation-free code) and ``firmware/lib/shorthop.dbc`` (the
message types, their lengths and the payload signals).  The type names, ids and
lengths here are read from the DBC, not written again; ``tests/test_codecs.py``
checks this declaration against the firmware module and the golden vectors
``tests/vectors/shorthop_blocks.json``.  The payload's signals stay with the DBC
(cantools decodes them).

Block (:data:`BLOCK`, 40 bytes)::

    0      type      u8   Enum: the DBC message id (ShInfo = 1, ShTxStatus = 2)
    1      len       u8   the type's DLC in the DBC (built from the type)
    2..3   seq       u16  little-endian
    4..35  payload   the first ``len`` bytes are the message, the rest zero
    36..37 reserved  Const 00 00
    38..39 crc       u16 big-endian, CRC-16/CCITT-FALSE over bytes 0..37

Debug-UART unit (:data:`SYNCED_BLOCK`): ``Const(SYNC_BYTES)`` (1A CF FC 1D) then
the block.

Errors (:class:`BlockError`, a ``ValueError``), in the firmware's order of checks
(the CRC first, so a corrupted block is always ``bad_crc``), each ``reason`` being
the firmware's ``sh_packet.REASONS`` name: :class:`BlockCrcError` (``bad_crc``),
:class:`BlockTypeError` (``bad_type``), :class:`BlockLengthError` (``bad_len``),
:class:`BlockReservedError` (``bad_reserved``); and :class:`BlockSizeError`
(``bad_len`` too, as ``rigloop decode`` counts a cut block) for bytes that are not
40 long.  :class:`SyncError` for a synced block without its sync bytes.

``rigloop.downhole.decode`` parses blocks through the fast path :func:`parse_fast`
(plain byte indexing and the C CRC), which ``tests/test_codecs.py`` holds to this
declaration result for result and reason for reason, and to the firmware's
``sh_packet.check``: construct parses a block in ~40-55 us, the fast path in ~1.3 us,
and a capture carries thousands of blocks.
"""
from __future__ import annotations

import functools
import importlib.util
from pathlib import Path
from typing import NamedTuple

from construct import (Bytes, Checksum, ChecksumError, Const, ConstError, ConstructError, Enum, Int8ul,
                       Int16ub, Int16ul, Padded, Rebuild, RestreamData, StreamError, Struct, this)

from .common import CodecError, Expect, crc16

BLOCK_BYTES = 40
PAYLOAD_BYTES = 32
SYNC_BYTES = b"\x1a\xcf\xfc\x1d"


def dbc_path() -> Path:
    """``shorthop.dbc`` in the installed firmware tree (the package ``rigloop_firmware``,
    as ``rigloop.firmware_tools.paths.firmware_root`` finds it; codecs sit below
    firmware_tools).  Raises FileNotFoundError when rigloop is not installed."""
    spec = importlib.util.find_spec("rigloop_firmware")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("firmware tree not found: reinstall rigloop (pip install -e .)")
    return Path(list(spec.submodule_search_locations)[0]) / "lib" / "shorthop.dbc"


@functools.lru_cache(maxsize=None)
def database():
    """shorthop.dbc loaded by cantools (once)."""
    import cantools
    return cantools.database.load_file(str(dbc_path()))


#: DBC message name -> id (the block's type byte), and name -> DLC (its len byte)
TYPES = {m.name: m.frame_id for m in database().messages}
DLC = {m.name: m.length for m in database().messages}
_NAME = {i: n for n, i in TYPES.items()}
_DLC_OF_ID = {i: DLC[n] for n, i in TYPES.items()}     # type byte -> its len byte


class BlockError(CodecError):
    """Bytes that are not one valid short-hop block."""


class BlockCrcError(BlockError):
    """The CRC-16 does not match bytes 0..37."""
    reason = "bad_crc"


class BlockTypeError(BlockError):
    """A type byte that is no message of shorthop.dbc."""
    reason = "bad_type"


class BlockLengthError(BlockError):
    """The len byte is not the type's DLC."""
    reason = "bad_len"


class BlockReservedError(BlockError):
    """Bytes 36..37 are not zero."""
    reason = "bad_reserved"


class BlockSizeError(BlockError):
    """Not 40 bytes (a cut block, or more than one); counted as ``bad_len``."""
    reason = "bad_len"


class SyncError(BlockError):
    """A synced block that does not start with SYNC_BYTES."""
    reason = "bad_sync"


def _known(v, _ctx) -> bool:
    # parsed: an EnumIntegerString (a name) when the id is known; built: a name or an id
    return v in TYPES if isinstance(v, str) else v in _NAME


def _name(t) -> str:
    return t if isinstance(t, str) else _NAME[t]


#: Bytes 0..37 (what the CRC covers).  Build from ``{"type", "seq", "payload"}``
#: (``payload``: exactly the type's DLC bytes).
BODY = Struct(
    "type" / Expect(Enum(Int8ul, **TYPES), _known, BlockTypeError, "a shorthop.dbc message id"),
    "len" / Rebuild(Expect(Int8ul, lambda v, c: v == DLC[_name(c.type)], BlockLengthError,
                           "the type's DLC"), lambda c: DLC[_name(c.type)]),
    "seq" / Int16ul,
    "payload" / Padded(PAYLOAD_BYTES, Bytes(this.len)),
    "reserved" / Const(b"\x00\x00"),
)

#: The whole block: the CRC is checked before any field is looked at, as in the
#: firmware.  Build from ``{"fields": {"type", "seq", "payload"}}``.
BLOCK = Struct(
    "body" / Rebuild(Bytes(BLOCK_BYTES - 2), lambda c: BODY.build(c.fields)),
    "crc" / Checksum(Int16ub, crc16, this.body),
    "fields" / RestreamData(this.body, BODY),
)

#: One block on a debug UART: the sync marker, then the block.
SYNCED_BLOCK = Struct("sync" / Const(SYNC_BYTES), "block" / BLOCK)

_ERRORS = ((ChecksumError, BlockCrcError), (ConstError, BlockReservedError), (StreamError, BlockSizeError))


class Block(NamedTuple):
    """A checked block: the DBC message name and id, the sequence number and the
    message's ``DLC[type]`` payload bytes."""
    type: str
    type_id: int
    seq: int
    payload: bytes


def _named(e: ConstructError, default: type[BlockError]) -> BlockError:
    for kind, named in _ERRORS:
        if isinstance(e, kind):
            return named(str(e))
    return default(str(e))


def build(msg_type: str | int, seq: int, payload: bytes) -> bytes:
    """The 40 bytes of a block of ``msg_type`` (DBC name or id) with sequence number
    ``seq`` (wrapped to 16 bits) carrying the first ``DLC[msg_type]`` bytes of
    ``payload``.  Raises :class:`BlockTypeError` for an unknown type and
    :class:`BlockLengthError` for a payload shorter than the type's DLC."""
    if not _known(msg_type, None):
        raise BlockTypeError(f"unknown short-hop message type {msg_type!r} (shorthop.dbc has {sorted(TYPES)})")
    n = DLC[_name(msg_type)]
    if len(payload) < n:
        raise BlockLengthError(f"{_name(msg_type)} needs {n} payload bytes, got {len(payload)}")
    return BLOCK.build({"fields": {"type": msg_type, "seq": seq & 0xFFFF, "payload": bytes(payload[:n])}})


def build_synced(msg_type: str | int, seq: int, payload: bytes) -> bytes:
    """SYNC_BYTES + :func:`build` (what a sub writes on its debug UART)."""
    return SYNC_BYTES + build(msg_type, seq, payload)


def parse(block: bytes | bytearray) -> Block:
    """The fields of a 40-byte block; raises the :class:`BlockError` subclass of the
    first failed check (size, CRC, type, len, reserved)."""
    block = bytes(block)
    if len(block) != BLOCK_BYTES:
        raise BlockSizeError(f"a block is {BLOCK_BYTES} bytes, got {len(block)}")
    try:
        f = BLOCK.parse(block).fields
    except BlockError:
        raise
    except ConstructError as e:
        raise _named(e, BlockError) from e
    return Block(str(f.type), TYPES[str(f.type)], f.seq, f.payload)


def parse_synced(data: bytes) -> Block:
    """:func:`parse` of SYNC_BYTES + block (44 bytes); :class:`SyncError` without the sync."""
    data = bytes(data)
    if data[:len(SYNC_BYTES)] != SYNC_BYTES:
        raise SyncError(f"expected the sync {SYNC_BYTES.hex()}, got {data[:len(SYNC_BYTES)].hex()}")
    return parse(data[len(SYNC_BYTES):])


def parse_fast(block: bytes | bytearray) -> Block | str:
    """The fast path of :func:`parse` for streaming decoders: the same :class:`Block`,
    or the failed check's ``reason`` as a string instead of an exception, from the
    same checks in the same order: ``"bad_len"`` (not 40 bytes), ``"bad_crc"``,
    ``"bad_type"``, ``"bad_len"`` (len byte not the type's DLC), ``"bad_reserved"``.
    Same result as the declaration on every input (tested, and against the
    firmware's ``sh_packet.check``); the payload is copied, so ``block`` may be a
    buffer that is reused."""
    if len(block) != BLOCK_BYTES:
        return "bad_len"
    if crc16(block[:BLOCK_BYTES - 2]) != (block[BLOCK_BYTES - 2] << 8 | block[BLOCK_BYTES - 1]):
        return "bad_crc"
    t = block[0]
    n = _DLC_OF_ID.get(t)
    if n is None:
        return "bad_type"
    if block[1] != n:
        return "bad_len"
    if block[36] or block[37]:
        return "bad_reserved"
    return Block(_NAME[t], t, block[2] | block[3] << 8, bytes(block[4:4 + n]))


def check(block: bytes) -> str:
    """The firmware's ``sh_packet.REASONS`` name for ``block``: ``"ok"``,
    ``"bad_crc"``, ``"bad_type"``, ``"bad_len"`` or ``"bad_reserved"``."""
    try:
        parse(block)
    except BlockError as e:
        return e.reason
    return "ok"
