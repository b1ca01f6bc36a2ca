"""The authenticated rig bus: the firmware's HMAC-SHA-256 and secured-frame layout
against Python's hmac and the golden vectors, on CPython and MicroPython; the
controller's verification (replay window, forgeries, hygiene, no key); the attacks
of the authenticated-bus issue at the protocol level."""
from __future__ import annotations

import hashlib
import hmac
import json
import random
from pathlib import Path

import pytest

from helpers import DB, RigHarness
from rigloop.codecs import secoc as S
from rigloop.firmware_tools import mp
from rigloop.firmware_tools.paths import firmware_module as module

VECTORS = json.loads((Path(__file__).parent / "vectors" / "secoc.json").read_text())["cases"]
H = module("hmac_sha256")
F = module("secoc")
C = module("rc_codes")
M = module("rig_msgs")


# ------------------------------------------------------------------ the MAC itself
@pytest.mark.parametrize("pure", [True, False])
def test_the_small_int_hmac_equals_pythons_hmac(pure):
    r = random.Random(7)
    for i in range(200):
        key = bytes(r.randrange(256) for _ in range(r.choice([1, 16, 32, 63, 64, 65, 100])))
        msg = bytes(r.randrange(256) for _ in range(r.randrange(0, H.MAX_MSG + 1)))
        h = H.HmacSha256(key, pure=pure)
        out = bytearray(32)
        h.mac_into(msg, len(msg), out, 0, 32)
        assert bytes(out) == hmac.new(key, msg, hashlib.sha256).digest(), (i, key.hex(), msg.hex())


def test_the_hmac_refuses_an_empty_key_and_an_over_long_message():
    with pytest.raises(ValueError, match="rigloop flash"):
        H.HmacSha256(b"")
    with pytest.raises(ValueError, match="too long"):
        H.HmacSha256(b"k", pure=True).mac_into(bytes(56), 56, bytearray(32), 0, 32)


def test_the_constant_time_compare_looks_at_every_byte():
    a = bytearray(b"\x01\x02\x03\x04\x05")
    for i in range(5):
        b = bytearray(a)
        b[i] ^= 0x80
        assert not H.eq_const(a, 0, b, 0, 5)
    assert H.eq_const(a, 0, bytearray(b"xx") + a, 2, 5)


# ---------------------------------------------------------------- golden vectors
def _fw_auth(case, pure=True):
    """The firmware's auth frame for a vector (its mac_input/put_fresh and pure MAC)."""
    mac = H.HmacSha256(bytes.fromhex(case["key"]), pure=pure)
    m = bytearray(64)
    n = 0
    for fid, data in case["frames"]:
        d = bytes.fromhex(data)
        n = F.mac_input(m, n, fid, d, len(d))
    c = case["counter"]
    n = F.put_fresh(m, n, case["epoch"], c >> 16, c & 0xFFFF)
    out = bytearray(8)
    first = case["frames"][0][0]
    out[0] = 0 if case["auth_id"] == S.CTRL_AUTH and first == 0x200 else first & 0xFF
    out[1], out[2] = c & 0xFF, (c >> 8) & 0xFF
    mac.mac_into(m, n, out, 3, F.MAC_BYTES)
    return bytes(out).hex()


def test_the_host_reproduces_every_golden_frame():
    for case in VECTORS:
        parts = [(fid, bytes.fromhex(d)) for fid, d in case["frames"]]
        link = 0 if parts[0][0] == 0x200 else parts[0][0] & 0xFF
        got = S.auth_frame(bytes.fromhex(case["key"]), link, parts, case["epoch"], case["counter"])
        assert got.hex() == case["auth"]


def test_the_firmware_reproduces_every_golden_frame_on_cpython():
    for case in VECTORS:
        assert _fw_auth(case, pure=True) == case["auth"]
        assert _fw_auth(case, pure=False) == case["auth"]


def test_the_controller_accepts_each_golden_frame_and_signs_its_own():
    for case in VECTORS:
        bus = F.SecBus()
        bus.set_key(bytes.fromhex(case["key"]))
        bus.set_epoch(case["epoch"])
        c = case["counter"]
        auth = bytearray.fromhex(case["auth"])
        if case["auth_id"] in (S.CTRL_AUTH, S.CTRL_STATUS_AUTH):
            bus.tx_hi, bus.tx_lo = (c - 1) >> 16, (c - 1) & 0xFFFF
            out = bytearray(8)
            (f1, d1), *rest = [(fid, bytes.fromhex(d)) for fid, d in case["frames"]]
            f2, d2 = rest[0] if rest else (-1, b"")
            bus.sign(auth[0], f1, d1, len(d1), f2, d2, len(d2), out)
            assert out == auth
            continue
        s = F.STREAM_OF_AUTH[case["auth_id"]]
        bus.last_hi[s], bus.last_lo[s] = (c - 1) >> 16, (c - 1) & 0xFFFF
        fid, data = case["frames"][0]
        d = bytearray.fromhex(data)
        assert bus.receive(fid, d, len(d), 0) == 1                 # held
        assert bus.receive(case["auth_id"], auth, 8, 0) == 2        # verified
        assert bus.out_id == fid and bytes(bus.out_buf[:bus.out_dlc]) == bytes(d)


