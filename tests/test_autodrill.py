"""The MSE auto-driller (firmware/rig_controller/rc_autodrill.py) against its module
docstring: the fixed-point Teale MSE, each branch of the step test, founder detection,
the torque back-off, change detection in the hold, the mitigation and formation tables,
advisory mode, envelope refusal (firmware, host config and validator), and the
firmware rules (mpy-cross, CPython/MicroPython bit identity, no allocation per call).

The auto-driller is driven directly, in lockstep: ``sample`` 100 times per tick (the
rig controller's 10 ms step) and ``tick`` once per second, by synthetic plants that
compute torque and ROP from the set points in force.  Depth is integrated exactly in
0.01 µm and handed over quantised to 0.1 mm, as the controller sees it."""
import ast
import copy
import json
import math
import random
import sys
import types
from pathlib import Path

import pytest

import rc_autodrill as A
import rc_config
from rigloop.firmware_tools import fwcheck
from rigloop.firmware_tools import fwconfig as F
from rigloop.firmware_tools import mp

FW = Path(__file__).resolve().parents[1] / "firmware"
SPS = 100                       # samples per tick (10 ms control step, 1 Hz tick)
B30 = 1 << 30
CLASSES = F.formation_classes()
GRANITE = CLASSES.index("granite")
SANDSTONE = CLASSES.index("sandstone")
ASPHALT = CLASSES.index("asphalt")
NO_DH = (A.FORM_UNKNOWN, 0, 0, 0, 0, 0)       # a fresh DownholeResult with nothing in it


# ----------------------------------------------------------------- configuration
def eng(rig):
    return F.RIGS[rig]()


def fw(rig):
    return F.to_firmware(eng(rig))


def make(rig="lab", mode=A.MODE_AUTONOMOUS, use_dh=0, **over):
    """An AutoDriller on the rig's real config (``over`` replaces autodrill keys)."""
    cfg = fw(rig)
    a = copy.deepcopy(cfg["autodrill"])
    a["mode"] = mode
    a["use_downhole"] = use_dh
    a.update(over)
    lim = cfg["limits"]
    return A.AutoDriller(a, lim["wob_max_dn"], lim["rpm_max_drpm"]), cfg


def bit_consts(rig):
    """(area m², K1 kPa per 0.1 N, C2 kPa per 0.01 N·m·0.1 rpm/(µm/s)) in floating point:
    term1 = K1*W, term2 = C2*T*N/ROP (Teale in the firmware's units)."""
    d = eng(rig)["autodrill"]["bit_diameter_m"]
    area = math.pi * d * d / 4
    return area, 1.0 / (10 * area * 1000), 2 * math.pi / (60 * area)


def teale_kpa(rig, wob_dn, torque_cnm, drpm, rop_umps):
    """Teale's MSE in SI (N, N·m, rev/s, m/s -> Pa), returned in kPa."""
    area = bit_consts(rig)[0]
    w, t, n, r = wob_dn / 10, torque_cnm / 100, drpm / 600, rop_umps * 1e-6
    return (w / area + 2 * math.pi * n * t / (area * r)) / 1000


# ----------------------------------------------------------------- lockstep rig
class Tick:
    __slots__ = ("t", "W", "N", "T", "rec_wob", "rec_rpm", "phase", "reason", "mse", "steps", "dh",
                 "mode", "mitigating", "formation")

    def __init__(self, t, W, N, T, ad):
        self.t, self.W, self.N, self.T = t, W, N, T
        self.rec_wob, self.rec_rpm, self.phase, self.reason = ad.rec_wob, ad.rec_rpm, ad.phase, ad.reason
        self.mse, self.steps, self.dh, self.mode = ad.mse, ad.steps, ad.dh_state, ad.mode
        self.mitigating, self.formation = ad.mitigating, ad.formation


