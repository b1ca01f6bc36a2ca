"""Conformance vectors of the receiver sub, runnable on CPython, on the MicroPython
interpreter and on a board (``mpremote run``); ``rigloop fw check`` compares them.

The transmit side is a BPSK burst made here from ``sh_phy.build_burst`` (the symbols
the transmitter's modulator sends, +-4096 counts) of ``ShInfo`` and ``ShTxStatus``
blocks (built with ``sh_packet``) whose severities change from block
to block, through an integer channel: LCG noise, a burst of impulses every
0.4 s and a receiver started mid-burst.  The MWD side answers every ``UplinkWord``
with an ``MwdStatus`` (ready) 50 ms later.  One *step* is 1 ms: eight ADC samples
into ``RxSub.push`` plus ``RxSub.collect``.

Output: one line per step (frames ok, bad blocks, lost sequence numbers, the
severities, the frames queued and the uplink word type when one went out), then
``HEAP``, ``LOCKED``, ``US`` (mean µs per step), ``UNIT``, ``SAMPLES`` (ADC samples
per step) and ``DIGEST``.
"""
import gc
import array

import sh_msgs as S
import sh_packet as P
import tool_msgs as T
from canpack import getsig, setsig
import sh_phy
from rx_app import RxSub

from common_conformance import MP as _MP, ticks_us, ticks_diff, summary, held_heap

if _MP:
    import micropython


def run(steps=3000, measure=True, emit=None, app=None):
    rx = app if app is not None else RxSub()
    syms = bytearray(sh_phy.MAX_BURST_SYMS)
    nsamp = 0               # samples of the burst being sent
    pos = 0
    blk = bytearray(P.BLOCK_BYTES)
    pl = bytearray(P.PAYLOAD_BYTES)
    adc = array.array("h", [0] * 8)
    st = bytearray(T.DLC_MWD_STATUS)
    seed = 987
    heap_bytes = 0
    heap_steps = 0
    locked_ok = True
    t_us = 0
    t_n = 0
    digest = 0
    seq = 0
    status_at = -1
    for k in range(steps):
        # ---- transmit side (not measured): a burst every 512 ms, the first cut
        if k % 512 == 5 and pos >= nsamp:
            for i in range(32):
                pl[i] = 0
            if seq % 5 == 4:
                setsig(pl, S.BOOT_COUNT, 3)
                setsig(pl, S.WINDOW_MS, 512)
                P.build(blk, P.TYPE_TX_STATUS, seq, pl)
            else:
                setsig(pl, S.INFO_TIME, k // 100)
                setsig(pl, S.SEV_WHIRL, (seq // 2) % 3)
                setsig(pl, S.SEV_BOUNCE, 2 if seq == 3 else 0)
                setsig(pl, S.DH_WOB, 1800 + seq)
                setsig(pl, S.BIT_RPM, 3000)
                setsig(pl, S.FORMATION, 255)
                setsig(pl, S.DYS_CLASS, 255)
                setsig(pl, S.INCLINATION, 65535)
                setsig(pl, S.TOOLFACE, 65535)
                P.build(blk, P.TYPE_INFO, seq, pl)
            nsamp = sh_phy.build_burst(blk, True, syms) * sh_phy.SPS
            pos = 0
            seq += 1
            if seq == 2:
                seq = 3                 # one block never sent: counted as lost
        for i in range(8):
            v = 0
            if pos < nsamp:
                v = -4096 if syms[pos >> 2] else 4096
                if (pos & 3) == 1 or (pos & 3) == 2:
                    v = -v
                pos += 1
            if k < 100:
                v = 0                                  # the receiver starts mid-burst
            seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
            v += ((seed >> 14) & 1023) - 512
            if k % 400 == 7 and i < 4:
                v += 6000 if (seed >> 5) & 1 else -6000
            adc[i] = v
        # ---- the measured part: 8 samples in, frames out, MWD status in
        if measure and _MP:
            gc.collect()
            gc.disable()
            a0 = gc.mem_alloc()
            micropython.heap_lock()
        t0 = ticks_us()
        wt = -1
        nq = 0
        try:
            rx.push(adc, 0, 8)
            if k == status_at:
                rx.on_can(T.ID_MWD_STATUS, st, T.DLC_MWD_STATUS)
            nq = rx.collect()
            i = 0
            while i < nq:
                if rx.q_id[i] == T.ID_UPLINK_WORD:
                    wt = getsig(rx.q_buf[i], T.UL_TYPE)
                i += 1
        except MemoryError:
            locked_ok = False
        t1 = ticks_us()
        if measure and _MP:
            micropython.heap_unlock()
            heap_bytes += gc.mem_alloc() - a0
            heap_steps += 1
            gc.enable()
        t_us += ticks_diff(t1, t0)
        t_n += 1
        if wt >= 0:
            # the MWD takes the word and is ready again 50 ms later
            setsig(st, T.MWD_READY, 1)
            setsig(st, T.MWD_BIT_RATE, 100)
            setsig(st, T.MWD_LAST_SEQ, rx.word_seq)
            status_at = k + 50
        sv = rx.comp.sev
        digest = (digest * 31 + rx.frames_ok * 7 + nq + wt + sv[1] * 3 + rx.seq.lost) & 0x3FFFFFF
        line = "%d %d %d %d %d%d%d%d %d %d" % (k, rx.frames_ok, rx.bad[P.BAD_CRC], rx.seq.lost,
                                               sv[0], sv[1], sv[2], sv[3], nq, wt)
        if emit is not None:
            emit(line)
        else:
            print(line)
    return (heap_bytes // heap_steps if heap_steps else 0, locked_ok, t_us // t_n if t_n else 0, digest)


def main(steps=3000):
    rx, held = held_heap(RxSub)
    heap, ok, us, digest = run(steps, app=rx)
    summary(heap, ok, us, digest, "%07x", '1 ms: 8 ADC samples + tool bus', 8, held)


if __name__ == "__main__":
    main()
