"""HMAC-SHA-256 (RFC 2104, FIPS 180-4) in small integers, allocation-free per MAC.

Why not ``hashlib``: MicroPython's ``hashlib.sha256`` allocates a context object per
hash and a new ``bytes`` per ``digest()``, which breaks the firmware's allocation-free
step (``micropython.heap_lock()``), and a 32-bit word does not fit a small int on a
32-bit port (|x| < 2**30).  So every 32-bit word here is held as two 16-bit halves
(``hi``, ``lo``), each in 0..0xFFFF
a sum of five halves plus carries stays below
2**20, and a shift is masked *before* it moves bits up, so no intermediate ever
reaches 2**30.  The result equals Python's ``hmac.new(key, msg, hashlib.sha256)``
(the tests compare them on random keys and messages).

The key's inner and outer pad blocks are hashed once, in ``set_key`` (which may
allocate: it runs at boot or when a key is provisioned).  A MAC over a message of at
most ``MAX_MSG`` (55) bytes then costs exactly two compressions: the message block
from the inner midstate, and the inner digest from the outer midstate.

Formats: keys and messages are bytes-like (``bytes``, ``bytearray``)
``mac_into``
writes the first ``n`` bytes of the 32-byte tag into a caller's buffer.  Errors:
``set_key`` raises ValueError for an empty key
``mac_into`` raises ValueError for a
message longer than ``MAX_MSG`` (a programming error: the wire layouts are shorter).
"""
import array
import sys

# Under CPython (the HIL's in-process firmware) the same MAC comes from the C ``hmac``:
# the pure version costs ~0.6 ms per MAC there and would slow every HIL run; the
# results are identical (tests compare both on random keys and messages, and the
# conformance vectors run the pure one under MicroPython).  MicroPython always runs
# the pure version (allocation-free).
if sys.implementation.name == "cpython":
    import hashlib as _hashlib
    import hmac as _hmac  # type: ignore[import-not-found]  # CPython only (not in the MicroPython stubs)
else:
    _hmac = None

MAX_MSG = 55   # one SHA-256 block holds the message, the 0x80 pad byte and the 8-byte length

_K = (
    0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4, 0xab1c5ed5,
    0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe, 0x9bdc06a7, 0xc19bf174,
    0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f, 0x4a7484aa, 0x5cb0a9dc, 0x76f988da,
    0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7, 0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967,
    0x27b70a85, 0x2e1b2138, 0x4d2c6dfc, 0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85,
    0xa2bfe8a1, 0xa81a664b, 0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070,
    0x19a4c116, 0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
    0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7, 0xc67178f2,
)
_H0 = (0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a, 0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19)


def _halves(words):
    """32-bit words -> array('H') of 2*len halves, hi first.  Import-time only."""
    out = array.array("H", [0] * (2 * len(words)))
    for i, w in enumerate(words):
        out[2 * i] = w >> 16
        out[2 * i + 1] = w & 0xFFFF
    return out


KH = _halves(_K)   # round constants as halves
H0 = _halves(_H0)


