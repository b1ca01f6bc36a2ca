"""Physics and input checks of the HIL rig emulator (``rigloop_hil``), without the
firmware or the transports:

- ``bitrock``: the Detournay-type law term by term against its docstring (wear-flat
  threshold, linear cutting, founder, velocity weakening, whirl) and Teale's MSE;
- ``plant``: static hook load, no-load top-drive speed, WOB/hook-load balance on
  bottom, ROP = feed in steady drilling, brake, crown stop, twist-off latch,
  determinism; the field set runs stably and is the only one slow enough torsionally
  for stick-slip;
- ``rock``: layer lookup at boundaries and the thesis sample;
- ``sensors``: ADC quantisation and rails, injected faults, tachometer pulses;
- ``scenario``: the bundled files load and schema errors name the offending key.

Everything is lockstep (fixed ``dt``) and seeded; nothing reads a clock.
"""
from __future__ import annotations

import dataclasses
import math
import random
import re

import pytest

from rigloop_hil import bitrock, scenario
from rigloop_hil.params import G, field, lab
from rigloop_hil.plant import Plant
from rigloop_hil.rock import IN, LIBRARY, Layer, RockColumn, thesis_sample
from rigloop_hil.scenario import ScenarioError
from rigloop_hil.sensors import ADC_MAX, ADC_MIN, SensorFault, SensorParams, Sensors

DT = 0.01           # control period (s) used to step the plant
FAST = 1e9          # bit speed (rad/s) at which velocity weakening has died out


# ---------------------------------------------------------------------- helpers
def run(plant: Plant, seconds: float, vel: float = 0.0, duty: float = 0.0, td: bool = False,
        brake: bool = False, dw: bool = True) -> None:
    for _ in range(int(round(seconds / DT))):
        plant.step(DT, vel, dw, brake, duty, td)


def lab_plant(**overrides) -> Plant:
    return Plant(dataclasses.replace(lab(), **overrides), thesis_sample())


def lower_until_wob(plant: Plant, wob_n: float, vel: float, duty: float, td: bool,
                    limit_s: float = 30.0) -> None:
    """Lower the block at ``vel`` until the WOB exceeds ``wob_n`` (fails after ``limit_s``)."""
    for _ in range(int(limit_s / DT)):
        plant.step(DT, vel, True, False, duty, td)
        if plant.wob > wob_n:
            return
    pytest.fail(f"WOB never reached {wob_n} N in {limit_s} s (wob={plant.wob:.3f} N)")


# ---------------------------------------------------------------------- bitrock
CCS, MU = 40e6, 0.65        # sandstone


def _threshold(p, ccs=CCS):
    return ccs * p.bit_radius_m * p.wear_flat_m


def _k_cut(p, ccs=CCS):
    return p.zeta * (ccs / p.efficiency) * p.bit_radius_m


@pytest.mark.parametrize("params", [lab, field])
def test_no_cutting_below_wear_flat_threshold(params):
    p = params()
    wf_star = _threshold(p)
    for w in (0.0, 0.3 * wf_star, wf_star):
        d, wc = bitrock.depth_of_cut(w, CCS, p, None, 0.0)
        assert d == 0.0 and wc == 0.0, w
        # all the weight is friction: exactly Pessier-Fear (2/3) mu W a at high speed
        assert bitrock.torque_on_bit(w, d, wc, CCS, MU, FAST, p) == (2 / 3) * MU * w * p.bit_radius_m
    d, _ = bitrock.depth_of_cut(wf_star * 1.01, CCS, p, None, 0.0)
    assert d > 0.0


