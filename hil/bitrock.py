"""Bit-rock interaction: a Detournay-type drag-bit model (Detournay & Defourny 1992;
Detournay, Richard & Shepherd 2008) with Pessier-Fear friction, founder and velocity
weakening.  SI units.

With ``a`` the bit radius, ``d`` the depth of cut per revolution, ``W`` the weight on
bit and ``eps = CCS / efficiency`` the rock's intrinsic specific energy:

- wear-flat contact takes up to ``Wf* = sigma * a * l`` (``sigma`` = CCS, ``l`` the
  wear-flat length); below it the bit only rubs (d = 0);
- cutting takes the rest: ``Wc = zeta * eps * a * d``, so
  ``d = (W - Wf*) / (zeta * eps * a)``;
- founder: above the founder depth of cut ``d_f`` (cutter exposure, or a layer's
  cleaning limit) extra weight no longer cuts: ``d = d_f + s * (d_lin - d_f)``
  (``s`` = founder_slope) and the weight not carried by cutting goes to friction;
- torque on bit ``T = eps * a**2 * d / 2 + (2/3) * mu * Wf * a`` with
  ``Wf = W - Wc``: the cutting torque plus Pessier-Fear's friction torque on the
  weight the cutters do not carry (with no cutting it is exactly (2/3)*mu*WOB*r);
- velocity weakening (Stribeck): the torque is multiplied by
  ``1 + (vw_ratio - 1) * exp(-|omega| / vw_speed)``, so the static torque of a stuck
  bit is ``vw_ratio`` times the sliding torque - the source of stick-slip in a
  flexible string;
- whirl: an index 0..1, high at low WOB and high RPM (below ``whirl_wob_n``, above
  ``whirl_rpm``); whirl wastes cutting energy (up to 30 % lower depth of cut) -
  the only dysfunction that more WOB cures.

ROP = d * omega / (2*pi) (m/s).  MSE (Teale, SI) = W/A + 2*pi*N*T/(A*ROP).
"""
from __future__ import annotations

import math


def depth_of_cut(w: float, ccs: float, p, founder_doc: float | None, whirl: float) -> tuple[float, float]:
    """Depth of cut per revolution (m) and the weight carried by cutting (N)."""
    a = p.bit_radius_m
    eps = ccs / p.efficiency
    wf_star = ccs * a * p.wear_flat_m
    if w <= wf_star:
        return 0.0, 0.0
    k = p.zeta * eps * a
    d = (w - wf_star) / k
    df = founder_doc if founder_doc is not None else p.cutter_exposure_m
    if d > df:
        d = df + p.founder_slope * (d - df)
    d *= 1.0 - 0.3 * whirl
    return d, k * d


def whirl_index(w: float, rpm: float, p) -> float:
    if w <= 0.0 or rpm <= p.whirl_rpm:
        return 0.0
    x = (1.0 - w / p.whirl_wob_n) * min(1.0, (rpm - p.whirl_rpm) / p.whirl_rpm)
    if p.blades >= 3:
        x *= 0.5    # extended gauge / more blades stabilise the bit (thesis 4.1)
    return max(0.0, min(1.0, x))


def torque_on_bit(w: float, d: float, wc: float, ccs: float, mu: float, omega: float, p) -> float:
    """Torque on bit (N*m) resisting rotation at bit speed ``omega`` (rad/s)."""
    a = p.bit_radius_m
    eps = ccs / p.efficiency
    t = eps * a * a * d / 2 + (2.0 / 3.0) * mu * max(0.0, w - wc) * a
    return t * (1.0 + (p.vw_ratio - 1.0) * math.exp(-abs(omega) / p.vw_speed_rad_s))


def mse_pa(w: float, torque: float, rpm: float, rop: float, area: float, rop_min: float = 1e-6) -> float:
    """Mechanical specific energy (Pa); ``rop`` below ``rop_min`` m/s returns NaN."""
    if rop < rop_min:
        return float("nan")
    return w / area + 2 * math.pi * (rpm / 60.0) * torque / (area * rop)
