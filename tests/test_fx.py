"""Fixed-point helpers: scaled multiply error bounds, saturation, CRC check values."""
import binascii
import random

import pytest

import fx
from crc16 import crc16


def test_mulsh_within_two_lsb_of_exact_floor():
    rnd = random.Random(1)
    for _ in range(20000):
        x = rnd.randint(-(1 << 29), 1 << 29)
        m = rnd.randint(-16383, 16383)
        s = rnd.randint(0, 44)
        exact = (x * m) >> s
        got = fx.mulsh(x, m, s)
        if abs(exact) < fx.LIM:
            assert exact - 2 < got <= exact, (x, m, s)
        else:
            assert got == (fx.LIM if exact > 0 else -fx.LIM)


def test_seg_inverse_gives_q14_fraction():
    for span in (2, 3, 100, 2000, 12345, 1 << 20, (1 << 28) - 1):
        m, s = fx.seg_inverse(span)
        assert 0 < m < 16384
        assert abs(fx.interp_frac_q14(span, 0, m, s) - 16384) <= 3
        assert abs(fx.interp_frac_q14(span // 2, 0, m, s) - (span // 2) * 16384 // span) <= 3
    with pytest.raises(ValueError):
        fx.seg_inverse(1)


def test_crc16_check_value_and_stdlib_agreement():
    assert crc16(b"123456789") == 0x29B1
    rnd = random.Random(2)
    for _ in range(200):
        b = bytes(rnd.randrange(256) for _ in range(rnd.randrange(0, 20)))
        assert crc16(b) == binascii.crc_hqx(b, 0xFFFF)


def test_slew_and_ramp():
    assert fx.slew(1000, 0, 50) == 50
    assert fx.slew(-1000, 0, 50) == -50
    assert fx.slew(20, 0, 50) == 20
    assert fx.ramp(0, 95, 10) == 10
    assert fx.ramp(90, 95, 10) == 95
    assert fx.ramp(100, 95, 10) == 95