@pytest.mark.slow
def test_micropython_computes_the_same_golden_frames():
    script = "import json, binascii, secoc, hmac_sha256 as H\ncases = json.loads(%r)\n" % json.dumps(VECTORS) + r"""
for c in cases:
    mac = H.HmacSha256(binascii.unhexlify(c["key"]))
    m = bytearray(64)
    n = 0
    for fid, data in c["frames"]:
        d = binascii.unhexlify(data)
        n = secoc.mac_input(m, n, fid, d, len(d))
    k = c["counter"]
    n = secoc.put_fresh(m, n, c["epoch"], k >> 16, k & 0xFFFF)
    out = bytearray(8)
    f = c["frames"][0][0]
    out[0] = 0 if f == 0x200 else f & 0xFF
    out[1] = k & 0xFF
    out[2] = (k >> 8) & 0xFF
    mac.mac_into(m, n, out, 3, 5)
    print(binascii.hexlify(out).decode())
"""
    r = mp.run_micropython("rig_controller", script)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [c["auth"] for c in VECTORS]


@pytest.mark.slow
def test_verifying_a_frame_allocates_nothing_on_micropython():
    script = r"""
import gc, micropython, rig_msgs as M, secoc
from rc_app import RigController
from rc_protocol import RigProtocol
from rc_conformance import KEY, vector_config
p = RigProtocol(RigController(vector_config()))
p.sec.set_key(KEY, 1)
p.sec.set_epoch(1)
snd = secoc.Sender(KEY, M.ID_RIG_IOAUTH, 1)
b = bytearray(2)
a = [bytearray(8) for _ in range(5)]
for i in range(5):
    b[1] = i + 1
    snd.sign(M.ID_RIG_IO, b, 2, a[i])
on = p.on_frame
gc.collect()
micropython.heap_lock()
try:
    i = 0
    while i < 5:
        b[1] = i + 1
        on(M.ID_RIG_IO, b, 2)
        on(M.ID_RIG_IOAUTH, a[i], 8)
        i += 1
    ok = "ok"
except MemoryError:
    ok = "alloc"
micropython.heap_unlock()
print(ok, p.sec.accepted)
"""
    r = mp.run_micropython("rig_controller", script)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["ok", "5"]


# ----------------------------------------------------------- the receive window
def _bus():
    bus = F.SecBus()
    bus.set_key(S.TEST_KEY)
    bus.set_epoch(1)
    return bus


def _send(bus, fid, data, counter, key=S.TEST_KEY, epoch=1, auth_id=None):
    a = auth_id or S.SECURED[fid]
    d = bytearray(data)
    bus.receive(fid, d, len(d), 0)
    auth = bytearray(S.auth_frame(key, fid & 0xFF, [(fid, bytes(data))], epoch, counter))
    return bus.receive(a, auth, 8, 0)


def test_a_replay_is_refused_and_counted():
    bus = _bus()
    assert _send(bus, 0x305, b"\x01", 1) == 2
    assert _send(bus, 0x305, b"\x01", 1) == 1
    assert bus.rej[F.R_REPLAY] == 1 and bus.accepted == 1


def test_reordered_frames_within_the_window_are_accepted_once():
    bus = _bus()
    assert _send(bus, 0x305, b"\x01", 20) == 2
    assert _send(bus, 0x303, b"\x01\x02", 18) == 2         # arbitration reordered two queued frames
    assert _send(bus, 0x303, b"\x01\x02", 18) == 1         # ... but not twice
    assert _send(bus, 0x305, b"\x02", 20 - F.WINDOW) == 1   # beyond the window: read as 2**16 ahead,
    assert bus.rej[F.R_REPLAY] == 1 and bus.rej[F.R_BAD_MAC] == 1   # where its MAC fails
    assert bus.accepted == 2