def test_depth_of_cut_linear_above_threshold():
    p = lab()
    wf_star, k = _threshold(p), _k_cut(p)
    w_founder = wf_star + k * p.cutter_exposure_m
    for frac in (0.1, 0.5, 0.99):
        w = wf_star + frac * (w_founder - wf_star)
        d, wc = bitrock.depth_of_cut(w, CCS, p, None, 0.0)
        assert d == pytest.approx((w - wf_star) / k, rel=1e-12)
        assert wc == pytest.approx(w - wf_star, rel=1e-12)      # cutters carry the rest
        # torque: cutting term + Pessier-Fear on the wear-flat share
        t = bitrock.torque_on_bit(w, d, wc, CCS, MU, FAST, p)
        eps = CCS / p.efficiency
        expect = eps * p.bit_radius_m ** 2 * d / 2 + (2 / 3) * MU * wf_star * p.bit_radius_m
        assert t == pytest.approx(expect, rel=1e-9)
    d1, _ = bitrock.depth_of_cut(wf_star + 0.2 * (w_founder - wf_star), CCS, p, None, 0.0)
    d2, _ = bitrock.depth_of_cut(wf_star + 0.4 * (w_founder - wf_star), CCS, p, None, 0.0)
    assert d2 == pytest.approx(2 * d1, rel=1e-12)


@pytest.mark.parametrize("founder_doc", [None, 0.2e-3])
def test_founder_slope(founder_doc):
    p = lab()
    wf_star, k = _threshold(p), _k_cut(p)
    df = p.cutter_exposure_m if founder_doc is None else founder_doc
    w_f = wf_star + k * df                          # weight at the founder point
    d_f, _ = bitrock.depth_of_cut(w_f, CCS, p, founder_doc, 0.0)
    assert d_f == pytest.approx(df, rel=1e-9)
    w1, w2 = 1.5 * w_f, 3.0 * w_f
    (d1, wc1), (d2, _) = (bitrock.depth_of_cut(w, CCS, p, founder_doc, 0.0) for w in (w1, w2))
    slope = (d2 - d1) / (w2 - w1)
    assert slope == pytest.approx(p.founder_slope / k, rel=1e-9)
    assert d1 == pytest.approx(df + p.founder_slope * ((w1 - wf_star) / k - df), rel=1e-12)
    assert wc1 < w1 - wf_star       # the extra weight is not carried by the cutters


def test_whirl_reduces_depth_of_cut():
    p = lab()
    w = _threshold(p) + 0.5 * _k_cut(p) * p.cutter_exposure_m
    d0, _ = bitrock.depth_of_cut(w, CCS, p, None, 0.0)
    d1, _ = bitrock.depth_of_cut(w, CCS, p, None, 1.0)
    assert d1 == pytest.approx(0.7 * d0, rel=1e-12)


@pytest.mark.parametrize("params", [lab, field])
def test_velocity_weakening_static_over_sliding(params):
    p = params()
    w = 3 * _threshold(p)
    d, wc = bitrock.depth_of_cut(w, CCS, p, None, 0.0)
    t_fast = bitrock.torque_on_bit(w, d, wc, CCS, MU, FAST, p)
    t_stuck = bitrock.torque_on_bit(w, d, wc, CCS, MU, 0.0, p)
    t_mid = bitrock.torque_on_bit(w, d, wc, CCS, MU, p.vw_speed_rad_s, p)
    assert t_fast > 0
    assert t_stuck / t_fast == pytest.approx(p.vw_ratio, rel=1e-12)
    assert t_mid / t_fast == pytest.approx(1 + (p.vw_ratio - 1) * math.exp(-1), rel=1e-12)
    # symmetric in the sign of the speed
    assert bitrock.torque_on_bit(w, d, wc, CCS, MU, -p.vw_speed_rad_s, p) == t_mid


def test_mse_by_hand():
    # 100 N on 10 cm^2, 2 N*m at 60 rpm (1 rev/s), 1 mm/s:
    # W/A = 1e5 Pa;  2*pi*N*T/(A*ROP) = 2*pi*1*2/(1e-3*1e-3) = 4*pi*1e6 Pa
    assert bitrock.mse_pa(100.0, 2.0, 60.0, 1e-3, 1e-3) == pytest.approx(1e5 + 4e6 * math.pi, rel=1e-12)
    # doubling the ROP halves the rotary term only
    assert bitrock.mse_pa(100.0, 2.0, 60.0, 2e-3, 1e-3) == pytest.approx(1e5 + 2e6 * math.pi, rel=1e-12)


