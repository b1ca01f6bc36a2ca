"""MWD uplink words: the single definition of what the long hop to surface carries
(docs/shorthop.md), used by the receiver sub (which chooses the words), the HIL's MWD
emulator (which sends the bits) and the surface decoder (``rigloop decode``).

Frame: 28 bits, sent most significant bit first::

    sync     11 bits  Barker-11 11100010010
    type      3 bits  WORD_* below
    payload   8 bits
    crc       6 bits  CRC over type and payload: polynomial x^6 + x + 1, init 0,
                      MSB first, not reflected

At 10 bit/s one word takes 2.8 s.  The whole frame is an int below 2**28, so it is a
small int on every port.  The decoder slides over the bit stream, needs the sync to
match exactly and the CRC to check, and keeps sliding after a frame.

The line has a third state besides 0 and 1: no signal (the EM carrier off, or no mud
pulses), which the surface receiver detects. The MWD leaves the line idle between
words. When it aborts a word for a pre-empting one, it inserts one idle bit time.
The decoder's :meth:`Decoder.gap` then restarts the frame search. So the fragment of
an aborted word can never pass as a word, even when its cut tail happens to match the
CRC.

Word types and payload scales (``SCALES``: lab / field; value = payload * scale):

    0 SEV       stick-slip | whirl << 2 | bounce << 4 | shock << 6 (0 none, 1 mild,
                2 severe, 3 unknown)
    1 FORMATION formation id (low 4 bits, 15 = none) | confidence << 4 (0..15, /15)
    2 WOB       downhole WOB, N per count
    3 TORQUE    downhole torque, N*m per count
    4 RPM       bit rpm per count
    5 INCL      inclination, degrees per count
    6 TOOLFACE  toolface, 360/256 degrees per count
    7 LINK      short-hop link: frames ok of the last 16 (low 4 bits, 15 = 15 or 16)
                | SNR in 3 dB steps << 4 (0..15)
"""
try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

FRAME_BITS = const(28)
SYNC = const(0b11100010010)
SYNC_BITS = const(11)
CRC_BITS = const(6)

WORD_SEV = const(0)
WORD_FORMATION = const(1)
WORD_WOB = const(2)
WORD_TORQUE = const(3)
WORD_RPM = const(4)
WORD_INCL = const(5)
WORD_TOOLFACE = const(6)
WORD_LINK = const(7)
WORD_NAMES = ("sev", "formation", "wob", "torque", "rpm", "incl", "toolface", "link")

# engineering value per payload count, (lab, field); None: not a linear quantity
SCALES = ((None, None), (None, None), (4.0, 2000.0), (0.04, 400.0), (10.0, 1.0),
          (0.5, 0.5), (360.0 / 256, 360.0 / 256), (None, None))
# the same in firmware units per count: WOB 0.1 N, torque 0.01 N*m, rpm 0.1 rpm,
# angles 0.01 deg (toolface: counts = cdeg * 256 // 36000)
FW_SCALES_LAB = (0, 0, 40, 4, 100, 50, 0, 0)
FW_SCALES_FIELD = (0, 0, 20000, 40000, 10, 50, 0, 0)


def crc6(v11):
    """CRC-6 (x^6 + x + 1) of the 11-bit value ``v11`` (type << 8 | payload), MSB first."""
    crc = 0
    i = 10
    while i >= 0:
        fb = ((v11 >> i) & 1) ^ ((crc >> 5) & 1)
        crc = (crc << 1) & 0x3F
        if fb:
            crc ^= 0x03
        i -= 1
    return crc


def frame(word_type, payload):
    """The 28-bit frame of a word; type 0..7, payload 0..255 (ValueError otherwise)."""
    if not (0 <= word_type <= 7 and 0 <= payload <= 255):
        raise ValueError("uplink word out of range")
    v = (word_type << 8) | payload
    return (SYNC << 17) | (v << 6) | crc6(v)


def quantise(word_type, value_fw, field=False):
    """Payload count of a value in firmware units (see FW_SCALES_*), rounded to
    nearest and saturated to 0..255.  Angles: inclination in 0.01 deg."""
    if word_type == WORD_TOOLFACE:
        c = (value_fw * 256 + 18000) // 36000
        return c & 0xFF
    s = (FW_SCALES_FIELD if field else FW_SCALES_LAB)[word_type]
    if s <= 0:
        raise ValueError("word type has no linear scale")
    c = (value_fw + s // 2) // s
    if c < 0:
        return 0
    if c > 255:
        return 255
    return c


class Decoder:
    """Bit-serial frame decoder; allocation-free per bit.

    ``push(bit)`` returns True when a frame checked; it is then in ``word_type`` and
    ``payload``.  Counters: ``bits``, ``frames`` (valid), ``crc_failures`` (sync seen,
    CRC wrong), ``resyncs`` (bits skipped while hunting, after the first frame).
    """

    def __init__(self):
        self.reg = 0
        self.fill = 0
        self.word_type = 0
        self.payload = 0
        self.bits = 0
        self.frames = 0
        self.crc_failures = 0
        self.skipped = 0
        self.gaps = 0

    def gap(self):
        """The line carried no signal for a bit time (idle between words, or the MWD
        aborted a word): bits on either side never form one frame."""
        self.gaps += 1
        self.fill = 0
        self.reg = 0

    def push(self, bit):
        self.bits += 1
        self.reg = ((self.reg << 1) | (bit & 1)) & 0xFFFFFFF
        self.fill += 1
        if self.fill < FRAME_BITS:
            return False
        if (self.reg >> 17) != SYNC:
            self.skipped += 1
            return False
        v = (self.reg >> 6) & 0x7FF
        if crc6(v) != self.reg & 0x3F:
            self.crc_failures += 1
            self.skipped += 1
            return False
        self.word_type = v >> 8
        self.payload = v & 0xFF
        self.frames += 1
        # keep sliding: a frame that starts within the last 28 bits (the MWD aborted a
        # word for a pre-empting one) must not be lost to this one
        return True