def test_the_counter_crosses_16_bits_on_the_wire():
    bus = _bus()
    # steps below 2**16 - WINDOW on the wire are rebuilt exactly across the 16-bit wrap
    for c in (0x7000, 0xE000, 0xFFFE, 0xFFFF, 0x10000, 0x10001, 0x18000, 0x20000, 0x28000, 0x2FFFF):
        assert _send(bus, 0x305, bytes([c & 0xFF]), c) == 2, hex(c)
        bus.end_step()
    assert (bus.last_hi[1], bus.last_lo[1]) == (2, 0xFFFF)


def test_a_held_back_frame_is_refused_later_and_a_burst_of_auths_is_budgeted():
    bus = _bus()
    assert _send(bus, 0x305, b"\x01", 10) == 2
    bus.end_step()
    bus.end_step()
    # counter 9 was suppressed (never accepted) and replayed two steps later: the
    # window below the last is open only right after it advanced
    assert _send(bus, 0x303, b"\x01\x09", 9) == 1 and bus.rej[F.R_REPLAY] == 1
    # a forged auth costs one MAC check, then the held frame is gone
    d = bytearray(b"\x05")
    bus.receive(0x305, d, 1, 0)
    junk = bytearray(b"\x05\x0b\x00") + bytearray(5)
    assert bus.receive(S.HMI_AUTH, junk, 8, 0) == 1 and bus.rej[F.R_BAD_MAC] == 1
    assert bus.receive(S.HMI_AUTH, junk, 8, 0) == 1 and bus.rej[F.R_UNAUTH] == 1
    # at most MAC_BUDGET checks per step
    for c in range(11, 11 + F.MAC_BUDGET + 3):
        _send(bus, 0x305, bytes([c]), c, key=b"z" * 32)
    assert bus.macs == F.MAC_BUDGET and bus.rej[F.R_BAD_MAC] == F.MAC_BUDGET


def test_a_forged_or_altered_frame_is_refused():
    bus = _bus()
    assert _send(bus, 0x303, b"\x06\x01", 1, key=b"x" * 32) == 1        # another key
    assert _send(bus, 0x303, b"\x06\x01", 2, epoch=2) == 1              # another epoch (before a reboot)
    d = bytearray(b"\x06\x01")
    bus.receive(0x303, d, 2, 0)
    auth = bytearray(S.auth_frame(S.TEST_KEY, 0x03, [(0x303, b"\x07\x01")], 1, 3))   # MAC of other data
    assert bus.receive(S.HMI_AUTH, auth, 8, 0) == 1
    assert bus.rej[F.R_BAD_MAC] == 3 and bus.accepted == 0
    # the window did not move: the genuine counter 1 still works after the forgeries
    assert _send(bus, 0x303, b"\x06\x01", 1) == 2


def test_frames_without_auth_expire_and_stray_auths_are_counted():
    bus = _bus()
    d = bytearray(b"\x01")
    bus.receive(0x305, d, 1, 0)
    bus.end_step()
    bus.end_step()
    assert bus.rej[F.R_UNAUTH] == 1
    auth = bytearray(S.auth_frame(S.TEST_KEY, 0x05, [(0x305, b"\x01")], 1, 1))
    assert bus.receive(S.HMI_AUTH, auth, 8, 0) == 1 and bus.rej[F.R_UNAUTH] == 2


def test_hygiene_flags_and_no_key():
    bus = _bus()
    for flag in (F.F_EXTENDED, F.F_REMOTE, F.F_DLC_MISMATCH, F.F_FD_OR_ERROR):
        assert bus.receive(0x303, bytearray(2), 2, flag) == 1
    assert bus.rej[F.R_HYGIENE] == 4
    bare = F.SecBus()
    assert bare.receive(0x303, bytearray(2), 2, 0) == 1 and bare.rej[F.R_NO_KEY] == 1
    assert bare.receive(0x100, bytearray(8), 8, 0) == 0        # sensors are not secured: dispatched


# ---------------------------------------------------- the attacks, in the protocol
def _rig():
    from rc_defaults import BUILTIN
    return RigHarness(dict(BUILTIN))


def _armed(rig):
    rig.step(5)
    assert rig.command("ARM")["AckResult"] == C.ACK_OK
    return rig


def test_an_unkeyed_controller_refuses_everything_and_says_why():
    from rc_defaults import BUILTIN
    rig = RigHarness(dict(BUILTIN))
    rig.proto.sec = F.SecBus()                     # as booted without a key file
    rig.step(3)
    assert rig.command("ARM") == {}                 # refused before it reaches the controller
    assert rig.ctrl.state == C.IDLE
    assert rig.ctrl.fault_mask & (1 << (C.F_NO_KEY - 1))
    assert rig.out["SecStatus"]["SecKeyed"] == 0 and rig.proto.sec.rej[F.R_NO_KEY] > 0
    assert rig.ctrl.command(C.CMD_ARM) == C.ACK_NO_KEY


