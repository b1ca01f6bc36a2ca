"""Link faults and transport errors of the HIL (rigloop_hil.links), seeded."""
import pytest

from rigloop_hil import links


def _frames(n):
    return [(0x100, bytes([i & 0xFF] * 8)) for i in range(n)]


def test_can_loss_rate_and_window():
    lf = links.LinkFaults([links.LinkFault("can_loss", 1.0, 1.0, 0.2)], seed=3)
    assert lf.frames(0.5, _frames(100)) == _frames(100)          # before the window
    got = lf.frames(1.5, _frames(5000))
    assert lf.dropped == 5000 - len(got)
    assert 0.17 < lf.dropped / 5000 < 0.23                        # binomial(5000, 0.2): +-5 sigma
    assert lf.frames(2.0, _frames(10)) == _frames(10)             # window is [t, t + duration)


def test_can_delay_releases_frames_later_in_order():
    lf = links.LinkFaults([links.LinkFault("can_delay", 0.0, 0.05, 1.0, delay_s=0.03)], seed=1)
    first = lf.frames(0.0, [(0x101, b"\x01"), (0x102, b"\x02")])
    assert first == [] and lf.delayed == 2
    assert lf.frames(0.02, []) == []
    assert lf.frames(0.03, [(0x103, b"\x03")]) == [(0x101, b"\x01"), (0x102, b"\x02")]  # 0x103 is delayed too
    assert lf.frames(0.1, []) == [(0x103, b"\x03")]


def test_can_corrupt_flips_exactly_one_bit():
    lf = links.LinkFaults([links.LinkFault("can_corrupt", 0.0, 1.0, 1.0)], seed=5)
    sent = _frames(50)
    got = lf.frames(0.0, sent)
    assert len(got) == 50 and lf.corrupted == 50
    for (fid, data), (fid0, data0) in zip(got, sent):
        assert fid == fid0
        assert sum(bin(a ^ b).count("1") for a, b in zip(data, data0)) == 1


def test_serial_noise_flips_bits_at_rate():
    lf = links.LinkFaults([links.LinkFault("serial_noise", 0.0, 1.0, 0.01)], seed=2)
    data = bytes(20000)
    noisy = lf.bytes(0.5, data)
    flipped = sum(1 for b in noisy if b)
    assert flipped == lf.noisy_bytes and 140 < flipped < 260
    assert lf.bytes(2.0, data) == data


def test_same_seed_same_faults():
    a = links.LinkFaults([links.LinkFault("can_loss", 0.0, 9.0, 0.3)], seed=9)
    b = links.LinkFaults([links.LinkFault("can_loss", 0.0, 9.0, 0.3)], seed=9)
    assert a.frames(1.0, _frames(300)) == b.frames(1.0, _frames(300))


def test_unusable_transports_are_clear_errors():
    with pytest.raises(links.LinkError, match="python-can interfaces"):
        links.open_bus("no_such_interface", "x")
    with pytest.raises(links.LinkError, match="pyserial URLs"):
        links.open_serial("nosuchscheme://x")


def test_rig_frames_decode_with_cantools_at_field_scale():
    """The rig I/O's frames carry field-scale values (0.9 MN hook load counts, 1.2 kA
    motor current, 20 kN*m torque) without saturating, checked by cantools."""
    from pathlib import Path

    import cantools

    from rigloop_hil.rigio import RigIO
    from rigloop_hil.sensors import Reading
    db = cantools.database.load_file(str(Path(__file__).resolve().parents[1] / "firmware" / "lib" / "rig.dbc"))
    r = Reading(hook_counts=3_020_000, travel_m=12.3456, pulses=77, period_s=0.5, torque_nm=20_000.0,
                current_a=1234.5, estop=0)
    got = {db.get_message_by_frame_id(fid).name: db.decode_message(fid, data) for fid, data in RigIO().frames(r)}
    assert got["HookLoad"]["HookLoadCounts"] == 3_020_000
    assert got["BlockPosition"]["BlockTravel"] == pytest.approx(12.3456, abs=1e-4)
    assert got["Tacho"]["PulsePeriod"] == pytest.approx(0.5, abs=1e-6)
    assert got["TopDriveFb"]["SurfaceTorque"] == pytest.approx(20_000.0, abs=0.01)
    assert got["TopDriveFb"]["MotorCurrent"] == pytest.approx(1234.5, abs=0.05)


# ---- the table of link kinds (runner.LINKS) ----

def _link(**kw):
    from rigloop_hil import runner, scenario
    sc = scenario.load("default")
    opt = runner.Options(**kw)
    return runner.make_link(sc, opt, runner.firmware_config(sc))


@pytest.mark.parametrize("kw, cls", [
    ({}, "CanInProcess"),
    ({"transport": "serial"}, "SerialInProcess"),
    ({"firmware": "micropython", "serial_url": "loop://"}, "SerialLockstep"),
    ({"firmware": "board", "transport": "serial", "serial_url": "loop://"}, "BoardSerial"),
    ({"firmware": "board", "transport": "can", "channel": "rigloop-test-board"}, "BoardCan"),
])
def test_each_firmware_and_transport_opens_its_link(kw, cls):
    link = _link(**kw)
    try:
        assert type(link).__name__ == cls
        assert link.lockstep == (kw.get("firmware", "cpython") != "board")
    finally:
        link.close()


@pytest.mark.parametrize("kw, msg", [
    ({"firmware": "micropython", "transport": "can"}, "talks over serial: use --transport serial"),
    ({"firmware": "board", "transport": "serial"}, "a board on serial needs --port"),
    ({"firmware": "board", "transport": "can"}, "a board on CAN needs --interface and --channel"),
    ({"firmware": "stm32"}, "unknown firmware 'stm32'; choose cpython, micropython or board"),
])
def test_bad_combinations_keep_their_messages(kw, msg):
    with pytest.raises(ValueError, match=msg):
        _link(**kw)


def test_an_unknown_transport_lists_the_link_kinds():
    with pytest.raises(ValueError) as e:
        _link(transport="usb")
    text = str(e.value)
    assert "no link for firmware 'cpython' over transport 'usb'" in text
    for kind in ("cpython/can", "cpython/serial", "micropython/serial", "board/serial", "board/can"):
        assert kind in text
