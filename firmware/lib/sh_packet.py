"""Short-hop block framing: the single definition of the 40-byte block that crosses the
mud motor (docs/shorthop.md), and of its byte-stream form on a debug serial port.

Block (``BLOCK_BYTES`` = 40), before FEC::

    0      type      u8   = the payload's message id in shorthop.dbc (sh_msgs.ID_*)
    1      len       u8   = that message's DLC (sh_msgs.DLC[type]); payload bytes used
    2..3   seq       u16  little-endian, +1 per block sent, wraps at 65536
    4..35  payload   32 bytes, signals per shorthop.dbc, unused bytes zero
    36..37 reserved  zero
    38..39 crc       CRC-16/CCITT-FALSE over bytes 0..37, big-endian

A block is accepted only if the CRC matches, the type is known, len equals the type's
DLC and the reserved bytes are zero; otherwise :func:`check` returns the reason and
nothing of it is used.

Byte stream (a sub's debug UART, ``rigloop decode`` of a ``.bin`` capture): each
block is preceded by the four sync bytes ``SYNC_BYTES`` (0x1A 0xCF 0xFC 0x1D, the
CCSDS attached sync marker), with nothing in between blocks required.

Sequence tracking (:class:`SeqTracker`) classifies each accepted seq against the last
one: next (+1), a gap (lost blocks counted), a duplicate or an older block
(reordered, dropped).
"""
from crc16 import crc16
import sh_msgs as S

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

BLOCK_BYTES = const(40)
HEADER_BYTES = const(4)
PAYLOAD_BYTES = const(32)
CRC_AT = const(38)
SYNC_BYTES = b"\x1a\xcf\xfc\x1d"

TYPE_INFO = S.ID_SH_INFO
TYPE_TX_STATUS = S.ID_SH_TX_STATUS

# check() results
OK = const(0)
BAD_CRC = const(1)
BAD_TYPE = const(2)
BAD_LEN = const(3)
BAD_RESERVED = const(4)
REASONS = ("ok", "bad_crc", "bad_type", "bad_len", "bad_reserved")

# SeqTracker.update() results
SEQ_FIRST = const(0)
SEQ_NEXT = const(1)
SEQ_GAP = const(2)
SEQ_DUPLICATE = const(3)
SEQ_OLD = const(4)


def build(block, msg_type, seq, payload):
    """Fill ``block`` (bytearray(40)) with a frame of ``msg_type`` carrying
    ``payload`` (bytearray of at least the type's DLC; signals set with
    ``canpack.setsig``).  Allocation-free.  Raises ValueError on an unknown type."""
    n = S.DLC.get(msg_type, -1)
    if n < 0:
        raise ValueError("unknown short-hop message type")
    block[0] = msg_type
    block[1] = n
    block[2] = seq & 0xFF
    block[3] = (seq >> 8) & 0xFF
    i = 0
    while i < PAYLOAD_BYTES:
        block[HEADER_BYTES + i] = payload[i] if i < n else 0
        i += 1
    block[36] = 0
    block[37] = 0
    c = crc16(block, 0, CRC_AT)
    block[CRC_AT] = c >> 8
    block[CRC_AT + 1] = c & 0xFF


def check(block):
    """Reason code (``OK`` ... ``BAD_RESERVED``) for a received 40-byte block."""
    c = crc16(block, 0, CRC_AT)
    if block[CRC_AT] != c >> 8 or block[CRC_AT + 1] != c & 0xFF:
        return BAD_CRC
    n = S.DLC.get(block[0], -1)
    if n < 0:
        return BAD_TYPE
    if block[1] != n:
        return BAD_LEN
    if block[36] or block[37]:
        return BAD_RESERVED
    return OK


def seq_of(block):
    return block[2] | (block[3] << 8)


def payload_into(block, payload):
    """Copy the payload bytes of a checked block into ``payload`` (bytearray(32))."""
    i = 0
    while i < PAYLOAD_BYTES:
        payload[i] = block[HEADER_BYTES + i]
        i += 1


class SeqTracker:
    """Lost / duplicated / reordered accounting of 16-bit sequence numbers.

    ``update(seq)`` returns SEQ_FIRST, SEQ_NEXT, SEQ_GAP (``lost`` += missing count),
    SEQ_DUPLICATE or SEQ_OLD (the last two mean: drop this block).  A difference of
    0x8000 or more counts as older.  ``reset()`` after the link was down, so the next
    block is taken as the first.
    """

    def __init__(self):
        self.last = -1
        self.lost = 0
        self.duplicated = 0
        self.reordered = 0
        self.accepted = 0

    def reset(self):
        self.last = -1

    def update(self, seq):
        if self.last < 0:
            self.last = seq
            self.accepted += 1
            return SEQ_FIRST
        d = (seq - self.last) & 0xFFFF
        if d == 0:
            self.duplicated += 1
            return SEQ_DUPLICATE
        if d >= 0x8000:
            self.reordered += 1
            return SEQ_OLD
        self.last = seq
        self.accepted += 1
        if d == 1:
            return SEQ_NEXT
        self.lost += d - 1
        return SEQ_GAP