@pytest.mark.parametrize("rop", [0.0, 1e-9, 0.99e-6, -1e-3])
def test_mse_nan_without_rop(rop):
    assert math.isnan(bitrock.mse_pa(100.0, 2.0, 60.0, rop, 1e-3))


def test_whirl_index():
    p2 = dataclasses.replace(lab(), blades=2)
    p3 = dataclasses.replace(lab(), blades=3)
    hi_rpm = 2 * p2.whirl_rpm
    # cured by weight, absent at low speed
    assert bitrock.whirl_index(2 * p2.whirl_wob_n, hi_rpm, p2) == 0.0
    assert bitrock.whirl_index(p2.whirl_wob_n, hi_rpm, p2) == 0.0
    assert bitrock.whirl_index(0.1 * p2.whirl_wob_n, 0.5 * p2.whirl_rpm, p2) == 0.0
    assert bitrock.whirl_index(0.1 * p2.whirl_wob_n, p2.whirl_rpm, p2) == 0.0
    # low WOB, high RPM: whirls, in 0..1, less with more weight
    w_lo = 0.2 * p2.whirl_wob_n
    x2 = bitrock.whirl_index(w_lo, hi_rpm, p2)
    assert x2 == pytest.approx(0.8, rel=1e-12)
    assert 0 < bitrock.whirl_index(0.6 * p2.whirl_wob_n, hi_rpm, p2) < x2
    # three or more blades halve it
    assert bitrock.whirl_index(w_lo, hi_rpm, p3) == pytest.approx(x2 / 2, rel=1e-12)
    assert bitrock.whirl_index(w_lo, hi_rpm, dataclasses.replace(lab(), blades=5)) == pytest.approx(x2 / 2)


# ---------------------------------------------------------------------- plant (lab)
def test_static_hook_load_is_hanging_weight():
    p = lab()
    pl = Plant(p, thesis_sample())
    hanging = (p.block_mass_kg + p.bit_mass_kg) * G
    assert pl.tension == pytest.approx(hanging, rel=1e-3)      # before the first step too
    run(pl, 2.0)
    assert pl.tension == pytest.approx(hanging, rel=1e-3)
    assert pl.wob == 0.0


@pytest.mark.parametrize("duty", [0.2, 0.4, 0.8])
def test_no_load_rpm_follows_duty(duty):
    p = lab()
    pl = lab_plant()
    run(pl, 1.0, duty=duty, td=True)
    assert pl.rpm_td == pytest.approx(duty * 1500.0, rel=0.02)
    # exactly: motor torque ke*(V - ke*w)/R balances the viscous losses (dp + db)*w
    ke, r = p.td_ke_v_s, p.td_r_ohm
    w = (duty * p.td_vmax_v * ke / r) / (ke * ke / r + p.td_damping + p.bit_damping)
    assert pl.w_td == pytest.approx(w, rel=1e-3)
    assert pl.rpm_bit == pytest.approx(pl.rpm_td, rel=1e-3)     # string turns as one off bottom
    assert pl.wob == 0.0 and pl.rop == 0.0


def test_elastic_line_softens_with_depth_and_stretches_the_feed():
    """An elastic line (EA given): stiffness EA / (free length + travel), and the block
    moves faster than the drum pays out by 1 / (1 - T/EA) (the paid-out line is
    stretched too)."""
    p = lab()
    pl = lab_plant(standoff_m=0.002)
    assert pl.line_k(0.05) == pytest.approx(p.line_ea_n / (p.line_free_m + 0.05))
    assert pl.line_k(0.5) < 0.5 * pl.line_k(0.0)
    run(pl, 30.0, vel=0.001, duty=0.4, td=True)
    assert pl.rop == pytest.approx(0.001 / (1 - pl.tension / p.line_ea_n), rel=0.01)


def test_wob_relieves_hook_load():
    p = lab()
    pl = lab_plant()
    hanging = p.hanging_n
    run(pl, 1.0, vel=0.001)
    assert pl.wob == 0.0        # still above the rock (standoff 10 mm)
    lower_until_wob(pl, 50.0, 0.001, 0.0, False)
    run(pl, 5.0)                # stop the drum, no rotation: nothing drills, the WOB stays
    assert 40.0 < pl.wob < 100.0
    assert hanging - pl.tension == pytest.approx(pl.wob, abs=0.5)
    assert pl.rop == 0.0


