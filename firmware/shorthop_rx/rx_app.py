"""The receiver sub's application: demodulator -> block checks and sequence
tracking -> severity compression -> tool bus (toolbus.dbc) and the MWD uplink words.
Pure logic; the board layer (or the HIL) feeds ADC samples with :meth:`RxSub.push`,
tool bus frames with :meth:`RxSub.on_can`, and sends what :meth:`RxSub.collect`
queues.

Time is the ADC sample count (8 kHz); nothing here reads a clock.

Per valid ``ShInfo`` package it queues ``DhSeverity``, ``DhDrilling`` and
``DhClass``, and updates the uplink values: WOB, torque, rpm, and inclination /
toolface when valid. ``ShLinkStats`` goes out every ``stats_ms``.

Uplink words (``UplinkWord``):

- A word is sent when the MWD reports ready (``MwdStatus.MwdReady`` with
  ``MwdLastSeq`` equal to our last word's sequence number).
- A word is also sent at once, with pre-emption, when a severity changed
  (``rx_compress.UplinkScheduler``).
- If no MwdStatus arrives for ``mwd_timeout_ms``, a word is sent anyway. The MWD may
  have restarted.

Bad blocks are counted by reason and dropped. Duplicates and older blocks are counted
and dropped. When the link is silent for ``link_timeout_ms``, the severities become
unknown, and that change itself goes up.

Counters for ``ShLinkStats`` and the HIL summary: ``frames_ok``, ``bad`` (per
``sh_packet`` reason), ``seq`` (lost/duplicated/reordered), ``fec_corrections``,
``esn0_hdb`` (Es/N0 of the last good frame, 0.5 dB steps). Allocation-free per sample and per block.
"""
import sh_msgs as S
import sh_packet as P
import tool_msgs as T
import uplink as U
from canpack import getsig, setsig
from rx_compress import SeverityCompressor, UplinkScheduler
from rx_demod import Demodulator

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

SAMPLES_PER_MS = const(8)
MAX_TX = const(8)

RX_DEFAULTS = {  # type: dict
    "coded": True,
    "field": False,               # uplink value scales (uplink.FW_SCALES_*)
    "fall_packages": 2,
    "link_timeout_ms": 3000,
    "sev_every": 4,
    "stats_ms": 1000,
    "mwd_timeout_ms": 10000,
}


