"""What the receiver sub makes of the decoded packages: severity flags with hysteresis,
and the choice of MWD uplink words within the uplink's few bit/s.

Severities (index ``SS`` stick-slip, ``WHIRL``, ``BOUNCE``, ``SHOCK``; values 0 none,
1 mild, 2 severe, 3 unknown):

- A rise is taken at once: a dysfunction must reach the surface fast.
- A fall needs ``fall_packages`` packages in a row at the lower level. One quiet
  window in a stick-slip cycle would otherwise cost two uplink words.
- When no valid package has arrived for ``link_timeout_ms``, every severity becomes
  3 (unknown). The surface then knows that the flags are stale, not clear.
- ``changed`` has bit n set when severity n changed. ``sev_seq`` counts the changes.

Uplink scheduling (:class:`UplinkScheduler`). The MWD takes one word at a time and
says when it is ready (tool bus MwdStatus). The words, first match wins:

1. A severity change. It is sent with ``preempt`` set, so that the MWD aborts the
   word in flight: a data word, or a SEV refresh whose contents are now stale. A SEV
   word that was itself sent urgently is aborted only in its first half, and only
   once. A burst of changes therefore aborts at most two words in a row. The
   latency stays below 1.5 words after the change reaches the receiver.
2. A formation change reported by the classifier (a new formation; a change of its
   confidence alone rides on the next formation word).
3. A SEV refresh every ``sev_every`` words. A surface decoder that started late, or
   lost a word to noise, gets the state back without waiting for a change.
4. Otherwise the data words in rotation: WOB, TORQUE, RPM, INCL, TOOLFACE, LINK.
   Words whose value is not available are skipped.

All methods are allocation-free.
"""
import uplink as U

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

SS = const(0)
WHIRL = const(1)
BOUNCE = const(2)
SHOCK = const(3)
UNKNOWN = const(3)

ROTATION = (U.WORD_WOB, U.WORD_TORQUE, U.WORD_RPM, U.WORD_INCL, U.WORD_TOOLFACE, U.WORD_LINK)


class SeverityCompressor:
    """Severity flags with rise-at-once / fall-after-n hysteresis and link timeout."""

    def __init__(self, fall_packages=2, link_timeout_ms=3000):
        if fall_packages < 1 or link_timeout_ms < 100:
            raise ValueError("fall_packages >= 1 and link_timeout_ms >= 100")
        self.fall_packages = fall_packages
        self.link_timeout_ms = link_timeout_ms
        self.sev = bytearray(b"\x03\x03\x03\x03")     # unknown until the first package
        self.lower_run = bytearray(4)
        self.changed = 0
        self.sev_seq = 0
        self.since_valid_ms = link_timeout_ms       # link down at start
        self.link_up = 0

    def package(self, s_ss, s_whirl, s_bounce, s_shock):
        """A valid package's severities (0..3 each).  Returns the changed mask."""
        self.since_valid_ms = 0
        self.link_up = 1
        ch = self._one(SS, s_ss) | self._one(WHIRL, s_whirl)
        ch |= self._one(BOUNCE, s_bounce) | self._one(SHOCK, s_shock)
        if ch:
            self.sev_seq = (self.sev_seq + 1) & 0xFF
        self.changed |= ch
        return ch

    def _one(self, i, new):
        cur = self.sev[i]
        if new == cur:
            self.lower_run[i] = 0
            return 0
        if cur == UNKNOWN or new > cur:       # rise (or first news after unknown)
            self.sev[i] = new
            self.lower_run[i] = 0
            return 1 << i
        n = self.lower_run[i] + 1
        if n >= self.fall_packages:
            self.sev[i] = new
            self.lower_run[i] = 0
            return 1 << i
        self.lower_run[i] = n
        return 0

    def tick(self, dt_ms):
        """Time passing without a package; returns the changed mask (link loss)."""
        if self.since_valid_ms < self.link_timeout_ms:
            self.since_valid_ms += dt_ms
            if self.since_valid_ms >= self.link_timeout_ms:
                self.link_up = 0
                ch = 0
                i = 0
                while i < 4:
                    if self.sev[i] != UNKNOWN:
                        self.sev[i] = UNKNOWN
                        ch |= 1 << i
                    self.lower_run[i] = 0
                    i += 1
                if ch:
                    self.sev_seq = (self.sev_seq + 1) & 0xFF
                self.changed |= ch
                return ch
        return 0

    def sev_word(self):
        s = self.sev
        return s[0] | (s[1] << 2) | (s[2] << 4) | (s[3] << 6)