def compress(st, blk, w):
    """One SHA-256 compression: ``st`` (array('H'), 16 halves) updated in place from
    the 64-byte block ``blk``; ``w`` is a 128-half scratch array.  Allocation-free."""
    k = KH
    # message schedule, W[t] as halves at w[2t], w[2t+1]
    i = 0
    while i < 16:
        j = 4 * i
        w[2 * i] = (blk[j] << 8) | blk[j + 1]
        w[2 * i + 1] = (blk[j + 2] << 8) | blk[j + 3]
        i += 1
    j = 32                    # 2t: W[t]'s hi half at w[j], lo at w[j + 1]
    while j < 128:
        # s0 = rotr7 ^ rotr18 ^ shr3 of W[t-15]
        h = w[j - 30]
        lw = w[j - 29]
        s0h = ((h >> 7) | ((lw & 0x7F) << 9)) ^ ((lw >> 2) | ((h & 0x3) << 14)) ^ (h >> 3)
        s0l = ((lw >> 7) | ((h & 0x7F) << 9)) ^ ((h >> 2) | ((lw & 0x3) << 14)) ^ ((lw >> 3) | ((h & 0x7) << 13))
        # s1 = rotr17 ^ rotr19 ^ shr10 of W[t-2]
        h = w[j - 4]
        lw = w[j - 3]
        lo = ((((h >> 1) | ((lw & 0x1) << 15)) ^ ((h >> 3) | ((lw & 0x7) << 13)) ^ ((lw >> 10) | ((h & 0x3FF) << 6)))
              + w[j - 13] + s0l + w[j - 31])
        w[j + 1] = lo & 0xFFFF
        w[j] = ((((lw >> 1) | ((h & 0x1) << 15)) ^ ((lw >> 3) | ((h & 0x7) << 13)) ^ (h >> 10))
                + w[j - 14] + s0h + w[j - 32] + (lo >> 16)) & 0xFFFF
        j += 2
    ah = st[0]
    al = st[1]
    bh = st[2]
    bl = st[3]
    ch = st[4]
    cl = st[5]
    dh = st[6]
    dl = st[7]
    eh = st[8]
    el = st[9]
    fh = st[10]
    fl = st[11]
    gh = st[12]
    gl = st[13]
    hh = st[14]
    hl = st[15]
    # 64 rounds, 8 per pass: the working variables' roles rotate by one each round
    # (no renaming of the eight words), t1/t2 sums of at most five halves + carries
    i = 0
    while i < 128:
        # round i/2 + 0: S1(e) + Ch(e, f, g), then S0(a) + Maj(a, b, c)
        x = (((eh >> 6) | ((el & 0x3F) << 10)) ^ ((eh >> 11) | ((el & 0x7FF) << 5))
             ^ ((el >> 9) | ((eh & 0x1FF) << 7)))
        y = (((el >> 6) | ((eh & 0x3F) << 10)) ^ ((el >> 11) | ((eh & 0x7FF) << 5))
             ^ ((eh >> 9) | ((el & 0x1FF) << 7)))
        lo = hl + y + (gl ^ (el & (fl ^ gl))) + k[i + 1] + w[i + 1]
        t1h = hh + x + (gh ^ (eh & (fh ^ gh))) + k[i] + w[i] + (lo >> 16)
        t1l = lo & 0xFFFF
        x = (((ah >> 2) | ((al & 0x3) << 14)) ^ ((ah >> 13) | ((al & 0x1FFF) << 3))
             ^ ((al >> 6) | ((ah & 0x3F) << 10)))
        y = (((al >> 2) | ((ah & 0x3) << 14)) ^ ((al >> 13) | ((ah & 0x1FFF) << 3))
             ^ ((ah >> 6) | ((al & 0x3F) << 10)))
        y += (al & bl) | (cl & (al | bl))
        x += ((ah & bh) | (ch & (ah | bh))) + (y >> 16)
        lo = dl + t1l
        dl = lo & 0xFFFF
        dh = (dh + t1h + (lo >> 16)) & 0xFFFF
        lo = t1l + (y & 0xFFFF)
        hl = lo & 0xFFFF
        hh = (t1h + x + (lo >> 16)) & 0xFFFF
        # round i/2 + 1: S1(e) + Ch(e, f, g), then S0(a) + Maj(a, b, c)
        x = (((dh >> 6) | ((dl & 0x3F) << 10)) ^ ((dh >> 11) | ((dl & 0x7FF) << 5))
             ^ ((dl >> 9) | ((dh & 0x1FF) << 7)))
        y = (((dl >> 6) | ((dh & 0x3F) << 10)) ^ ((dl >> 11) | ((dh & 0x7FF) << 5))
             ^ ((dh >> 9) | ((dl & 0x1FF) << 7)))
        lo = gl + y + (fl ^ (dl & (el ^ fl))) + k[i + 3] + w[i + 3]
        t1h = gh + x + (fh ^ (dh & (eh ^ fh))) + k[i + 2] + w[i + 2] + (lo >> 16)
        t1l = lo & 0xFFFF
        x = (((hh >> 2) | ((hl & 0x3) << 14)) ^ ((hh >> 13) | ((hl & 0x1FFF) << 3))
             ^ ((hl >> 6) | ((hh & 0x3F) << 10)))
        y = (((hl >> 2) | ((hh & 0x3) << 14)) ^ ((hl >> 13) | ((hh & 0x1FFF) << 3))
             ^ ((hh >> 6) | ((hl & 0x3F) << 10)))
        y += (hl & al) | (bl & (hl | al))
        x += ((hh & ah) | (bh & (hh | ah))) + (y >> 16)
        lo = cl + t1l
        cl = lo & 0xFFFF
        ch = (ch + t1h + (lo >> 16)) & 0xFFFF
        lo = t1l + (y & 0xFFFF)
        gl = lo & 0xFFFF
        gh = (t1h + x + (lo >> 16)) & 0xFFFF
        # round i/2 + 2: S1(e) + Ch(e, f, g), then S0(a) + Maj(a, b, c)
        x = (((ch >> 6) | ((cl & 0x3F) << 10)) ^ ((ch >> 11) | ((cl & 0x7FF) << 5))
             ^ ((cl >> 9) | ((ch & 0x1FF) << 7)))
        y = (((cl >> 6) | ((ch & 0x3F) << 10)) ^ ((cl >> 11) | ((ch & 0x7FF) << 5))
             ^ ((ch >> 9) | ((cl & 0x1FF) << 7)))
        lo = fl + y + (el ^ (cl & (dl ^ el))) + k[i + 5] + w[i + 5]
        t1h = fh + x + (eh ^ (ch & (dh ^ eh))) + k[i + 4] + w[i + 4] + (lo >> 16)
        t1l = lo & 0xFFFF
        x = (((gh >> 2) | ((gl & 0x3) << 14)) ^ ((gh >> 13) | ((gl & 0x1FFF) << 3))
             ^ ((gl >> 6) | ((gh & 0x3F) << 10)))
        y = (((gl >> 2) | ((gh & 0x3) << 14)) ^ ((gl >> 13) | ((gh & 0x1FFF) << 3))
             ^ ((gh >> 6) | ((gl & 0x3F) << 10)))
        y += (gl & hl) | (al & (gl | hl))
        x += ((gh & hh) | (ah & (gh | hh))) + (y >> 16)
        lo = bl + t1l
        bl = lo & 0xFFFF
        bh = (bh + t1h + (lo >> 16)) & 0xFFFF
        lo = t1l + (y & 0xFFFF)
        fl = lo & 0xFFFF
        fh = (t1h + x + (lo >> 16)) & 0xFFFF
        # round i/2 + 3: S1(e) + Ch(e, f, g), then S0(a) + Maj(a, b, c)
        x = (((bh >> 6) | ((bl & 0x3F) << 10)) ^ ((bh >> 11) | ((bl & 0x7FF) << 5))
             ^ ((bl >> 9) | ((bh & 0x1FF) << 7)))
        y = (((bl >> 6) | ((bh & 0x3F) << 10)) ^ ((bl >> 11) | ((bh & 0x7FF) << 5))
             ^ ((bh >> 9) | ((bl & 0x1FF) << 7)))
        lo = el + y + (dl ^ (bl & (cl ^ dl))) + k[i + 7] + w[i + 7]
        t1h = eh + x + (dh ^ (bh & (ch ^ dh))) + k[i + 6] + w[i + 6] + (lo >> 16)
        t1l = lo & 0xFFFF
        x = (((fh >> 2) | ((fl & 0x3) << 14)) ^ ((fh >> 13) | ((fl & 0x1FFF) << 3))
             ^ ((fl >> 6) | ((fh & 0x3F) << 10)))
        y = (((fl >> 2) | ((fh & 0x3) << 14)) ^ ((fl >> 13) | ((fh & 0x1FFF) << 3))
             ^ ((fh >> 6) | ((fl & 0x3F) << 10)))
        y += (fl & gl) | (hl & (fl | gl))
        x += ((fh & gh) | (hh & (fh | gh))) + (y >> 16)
        lo = al + t1l
        al = lo & 0xFFFF
        ah = (ah + t1h + (lo >> 16)) & 0xFFFF
        lo = t1l + (y & 0xFFFF)
        el = lo & 0xFFFF
        eh = (t1h + x + (lo >> 16)) & 0xFFFF
        # round i/2 + 4: S1(e) + Ch(e, f, g), then S0(a) + Maj(a, b, c)
        x = (((ah >> 6) | ((al & 0x3F) << 10)) ^ ((ah >> 11) | ((al & 0x7FF) << 5))
             ^ ((al >> 9) | ((ah & 0x1FF) << 7)))
        y = (((al >> 6) | ((ah & 0x3F) << 10)) ^ ((al >> 11) | ((ah & 0x7FF) << 5))
             ^ ((ah >> 9) | ((al & 0x1FF) << 7)))
        lo = dl + y + (cl ^ (al & (bl ^ cl))) + k[i + 9] + w[i + 9]
        t1h = dh + x + (ch ^ (ah & (bh ^ ch))) + k[i + 8] + w[i + 8] + (lo >> 16)
        t1l = lo & 0xFFFF
        x = (((eh >> 2) | ((el & 0x3) << 14)) ^ ((eh >> 13) | ((el & 0x1FFF) << 3))
             ^ ((el >> 6) | ((eh & 0x3F) << 10)))
        y = (((el >> 2) | ((eh & 0x3) << 14)) ^ ((el >> 13) | ((eh & 0x1FFF) << 3))
             ^ ((eh >> 6) | ((el & 0x3F) << 10)))
        y += (el & fl) | (gl & (el | fl))
        x += ((eh & fh) | (gh & (eh | fh))) + (y >> 16)
        lo = hl + t1l
        hl = lo & 0xFFFF
        hh = (hh + t1h + (lo >> 16)) & 0xFFFF
        lo = t1l + (y & 0xFFFF)
        dl = lo & 0xFFFF
        dh = (t1h + x + (lo >> 16)) & 0xFFFF
        # round i/2 + 5: S1(e) + Ch(e, f, g), then S0(a) + Maj(a, b, c)
        x = (((hh >> 6) | ((hl & 0x3F) << 10)) ^ ((hh >> 11) | ((hl & 0x7FF) << 5))
             ^ ((hl >> 9) | ((hh & 0x1FF) << 7)))
        y = (((hl >> 6) | ((hh & 0x3F) << 10)) ^ ((hl >> 11) | ((hh & 0x7FF) << 5))
             ^ ((hh >> 9) | ((hl & 0x1FF) << 7)))
        lo = cl + y + (bl ^ (hl & (al ^ bl))) + k[i + 11] + w[i + 11]
        t1h = ch + x + (bh ^ (hh & (ah ^ bh))) + k[i + 10] + w[i + 10] + (lo >> 16)
        t1l = lo & 0xFFFF
        x = (((dh >> 2) | ((dl & 0x3) << 14)) ^ ((dh >> 13) | ((dl & 0x1FFF) << 3))
             ^ ((dl >> 6) | ((dh & 0x3F) << 10)))
        y = (((dl >> 2) | ((dh & 0x3) << 14)) ^ ((dl >> 13) | ((dh & 0x1FFF) << 3))
             ^ ((dh >> 6) | ((dl & 0x3F) << 10)))
        y += (dl & el) | (fl & (dl | el))
        x += ((dh & eh) | (fh & (dh | eh))) + (y >> 16)
        lo = gl + t1l
        gl = lo & 0xFFFF
        gh = (gh + t1h + (lo >> 16)) & 0xFFFF
        lo = t1l + (y & 0xFFFF)
        cl = lo & 0xFFFF
        ch = (t1h + x + (lo >> 16)) & 0xFFFF
        # round i/2 + 6: S1(e) + Ch(e, f, g), then S0(a) + Maj(a, b, c)
        x = (((gh >> 6) | ((gl & 0x3F) << 10)) ^ ((gh >> 11) | ((gl & 0x7FF) << 5))
             ^ ((gl >> 9) | ((gh & 0x1FF) << 7)))
        y = (((gl >> 6) | ((gh & 0x3F) << 10)) ^ ((gl >> 11) | ((gh & 0x7FF) << 5))
             ^ ((gh >> 9) | ((gl & 0x1FF) << 7)))
        lo = bl + y + (al ^ (gl & (hl ^ al))) + k[i + 13] + w[i + 13]
        t1h = bh + x + (ah ^ (gh & (hh ^ ah))) + k[i + 12] + w[i + 12] + (lo >> 16)
        t1l = lo & 0xFFFF
        x = (((ch >> 2) | ((cl & 0x3) << 14)) ^ ((ch >> 13) | ((cl & 0x1FFF) << 3))
             ^ ((cl >> 6) | ((ch & 0x3F) << 10)))
        y = (((cl >> 2) | ((ch & 0x3) << 14)) ^ ((cl >> 13) | ((ch & 0x1FFF) << 3))
             ^ ((ch >> 6) | ((cl & 0x3F) << 10)))
        y += (cl & dl) | (el & (cl | dl))
        x += ((ch & dh) | (eh & (ch | dh))) + (y >> 16)
        lo = fl + t1l
        fl = lo & 0xFFFF
        fh = (fh + t1h + (lo >> 16)) & 0xFFFF
        lo = t1l + (y & 0xFFFF)
        bl = lo & 0xFFFF
        bh = (t1h + x + (lo >> 16)) & 0xFFFF
        # round i/2 + 7: S1(e) + Ch(e, f, g), then S0(a) + Maj(a, b, c)
        x = (((fh >> 6) | ((fl & 0x3F) << 10)) ^ ((fh >> 11) | ((fl & 0x7FF) << 5))
             ^ ((fl >> 9) | ((fh & 0x1FF) << 7)))
        y = (((fl >> 6) | ((fh & 0x3F) << 10)) ^ ((fl >> 11) | ((fh & 0x7FF) << 5))
             ^ ((fh >> 9) | ((fl & 0x1FF) << 7)))
        lo = al + y + (hl ^ (fl & (gl ^ hl))) + k[i + 15] + w[i + 15]
        t1h = ah + x + (hh ^ (fh & (gh ^ hh))) + k[i + 14] + w[i + 14] + (lo >> 16)
        t1l = lo & 0xFFFF
        x = (((bh >> 2) | ((bl & 0x3) << 14)) ^ ((bh >> 13) | ((bl & 0x1FFF) << 3))
             ^ ((bl >> 6) | ((bh & 0x3F) << 10)))
        y = (((bl >> 2) | ((bh & 0x3) << 14)) ^ ((bl >> 13) | ((bh & 0x1FFF) << 3))
             ^ ((bh >> 6) | ((bl & 0x3F) << 10)))
        y += (bl & cl) | (dl & (bl | cl))
        x += ((bh & ch) | (dh & (bh | ch))) + (y >> 16)
        lo = el + t1l
        el = lo & 0xFFFF
        eh = (eh + t1h + (lo >> 16)) & 0xFFFF
        lo = t1l + (y & 0xFFFF)
        al = lo & 0xFFFF
        ah = (t1h + x + (lo >> 16)) & 0xFFFF
        i += 16
    _add(st, 0, ah, al)
    _add(st, 2, bh, bl)
    _add(st, 4, ch, cl)
    _add(st, 6, dh, dl)
    _add(st, 8, eh, el)
    _add(st, 10, fh, fl)
    _add(st, 12, gh, gl)
    _add(st, 14, hh, hl)


