"""The MSE auto-driller: the rig controller's supervisory loop (1 Hz) that chooses the
WOB and RPM set points by minimising Mechanical Specific Energy (thesis 1.3.3, 4.1.5,
figs. 4.7-4.10).  Pure integer logic, no hardware, no clock: :meth:`sample` every
control step, :meth:`tick` once a second.

Units: force 0.1 N (_dn), speed 0.1 rpm (_drpm), torque 0.01 N·m (_cnm), depth
0.1 mm (_dmm), ROP µm/s (_umps), MSE kPa (_kpa), time in ticks (seconds).

**MSE** (Teale, SI: MSE = W/A + 2π·N·T/(A·ROP), N in rev/s) from the means over a
measurement window, in kPa::

    term1 = mulsh(W_dn, k1)                    k1 = 1/(10·A·1000)              kPa per 0.1 N
    a     = mulsh(min(T_cnm, Tmax) << P, k2)   k2 = 2π/(60·A) · 2**G / 2**P    (a < 2**29)
    term2 = mulsh(a // ROP_umps, N_drpm, G)     = 2π·N·T/(A·ROP) in kPa
    (floors at each step; ROP below ``rop_min_umps`` gives no MSE: the window is
    repeated, never compared)

with A the bit area (m²); ``k1``, ``k2``, ``G``, ``Tmax`` (1.5x the trip torque) and
``P`` come from the host (``rigloop.firmware_tools.fwconfig``), which chooses P so that Tmax << P
<= 2**29 (full use of mulsh's 29-bit input) and G so that ``a`` stays below 2**28
at Tmax: every intermediate is inside ±2**30.

**Step test** (one parameter at a time, WOB then RPM).  After each change the
parameter *settles* for ``settle_s`` ticks, then the means of WOB, torque, RPM and
the depth drilled are taken over the rest of the ``dwell_s`` window.  Against the
previous level's MSE, with a tolerance of ``tol`` (relative) plus 1/dd, dd the depth
drilled in the shallower window in 0.1 mm (what the depth's resolution alone can
make of two windows' MSE):

- lower: keep the new level and step again the same way;
- unchanged: prefer the larger parameter - going up, keep the new level and go on
  (unchanged against the best level of this search, so rises cannot add up); going
  down, go back up and stop;
- higher: go back; if it was the first step up, try down, else stop;
- a step down that drilled faster than the base (beyond 1/dd): taken as a softer
  rock under the test, the comparison is void - that window is the new base and the
  search tries upwards again (``voids``; once per parameter search, since balling
  past the founder or a step that ends a whirl also drills faster).

A search of one parameter also stops at the envelope's edge and after
``max_steps`` steps.  **Founder point** (WOB): ROP per WOB over each step up is
compared with the steepest slope seen in this search (the linear part); a step
whose slope is below ``founder`` times it is past the founder point: back to the
level before it, WOB search over.  **Torque**: a second whose mean torque - scaled
by set point / mean WOB (at least 3/4) when the WOB overshoots its set point, see
:func:`_tq_at_sp` - is above ``torque_near`` of the torque limit is never kept: WOB
goes one step down and that level becomes the WOB ceiling of the search; this is
checked every tick in every phase and mode.

**ROP limit** (``rop_limit_rpm`` = 1, off by default): a second in which the ROP limiter drove (90 % of the steps) with the
mean WOB below 80 % of the recommendation steps RPM down one step and holds (reason
ROP_LIMIT): at a fixed ROP, less RPM is less rubbing energy and more depth of cut
(away from whirl); again after ``settle_s`` + 1 ticks while it lasts.

**Hold** at the optimum: each completed window's MSE (in Q8 of the first hold
window's) goes into a least-squares line over the last ``hold_n`` windows; a window
outside prediction ± max(ci_k·s·1.125, band_min) (s the residual standard error,
1.125 ≈ sqrt(1 + 1/n) for n = 6..10) for ``out_n`` windows in a row restarts the
search (reason MSE_CHANGE): a new formation, a dysfunction or bit damage.

**Downhole results** (``DownholeResult`` frames, used when ``use_downhole``): a
formation reported with at least ``min_conf`` (of 15) for ``form_confirm_s`` ticks
that differs from the current one restarts the search from that formation's row of
the envelope table (start WOB, start RPM, WOB max, RPM max; an empty row keeps the
operator envelope); a dysfunction triggers the mitigation table (``MIT_*`` rows,
ΔWOB and ΔRPM per severity level, which also bound every later search until the
formation changes, the results go stale or a restart command: see :meth:`_mitigate`); a dysfunction still reported ``mit_wait_s`` ticks after an action
(the uplink's latency plus settling) gets the next action.  Whirl while the ROP
limiter binds (the WOB on bit well under its set point) gets its ΔWOB through RPM:
at a fixed ROP the WOB goes as 1/RPM, so RPM x W/(W + ΔW) when that is the lower RPM.  Lateral shocks reported
without another dysfunction get the whirl row (wall impacts are whirl's signature).  Reports during the first
``settle_s + mit_wait_s`` ticks after drilling starts are not acted on: the tag
transient (WOB still ramping at full RPM) whirls any bit for a moment.  No result for ``stale_s`` ticks: surface-only optimisation,
reported (AdDownhole STALE), never a change of set points by itself.

Errors: none raised by :meth:`sample` / :meth:`tick`; :meth:`set_wob_env` and
:meth:`set_rpm_env` return False (nothing changed) for an envelope that is inverted,
outside the rig's limits or has a step of 0 or wider than the range.
"""
import array