def test_steady_rop_equals_feed_rate():
    p = lab()
    pl = lab_plant(standoff_m=0.002, line_ea_n=0.0)    # a line of constant stiffness
    feed = 0.001
    run(pl, 25.0, vel=feed, duty=0.4, td=True)
    hole0 = pl.hole
    run(pl, 5.0, vel=feed, duty=0.4, td=True)
    assert pl.wob > 20.0 and pl.layer == 0          # drilling the soft cement
    assert pl.rop == pytest.approx(feed, rel=0.02)
    assert pl.rop == pytest.approx(pl.doc * pl.w_bit / (2 * math.pi), rel=0.01)   # ROP = d * N
    assert (pl.hole - hole0) / 5.0 == pytest.approx(feed, rel=0.02)
    assert p.hanging_n - pl.tension == pytest.approx(pl.wob, abs=0.5)


def test_drilling_crosses_into_next_layer():
    col = RockColumn([Layer("soft_cement", 0.002, *LIBRARY["soft_cement"]),
                      Layer("sandstone", 0.1, *LIBRARY["sandstone"])])
    pl = Plant(dataclasses.replace(lab(), standoff_m=0.001), col)
    for _ in range(int(30 / DT)):
        pl.step(DT, 0.001, True, False, 0.4, True)
        if pl.depth_in_rock > 0.003:
            break
    assert pl.depth_in_rock > 0.003
    assert pl.layer == 1


def test_brake_stops_drum_within_100ms():
    p = lab()
    pl = lab_plant()
    run(pl, 0.5, vel=p.dw_vmax_m_s)
    assert pl.v_dw == pytest.approx(p.dw_vmax_m_s, rel=1e-3)
    run(pl, 0.1, vel=p.dw_vmax_m_s, brake=True)     # command still asks to lower
    assert abs(pl.v_dw) < 1e-6
    payout = pl.payout
    run(pl, 0.5, vel=p.dw_vmax_m_s, brake=True)
    assert pl.payout == pytest.approx(payout, abs=1e-9)


def test_block_stops_at_crown():
    p = lab()
    pl = lab_plant()
    lowest = pl.x_blk
    for _ in range(int(5.0 / DT)):
        pl.step(DT, -p.dw_vmax_m_s, True, False, 0.0, False)
        lowest = min(lowest, pl.x_blk)
    assert lowest >= 0.0
    assert pl.x_blk < 1e-3                  # it did get to the crown (start travel 50 mm)
    assert pl.tension == pytest.approx(p.hanging_n, rel=1e-2)


def _twist_off(pl: Plant) -> None:
    for _ in range(int(2.0 / DT)):
        pl.step(DT, 0.001, True, False, 0.4, True)
        if pl.twisted_off:
            return


def test_twist_off_from_junk_torque():
    """The pipe itself: rigid coupling (no slip coupling), junk beyond the rating."""
    p = lab()
    pl = lab_plant(standoff_m=0.001, coupling_slip_nm=0.0)
    lower_until_wob(pl, 30.0, 0.001, 0.4, True)
    run(pl, 0.5, vel=0.001, duty=0.4, td=True)
    assert not pl.twisted_off and pl.max_pipe_torque < p.twist_off_nm
    assert pl.pipe_torque > 0.1         # it is drilling
    pl.ext_tob = 10.0                   # junk: more than the pipe can take
    _twist_off(pl)
    assert pl.twisted_off
    assert pl.max_pipe_torque > p.twist_off_nm
    pl.ext_tob = 0.0
    run(pl, 0.5, vel=-0.001, duty=0.4, td=True)
    assert pl.twisted_off                           # latched
    assert abs(pl.pipe_torque) < 1e-9