def _add(st, i, h, lw):
    lo = st[i + 1] + lw
    st[i + 1] = lo & 0xFFFF
    st[i] = (st[i] + h + (lo >> 16)) & 0xFFFF


class HmacSha256:
    """HMAC-SHA-256 with a fixed key; ``mac_into`` allocates nothing.

    Buffers: two 16-half midstates (inner, outer), a working state, a 64-byte block
    and the 128-half schedule, all allocated here.
    """

    def __init__(self, key=None, pure=False):
        self._fast = None
        self._pure = pure or _hmac is None
        self._ist = array.array("H", [0] * 16)
        self._ost = array.array("H", [0] * 16)
        self._st = array.array("H", [0] * 16)
        self._blk = bytearray(64)
        self._w = array.array("H", [0] * 128)
        self.keyed = False
        if key is not None:
            self.set_key(key)

    def set_key(self, key):
        """Load ``key`` (1..64 bytes used as is; longer keys are hashed first, as
        RFC 2104 says) and precompute the pad midstates.  May allocate."""
        n = len(key)
        if n == 0:
            raise ValueError("HMAC key is empty: provision a rig key (rigloop flash --key)")
        if n > 64:
            key = self._hash_long(key)
            n = 32
        for pad, st in ((0x36, self._ist), (0x5C, self._ost)):
            blk = self._blk
            for i in range(64):
                blk[i] = (key[i] if i < n else 0) ^ pad
            for i in range(16):
                st[i] = H0[i]
            compress(st, blk, self._w)
        if not self._pure:
            self._fast = _hmac.new(bytes(key), digestmod=_hashlib.sha256)
        self.keyed = True

    def _hash_long(self, data):
        """Plain SHA-256 of ``data`` (any length), for keys over 64 bytes.  Allocates."""
        st = array.array("H", H0)
        m = bytearray(data) + b"\x80"
        while len(m) % 64 != 56:
            m.append(0)
        bits = 8 * len(data)
        m += bytes((bits >> (8 * (7 - i))) & 0xFF for i in range(8))
        for off in range(0, len(m), 64):
            compress(st, m[off:off + 64], self._w)
        out = bytearray(32)
        _store(st, out, 0, 32)
        return bytes(out)

    def mac_into(self, msg, mlen, out, off, n):
        """Write the first ``n`` (1..32) bytes of HMAC(key, msg[:mlen]) to
        ``out[off:off+n]``.  ``mlen`` <= ``MAX_MSG``.  Allocation-free."""
        if mlen > MAX_MSG:
            raise ValueError("HMAC message too long for one block")
        if self._fast is not None:
            h = self._fast.copy()
            h.update(memoryview(msg)[:mlen])
            out[off:off + n] = h.digest()[:n]
            return
        st = self._st
        blk = self._blk
        w = self._w
        # inner hash: midstate(key ^ ipad) + msg + pad; total length 64 + mlen bytes
        i = 0
        while i < 16:
            st[i] = self._ist[i]
            i += 1
        _pad_block(blk, msg, mlen, 64 + mlen)
        compress(st, blk, w)
        # outer hash: midstate(key ^ opad) + inner digest (32 bytes) + pad
        _store(st, blk, 0, 32)
        i = 0
        while i < 16:
            st[i] = self._ost[i]
            i += 1
        _pad_tail(blk, 32, 96)
        compress(st, blk, w)
        _store(st, out, off, n)


