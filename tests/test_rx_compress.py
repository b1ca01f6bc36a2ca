"""The receiver sub's severity compression and MWD uplink word scheduling."""
import pytest

from rigloop.firmware_tools import paths

C = paths.firmware_module("rx_compress", "shorthop_rx")
U = paths.firmware_module("uplink", "shorthop_rx")


def test_unknown_until_first_package_then_rise_at_once_fall_after_n():
    c = C.SeverityCompressor(fall_packages=2)
    assert list(c.sev) == [3, 3, 3, 3] and c.link_up == 0
    assert c.package(0, 0, 0, 0) == 0b1111            # first news replaces unknown
    assert c.package(0, 2, 0, 0) == 0b0010            # whirl severe at once
    assert c.sev[C.WHIRL] == 2
    assert c.package(0, 0, 0, 0) == 0                 # one quiet package: held
    assert c.sev[C.WHIRL] == 2
    assert c.package(0, 2, 0, 0) == 0                 # back up: the run restarts
    assert c.package(0, 1, 0, 0) == 0
    assert c.package(0, 1, 0, 0) == 0b0010            # two in a row at the lower level
    assert c.sev[C.WHIRL] == 1
    assert c.sev_seq == 3


def test_link_timeout_makes_every_severity_unknown_once():
    c = C.SeverityCompressor(fall_packages=2, link_timeout_ms=3000)
    c.package(1, 0, 2, 0)
    assert c.tick(2990) == 0 and c.link_up == 1
    assert c.tick(20) == 0b1111 and list(c.sev) == [3, 3, 3, 3] and c.link_up == 0
    assert c.tick(5000) == 0                           # reported once
    assert c.package(1, 0, 0, 0) == 0b1111 and c.link_up == 1


def test_bad_config_refused():
    with pytest.raises(ValueError):
        C.SeverityCompressor(fall_packages=0)
    with pytest.raises(ValueError):
        C.UplinkScheduler(C.SeverityCompressor(), sev_every=0)


def test_scheduler_rotation_refresh_and_preempt():
    c = C.SeverityCompressor()
    c.package(0, 0, 0, 0)
    s = C.UplinkScheduler(c, sev_every=4)
    s.set_value(U.WORD_WOB, 45)
    s.set_value(U.WORD_RPM, 30)
    types = [s.next_word() for _ in range(8)]
    # SEV every 4th word, the available data words in rotation between
    assert types == [U.WORD_WOB, U.WORD_RPM, U.WORD_WOB, U.WORD_SEV, U.WORD_RPM, U.WORD_WOB, U.WORD_RPM, U.WORD_SEV]
    assert not s.urgent()
    s.next_word()                                     # a data word is in flight
    assert s.in_flight == U.WORD_WOB
    c.package(0, 2, 0, 0)
    s.sev_changed()
    assert s.urgent()
    assert s.next_word() == U.WORD_SEV and s.preempt == 1 and s.payload == 2 << 2
    # a second change early in that urgent SEV word aborts it once more ...
    c.package(0, 2, 1, 0)
    s.sev_changed()
    s.tick(1000)
    assert s.urgent()
    assert s.next_word() == U.WORD_SEV and s.preempt == 1
    # ... but a third waits for it: no abort chain
    c.package(0, 2, 2, 0)
    s.sev_changed()
    assert not s.urgent()
    s.mwd_idle()
    assert s.next_word() == U.WORD_SEV and s.preempt == 0 and s.payload == (2 << 2) | (2 << 4)


def test_an_urgent_sev_word_past_its_half_is_let_finish():
    c = C.SeverityCompressor()
    c.package(0, 0, 0, 0)
    s = C.UplinkScheduler(c, sev_every=100)
    s.set_value(U.WORD_WOB, 1)
    s.set_bit_rate_x10(100)                        # 10 bit/s: 2.8 s words
    assert s.word_ms == 2800
    s.next_word()
    c.package(2, 0, 0, 0)
    s.sev_changed()
    s.next_word()                                  # urgent SEV in flight
    s.tick(1500)                                   # past its half
    c.package(2, 2, 0, 0)
    s.sev_changed()
    assert not s.urgent()


def test_a_stale_sev_refresh_in_flight_is_preempted():
    c = C.SeverityCompressor()
    c.package(0, 0, 0, 0)
    s = C.UplinkScheduler(c, sev_every=1)
    assert s.next_word() == U.WORD_SEV and s.preempt == 0      # a routine refresh in flight
    c.package(2, 0, 0, 0)
    s.sev_changed()
    assert s.urgent()
    assert s.next_word() == U.WORD_SEV and s.preempt == 1 and s.payload == 2


def test_formation_change_goes_before_data_words():
    c = C.SeverityCompressor()
    c.package(0, 0, 0, 0)
    s = C.UplinkScheduler(c, sev_every=10)
    s.set_value(U.WORD_WOB, 45)
    s.set_value(U.WORD_FORMATION, 0x52)
    assert s.next_word() == U.WORD_FORMATION and s.payload == 0x52
    assert s.next_word() == U.WORD_WOB
    s.set_value(U.WORD_FORMATION, 0x52)                # unchanged: not sent again
    assert s.next_word() == U.WORD_WOB


def test_nothing_available_sends_severities():
    c = C.SeverityCompressor()
    s = C.UplinkScheduler(c, sev_every=100)
    assert s.next_word() == U.WORD_SEV and s.payload == 0xFF   # all unknown


def test_formation_change_goes_before_the_periodic_refresh_and_confidence_alone_waits():
    c = C.SeverityCompressor()
    c.package(0, 0, 0, 0)
    s = C.UplinkScheduler(c, sev_every=2)
    s.set_value(U.WORD_WOB, 45)
    assert s.next_word() == U.WORD_WOB          # since_sev 1: the next word would be a refresh
    s.set_value(U.WORD_FORMATION, 0x52)
    assert s.next_word() == U.WORD_FORMATION    # ... but a new formation goes first
    assert s.next_word() == U.WORD_SEV          # then the refresh
    s.set_value(U.WORD_FORMATION, 0x62)         # same formation (2), higher confidence
    assert s.next_word() == U.WORD_WOB and s.formation_pending == 0
    s.set_value(U.WORD_FORMATION, 0x63)         # formation 3
    assert s.next_word() == U.WORD_FORMATION and s.payload == 0x63
