"""Safety physics of the HIL rig (issue 20, docs/safety.md): the drive's torque
limit, the torque-limiting slip coupling, the hardwired E-stop interlock and the
load cell's drift fault.

- The drive limit caps the motor torque (ke * current) both ways; without it the
  25 A current limit lets the motor make 14 N*m.
- A junk-torque step far beyond the pipe's rating at 600 rpm twists the rigid
  string off whatever the drive does, and does not with the coupling, which never
  transmits more than its slip torque; slipping only removes energy and the
  backward-Euler bit solve stays stable.
- The firmware trip's survivable ramp (examples/twist_off_margins.py) holds on the
  full plant: half of it survives, twice it twists off.
- The interlock de-energises the drives in the control period the E-stop circuit
  opens, whatever the commands and frames say.

Lockstep and seeded; nothing reads a clock.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path

import pytest

from rigloop_hil import runner, scenario
from rigloop_hil.params import field, lab
from rigloop_hil.plant import Plant
from rigloop_hil.rigio import DE_ENERGISED, Actuators, Interlock, M, _frame
from rigloop_hil.rock import thesis_sample
from rigloop_hil.scenario import ScenarioError
from rigloop_hil.sensors import SensorFault, SensorParams, Sensors

DT = 0.01
HERE = Path(__file__).parent
SHORT = HERE / "scenarios" / "short.toml"
EXAMPLE = HERE.parent / "examples" / "twist_off_margins.py"


def lab_plant(**overrides) -> Plant:
    return Plant(dataclasses.replace(lab(), **overrides), thesis_sample())


def run(pl: Plant, seconds: float, vel: float = 0.001, duty: float = 0.4, td: bool = True, each=None) -> None:
    for _ in range(int(round(seconds / DT))):
        pl.step(DT, vel, True, False, duty, td)
        if each is not None:
            each(pl)


def drilling(**overrides) -> Plant:
    """A lab plant drilling on bottom at duty 0.4 (about 600 rpm), 30+ N WOB."""
    pl = lab_plant(standoff_m=0.001, **overrides)
    for _ in range(int(30.0 / DT)):
        pl.step(DT, 0.001, True, False, 0.4, True)
        if pl.wob > 30.0:
            break
    run(pl, 0.5)
    assert pl.wob > 20.0 and pl.pipe_torque > 0.1 and pl.rpm_td > 450.0
    return pl


def rot_energy(pl: Plant) -> float:
    p = pl.p
    return 0.5 * p.td_inertia * pl.w_td ** 2 + 0.5 * p.bit_inertia * pl.w_bit ** 2 + 0.5 * p.string_kt * pl.twist ** 2


# ------------------------------------------------------------------ drive torque limit
def test_the_lab_defaults_order_trip_drive_limit_coupling_and_rating():
    p = lab()
    assert 3.0 < p.td_torque_limit_nm < p.coupling_slip_nm < p.twist_off_nm
    assert p.td_torque_limit_nm < p.td_imax_a * p.td_ke_v_s          # the torque limit is the binding one
    f = field()
    assert f.td_torque_limit_nm == 0.0 and f.coupling_slip_nm == 0.0
    assert 40e3 < f.td_imax_a * f.td_ke_v_s < f.twist_off_nm          # 1500 A already limits below the rating


@pytest.mark.parametrize("duty", [1.0, -1.0])
def test_the_drive_limit_caps_the_motor_torque_both_ways(duty):
    seen = []
    pl = lab_plant()
    run(pl, 0.3, vel=0.0, duty=duty, each=lambda q: seen.append(abs(q.current) * q.p.td_ke_v_s))
    lim = pl.p.td_torque_limit_nm
    assert max(seen) <= lim * (1 + 1e-12)
    assert seen[0] == pytest.approx(lim)            # at the start it does limit (a full-duty step from rest)
    assert pl.torque_limited_s > 0.0
    free = []
    pl = lab_plant(td_torque_limit_nm=0.0)
    run(pl, 0.3, vel=0.0, duty=duty, each=lambda q: free.append(abs(q.current) * q.p.td_ke_v_s))
    assert free[0] == pytest.approx(pl.p.td_imax_a * pl.p.td_ke_v_s)     # 25 A: 14.3 N*m, 4 x the rating


def test_a_drive_limit_above_the_current_limit_changes_nothing():
    a, b = lab_plant(td_torque_limit_nm=0.0), lab_plant(td_torque_limit_nm=100.0)
    run(a, 0.5, vel=0.0, duty=1.0)
    run(b, 0.5, vel=0.0, duty=1.0)
    assert a.w_td == b.w_td and a.current == b.current


# ------------------------------------------------------------------ slip coupling
def test_without_the_coupling_a_junk_step_at_600_rpm_twists_the_pipe_off():
    pl = drilling(coupling_slip_nm=0.0)
    pl.ext_tob = 10.0
    run(pl, 0.05, td=False)             # even with the drive switched off at once
    assert pl.twisted_off and pl.max_pipe_torque > pl.p.twist_off_nm


def test_with_the_coupling_the_same_step_slips_and_never_exceeds_the_slip_torque():
    pl = drilling()
    slip = pl.p.coupling_slip_nm
    pl.ext_tob = 10.0
    w0 = pl.w_td
    run(pl, 1.5)                        # the drive stays on: nobody acts
    assert pl.coupling_slip_s > 0.0 and pl.coupling_slips > 0 and pl.coupling_energy_j > 0.0
    tail = []
    run(pl, 0.5, each=lambda q: tail.append((q.pipe_torque, q.w_td)))
    assert not pl.twisted_off
    assert pl.max_pipe_torque <= slip * (1 + 1e-9)
    # the drive's limit (0.9 x) is below the slip torque (0.95 x): the stalled drive stops, and the
    # pipe carries the drive's limit on average
    assert pl.w_bit == 0.0 and max(abs(w) for _, w in tail) < 0.05 * w0
    assert sum(t for t, _ in tail) / len(tail) == pytest.approx(pl.p.td_torque_limit_nm, rel=0.03)


def test_the_coupling_does_not_act_in_normal_drilling():
    a, b = drilling(), drilling(coupling_slip_nm=0.0)
    run(a, 2.0)
    run(b, 2.0)
    assert a.coupling_slips == 0
    assert vars(a)["w_td"] == vars(b)["w_td"] and a.hole == b.hole


def test_slipping_only_dissipates_energy():
    pl = drilling()
    pl.ext_tob = 10.0                   # junk, and the drive switched off at once: dynamic braking
    e0, prev, rises = rot_energy(pl), rot_energy(pl), []
    for _ in range(100):
        pl.step(DT, 0.001, True, False, 0.0, False)
        e = rot_energy(pl)
        rises.append(e - prev)
        prev = e
    assert pl.coupling_energy_j > 0.0
    assert max(rises) <= 1e-9 * e0                          # no step gains energy
    assert pl.coupling_energy_j <= e0 - prev + 1e-9          # the coupling's heat came out of the stored energy


@pytest.mark.parametrize("slip,hz", [(0.05, 2000.0), (1.0, 2000.0), (3.42, 1000.0), (3.42, 500.0)])
def test_the_bit_solve_stays_stable_with_a_slipping_coupling(slip, hz):
    pl = drilling()
    pl.p = dataclasses.replace(pl.p, coupling_slip_nm=slip, plant_hz=hz)
    pl.max_pipe_torque = 0.0            # from here on
    w_max = pl.p.td_vmax_v / pl.p.td_ke_v_s
    worst = []
    for k in range(200):
        pl.ext_tob = 10.0 if (k // 20) % 2 else 0.0     # junk on and off: stick, slip, break loose
        pl.step(DT, 0.001, True, False, 0.4, True)
        for n in ("w_td", "w_bit", "twist", "pipe_torque", "tob"):
            assert math.isfinite(getattr(pl, n)), n
        worst.append(abs(pl.w_bit))
    assert max(worst) <= 1.05 * w_max
    assert pl.max_pipe_torque <= slip * (1 + 1e-9) and not pl.twisted_off
    assert pl.coupling_slips > 0


# ------------------------------------------------------------------ the firmware trip's survivable ramp
def _margins():
    spec = importlib.util.spec_from_file_location("twist_off_margins", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _ramp_with_trip(rate: float) -> Plant:
    """Drill, ramp the junk torque at ``rate`` N*m/s; a trip at 3.0 N*m seen on 2 samples
    switches the top drive off one period later (no coupling)."""
    pl = drilling(coupling_slip_nm=0.0)
    t0, above, off_in = pl.t, 0, None
    for _ in range(int(3.0 / DT)):
        if off_in is None:
            above = above + 1 if pl.pipe_torque > 3.0 else 0
            if above >= 2:
                off_in = 1
        elif off_in > 0:
            off_in -= 1
        pl.ext_tob = rate * (pl.t - t0)
        pl.step(DT, 0.001, True, False, 0.4, off_in is None or off_in > 0)
        if pl.twisted_off or (off_in == 0 and pl.w_td <= 0.0):
            break
    assert off_in is not None           # it did trip
    return pl


def test_the_survivable_ramp_of_the_margins_example_holds_on_the_full_plant():
    m = _margins().margins("lab")
    r = m["survivable_ramp_nm_s"]
    assert 1.0 < r < 50.0
    assert not _ramp_with_trip(0.5 * r).twisted_off
    assert _ramp_with_trip(2.0 * r).twisted_off


def test_the_margins_example_gives_the_energy_figures():
    m = _margins().margins("lab")
    assert m["td_ke_drill_j"] == pytest.approx(9.87, abs=0.01)
    assert m["pipe_energy_at_rating_j"] == pytest.approx(0.50, abs=0.01)
    assert m["trip_to_rating_s"] < m["reaction_s"]       # a hard stall outruns the firmware
    f = _margins().margins("field")
    assert f["trip_to_rating_s"] > 10 * f["reaction_s"]  # the soft field string gives it seconds


# ------------------------------------------------------------------ E-stop interlock
def _cmd_frames(enable: int) -> list:
    return [_frame(M.ID_DRAWWORKS_CMD, M.DLC_DRAWWORKS_CMD, (M.VELOCITY_CMD, 2000), (M.DRAWWORKS_ENABLE, enable),
                   (M.BRAKE, 0)),
            _frame(M.ID_TOP_DRIVE_CMD, M.DLC_TOP_DRIVE_CMD, (M.DUTY_CMD, 8192), (M.TOP_DRIVE_ENABLE, enable))]


def test_the_interlock_de_energises_the_drives_whatever_the_frames_say():
    acts, il = Actuators(), Interlock()
    for f in _cmd_frames(1):
        assert acts.apply(*f)
    assert il.drive_inputs(acts, False, 0.0, DT) == (pytest.approx(0.002), True, False, 0.5, True)
    assert il.drive_inputs(acts, True, 1.0, DT) == DE_ENERGISED
    for f in _cmd_frames(1):            # the controller (or anything on the bus) enables again: no effect
        acts.apply(*f)
    assert acts.dw_enable and acts.td_enable               # the command was taken ...
    assert il.drive_inputs(acts, True, 1.01, DT) == DE_ENERGISED    # ... but does not reach the drives
    assert il.drive_inputs(acts, False, 1.02, DT)[4] is True          # circuit closed (reset): commands again
    il.drive_inputs(acts, True, 2.0, DT)
    assert il.summary() == {"opened": 2, "t_first_s": 1.0, "drives_off_t_s": 1.0, "open_s": pytest.approx(0.03)}


def test_the_runs_interlock_acts_in_the_period_the_circuit_opens():
    sc = scenario.load(str(SHORT))
    t_e = 12.0
    sc.events.append(scenario.Event("estop", t_e, 1.0))
    r = runner.Run(sc, runner.Options(progress=False, max_steps=int(14.0 / DT)))
    inputs = []
    step, receive = r.plant.step, r._receive

    def spy(dt, *a):
        inputs.append((round(r.plant.t, 4),) + a)
        step(dt, *a)

    def inject(t, frames):              # a rogue DrawworksCmd/TopDriveCmd with enable = 1 in every period
        receive(t, list(frames) + (_cmd_frames(1) if t >= t_e - 1.0 else []))

    r.plant.step, r._receive = spy, inject
    s = r.run()
    before = [a for a in inputs if a[0] < t_e]
    during = [a for a in inputs if t_e <= a[0] < t_e + 1.0]
    after = [a for a in inputs if a[0] >= t_e + 1.0 + DT]
    assert before[-1][2] and before[-1][5]          # the rogue frames do enable the drives while it is closed
    assert during and all(a[1:] == DE_ENERGISED for a in during)
    assert during[0][0] == t_e                      # the very period it opened
    assert after and after[0][5]                    # closed again: the frames reach the drives
    assert s["estop_interlock"] == {"opened": 1, "t_first_s": t_e, "drives_off_t_s": t_e,
                                    "open_s": pytest.approx(1.0)}
    assert s["coupling_slip_s"] == 0.0 and s["drive_torque_limited_s"] >= 0.0


# ------------------------------------------------------------------ drift fault
class _P:
    tension, x_blk, rev_td, pipe_torque, current = 100.0, 0.1, 0.0, 1.0, 0.0


def _quiet(**kw) -> SensorParams:
    return SensorParams(hook_noise_n=0.0, laser_noise_m=0.0, torque_noise_nm=0.0, current_noise_a=0.0,
                        counts_per_n=1000.0, **kw)


def test_a_drift_fault_grows_at_its_rate_for_its_duration_then_the_reading_is_true():
    s = Sensors(_quiet(), [SensorFault("drift", "hook_load", 1.0, 5.0, 2.0),
                           SensorFault("drift", "torque", 1.0, 5.0, -0.1)], 1, 1.0)

    def at(t):
        r = s.read(_P(), t, DT)
        return r.hook_counts / 1000.0, r.torque_nm

    assert at(0.5) == (pytest.approx(100.0), pytest.approx(1.0))
    assert at(1.0) == (pytest.approx(100.0), pytest.approx(1.0))
    assert at(3.0) == (pytest.approx(104.0), pytest.approx(0.8))        # 2 N/s and -0.1 N*m/s for 2 s
    assert at(5.99) == (pytest.approx(109.98), pytest.approx(0.501))
    assert at(6.0) == (pytest.approx(100.0), pytest.approx(1.0))        # the fault is over


def test_the_scenario_accepts_drift_on_the_load_cell_and_torque_only(tmp_path):
    def load(body):
        f = tmp_path / "s.toml"
        f.write_text(body)
        return scenario.load(str(f))
    sc = load('[[faults]]\nkind = "drift"\nsensor = "hook_load"\nt = 5.0\nduration = 20.0\nmagnitude = 0.5\n')
    assert sc.sensor_faults == [SensorFault("drift", "hook_load", 5.0, 20.0, 0.5, 1.0)]
    with pytest.raises(ScenarioError, match=r"\[\[faults\]\] #1.*block sensor has no 'drift'"):
        load('[[faults]]\nkind = "drift"\nsensor = "block"\nt = 5.0\nmagnitude = 0.5\n')
    with pytest.raises(ScenarioError, match="magnitude"):
        load('[[faults]]\nkind = "drift"\nsensor = "torque"\nt = 5.0\n')