class RxSub:
    def __init__(self, config=None):
        cfg = dict(RX_DEFAULTS)
        if config:
            for k in config:
                if k not in RX_DEFAULTS:
                    raise ValueError("unknown rx config key: " + str(k))
                cfg[k] = config[k]
        self.cfg = cfg
        self.dem = Demodulator(bool(cfg["coded"]))
        self.seq = P.SeqTracker()
        self.comp = SeverityCompressor(cfg["fall_packages"], cfg["link_timeout_ms"])
        self.sched = UplinkScheduler(self.comp, cfg["sev_every"])
        self.field = bool(cfg["field"])
        self.payload = bytearray(P.PAYLOAD_BYTES)
        self.bad = [0] * len(P.REASONS)
        self.frames_ok = 0
        self.fec_corrections = 0
        self.esn0_hdb = 0           # Es/N0 of the last good frame, 0.5 dB steps
        self.recent = 0              # last 16 blocks: 1 ok, 0 lost (bit 0 newest)
        self.samples = 0
        self.ms_acc = 0              # samples not yet counted as ms
        self.stats_due_ms = cfg["stats_ms"]
        self.pkg_new = False
        self.word_seq = 0
        self.word_due = True         # the MWD starts idle
        self.mwd_quiet_ms = 0
        self.tx_status_seen = 0
        self.bad_bus = 0
        # tool bus frames
        self.b_sev = bytearray(T.DLC_DH_SEVERITY)
        self.b_dri = bytearray(T.DLC_DH_DRILLING)
        self.b_cls = bytearray(T.DLC_DH_CLASS)
        self.b_lnk = bytearray(T.DLC_SH_LINK_STATS)
        self.b_word = bytearray(T.DLC_UPLINK_WORD)
        self.q_id = [0] * MAX_TX
        self.q_buf = [self.b_sev] * MAX_TX
        self.q_dlc = [0] * MAX_TX
        self.n_q = 0
        self.words_sent = 0

    # ------------------------------------------------------------ samples
    def push(self, buf, off, n):
        """ADC samples ``buf[off:off + n]``; handles every block completed in them."""
        dem = self.dem
        i = off
        end = off + n
        while i < end:
            i += dem.push_block(buf, i, end - i)
            if dem.ready:
                self._block(dem.block)
                dem.ack()
        self.samples += n
        self.ms_acc += n
        ms = self.ms_acc // SAMPLES_PER_MS
        self.ms_acc -= ms * SAMPLES_PER_MS
        if ms:
            self._tick(ms)

    def _block(self, blk):
        r = P.check(blk)
        if r != P.OK:
            self.bad[r] += 1
            return
        lost0 = self.seq.lost
        k = self.seq.update(P.seq_of(blk))
        if k == P.SEQ_DUPLICATE or k == P.SEQ_OLD:
            return
        if k == P.SEQ_GAP:
            gap = self.seq.lost - lost0
            self.recent = (self.recent << (gap if gap < 16 else 16)) & 0xFFFF
        self.recent = ((self.recent << 1) | 1) & 0xFFFF
        self.frames_ok += 1
        self.fec_corrections += self.dem.corrections
        self.esn0_hdb = self.dem.esn0_half_db()
        P.payload_into(blk, self.payload)
        if blk[0] == P.TYPE_INFO:
            self._info(self.payload)
        else:
            self.tx_status_seen += 1

    def _info(self, pl):
        c = self.comp
        ch = c.package(getsig(pl, S.SEV_STICK_SLIP), getsig(pl, S.SEV_WHIRL),
                       getsig(pl, S.SEV_BOUNCE), getsig(pl, S.SEV_SHOCK))
        if ch:
            self.sched.sev_changed()
        b = self.b_sev
        setsig(b, T.DH_SSI, getsig(pl, S.STICK_SLIP_INDEX))
        setsig(b, T.DH_SH_SEQ, self.seq.last)
        wob = getsig(pl, S.DH_WOB)
        tq = getsig(pl, S.DH_TORQUE)
        rpm = getsig(pl, S.BIT_RPM)
        b = self.b_dri
        setsig(b, T.DH_WOB_N, wob)
        setsig(b, T.DH_TORQUE_NM, tq)
        setsig(b, T.DH_BIT_RPM, rpm)
        b = self.b_cls
        form = getsig(pl, S.FORMATION)
        fconf = getsig(pl, S.FORMATION_CONF)
        incl = getsig(pl, S.INCLINATION)
        tf = getsig(pl, S.TOOLFACE)
        setsig(b, T.DH_FORMATION, form)
        setsig(b, T.DH_FORMATION_CONF, fconf)
        setsig(b, T.DH_DYS_CLASS, getsig(pl, S.DYS_CLASS))
        setsig(b, T.DH_DYS_CONF, getsig(pl, S.DYS_CONF))
        setsig(b, T.DH_INCLINATION, incl)
        setsig(b, T.DH_TOOLFACE, tf)
        s = self.sched
        fs = self.field
        s.set_value(U.WORD_WOB, U.quantise(U.WORD_WOB, wob, fs))
        s.set_value(U.WORD_TORQUE, U.quantise(U.WORD_TORQUE, tq, fs))
        s.set_value(U.WORD_RPM, U.quantise(U.WORD_RPM, rpm if rpm > 0 else 0, fs))
        s.set_value(U.WORD_INCL, -1 if incl == 65535 else U.quantise(U.WORD_INCL, incl, fs))
        s.set_value(U.WORD_TOOLFACE, -1 if tf == 65535 else U.quantise(U.WORD_TOOLFACE, tf, fs))
        s.set_value(U.WORD_FORMATION, -1 if form == 255 else (form & 15) | (((fconf * 15 + 127) // 255) << 4))
        self.pkg_new = True

    def _tick(self, ms):
        if self.comp.tick(ms):
            self.sched.sev_changed()
        self.sched.tick(ms)
        self.stats_due_ms -= ms
        self.mwd_quiet_ms += ms
        if self.mwd_quiet_ms >= self.cfg["mwd_timeout_ms"]:
            self.mwd_quiet_ms = 0
            self.word_due = True

    # ------------------------------------------------------------ tool bus
    def on_can(self, can_id, data, dlc):
        """A tool bus frame.  Returns False for ids this sub does not take."""
        if can_id != T.ID_MWD_STATUS:
            return False
        if dlc != T.DLC_MWD_STATUS:
            self.bad_bus += 1         # wrong length: ignored
            return True
        self.mwd_quiet_ms = 0
        self.sched.set_bit_rate_x10(getsig(data, T.MWD_BIT_RATE))
        if getsig(data, T.MWD_READY) and getsig(data, T.MWD_LAST_SEQ) == self.word_seq:
            self.sched.mwd_idle()
            self.word_due = True
        return True

    def _q(self, can_id, buf):
        n = self.n_q
        if n < MAX_TX:
            self.q_id[n] = can_id
            self.q_buf[n] = buf
            self.q_dlc[n] = len(buf)
            self.n_q = n + 1

    def collect(self):
        """Queue the frames due now in ``q_id/q_buf/q_dlc``; returns how many."""
        self.n_q = 0
        c = self.comp
        if self.pkg_new or c.changed:
            b = self.b_sev
            s = c.sev
            setsig(b, T.DH_SEV_STICK_SLIP, s[0])
            setsig(b, T.DH_SEV_WHIRL, s[1])
            setsig(b, T.DH_SEV_BOUNCE, s[2])
            setsig(b, T.DH_SEV_SHOCK, s[3])
            setsig(b, T.DH_CHANGED_MASK, c.changed)
            setsig(b, T.DH_LINK_UP, c.link_up)
            setsig(b, T.DH_SEV_SEQ, c.sev_seq)
            c.changed = 0
            self._q(T.ID_DH_SEVERITY, b)
        if self.pkg_new:
            self.pkg_new = False
            self._q(T.ID_DH_DRILLING, self.b_dri)
            self._q(T.ID_DH_CLASS, self.b_cls)
        if self.stats_due_ms <= 0:
            self.stats_due_ms += self.cfg["stats_ms"]
            b = self.b_lnk
            setsig(b, T.SH_FRAMES_OK, self.frames_ok & 0xFFFF)
            setsig(b, T.SH_CRC_FAIL, self.bad[P.BAD_CRC] & 0xFFF)
            setsig(b, T.SH_SEQ_LOST, self.seq.lost & 0xFFF)
            setsig(b, T.SH_FEC_CORR, self.fec_corrections & 0xFFFF)
            setsig(b, T.SH_SNR_DB, self.esn0_hdb)
            self._q(T.ID_SH_LINK_STATS, b)
            self._link_word()
        sch = self.sched
        if self.word_due or sch.urgent():
            t = sch.next_word()
            self.word_seq = (self.word_seq + 1) & 0xFF
            b = self.b_word
            setsig(b, T.UL_TYPE, t)
            setsig(b, T.UL_PAYLOAD, sch.payload)
            setsig(b, T.UL_PREEMPT, sch.preempt)
            setsig(b, T.UL_PRIORITY, 15 if t == U.WORD_SEV else 1)
            setsig(b, T.UL_WORD_SEQ, self.word_seq)
            self._q(T.ID_UPLINK_WORD, b)
            self.word_due = False
            self.words_sent += 1
        return self.n_q

    def _link_word(self):
        r = self.recent
        ok = 0
        while r:
            ok += r & 1
            r >>= 1
        if ok > 15:
            ok = 15
        snr = self.esn0_hdb // 6                # 3 dB steps
        if snr < 0:
            snr = 0
        elif snr > 15:
            snr = 15
        self.sched.set_value(U.WORD_LINK, ok | (snr << 4))