from fx import mulsh, sat, LIM

try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

MODE_OFF = const(0)
MODE_ADVISORY = const(1)
MODE_AUTONOMOUS = const(2)

PH_IDLE = const(0)
PH_SETTLE = const(1)
PH_WOB = const(2)
PH_RPM = const(3)
PH_HOLD = const(4)
PH_MITIGATE = const(5)

R_NONE = const(0)
R_START = const(1)
R_MSE = const(2)
R_FORMATION = const(3)
R_DYS = const(4)
R_TORQUE = const(5)
R_FOUNDER = const(6)
R_ENVELOPE = const(7)
R_DRILLER = const(8)
R_STALE = const(9)
R_RESTART = const(10)
R_MAX_STEPS = const(11)
R_ROP_LIMIT = const(12)

DH_NOT_USED = const(0)
DH_FRESH = const(1)
DH_STALE = const(2)

# mitigation table rows (config "mitigation"): [dwob_dn, drpm_drpm] per severity level
MIT_STICK_SLIP = const(0)
MIT_WHIRL = const(1)
MIT_BOUNCE = const(2)
MIT_TORQUE = const(3)
N_MIT = const(4)

FORM_UNKNOWN = const(15)
N_FORM = const(15)
HOLD_MAX = const(16)


def isqrt(n):
    """Floor square root of 0 <= n < 2**30 (Newton, no allocation)."""
    if n <= 0:
        return 0
    x = n
    y = (x + 1) >> 1
    while y < x:
        x = y
        y = (x + n // x) >> 1
    return x


TQ_SCALE_MIN = const(12288)   # Q14 0.75: the least _tq_at_sp scales a torque by
VOID_MAX = const(1)           # voided comparisons allowed per parameter search


def _tq_at_sp(t_cnm, w_dn, sp_dn):
    """The torque the set point will leave once the WOB loop has settled: bit torque
    goes as WOB (T = mu*W*D/3), so a second's mean torque ``t_cnm`` at a mean WOB
    ``w_dn`` above the set point ``sp_dn`` (the overshoot as the bit enters a harder
    layer) is scaled by sp/w.  The scale is bounded at 3/4 (an overshoot of a third;
    a larger one is not a transient the WOB loop is about to remove - a stuck bit, a
    feed at its speed limit - and its torque counts); scaling the whole torque ignores
    the off-bottom part, which that bound also limits.  Never scaled up: a WOB under
    its set point (the ROP limiter, off bottom) leaves the torque as measured."""
    if w_dn <= sp_dn or sp_dn <= 0:
        return t_cnm
    while w_dn >= 32768:              # keep sp << 14 inside 2**29 (field WOBs)
        w_dn >>= 1
        sp_dn >>= 1
    r = (sp_dn << 14) // w_dn         # Q14, below 1
    if r < TQ_SCALE_MIN:
        r = TQ_SCALE_MIN
    return mulsh(t_cnm, r, 14)


def _frac(b, tol_q8, dq):
    """The step test's tolerance in kPa for a reference MSE ``b`` (kPa, >= 0):
    b*tol_q8/256 + b/dq, the first split so that no product passes 2**30 (b up to
    LIM, tol_q8 < 256)."""
    return (b >> 8) * tol_q8 + (((b & 255) * tol_q8) >> 8) + b // dq


def mse_kpa(wob_dn, torque_cnm, drpm, rop_umps, k):
    """Teale's MSE (kPa) of window means; ``k`` = (k1_m, k1_s, k2_m, k2_s, G,
    rop_min_umps, Tmax, P).  Returns -1 when ROP is below rop_min (no meaningful MSE)."""
    if rop_umps < k[5] or rop_umps <= 0:
        return -1
    t1 = mulsh(sat(wob_dn, 0, LIM), k[0], k[1])
    a = mulsh(sat(torque_cnm, 0, k[6]) << k[7], k[2], k[3])
    q = a // rop_umps
    t2 = mulsh(q, sat(drpm, 0, 32767), k[4])
    return sat(t1 + t2, 0, LIM)


class AutoDriller:
    def __init__(self, cfg, wob_max_dn, rpm_max_drpm):
        """``cfg``: the config's "autodrill" section; ``wob_max_dn`` / ``rpm_max_drpm``:
        the rig's hardware limits (the envelope is refused beyond them)."""
        self.hw_wob = wob_max_dn
        self.hw_rpm = rpm_max_drpm
        self.mode = cfg["mode"]
        self.use_dh = cfg["use_downhole"]
        m = cfg["mse"]
        self.k = (m["k1"][0], m["k1"][1], m["k2"][0], m["k2"][1], m["g"], cfg["rop_min_umps"],
                  m["t_max_cnm"], m["t_shift"])
        self.tol = cfg["tol_q8"]
        self.founder = cfg["founder_q8"]
        self.tq_near = cfg["torque_near_q8"]
        self.ci_k = cfg["ci_k_q8"]
        self.hold_n = cfg["hold_n"]
        self.out_n = cfg["out_n"]
        self.band_min = cfg["band_min_q8"]
        self.stale = cfg["stale_s"]
        self.form_confirm = cfg["form_confirm_s"]
        self.min_conf = cfg["min_conf"]
        self.mit_wait = cfg["mit_wait_s"]
        self.rl_rule = cfg["rop_limit_rpm"]
        # operator envelope (validated at config load and by set_*_env)
        self.e_wmin = cfg["wob_min_dn"]
        self.e_wmax = cfg["wob_max_dn"]
        self.e_wstep = cfg["wob_step_dn"]
        self.e_rmin = cfg["rpm_min_drpm"]
        self.e_rmax = cfg["rpm_max_drpm"]
        self.e_rstep = cfg["rpm_step_drpm"]
        self.settle_cfg = cfg["settle_s"]
        self.settle = self.settle_cfg
        self.dwell = cfg["dwell_s"]
        self.max_steps = cfg["max_steps"]
        # formation table: N_FORM rows of (wob_start, rpm_start, wob_max, rpm_max); -1 = none
        ft = array.array("i", [-1] * (4 * N_FORM))
        rows = cfg["formations"]
        for i in range(len(rows)):
            r = rows[i]
            if len(r) == 4:
                for j in range(4):
                    ft[4 * i + j] = r[j]
        self.ftab = ft
        mt = array.array("i", [0] * (2 * N_MIT))
        mit = cfg["mitigation"]
        for i in range(N_MIT):
            mt[2 * i] = mit[i][0]
            mt[2 * i + 1] = mit[i][1]
        self.mtab = mt
        self.hold_y = array.array("i", [0] * HOLD_MAX)   # Q8 MSE of the hold windows (ring)
        # --- outputs ---
        self.rec_wob = 0
        self.rec_rpm = 0
        self.phase = PH_IDLE
        self.reason = R_NONE
        self.mse = 0             # kPa, last window (0 none)
        self.mse_pred = 0        # kPa, hold prediction (0 outside hold)
        self.mse_band = 0        # kPa, half width of the hold interval
        self.founder_wob = 0
        self.mitigating = 0      # bit mask: MIT_* bits
        self.searches = 0
        self.restarts = 0
        self.steps = 0
        self.dh_state = DH_NOT_USED
        self.formation = FORM_UNKNOWN
        # --- downhole inputs (DownholeResult) ---
        self.dh_age = LIM
        self.dh_form = FORM_UNKNOWN
        self.dh_conf = 0
        self.dh_sev = array.array("b", [0, 0, 0, 0])   # stick-slip, whirl, bounce, shock
        self.form_cand = FORM_UNKNOWN
        self.form_count = 0
        self.dys_guard = 0
        # last second's measurements, refreshed by every tick (not search state: a
        # search that starts on the tick keeps them)
        self.rl_bind = False     # the ROP limiter drove with the WOB well under its set point
        self.mw_s = 0            # mean WOB, 0.1 N
        self._clear_mitigation()
        self._reset_state()

    # ------------------------------------------------------------- envelope
    def set_wob_env(self, lo, hi, step):
        if not (0 < lo < hi <= self.hw_wob) or step <= 0 or step > hi - lo:
            return False
        self.e_wmin = lo
        self.e_wmax = hi
        self.e_wstep = step
        self._clamp_limits()
        return True

    def set_rpm_env(self, lo, hi, step, dwell, max_steps):
        if not (0 < lo < hi <= self.hw_rpm) or step <= 0 or step > hi - lo:
            return False
        if not (2 <= dwell <= 120) or not (1 <= max_steps <= 100):
            return False
        self.e_rmin = lo
        self.e_rmax = hi
        self.e_rstep = step
        self.dwell = dwell
        # the configured settling time, shortened only while the dwell is too short for it
        self.settle = self.settle_cfg if self.settle_cfg < dwell else dwell - 1
        self.max_steps = max_steps
        self._clamp_limits()
        return True

    def _clamp_limits(self):
        """Limits of the search = operator envelope ∩ formation row (fresh downhole
        only) ∩ mitigation bounds ∩ the torque ceiling."""
        self.w_lo = self.e_wmin
        self.w_hi = self.e_wmax
        self.r_lo = self.e_rmin
        self.r_hi = self.e_rmax
        if self.formation != FORM_UNKNOWN and self.dh_state == DH_FRESH:
            b = 4 * self.formation
            if self.ftab[b + 2] > 0:
                self.w_hi = sat(self.ftab[b + 2], self.e_wmin, self.e_wmax)
            if self.ftab[b + 3] > 0:
                self.r_hi = sat(self.ftab[b + 3], self.e_rmin, self.e_rmax)
        # mitigation bounds (this formation's): the search does not walk back into the dysfunction
        self.w_lo = sat(self.m_wlo, self.w_lo, self.w_hi)
        self.w_hi = sat(self.m_whi, self.w_lo, self.w_hi)
        self.r_lo = sat(self.m_rlo, self.r_lo, self.r_hi)
        self.r_hi = sat(self.m_rhi, self.r_lo, self.r_hi)
        # the torque ceiling belongs to the search: it outlives this reset (downhole
        # going stale, a new operator envelope); only a new search clears it
        self.w_hi = sat(self.tq_hi, self.w_lo, self.w_hi)
        self.rec_wob = sat(self.rec_wob, self.w_lo, self.w_hi)
        self.rec_rpm = sat(self.rec_rpm, self.r_lo, self.r_hi)

    # ------------------------------------------------------------- state
    def _reset_state(self):
        self.t_in = 0            # ticks since the last set-point change
        self.sec_n = 0           # samples in the current second
        self.s_w = 0
        self.s_t = 0
        self.s_r = 0
        self.w_n = 0             # seconds in the measurement window
        self.w_w = 0
        self.w_t = 0
        self.w_r = 0
        self.w_d0 = 0            # depth at the start of the window
        self.depth = 0
        self.dir = 1
        self.first = True        # first step of this parameter's search
        self.base_val = 0
        self.base_mse = -1
        self.base_rop = 0
        self.base_dd = 0         # 0.1 mm drilled in the base window
        self.slope_max = 0       # steepest ROP/WOB slope of this search, Q8 µm/s per 0.1 N
        self.voids = 0           # step comparisons voided by a softer rock (this search)
        self.void_par = 0        # the same, this parameter's (WOB or RPM) part of it
        self.best_mse = -1       # kPa, the lowest window MSE kept in this parameter's search
        self.cand = 0
        self.hold_k = 0          # windows in the hold regression
        self.hold_ref = 0        # kPa of the first hold window
        self.out_count = 0
        self.tq_cool = 0
        self.rl_n = 0            # control steps of this second with the ROP limiter driving
        self.rl_cool = 0
        self.tq_hi = LIM         # WOB ceiling from torque back-offs in this search (LIM: none)

    def _clear_mitigation(self):
        """Drop the mitigation bounds (new formation, restart command, downhole lost)."""
        self.m_wlo = 0
        self.m_whi = LIM
        self.m_rlo = 0
        self.m_rhi = LIM
        self.mitigating &= 1 << MIT_TORQUE

    def stop(self):
        """Not drilling (any state but DRILLING/DRILL): idle, nothing recommended."""
        if self.phase != PH_IDLE:
            self.phase = PH_IDLE
            self._reset_state()

    def begin(self, wob_dn, drpm):
        """Drilling started (or restarted) at the driller's set points."""
        self.rec_wob = wob_dn
        self.rec_rpm = drpm
        self._clear_mitigation()
        self.mitigating = 0
        self.tq_hi = LIM                  # a new search: no torque ceiling yet
        self._clamp_limits()
        self._start_search(R_START)
        # the tag transient (WOB still ramping up at full RPM whirls the bit for a moment)
        # is not a dysfunction of the set points: reports during it are not acted on
        self.dys_guard = self.settle + self.mit_wait

    def resume(self):
        """Back on bottom after a drill-off check: the search goes on where it was,
        but the step under way starts its dwell again (its window held the lift and
        the WOB building up after the re-tag, not the set points' MSE), and the tag
        transient is not a dysfunction (as after :meth:`begin`)."""
        if self.phase == PH_IDLE:
            return
        self.sec_n = 0
        self.s_w = 0
        self.s_t = 0
        self.s_r = 0
        self.rl_n = 0
        self._new_window()
        self.dys_guard = self.settle + self.mit_wait

    def driller_override(self):
        """A set point from the driller while autonomous: the driller wins; the
        auto-driller drops to advisory and goes on recommending."""
        if self.mode == MODE_AUTONOMOUS:
            self.mode = MODE_ADVISORY
            self.reason = R_DRILLER

    def restart(self, why):
        if self.phase != PH_IDLE:
            self._start_search(why)

    def _start_search(self, why):
        keep_w = self.rec_wob
        keep_r = self.rec_rpm
        self._reset_state()
        self.rec_wob = keep_w
        self.rec_rpm = keep_r
        if why == R_RESTART:
            self._clear_mitigation()      # the operator asks for a fresh search
        if why == R_MSE or why == R_RESTART:
            self.mitigating &= ~(1 << MIT_TORQUE)
            self._clamp_limits()          # new conditions: the torque ceiling goes (mitigation bounds stay)
        self.reason = why
        self.phase = PH_WOB
        self.searches += 1
        if why != R_START:
            self.restarts += 1
        self.steps = 0
        self.mse_pred = 0
        self.mse_band = 0

    # ------------------------------------------------------------- inputs
    def on_downhole(self, form, conf, ss, wh, bo, sh):
        """A DownholeResult frame (formation index, 15 unknown; confidence 0..15;
        severities 0..2, 3 unknown)."""
        self.dh_age = 0
        self.dh_form = form
        self.dh_conf = conf
        s = self.dh_sev
        s[0] = ss
        s[1] = wh
        s[2] = bo
        s[3] = sh

    def sample(self, wob_dn, torque_cnm, drpm, depth_dmm):
        """One control step's measurements (call every step while drilling).  The
        controller also adds 1 to ``rl_n`` for each step its ROP limiter drives."""
        self.s_w += wob_dn
        self.s_t += torque_cnm
        self.s_r += drpm
        self.sec_n += 1
        self.depth = depth_dmm

    # ------------------------------------------------------------- the 1 Hz tick
    def tick(self, torque_limit_cnm, wob_sp_dn, rpm_sp_drpm):
        """One supervisory period (1 s), with the torque limit and the set points in
        force.  Updates rec_wob / rec_rpm and the status.  In advisory mode a window
        counts only while the set points in force equal the recommendation (the
        driller has accepted it)."""
        if self.phase == PH_IDLE:
            self.sec_n = 0
            self.s_w = 0
            self.s_t = 0
            self.s_r = 0
            return
        n = self.sec_n
        if n == 0:
            return
        mw = self.s_w // n
        mt = self.s_t // n
        mr = self.s_r // n
        rl = self.rl_n
        self.rl_n = 0
        self.sec_n = 0
        self.s_w = 0
        self.s_t = 0
        self.s_r = 0
        # the ROP limiter drove (90 % of the steps) with the WOB well under (80 %) the
        # recommendation: the ROP limit, not the WOB set point, decides the WOB on bit
        self.rl_bind = rl * 10 >= n * 9 and mw * 10 < self.rec_wob * 8
        self.mw_s = mw
        self._downhole()
        # torque near the limit: always, in every phase and mode (after a back-off the
        # WOB loop gets settle_s to bring the torque down before the next one)
        if self.tq_cool > 0:
            self.tq_cool -= 1
        elif _tq_at_sp(mt, mw, wob_sp_dn) * 256 > torque_limit_cnm * self.tq_near:
            self._torque_backoff()
            return
        if self._dysfunction():
            return
        # the ROP limiter binds with the WOB well under its set point: the ROP is fixed,
        # and at a fixed ROP less RPM means less rubbing energy (lower MSE) and more
        # WOB per revolution (away from whirl); step RPM down, hold and watch MSE
        if self.rl_cool > 0:
            self.rl_cool -= 1
        elif self.rl_rule and self.rl_bind and self.rec_rpm > self.r_lo:
            self.rec_rpm = sat(self.rec_rpm - self.e_rstep, self.r_lo, self.r_hi)
            self.reason = R_ROP_LIMIT
            self.rl_cool = self.settle + 1
            self.phase = PH_HOLD
            self.hold_k = 0
            self.out_count = 0
            self._new_window()
            return
        if self.mode == MODE_ADVISORY and (wob_sp_dn != self.rec_wob or rpm_sp_drpm != self.rec_rpm):
            self._new_window()            # advisory: a level is judged only once the driller applies it
            return
        self.t_in += 1
        if self.t_in <= self.settle:
            self.w_d0 = self.depth
            return
        self.w_n += 1
        self.w_w += mw
        self.w_t += mt
        self.w_r += mr
        if self.t_in < self.dwell:
            return
        wn = self.w_n
        dd = self.depth - self.w_d0                       # 0.1 mm drilled in the window
        rop = dd * 100 // wn                              # 0.1 mm over wn s -> µm/s
        W = self.w_w // wn
        T = self.w_t // wn
        N = self.w_r // wn
        e = mse_kpa(W, T, N, rop, self.k)
        self._new_window()
        if e < 0:
            return                      # not drilling enough to judge: measure again
        self.mse = e
        ph = self.phase
        if ph == PH_WOB or ph == PH_RPM:
            self._search(e, rop, dd)
        elif ph == PH_HOLD or ph == PH_MITIGATE:
            self._hold(e)

    def _new_window(self):
        self.t_in = 0
        self.w_n = 0
        self.w_w = 0
        self.w_t = 0
        self.w_r = 0
        self.w_d0 = self.depth

    # ------------------------------------------------------------- downhole
    def _downhole(self):
        if self.dh_age < LIM:
            self.dh_age += 1
        if not self.use_dh:
            if self.dh_state != DH_NOT_USED:
                self.dh_state = DH_NOT_USED   # switched off: as if it had never been used
                self.formation = FORM_UNKNOWN
                self._clear_mitigation()
                self._clamp_limits()
            return
        if self.dh_age > self.stale:
            if self.dh_state != DH_STALE:
                self.dh_state = DH_STALE
                self.reason = R_STALE
                self._clear_mitigation()
                self._clamp_limits()       # the formation's row and the mitigation bounds no longer apply
            return
        self.dh_state = DH_FRESH
        f = self.dh_form
        if f == FORM_UNKNOWN or f >= N_FORM or self.dh_conf < self.min_conf:
            self.form_count = 0
            return
        if f != self.form_cand:
            self.form_cand = f
            self.form_count = 1
        elif self.form_count < 1000:
            self.form_count += 1
        if self.form_count >= self.form_confirm and f != self.formation:
            self.formation = f
            self._clear_mitigation()
            b = 4 * f
            if self.ftab[b] > 0:
                self.rec_wob = self.ftab[b]
            if self.ftab[b + 1] > 0:
                self.rec_rpm = self.ftab[b + 1]
            self.tq_hi = LIM              # a new search: the old torque ceiling goes
            self._clamp_limits()
            self._start_search(R_FORMATION)

    def _dysfunction(self):
        """Apply the mitigation table to a fresh downhole dysfunction; True if acted
        (the tick's measurement is then discarded)."""
        if self.dys_guard > 0:
            self.dys_guard -= 1
            return False
        if self.dh_state != DH_FRESH:
            return False
        s = self.dh_sev
        row = -1
        lvl = 0
        for i in range(3):            # priority: stick-slip, whirl, bounce
            v = s[i]
            if 0 < v < 3:
                row = i
                lvl = v
                break
        if row < 0 and 0 < s[3] < 3:
            row = MIT_WHIRL               # lateral shocks alone: the bit is hitting the wall, treated as whirl
            lvl = s[3]
        if row < 0:
            if self.phase == PH_MITIGATE and self.t_in >= self.settle:
                self.phase = PH_HOLD      # cleared: hold here and watch MSE
                self.hold_k = 0
                self.out_count = 0
            return False
        if self.phase == PH_MITIGATE and self.t_in < self.mit_wait:
            self.t_in += 1                # give the last action time to work and to reach the surface
            # these ticks are not measured: the window's depth starts after them (else the
            # first window after the wait - cleared or stale - counts the whole wait's depth
            # over its few seconds: ROP several times too high, a bogus hold reference)
            self.w_d0 = self.depth
            return True
        self._mitigate(row, lvl)
        return True

    def _mitigate(self, row, lvl):
        """One mitigation action: the table's ΔWOB/ΔRPM times the severity level,
        inside the envelope.  The new levels also bound the rest of this search:
        a WOB that was lowered becomes the WOB ceiling, a WOB that was raised the
        floor, and the same for RPM, so the optimiser does not walk back into the
        dysfunction."""
        dw = self.mtab[2 * row] * lvl
        dr = self.mtab[2 * row + 1] * lvl
        w = sat(self.rec_wob + dw, self.w_lo, self.w_hi)
        r = self.rec_rpm + dr
        if row == MIT_WHIRL and dw > 0 and self.rl_bind and self.mw_s > 0:
            # whirl at the ROP limit: the WOB on bit is what the ROP limit leaves at this
            # RPM, so a higher WOB set point changes nothing.  At a fixed ROP the depth of
            # cut per revolution, and with it the WOB, goes as 1/RPM: the row's ΔWOB on
            # the bit needs RPM x W/(W + ΔW).  W and ΔW are halved together below 2**14
            # so that RPM (<= 2**16) x W stays under 2**30; exact for lab WOBs
            mw = sat(self.mw_s, 1, LIM)
            d = sat(dw, 0, LIM)
            while mw >= 16384:
                mw >>= 1
                d >>= 1
            r2 = sat(self.rec_rpm, 0, 65535) * mw // (mw + d)
            if r2 < r:
                r = r2
                dr = r - self.rec_rpm
        r = sat(r, self.r_lo, self.r_hi)
        if dw < 0:
            self.m_whi = w
        elif dw > 0:
            self.m_wlo = w
        if dr < 0:
            self.m_rhi = r
        elif dr > 0:
            self.m_rlo = r
        self.rec_wob = w
        self.rec_rpm = r
        self._clamp_limits()
        self.mitigating |= 1 << row
        self.reason = R_DYS
        self.phase = PH_MITIGATE
        self._new_window()

    def _torque_backoff(self):
        dw = self.mtab[2 * MIT_TORQUE]
        if dw >= 0:
            dw = -self.e_wstep
        # bounded by the operator envelope's minimum, not by w_lo: a mitigation floor
        # (a whirl's raised WOB) must not block the torque back-off
        w = sat(self.rec_wob + dw, self.e_wmin, self.w_hi)
        if w < self.w_lo:
            self.w_lo = w
        if w < self.w_hi:
            self.w_hi = w
        if w < self.tq_hi:
            self.tq_hi = w
        self.rec_wob = w
        self.mitigating |= 1 << MIT_TORQUE
        self.tq_cool = self.settle + 1
        self._new_window()
        if self.phase == PH_WOB:
            self._done(R_TORQUE)          # the WOB ceiling is found: on to RPM
        else:
            if self.phase == PH_RPM:
                self.base_mse = -1        # re-measure the RPM search's base at the lower WOB
            elif self.phase == PH_HOLD:
                self.hold_k = 0
                self.out_count = 0
            self.reason = R_TORQUE

    # ------------------------------------------------------------- step test
    def _val(self):
        return self.rec_wob if self.phase == PH_WOB else self.rec_rpm

    def _set(self, v):
        if self.phase == PH_WOB:
            self.rec_wob = v
        else:
            self.rec_rpm = v

    def _step_to(self, d):
        """Step the parameter by d*step from the base; False at the envelope's edge."""
        # the limits inline, not returned as a tuple: a tuple is a heap allocation on
        # MicroPython (MemoryError under heap_lock in every judged search window)
        if self.phase == PH_WOB:
            lo = self.w_lo
            hi = self.w_hi
            st = self.e_wstep
        else:
            lo = self.r_lo
            hi = self.r_hi
            st = self.e_rstep
        v = self.base_val + d * st
        if v > hi:
            v = hi
        if v < lo:
            v = lo
        if v == self.base_val:
            return False
        self.dir = d
        self.cand = v
        self._set(v)
        return True

    def _rebase(self, v, e, rop, dd):
        """The level ``v`` and its window (MSE kPa, ROP µm/s, 0.1 mm drilled) become
        the base that the next step is compared with."""
        self.base_val = v
        self.base_mse = e
        self.base_rop = rop
        self.base_dd = dd

    def _search(self, e, rop, dd):
        if self.base_mse < 0:
            # the level we are at becomes the base; make the first step up (or down)
            self._rebase(self._val(), e, rop, dd)
            self.best_mse = e
            if self.dir > 0 and self._step_to(1):
                return
            if self._step_to(-1):
                self.first = False
                return
            self._done(R_ENVELOPE)
            return
        self.steps += 1
        b = self.base_mse
        # the relative tolerance plus what the depth's resolution alone can make of two
        # windows: each ROP is the depth drilled over the window, read to 1 LSB (0.1 mm)
        # at both ends (error within +-1 LSB, sd 0.41 LSB per window, so 0.58/dd for the
        # relative difference of two), and MSE's rotary term goes as 1/ROP; 1/dd of the
        # shallower window is about 1.7 standard deviations.  At 0.3 mm/s a 2 s window
        # drills 6 LSB: 17 %; at 3 mm/s, 1.7 %.
        dq = dd if dd < self.base_dd else self.base_dd
        if dq < 1:
            dq = 1
        tol = _frac(b, self.tol, dq)
        br = self.base_rop
        if self.dir < 0 and rop > br + br // dq + 1 and self.void_par < VOID_MAX:
            # a step down that drilled faster, beyond the depth's resolution: the rock
            # got softer under the test (an assumption: below the founder point ROP
            # does not rise as WOB or RPM falls), so its lower MSE is the rock's, not
            # the step's.  The comparison is void: this window, in the new rock, is the
            # base, and the search tries upwards again.  Once per parameter search:
            # where the assumption fails (balling past the founder, a step down that
            # ends a whirl) a second one would ping-pong.
            self._rebase(self.cand, e, rop, dd)
            self.best_mse = e
            self.first = True
            self.slope_max = 0
            self.voids += 1
            self.void_par += 1
            if self.steps >= self.max_steps:
                self._done(R_MAX_STEPS)
            elif not self._step_to(1):
                self._done(R_ENVELOPE)
            return
        if self.phase == PH_WOB and self.dir > 0:
            dwob = self.cand - self.base_val
            slope = ((rop - self.base_rop) << 8) // dwob if dwob > 0 else 0     # Q8 µm/s per 0.1 N
            if slope > self.slope_max and self.first:
                self.slope_max = slope
            elif self.slope_max > 0 and slope * 256 < self.slope_max * self.founder:
                self.founder_wob = self.base_val
                self._set(self.base_val)
                self._done(R_FOUNDER)
                return
            if slope > self.slope_max:
                self.slope_max = slope
        best = self.best_mse
        if e < b - tol or (e <= best + _frac(best, self.tol, dq) and self.dir > 0):
            # better, or unchanged going up (prefer the larger): keep and go on.
            # "Unchanged" is judged against the best level of this search, not the last
            # one, so that rises each inside the tolerance cannot add up.
            self._rebase(self.cand, e, rop, dd)
            if e < best:
                self.best_mse = e
            self.first = False
            if self.steps >= self.max_steps:
                self._done(R_MAX_STEPS)
            elif not self._step_to(self.dir):
                self._done(R_ENVELOPE)
            return
        # worse, or unchanged going down: back to the base
        self._set(self.base_val)
        if self.dir > 0 and self.first and e > b + tol:
            self.first = False
            if self._step_to(-1):
                return
        self._done(R_NONE)

    def _done(self, why):
        if why != R_NONE:
            self.reason = why
        if self.phase == PH_WOB:
            self.phase = PH_RPM
            self.base_mse = -1
            self.dir = 1
            self.first = True
            self.steps = 0
            self.void_par = 0
            return
        self.phase = PH_HOLD
        self.hold_k = 0
        self.out_count = 0

    # ------------------------------------------------------------- hold
    def _hold(self, e):
        """Regression of the hold windows' MSE (Q8 of the first one) on the window
        index; a window outside the prediction interval out_n times restarts."""
        self.phase = PH_HOLD
        if self.hold_k == 0:
            self.hold_ref = e if e > 0 else 1
        if e < (1 << 21):
            y = (e << 8) // self.hold_ref
        else:
            y = e // ((self.hold_ref >> 8) + 1)
        y = sat(y, 0, 4095)                # Q8 ratio to the first hold window, clamped to 16x
        n = self.hold_k
        hn = self.hold_n
        if n >= 3:
            m = n if n < hn else hn
            # least squares over the last m windows, x = 0..m-1 (oldest first)
            sy = 0
            sxy = 0
            for i in range(m):
                v = self.hold_y[(n - m + i) % HOLD_MAX]
                sy += v
                sxy += i * v
            sx = m * (m - 1) // 2
            sxx = m * (m - 1) * (2 * m - 1) // 6
            den = m * sxx - sx * sx
            b16 = ((m * sxy - sx * sy) << 4) // den          # slope, Q4 of Q8 per window
            a16 = ((sy << 4) - b16 * sx) // m                 # intercept, Q4
            ss = 0
            for i in range(m):
                v = self.hold_y[(n - m + i) % HOLD_MAX]
                r = sat(v - ((a16 + b16 * i) >> 4), -4095, 4095)
                ss += r * r
            s = isqrt(ss // (m - 2))
            pred = (a16 + b16 * m) >> 4
            band = (s * self.ci_k * 9) >> 11                  # ci_k Q8 x 1.125
            if band < self.band_min:
                band = self.band_min
            # status in kPa: mulsh (exact floor for shift < 15, saturating) instead of
            # pred * hold_ref, which passes 2**30 once hold_ref is above ~4 GPa (slow ROP)
            self.mse_pred = mulsh(self.hold_ref, sat(pred, -32767, 32767), 8)
            self.mse_band = mulsh(self.hold_ref, sat(band, 0, 32767), 8)
            if y > pred + band or y < pred - band:
                self.out_count += 1
                if self.out_count >= self.out_n:
                    self._start_search(R_MSE)
                    return
                return                     # an outlier does not enter the fit
            self.out_count = 0
        self.hold_y[n % HOLD_MAX] = y
        self.hold_k = n + 1 if n < 1000 else n - HOLD_MAX + 1
