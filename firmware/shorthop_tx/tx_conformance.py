"""Conformance vectors of the transmitter sub, runnable on CPython, on the MicroPython
interpreter and on a board (``mpremote run``); ``rigloop fw check`` compares them.

An integer stand-in for the bit generates the 13 channels at 2 kHz with an LCG: gravity
on acc_z, a bit turning at 300 rpm with a stick-slip swing in the first window and
backward whirl (lateral acceleration at 21x the rotation in the sensor frame, made
with a Q14 sine table) from the second window on, WOB with a bounce dip, torque,
magnetometer, noise, and one rail sample per channel every 997 steps.  One *step* is
one 2 kHz sample: ``TxSub.step`` plus the four DAC samples of ``TxSub.fill``.

Output: one line per step (the DAC samples' sum, the samples that carried signal, the
windows and packages so far, the sequence number and, at a window end, the
severities; on the steps that ran an orientation update (every 8th) the filter's
quaternion in Q28 and status code; at a window end the package's inclination and
toolface in 0.01 deg), then ``HEAP`` (bytes per step under ``micropython.heap_lock``),
``LOCKED``, ``US`` (mean µs per step), ``UNIT``, ``SAMPLES`` (sensor samples per step)
and ``DIGEST``.
"""
import gc
import array
import binascii

from tx_app import TxSub

from common_conformance import MP as _MP, ticks_us, ticks_diff, summary, held_heap

if _MP:
    import micropython


def _sin_table():
    # Q14 sine, 256 entries, by the rotation recurrence in integers (no math module)
    t = array.array("h", [0] * 256)
    c, s = 16384 << 14, 0                     # Q28 cosine, sine
    k = 402                                   # 2*pi/256 in Q14 (0.024543 * 16384)
    for i in range(256):
        t[i] = s >> 14
        c2 = c - ((s >> 14) * k)
        s = s + ((c2 >> 14) * k)
        c = c2
    return t


SIN = _sin_table()


def run(steps=3000, measure=True, emit=None, app=None):
    tx = app if app is not None else TxSub()
    raw = array.array("h", [0] * 13)
    dac = array.array("h", [0] * 4)
    seed = 12345
    heap_bytes = 0
    heap_steps = 0
    locked_ok = True
    t_us = 0
    t_n = 0
    digest = 0
    ph_rot = 0           # rotation phase, 1/65536 rev per unit (Q16)
    ph_w = 0             # whirl phase in the sensor frame
    for k in range(steps):
        seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
        nz = (seed >> 12) & 63
        # bit speed: 300 rpm = 5 rev/s; stick-slip swing +-60 % in the first window
        rpm_q = 300
        if k < 1024:
            rpm_q = 300 + (180 * SIN[(k * 3) & 255]) // 16384
        ph_rot = (ph_rot + rpm_q * 65536 // 60 // 2000) & 0xFFFF
        whirl = 4000 if k >= 1024 else 0        # counts (~7.8 g at 64 g full scale)
        ph_w = (ph_w + 21 * rpm_q * 65536 // 60 // 2000) & 0xFFFF
        ax = (whirl * SIN[(ph_w >> 8) & 255]) >> 14
        ay = (whirl * SIN[((ph_w >> 8) + 64) & 255]) >> 14
        raw[0] = ax + nz - 32
        raw[1] = -ay + ((seed >> 6) & 63) - 32
        raw[2] = -512 + ((seed >> 18) & 31) - 16            # -g: 9.81 / 627.6 * 32768
        raw[3] = nz - 32
        raw[4] = ((seed >> 3) & 63) - 32
        raw[5] = rpm_q * 6 * 32768 // 12000                 # deg/s -> counts
        raw[6] = (SIN[(ph_rot >> 8) & 255] * 5500) >> 14    # ~17 uT horizontal, rotating
        raw[7] = (SIN[((ph_rot >> 8) + 64) & 255] * 5500) >> 14
        raw[8] = 15400                                      # ~47 uT vertical
        wob = 5900 if not (2100 <= k < 2400) else 5900 - ((5900 * SIN[(k * 9) & 255]) >> 14)
        raw[9] = wob + nz                                   # ~180 N at 1000 N full scale
        raw[10] = 4000 + nz                                 # ~1.2 N*m
        raw[11] = nz
        raw[12] = -nz
        if k % 997 == 500:
            raw[k % 13] = 32767                             # a rail sample
        if measure and _MP:
            gc.collect()
            gc.disable()
            a0 = gc.mem_alloc()
            micropython.heap_lock()
        t0 = ticks_us()
        try:
            w = tx.step(raw)
            used = tx.fill(dac, 4)
        except MemoryError:
            locked_ok = False
            w = False
            used = 0
        t1 = ticks_us()
        if measure and _MP:
            micropython.heap_unlock()
            heap_bytes += gc.mem_alloc() - a0
            heap_steps += 1
            gc.enable()
        t_us += ticks_diff(t1, t0)
        t_n += 1
        # each DAC sample weighted (1, 2, 4, 8): a symbol of the fs/4 carrier is +-(A, -A, -A, A),
        # which a plain sum (or odd weights) would not see
        s = dac[0] + 2 * dac[1] + 4 * dac[2] + 8 * dac[3]
        digest = (digest * 31 + s + used * 7 + tx.seq) & 0x3FFFFFF
        if w:
            f = tx.fe.sev
            line = "%d %d %d %d %d %d %d %d %d %d" % (k, s, used, tx.windows, tx.sent, tx.seq,
                                                     f[0], f[1], f[2], f[3])
            o = tx.orient
            line += " a %d %d %d" % (o.inc_cd, o.tf_cd, o.status)
            # the package built at this window (classifier fields included)
            line += " p " + binascii.hexlify(bytes(tx.pl_info)).decode()
        else:
            line = "%d %d %d %d %d %d" % (k, s, used, tx.windows, tx.sent, tx.seq)
        o = tx.orient
        if o.n == 0:
            line += " o %d %d %d %d %d" % (o.qw, o.qx, o.qy, o.qz, o.status)
        if emit is not None:
            emit(line)
        else:
            print(line)
    return (heap_bytes // heap_steps if heap_steps else 0, locked_ok, t_us // t_n if t_n else 0, digest)


def main(steps=3000):
    tx, held = held_heap(TxSub)          # the model tables are loaded here
    heap, ok, us, digest = run(steps, app=tx)
    summary(heap, ok, us, digest, "%07x", '2 kHz sensor sample (13 channels) + 4 DAC samples', 1, held)


if __name__ == "__main__":
    main()