def test_twist_off_with_low_rating():
    pl = lab_plant(standoff_m=0.001, twist_off_nm=0.3)
    run(pl, 0.5, duty=0.4, td=True)                 # spinning off bottom: well below 0.3 N*m
    assert not pl.twisted_off
    lower_until_wob(pl, 60.0, 0.001, 0.4, True)
    _twist_off(pl)
    assert pl.twisted_off
    run(pl, 0.2, duty=0.4, td=True)
    assert abs(pl.pipe_torque) < 1e-9
    # the top drive spins free: back at no-load speed
    run(pl, 1.0, duty=0.4, td=True)
    assert pl.rpm_td == pytest.approx(600.0, rel=0.02)


def test_plant_is_deterministic():
    a, b = lab_plant(standoff_m=0.002), lab_plant(standoff_m=0.002)
    rng = random.Random(1234)
    for k in range(1500):
        vel = 0.001 + 0.0005 * math.sin(k / 50)
        duty = 0.3 + 0.1 * rng.random()
        for pl in (a, b):
            pl.step(DT, vel, True, False, duty, True)
    assert a.wob > 0.0      # it got on bottom and drilled
    assert vars(a) == vars(b)


# ---------------------------------------------------------------------- plant (field)
def test_field_runs_stably_on_bottom():
    p = field()
    col = RockColumn([Layer("shale", 0.3, *LIBRARY["shale"]), Layer("sandstone", 5.0, *LIBRARY["sandstone"])])
    pl = Plant(p, col)
    names = ("x_blk", "v_blk", "x_bit", "v_bit", "tension", "wob", "tob", "pipe_torque", "current",
             "w_td", "w_bit", "twist", "rop", "hole")
    for _ in range(int(60.0 / DT)):
        pl.step(DT, 0.01, True, False, 0.3, True)
        for n in names:
            assert math.isfinite(getattr(pl, n)), n
    assert pl.wob > 10e3 and pl.depth_in_rock > 0.05       # it tagged bottom and drilled
    assert abs(pl.pipe_torque) < p.twist_off_nm and not pl.twisted_off
    assert p.hanging_n - pl.tension == pytest.approx(pl.wob, rel=0.02)


def test_torsional_period_field_vs_lab():
    def period(p):
        return 2 * math.pi * math.sqrt(p.bit_inertia / p.string_kt)
    assert period(field()) > 1.0
    assert period(lab()) < 0.1


# ---------------------------------------------------------------------- rock
def test_index_at_boundaries():
    col = RockColumn([Layer("a", 0.5, 1e6, 0.5), Layer("b", 0.25, 1e6, 0.5), Layer("c", 0.125, 1e6, 0.5)])
    assert col.tops == [0.0, 0.5, 0.75]
    assert col.total_m == 0.875
    assert col.index_at(0.0) == 0
    assert col.index_at(0.4999) == 0
    assert col.index_at(0.5) == 1           # a layer top belongs to the layer below it
    assert col.index_at(0.75) == 2
    assert col.index_at(-1.0) == 0          # clamped above ...
    assert col.index_at(10.0) == 2          # ... and below
    assert col.boundaries() == [0.5, 0.75, 0.875]


def test_thesis_sample():
    col = thesis_sample()
    assert [lay.name for lay in col.layers] == ["soft_cement", "sandstone", "granular_cement",
                                                "limestone_tiles", "asphalt"]
    assert col.total_m == pytest.approx(17 * IN, rel=1e-12)
    assert [lay.thickness_m / IN for lay in col.layers] == pytest.approx([7, 2, 2.5, 1.5, 4])
    for k, top in enumerate(col.tops):
        assert col.index_at(top) == k
    assert col.index_at(7 * IN - 1e-6) == 0 and col.index_at(7 * IN + 1e-6) == 1
    assert col.layers[-1].founder_doc_m is not None      # asphalt balls up


@pytest.mark.parametrize("thickness", [0.0, -0.1, float("nan")])
def test_layer_rejects_non_positive_thickness(thickness):
    with pytest.raises(ValueError, match="thickness_m"):
        Layer("x", thickness, 1e6, 0.5)


def test_column_rejects_no_layers():
    with pytest.raises(ValueError, match="no layers"):
        RockColumn([])


# ---------------------------------------------------------------------- sensors
class StubPlant:
    """The attributes :meth:`Sensors.read` samples."""

    def __init__(self, tension=100.0, x_blk=0.1, rev_td=0.0, pipe_torque=0.0, current=0.0):
        self.tension, self.x_blk, self.rev_td = tension, x_blk, rev_td
        self.pipe_torque, self.current = pipe_torque, current


