"""BPSK modulator of the short-hop transmitter: one burst (preamble, sync, block)
at a time, as int16 DAC samples at ``sh_phy.FS_MODEM_HZ`` (8 kHz).

Sample ``4k + i`` of a burst is ``+amp * IREF[i]`` for a 0 bit and ``-amp * IREF[i]``
for a 1 bit (sh_phy), so every sample is +-amp (no zeros, constant envelope).
DAC full scale +-32767 is the driver's peak gap current; ``amp`` is in DAC counts
(1..32767, default 16384 = half of the peak current).  Idle output is 0.
Allocation-free: :meth:`send` encodes into a buffer made in ``__init__`` and
:meth:`fill` only writes into the caller's buffer.
"""
import sh_phy

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

AMP_DEFAULT = const(16384)
AMP_MAX = const(32767)


class Modulator:
    """Queue a block with :meth:`send`, then call :meth:`fill` for every DAC buffer."""

    def __init__(self, amp=AMP_DEFAULT):
        self.syms = bytearray(sh_phy.MAX_BURST_SYMS)
        self.nsamp = 0          # samples of the queued burst
        self.pos = 0            # next sample of the burst
        self.amp = 0
        self.bursts = 0
        self.set_amplitude(amp)

    def set_amplitude(self, amp):
        """Peak DAC amplitude in counts, clamped to 0..32767; takes effect at once."""
        if amp < 0:
            amp = 0
        elif amp > AMP_MAX:
            amp = AMP_MAX
        self.amp = amp

    def busy(self):
        """True while a burst is being sent."""
        return self.pos < self.nsamp

    def idle(self):
        return self.pos >= self.nsamp

    def send(self, block, coded=True):
        """Queue ``block`` (40 bytes) coded (default) or uncoded.  Returns False (and
        queues nothing) while a burst is still in flight."""
        if self.pos < self.nsamp:
            return False
        n = sh_phy.build_burst(block, coded, self.syms)
        self.nsamp = n * sh_phy.SPS
        self.pos = 0
        self.bursts += 1
        return True

    def fill(self, dac, n):
        """Write ``n`` DAC samples (int16 counts) into ``dac[0:n]``; zeros once the
        burst is over.  Returns how many of them carried signal."""
        a = self.amp
        p = self.pos
        end = self.nsamp
        syms = self.syms
        i = 0
        while i < n and p < end:
            v = -a if syms[p >> 2] else a
            ph = p & 3
            if ph == 1 or ph == 2:
                v = -v
            dac[i] = v
            p += 1
            i += 1
        used = i
        while i < n:
            dac[i] = 0
            i += 1
        self.pos = p
        return used
