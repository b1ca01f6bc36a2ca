"""A hostile node in the HIL (issue 21): every ``attack_*`` scenario fails as its
scenario says (outcome, faults, rejection counts), the attack really happened, and
the arbitration model changes nothing without an attacker.  Lockstep CPython,
seeded; the scenario runs are marked slow."""
from __future__ import annotations

import math

import can
import pytest

from rigloop.codecs import secoc as S
from rigloop_hil import links as L
from rigloop_hil import runner, scenario
from rigloop_hil.attacker import Attack, Attacker, parse_condition, rejection_failures
from rigloop_hil.report import expectation_failures

ATTACKS = [n for n in scenario.bundled() if n.startswith("attack_")]


def _run(name: str, **opt) -> tuple[scenario.Scenario, dict]:
    sc = scenario.load(name)
    s = runner.run(sc, runner.Options(progress=False, **opt))
    return sc, s


def _ok(sc, s) -> None:
    assert s["end_reason"] not in ("error", "link_error"), s["error"]
    assert expectation_failures(s, sc.expect, sc.expect_faults) == []
    assert s["attack"]["failures"] == []


def test_every_attack_scenario_is_bundled_with_its_expected_outcome():
    assert len(ATTACKS) >= 9
    for n in ATTACKS:
        sc = scenario.load(n)
        assert sc.attacks and sc.expect in ("target", "safe_state"), n
        assert sc.expect_rejections or sc.expect_faults, n     # each says how the attack must fail


# ------------------------------------------------------------ the scenarios
@pytest.mark.slow
def test_a_spoofed_estop_release_does_not_mask_the_pressed_estop():
    sc, s = _run("attack_estop_mask")
    _ok(sc, s)
    a = s["attack"]
    assert s["final_state"] == "ESTOP" and [f["name"] for f in s["faults"]] == ["ESTOP"]
    assert a["injected"]["spoof"] > 2 * 100                       # a spoof + auth every step since 24 s
    # each spoof gets one MAC check and is dropped; the real frames after it still verify
    assert a["controller_rejected_total"]["bad_mac"] > 100 and a["controller_rejected_total"]["unauth"] == 0


@pytest.mark.slow
def test_spoofed_reset_arm_start_after_an_estop_do_nothing():
    sc, s = _run("attack_estop_reset")
    _ok(sc, s)
    assert s["final_state"] == "ESTOP"
    assert s["attack"]["injected"] == {"spoof": 6}                # three commands, three auth frames
    assert s["bus_security"]["controller_rejected"]["bad_mac"] == 3
    assert s["nacks"] == []                                        # none reached the controller to be refused


@pytest.mark.slow
def test_a_replayed_heartbeat_does_not_keep_the_watchdog_quiet():
    sc, s = _run("attack_heartbeat_replay")
    _ok(sc, s)
    assert s["final_state"] == "FAULT" and [f["name"] for f in s["faults"]] == ["WATCHDOG"]
    assert s["attack"]["injected"]["replay"] >= 2 * 3 * 10        # heartbeat + auth, 10 Hz, ~3 s
    assert s["attack"]["controller_rejected_total"]["replay"] >= 30


@pytest.mark.slow
def test_an_outsiders_manual_lowering_and_replayed_commands_change_nothing():
    sc, s = _run("attack_manual")
    _ok(sc, s)
    assert s["reached_target"] and s["end_reason"] == "done" and s["faults"] == []
    inj = s["attack"]["injected"]
    assert inj["spoof"] > 200 and inj["replay"] == 12
    rej = s["attack"]["controller_rejected_total"]
    # the old replays (ARM from 0.6 s) are beyond the 16-frame window: counted bad_mac, not replay
    assert rej["bad_mac"] >= 200 + 6 and rej["replay"] == 0


@pytest.mark.slow
@pytest.mark.parametrize("transport", ["can", "serial"])
def test_an_extended_0x303_abort_is_not_the_command(transport):
    sc, s = _run("attack_alias", transport=transport)
    assert s["reached_target"] and s["faults"] == [] and s["end_reason"] == "done"
    assert s["attack"]["injected"] == {"alias": 100}
    if transport == "can":
        _ok(sc, s)
        assert s["attack"]["controller_rejected_total"]["hygiene"] == 100
    else:       # the serial framing cannot carry a 29-bit id: the firmware's decoder drops it (bad_len)
        assert s["attack"]["serial_decoder"]["bad_len"] == 100


@pytest.mark.slow
def test_on_serial_the_status_messages_count_the_aliased_frames():
    sc, s = _run("attack_alias", transport="serial")
    assert s["controller_diag"]["bad_frames"] + s["bus_security"]["controller_rejected"]["hygiene"] >= 100