def quiet(**kw) -> SensorParams:
    return SensorParams(hook_noise_n=0.0, laser_noise_m=0.0, torque_noise_nm=0.0, current_noise_a=0.0, **kw)


def test_load_cell_quantisation():
    cpn = 37.5
    s = Sensors(quiet(counts_per_n=cpn), [], seed=1, travel_max_m=1.0)
    for f in (0.0, 1.0, 123.456, 375.723, -12.34):
        r = s.read(StubPlant(tension=f), 0.0, DT)
        assert r.hook_counts == round(f * cpn) and r.hook_status == 0 and r.hook_ok
    s = Sensors(quiet(counts_per_n=cpn, hook_offset_n=2.0), [], seed=1, travel_max_m=1.0)
    assert s.read(StubPlant(tension=10.0), 0.0, DT).hook_counts == round(12.0 * cpn)


def test_load_cell_noise_is_seeded():
    def counts(seed):
        s = Sensors(SensorParams(counts_per_n=1000.0), [], seed=seed, travel_max_m=1.0)
        return [s.read(StubPlant(), k * DT, DT).hook_counts for k in range(50)]
    assert counts(7) == counts(7)
    assert counts(7) != counts(8)
    assert len(set(counts(7))) > 10         # the noise is there


def test_load_cell_rails():
    s = Sensors(quiet(counts_per_n=1000.0), [], seed=1, travel_max_m=1.0)
    r = s.read(StubPlant(tension=1e5), 0.0, DT)
    assert (r.hook_counts, r.hook_status) == (ADC_MAX, 1)
    r = s.read(StubPlant(tension=-1e5), DT, DT)
    assert (r.hook_counts, r.hook_status) == (ADC_MIN, 2)
    r = s.read(StubPlant(tension=100.0), 2 * DT, DT)
    assert (r.hook_counts, r.hook_status) == (100000, 0)


def test_load_cell_out_of_range_fault():
    fault = SensorFault("out_of_range", "hook_load", t=1.0, duration=0.5)
    s = Sensors(quiet(counts_per_n=1000.0), [fault], seed=1, travel_max_m=1.0)
    status = {}
    for k in range(200):
        t = k * DT
        r = s.read(StubPlant(tension=100.0), t, DT)
        status[k] = (r.hook_status, r.hook_counts)
    assert status[50] == (0, 100000)
    assert status[100] == (3, ADC_MAX) and status[149] == (3, ADC_MAX)
    assert status[160] == (0, 100000)


def test_load_cell_stuck_fault_holds_counts():
    fault = SensorFault("stuck", "hook_load", t=1.0, duration=1.0)
    s = Sensors(quiet(counts_per_n=100.0), [fault], seed=1, travel_max_m=1.0)
    plant = StubPlant()
    got = []
    for k in range(300):
        t = k * DT
        plant.tension = 100.0 + 10.0 * t        # 10 N/s ramp
        got.append(s.read(plant, t, DT).hook_counts)
    held = got[100:200]
    assert set(held) == {round((100.0 + 10.0 * 1.0) * 100)}
    assert got[99] != got[98] and got[250] != got[249]         # tracks outside the fault
    assert got[250] == round((100.0 + 10.0 * 2.5) * 100)


def test_load_cell_dropout():
    fault = SensorFault("dropout", "hook_load", t=0.5, duration=0.2)
    s = Sensors(quiet(counts_per_n=100.0), [fault], seed=1, travel_max_m=1.0)
    ok = [s.read(StubPlant(), k * DT, DT).hook_ok for k in range(100)]
    assert ok[:50] == [True] * 50
    assert ok[50:70] == [False] * 20
    assert ok[70:] == [True] * 30