def test_a_spoofed_estop_release_does_not_mask_a_pressed_estop():
    rig = _armed(_rig())
    rig.estop = 1
    for _ in range(5):
        rig.step()
        rig.sign = False                            # the attacker's RigIO(EStop=0) after the real one
        rig.send("RigIO", EStop=0, RigIOSeq=(rig.k + 100) & 0xFF)
        rig.sign = True
    assert rig.ctrl.state == C.ESTOP
    assert rig.proto.sec.rej[F.R_UNAUTH] >= 4


def test_spoofed_reset_arm_start_do_nothing():
    rig = _armed(_rig())
    rig.estop = 1
    rig.step(5)
    rig.estop = 0
    rig.step(100)                                   # released for 1 s, not reset
    rig.sign = False
    for name in ("RESET", "ARM", "START_AUTO"):
        assert rig.command(name) == {}
    rig.sign = True
    assert rig.ctrl.state == C.ESTOP


def test_a_replayed_heartbeat_does_not_feed_the_watchdog():
    rig = _armed(_rig())
    rig.step(10)
    hb = DB.get_message_by_name("Heartbeat").encode({"HeartbeatCounter": 77})
    auth = rig.signers[S.HMI_AUTH].sign(0x305, hb)
    rig.silent = True
    for _ in range(120):                            # the console is dead; one captured heartbeat replays
        rig.proto.on_frame(0x305, bytearray(hb), 1)
        rig.proto.on_frame(S.HMI_AUTH, bytearray(auth), 8)
        rig.step()
    assert rig.ctrl.fault_mask & (1 << (C.F_WATCHDOG - 1))
    assert rig.proto.sec.rej[F.R_REPLAY] >= 100


def test_an_extended_or_remote_0x303_is_not_the_command():
    rig = _armed(_rig())
    abort = DB.get_message_by_name("Command").encode({"Cmd": "ABORT", "CmdSeq": 9})
    rig.proto.on_frame(0x303, bytearray(abort), 2, F.F_EXTENDED)
    rig.proto.on_frame(0x303, bytearray(0), 0, F.F_REMOTE)
    rig.proto.on_frame(0x303, bytearray(abort), 2, F.F_DLC_MISMATCH)
    rig.step()
    assert rig.ctrl.state == C.ARMED and rig.proto.sec.rej[F.R_HYGIENE] == 3


def test_a_repeated_cmdseq_is_acknowledged_duplicate_and_not_applied():
    rig = _armed(_rig())
    rig.send("Command", Cmd="DISARM", CmdSeq=rig.cmd_seq)     # a fresh MAC, the same CmdSeq
    assert rig._collect_acks()["AckResult"] == C.ACK_DUPLICATE
    assert rig.ctrl.state == C.ARMED


def test_a_heartbeat_must_count_to_feed_the_watchdog():
    rig = _armed(_rig())
    rig.silent = True
    for _ in range(80):
        rig.send("Heartbeat", HeartbeatCounter=5)   # signed, fresh MAC, but the counter stands still
        rig.step()
    assert rig.ctrl.fault_mask & (1 << (C.F_WATCHDOG - 1))


def test_a_second_node_on_a_sensor_id_is_a_bus_conflict():
    rig = _armed(_rig())
    for _ in range(6):
        rig.step()
        # a spoofed HookLoad with the real frame's counter but another value
        rig.send("HookLoad", HookLoadCounts=12345, HookLoadAdcStatus=0, HookLoadSeq=(rig.k - 1) & 0xFF)
    assert rig.ctrl.fault_mask & (1 << (C.F_BUS_CONFLICT - 1)) and rig.ctrl.state == C.FAULT
    assert rig.proto.conflicts >= 3


def test_a_replayed_sensor_frame_is_stale():
    rig = _armed(_rig())
    rig.step()
    before = rig.ctrl.hook_counts
    rig.send("HookLoad", HookLoadCounts=before + 999, HookLoadAdcStatus=0, HookLoadSeq=(rig.k - 10) & 0xFF)
    # ignored; a frame behind the last one while the sensor is alive counts as a conflict
    assert rig.ctrl.hook_counts == before and rig.proto.conflicts == 1
    assert not rig.ctrl.fault_mask & (1 << (C.F_BUS_CONFLICT - 1))      # one is not a fault
    rig.send("HookLoad", HookLoadCounts=before, HookLoadAdcStatus=0, HookLoadSeq=(rig.k - 1) & 0xFF)
    assert rig.proto.stale_sensor == 1                                      # a repeat is just stale