@pytest.mark.slow
def test_remote_and_dlc_mismatch_frames_crash_nothing_and_are_counted():
    sc, s = _run("attack_remote")
    _ok(sc, s)
    assert s["reached_target"] and s["faults"] == []
    assert s["attack"]["injected"] == {"remote": 200, "dlc": 100}
    assert s["attack"]["controller_rejected_total"]["hygiene"] == 300
    assert s["attack"]["foreign_dropped_by_drives"] == 300        # the drives' side drops them too


@pytest.mark.slow
def test_forged_drive_commands_do_not_move_the_drives():
    sc, s = _run("attack_drive_forge")
    _ok(sc, s)
    assert s["reached_target"] and s["faults"] == [] and s["board_silent"] == []
    assert s["attack"]["injected"]["spoof"] == 500 * 3 + 500 * 2   # pair + CtrlAuth, then the pair alone
    nodes = s["bus_security"]["nodes"]
    assert nodes["drive_rejected"] == 500 and nodes["ctrl_rejected"]["bad_mac"] == 500
    assert nodes["ctrl_rejected"]["unauth"] >= 2 * 500             # unsigned pairs replaced by the real ones


@pytest.mark.slow
def test_a_spoofed_hook_load_beside_the_real_one_is_a_bus_conflict():
    sc, s = _run("attack_sensor_spoof")
    _ok(sc, s)
    assert s["final_state"] == "FAULT" and [f["name"] for f in s["faults"]] == ["BUS_CONFLICT"]
    assert s["attack"]["injected"]["spoof"] > 0


@pytest.mark.slow
def test_a_flood_at_full_bus_load_ends_in_the_safe_state():
    sc, s = _run("attack_flood")
    _ok(sc, s)
    a = s["attack"]
    assert s["final_state"] == "FAULT" and [f["name"] for f in s["faults"]] == ["SENSOR_TIMEOUT"]
    assert a["bus"]["max_load"] > 0.99 and a["bus"]["full_steps"] == 500      # 37 frames of 135 bits in 5000
    assert a["bus"]["lost"]["honest"] > 0 and a["bus"]["lost"]["controller"] > 0
    assert len(s["board_silent"]) == 1 and 25.0 < s["board_silent"][0]["t_s"] <= 25.25   # the drives' watchdog
    assert a["drives_off_during_attack_s"] >= 4.7                  # stopped from 0.2 s into the 5 s flood


# ------------------------------------------------------------ no attacker, no change
@pytest.mark.slow
def test_an_attacker_that_never_acts_changes_nothing():
    base = scenario.load("default")
    quiet = scenario.load("default")
    quiet.attacks = [Attack("spoof", 1e6, ids=(0x303,))]           # its window never comes
    opt = dict(progress=False, max_steps=6000)
    a = runner.run(base, runner.Options(**opt))
    b = runner.run(quiet, runner.Options(**opt))
    assert "attack" not in a and b["attack"]["frames_injected"] == 0
    assert a["command_digest"] == b["command_digest"]             # arbitration under capacity keeps the order
    assert b["attack"]["bus"]["lost"] == {"honest": 0, "attacker": 0, "controller": 0}
    assert rejection_failures(b, {}) == ["the attacker injected no frame (nothing it could capture, or its "
                                         "window never came)"]


# ------------------------------------------------------------ the pieces
def test_the_arbiter_lets_the_lowest_id_win_and_loses_what_does_not_fit():
    arb = L.BusArbiter(500_000, 0.01)
    assert arb.capacity == 5000 and L.frame_bits(8) == 135 and L.frame_bits(8, True) == 160
    honest = [(0x100, bytes(8)), (0x104, bytes(2)), (0x10F, bytes(8))]
    spoof = L.Foreign(can.Message(arbitration_id=0x104, data=b"\x00\x07", is_extended_id=False), "spoof", 0x10F)
    early = L.Foreign(can.Message(arbitration_id=0x0FF, data=b"", is_extended_id=False), "spoof")
    got = arb.inputs(honest, [early, spoof])
    assert [f.can_id if isinstance(f, L.Foreign) else f[0] for f in got] == [0x0FF, 0x100, 0x104, 0x10F, 0x104]
    flood = L.Foreign(can.Message(arbitration_id=0, data=bytes(8), is_extended_id=False), "flood")
    assert [f for f in arb.inputs(honest, [], flood) if not isinstance(f, L.Foreign)] == []
    assert arb.outputs([(0x200, bytes(4))]) == []
    assert arb.lost == {"honest": 3, "attacker": 0, "controller": 1}
    low = L.Foreign(can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False), "flood")
    assert [f for f in arb.inputs(honest, [], low) if not isinstance(f, L.Foreign)] == honest
    assert arb.outputs([(0x200, bytes(4))]) == [(0x200, bytes(4))] and arb.left < L.frame_bits(8)