def _pad_block(blk, msg, mlen, total):
    i = 0
    while i < mlen:
        blk[i] = msg[i]
        i += 1
    _pad_tail(blk, mlen, total)


def _pad_tail(blk, mlen, total):
    """0x80, zeros, then the message length in bits (big-endian, 64-bit) in the last
    8 bytes; ``total`` < 2**20 bytes here, so the bit count fits a small int."""
    blk[mlen] = 0x80
    i = mlen + 1
    while i < 56:
        blk[i] = 0
        i += 1
    bits = 8 * total
    blk[56] = 0
    blk[57] = 0
    blk[58] = 0
    blk[59] = 0
    blk[60] = 0
    blk[61] = (bits >> 16) & 0xFF
    blk[62] = (bits >> 8) & 0xFF
    blk[63] = bits & 0xFF


def _store(st, out, off, n):
    """First ``n`` bytes of the big-endian state into ``out[off:]``."""
    i = 0
    while i < n:
        h = st[i >> 1]
        out[off + i] = (h >> 8) if (i & 1) == 0 else (h & 0xFF)
        i += 1


def eq_const(a, aoff, b, boff, n):
    """True when ``a[aoff:aoff+n] == b[boff:boff+n]``, in time independent of where
    they differ (every byte is compared; no early exit).  Allocation-free."""
    d = 0
    i = 0
    while i < n:
        d |= a[aoff + i] ^ b[boff + i]
        i += 1
    return d == 0