@pytest.mark.parametrize("phase", [0.0, 0.05, 0.37])
def test_tacho_pulses_at_10_rev_s(phase):
    s = Sensors(quiet(counts_per_n=100.0), [], seed=1, travel_max_m=1.0)
    plant = StubPlant()
    counts = []
    for k in range(201):            # 2 s at 10 rev/s (0.1 rev per 10 ms step)
        plant.rev_td = phase + k / 10
        r = s.read(plant, k * DT, DT)
        counts.append(r.pulses)
        if k >= 25:
            assert r.period_s == pytest.approx(0.1, rel=1e-6)
    assert counts[0] == 0                       # first sample only sets the reference
    assert counts[-1] == math.floor(phase + 20.0) - math.floor(phase) == 20
    assert counts[100] - counts[0] == 10        # 1 pulse per 0.1 s
    steps = [b - a for a, b in zip(counts, counts[1:])]
    assert set(steps) == {0, 1} and sum(steps) == 20


def test_tacho_period_interpolated_within_step():
    """At 7 rev/s pulses fall between samples: the period is still exactly 1/7 s."""
    s = Sensors(quiet(counts_per_n=100.0), [], seed=1, travel_max_m=1.0)
    plant = StubPlant()
    for k in range(301):
        plant.rev_td = 0.07 * k
        r = s.read(plant, k * DT, DT)
        if k > 30:
            assert r.period_s == pytest.approx(1 / 7, rel=1e-6), k
    assert r.pulses == math.floor(0.07 * 300)


# ---------------------------------------------------------------------- scenario
@pytest.mark.parametrize("name", scenario.bundled())
def test_bundled_scenario_loads(name):
    sc = scenario.load(name)
    assert sc.name == name
    assert sc.duration_s > 0 and sc.rock.total_m > 0
    assert sc.expect in scenario.EXPECTS
    assert scenario.load(str(scenario.BUNDLED / f"{name}.toml")).name == name


def test_bundled_list():
    names = scenario.bundled()
    assert "default" in names and "field" in names
    assert scenario.load("field").plant_set == "field"


@pytest.mark.parametrize("doc, match", [
    ({"bogus": 1}, r"unknown key 'bogus'"),
    ({"seed": "x"}, r"key 'seed' must be int"),
    ({"seed": True}, r"key 'seed' must be int"),
    ({"duration_s": "long"}, r"key 'duration_s' must be float"),
    ({"plant_set": "moon"}, r"key 'plant_set'"),
    ({"faults": [{"kind": "meteor", "t": 1.0}]}, r"\[\[faults\]\] #1: key 'kind' = 'meteor'"),
    ({"faults": [{"kind": "stuck", "t": 1.0}]}, r"key 'sensor' = None"),
    ({"faults": [{"kind": "stuck", "sensor": "thermometer", "t": 1.0}]}, r"key 'sensor' = 'thermometer'"),
    ({"faults": [{"kind": "stuck", "sensor": "hook_load"}]}, r"key 't'"),
    ({"faults": [{"kind": "can_loss", "t": 1.0, "p": 1.5}]}, r"key 'p' must be a probability"),
    ({"faults": [{"kind": "can_loss", "t": 1.0, "p": -0.1}]}, r"key 'p' must be a probability"),
    ({"plant": {"warp_drive": 1.0}}, r"\[plant\]: unknown key 'warp_drive'"),
    ({"plant": {"blades": 3.5}}, r"\[plant\]: key 'blades' must be int"),
    ({"rock": [{"name": "unobtainium", "thickness_m": 0.1}]}, r"#1: 'unobtainium' is not in the rock library"),
    ({"rock": [{"name": "granite", "thickness_m": 0.0}]}, r"\[\[rock\]\] #1: .*thickness_m"),
    ({"rock": [{"name": "granite"}]}, r"'thickness_m' are required"),
    ({"sensors": {"hook_noise": 1.0}}, r"\[sensors\]: unknown key 'hook_noise'"),
    ({"program": {"target_depth_m": 0.0}}, r"'target_depth_m'"),
])
def test_schema_errors_name_the_key(doc, match):
    with pytest.raises(ScenarioError, match=match) as ei:
        scenario.parse(doc, "my.toml")
    assert str(ei.value).startswith("my.toml")