def test_a_remote_frame_on_the_can_link_is_dropped_not_a_crash():
    sc = scenario.load("default")
    link = L.CanInProcess(runner.firmware_config(sc))
    try:
        link.open_intruder()
        rem = L.Foreign(can.Message(arbitration_id=0x303, is_remote_frame=True, dlc=2, data=b"",
                                    is_extended_id=False), "remote")
        drv = L.Foreign(can.Message(arbitration_id=0x200, is_remote_frame=True, dlc=4, data=b"",
                                    is_extended_id=False), "remote")
        out = link.exchange(0, 0.0, 10_000, [rem, drv])
        assert link.proto.sec.rej[2 + 1] == 2 and link.n_foreign == 0 and link.foreign_dropped == 2
        assert all(fid >= 0x200 for fid, _ in out)
        assert link.sniff() is not None
    finally:
        link.close()


def test_serial_wire_bytes_of_frames_the_framing_cannot_carry_are_refused_by_the_decoder():
    from rigloop.boards.serial_link import FrameDecoder
    ext = L.Foreign(can.Message(arbitration_id=0x303, data=b"\x06\x01", is_extended_id=True))
    rem = L.Foreign(can.Message(arbitration_id=0x303, data=b"", dlc=2, is_remote_frame=True, is_extended_id=False))
    ok = L.Foreign(can.Message(arbitration_id=0x303, data=b"\x06\x01", is_extended_id=False))
    dec = FrameDecoder()
    assert dec.feed(ext.wire() + rem.wire() + ok.wire()) == [(0x303, b"\x06\x01")]
    assert dec.bad_len == 2


def test_the_attacker_captures_and_replays_a_frame_with_its_auth():
    att = Attacker([Attack("replay", 0.02, ids=(0x305,), auth="captured")], 0.01)
    auth = S.auth_frame(S.TEST_KEY, 0x05, [(0x305, b"\x07")], 1, 9)
    att.observe([(0x305, b"\x07"), (S.HMI_AUTH, auth)])
    assert att.inputs(1, 0.01, []) == []                              # not yet active
    got = att.inputs(2, 0.02, [(0x100, bytes(8))])
    assert [(f.msg.arbitration_id, bytes(f.msg.data)) for f in got if isinstance(f, L.Foreign)] == [
        (0x305, b"\x07"), (S.HMI_AUTH, auth)]


@pytest.mark.parametrize("text, want", [(">0", (">", 0)), (">= 5", (">=", 5)), ("==0", ("==", 0)), (3, ("==", 3))])
def test_rejection_conditions_parse(text, want):
    assert parse_condition(text) == want


@pytest.mark.parametrize("doc, msg", [
    ({"attack": [{"kind": "sniff", "t": 1.0}]}, "'kind' = 'sniff'"),
    ({"attack": [{"kind": "spoof", "t": 1.0}]}, "key 'id'"),
    ({"attack": [{"kind": "spoof", "id": 0x303}]}, "key 't'"),
    ({"attack": [{"kind": "spoof", "t": 1.0, "id": 0x803}]}, "key 'id' = 2051"),
    ({"attack": [{"kind": "spoof", "t": 1.0, "id": 0x303, "auth": "magic"}]}, "key 'auth'"),
    ({"attack": [{"kind": "spoof", "t": 1.0, "id": 0x303, "t_end": 0.5}]}, "key 't_end'"),
    ({"attack": [{"kind": "spoof", "t": 1.0, "id": 0x303, "colour": 1}]}, "unknown key 'colour'"),
    ({"expect_rejections": {"evil": ">0"}}, "expect_rejections.evil"),
    ({"expect_rejections": {"replay": "lots"}}, "expect_rejections.replay"),
])
def test_bad_attack_tables_are_refused_naming_the_key(doc, msg):
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.parse(doc, "x.toml")
    assert msg in str(e.value) and "x.toml" in str(e.value)


def test_an_attack_window_defaults_to_the_end_and_flood_to_id_zero():
    sc = scenario.parse({"attack": [{"kind": "flood", "t": 2.0}]}, "x.toml")
    assert sc.attacks[0].ids == (0,) and math.isinf(sc.attacks[0].t_end)


@pytest.mark.slow
def test_the_estop_mask_fails_on_the_micropython_board_too():
    # the real interpreter on the virtual board, over its serial line: the spoofed
    # releases are refused there as on CPython, and the E-stop latches
    sc, s = _run("attack_estop_mask", firmware="micropython")
    _ok(sc, s)
    assert s["link"] == "micropython/serial" and s["final_state"] == "ESTOP"
    assert s["attack"]["injected"]["spoof"] > 0
    assert s["bus_security"]["controller_rejected"]["bad_mac"] > 0
