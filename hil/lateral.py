"""Lateral motion of the bit: a kinematic backward-whirl model with wall impacts.

Why kinematic.  A dynamic 2-DOF bit-centre model with a stiff wall contact and wall
friction (Jansen 1991; Leine 2002) needs a time step far below the whirl period
(the lab bit whirls at about 200 Hz at 600 rpm), i.e. 20-40 kHz, which costs
hundreds of microseconds per 2 kHz sample in CPython.  The model here keeps what the
sensors see of that solution and evaluates it in closed form, vectorised over a
block of samples:

- Rolling without slip on the wall of a hole of radius ``R_h`` ties the whirl angle
  to the bit rotation angle: with radial clearance ``delta = R_h - R_b`` the contact
  point has zero velocity when ``e * dpsi = -R_b * dtheta``, so at ``e = delta``
  ``psi = psi0 - rho * theta`` with ``rho = R_b / delta = D_bit / (D_hole - D_bit)``:
  backward whirl at ``f_w = rho * f_rot`` that stops when the bit stops (stick-slip)
  and reverses with it.
- The orbit radius ``e = s * delta`` with ``s`` in 0..1 ("whirl amplitude relative to
  the clearance") follows the whirl drive ``s*`` (the plant's whirl index, floored by
  an injected whirl) through a first-order lag ``tau``: a whirl develops and dies
  over a few tenths of a second.  ``s < 1`` stands for a developing or intermittent
  (partly slipping) whirl: its envelope is ``e``, its rate the rolling rate.
- Bit centre ``r = e u(psi)``, ``u = (cos psi, sin psi)``, ``u_perp = (-sin psi, cos psi)``
  in the hole frame (non-rotating, z along the hole).  Its acceleration in closed
  form: ``r'' = delta * [(s'' - s psi'^2) u + (2 s' psi' + s psi'') u_perp]`` with
  ``psi' = -rho omega``, ``psi'' = -rho alpha`` (bit rate and angular acceleration);
  at full rolling that is the centripetal ``delta (rho omega)^2`` towards the hole
  axis: 115 g for the lab bit at 600 rpm in a 30 mm hole (the 64 g accelerometer
  saturates, as real ones do in severe whirl).
- Wall impacts (lateral shocks): above an orbit fraction ``shock_s0`` the bit hits the
  wall at random, a Poisson process of ``shock_per_rev * (s - s0)/(1 - s0)`` impacts
  per whirl revolution.  Each impact is a radial (inward, -u) decaying ring at the
  sub's lateral mode ``shock_f_hz`` (damping ratio ``shock_zeta``) whose velocity
  amplitude is ``shock_cv`` times the orbital speed ``e |psi'|`` (times a random factor
  0.5..1.5): peak acceleration ``v * 2 pi f``.  The ring's tail is carried across
  blocks.

Everything is in the hole frame; :mod:`rigloop_hil.downhole` rotates it into the
sensor frame (which turns with the bit at ``theta``), where a backward whirl at
``rho f_rot`` appears at ``(rho + 1) f_rot``.
"""
from __future__ import annotations

import math

import numpy as np

TWO_PI = 2 * math.pi