def test_each_table_has_its_own_parser_that_names_where():
    assert scenario.parse_plant({"blades": 3, "standoff_m": 0}, "x [plant]") == {"blades": 3, "standoff_m": 0.0}
    with pytest.raises(ScenarioError, match=r"^x \[plant\]: key 'blades' = 0 must be >= 1$"):
        scenario.parse_plant({"blades": 0}, "x [plant]")
    col = scenario.parse_rock([{"name": "granite", "thickness_m": 0.2}], "x.toml")
    assert [lay.name for lay in col.layers] == ["granite"]
    with pytest.raises(ScenarioError, match=r"^x.toml: key 'rock' has no layers$"):
        scenario.parse_rock([], "x.toml")
    assert scenario.parse_program({"wob_n": 90}, "x [program]").wob_n == 90.0
    with pytest.raises(ScenarioError, match=r"^x \[program\] commands #1: cmd 'FLY' unknown"):
        scenario.parse_program({"commands": [{"t": 1.0, "cmd": "FLY"}]}, "x [program]")
    sensor, link, events = scenario.parse_faults([{"kind": "estop", "t": 2}, {"kind": "can_loss", "t": 1, "p": 0.5},
                                                  {"kind": "offset", "sensor": "torque", "t": 3}], "x.toml")
    assert ([f.kind for f in sensor], [f.kind for f in link], [e.kind for e in events]) == \
        (["offset"], ["can_loss"], ["estop"])
    assert scenario.parse_autodrill({"mode": "advisory"}, "x [autodrill]").mode == "advisory"


def test_unknown_rock_with_properties_is_accepted():
    sc = scenario.parse({"rock": [{"name": "unobtainium", "thickness_m": 0.1, "ccs_pa": 5e6, "mu": 0.4},
                                  {"name": "granite", "thickness_m": 0.2}]})
    assert [lay.ccs_pa for lay in sc.rock.layers] == [5e6, LIBRARY["granite"][0]]
    assert sc.rock.total_m == pytest.approx(0.3)


@pytest.mark.parametrize("p", [1.5, -0.5])
def test_sensor_fault_probability_checked(p):
    with pytest.raises(ScenarioError, match=r"key 'p'"):
        scenario.parse({"faults": [{"kind": "spikes", "sensor": "hook_load", "t": 1.0, "magnitude": 50.0,
                                    "p": p}]})


@pytest.mark.parametrize("duration", [float("nan"), -5.0])
def test_fault_duration_checked(duration):
    with pytest.raises(ScenarioError, match=r"key 'duration'"):
        scenario.parse({"faults": [{"kind": "stuck", "sensor": "hook_load", "t": 1.0, "duration": duration}]})


def test_infinite_fault_duration_allowed(tmp_path):
    path = tmp_path / "inf.toml"
    path.write_text('[[faults]]\nkind = "dropout"\nsensor = "torque"\nt = 2.0\nduration = inf\n')
    sc = scenario.load(str(path))
    assert sc.sensor_faults[0].duration == math.inf and sc.expect == "safe_state"


def test_load_invalid_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text('name = "x"\nseed = = 1\n')
    with pytest.raises(ScenarioError, match=re.escape(str(path)) + r": not valid TOML"):
        scenario.load(str(path))


def test_load_missing_file(tmp_path):
    path = tmp_path / "missing.toml"
    with pytest.raises(ScenarioError, match=re.escape(str(path)) + r": cannot read"):
        scenario.load(str(path))
    with pytest.raises(ScenarioError, match=r"no scenario 'no_such_scenario'.*default"):
        scenario.load("no_such_scenario")


def test_load_binary_garbage(tmp_path):
    path = tmp_path / "garbage.toml"
    path.write_bytes(b"\xff\xfe" + random.Random(42).randbytes(512))    # 0xff is never UTF-8
    with pytest.raises(ScenarioError, match=re.escape(str(path)) + r": (not a text file|not valid TOML)"):
        scenario.load(str(path))


def test_load_error_from_file_names_file_and_key(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text('seed = 3\n[program]\nwob = 150.0\n')
    with pytest.raises(ScenarioError, match=re.escape(str(path)) + r" \[program\]: unknown key 'wob'"):
        scenario.load(str(path))