class UplinkScheduler:
    """Chooses the next MWD uplink word; see the module docstring for the rules.

    The caller keeps the data values current with :meth:`set_value` (payload counts
    0..255, or -1 for "not available"). ``sev_changed()`` marks a severity change.
    ``next_word()`` returns the type and puts the payload in ``payload`` and the
    preempt flag in ``preempt``. ``urgent()`` says whether a word should go now,
    without waiting for the MWD to be ready.
    """

    def __init__(self, comp, sev_every=4):
        if sev_every < 1:
            raise ValueError("sev_every >= 1")
        self.comp = comp
        self.sev_every = sev_every
        self.values = [-1] * 8
        self.sev_pending = 0
        self.formation_pending = 0
        self.in_flight = -1            # type of the word the MWD is sending, -1 idle
        self.in_flight_urgent = False  # ... and whether it was sent with pre-emption
        self.in_flight_ms = 0          # ... and for how long it has been on the line
        self.chain = 0                 # pre-empting words in a row
        self.word_ms = U.FRAME_BITS * 100    # one word at 10 bit/s until the MWD says
        self.since_sev = 0
        self.rot = 0
        self.payload = 0
        self.preempt = 0
        self.words = 0
        self.preempts = 0

    def set_value(self, word_type, count):
        # a formation word is owed when the formation itself changes (low 4 bits), not
        # when only its confidence moves: the next formation word carries the latest
        if word_type == U.WORD_FORMATION and count >= 0 and (
                self.values[word_type] < 0 or (count & 15) != (self.values[word_type] & 15)):
            self.formation_pending = 1
        self.values[word_type] = count

    def sev_changed(self):
        self.sev_pending = 1

    def urgent(self):
        """A severity change is waiting and the word in flight may be aborted: any word
        but a SEV word that was itself sent urgently, which is aborted only once and
        only in its first half (so a burst of changes cannot abort word after word)."""
        if not self.sev_pending or self.in_flight < 0:
            return False
        if self.in_flight == U.WORD_SEV and self.in_flight_urgent:
            return self.chain < 2 and 2 * self.in_flight_ms < self.word_ms
        return True

    def tick(self, ms):
        """Time passing (ms): ages the word in flight."""
        if self.in_flight >= 0:
            self.in_flight_ms += ms

    def set_bit_rate_x10(self, r):
        """The MWD's bit rate in 0.1 bit/s (MwdStatus): sets the word duration."""
        if r > 0:
            self.word_ms = (U.FRAME_BITS * 10000) // r

    def mwd_idle(self):
        self.in_flight = -1
        self.chain = 0

    def next_word(self):
        pre = self.urgent()
        # the order of the module docstring: a severity change, then a formation
        # change, then the periodic SEV refresh (which must not hold a formation back)
        if self.sev_pending:
            t = U.WORD_SEV
            self.payload = self.comp.sev_word()
            self.sev_pending = 0
            self.since_sev = 0
        elif self.formation_pending and self.values[U.WORD_FORMATION] >= 0:
            t = U.WORD_FORMATION
            self.payload = self.values[t]
            self.formation_pending = 0
            self.since_sev += 1
        elif self.since_sev + 1 >= self.sev_every:
            t = U.WORD_SEV
            self.payload = self.comp.sev_word()
            self.since_sev = 0
        else:
            t = -1
            k = 0
            while k < 6:
                c = ROTATION[self.rot]
                self.rot = (self.rot + 1) % 6
                if self.values[c] >= 0:
                    t = c
                    break
                k += 1
            if t < 0:                   # nothing to say: refresh the severities
                t = U.WORD_SEV
                self.payload = self.comp.sev_word()
                self.since_sev = 0
            else:
                self.payload = self.values[t]
                self.since_sev += 1
        self.preempt = 1 if pre else 0
        if pre:
            self.preempts += 1
            self.chain += 1
        else:
            self.chain = 0
        self.in_flight = t
        self.in_flight_urgent = pre
        self.in_flight_ms = 0
        self.words += 1
        return t