def test_a_spoofer_running_ahead_of_a_live_sensor_is_a_bus_conflict():
    # the reviewer's attack: the spoofed frame 2 ahead makes every real frame look old
    rig = _armed(_rig())
    for _ in range(20):
        rig.step()
        rig.send("HookLoad", HookLoadCounts=3150000, HookLoadAdcStatus=0, HookLoadSeq=(rig.k + 1) & 0xFF)
    assert rig.ctrl.fault_mask & (1 << (C.F_BUS_CONFLICT - 1)) and rig.ctrl.state == C.FAULT


# ------------------------------------------------------------- the host's nodes
def _ctrl_frames(rig):
    """The controller's frames of one collect() as (id, bytes)."""
    p = rig.proto
    n = p.collect()
    return [(p.q_id[i], bytes(p.q_buf[i][:p.q_dlc[i]])) for i in range(n)]


def test_the_nodes_learn_the_epoch_and_a_restarted_console_resumes_from_secfresh():
    from rigloop_hil.secnodes import SecureNodes
    rig = _rig()
    rig.proto.sec.set_epoch(7)
    nodes = SecureNodes()
    nodes.incoming(_ctrl_frames(rig))              # the first collect carries SecStatus
    assert nodes.epoch == 7 and all(s.epoch == 7 for s in nodes.signers.values())
    for _ in range(40):                            # the console talks: the controller accepts
        for fid, d in nodes.outgoing([(0x305, bytes([rig.k & 0xFF]))]):
            rig.proto.on_frame(fid, bytearray(d), len(d))
        rig.step()
    assert rig.proto.sec.last_lo[F.S_HMI] >= 40
    # a new console process: counter 0 again, until SecFresh of its stream arrives
    fresh = SecureNodes()
    rig.proto.sec_ph = 99                          # the next collect sends SecStatus (1 Hz): the epoch
    fresh.incoming(_ctrl_frames(rig))
    assert fresh.epoch == 7 and fresh.signers[S.HMI_AUTH].counter == 0
    rig.proto.sec_ph = 149                         # ... and then SecFresh of stream 1 (HMI)
    got = fresh.incoming(_ctrl_frames(rig))
    assert any(fid == S.SEC_FRESH for fid, _ in got)
    assert fresh.signers[S.HMI_AUTH].counter > rig.proto.sec.last_lo[F.S_HMI] - 1
    before = rig.proto.sec.accepted
    for fid, d in fresh.outgoing([(0x305, b"\x99")]):
        rig.proto.on_frame(fid, bytearray(d), len(d))
    assert rig.proto.sec.accepted == before + 1     # resumed above the last accepted counter


def test_the_drives_take_only_verified_commands_and_follow_only_a_newer_epoch():
    from rigloop_hil.secnodes import SecureNodes
    rig = _rig()
    rig.proto.sec.set_epoch(3)
    nodes = SecureNodes()
    first = _ctrl_frames(rig)
    nodes.incoming(first)
    assert nodes.epoch == 3
    rig.step()
    frames = _ctrl_frames(rig)
    assert [f for f, _ in nodes.incoming(frames) if f in S.DRIVE_IDS] == [0x200, 0x201]
    # the same frames again (a replay), and a forged lowering command: nothing reaches the drives
    assert [f for f, _ in nodes.incoming(frames) if f in S.DRIVE_IDS] == []
    forged = [(0x200, bytes([0x20, 0x4E, 0x00, 0x01])) if f == 0x200 else (f, d) for f, d in _ctrl_frames(rig)]
    assert [f for f, _ in nodes.incoming(forged) if f in S.DRIVE_IDS] == []
    assert nodes.ctrl.rejected["replay"] >= 1 and nodes.ctrl.rejected["bad_mac"] >= 1
    # an old SecStatus (epoch 3, a replay) after the controller moved to epoch 4 is ignored
    rig.proto.sec.set_epoch(4)
    rig.proto.sec_sent = False
    nodes.incoming(_ctrl_frames(rig))
    assert nodes.epoch == 4
    nodes.incoming([f for f in first if f[0] in (S.SEC_STATUS, S.CTRL_STATUS_AUTH)])
    assert nodes.epoch == 4
    assert not S.newer(3, 4) and S.newer(5, 4) and S.newer(1, 65535)