class LateralBit:
    """Whirl orbit and wall impacts of the bit, per block of samples.

    Parameters
    ----------
    bit_d_m, hole_d_m : float
        Bit and hole diameters (m); ``hole_d_m > bit_d_m``.
    tau_s : float
        Time constant of the orbit amplitude (s).
    fs_hz : float
        Sample rate of the blocks (Hz).
    shock_s0, shock_per_rev, shock_f_hz, shock_zeta, shock_cv : float
        Wall-impact model (see the module docstring).
    rng : numpy.random.Generator
        Randomness of the impacts (seeded by the caller).
    """

    def __init__(self, bit_d_m: float, hole_d_m: float, tau_s: float, fs_hz: float,
                 shock_s0: float, shock_per_rev: float, shock_f_hz: float, shock_zeta: float,
                 shock_cv: float, rng: np.random.Generator):
        if not hole_d_m > bit_d_m > 0:
            raise ValueError(f"hole diameter {hole_d_m} m must exceed the bit diameter {bit_d_m} m")
        self.delta = (hole_d_m - bit_d_m) / 2          # radial clearance (m)
        self.rho = bit_d_m / (hole_d_m - bit_d_m)       # whirl / rotation rate ratio when rolling
        self.tau = tau_s
        self.h = 1.0 / fs_hz
        self.s = 0.0                                    # orbit amplitude / clearance
        self.s0, self.per_rev, self.cv = shock_s0, shock_per_rev, shock_cv
        self.rng = rng
        w = TWO_PI * shock_f_hz
        nk = max(4, int(math.ceil(5.0 / (shock_zeta * w * self.h))))   # five decay times
        tk = np.arange(nk) * self.h
        self.w_shock = w
        # unit-velocity ring: acceleration of a decaying sinusoid whose velocity amplitude is 1 m/s
        self.kernel = w * np.sin(w * tk + 0.5 * math.pi) * np.exp(-shock_zeta * w * tk)
        self.tail = np.zeros((2, nk - 1))              # ring carried into the next block
        self.impacts = 0

    def block(self, theta: np.ndarray, omega: np.ndarray, alpha: np.ndarray, s_target: float) -> dict:
        """Orbit and accelerations at the samples of one block.

        ``theta`` bit rotation angle (rad, continuous), ``omega`` bit rate (rad/s),
        ``alpha`` bit angular acceleration (rad/s^2), arrays of the block's length;
        ``s_target`` the whirl drive (0..1) for the block.  Returns hole-frame arrays
        ``rx, ry`` (m), ``vx, vy`` (m/s), ``ax, ay`` (m/s^2, orbit + impacts), ``s``
        (orbit fraction) and ``n_impacts``.
        """
        n = len(theta)
        s_t = min(1.0, max(0.0, s_target))
        k = np.arange(1, n + 1) * self.h
        dec = np.exp(-k / self.tau)
        s = s_t + (self.s - s_t) * dec
        sd = (s_t - s) / self.tau
        sdd = -sd / self.tau
        self.s = float(s[-1])
        d, rho = self.delta, self.rho
        psi = -rho * theta
        c, sn = np.cos(psi), np.sin(psi)
        pd = -rho * omega
        pdd = -rho * alpha
        ar = d * (sdd - s * pd * pd)          # radial (along u)
        at = d * (2 * sd * pd + s * pdd)      # tangential (along u_perp)
        ax = ar * c - at * sn
        ay = ar * sn + at * c
        e = d * s
        vr, vt = d * sd, e * pd
        out = {"rx": e * c, "ry": e * sn, "vx": vr * c - vt * sn, "vy": vr * sn + vt * c,
               "ax": ax, "ay": ay, "s": s, "n_impacts": 0}
        # ---- wall impacts ----
        nt = self.tail.shape[1]
        shock = np.zeros((2, n + nt))
        shock[:, :nt] = self.tail
        hit_any = False
        if self.per_rev > 0 and s.max() > self.s0:
            level = np.clip((s - self.s0) / (1.0 - self.s0), 0.0, 1.0)
            rate = self.per_rev * level * np.abs(pd) / TWO_PI        # impacts per second
            hits = np.nonzero(self.rng.random(n) < rate * self.h)[0]
            if hits.size:
                hit_any = True
                v = self.cv * e[hits] * np.abs(pd[hits]) * self.rng.uniform(0.5, 1.5, hits.size)
                imp = np.zeros((2, n))
                imp[0, hits] = -v * c[hits]          # the wall pushes the bit towards the axis
                imp[1, hits] = -v * sn[hits]
                for j in range(2):
                    shock[j, :n + nt] += np.convolve(imp[j], self.kernel)[:n + nt]
                self.impacts += int(hits.size)
                out["n_impacts"] = int(hits.size)
        if hit_any or self.tail.any():
            out["ax"] = ax + shock[0, :n]
            out["ay"] = ay + shock[1, :n]
            self.tail = shock[:, n:n + nt].copy()
            if not hit_any and np.abs(self.tail).max() < 1e-9:
                self.tail[:] = 0.0
        return out
