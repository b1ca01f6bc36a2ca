"""Pack and unpack little-endian (Intel) CAN signals in place.

A signal spec is one small int generated from the DBC into ``rig_msgs``::

    spec = start_bit | (length << 6) | (signed << 11)      # length <= 29

Messages longer than 8 bytes (the short-hop packets of ``shorthop.dbc``, up to 64
bytes) use the *wide* spec, marked by bit 15::

    spec = 0x8000 | start_bit | (length << 9) | (signed << 14)  # start < 512

Values are the DBC *raw* integers (the firmware's units are chosen so raw = internal
unit, e.g. WOB in 0.1 N).  Both functions are allocation-free.  ``setsig`` saturates
a value outside the signal's raw range rather than wrapping it.
"""


def getsig(buf, spec):
    if spec & 0x8000:
        pos = spec & 511
        length = (spec >> 9) & 31
        signed = (spec >> 14) & 1
    else:
        pos = spec & 63
        length = (spec >> 6) & 31
        signed = spec >> 11
    got = 0
    v = 0
    while got < length:
        sh = pos & 7
        take = 8 - sh
        if take > length - got:
            take = length - got
        v |= ((buf[pos >> 3] >> sh) & ((1 << take) - 1)) << got
        got += take
        pos += take
    if signed and v >> (length - 1):
        v -= 1 << length
    return v


def setsig(buf, spec, value):
    if spec & 0x8000:
        pos = spec & 511
        length = (spec >> 9) & 31
        signed = (spec >> 14) & 1
    else:
        pos = spec & 63
        length = (spec >> 6) & 31
        signed = spec >> 11
    if signed:
        hi = (1 << (length - 1)) - 1
        lo = -hi - 1
    else:
        hi = (1 << length) - 1
        lo = 0
    if value > hi:
        value = hi
    elif value < lo:
        value = lo
    if value < 0:
        value += 1 << length
    put = 0
    while put < length:
        sh = pos & 7
        take = 8 - sh
        if take > length - put:
            take = length - put
        mask = ((1 << take) - 1) << sh
        i = pos >> 3
        buf[i] = (buf[i] & ~mask & 0xFF) | (((value >> put) << sh) & mask)
        put += take
        pos += take