class SimRig:
    """The auto-driller on a synthetic plant ``plant(W_dn, N_drpm) -> (T_cnm, ROP_umps)``.

    The set points in force are the recommendation (autonomous) unless ``wob_sp`` /
    ``rpm_sp`` hold the driller's own (advisory).  Seeded uniform relative noise:
    ``tq_noise`` on each torque sample, ``wobble`` on each second's torque and ROP
    (rock and string variation slower than the sample rate).  ``dh(t)``: the
    DownholeResult of tick t (a tuple for ``on_downhole``) or None for no frame."""

    def __init__(self, ad, plant, torque_limit, tq_noise=0.0, seed=1, dh=None, wobble=0.0):
        self.ad, self.plant, self.tl = ad, plant, torque_limit
        self.tq_noise, self.wobble, self.rnd = tq_noise, wobble, random.Random(seed)
        self.dh = dh
        self.depth = 0            # 0.01 µm (exact integration), handed over in 0.1 mm
        self.t = 0
        self.log = []
        self.wob_sp = None
        self.rpm_sp = None

    def second(self):
        ad = self.ad
        W = ad.rec_wob if self.wob_sp is None else self.wob_sp
        N = ad.rec_rpm if self.rpm_sp is None else self.rpm_sp
        T, rop = self.plant(W, N)
        if self.wobble:
            T *= 1 + self.rnd.uniform(-self.wobble, self.wobble)
            rop *= 1 + self.rnd.uniform(-self.wobble, self.wobble)
        r = int(round(rop))       # µm/s == 0.01 µm per 10 ms sample
        for _ in range(SPS):
            self.depth += r
            tq = T * (1 + self.rnd.uniform(-self.tq_noise, self.tq_noise)) if self.tq_noise else T
            ad.sample(W, int(round(tq)), N, self.depth // 10000)
        if self.dh is not None:
            f = self.dh(self.t)
            if f is not None:
                ad.on_downhole(*f)
        ad.tick(self.tl, W, N)
        self.log.append(Tick(self.t, W, N, T, ad))
        self.t += 1
        return self.log[-1]

    def run(self, n):
        for _ in range(n):
            self.second()
        return self

    def until(self, cond, limit):
        for _ in range(limit):
            if cond(self.second()):
                return self.log[-1]
        raise AssertionError(f"condition not reached in {limit} ticks (phase {self.ad.phase}, "
                             f"reason {self.ad.reason}, rec {self.ad.rec_wob}/{self.ad.rec_rpm})")


def levels(log, key="rec_wob"):
    """The sequence of distinct consecutive values of ``key`` (the levels visited)."""
    out = []
    for r in log:
        v = getattr(r, key)
        if not out or out[-1] != v:
            out.append(v)
    return out


def runs(log, key="W"):
    """[(value, ticks)] of consecutive equal values of ``key``."""
    out = []
    for r in log:
        v = getattr(r, key)
        if out and out[-1][0] == v:
            out[-1][1] += 1
        else:
            out.append([v, 1])
    return [tuple(x) for x in out]


# ----------------------------------------------------------------- plants
def detournay(rig, c, w0, wf=None, flat=0.1, t0=0.0, a=0.0, b=0.0, n_exp=1.0, n_ref=6000):
    """ROP = c*(W - w0)*N (times (N/n_ref)**(n_exp - 1)) below the founder WOB ``wf``
    and ``flat`` times that slope above it; torque = t0 + a*W + b*N (firmware units)."""
    def plant(W, N):
        we = W if wf is None or W <= wf else wf + flat * (W - wf)
        return t0 + a * W + b * N, max(0.0, c * (we - w0) * N * (N / n_ref) ** (n_exp - 1))
    return plant


def lab_detournay(wf=None, scale=1.0, **kw):
    """Lab rig: 2 mm/s at 200 N and 600 rpm; 1.0 N·m at 100 N."""
    kw.setdefault("t0", 20.0)
    kw.setdefault("a", 0.08)
    return detournay("lab", scale * 2000.0 / (1800 * 6000), 200, wf, **kw)


def field_detournay(wf=None, scale=1.0, **kw):
    """Field rig: 10 mm/s at 120 kN and 120 rpm; 16.7 kN·m at 100 kN."""
    kw.setdefault("a", 1.667)
    return detournay("field", scale * 10000.0 / ((1200000 - 20000) * 1200), 20000, wf, **kw)


def shaped(mse_of, rig="lab", t_max=None, rop_of=None):
    """A plant whose MSE at (W, N) is ``mse_of(W, N)`` kPa at the ROP ``rop_of(W, N)``
    µm/s - by default linear in WOB (so the founder test never fires) and a multiple
    of 50 µm/s (so the lab's 2 s window measures it exactly); torque solved from
    Teale."""
    _, k1, c2 = bit_consts(rig)

    def plant(W, N):
        rop = rop_of(W, N) if rop_of else 1000 + 50 * ((W - 200) // 100)
        T = (mse_of(W, N) - k1 * W) * rop / (c2 * N)
        assert 0 < T and (t_max is None or T < t_max), "plant design: torque out of range"
        return T, rop
    return plant


NEAR_Q8 = fw("lab")["autodrill"]["torque_near_q8"]          # torque_near 0.92 in Q8 (236)
LAB_TL = fw("lab")["limits"]["torque_op_max_cnm"]           # torque limit, 0.01 N·m (2.8 N·m)
LAB_NEAR = LAB_TL * NEAR_Q8 / 256                          # the back-off threshold


def lab_shaped(fn):
    return shaped(fn, "lab", t_max=0.95 * LAB_NEAR)


# ================================================================= 1. MSE
LAB_GRID = ([400, 1000, 1500, 2800], [50, 100, 200, 280, 300], [3000, 6000, 12000], [20, 100, 500, 2000, 5000])
FIELD_GRID = ([200000, 800000, 1800000], [300000, 1000000, 2000000, 3500000, 4000000], [600, 1200, 1800, 2000],
              [200, 300, 1000, 5000, 20000])


@pytest.mark.parametrize("rig,grid", [("lab", LAB_GRID), ("field", FIELD_GRID)])
def test_mse_matches_float_teale_within_0p1_percent(rig, grid):
    ad, _ = make(rig)
    n = 0
    for W in grid[0]:
        for T in grid[1]:
            for N in grid[2]:
                for R in grid[3]:
                    ref = teale_kpa(rig, W, T, N, R)
                    e = A.mse_kpa(W, T, N, R, ad.k)
                    assert abs(e - ref) <= 1e-3 * ref, (W, T, N, R, e, ref)
                    n += 1
    assert n >= 300


@pytest.mark.parametrize("rig", ["lab", "field"])
def test_mse_error_bound_over_the_whole_input_range(rig):
    """Corners included (tiny torque, top ROP): the floors of the fixed-point path
    bound the error by 2.5e-4 relative + 2 kPa + 2*N/2**G (one LSB of q = a // ROP)."""
    ad, cfg = make(rig)
    lim, a = cfg["limits"], cfg["autodrill"]
    g, tmax = a["mse"]["g"], a["mse"]["t_max_cnm"]
    rnd = random.Random(5)
    for _ in range(3000):
        W = rnd.randint(0, lim["wob_max_dn"])
        T = rnd.randint(1, tmax)
        N = rnd.randint(1, lim["rpm_max_drpm"])
        R = rnd.randint(a["rop_min_umps"], lim["rop_max_umps"])
        ref = teale_kpa(rig, W, T, N, R)
        e = A.mse_kpa(W, T, N, R, ad.k)
        assert abs(e - ref) <= 2.5e-4 * ref + 2 + 2 * N / 2 ** g, (W, T, N, R, e, ref)


@pytest.mark.parametrize("rig", ["lab", "field"])
def test_mse_rop_below_minimum_is_minus_one_and_torque_is_clamped(rig):
    ad, cfg = make(rig)
    a = cfg["autodrill"]
    rmin, tmax = a["rop_min_umps"], a["mse"]["t_max_cnm"]
    W, T, N = a["wob_min_dn"] * 2, tmax // 3, a["rpm_max_drpm"] // 2
    assert A.mse_kpa(W, T, N, rmin - 1, ad.k) == -1
    assert A.mse_kpa(W, T, N, 0, ad.k) == -1
    assert A.mse_kpa(W, T, N, -50, ad.k) == -1
    e = A.mse_kpa(W, T, N, rmin, ad.k)
    assert e > 0 and abs(e - teale_kpa(rig, W, T, N, rmin)) <= 1e-3 * e
    # torque beyond Tmax (1.5x trip) is clamped there; negative torque and WOB count as 0
    assert A.mse_kpa(W, 10 * tmax, N, 1000, ad.k) == A.mse_kpa(W, tmax, N, 1000, ad.k)
    assert A.mse_kpa(0, -5, N, 1000, ad.k) == 0
    assert A.mse_kpa(-100, 0, N, 1000, ad.k) == 0


@pytest.mark.parametrize("rig", ["lab", "field"])
def test_mse_constants_from_the_host_keep_a_inside_2_28(rig):
    """The host's choice documented in the docstring: Tmax << P <= 2**29 (and P maximal),
    ``a`` below 2**28 at Tmax."""
    ad, cfg = make(rig)
    m = cfg["autodrill"]["mse"]
    tmax, p = m["t_max_cnm"], m["t_shift"]
    assert tmax == round(cfg["limits"]["torque_trip_cnm"] * 1.5)
    assert tmax << p <= 1 << 29 < tmax << (p + 1)
    a = A.mulsh(tmax << p, m["k2"][0], m["k2"][1])
    assert 1 << 26 < a < 1 << 28


# --- every intermediate inside +-2**30: the modules instrumented (each arithmetic result checked)
class _Overflow:
    def __init__(self):
        self.hits = {}

    def __call__(self, v):
        if type(v) is int and not (-B30 <= v < B30):
            f = sys._getframe(1)
            key = "%s:%d" % (Path(f.f_code.co_filename).name, f.f_lineno)
            self.hits[key] = max(self.hits.get(key, 0), abs(v))
        return v


class _Wrap(ast.NodeTransformer):
    """Every binary operation ``a op b`` -> ``_CHK(a op b)``; ``x op= y`` -> ``x = _CHK(x op y)``."""

    def visit_BinOp(self, node):
        self.generic_visit(node)
        return ast.copy_location(ast.Call(ast.Name("_CHK", ast.Load()), [node], []), node)

    def visit_AugAssign(self, node):
        self.generic_visit(node)
        load = copy.deepcopy(node.target)
        load.ctx = ast.Load()
        value = ast.Call(ast.Name("_CHK", ast.Load()), [ast.BinOp(load, node.op, node.value)], [])
        return ast.copy_location(ast.Assign([node.target], value), node)


def _instrumented(path, chk, name, fx_mod=None):
    tree = ast.fix_missing_locations(_Wrap().visit(ast.parse(path.read_text())))
    mod = types.ModuleType(name)
    mod.__dict__["_CHK"] = chk
    saved = sys.modules.get("fx")
    if fx_mod is not None:
        sys.modules["fx"] = fx_mod        # rc_autodrill's `from fx import ...` gets the checked fx
    try:
        exec(compile(tree, str(path), "exec"), mod.__dict__)
    finally:
        if fx_mod is not None:
            if saved is None:
                del sys.modules["fx"]
            else:
                sys.modules["fx"] = saved
    return mod


@pytest.fixture(scope="module")
def checked():
    chk = _Overflow()
    fxc = _instrumented(FW / "lib" / "fx.py", chk, "fx_checked")
    adc = _instrumented(FW / "rig_controller" / "rc_autodrill.py", chk, "rc_autodrill_checked", fxc)
    assert adc.mulsh is fxc.mulsh
    return chk, adc


def test_overflow_instrumentation_detects_a_big_intermediate(checked):
    """Control experiment: the instrumentation sees an intermediate that is never stored."""
    chk = _Overflow()
    src = Path(__file__).parent / "_never_written.py"
    tree = ast.fix_missing_locations(_Wrap().visit(ast.parse("def f(x):\n    return (x * 4) >> 3\n")))
    ns = {"_CHK": chk}
    exec(compile(tree, str(src), "exec"), ns)
    assert ns["f"](1 << 29) == 1 << 28
    assert chk.hits == {"_never_written.py:2": 1 << 31}


@pytest.mark.parametrize("rig", ["lab", "field"])
def test_mse_intermediates_inside_2_30_at_the_config_limits(checked, rig):
    chk, adc = checked
    chk.hits.clear()
    _, cfg = make(rig)
    lim, a = cfg["limits"], cfg["autodrill"]
    ad = adc.AutoDriller(dict(a, mode=2), lim["wob_max_dn"], lim["rpm_max_drpm"])
    tmax = a["mse"]["t_max_cnm"]
    n = 0
    for W in (0, 1, a["wob_min_dn"], a["wob_max_dn"], lim["wob_max_dn"], adc.LIM):
        for T in (-tmax, 0, 1, lim["torque_trip_cnm"], tmax, 8388607):
            for N in (0, 1, lim["rpm_max_drpm"], 32767, 65535):
                for R in (a["rop_min_umps"], a["rop_min_umps"] + 1, 1000, lim["rop_max_umps"], 1 << 24):
                    assert adc.mse_kpa(W, T, N, R, ad.k) >= 0
                    n += 1
    assert n == 900 and chk.hits == {}


@pytest.mark.parametrize("rig", ["lab", "field"])
@pytest.mark.slow
def test_autodriller_intermediates_inside_2_30_at_the_rig_limits(checked, rig):
    """The whole auto-driller, instrumented, on inputs at the rig's limits (WOB and RPM
    up to the hardware limit, torque up to the trip, ROP from 0 to rop_max, torque limit
    at torque_op_max, 100 samples per tick), including huge MSE (ROP at rop_min with high
    torque) through search and hold, and random downhole results.  (Found: the hold's
    status products pred*hold_ref and band*hold_ref passed 2**30.)"""
    chk, adc = checked
    chk.hits.clear()
    _, cfg = make(rig)
    lim, a = cfg["limits"], cfg["autodrill"]
    tl = lim["torque_op_max_cnm"]
    rnd = random.Random(3)
    depth_max = lim["target_depth_max_dmm"] * 10000
    for scen in range(5):
        ad = adc.AutoDriller(dict(a, mode=2, use_downhole=1 if scen >= 3 else 0), lim["wob_max_dn"],
                             lim["rpm_max_drpm"])
        ad.begin(a["wob_min_dn"], a["rpm_max_drpm"])
        depth = 0
        hold_k = big = 0
        seen = set()
        for t in range(1500):
            if scen == 0:        # the largest MSE the firmware judges: ROP at rop_min, torque just below near
                W, T, N, R = lim["wob_max_dn"], tl * 230 // 256, lim["rpm_max_drpm"], a["rop_min_umps"]
            elif scen == 1:      # the same with a varying ROP: the hold's regression at huge MSE
                W, T, N = lim["wob_max_dn"], tl * 230 // 256, lim["rpm_max_drpm"]
                R = a["rop_min_umps"] * (1 + (t // 180) % 5)     # a ROP step every 180 s: holds of 9 windows (field)
            elif scen == 2:      # corners, each held for a dwell
                if t % a["dwell_s"] == 0:
                    W = rnd.choice((0, lim["wob_max_dn"]))
                    T = rnd.choice((0, tl * 230 // 256, tl * 230 // 256, lim["torque_trip_cnm"]))
                    N = rnd.choice((0, lim["rpm_max_drpm"]))
                    R = rnd.choice((0, a["rop_min_umps"], lim["rop_max_umps"]))
            else:                # random everything (torque mostly below the back-off), scen 4 with
                W, N = rnd.randint(0, lim["wob_max_dn"]), rnd.randint(0, lim["rpm_max_drpm"])
                R = rnd.randint(0, lim["rop_max_umps"])            # random downhole results
                T = lim["torque_trip_cnm"] if rnd.random() < 0.05 else rnd.randint(0, tl * 230 // 256)
                if scen == 4 and t % 2 == 0:
                    ad.on_downhole(rnd.randint(0, 15), rnd.randint(0, 15), rnd.randint(0, 3), rnd.randint(0, 3),
                                   rnd.randint(0, 3), rnd.randint(0, 3))
            for _ in range(SPS):
                depth += R
                if depth > depth_max:     # depth stays within the rig's (one backwards window)
                    depth -= depth_max
                ad.sample(W, T, N, depth // 10000)
            ad.tick(tl, ad.rec_wob, ad.rec_rpm)
            seen.add(ad.mse)
            hold_k = max(hold_k, ad.hold_k)
            big = max(big, ad.mse)
        assert ad.searches >= 1
        if scen < 2:          # the hold's regression ran over full rings of windows at MSE above 5 GPa
            assert hold_k > a["hold_n"] and big > 5 * 10 ** 6, (hold_k, big)
        elif scen == 2:
            assert len(seen) > 5, seen
        elif scen == 3:       # random inputs: many windows judged
            assert len(seen) > 50, len(seen)
        else:                 # random downhole results: restarted over and over
            assert ad.searches > 20 and ad.dh_state == A.DH_FRESH, ad.searches
    assert chk.hits == {}, "intermediates beyond 2**30 at (file:line -> largest |value|): %r" % chk.hits


# ================================================================= 2. step logic
def DECREASING(W, N):
    """MSE 8 % lower at each 20 N step up, independent of RPM."""
    return 1.2e5 * 0.92 ** ((W - 1000) / 200)


def lab_search(fn, w0=1000, r0=6000, ticks=200, **over):
    ad, _ = make("lab", **over)
    rig = SimRig(ad, lab_shaped(fn), LAB_TL)
    ad.begin(w0, r0)
    rig.run(ticks)
    return ad, rig


def wob_part(rig):
    return [r for r in rig.log if r.phase == A.PH_WOB]


def test_lower_mse_keeps_the_level_and_steps_again_the_same_way_to_the_envelope_edge():
    """MSE 8 % lower at each step up: every level is kept, each step measured over one
    dwell (2 s settling + 2 s window), up to the envelope's top: reason ENVELOPE."""
    ad, rig = lab_search(DECREASING, ticks=60)
    wl = [r for r in rig.log if r.phase == A.PH_WOB]
    assert levels(rig.log)[:10] == [1000, 1200, 1400, 1600, 1800, 2000, 2200, 2400, 2600, 2800]
    assert runs(rig.log[:40], "W") == [(w, 4) for w in range(1000, 2801, 200)]
    assert all(r.rec_wob >= p.rec_wob for p, r in zip(rig.log, rig.log[1:]))     # never back down
    end = rig.log[len(wl)]                   # the tick that ended the WOB search
    assert end.phase == A.PH_RPM and end.reason == A.R_ENVELOPE and end.rec_wob == 2800
    assert end.steps == 0 and ad.founder_wob == 0
    # each window's MSE is the firmware formula of what the plant produced at that level
    for r in rig.log[:40]:
        if (r.t + 1) % 4 == 0:
            T, rop = lab_shaped(DECREASING)(r.W, r.N)
            assert r.mse == A.mse_kpa(r.W, int(round(T)), r.N, rop, ad.k)


def test_lower_mse_going_down_keeps_going_down():
    """First step up is worse -> reverse; then each step down is better until the
    next one is worse: back to the best level, stop (no special reason)."""
    ad, rig = lab_search(lambda W, N: 1.0e5 * (1 + 0.1 * abs(W - 600) / 200), ticks=60)
    wl = wob_part(rig)
    assert levels(wl) == [1000, 1200, 800, 600, 400]
    end = rig.log[len(wl)]
    assert end.phase == A.PH_RPM and end.rec_wob == 600 and end.reason == A.R_START
    assert all(r.rec_wob == 600 for r in rig.log[len(wl):])


def test_unchanged_going_up_keeps_the_larger_and_goes_on():
    """MSE independent of RPM: in the RPM search each step up is 'unchanged', kept
    (prefer the larger), to the top; the same for WOB with an MSE flat within 1 %."""
    ad, rig = lab_search(lambda W, N: 1.0e5 * (1 + 0.1 * abs(W - 1000) / 200), ticks=100)
    wl = wob_part(rig)
    assert levels(wl) == [1000, 1200, 800]          # the WOB optimum is the start (see the next test)
    rl = [r for r in rig.log if r.phase == A.PH_RPM]
    assert levels(rl, "rec_rpm") == list(range(6000, 12001, 1000))
    end = rig.log[len(wl) + len(rl)]
    assert end.phase == A.PH_HOLD and end.reason == A.R_ENVELOPE and end.rec_rpm == 12000
    # the same with WOB: flat MSE (within 1 %) from 1000 up -> all the way to 2800
    ad, rig = lab_search(lambda W, N: 1.0e5 * (1 + 0.0025 * ((W // 200) % 3)), ticks=60)
    assert levels(wob_part(rig)) == list(range(1000, 2801, 200))


def test_unchanged_going_down_goes_back_up_and_stops():
    ad, rig = lab_search(lambda W, N: 1.0e5 if W <= 1000 else 1.1e5, ticks=40)
    wl = wob_part(rig)
    assert levels(wl) == [1000, 1200, 800]
    end = rig.log[len(wl)]
    assert end.phase == A.PH_RPM and end.rec_wob == 1000 and end.reason == A.R_START


def test_higher_after_the_first_step_up_reverses_and_later_goes_back_to_base_and_stops():
    # WOB: 1000 -> 1200 -> 1400 better, 1600 worse: back to 1400, stop (no founder: ROP linear)
    ad, rig = lab_search(lambda W, N: 1.0e5 * (1 + 0.1 * abs(W - 1400) / 200), ticks=60)
    wl = wob_part(rig)
    assert levels(wl) == [1000, 1200, 1400, 1600]
    end = rig.log[len(wl)]
    assert end.phase == A.PH_RPM and end.rec_wob == 1400 and end.reason == A.R_START
    assert ad.founder_wob == 0
    # RPM: the first step up worse -> try down (better, better, envelope edge at 300 rpm)
    ad, rig = lab_search(lambda W, N: 0.8e5 * (1 + 0.1 * abs(W - 1000) / 200) * (1 + 0.1 * (N - 3000) / 1000),
                         ticks=100)
    rl = [r for r in rig.log if r.phase == A.PH_RPM]
    assert levels(rl, "rec_rpm") == [6000, 7000, 5000, 4000, 3000]
    assert ad.phase == A.PH_HOLD and ad.rec_rpm == 3000 and ad.reason == A.R_ENVELOPE
    # RPM: better twice, then worse: back to 800 rpm, stop
    ad, rig = lab_search(lambda W, N: 1.0e5 * (1 + 0.1 * abs(W - 1000) / 200) * (1 + 0.1 * abs(N - 8000) / 1000),
                         ticks=100)
    rl = [r for r in rig.log if r.phase == A.PH_RPM]
    assert levels(rl, "rec_rpm") == [6000, 7000, 8000, 9000]
    assert ad.phase == A.PH_HOLD and ad.rec_rpm == 8000 and ad.reason == A.R_START


def test_search_starting_at_the_envelope_edge_steps_the_other_way_first():
    ad, rig = lab_search(DECREASING, w0=2800, ticks=40)
    wl = wob_part(rig)
    assert levels(wl) == [2800, 2600]                # no step up possible; 2600 is worse
    assert rig.log[len(wl)].rec_wob == 2800 and rig.log[len(wl)].phase == A.PH_RPM


def test_max_steps_stops_each_search():
    """max_steps (set with the RPM envelope command) = 3: three kept steps of WOB, then
    three of RPM, each ending with reason MAX_STEPS."""
    ad, _ = make("lab")
    assert ad.set_rpm_env(3000, 12000, 1000, 4, 3)
    rig = SimRig(ad, lab_shaped(DECREASING), LAB_TL)
    ad.begin(1000, 6000)
    rig.run(60)
    wl = wob_part(rig)
    assert levels(wl) == [1000, 1200, 1400, 1600]
    assert rig.log[len(wl)].reason == A.R_MAX_STEPS and rig.log[len(wl)].rec_wob == 1600
    rl = [r for r in rig.log if r.phase == A.PH_RPM]
    assert levels(rl, "rec_rpm") == [6000, 7000, 8000, 9000]
    assert ad.phase == A.PH_HOLD and ad.reason == A.R_MAX_STEPS and ad.rec_rpm == 9000


def test_phase_sequence_wob_search_then_rpm_search_then_hold():
    ad, rig = lab_search(lambda W, N: 1.0e5 * (1 + 0.1 * abs(W - 1400) / 200) * (1 + 0.1 * abs(N - 8000) / 1000),
                         ticks=200)
    assert [p for p, _ in runs(rig.log, "phase")] == [A.PH_WOB, A.PH_RPM, A.PH_HOLD]
    for r in rig.log:
        if r.phase == A.PH_WOB:
            assert r.rec_rpm == 6000                 # one parameter at a time
        elif r.phase == A.PH_RPM:
            assert r.rec_wob == 1400
        else:
            assert (r.rec_wob, r.rec_rpm) == (1400, 8000)
    assert ad.searches == 1 and ad.restarts == 0
    assert ad.mse_pred > 0 and ad.mse_band > 0       # the hold's prediction interval is running


# ================================================================= 3. founder point
@pytest.mark.parametrize("rig", ["lab", "field"])
def test_founder_point_ends_the_wob_search_at_the_founder_wob(rig):
    """ROP flattens (slope x0.1) above the founder WOB (200 N lab, 120 kN field): the
    first step past it is rejected, the WOB returns to the founder level: FOUNDER."""
    if rig == "lab":
        ad, cfg = make("lab")
        wf, start, tl = 2000, (1000, 6000), LAB_TL
        plant = lab_detournay(wf)
    else:
        ad, cfg = make("field")
        wf, start, tl = 1200000, (600000, 1200), 3500000
        plant = field_detournay(wf)
    step = cfg["autodrill"]["wob_step_dn"]
    sim = SimRig(ad, plant, tl, tq_noise=0.02, seed=11)
    ad.begin(*start)
    end = sim.until(lambda r: r.phase != A.PH_WOB, 400)
    assert end.reason == A.R_FOUNDER and ad.founder_wob == wf and end.rec_wob == wf
    wl = wob_part(sim)
    assert levels(wl) == list(range(start[0], wf + step + 1, step))
    assert max(r.rec_wob for r in sim.log[len(wl):]) == wf
    sim.run(40 * cfg["autodrill"]["dwell_s"])
    assert ad.founder_wob == wf and max(r.rec_wob for r in sim.log[len(wl):]) == wf


@pytest.mark.parametrize("rig", ["lab", "field"])
def test_linear_plant_never_reports_a_founder(rig):
    """ROP linear in WOB over the whole envelope (and depth quantised to 0.1 mm, torque
    noise): the WOB search goes to the envelope's top, no founder point."""
    for seed in (1, 2, 3):
        if rig == "lab":
            ad, cfg = make("lab")
            sim = SimRig(ad, lab_detournay(None), LAB_TL, tq_noise=0.02, seed=seed)
            ad.begin(1000, 6000)
        else:
            ad, cfg = make("field")
            sim = SimRig(ad, field_detournay(None), 3500000, tq_noise=0.02, seed=seed)
            ad.begin(700000, 1200)              # 11 steps to the top (12 would end on MAX_STEPS)
        end = sim.until(lambda r: r.phase != A.PH_WOB, 600)
        assert end.reason == A.R_ENVELOPE and end.rec_wob == cfg["autodrill"]["wob_max_dn"]
        assert ad.founder_wob == 0 and all(r.reason != A.R_FOUNDER for r in sim.log)


def test_founder_between_grid_levels_stops_at_the_last_level_before_the_flat_slope():
    """Founder at 210 N, between the 200 N and 220 N levels: the step 200->220 N is half
    linear, 220->240 N is flat: the search stops at 220 N, the step below the first
    flat step.  (Torque rises slowly here, so the MSE alone would not stop at 220 N.)"""
    ad, _ = make("lab")
    sim = SimRig(ad, lab_detournay(2100, flat=0.05, t0=100.0, a=0.04), LAB_TL)
    ad.begin(1000, 6000)
    end = sim.until(lambda r: r.phase != A.PH_WOB, 400)
    assert end.reason == A.R_FOUNDER and ad.founder_wob == 2200 and end.rec_wob == 2200
    assert levels(wob_part(sim))[-1] == 2400


# ================================================================= 4. torque near the limit
def test_torque_near_the_limit_backs_off_one_step_in_the_wob_search():
    """Torque 0.2 + 0.001 N·m per 0.1 N: above 0.92 x 2.8 N·m from 240 N.  The 240 N
    level lasts one tick (its window is never kept), WOB goes back to 220 N, which is
    the ceiling for the rest of the search."""
    ad, _ = make("lab")
    sim = SimRig(ad, lab_detournay(None, a=0.1), LAB_TL)
    ad.begin(1000, 6000)
    end = sim.until(lambda r: r.phase != A.PH_WOB, 400)
    assert end.reason == A.R_TORQUE and end.phase == A.PH_RPM and end.rec_wob == 2200
    assert runs(sim.log, "W")[-2:] == [(2200, 4), (2400, 1)]
    assert ad.mitigating & (1 << A.MIT_TORQUE) and ad.w_hi == 2200
    sim.run(150)
    assert ad.phase == A.PH_HOLD
    assert max(r.rec_wob for r in sim.log[len(wob_part(sim)):]) == 2200
    assert max(r.T for r in sim.log[len(wob_part(sim)) + 1:]) < LAB_NEAR


def test_torque_near_the_limit_in_the_rpm_search_backs_wob_off_and_keeps_the_ceiling():
    """Torque rising with RPM (and ROP faster than RPM, so the MSE still favours the
    higher RPM): during the RPM search each time the torque passes 92 % of the limit
    the WOB goes one step down (reason TORQUE, still RPM search); the WOB never rises
    again."""
    ad, _ = make("lab")
    sim = SimRig(ad, lab_detournay(None, t0=0.0, a=0.06, b=0.012, n_exp=1.5), LAB_TL)
    ad.begin(1000, 6000)
    sim.until(lambda r: r.phase == A.PH_RPM, 400)
    assert ad.rec_wob == 2800 and ad.reason == A.R_ENVELOPE
    sim.until(lambda r: r.phase == A.PH_HOLD, 600)
    rl = [r for r in sim.log if r.phase == A.PH_RPM]
    backoffs = [(p.rec_wob, r.rec_wob) for p, r in zip(rl, rl[1:]) if r.rec_wob != p.rec_wob]
    assert backoffs and all(b == a - 200 for a, b in backoffs)
    assert any(r.reason == A.R_TORQUE and r.phase == A.PH_RPM for r in rl)
    assert all(r.rec_wob >= n.rec_wob for r, n in zip(rl, rl[1:]))
    sim.run(100)
    after = sim.log[sim.log.index(rl[-1]) + 1:]
    assert all(r.rec_wob == ad.rec_wob <= backoffs[-1][1] for r in after)
    # the RPM search went on to the top, the torque staying below the threshold in the hold
    assert ad.rec_rpm == 12000 and max(r.T for r in after[1:]) < LAB_NEAR


def test_torque_near_the_limit_in_the_hold_and_in_advisory_mode():
    """In the hold a lower torque limit backs WOB off one step (reason TORQUE, still
    hold); with fresh downhole results a whirl (which raises WOB) cannot lift it above
    that ceiling.  In advisory mode the back-off is recommended although the driller's
    set points are not the recommendation."""
    ad, _ = make("lab", use_dh=1)
    dh = {"frame": NO_DH}
    sim = SimRig(ad, lab_detournay(None), LAB_TL, dh=lambda t: dh["frame"])
    ad.begin(1000, 6000)
    sim.until(lambda r: r.phase == A.PH_HOLD, 600)
    sim.run(12)
    assert (ad.rec_wob, ad.rec_rpm) == (2800, 12000)       # 2.44 N·m, below 0.92 x 2.8
    sim.tl = 250                                            # now above 0.92 x 2.5 = 2.3 N·m
    r = sim.second()
    assert r.phase == A.PH_HOLD and r.reason == A.R_TORQUE and r.rec_wob == 2600 and ad.w_hi == 2600
    sim.run(20)
    assert all(x.rec_wob == 2600 for x in sim.log[-20:])   # 2.28 N·m: one step was enough
    dh["frame"] = (A.FORM_UNKNOWN, 0, 0, 2, 0, 0)           # severe whirl: + WOB, - RPM
    r = sim.second()
    wh_w, wh_r = fw("lab")["autodrill"]["mitigation"][A.MIT_WHIRL]
    assert r.phase == A.PH_MITIGATE and r.reason == A.R_DYS and wh_w > 0 > wh_r
    assert r.rec_wob == 2600 and r.rec_rpm == 12000 + 2 * wh_r   # the RPM moved, the WOB held its ceiling
    dh["frame"] = NO_DH
    sim.run(60)
    assert max(x.rec_wob for x in sim.log[-61:]) == 2600
    # advisory: the driller keeps 260 N / 1200 rpm (2.28 N·m); a lower limit still backs off
    ad2, _ = make("lab", mode=A.MODE_ADVISORY)
    sim2 = SimRig(ad2, lab_detournay(None), 240)
    ad2.begin(2600, 12000)
    sim2.wob_sp, sim2.rpm_sp = 2600, 12000
    r = sim2.second()
    assert r.reason == A.R_TORQUE and r.rec_wob == 2400 and r.mode == A.MODE_ADVISORY


def test_torque_backoff_waits_settle_before_the_next_one():
    """After a back-off the WOB loop gets time to bring the torque down: the check is
    skipped for settle_s + 1 ticks, so a torque that stays high backs off once every
    settle_s + 2 ticks (lab: 4 s), not every tick."""
    ad, cfg = make("lab")
    period = cfg["autodrill"]["settle_s"] + 2
    sim = SimRig(ad, lambda W, N: (300.0, 1500.0), LAB_TL)       # torque never comes down
    ad.begin(2000, 6000)
    sim.run(3 * period)
    assert [r.rec_wob for r in sim.log] == [1800] * period + [1600] * period + [1400] * period
    assert all(r.reason == A.R_TORQUE for r in sim.log)


def test_torque_backoff_judges_the_torque_the_set_point_will_leave():
    """Bit torque goes as WOB, so a second whose mean WOB overshoots the set point (the
    bit entering a harder layer while the block still lowers) is judged at the set
    point: 2.63 N·m at 310 N over a 260 N set point is 2.21 N·m there - no back-off.
    The same torque at the set point backs off.  A WOB under its set point (ROP
    limiter, off bottom) is never scaled up: 1.6 N·m at 120 N stays 1.6 N·m (3.5 N·m
    scaled up).  The scale is bounded at 3/4: 3.6 N·m at twice the set point is
    judged as 2.7 N·m, not 1.8 N·m, and backs off."""
    tq = LAB_TL * 94 // 100                          # 2.63 N·m: above 0.92 of the limit
    low = LAB_TL * 57 // 100                         # 1.60 N·m: below it, but not x 2600/1200
    big = LAB_TL * 130 // 100                        # 3.64 N·m
    assert tq * 2600 // 3100 < LAB_NEAR < tq and low < LAB_NEAR < low * 2600 // 1200
    assert big // 2 < LAB_NEAR < big * 3 // 4
    for W, T, backs_off in ((3100, tq, False), (2600, tq, True), (1200, tq, True), (1200, low, False),
                            (5200, big, True)):
        ad, _ = make()
        ad.begin(2600, 12000)
        _second(ad, W, T, 12000, 10, False)
        assert (ad.reason == A.R_TORQUE) is backs_off, (W, T)
        assert ad.rec_wob == (2400 if backs_off else 2600) and ad.w_hi == (2400 if backs_off else 2800)
    # the scaling itself (a Q14 ratio, floored): within 2**-13 of the exact value at lab
    # and field scale (WOBs halved below 2**15 first)
    for t, w, sp in ((tq, 3100, 2600), (3_000_000, 2_400_000, 2_000_000), (40_000, 65_535, 65_534)):
        exact = t * sp / w
        assert abs(A._tq_at_sp(t, w, sp) - exact) <= exact * 2 ** -13 + 1, (t, w, sp)
    assert A._tq_at_sp(tq, 0, 2600) == tq and A._tq_at_sp(tq, 3100, 0) == tq


def test_mse_differences_within_the_depth_resolution_count_as_unchanged():
    """MSE 10 % higher at each 20 N step up (the optimum is the envelope's bottom).
    At 3 mm/s a 2 s window drills 60 LSB of depth (1.7 % resolution): the first step
    up is worse, and the search follows the MSE down to 40 N.  At 0.3 mm/s it drills
    6 LSB, and quantisation alone can make 17 % of difference: the first 10 % is not a
    measurement, so the step up is kept (prefer the larger).  The next step is 21 %
    above the best level of the search, past its tolerance: back to 120 N and stop.
    Judged against the last level only, each 10 % step would pass and the search
    would climb to 280 N at 2.4 times the best MSE."""
    def plant(rop):
        return shaped(lambda W, N: 3.0e4 * 1.1 ** ((W - 1000) / 200), rop_of=lambda W, N: rop)

    for rop, expect, final in ((3000, [1000, 1200, 800, 600, 400], 400), (300, [1000, 1200, 1400], 1200)):
        ad, _ = make("lab")
        sim = SimRig(ad, plant(rop), LAB_TL)
        ad.begin(1000, 6000)
        end = sim.until(lambda r: r.phase != A.PH_WOB, 200)
        assert levels(wob_part(sim)) == expect, rop
        assert end.rec_wob == final and ad.best_mse > 0, rop


def test_a_step_down_that_drills_faster_voids_the_comparison_and_retests_upwards():
    """The search starts at the top WOB (280 N) in hard rock and steps down; the bit
    enters a soft rock with the 260 N step.  Its MSE is far lower, but the rock's, not
    the step's: 260 N drilled six times faster than 280 N, which a lower WOB never
    does.  The comparison is void, the 260 N window (soft rock) becomes the base, and
    the step up to 280 N - the better level in the soft rock too - is kept.  Without
    the rule the search keeps 260 N, steps on to 240 N (worse in the soft rock) and
    stops at 260 N.  A step down that drills 10 % faster (one LSB of depth in the
    window, within the resolution) is not a softer rock: nothing is voided, and
    neither with no change of rock."""
    rock = {"rop": 500, "mse": 2.0e5}
    plant = shaped(lambda W, N: rock["mse"] * 1.1 ** (-(W - 1000) / 200),   # 10 % lower per step up
                   rop_of=lambda W, N: rock["rop"])

    for change in ((3000, 3.0e4), (550, 2.0e5), None):
        rock.update(rop=500, mse=2.0e5)
        ad, _ = make("lab")
        sim = SimRig(ad, plant, LAB_TL)
        ad.begin(2800, 6000)
        for _ in range(60):
            if change and sim.t == 4:            # the first tick at 260 N
                rock.update(rop=change[0], mse=change[1])
            sim.second()
        wl = levels(wob_part(sim))
        if change and change[0] == 3000:
            assert wl == [2800, 2600, 2800] and ad.voids == 1, (wl, ad.voids)
            assert ad.rec_wob == 2800 and ad.phase != A.PH_WOB
        else:
            assert wl == [2800, 2600] and ad.voids == 0 and ad.rec_wob == 2800, (change, wl, ad.voids)


def test_a_second_void_in_one_parameter_search_is_not_allowed():
    """Where the rule's assumption fails - balling past the founder point, ROP falling
    4 % per 20 N step up while MSE rises 15 % - every step down drills faster.  One
    comparison is voided, and the search then follows the MSE down as usual, ending
    by max_steps, instead of ping-ponging between levels."""
    plant = shaped(lambda W, N: 4.0e4 * 1.15 ** ((W - 2800) / 200),
                   rop_of=lambda W, N: 2000 * (1 - 0.04 * (W - 400) / 200))
    ad, _ = make("lab")
    sim = SimRig(ad, plant, LAB_TL)
    ad.begin(2800, 6000)
    end = sim.until(lambda r: r.phase != A.PH_WOB, 400)
    wl = levels(wob_part(sim))
    assert ad.voids == 1 and wl[:4] == [2800, 2600, 2400, 2600], (wl, ad.voids)
    assert all(b < a for a, b in zip(wl[3:], wl[4:])), wl      # then only down
    assert end.reason == A.R_MAX_STEPS and end.rec_wob == wl[-1] <= 800


# ================================================================= 5. change detection in the hold
S0 = 0.977          # plant scale: ROP not a round number, so the 0.1 mm depth quantisation shows


def hold_plant(rig, scale=1.0):
    return lab_detournay(2000, S0 * scale) if rig == "lab" else field_detournay(1200000, S0 * scale)


def _to_hold(rig, seed, wobble=0.02):
    """Search to the hold with realistic noise: depth quantised to 0.1 mm, +-2 % torque
    noise per sample, +-``wobble`` per second on torque and ROP."""
    ad, cfg = make(rig)
    box = {"plant": hold_plant(rig)}
    tl = LAB_TL if rig == "lab" else 3500000
    sim = SimRig(ad, lambda W, N: box["plant"](W, N), tl, tq_noise=0.02, seed=seed, wobble=wobble)
    ad.begin(*((1000, 6000) if rig == "lab" else (600000, 1200)))
    sim.until(lambda r: r.phase == A.PH_HOLD, 2000)
    return ad, cfg, sim, box


@pytest.mark.parametrize("rig", ["lab", "field"])
def test_harder_rock_in_the_hold_restarts_the_search_within_a_few_windows(rig):
    ad, cfg, sim, box = _to_hold(rig, seed=4)
    dwell = cfg["autodrill"]["dwell_s"]
    sim.run(6 * dwell)
    assert ad.phase == A.PH_HOLD and ad.restarts == 0
    held = (ad.rec_wob, ad.rec_rpm)
    box["plant"] = hold_plant(rig, 0.5)              # a harder rock: ROP halves, MSE about doubles
    t0 = sim.t
    r = sim.until(lambda r: r.phase != A.PH_HOLD, 6 * dwell)
    assert r.reason == A.R_MSE and r.phase == A.PH_WOB and ad.restarts == 1 and ad.searches == 2
    assert r.t - t0 < 3 * dwell                     # out_n = 2 windows outside the interval
    assert (r.rec_wob, r.rec_rpm) == held           # the new search starts where the hold was
    assert ad.mse_pred == 0 and ad.mse_band == 0


@pytest.mark.parametrize("rig,seed", [("lab", 1), ("lab", 2), ("lab", 3), ("field", 1), ("field", 2)])
def test_steady_hold_with_noise_does_not_restart_for_five_minutes(rig, seed):
    """Depth quantised to 0.1 mm (lab: +-50 µm/s of ROP over a 2 s window), +-2 % torque
    noise on every sample and +-2 % per second on torque and ROP: 300 s of hold, no
    restart; the prediction follows the MSE."""
    ad, cfg, sim, _ = _to_hold(rig, seed)
    t0 = sim.t
    sim.run(300)
    hold = sim.log[t0:]
    assert all(r.phase == A.PH_HOLD for r in hold) and ad.restarts == 0 and ad.searches == 1
    judged = [r.mse for r in hold if (r.t - t0 + 1) % cfg["autodrill"]["dwell_s"] == 0]
    mean = sum(judged) / len(judged)
    spread = (sum((m - mean) ** 2 for m in judged) / len(judged)) ** 0.5 / mean
    assert 0.003 < spread < 0.05, spread             # the noise is there, and it is realistic
    assert abs(ad.mse_pred - mean) < 0.1 * mean
    band_min = cfg["autodrill"]["band_min_q8"] / 256
    assert ad.mse_band >= 0.95 * band_min * ad.hold_ref


def test_slow_drift_in_the_hold_is_followed_by_the_regression_line():
    """Bit wear: ROP falling 1 % per window.  The least-squares line follows it: no
    restart for 30 windows, although the MSE ends up more than 25 % above the first hold
    window (band_min is 15 %)."""
    ad, cfg, sim, box = _to_hold("lab", seed=7)
    first = ad.hold_ref if ad.hold_k else None
    for k in range(30):
        box["plant"] = hold_plant("lab", 0.99 ** k)
        sim.run(4)
        first = first or ad.hold_ref
    assert ad.phase == A.PH_HOLD and ad.restarts == 0
    assert ad.mse > 1.25 * first


# ================================================================= 6. mitigation
def V_SHAPE(W, N):
    """MSE with its minimum at 160 N, 800 rpm (+10 % per step away in either)."""
    return 0.9e5 * (1 + 0.1 * abs(W - 1600) / 200) * (1 + 0.1 * abs(N - 8000) / 1000)


def at_hold(over=None):
    """Lab rig with fresh, empty downhole results every second (``box["f"]``), searched
    to the hold at 160 N / 800 rpm (past the start-up guard on dysfunction reports)."""
    ad, cfg = make("lab", use_dh=1, **(over or {}))
    box = {"f": NO_DH}
    sim = SimRig(ad, lab_shaped(V_SHAPE), LAB_TL, dh=lambda t: box["f"])
    ad.begin(1600, 8000)
    sim.until(lambda r: r.phase == A.PH_HOLD, 200)
    sim.run(8)
    assert (ad.rec_wob, ad.rec_rpm, ad.phase, ad.dh_state) == (1600, 8000, A.PH_HOLD, A.DH_FRESH)
    assert levels(sim.log) == [1600, 1800, 1400, 1600] and ad.mitigating == 0
    return ad, sim, box


def deliver(sim, box, frames):
    """One tick per frame; returns their log rows."""
    for f in frames:
        box["f"] = f
        sim.second()
    return sim.log[-len(frames):]


def sev(row, level):
    """A fresh DownholeResult with one severity (row MIT_*) at ``level``."""
    f = [A.FORM_UNKNOWN, 0, 0, 0, 0, 0]
    f[2 + row] = level
    return tuple(f)


def lab_mitigation():
    return fw("lab")["autodrill"]["mitigation"]


@pytest.mark.parametrize("level", [1, 2])
def test_each_mitigation_rule(level):
    """The mitigation table, per severity level, acted on at the first tick with a
    fresh result: stick-slip raises RPM / lowers WOB, whirl raises WOB / lowers RPM,
    bit bounce lowers WOB and changes RPM; phase MITIGATE, reason DYS, the rule's bit."""
    mt = lab_mitigation()
    (ss_w, ss_r), (wh_w, wh_r), (bo_w, bo_r) = mt[:3]
    assert ss_w < 0 < ss_r and wh_r < 0 < wh_w and bo_w < 0 and bo_r != 0     # the table's directions
    for row in (A.MIT_STICK_SLIP, A.MIT_WHIRL, A.MIT_BOUNCE):
        ad, sim, box = at_hold()
        r, = deliver(sim, box, [sev(row, level)])
        assert (r.rec_wob, r.rec_rpm) == (1600 + level * mt[row][0], 8000 + level * mt[row][1]), row
        assert r.phase == A.PH_MITIGATE and r.reason == A.R_DYS and r.mitigating == 1 << row
        assert r.dh == A.DH_FRESH


def test_severe_acts_twice_as_much_as_mild_and_the_table_sets_the_sizes():
    mt = lab_mitigation()
    for row in range(3):
        moves = []
        for level in (1, 2):
            ad, sim, box = at_hold()
            deliver(sim, box, [sev(row, level)])
            moves.append((ad.rec_wob - 1600, ad.rec_rpm - 8000))
        assert moves[0] == tuple(mt[row]) and moves[1] == (2 * mt[row][0], 2 * mt[row][1]), row
        assert moves[0] != (0, 0)
    # another table: the moves follow it
    ad, sim, box = at_hold({"mitigation": [[-100, 300], [0, 0], [0, 0], [0, 0]]})
    deliver(sim, box, [sev(A.MIT_STICK_SLIP, 2)])
    assert (ad.rec_wob, ad.rec_rpm) == (1400, 8600)


def test_mitigation_priority_shocks_and_what_does_nothing():
    """Stick-slip first, then whirl, then bounce; lateral shocks alone get the whirl row
    (per level), with another dysfunction that one's row; severity 3 (unknown) changes
    nothing: the run is identical to one with empty results."""
    mt = lab_mitigation()
    for frame, row, level in (((15, 0, 1, 2, 2, 0), A.MIT_STICK_SLIP, 1), ((15, 0, 0, 1, 2, 2), A.MIT_WHIRL, 1),
                              ((15, 0, 0, 0, 2, 1), A.MIT_BOUNCE, 2), ((15, 0, 0, 0, 0, 1), A.MIT_WHIRL, 1),
                              ((15, 0, 0, 0, 0, 2), A.MIT_WHIRL, 2), ((15, 0, 3, 3, 0, 2), A.MIT_WHIRL, 2),
                              ((15, 0, 3, 0, 1, 0), A.MIT_BOUNCE, 1)):
        ad, sim, box = at_hold()
        r, = deliver(sim, box, [frame])
        assert r.mitigating == 1 << row and r.reason == A.R_DYS, frame
        assert (r.rec_wob, r.rec_rpm) == (1600 + level * mt[row][0], 8000 + level * mt[row][1]), frame
    ref_ad, ref, rbox = at_hold()
    base = [(r.rec_wob, r.rec_rpm, r.phase, r.reason) for r in deliver(ref, rbox, [NO_DH] * 60)]
    for frame in ((15, 0, 3, 3, 3, 0), (15, 0, 3, 3, 3, 3), (15, 0, 0, 0, 0, 3)):
        ad, sim, box = at_hold()
        got = [(r.rec_wob, r.rec_rpm, r.phase, r.reason) for r in deliver(sim, box, [frame] * 60)]
        assert got == base, frame
        assert ad.mitigating == 0 and ad.dh_state == A.DH_FRESH


def test_reports_during_the_start_up_guard_are_not_acted_on():
    """The tag transient: dysfunction reports in the first settle_s + mit_wait_s ticks
    after drilling starts are ignored; the first report after them is acted on."""
    a = fw("lab")["autodrill"]
    guard = a["settle_s"] + a["mit_wait_s"]
    ad, _ = make("lab", use_dh=1)
    box = {"f": sev(A.MIT_WHIRL, 2)}
    sim = SimRig(ad, lab_shaped(V_SHAPE), LAB_TL, dh=lambda t: box["f"])
    ad.begin(1600, 8000)
    sim.run(guard)
    assert ad.mitigating == 0 and all(r.phase == A.PH_WOB for r in sim.log)
    r = sim.second()
    assert r.phase == A.PH_MITIGATE and r.reason == A.R_DYS and r.mitigating == 1 << A.MIT_WHIRL


def test_narrowed_bounds_are_respected_afterwards():
    """An action's new levels bound what follows (until a restart): after stick-slip
    (-20 N, +100 rpm) the lowered WOB is the ceiling and the raised RPM the floor, so
    a whirl (+WOB, -RPM) moves neither back; after a whirl the raised WOB is the floor
    and the lowered RPM the ceiling, so a bounce cannot lower WOB below it (its RPM cut
    is allowed)."""
    mt = lab_mitigation()
    ad, sim, box = at_hold()
    r, = deliver(sim, box, [sev(A.MIT_STICK_SLIP, 1)])
    w1, r1 = 1600 + mt[0][0], 8000 + mt[0][1]
    assert (r.rec_wob, r.rec_rpm) == (w1, r1) and (ad.w_hi, ad.r_lo) == (w1, r1)
    rows = deliver(sim, box, [NO_DH] * 8 + [sev(A.MIT_WHIRL, 2)] + [NO_DH] * 80)
    r = rows[8]
    assert r.reason == A.R_DYS and r.mitigating & (1 << A.MIT_WHIRL)
    assert (r.rec_wob, r.rec_rpm) == (w1, r1)                # both moves blocked by the new bounds
    assert all(x.rec_wob <= w1 and x.rec_rpm >= r1 for x in rows)
    assert ad.phase == A.PH_HOLD and ad.restarts == 0
    ad, sim, box = at_hold()
    rows = deliver(sim, box, [sev(A.MIT_WHIRL, 1)] + [NO_DH] * 8 + [sev(A.MIT_BOUNCE, 1)] + [NO_DH] * 60)
    w1, r1 = 1600 + mt[1][0], 8000 + mt[1][1]
    assert (rows[0].rec_wob, rows[0].rec_rpm) == (w1, r1)
    assert rows[9].reason == A.R_DYS and (rows[9].rec_wob, rows[9].rec_rpm) == (w1, r1 + mt[2][1])
    assert all(x.rec_wob >= w1 and x.rec_rpm <= r1 for x in rows)


def test_torque_backoff_is_not_blocked_by_a_mitigation_floor():
    """A whirl raised WOB, which became the WOB floor; torque near the limit afterwards
    (here a lower torque limit) must still back WOB off one step: the torque check acts
    in every phase; the floor only keeps the optimiser out of the whirl."""
    ad, sim, box = at_hold()
    deliver(sim, box, [sev(A.MIT_WHIRL, 1)] + [NO_DH] * 20)
    w1 = 1600 + lab_mitigation()[1][0]
    assert ad.rec_wob == w1 == ad.w_lo and ad.phase == A.PH_HOLD
    T = sim.log[-1].T
    sim.tl = int(T * 256 / NEAR_Q8) - 5           # the torque now just above 92 % of the limit
    r = sim.second()
    assert r.reason == A.R_TORQUE and r.rec_wob == w1 - 200 and ad.w_hi == w1 - 200
    sim.run(30)
    assert all(x.rec_wob == w1 - 200 for x in sim.log[-30:])
    assert max(x.T for x in sim.log[-29:]) < sim.tl * NEAR_Q8 / 256


def test_torque_ceiling_survives_the_downhole_going_stale_and_a_formation_restart_clears_it():
    """The torque ceiling belongs to the search: the downhole going stale drops the
    formation's row and the mitigation bounds, not the ceiling, so a whirl reported
    when results come back cannot lift WOB above it.  A new formation is a new search:
    its row's start WOB applies again."""
    ad, _ = make("lab", use_dh=1)
    box = {"f": NO_DH}
    sim = SimRig(ad, lab_detournay(None), LAB_TL, dh=lambda t: box["f"])
    ad.begin(1000, 6000)
    sim.until(lambda r: r.phase == A.PH_HOLD, 600)
    assert (ad.rec_wob, ad.rec_rpm) == (2800, 12000)       # 2.44 N·m
    sim.tl = 250                                            # threshold 2.30 N·m: 260 N (2.28 N·m) is below
    r, = deliver(sim, box, [NO_DH])
    assert r.reason == A.R_TORQUE and r.rec_wob == 2600 and ad.w_hi == 2600
    stale = fw("lab")["autodrill"]["stale_s"]
    rows = deliver(sim, box, [None] * (stale + 2))
    assert rows[-1].dh == A.DH_STALE and all(x.rec_wob == 2600 for x in rows)
    rows = deliver(sim, box, [sev(A.MIT_WHIRL, 1)] + [NO_DH] * 30)
    assert rows[0].reason == A.R_DYS and rows[0].dh == A.DH_FRESH and rows[0].mitigating & (1 << A.MIT_WHIRL)
    assert max(x.rec_wob for x in rows) == 2600
    row = fw("lab")["autodrill"]["formations"][GRANITE]
    rows = deliver(sim, box, [(GRANITE, 15, 0, 0, 0, 0)] * 2)
    assert rows[-1].reason == A.R_FORMATION and rows[-1].rec_wob == row[0] > 2600 and ad.w_hi == row[2]


def test_a_persisting_dysfunction_acts_again_after_mit_wait():
    """The same mild stick-slip reported every second: one action, then mit_wait_s
    ticks (uplink latency plus settling) before the next; cleared -> hold at the last
    levels."""
    wait = fw("lab")["autodrill"]["mit_wait_s"]
    dw, dr = lab_mitigation()[0]
    p = wait + 1
    ad, sim, box = at_hold()
    rows = deliver(sim, box, [sev(A.MIT_STICK_SLIP, 1)] * (2 * p + 1) + [NO_DH] * 40)
    assert [(r.rec_wob, r.rec_rpm) for r in rows[:2 * p + 1]] == \
        [(1600 + dw, 8000 + dr)] * p + [(1600 + 2 * dw, 8000 + 2 * dr)] * p + [(1600 + 3 * dw, 8000 + 3 * dr)]
    assert all(r.phase == A.PH_MITIGATE and r.reason == A.R_DYS for r in rows[:2 * p + 1])
    assert ad.phase == A.PH_HOLD and (ad.rec_wob, ad.rec_rpm) == (1600 + 3 * dw, 8000 + 3 * dr)
    assert ad.restarts == 0


@pytest.mark.parametrize("ticks", [1, 2, 3, 5, 7, 8])
def test_first_hold_window_after_a_mitigation_measures_the_mitigated_set_points(ticks):
    """When the dysfunction clears, the hold's first window - its reference - is a full
    window at the new set points: its MSE is the plant's there, and the hold does not
    restart on its own reference."""
    ad, sim, box = at_hold()
    rows = deliver(sim, box, [sev(A.MIT_STICK_SLIP, 1)] * ticks + [NO_DH] * 100)
    assert ad.phase == A.PH_HOLD and ad.restarts == 0 and ad.mitigating == 1 << A.MIT_STICK_SLIP
    W, N = ad.rec_wob, ad.rec_rpm
    T, rop = lab_shaped(V_SHAPE)(W, N)
    want = A.mse_kpa(W, int(round(T)), N, rop, ad.k)
    assert ad.hold_ref == want
    assert all(r.mse == want for r in rows[-60:])


def _surface_only(w0, r0, ticks):
    """The log of a run without downhole results (use_downhole 0) on the Detournay
    plant from (w0, r0): the reference the downhole-off and stale cases must equal."""
    ad0, _ = make("lab", use_dh=0)
    ref = SimRig(ad0, lab_detournay(None), LAB_TL)
    ad0.begin(w0, r0)
    return ref.run(ticks).log


def test_use_downhole_off_ignores_formations_and_dysfunctions():
    """use_downhole = 0: confident asphalt and every dysfunction severe, every second:
    the run is the one without any downhole result."""
    ad, _ = make("lab", use_dh=0)
    sim = SimRig(ad, lab_detournay(None), LAB_TL, dh=lambda t: (ASPHALT, 15, 2, 2, 2, 2))
    ad.begin(1600, 8000)
    sim.run(200)
    assert [(r.rec_wob, r.rec_rpm, r.phase, r.reason) for r in sim.log] == \
        [(r.rec_wob, r.rec_rpm, r.phase, r.reason) for r in _surface_only(1600, 8000, 200)]
    assert ad.dh_state == A.DH_NOT_USED and ad.formation == A.FORM_UNKNOWN and ad.mitigating == 0
    assert ad.phase == A.PH_HOLD and ad.rec_rpm == 12000      # asphalt's row would have capped 800 rpm


def test_stale_downhole_is_reported_and_does_not_move_the_set_points():
    ad, cfg = make("lab", use_dh=1)
    stale = cfg["autodrill"]["stale_s"]
    box = {"on": True}
    sim = SimRig(ad, lab_detournay(None), LAB_TL, dh=lambda t: NO_DH if box["on"] else None)
    ad.begin(1000, 6000)
    sim.until(lambda r: r.phase == A.PH_HOLD, 600)
    sim.run(10)
    held = (ad.rec_wob, ad.rec_rpm)
    box["on"] = False
    t0 = sim.t
    sim.run(60)
    after = sim.log[t0:]
    # the last frame came before tick t0 - 1: the stale_s-th tick without one is stale
    assert [r.dh for r in after[:stale]] == [A.DH_FRESH] * (stale - 1) + [A.DH_STALE]
    assert after[stale - 1].reason == A.R_STALE
    assert all(r.dh == A.DH_STALE and (r.rec_wob, r.rec_rpm) == held and r.phase == A.PH_HOLD
               for r in after[stale - 1:])
    # a dysfunction in the last frame before the silence is acted on only while fresh
    ad, sim, box = at_hold()
    rows = deliver(sim, box, [sev(A.MIT_STICK_SLIP, 1)] + [None] * 60)
    moves = [i for i in range(len(rows)) if (rows[i].rec_wob, rows[i].rec_rpm) != (sim.log[-62 + i].rec_wob,
                                                                                 sim.log[-62 + i].rec_rpm)]
    assert moves and moves[0] == 0 and all(i < stale for i in moves)
    assert rows[stale].dh == A.DH_STALE and rows[stale - 1].dh == A.DH_FRESH and rows[stale].reason == A.R_STALE
    # never a downhole result at all: surface-only, stale from the first tick
    ad, _ = make("lab", use_dh=1)
    sim = SimRig(ad, lab_detournay(None), LAB_TL)
    ad.begin(1000, 6000)
    sim.run(150)
    assert ad.dh_state == A.DH_STALE
    assert [(r.rec_wob, r.rec_rpm, r.phase) for r in sim.log] == \
        [(r.rec_wob, r.rec_rpm, r.phase) for r in _surface_only(1000, 6000, 150)]


# ================================================================= 7. formation table
def _form_run(frames, n, start=(1000, 8000), plant=None):
    ad, cfg = make("lab", use_dh=1)
    sim = SimRig(ad, plant or lab_detournay(None), LAB_TL, dh=lambda t: frames(t))
    ad.begin(*start)
    sim.run(n)
    return ad, cfg, sim


def test_confirmed_formation_restarts_from_its_row_and_applies_its_ceiling():
    ad, cfg, sim = _form_run(lambda t: NO_DH if t < 20 else (ASPHALT, 15, 0, 0, 0, 0), 240)
    row = cfg["autodrill"]["formations"][ASPHALT]
    assert row[3] == 8000 and row[1] == 6000            # asphalt: starts at 600 rpm, capped at 800 rpm
    cf = cfg["autodrill"]["form_confirm_s"]
    sw = sim.log[20 + cf - 1]                            # confirmed after form_confirm_s ticks
    assert sim.log[20 + cf - 2].formation == A.FORM_UNKNOWN
    assert sw.formation == ASPHALT and sw.reason == A.R_FORMATION and sw.phase == A.PH_WOB
    assert (sw.rec_wob, sw.rec_rpm) == (row[0], row[1]) and ad.restarts == 1 and ad.r_hi == 8000
    after = sim.log[20 + cf - 1:]
    assert max(r.rec_rpm for r in after) == 8000        # the RPM search is capped at asphalt's max
    assert any(r.phase == A.PH_RPM for r in after) and ad.phase == A.PH_HOLD
    # without the formation the same plant's RPM search goes to the top
    ad0, _, sim0 = _form_run(lambda t: NO_DH, 240)
    assert ad0.rec_rpm == 12000 and ad0.restarts == 0
    # a second formation restarts again from its own row and ceilings (asphalt)
    ad, cfg, sim = _form_run(lambda t: NO_DH if t < 20 else (GRANITE, 15, 0, 0, 0, 0) if t < 60
                             else (ASPHALT, 12, 0, 0, 0, 0), 64)
    arow = cfg["autodrill"]["formations"][ASPHALT]
    assert ad.formation == ASPHALT and ad.restarts == 2 and (ad.w_hi, ad.r_hi) == (arow[2], arow[3])
    assert (sim.log[61].rec_wob, sim.log[61].rec_rpm) == (arow[0], arow[1]) and sim.log[61].reason == A.R_FORMATION


def test_low_confidence_or_flickering_formation_changes_nothing():
    ad, cfg, ref = _form_run(lambda t: NO_DH, 120)
    min_conf = cfg["autodrill"]["min_conf"]
    base = [(r.rec_wob, r.rec_rpm, r.phase, r.reason) for r in ref.log]
    for frames in (lambda t: (GRANITE, min_conf - 1, 0, 0, 0, 0),                      # not confident
                   lambda t: (GRANITE if t % 2 else SANDSTONE, 15, 0, 0, 0, 0),        # flickering
                   lambda t: (GRANITE, 15 if t % 2 else 0, 0, 0, 0, 0),                # confident 1 tick in 2
                   lambda t: (A.FORM_UNKNOWN, 15, 0, 0, 0, 0)):                        # unknown
        ad, _, sim = _form_run(frames, 120)
        assert ad.formation == A.FORM_UNKNOWN and ad.restarts == 0
        assert [(r.rec_wob, r.rec_rpm, r.phase, r.reason) for r in sim.log] == base
    # exactly min_conf is confident enough
    ad, _, sim = _form_run(lambda t: (GRANITE, min_conf, 0, 0, 0, 0), 10)
    assert ad.formation == GRANITE and ad.restarts == 1


# ================================================================= 8. advisory mode
def test_advisory_judges_a_window_only_while_the_recommendation_is_in_force():
    fn = DECREASING
    ad, _ = make("lab", mode=A.MODE_ADVISORY)
    sim = SimRig(ad, lab_shaped(fn), LAB_TL)
    ad.begin(1000, 6000)
    sim.wob_sp, sim.rpm_sp = 1000, 6000                     # the driller's set points
    sim.run(4)
    assert ad.rec_wob == 1200 and ad.mse > 0                # the base window (driller = recommendation)
    m0 = ad.mse
    sim.run(60)                                             # the driller does not apply 120 N
    assert all(r.rec_wob == 1200 and r.mse == m0 and r.steps == 0 and r.phase == A.PH_WOB for r in sim.log[4:])
    sim.wob_sp, sim.rpm_sp = 1200, 6500                     # WOB applied but not the RPM: still not judged
    sim.run(20)
    assert ad.rec_wob == 1200 and ad.mse == m0 and ad.steps == 0
    sim.wob_sp = sim.rpm_sp = None                          # the driller follows the recommendation
    t0 = sim.t
    sim.run(100)
    # from then on the search is the autonomous one
    auto, sim_a = lab_search(fn, ticks=100)
    assert levels(sim.log[t0:]) == levels(sim_a.log)[1:] and ad.phase == A.PH_HOLD
    assert ad.mode == A.MODE_ADVISORY and (ad.rec_wob, ad.rec_rpm) == (auto.rec_wob, auto.rec_rpm)


def test_driller_override_in_autonomous_drops_to_advisory():
    ad, _ = make("lab")
    sim = SimRig(ad, lab_detournay(None), LAB_TL)
    ad.begin(1000, 6000)
    sim.run(10)
    rec = (ad.rec_wob, ad.rec_rpm, ad.phase)
    steps = ad.steps
    ad.driller_override()
    assert ad.mode == A.MODE_ADVISORY and ad.reason == A.R_DRILLER
    assert (ad.rec_wob, ad.rec_rpm, ad.phase) == rec          # it goes on recommending
    sim.wob_sp, sim.rpm_sp = 1500, 7000                      # the driller's own set points now
    sim.run(40)
    assert ad.rec_wob == rec[0] and ad.steps == steps          # no window judged at the driller's values
    ad.reason = A.R_NONE
    ad.driller_override()                                    # already advisory: nothing
    assert ad.mode == A.MODE_ADVISORY and ad.reason == A.R_NONE


def test_idle_until_begin_restart_command_and_stop():
    """Idle (before begin, after stop): ticks change nothing.  The restart command starts
    a new search from the set points in force and drops the mitigation bounds."""
    ad, _ = make("lab", use_dh=1)
    box = {"f": NO_DH}
    sim = SimRig(ad, lab_shaped(V_SHAPE), LAB_TL, dh=lambda t: box["f"])
    ad.restart(A.R_RESTART)                                  # idle: nothing to restart
    sim.wob_sp, sim.rpm_sp = 1600, 8000
    sim.run(10)
    assert all((r.phase, r.rec_wob, r.rec_rpm, r.mse) == (A.PH_IDLE, 0, 0, 0) for r in sim.log)
    assert ad.searches == 0
    sim.wob_sp = sim.rpm_sp = None
    ad.begin(1600, 8000)
    sim.until(lambda r: r.phase == A.PH_HOLD, 200)
    deliver(sim, box, [sev(A.MIT_STICK_SLIP, 1)] + [NO_DH] * 10)
    assert ad.mitigating and ad.w_hi < 2800
    held = (ad.rec_wob, ad.rec_rpm)
    ad.restart(A.R_RESTART)
    assert (ad.phase, ad.reason, ad.restarts, ad.mitigating) == (A.PH_WOB, A.R_RESTART, 1, 0)
    assert (ad.rec_wob, ad.rec_rpm) == held and (ad.w_lo, ad.w_hi, ad.r_lo, ad.r_hi) == (400, 2800, 3000, 12000)
    sim.run(20)
    ad.stop()
    assert ad.phase == A.PH_IDLE
    rec = (ad.rec_wob, ad.rec_rpm, ad.mse)
    sim.run(20)
    assert all(r.phase == A.PH_IDLE and (r.rec_wob, r.rec_rpm, r.mse) == rec for r in sim.log[-20:])


# ================================================================= 9. envelope refusal
def _env_state(ad):
    return (ad.e_wmin, ad.e_wmax, ad.e_wstep, ad.e_rmin, ad.e_rmax, ad.e_rstep, ad.dwell, ad.settle,
            ad.max_steps, ad.w_lo, ad.w_hi, ad.r_lo, ad.r_hi, ad.rec_wob, ad.rec_rpm)


def test_set_wob_env_refuses_bad_envelopes_and_changes_nothing():
    ad, cfg = make("lab")
    hw = cfg["limits"]["wob_max_dn"]
    ad.begin(1000, 6000)
    before = _env_state(ad)
    for lo, hi, step in ((2000, 1000, 100), (1000, 1000, 100), (0, 1000, 100), (-10, 1000, 100),
                         (400, 2800, 0), (400, 2800, -200), (400, 2800, 2401), (400, hw + 1, 200)):
        assert ad.set_wob_env(lo, hi, step) is False, (lo, hi, step)
        assert _env_state(ad) == before
    assert ad.set_wob_env(400, hw, 2400 + hw - 2800)         # the widest valid: up to the hardware limit
    assert ad.set_wob_env(1200, 2000, 100) and (ad.e_wmin, ad.e_wmax, ad.e_wstep) == (1200, 2000, 100)
    assert ad.rec_wob == 1200 and (ad.w_lo, ad.w_hi) == (1200, 2000)   # the recommendation moved inside


def test_set_rpm_env_refuses_bad_envelopes_and_changes_nothing():
    ad, cfg = make("lab")
    hw = cfg["limits"]["rpm_max_drpm"]
    ad.begin(1000, 6000)
    before = _env_state(ad)
    for args in ((9000, 3000, 1000, 4, 12), (3000, 3000, 1000, 4, 12), (0, 3000, 100, 4, 12),
                 (3000, 12000, 0, 4, 12), (3000, 12000, 9001, 4, 12), (3000, hw + 1, 1000, 4, 12),
                 (3000, 12000, 1000, 1, 12), (3000, 12000, 1000, 121, 12), (3000, 12000, 1000, 4, 0),
                 (3000, 12000, 1000, 4, 101)):
        assert ad.set_rpm_env(*args) is False, args
        assert _env_state(ad) == before
    assert ad.set_rpm_env(5000, 7000, 500, 10, 5)
    assert (ad.e_rmin, ad.e_rmax, ad.e_rstep, ad.dwell, ad.max_steps) == (5000, 7000, 500, 10, 5)
    assert ad.rec_rpm == 6000
    assert ad.set_rpm_env(3000, 12000, 1000, 2, 5) and ad.settle == 1   # settling shortened to fit


@pytest.mark.parametrize("key,value,named", [
    ("wob_min_n", 300.0, "autodrill.wob_min_n/wob_max_n"),        # inverted
    ("wob_min_n", 0.0, "autodrill.wob_min_n/wob_max_n"),
    ("wob_max_n", 400.0, "autodrill.wob_min_n/wob_max_n"),        # beyond the rig's 343 N
    ("wob_step_n", 0.0, "autodrill.wob_step_n"),
    ("wob_step_n", 241.0, "autodrill.wob_step_n"),                # wider than the range
    ("rpm_min", 1300.0, "autodrill.rpm_min/rpm_max"),
    ("rpm_max", 1300.0, "autodrill.rpm_min/rpm_max"),            # beyond the rig's 1200 rpm
    ("rpm_step", 0.0, "autodrill.rpm_step"),
    ("rpm_step", -100.0, "autodrill.rpm_step"),
    ("rpm_step", 901.0, "autodrill.rpm_step"),
    ("mode", "auto", "autodrill.mode"),
    ("dwell_s", 2, "autodrill: need 1 <= settle_s < dwell_s"),
    ("hold_n", 2, "autodrill.hold_n"),
    ("bit_diameter_m", 0.0, "autodrill.bit_diameter_m"),
    ("mse_tol", 0.0, "autodrill.mse_tol"),
    ("mse_tol", 1.5, "autodrill.mse_tol"),
])
def test_autodrill_to_firmware_refuses_and_names_the_key(key, value, named):
    e = eng("lab")
    if key == "wob_min_n" and value == 300.0:
        e["autodrill"]["wob_max_n"] = 200.0
    e["autodrill"][key] = value
    with pytest.raises(ValueError) as ei:
        F.autodrill_to_firmware(e["autodrill"], e["limits"], e["dt_s"])
    assert named in str(ei.value)
    with pytest.raises(ValueError):
        F.to_firmware(e)


def test_autodrill_to_firmware_formation_rows_and_good_configs():
    e = eng("lab")
    e["autodrill"]["formations"]["granite"]["rpm_max"] = 1300.0
    with pytest.raises(ValueError, match=r"autodrill\.formations\.granite\.rpm_max"):
        F.autodrill_to_firmware(e["autodrill"], e["limits"], e["dt_s"])
    e = eng("lab")
    e["autodrill"]["formations"]["basalt"] = {"wob_start_n": 100.0}
    with pytest.raises(ValueError, match=r"autodrill\.formations: 'basalt'"):
        F.autodrill_to_firmware(e["autodrill"], e["limits"], e["dt_s"])
    e = eng("lab")
    e["autodrill"]["formations"]["granite"]["rpm_maxx"] = 600.0           # a typo is not ignored
    with pytest.raises(ValueError, match=r"autodrill\.formations\.granite: unknown key 'rpm_maxx'"):
        F.autodrill_to_firmware(e["autodrill"], e["limits"], e["dt_s"])
    e = eng("lab")
    e["autodrill"]["formations"]["granite"] = 600.0
    with pytest.raises(ValueError, match=r"autodrill\.formations\.granite = 600.0: a row is a table"):
        F.autodrill_to_firmware(e["autodrill"], e["limits"], e["dt_s"])
    for rig in ("lab", "field"):
        cfg = fw(rig)
        assert rc_config.validate(cfg) is cfg
        assert cfg["autodrill"] == F.to_firmware(F.RIGS[rig]())["autodrill"]


def test_scenario_overrides_may_add_a_formation_row_or_its_optional_keys():
    """A row's keys are optional, so a [firmware] override may add them (a ceiling on
    the shipped granite row); anything else that is not in the config is still an
    unknown key, a bad row key is refused by the conversion, which names it, and a
    value of the wrong kind is refused by name, not by a traceback."""
    from rigloop_hil.scenario import engineering_config
    e = engineering_config("lab", {"autodrill.formations.granite": {"rpm_start": 600.0, "rpm_max": 600.0},
                                   "autodrill.formations.asphalt.rpm_max": 700.0})
    assert e["autodrill"]["formations"]["granite"] == {"wob_start_n": 280.0, "rpm_start": 600.0, "rpm_max": 600.0}
    assert e["autodrill"]["formations"]["asphalt"]["rpm_max"] == 700.0
    assert F.to_firmware(e)["autodrill"]["formations"][GRANITE][3] == 6000
    with pytest.raises(KeyError, match="unknown key autodrill.'rpm_maxx'"):
        engineering_config("lab", {"autodrill.rpm_maxx": 1.0})
    e = engineering_config("lab", {"autodrill.formations.granite.rpm_maxx": 600.0})
    with pytest.raises(ValueError, match="rpm_maxx"):
        F.to_firmware(e)
    for over, named in (({"autodrill.formations.granite": 600.0}, "granite must be a table"),
                        ({"autodrill.formations.sandstone": "rpm"}, "sandstone must be a table"),
                        ({"autodrill.formations.granite.rpm_max": "600"}, "rpm_max must be a number"),
                        ({"autodrill.formations.granite.rpm_max": True}, "rpm_max must be a number"),
                        ({"autodrill.formations.granite.rpm_start": {"x": 1}}, "rpm_start must be a number"),
                        ({"autodrill.mse_tol": "0.05"}, "mse_tol must be a number"),
                        ({"autodrill.use_downhole": 1}, "use_downhole must be true/false"),
                        ({"autodrill": 3}, "autodrill must be a table")):
        with pytest.raises(KeyError, match=named):
            engineering_config("lab", over)
    assert engineering_config("lab", {"autodrill.mse_tol": 1})["autodrill"]["mse_tol"] == 1   # int for float


def test_formation_rows_example_builds_its_columns_and_valid_rows():
    """examples/formation_rows.py (the drill-off check behind the hard-rock rows):
    its columns hold the hard bed between sandstones, and every row it compares is a
    config the firmware accepts, with the ceiling it claims."""
    import importlib.util
    from rigloop_hil.scenario import engineering_config
    f = Path(__file__).resolve().parents[1] / "examples" / "formation_rows.py"
    spec = importlib.util.spec_from_file_location("formation_rows", f)
    ex = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ex)
    for hard, th in ex.COLUMNS.items():
        sc = ex.column(hard, th)
        assert [lay.name for lay in sc.rock.layers] == ["sandstone", hard, "sandstone"]
        assert sc.program.target_depth_m > sc.rock.tops[2]
        for name, row in ex.ROWS.items():
            over = {"autodrill.min_conf": 0.4}
            if row is not None:
                over[f"autodrill.formations.{hard}"] = row
            r = F.to_firmware(engineering_config("lab", over))["autodrill"]["formations"][CLASSES.index(hard)]
            assert r[3] == (6000 if name == "cap600" else 12000) and r[1] == {"cap600": 6000, "climb": 9000}.get(name, 12000)


def _corrupt(path, value):
    cfg = fw("lab")
    d = cfg["autodrill"]
    *head, last = path
    for k in head:
        d = d[k]
    if value is KeyError:
        del d[last]
    else:
        d[last] = value
    return cfg


@pytest.mark.parametrize("path,value,named", [
    (("wob_min_dn",), 3000, "autodrill.wob_min_dn"),              # above wob_max_dn
    (("wob_max_dn",), 3431, "autodrill.wob_min_dn/wob_max_dn"),   # beyond limits.wob_max_dn
    (("wob_step_dn",), 0, "autodrill.wob_min_dn/wob_max_dn/wob_step_dn"),
    (("wob_step_dn",), 2401, "autodrill.wob_min_dn/wob_max_dn/wob_step_dn"),
    (("rpm_max_drpm",), 12001, "autodrill.rpm_min_drpm/rpm_max_drpm"),
    (("rpm_min_drpm",), 0, "autodrill.rpm_min_drpm"),
    (("settle_s",), 4, "settle_s < dwell_s"),
    (("hold_n",), 17, "hold_n"),
    (("max_steps",), 0, "max_steps"),
    (("mode",), 3, "autodrill.mode"),
    (("tol_q8",), 8.0, "autodrill.tol_q8"),
    (("tol_q8",), 129, "autodrill.tol_q8 must be within 1..128"),
    (("tol_q8",), 0, "autodrill.tol_q8 must be within 1..128"),
    (("out_n",), -1, "autodrill.out_n"),
    (("stale_s",), KeyError, "autodrill.stale_s"),
    (("mse", "t_shift"), 21, "autodrill.mse"),                     # 450 << 21 > 2**29
    (("mse", "k2"), [10451], "autodrill.mse.k2"),
    (("formations",), [[0, 0, 0, 0]] * 16, "autodrill.formations"),
    (("formations", 1), [2600, 6000, 2800], "autodrill.formations[1]"),
    (("formations", 1), [2600, 6000, 2900, 6000], "autodrill.formations[1] outside"),
    (("formations", 1), [2600, 7000, 2800, 6000], "autodrill.formations[1] outside"),
    (("mitigation",), [[-200, 1000]] * 3, "autodrill.mitigation"),
    (("mitigation", 2), [-200, 1.5], "autodrill.mitigation[2]"),
])
def test_rc_config_validate_rejects_a_corrupted_autodrill_section(path, value, named):
    cfg = _corrupt(path, value)
    with pytest.raises(ValueError) as ei:
        rc_config.validate(cfg)
    assert named in str(ei.value)


def test_rc_config_validate_rejects_a_missing_section():
    cfg = fw("lab")
    del cfg["autodrill"]
    with pytest.raises(ValueError, match="autodrill"):
        rc_config.validate(cfg)


# ================================================================= 10. MicroPython
def test_rc_autodrill_compiles_with_mpy_cross(tmp_path):
    n, err = fwcheck.compile_module(FW / "rig_controller" / "rc_autodrill.py", tmp_path)
    assert n and n > 2000 and not err, err


# A scripted scenario in integers only (both interpreters compute the plant alike):
# founder point, the RPM search, the hold, a harder rock (MSE_CHANGE), a soft stringer
# under a step down (a voided comparison), stick-slip,
# whirl at the ROP limit, a formation (granite), a lower torque limit, the downhole
# going stale.  On MicroPython
# each second - its 100 sample() calls and the tick() - runs under heap_lock, with the
# bound methods taken before and the allocations counted (gc.mem_alloc).
SCENARIO = r"""
import gc, sys
from array import array
import rc_autodrill as A
MP = sys.implementation.name == "micropython"
if MP:
    import micropython
ad = A.AutoDriller(CFG, 3430, 12000)
sample = ad.sample
tick = ad.tick
on_dh = ad.on_downhole
seed = 12345
def rnd(n):
    global seed
    seed = (seed * 1103515245 + 12345) & 0x3FFFFFFF
    return (seed >> 7) % n
tq = array("i", [0] * 100)          # this second's torque samples, 0.01 N.m
dep = array("i", [0])               # depth, 0.01 um
stats = array("i", [0, 0])          # bytes allocated, MemoryErrors
over = array("i", [0])              # 1: the WOB on bit overshoots its set point by a fifth
def second(W, N, rop, tl, lim):
    d = dep[0]
    Wb = W // 2 if lim else W                        # at the ROP limit: half the WOB on bit
    if over[0]:
        Wb = W + W // 5                              # torque judged at the set point
    for k in range(100):
        d += rop
        sample(Wb, tq[k], N, d // 10000)
    dep[0] = d
    if lim:
        ad.rl_n = 100                                # the ROP limiter drove every step
    tick(tl, W, N)
def locked(W, N, rop, tl, lim):
    a0 = gc.mem_alloc()
    micropython.heap_lock()
    try:
        second(W, N, rop, tl, lim)
    except MemoryError:
        stats[1] += 1
    finally:
        micropython.heap_unlock()
    stats[0] += gc.mem_alloc() - a0
ad.begin(1000, 6000)
out = []
for t in range(TICKS):
    W = ad.rec_wob
    N = ad.rec_rpm
    soft = 2 if t < 170 else 1                       # ROP halves at t = 170
    if 184 <= t < 188:
        soft = 4                                     # a soft stringer under the step to 180 N
    we = W if W <= 2000 else 2000 + (W - 2000) // 10  # founder at 200 N
    rop = soft * (we - 200) * N // 10800
    tl = 280 if t < 400 else 235
    lim = 230 <= t < 233                             # whirl at the ROP limit
    over[0] = 1 if 405 <= t < 409 else 0             # an overshoot at the lower torque limit
    if t < 440:
        f = 15
        ss = 1 if 250 <= t < 253 else 0
        if 320 <= t < 440:
            f = 1                                    # granite
        on_dh(f, 15 if f != 15 else 0, ss, 1 if lim else 0, 0, 0)
    for k in range(100):
        tq[k] = 20 + W * 8 // 100 + rnd(9) - 4
    if MP:
        gc.collect()
        gc.disable()
        locked(W, N, rop, tl, lim)
        gc.enable()
    else:
        second(W, N, rop, tl, lim)
    out.append("%d %d %d %d %d %d %d %d %d %d %d %d %d %d" % (t, ad.rec_wob, ad.rec_rpm, ad.phase, ad.reason, ad.mse,
               ad.mse_pred, ad.mse_band, ad.dh_state, ad.mitigating, ad.formation, ad.founder_wob, ad.restarts,
               ad.voids))
print("\n".join(out))
print("ALLOC %d %d %s" % (stats[0], stats[1], sys.implementation.name))
"""


@pytest.fixture(scope="module")
def scenario_runs():
    a = dict(fw("lab")["autodrill"], mode=2, use_downhole=1)
    script = "CFG = %s\nTICKS = %d\n" % (json.dumps(a), 480) + SCENARIO
    return mp.run_micropython("rig_controller", script), mp.run_cpython("rig_controller", script)


@pytest.mark.micropython
@pytest.mark.slow
def test_scenario_bit_identical_on_micropython_and_cpython(scenario_runs):
    m, c = scenario_runs
    assert m.returncode == 0, m.stderr[-3000:]
    assert c.returncode == 0, c.stderr[-3000:]
    lm, lc = m.stdout.splitlines(), c.stdout.splitlines()
    assert len(lm) == len(lc) == 481
    assert lm[:-1] == lc[:-1]
    rows = [list(map(int, ln.split())) for ln in lc[:-1]]
    # the scenario exercises what it claims: each phase, each reason, the hold's interval
    phases = {r[3] for r in rows}
    reasons = {r[4] for r in rows}
    assert {A.PH_WOB, A.PH_RPM, A.PH_HOLD, A.PH_MITIGATE} <= phases
    assert {A.R_START, A.R_FOUNDER, A.R_MSE, A.R_DYS, A.R_FORMATION, A.R_TORQUE, A.R_STALE} <= reasons
    assert any(r[6] > 0 and r[7] > 0 for r in rows) and rows[-1][11] == 2000 and rows[-1][12] >= 2
    assert len({r[5] for r in rows}) > 30
    # the soft stringer under the step down to 180 N (t = 184..187) voided that comparison
    assert rows[186][13] == 0 and rows[187][13] == 1 and rows[187][1] > rows[186][1]
    # the whirl at the ROP limit (t = 230) took its WOB through RPM: more than the row's RPM step
    wh = lab_mitigation()[A.MIT_WHIRL][1]
    assert rows[230][9] & (1 << A.MIT_WHIRL) and rows[230][2] - rows[229][2] < wh


@pytest.mark.micropython
def test_sample_and_tick_allocate_nothing_under_heap_lock(scenario_runs):
    m, _ = scenario_runs
    assert m.returncode == 0, m.stderr[-3000:]
    assert m.stdout.splitlines()[-1] == "ALLOC 0 0 micropython"


@pytest.mark.micropython
def test_heap_lock_harness_detects_an_allocating_call():
    """Control experiment: the same locked() harness reports a second that allocates
    (an AutoDriller whose tick builds a list)."""
    a = dict(fw("lab")["autodrill"], mode=2, use_downhole=1)
    script = "CFG = %s\nTICKS = 3\n" % json.dumps(a) + SCENARIO.replace(
        "tick = ad.tick\n", "def tick(tl, W, N):\n    ad.tick(tl, W, N)\n    return [tl, W, N]\n")
    r = mp.run_micropython("rig_controller", script)
    assert r.returncode == 0, r.stderr[-3000:]
    assert r.stdout.splitlines()[-1] == "ALLOC 0 3 micropython"


# ------------------------------------------------- bounds across restarts, switches
def test_mitigation_bounds_survive_an_mse_restart_and_bound_the_new_search():
    """After a whirl (+WOB floor, -RPM ceiling) a change of rock restarts the search
    (MSE_CHANGE); the new search stays inside the mitigation bounds - the optimiser
    does not walk back into the whirl - until the formation changes."""
    mt = lab_mitigation()
    ad, sim, box = at_hold()
    deliver(sim, box, [sev(A.MIT_WHIRL, 1)] + [NO_DH] * 12)
    w1, r1 = 1600 + mt[1][0], 8000 + mt[1][1]
    assert (ad.rec_wob, ad.rec_rpm) == (w1, r1) and ad.phase == A.PH_HOLD
    plant = sim.plant
    sim.plant = lambda W, N: (plant(W, N)[0], plant(W, N)[1] / 2)     # harder rock: ROP halves
    rows = deliver(sim, box, [NO_DH] * 120)
    assert any(r.reason == A.R_MSE for r in rows)
    i = next(k for k, r in enumerate(rows) if r.reason == A.R_MSE)
    after = rows[i:]
    assert any(r.phase in (A.PH_WOB, A.PH_RPM) for r in after)
    assert all(r.rec_wob >= w1 and r.rec_rpm <= r1 for r in after)
    # a confirmed formation clears them
    rows = deliver(sim, box, [(3, 15, 0, 0, 0, 0)] * 4)
    assert rows[-1].reason == A.R_FORMATION and ad.r_hi > r1 and ad.w_lo < w1


def test_switching_downhole_off_drops_its_limits():
    """AdUseDownhole 0 mid-run: the formation row and the mitigation bounds go, as when
    the results go stale; the set points themselves do not jump."""
    ad, sim, box = at_hold()
    deliver(sim, box, [sev(A.MIT_WHIRL, 1)] + [NO_DH] * 12)
    w, r = ad.rec_wob, ad.rec_rpm
    assert ad.w_lo == w and ad.dh_state == A.DH_FRESH
    ad.use_dh = 0
    sim.second()
    assert ad.dh_state == A.DH_NOT_USED and ad.formation == A.FORM_UNKNOWN
    assert (ad.w_lo, ad.r_hi) == (ad.e_wmin, ad.e_rmax) and (ad.rec_wob, ad.rec_rpm) == (w, r)


def test_a_short_dwell_shortens_settling_only_while_it_is_in_force():
    ad, _ = make()
    s0, lo, hi, st = ad.settle, ad.e_rmin, ad.e_rmax, ad.e_rstep
    assert s0 >= 2
    assert ad.set_rpm_env(lo, hi, st, 2, 5) and ad.settle == 1
    assert ad.set_rpm_env(lo, hi, st, 10, 5) and ad.settle == s0


def _second(ad, W, T, N, depth, limited, tl=LAB_TL):
    for _ in range(SPS):
        ad.sample(W, T, N, depth)
        if limited:
            ad.rl_n += 1
    ad.tick(tl, ad.rec_wob, ad.rec_rpm)


def test_rop_limit_binding_steps_rpm_down_until_wob_recovers_or_the_floor():
    """The ROP limiter drives and the WOB is far under its set point (soft rock): RPM
    goes one step down (reason ROP_LIMIT, hold), again after settle_s + 1 ticks, never
    below the envelope's minimum; a WOB near its set point, or a limiter that drives
    only part of the second, stops it."""
    ad, _ = make(rop_limit_rpm=1)
    ad.begin(2600, 12000)
    depth = 0
    rpms = []
    for _ in range(80):
        depth += 50                                   # 5 mm/s: the ROP limit
        _second(ad, 1200, 100, ad.rec_rpm, depth, True)
        rpms.append(ad.rec_rpm)
    steps = [b - a for a, b in zip(rpms, rpms[1:]) if b != a]
    assert steps and all(d == -ad.e_rstep for d in steps)
    assert rpms[-1] == ad.e_rmin and ad.reason == A.R_ROP_LIMIT and ad.phase == A.PH_HOLD
    first = next(i for i, r in enumerate(rpms) if r < 12000)
    second = next(i for i, r in enumerate(rpms) if r < rpms[first])
    assert second - first == ad.settle + 2
    # WOB at 85 % of its set point, or the limiter driving 80 % of the steps: no step
    for near, frac in ((True, 1.0), (False, 0.8)):
        ad, _ = make(rop_limit_rpm=1)
        ad.begin(2600, 12000)
        for _ in range(20):
            depth += 50
            W = ad.rec_wob * 85 // 100 if near else 1200      # 85 % of the set point in force
            for k in range(SPS):
                ad.sample(W, 100, 12000, depth)
                if k < frac * SPS:
                    ad.rl_n += 1
            ad.tick(LAB_TL, ad.rec_wob, ad.rec_rpm)
            assert ad.reason != A.R_ROP_LIMIT


def test_rop_limit_rule_is_off_by_default():
    ad, _ = make()
    assert ad.rl_rule == 0
    ad.begin(2600, 12000)
    for t in range(30):
        _second(ad, 1200, 100, ad.rec_rpm, 50 * (t + 1), True)
        assert ad.reason != A.R_ROP_LIMIT


def _past_guard_at_rop_limit(ad, W, limited=True):
    """From (200 N, 1200 rpm), drill at 5 mm/s with WOB ``W`` (0.1 N), the ROP limiter
    driving (or not), through the start-up guard with empty downhole results; returns
    the depth (0.01 µm)."""
    ad.begin(2000, 12000)
    depth = 0
    for _ in range(ad.settle + ad.mit_wait + 1):
        depth += 50
        ad.on_downhole(*NO_DH)
        _second(ad, W, 100, ad.rec_rpm, depth, limited)
    return depth


def _whirl_at_rop_limit(level, W, limited=True, mitigation=None, frame=None):
    """Drill at 5 mm/s with WOB ``W`` (0.1 N) while the ROP limiter drives (or not),
    past the start-up guard with empty downhole results, then report whirl at
    ``level`` (or ``frame``); returns the auto-driller and the recommendation before
    the report."""
    ad, _ = make(use_dh=1, **({"mitigation": mitigation} if mitigation else {}))
    depth = _past_guard_at_rop_limit(ad, W, limited)
    before = (ad.rec_wob, ad.rec_rpm)
    assert ad.mitigating == 0 and ad.dh_state == A.DH_FRESH
    ad.on_downhole(*(frame or sev(A.MIT_WHIRL, level)))
    _second(ad, W, 100, ad.rec_rpm, depth + 50, limited)
    assert ad.reason == A.R_DYS and ad.phase == A.PH_MITIGATE and ad.mitigating == 1 << A.MIT_WHIRL
    return ad, before


@pytest.mark.parametrize("level", [1, 2])
def test_whirl_at_the_rop_limit_gets_its_wob_through_rpm(level):
    """Whirl while the ROP limiter holds the WOB far under its set point (soft rock): a
    higher WOB set point would change nothing, so the row's ΔWOB on the bit is asked
    of RPM - at a fixed ROP the WOB goes as 1/RPM: RPM x W/(W + ΔW) - and that RPM
    becomes the ceiling of what follows."""
    (dw, dr) = lab_mitigation()[A.MIT_WHIRL]
    W = 300                                               # 30 N on bit, the WOB search's set point 200-240 N
    ad, (w0, r0) = _whirl_at_rop_limit(level, W)
    want = r0 * W / (W + level * dw)
    assert ad.rec_rpm < r0 + level * dr                   # more than the table's own RPM step
    assert ad.rec_rpm == math.floor(want)                 # exact for lab WOBs
    assert ad.rec_wob == min(w0 + level * dw, ad.e_wmax) and ad.m_rhi == ad.rec_rpm and ad.r_hi <= ad.rec_rpm


def test_whirl_rpm_through_wob_is_bounded_and_only_at_the_rop_limit():
    (dw, dr) = lab_mitigation()[A.MIT_WHIRL]
    # a tiny WOB on bit would ask for an RPM under the envelope: its minimum
    ad, _ = _whirl_at_rop_limit(2, 20)
    assert ad.rec_rpm == ad.e_rmin
    # the limiter not driving, or the WOB near its set point: the table's row as it is
    for W, limited in ((300, False), (2500, True)):
        ad, (w0, r0) = _whirl_at_rop_limit(1, W, limited)
        assert (ad.rec_wob, ad.rec_rpm) == (min(w0 + dw, ad.e_wmax), r0 + dr), (W, limited)
    # a table whose RPM step is already the larger drop keeps it
    ad, (w0, r0) = _whirl_at_rop_limit(1, 300, mitigation=[[-200, 1000], [200, -6000], [-200, -1000], [-200, 0]])
    assert ad.rec_rpm == max(r0 - 6000, ad.e_rmin)
    # a whirl row that does not raise WOB is left alone
    ad, (w0, r0) = _whirl_at_rop_limit(1, 300, mitigation=[[-200, 1000], [0, -500], [-200, -1000], [-200, 0]])
    assert (ad.rec_wob, ad.rec_rpm) == (w0, r0 - 500)


def test_whirl_at_the_rop_limit_from_lateral_shocks_alone_takes_the_same_path():
    """Shocks without another dysfunction get the whirl row, so at the ROP limit also
    its RPM-for-WOB action."""
    (dw, dr) = lab_mitigation()[A.MIT_WHIRL]
    ad, (w0, r0) = _whirl_at_rop_limit(1, 300, frame=(A.FORM_UNKNOWN, 0, 0, 0, 0, 1))
    assert ad.rec_rpm == r0 * 300 // (300 + dw) < r0 + dr


def test_whirl_reported_on_the_tick_a_new_formation_is_confirmed_still_sees_the_rop_limit():
    """The tick that confirms a formation starts a new search; the last second's
    measurements (ROP limiter bound, mean WOB) belong to the second, not to the search,
    so a whirl in the same frame still gets its WOB through RPM - from the new
    formation's start point."""
    (dw, dr) = lab_mitigation()[A.MIT_WHIRL]
    ad, _ = make(use_dh=1)
    rubber = CLASSES.index("rubber")
    depth = _past_guard_at_rop_limit(ad, 300)
    for t in range(ad.form_confirm):
        depth += 50
        ad.on_downhole(rubber, 15, 0, 1 if t == ad.form_confirm - 1 else 0, 0, 0)
        _second(ad, 300, 100, ad.rec_rpm, depth, True)
    start = ad.ftab[4 * rubber + 1]
    assert ad.formation == rubber and start > 0
    assert ad.reason == A.R_DYS and ad.mitigating == 1 << A.MIT_WHIRL
    assert ad.rec_rpm == max(start * 300 // (300 + dw), ad.e_rmin) < start + dr
