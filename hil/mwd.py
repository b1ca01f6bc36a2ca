"""The MWD tool's long hop to surface, and the surface decoder at its end.

The MWD takes uplink words from the tool bus (``UplinkWord``, toolbus.dbc). It sends
each one as a 28-bit frame (``firmware/lib/uplink.py``) at ``bit_rate`` bit/s,
default 10 and settable from 1 to 20. It reports ``MwdStatus`` (ready or not,
counters) after every word and every ``status_period_s``.

- **Idle line.** Between words the line carries no signal (``None``; ``.`` in a
  ``uplink.bits`` capture). The bit clock runs without a break, so a capture is
  uniform in time: symbol k is sent at k/bit_rate.
- **Pre-emption.** A word with ``UlPreempt`` set aborts the word in flight (unless
  at most ``FINISH_BITS`` of it are left, which are finished). One idle bit time
  follows, so the surface's decoder restarts, and then the new word starts. The surface sees a cut frame, whose CRC fails and
  is counted.
- **Long-hop errors.** Bit errors are applied with probability ``ber``, seeded.
- **Surface.** :class:`Surface` runs the firmware's ``uplink.Decoder`` on the
  received bits. It timestamps every word with the time its last bit arrived.

Physics-free: no transport here. The HIL runner moves the CAN frames.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from .fwimport import module

U = module("uplink")
FINISH_BITS = 3        # a word this close to its end is finished, not aborted


@dataclass
class MwdParams:
    bit_rate: float = 10.0          # bit/s, 1..20
    ber: float = 0.0                # long-hop bit error probability
    status_period_s: float = 1.0

    def validate(self, where: str = "mwd") -> None:
        if not 1.0 <= self.bit_rate <= 20.0:
            raise ValueError(f"{where}.bit_rate = {self.bit_rate}: must be 1..20 bit/s")
        if not 0.0 <= self.ber < 0.5:
            raise ValueError(f"{where}.ber = {self.ber}: must be in [0, 0.5)")
        if self.status_period_s <= 0:
            raise ValueError(f"{where}.status_period_s must be > 0")


@dataclass
class SentWord:
    t_start: float
    word_type: int
    payload: int
    seq: int
    t_end: float | None = None      # None while in flight; aborted words keep None
    aborted: bool = False


class Mwd:
    """Bit-clocked uplink transmitter.  ``step(t)`` returns the bits due by time t."""

    def __init__(self, p: MwdParams, seed: int = 0):
        p.validate()
        self.p = p
        self.rng = np.random.default_rng(seed)
        self.t_bit = 1.0 / p.bit_rate
        self.next_bit_t = 0.0
        self.bits_sent = 0
        self.cur: SentWord | None = None
        self.cur_frame = 0
        self.cur_pos = 0                # bits of the current frame already sent
        self.pending: SentWord | None = None
        self.words_sent = 0
        self.aborted = 0
        self.last_seq = 0
        self.log: list[SentWord] = []
        self.status_due = True
        self.next_status_t = 0.0
        self.errors_applied = 0
        self.gap_bits = 0

    @property
    def ready(self) -> bool:
        return self.cur is None and self.pending is None

    def on_word(self, t: float, word_type: int, payload: int, preempt: bool, seq: int) -> None:
        """A word from the receiver sub.  Without pre-emption it waits for the word in
        flight (one-deep: a newer waiting word replaces an older one)."""
        w = SentWord(t, int(word_type), int(payload), int(seq))
        if preempt and self.cur is not None and U.FRAME_BITS - self.cur_pos > FINISH_BITS:
            self.cur.aborted = True
            self.aborted += 1
            self.cur = None
            self.gap_bits = 1
        self.pending = w
        self.last_seq = w.seq

    def step(self, t: float) -> list[tuple[float, int | None]]:
        """Advance the bit clock to time ``t``; returns (time, bit) sent, in order, with
        bit None for a bit time without signal."""
        out: list[tuple[float, int | None]] = []
        while self.next_bit_t <= t:
            if self.gap_bits:
                self.gap_bits -= 1
                out.append((self.next_bit_t + self.t_bit, None))
                self.bits_sent += 1
                self.next_bit_t += self.t_bit
                continue
            if self.cur is None and self.pending is not None:
                self.cur = self.pending
                self.cur.t_start = self.next_bit_t
                self.pending = None
                self.cur_frame = U.frame(self.cur.word_type, self.cur.payload)
                self.cur_pos = 0
                self.log.append(self.cur)
            if self.cur is not None:
                bit = (self.cur_frame >> (U.FRAME_BITS - 1 - self.cur_pos)) & 1
                self.cur_pos += 1
                if self.cur_pos == U.FRAME_BITS:
                    self.cur.t_end = self.next_bit_t + self.t_bit
                    self.cur = None
                    self.words_sent += 1
                    self.status_due = True
            else:
                out.append((self.next_bit_t + self.t_bit, None))      # idle: no signal
                self.bits_sent += 1
                self.next_bit_t += self.t_bit
                continue
            if self.p.ber > 0 and self.rng.random() < self.p.ber:
                bit ^= 1
                self.errors_applied += 1
            out.append((self.next_bit_t + self.t_bit, bit))   # received at the bit's end
            self.bits_sent += 1
            self.next_bit_t += self.t_bit
        if t >= self.next_status_t:
            self.status_due = True
            self.next_status_t = t + self.p.status_period_s
        return out

    def take_status(self) -> dict | None:
        """The MwdStatus signals when one is due (after a word, or periodically)."""
        if not self.status_due:
            return None
        self.status_due = False
        return {"MwdReady": 1 if self.ready else 0, "MwdBitRate": self.p.bit_rate,
                "MwdWordsSent": self.words_sent & 0xFFFF, "MwdLastSeq": self.last_seq & 0xFF,
                "MwdAborted": self.aborted & 0xFFFF}


@dataclass
class SurfaceWord:
    t: float
    word_type: int
    payload: int


class BitDecoder(Protocol):
    """What :class:`Surface` uses of the firmware's ``uplink.Decoder``."""
    word_type: int          # of the last valid frame
    payload: int
    bits: int               # counters since construction
    frames: int
    crc_failures: int
    gaps: int

    def gap(self) -> None: ...

    def push(self, bit: int) -> bool: ...


@dataclass
class Surface:
    """The surface decoder: the firmware's bit-serial uplink decoder, timestamped."""
    decoder: BitDecoder = field(default_factory=lambda: U.Decoder())
    words: list[SurfaceWord] = field(default_factory=list)

    def push(self, t: float, bit: int | None) -> SurfaceWord | None:
        if bit is None:
            self.decoder.gap()
            return None
        if self.decoder.push(bit):
            w = SurfaceWord(t, self.decoder.word_type, self.decoder.payload)
            self.words.append(w)
            return w
        return None

    def stats(self) -> dict:
        d = self.decoder
        return {"bits": d.bits, "frames_valid": d.frames, "crc_failures": d.crc_failures, "gaps": d.gaps}
