"""Drill-plan kinematic simulator (thesis 2.2.6-2.2.7): a plan of rotate / slide / hold
segments, propagated in time with distance-triggered mode changes and stand
connections, and the near-bit sensor measurements it generates (accelerometer with
vibration, gyro, magnetometer with earth field and drill-string / BHA interference,
strain) with noise and bias, plus the truth (attitude, angles, depth, position, mode).
See docs/orientation.md "Drill-plan simulator".

Use::

    plan = DrillPlan().rotate(90).slide(15, 45).rotate(90).hold()
    rec = plan.simulate(duration_s=3600.0, fs_hz=1000.0, sensors="default", seed=1)
    rec.acc, rec.gyro, rec.mag, rec.strain           # (n, 3) (n, 3) (n, 3) (n, 4), SI / uT
    rec.q_true, rec.azimuth_deg, rec.inclination_deg, rec.toolface_deg, rec.md_m, rec.pos_ned_m, rec.mode
    rec.to_npy("run.npy"); rec.to_csv("run.csv"); rec.plot("run.png")

Frames and conventions (shared with the orientation filter):

- Earth frame NED (x north, y east, z down), SI units.
- Sensor frame (rotates with the string): z along the tool axis pointing downhole, x/y
  lateral, right-handed (``firmware/shorthop_tx/tx_sensors.py``).  gyro_z > 0 for
  drilling rotation (clockwise seen from surface).
- Attitude quaternion ``q = (w, x, y, z)`` maps sensor vectors to earth:
  ``v_earth = q (x) v_sensor (x) q*``; ``R(q)`` is the sensor->NED matrix.
- 3-2-3 Euler angles: ``R = Rz(azimuth) Ry(inclination) Rz(toolface)``.  The tool axis
  in NED is ``(sin I cos A, sin I sin A, cos I)``: inclination 0 is vertical down,
  azimuth from north towards east.  The toolface is the angle of the sensor x axis
  from the high side (gravity toolface).  Near vertical (I < 0.05 deg) azimuth is set
  to 0 and the whole heading goes into the toolface (toolface = angle of sensor x
  from north, a magnetic toolface); near I = 180 deg likewise (only A - T is defined).

Kinematics.  The attitude is ``q = q_H (x) qz(phi)``: ``q_H`` is a rotation-minimising
hole frame (its angular rate has no component along the tool axis) and ``phi`` the
string's rotation angle about the tool axis.  The plan is cut into phases of
constant parameters (string rate constant, a linear ramp, or an orientation bump;
ROP constant; hole curvature constant in the hole frame), so the quaternion
kinematics ``dq/dt = 1/2 q (x) omega`` have a closed-form solution per phase: ``q_H``
turns about a fixed hole-frame axis at ``kappa * ROP``, ``phi`` is a polynomial /
trigonometric function of time, the position follows the circular arc.  Every sample
is computed from that exact solution (vectorised), and the gyro is the exact
instantaneous sensor-frame rate ``omega_s = Rz(phi)^T omega_H + dphi/dt z``; so
integrating the gyro reproduces ``q_true`` to within the integrator's error
(:func:`integrate_gyro`).  No earth rate is in the gyro (attitudes are relative to
NED, not inertial space).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypedDict

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = [
    "G", "FT", "VERTICAL_DEG", "MODES", "CSV_HEADER", "NPY_COLUMNS",
    "quat_mul", "quat_conj", "quat_rotate", "quat_to_matrix", "quat_to_euler_323", "euler_323_to_quat",
    "integrate_gyro", "earth_field_ned",
    "DrillParams", "SensorParams", "Vibration", "NO_VIBRATION",
    "sensors_default", "sensors_ideal", "sensors_interference", "SENSOR_SETS",
    "DrillPlan", "DrillRecord", "Phase",
]

G = 9.80665                 # m/s^2, standard gravity
FT = 0.3048                 # m per ft
VERTICAL_DEG = 0.05         # below this inclination (or above 180 - this) azimuth is reported 0
TWO_PI = 2.0 * math.pi
RPM = TWO_PI / 60.0         # rad/s per rpm
DLS_UNIT = math.radians(1.0) / 30.0   # rad/m per deg/30 m
MODES = ("rotate", "slide", "hold", "connection", "orient")
_M = {m: i for i, m in enumerate(MODES)}
NPY_COLUMNS = ("t", "gyro_x", "gyro_y", "gyro_z", "acc_x", "acc_y", "acc_z", "mag_x", "mag_y", "mag_z")
CSV_HEADER = ("t,gyro_x,gyro_y,gyro_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,qw,qx,qy,qz,"
              "azimuth_deg,inclination_deg,toolface_deg,md_m")
_CHUNK = 1 << 18            # samples per vectorised block (bounds the temporaries)


# ============================================================================ quaternions
def quat_mul(a, b) -> np.ndarray:
    """Hamilton product ``a (x) b`` of quaternions (w, x, y, z); broadcasts over leading axes."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    aw, ax, ay, az = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    bw, bx, by, bz = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack((aw * bw - ax * bx - ay * by - az * bz,
                     aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw), axis=-1)


def quat_conj(q) -> np.ndarray:
    """Conjugate (the inverse of a unit quaternion)."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix (..., 3, 3) of unit quaternion(s) (..., 4): sensor -> NED."""
    q = np.asarray(q, dtype=float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def quat_rotate(q, v) -> np.ndarray:
    """``q (x) v (x) q*``: sensor-frame vector(s) ``v`` (..., 3) to NED."""
    return np.einsum("...ij,...j->...i", quat_to_matrix(q), np.asarray(v, dtype=float))


def _wrap360(a: np.ndarray) -> np.ndarray:
    a = np.mod(a, 360.0)
    return np.where(a >= 360.0, 0.0, a)


def quat_to_euler_323(q):
    """3-2-3 Euler angles of attitude quaternion(s): ``(azimuth_deg, inclination_deg,
    toolface_deg)`` with ``R(q) = Rz(az) Ry(inc) Rz(tf)`` (sensor -> NED).

    Azimuth and toolface wrap to [0, 360), inclination in [0, 180].  Near vertical
    (inc < ``VERTICAL_DEG``) the azimuth is 0 and the toolface carries the whole
    heading (angle of sensor x from north); near inc = 180 likewise (az = 0,
    R = Ry(180) Rz(tf)).  ``q`` may be (4,) (floats returned) or (n, 4) (arrays).
    """
    q = np.asarray(q, dtype=float)
    scalar = q.ndim == 1
    q = np.atleast_2d(q)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    r02 = 2 * (x * z + w * y)
    r12 = 2 * (y * z - w * x)
    r22 = 1 - 2 * (x * x + y * y)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    inc = np.degrees(np.arctan2(np.hypot(r02, r12), r22))
    az = np.degrees(np.arctan2(r12, r02))
    tf = np.degrees(np.arctan2(r21, -r20))
    top = inc < VERTICAL_DEG
    bot = inc > 180.0 - VERTICAL_DEG
    if top.any() or bot.any():
        r00 = 1 - 2 * (y * y + z * z)
        r10 = 2 * (x * y + w * z)
        r01 = 2 * (x * y - w * z)
        az = np.where(top | bot, 0.0, az)
        tf = np.where(top, np.degrees(np.arctan2(r10, r00)), tf)
        tf = np.where(bot, np.degrees(np.arctan2(r01, -r00)), tf)
    az, tf = _wrap360(az), _wrap360(tf)
    if scalar:
        return float(az[0]), float(inc[0]), float(tf[0])
    return az, inc, tf


def _qz(a):
    a = np.asarray(a, dtype=float)
    z = np.zeros_like(a)
    return np.stack((np.cos(a / 2), z, z, np.sin(a / 2)), axis=-1)


def _qy(a):
    a = np.asarray(a, dtype=float)
    z = np.zeros_like(a)
    return np.stack((np.cos(a / 2), z, np.sin(a / 2), z), axis=-1)


def euler_323_to_quat(azimuth_deg, inclination_deg, toolface_deg) -> np.ndarray:
    """Quaternion ``qz(az) (x) qy(inc) (x) qz(tf)`` (sensor -> NED), sign chosen with w >= 0.
    Scalars give (4,), arrays broadcast to (..., 4)."""
    a, i, t = (np.radians(np.asarray(v, dtype=float)) for v in (azimuth_deg, inclination_deg, toolface_deg))
    q = quat_mul(quat_mul(_qz(a), _qy(i)), _qz(t))
    return np.where(q[..., :1] < 0, -q, q)


def _rotvec_quat(rv) -> np.ndarray:
    """exp of a rotation vector (..., 3) -> quaternion (..., 4)."""
    rv = np.asarray(rv, dtype=float)
    th = np.linalg.norm(rv, axis=-1)
    half = th / 2
    # sin(th/2)/th without 0/0
    k = 0.5 * np.sinc(half / math.pi)
    return np.concatenate((np.cos(half)[..., None], rv * k[..., None]), axis=-1)


def integrate_gyro(q0, gyro, fs_hz: float, method: str = "trapezoid") -> np.ndarray:
    """Attitude history from a start attitude and gyro samples (rad/s, sensor frame).

    ``q[k+1] = q[k] (x) exp(w_k dt)`` with ``w_k`` the mean of samples k and k+1
    (``method="trapezoid"``, exact for rates linear in time about a fixed axis) or
    sample k (``"euler"``, zero-order hold).  Returns (n, 4), ``q[0] = q0``.  The
    sequential product is computed as a vectorised prefix scan (log2 n passes), so an
    hour at 1 kHz takes seconds.
    """
    g = np.asarray(gyro, dtype=float)
    n = g.shape[0]
    dt = 1.0 / fs_hz
    if method == "trapezoid":
        w = 0.5 * (g[1:] + g[:-1])
    elif method == "euler":
        w = g[:-1]
    else:
        raise ValueError(f"integrate_gyro: method {method!r}; choose trapezoid or euler")
    p = np.empty((n, 4))
    p[0] = np.asarray(q0, dtype=float)
    p[1:] = _rotvec_quat(w * dt)
    shift = 1
    while shift < n:          # Hillis-Steele inclusive scan, earlier factors on the left
        p[shift:] = quat_mul(p[:-shift], p[shift:])
        shift *= 2
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def earth_field_ned(total_ut: float, dip_deg: float, declination_deg: float) -> np.ndarray:
    """Earth field in NED (uT): ``F (cos I cos D, cos I sin D, sin I)``."""
    i, d = math.radians(dip_deg), math.radians(declination_deg)
    return total_ut * np.array([math.cos(i) * math.cos(d), math.cos(i) * math.sin(d), math.sin(i)])


# ============================================================================ parameters
def _collar_ei(od_in: float = 6.75, id_in: float = 2.8125, e_pa: float = 210e9) -> float:
    od, idd = od_in * 0.0254, id_in * 0.0254
    return e_pa * math.pi / 64 * (od ** 4 - idd ** 4)


@dataclass(frozen=True)
class DrillParams:
    """Rig and BHA numbers of the plan (SI unless the name says otherwise).

    ROP law (on bottom): depth of cut per bit revolution ``rop_k * WOB / (CCS * D_bit)``,
    so ``ROP = rop_k * WOB * N_bit / (CCS * D_bit)`` with ``N_bit`` in rev/s and the bit
    turning at string rpm + motor rpm.  Defaults (70 kN, 60 MPa, 8.5 in bit, k = 0.3):
    about 25 m/h rotating at 150 + 120 rpm and 11 m/h sliding on the motor alone.  A
    segment's ``rop_m_h`` overrides the law.
    """
    rpm: float = 150.0                  # string rpm while rotating
    motor_rpm: float = 120.0            # mud motor rpm (bit = string + motor, on bottom)
    wob_n: float = 70e3                 # weight on bit while drilling
    ccs_pa: float = 60e6                # rock confined compressive strength
    bit_diameter_m: float = 8.5 * 0.0254
    rop_k: float = 0.3                  # dimensionless cutting efficiency of the ROP law
    bit_mu: float = 0.5                 # torque on bit = mu WOB D / 3
    dls_deg_30m: float = 5.0            # motor build rate while sliding
    stand_m: float = 90 * FT            # a connection every stand (0 or inf: none)
    connection_s: float = 60.0          # stationary hold at a connection
    ramp_s: float = 3.0                 # string spin-up / spin-down (off bottom), 0 = step
    orient_s: float = 20.0              # turning the string to the slide toolface (off bottom)
    collar_ei_n_m2: float = field(default_factory=_collar_ei)   # BHA bending stiffness (6.75 x 2.8125 in steel)
    sensor_radius_m: float = 0.0        # accelerometer off the tool axis, along sensor x

    def __post_init__(self) -> None:
        for k in ("rpm", "motor_rpm", "wob_n", "rop_k", "bit_mu", "connection_s", "ramp_s", "sensor_radius_m",
                  "collar_ei_n_m2"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"DrillParams.{k} = {v!r} must be a finite number >= 0")
        for k in ("ccs_pa", "bit_diameter_m", "dls_deg_30m", "orient_s"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"DrillParams.{k} = {v!r} must be a finite number > 0")
        if not (isinstance(self.stand_m, (int, float)) and self.stand_m >= 0 and not math.isnan(self.stand_m)):
            raise ValueError(f"DrillParams.stand_m = {self.stand_m!r} must be >= 0 (0 or inf: no connections)")

    def rop_m_s(self, wob_n: float, bit_rpm: float) -> float:
        """The ROP law (m/s) at a WOB (N) and bit rate (rpm)."""
        return self.rop_k * wob_n * (bit_rpm / 60.0) / (self.ccs_pa * self.bit_diameter_m)


def _vec(v, n: int, name: str) -> tuple:
    t = tuple(float(x) for x in np.asarray(v, dtype=float).reshape(-1))
    if len(t) != n or not all(math.isfinite(x) for x in t):
        raise ValueError(f"SensorParams.{name} needs {n} finite numbers, got {v!r}")
    return t


@dataclass(frozen=True)
class SensorParams:
    """Near-bit instruments: noise (RMS per sample, white Gaussian), constant biases,
    earth field and magnetic interference.  Units: acc m/s^2, gyro rad/s, mag uT,
    strain (WOB N, torque N m, bending about x N m, bending about y N m).

    Magnetometer: ``mag = (I + soft_iron) R^T B_ned + mag_string_ut + mag_bha_ut +
    noise``: the drill-string magnetisation (a pole along the tool axis) and the BHA's
    hard-iron field are constant in the sensor frame (the sensor turns with them);
    ``mag_soft_iron`` (3x3, default 0) adds induced magnetisation.
    """
    name: str = "default"
    acc_noise: float = 0.02
    acc_bias: tuple = (0.010, -0.008, 0.012)
    gyro_noise: float = 0.002           # rad/s (0.11 deg/s)
    gyro_bias: tuple = (4e-4, -3e-4, 5e-4)   # rad/s (about 100 deg/h)
    mag_noise: float = 0.1              # uT
    mag_total_ut: float = 50.0
    mag_dip_deg: float = 70.0
    mag_declination_deg: float = 2.0
    mag_string_ut: tuple = (0.0, 0.0, 0.0)   # drill-string magnetisation (along z: axial)
    mag_bha_ut: tuple = (0.0, 0.0, 0.0)      # BHA hard iron
    mag_soft_iron: tuple = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    strain_noise: tuple = (500.0, 50.0, 50.0, 50.0)
    strain_bias: tuple = (0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for k in ("acc_noise", "gyro_noise", "mag_noise"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"SensorParams.{k} = {v!r} must be >= 0")
        if not (self.mag_total_ut > 0 and math.isfinite(self.mag_total_ut)):
            raise ValueError("SensorParams.mag_total_ut must be > 0")
        for k in ("acc_bias", "gyro_bias", "mag_string_ut", "mag_bha_ut"):
            object.__setattr__(self, k, _vec(getattr(self, k), 3, k))
        for k in ("strain_noise", "strain_bias"):
            object.__setattr__(self, k, _vec(getattr(self, k), 4, k))
        si = _vec(self.mag_soft_iron, 9, "mag_soft_iron")
        object.__setattr__(self, "mag_soft_iron", (si[0:3], si[3:6], si[6:9]))
        if any(v < 0 for v in self.strain_noise):
            raise ValueError("SensorParams.strain_noise must be >= 0")

    @property
    def b_ned(self) -> np.ndarray:
        return earth_field_ned(self.mag_total_ut, self.mag_dip_deg, self.mag_declination_deg)

    @property
    def interference_ut(self) -> np.ndarray:
        """The total hard-iron interference (sensor frame, uT)."""
        return np.asarray(self.mag_string_ut) + np.asarray(self.mag_bha_ut)


def sensors_default(**overrides) -> SensorParams:
    """MEMS-grade noise and bias, no magnetic interference (accuracy tests)."""
    p = SensorParams()
    return replace(p, **overrides) if overrides else p


def sensors_ideal(**overrides) -> SensorParams:
    """No noise, no bias, no interference: the sensors read the truth."""
    p = SensorParams(name="ideal", acc_noise=0.0, acc_bias=(0, 0, 0), gyro_noise=0.0, gyro_bias=(0, 0, 0),
                     mag_noise=0.0, strain_noise=(0, 0, 0, 0))
    return replace(p, **overrides) if overrides else p


def sensors_interference(**overrides) -> SensorParams:
    """The default instruments with 10 uT of hard-iron interference: drill-string
    magnetisation 8 uT along the tool axis plus a BHA term of 6 uT along sensor x
    (|(6, 0, 8)| = 10 uT; thesis: 8-10 uT of BHA/string interference)."""
    p = SensorParams(name="interference_10ut", mag_string_ut=(0.0, 0.0, 8.0), mag_bha_ut=(6.0, 0.0, 0.0))
    return replace(p, **overrides) if overrides else p


SENSOR_SETS = {"default": sensors_default, "ideal": sensors_ideal, "interference_10ut": sensors_interference}


@dataclass(frozen=True)
class Vibration:
    """Accelerometer vibration (translational only: it does not enter the attitude,
    so the gyro stays consistent with ``q_true``).

    - ``lateral_harmonics``: ((multiple of the string rotation, amplitude m/s^2), ...):
      a lateral vector turning at ``k * phi`` in the sensor frame, amplitude scaled by
      ``|string rpm| / rpm_ref`` (capped at 2);
    - ``lateral_rms``, ``axial_rms``: band-limited Gaussian noise (4th-order
      Butterworth band ``band_hz``, upper edge capped at 0.45 fs), RMS per axis.

    Everything is on only while the string turns or the bit is on bottom, so
    connections and holds are quiet (bias-estimation windows).
    """
    lateral_harmonics: tuple = ((1.0, 0.5), (3.0, 0.3))
    lateral_rms: float = 0.8
    axial_rms: float = 0.4
    band_hz: tuple = (5.0, 150.0)
    rpm_ref: float = 150.0

    def __post_init__(self) -> None:
        if self.lateral_rms < 0 or self.axial_rms < 0 or self.rpm_ref <= 0:
            raise ValueError("Vibration: lateral_rms, axial_rms must be >= 0, rpm_ref > 0")
        if not (0 < self.band_hz[0] < self.band_hz[1]):
            raise ValueError("Vibration.band_hz must be (low, high) with 0 < low < high")


NO_VIBRATION = Vibration(lateral_harmonics=(), lateral_rms=0.0, axial_rms=0.0)


# ============================================================================ timeline
@dataclass
class Phase:
    """A stretch of constant parameters (times s, angles rad, rates rad/s, lengths m).

    ``kind``: "const" (string rate w0), "ramp" (w0 -> w1 linearly), "bump" (turns the
    string by ``dphi`` with rate ``dphi/T (1 - cos(2 pi tau/T))``).  ``v`` is the ROP,
    ``kappa`` the hole curvature (1/m) towards ``b`` (unit, hole frame x/y) - the hole
    frame turns about ``u = z x b`` at ``kappa v``.  ``bend`` is the BHA's curvature
    vector (1/m, hole frame) for the bending channels.
    """
    t0: float
    T: float
    mode: str
    seg: int
    kind: str = "const"
    w0: float = 0.0
    w1: float = 0.0
    dphi: float = 0.0
    v: float = 0.0
    kappa: float = 0.0
    b: tuple = (1.0, 0.0)
    wob: float = 0.0
    torque: float = 0.0
    bend: tuple = (0.0, 0.0)
    # start state, set by DrillPlan.phases before the phase is used
    h0: np.ndarray | None = None      # hole-frame quaternion (4,)
    phi0: float = 0.0
    md0: float = 0.0
    pos0: np.ndarray | None = None    # position (3,), NED, m

    @property
    def t1(self) -> float:
        return self.t0 + self.T

    def spin(self, tau):
        """(phi, dphi/dt, d2phi/dt2) at times ``tau`` into the phase."""
        tau = np.asarray(tau, dtype=float)
        if self.kind == "const":
            return self.phi0 + self.w0 * tau, np.full_like(tau, self.w0), np.zeros_like(tau)
        if self.kind == "ramp":
            a = (self.w1 - self.w0) / self.T
            return self.phi0 + self.w0 * tau + 0.5 * a * tau * tau, self.w0 + a * tau, np.full_like(tau, a)
        x = TWO_PI / self.T
        r = self.dphi / self.T
        return (self.phi0 + r * (tau - np.sin(x * tau) / x), r * (1 - np.cos(x * tau)), r * x * np.sin(x * tau))

    def hole(self, tau):
        """(q_H (n, 4), md (n,), pos (n, 3), omega_H (3,)) at ``tau``."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        s = self.v * tau
        th = self.kappa * s
        bx, by = self.b
        u = np.array([-by, bx, 0.0])
        half = th / 2
        dq = np.empty((tau.size, 4))
        dq[:, 0] = np.cos(half)
        sh = np.sin(half)
        dq[:, 1] = u[0] * sh
        dq[:, 2] = u[1] * sh
        dq[:, 3] = 0.0
        assert self.h0 is not None and self.pos0 is not None, "Phase.hole before DrillPlan.phases set the start"
        qh = quat_mul(self.h0, dq)
        r = quat_to_matrix(self.h0)
        t_e = r[:, 2]
        b_e = r[:, 0] * bx + r[:, 1] * by
        c1 = s * np.sinc(th / math.pi)                       # sin(th)/kappa
        c2 = s * half * np.sinc(half / math.pi) ** 2         # (1 - cos th)/kappa
        pos = self.pos0 + c1[:, None] * t_e + c2[:, None] * b_e
        return qh, self.md0 + s, pos, self.kappa * self.v * u


def _fmt_seg(i: int, seg: dict) -> str:
    args = ", ".join(f"{k}={v!r}" for k, v in seg["args"].items() if v is not None)
    return f"DrillPlan segment #{i + 1} {seg['kind']}({args})"


def _num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class StartState(TypedDict):
    """:attr:`DrillPlan.start`: the start attitude (3-2-3 Euler, deg), measured depth (m)
    and sensor position (NED, m, shape (3,))."""
    azimuth_deg: float
    inclination_deg: float
    toolface_deg: float
    md_m: float
    pos_ned_m: np.ndarray


class DrillPlan:
    """A drill plan (thesis 2.2.6): rotate / slide segments and an optional final hold.

    Parameters
    ----------
    azimuth_deg, inclination_deg, toolface_deg : float
        Start attitude (3-2-3 Euler, see the module docstring).  Default vertical.
    md_m : float
        Start measured depth.  The first connection is one stand below it.
    pos_ned_m : 3 floats
        Start position of the sensor (NED, m).
    params : DrillParams
        Rig/BHA numbers; keyword ``overrides`` replace fields of it.

    Segments (each returns the plan, so calls chain; bad input raises ValueError
    naming the segment):

    - ``rotate(length_ft)`` or ``rotate(length_m=...)``: drill that far rotating at
      ``rpm``; the hole holds its direction unless ``build_deg_30m`` / ``walk_deg_30m``
      (rotary build towards the high side / walk to the right) are set.
    - ``slide(build_deg, toolface_deg)``: stop the string, turn it (clockwise, in
      ``orient_s``) so the bend points at ``toolface_deg`` (gravity toolface; near
      vertical measured from north), slide with the string still until the hole has
      turned through ``build_deg`` at ``dls_deg_30m``.  The hole follows a plane arc.
    - ``hold(duration_s=None, rpm=0)``: stay off bottom (string at ``rpm``) for
      ``duration_s`` or until the end of the simulation; must be last.
    """

    def __init__(self, *, azimuth_deg: float = 0.0, inclination_deg: float = 0.0, toolface_deg: float = 0.0,
                 md_m: float = 0.0, pos_ned_m=(0.0, 0.0, 0.0), params: DrillParams | None = None, **overrides):
        p = params if params is not None else DrillParams()
        self.params = replace(p, **overrides) if overrides else p
        for k, v in (("azimuth_deg", azimuth_deg), ("inclination_deg", inclination_deg),
                     ("toolface_deg", toolface_deg), ("md_m", md_m)):
            if not _num(v):
                raise ValueError(f"DrillPlan: start {k} = {v!r} must be a finite number")
        if not 0 <= inclination_deg <= 180:
            raise ValueError(f"DrillPlan: start inclination_deg = {inclination_deg} must be within 0..180")
        pos = np.asarray(pos_ned_m, dtype=float).reshape(-1)
        if pos.size != 3 or not np.isfinite(pos).all():
            raise ValueError(f"DrillPlan: pos_ned_m = {pos_ned_m!r} must be 3 finite numbers")
        self.start: StartState = {"azimuth_deg": float(azimuth_deg), "inclination_deg": float(inclination_deg),
                      "toolface_deg": float(toolface_deg), "md_m": float(md_m), "pos_ned_m": pos}
        self.segments: list[dict] = []

    # ------------------------------------------------------------------ building
    def _add(self, kind: str, args: dict) -> dict:
        seg = {"kind": kind, "args": args}
        i = len(self.segments)
        if self.segments and self.segments[-1]["kind"] == "hold":
            raise ValueError(f"{_fmt_seg(i, seg)}: hold() must be the last segment "
                             f"(segment #{i} is a hold); add segments before it")
        return seg

    def _check(self, i: int, seg: dict, key: str, v, lo: float | None = 0.0, strict: bool = False,
               hi: float | None = None, allow_none: bool = True) -> None:
        where = _fmt_seg(i, seg)
        if v is None:
            if allow_none:
                return
            raise ValueError(f"{where}: {key} is required")
        if not _num(v):
            raise ValueError(f"{where}: {key} = {v!r} must be a finite number")
        if lo is not None and (v <= lo if strict else v < lo):
            raise ValueError(f"{where}: {key} = {v} must be {'>' if strict else '>='} {lo}")
        if hi is not None and v > hi:
            raise ValueError(f"{where}: {key} = {v} must be <= {hi}")

    def rotate(self, length_ft: float | None = None, *, length_m: float | None = None, rpm: float | None = None,
               wob_n: float | None = None, rop_m_h: float | None = None, build_deg_30m: float = 0.0,
               walk_deg_30m: float = 0.0) -> "DrillPlan":
        """Drill ``length_ft`` (thesis units) or ``length_m`` in rotation mode."""
        args = {"length_ft": length_ft, "length_m": length_m, "rpm": rpm, "wob_n": wob_n, "rop_m_h": rop_m_h,
                "build_deg_30m": build_deg_30m or None, "walk_deg_30m": walk_deg_30m or None}
        seg = self._add("rotate", args)
        i = len(self.segments)
        if (length_ft is None) == (length_m is None):
            raise ValueError(f"{_fmt_seg(i, seg)}: give exactly one of length_ft, length_m")
        self._check(i, seg, "length_ft", length_ft, strict=True)
        self._check(i, seg, "length_m", length_m, strict=True)
        self._check(i, seg, "rpm", rpm)
        self._check(i, seg, "wob_n", wob_n)
        self._check(i, seg, "rop_m_h", rop_m_h, strict=True)
        self._check(i, seg, "build_deg_30m", build_deg_30m, lo=None)
        self._check(i, seg, "walk_deg_30m", walk_deg_30m, lo=None)
        if length_m is not None:
            seg["length_m"] = float(length_m)
        else:
            assert length_ft is not None     # exactly one of the two, checked above
            seg["length_m"] = float(length_ft) * FT
        self.segments.append(seg)
        return self

    def slide(self, build_deg: float, toolface_deg: float, *, dls_deg_30m: float | None = None,
              wob_n: float | None = None, rop_m_h: float | None = None) -> "DrillPlan":
        """Slide until ``build_deg`` (0 < . <= 180) is built towards ``toolface_deg`` (0..360)."""
        args = {"build_deg": build_deg, "toolface_deg": toolface_deg, "dls_deg_30m": dls_deg_30m,
                "wob_n": wob_n, "rop_m_h": rop_m_h}
        seg = self._add("slide", args)
        i = len(self.segments)
        self._check(i, seg, "build_deg", build_deg, strict=True, hi=180.0, allow_none=False)
        self._check(i, seg, "toolface_deg", toolface_deg, lo=0.0, hi=360.0, allow_none=False)
        self._check(i, seg, "dls_deg_30m", dls_deg_30m, strict=True)
        self._check(i, seg, "wob_n", wob_n)
        self._check(i, seg, "rop_m_h", rop_m_h, strict=True)
        self.segments.append(seg)
        return self

    def hold(self, duration_s: float | None = None, *, rpm: float = 0.0) -> "DrillPlan":
        """Stay off bottom (string at ``rpm``) for ``duration_s`` or to the end of the run."""
        seg = self._add("hold", {"duration_s": duration_s, "rpm": rpm or None})
        i = len(self.segments)
        self._check(i, seg, "duration_s", duration_s, strict=True)
        self._check(i, seg, "rpm", rpm)
        self.segments.append(seg)
        return self

    # ------------------------------------------------------------------ propagation
    def phases(self, duration_s: float | None = None) -> list[Phase]:
        """The plan as phases of constant parameters (see :class:`Phase`).  A final
        ``hold()`` without a duration lasts until ``duration_s``."""
        if not self.segments:
            raise ValueError("DrillPlan: the plan has no segments (add rotate/slide/hold)")
        if duration_s is not None and not (_num(duration_s) and duration_s > 0):
            raise ValueError(f"DrillPlan.simulate: duration_s = {duration_s!r} must be a number > 0")
        p = self.params
        st = self.start
        out: list[Phase] = []
        s: dict[str, Any] = {   # the propagation state: times s, angles rad, quaternion, md m, pos (3,) m
            "t": 0.0, "h": euler_323_to_quat(st["azimuth_deg"], st["inclination_deg"], 0.0),
            "phi": math.radians(st["toolface_deg"]), "md": st["md_m"], "pos": st["pos_ned_m"].copy(),
            "w": 0.0, "bend": (0.0, 0.0)}
        conn = p.stand_m > 0 and math.isfinite(p.stand_m)
        nxt = [st["md_m"] + p.stand_m] if conn else [math.inf]

        def add(ph: Phase) -> None:
            if ph.T <= 0:
                return
            ph.h0, ph.phi0, ph.md0, ph.pos0 = s["h"], s["phi"], s["md"], s["pos"]
            out.append(ph)
            qh, md, pos, _ = ph.hole(np.array([ph.T]))
            phi, w, _ = ph.spin(np.array([ph.T]))
            s.update(t=ph.t1, h=qh[0] / np.linalg.norm(qh[0]), phi=float(phi[0]), md=float(md[0]),
                     pos=pos[0], w=float(w[0]) if ph.kind != "bump" else 0.0)

        def spin_to(w: float, mode: str, seg: int) -> None:
            if abs(w - s["w"]) < 1e-12:
                return
            if p.ramp_s > 0:
                add(Phase(s["t"], p.ramp_s, mode, seg, "ramp", s["w"], w, bend=s["bend"]))
            s["w"] = w

        def tf_hole() -> float:
            return math.radians(quat_to_euler_323(s["h"])[2])

        def connection(seg: int) -> None:
            spin_to(0.0, "connection", seg)
            add(Phase(s["t"], p.connection_s, "connection", seg, bend=s["bend"]))
            nxt[0] += p.stand_m

        def drill(seg_i: int, mode: str, length: float, w: float, v: float, wob: float, curv) -> None:
            remaining = length
            while remaining > 1e-9:
                spin_to(w, mode, seg_i)
                d = min(remaining, nxt[0] - s["md"])
                if d > 1e-9:
                    kappa, b = curv()
                    s["bend"] = (kappa * b[0], kappa * b[1]) if mode == "slide" else (0.0, 0.0)
                    add(Phase(s["t"], d / v, mode, seg_i, "const", w, w, v=v, kappa=kappa, b=b, wob=wob,
                              torque=p.bit_mu * wob * p.bit_diameter_m / 3.0, bend=s["bend"]))
                    remaining -= d
                if s["md"] >= nxt[0] - 1e-9:
                    connection(seg_i)

        for i, seg in enumerate(self.segments):
            a = seg["args"]
            where = _fmt_seg(i, seg)
            kind = seg["kind"]
            if kind == "hold":
                w = (a["rpm"] or 0.0) * RPM
                spin_to(w, "hold", i)
                if a["duration_s"] is not None:
                    T = a["duration_s"]
                elif duration_s is not None:
                    T = max(0.0, duration_s - s["t"])
                else:
                    raise ValueError(f"{where}: hold() without a duration needs simulate(duration_s=...)")
                add(Phase(s["t"], T, "hold", i, "const", w, w, bend=s["bend"]))
                s["w"] = w
                continue
            wob = a["wob_n"] if a["wob_n"] is not None else p.wob_n
            if kind == "rotate":
                rpm = a["rpm"] if a["rpm"] is not None else p.rpm
                v = a["rop_m_h"] / 3600.0 if a["rop_m_h"] is not None else p.rop_m_s(wob, rpm + p.motor_rpm)
                if not v > 0:
                    raise ValueError(f"{where}: makes no progress (ROP 0: WOB {wob} N, bit {rpm + p.motor_rpm} rpm)")
                bu = (a["build_deg_30m"] or 0.0) * DLS_UNIT
                wk = (a["walk_deg_30m"] or 0.0) * DLS_UNIT

                def curv(bu=bu, wk=wk):
                    k = math.hypot(bu, wk)
                    if k == 0:
                        return 0.0, (1.0, 0.0)
                    beta = math.atan2(wk, bu) - tf_hole()     # from the high side, in the hole frame
                    return k, (math.cos(beta), math.sin(beta))
                s["bend"] = (0.0, 0.0)
                drill(i, "rotate", seg["length_m"], rpm * RPM, v, wob, curv)
            else:   # slide
                dls = a["dls_deg_30m"] if a["dls_deg_30m"] is not None else p.dls_deg_30m
                kappa = dls * DLS_UNIT
                v = a["rop_m_h"] / 3600.0 if a["rop_m_h"] is not None else p.rop_m_s(wob, p.motor_rpm)
                if not v > 0:
                    raise ValueError(f"{where}: makes no progress (ROP 0: WOB {wob} N, motor {p.motor_rpm} rpm)")
                spin_to(0.0, "orient", i)
                beta = math.radians(a["toolface_deg"]) - tf_hole()
                dphi = (beta - s["phi"]) % TWO_PI
                if 1e-9 < dphi < TWO_PI - 1e-9:
                    add(Phase(s["t"], p.orient_s, "orient", i, "bump", dphi=dphi, bend=s["bend"]))
                # the bend is the sensor x axis: b = (cos phi, sin phi) in the hole frame
                b = (math.cos(s["phi"]), math.sin(s["phi"]))
                drill(i, "slide", math.radians(a["build_deg"]) / kappa, 0.0, v, wob, lambda: (kappa, b))  # noqa: B023 - drill() calls it before the loop moves on
        if duration_s is not None:
            out = [ph for ph in out if ph.t0 < duration_s]
        return out

    def simulate(self, duration_s: float | None = None, *, fs_hz: float = 1000.0,
                 sensors: SensorParams | str = "default", vibration: Vibration | None = None,
                 seed: int = 0) -> "DrillRecord":
        """Propagate the plan and generate the measurements.

        Parameters
        ----------
        duration_s : float, optional
            Simulated time; the record ends at the end of the plan or here, whichever
            is first (a final ``hold()`` without a duration fills up to it).
        fs_hz : float
            Output sample rate (default 1 kHz); samples at ``t = k / fs``.
        sensors : SensorParams or a SENSOR_SETS name ("default", "ideal", "interference_10ut")
        vibration : Vibration, optional
            Default: ``Vibration()`` (moderate), ``NO_VIBRATION`` for none.
        seed : int
            Seeds the numpy Generator of the vibration and the sensor noise.
        """
        if not (_num(fs_hz) and fs_hz > 0):
            raise ValueError(f"DrillPlan.simulate: fs_hz = {fs_hz!r} must be a number > 0")
        if isinstance(sensors, str):
            if sensors not in SENSOR_SETS:
                raise ValueError(f"DrillPlan.simulate: sensors = {sensors!r}; choose one of {', '.join(SENSOR_SETS)}")
            sensors = SENSOR_SETS[sensors]()
        vib = Vibration() if vibration is None else vibration
        phases = self.phases(duration_s)
        t_end = phases[-1].t1 if phases else 0.0
        if duration_s is not None:
            t_end = min(t_end, duration_s)
        n = int(math.floor(t_end * fs_hz + 1e-9))
        if n < 2:
            raise ValueError("DrillPlan.simulate: the run is shorter than two samples")
        return _generate(self, phases, n, fs_hz, sensors, vib, seed)


# ============================================================================ sampling
def _generate(plan: DrillPlan, phases: list[Phase], n: int, fs: float, sp: SensorParams, vib: Vibration,
              seed: int) -> "DrillRecord":
    p = plan.params
    t = np.arange(n) / fs
    q = np.empty((n, 4))
    gyro = np.empty((n, 3))
    acc = np.empty((n, 3))
    mag = np.empty((n, 3))
    strain = np.zeros((n, 4))
    md = np.empty(n)
    pos = np.empty((n, 3))
    mode = np.empty(n, dtype=np.int8)
    phi_all = np.empty(n)
    active = np.zeros(n, dtype=bool)
    wabs = np.empty(n)
    b_ned = sp.b_ned
    si = np.eye(3) + np.asarray(sp.mag_soft_iron)
    ei = p.collar_ei_n_m2
    rs = p.sensor_radius_m
    t0s = np.array([ph.t0 for ph in phases])
    starts = np.searchsorted(t, t0s - 1e-12 / fs, side="left")
    ends = np.append(starts[1:], n)
    for ph, k0, k1 in zip(phases, starts, ends):
        for a in range(int(k0), int(k1), _CHUNK):
            b = min(int(k1), a + _CHUNK)
            tau = t[a:b] - ph.t0
            phi, dphi, ddphi = ph.spin(tau)
            qh, md[a:b], pos[a:b], w_h = ph.hole(tau)
            c, s = np.cos(phi), np.sin(phi)
            ch, sh = np.cos(phi / 2), np.sin(phi / 2)
            qs = q[a:b]
            qs[:, 0] = qh[:, 0] * ch - qh[:, 3] * sh
            qs[:, 1] = qh[:, 1] * ch + qh[:, 2] * sh
            qs[:, 2] = qh[:, 2] * ch - qh[:, 1] * sh
            qs[:, 3] = qh[:, 0] * sh + qh[:, 3] * ch
            gyro[a:b, 0] = c * w_h[0] + s * w_h[1]
            gyro[a:b, 1] = -s * w_h[0] + c * w_h[1]
            gyro[a:b, 2] = dphi
            r = quat_to_matrix(qs)                      # (m, 3, 3) sensor -> NED
            # specific force f = R^T (a - g); the path's own acceleration (v^2 kappa) is
            # below 1e-6 m/s^2 and left out; off-axis mount: centripetal and tangential
            acc[a:b] = -G * r[:, 2, :]
            if rs:
                acc[a:b, 0] -= dphi * dphi * rs
                acc[a:b, 1] += ddphi * rs
            mag[a:b] = np.einsum("mji,j->mi", r, b_ned)
            mode[a:b] = _M[ph.mode]
            phi_all[a:b] = phi
            wabs[a:b] = np.abs(dphi)
            on = ph.v > 0
            active[a:b] = on or ph.kind != "const" or ph.w0 != 0.0
            if on:
                strain[a:b, 0] = ph.wob
                strain[a:b, 1] = ph.torque
            if ph.bend != (0.0, 0.0):
                mx, my = ei * -ph.bend[1], ei * ph.bend[0]      # EI kappa (z x b), hole frame
                strain[a:b, 2] = c * mx + s * my
                strain[a:b, 3] = -s * mx + c * my
    # soft iron and hard iron (constant in the sensor frame)
    if not np.array_equal(si, np.eye(3)):
        mag = mag @ si.T
    truth_mag = mag.copy()
    mag += sp.interference_ut
    rng = np.random.default_rng(seed)
    # ---- vibration (translational, gated to rotating / on-bottom time) ----
    vib_acc = np.zeros((n, 3))
    if vib.lateral_harmonics:
        scale = np.minimum(2.0, wabs / (vib.rpm_ref * RPM)) * active
        for kk, amp in vib.lateral_harmonics:
            ph0 = rng.uniform(0, TWO_PI)
            arg = kk * phi_all + ph0
            vib_acc[:, 0] += amp * scale * np.cos(arg)
            vib_acc[:, 1] += amp * scale * np.sin(arg)
    if (vib.lateral_rms > 0 or vib.axial_rms > 0) and active.any():
        from scipy import signal
        lo, hi = vib.band_hz[0], min(vib.band_hz[1], 0.45 * fs)
        white = rng.standard_normal((n, 3))
        if lo < hi:
            sos = signal.butter(4, [lo, hi], btype="bandpass", fs=fs, output="sos")
            white = signal.sosfilt(sos, white, axis=0)
        sd = white.std(axis=0)
        sd[sd == 0] = 1.0
        white *= np.array([vib.lateral_rms, vib.lateral_rms, vib.axial_rms]) / sd
        vib_acc += white * active[:, None]
    acc_true = acc.copy()
    acc += vib_acc
    # ---- instrument errors (draw order fixed: acc, gyro, mag, strain) ----
    gyro_true = gyro.copy()
    acc += np.asarray(sp.acc_bias) + sp.acc_noise * rng.standard_normal((n, 3))
    gyro += np.asarray(sp.gyro_bias) + sp.gyro_noise * rng.standard_normal((n, 3))
    mag += sp.mag_noise * rng.standard_normal((n, 3))
    strain += np.asarray(sp.strain_bias) + np.asarray(sp.strain_noise) * rng.standard_normal((n, 4))
    return DrillRecord(plan=plan, phases=phases, fs_hz=fs, sensors=sp, vibration=vib, seed=seed, t=t,
                       acc=acc, gyro=gyro, mag=mag, strain=strain, q_true=q, md_m=md, pos_ned_m=pos,
                       mode_code=mode, gyro_true=gyro_true, acc_true=acc_true, mag_true=truth_mag,
                       vib_acc=vib_acc)


# ============================================================================ record
@dataclass
class DrillRecord:
    """Measurements and truth of a simulated plan, one row per sample.

    Measurements (sensor frame): ``acc`` (n, 3) m/s^2 specific force, ``gyro`` (n, 3)
    rad/s, ``mag`` (n, 3) uT, ``strain`` (n, 4): WOB N (compression +), torque on bit
    N m (drilling direction +), bending moment about sensor x and y N m.
    Truth: ``q_true`` (n, 4) sensor -> NED, ``md_m``, ``pos_ned_m`` (n, 3), ``mode``
    (strings of MODES; ``mode_code`` int8 indices), the Euler angles (properties,
    computed once on first use), ``gyro_true``/``acc_true``/``mag_true`` (noise-,
    bias- and vibration-free; ``mag_true`` is the earth field only), ``vib_acc``.
    """
    plan: DrillPlan
    phases: list
    fs_hz: float
    sensors: SensorParams
    vibration: Vibration
    seed: int
    t: np.ndarray
    acc: np.ndarray
    gyro: np.ndarray
    mag: np.ndarray
    strain: np.ndarray
    q_true: np.ndarray
    md_m: np.ndarray
    pos_ned_m: np.ndarray
    mode_code: np.ndarray
    gyro_true: np.ndarray
    acc_true: np.ndarray
    mag_true: np.ndarray
    vib_acc: np.ndarray
    _euler: tuple | None = field(default=None, repr=False)

    def __len__(self) -> int:
        return self.t.size

    @property
    def mode(self) -> np.ndarray:
        return np.asarray(MODES)[self.mode_code]

    def _angles(self) -> tuple:
        if self._euler is None:
            self._euler = quat_to_euler_323(self.q_true)
        return self._euler

    @property
    def azimuth_deg(self) -> np.ndarray:
        return self._angles()[0]

    @property
    def inclination_deg(self) -> np.ndarray:
        return self._angles()[1]

    @property
    def toolface_deg(self) -> np.ndarray:
        return self._angles()[2]

    def segments(self) -> list[dict]:
        """Per plan segment: kind, t_start/t_end (s), md_start/md_end (m) of its phases
        (spin ramps, orientation and connections included), cut at the record's end."""
        out = []
        t_rec = len(self) / self.fs_hz          # the record's end (a run cut short by duration_s)
        for i, seg in enumerate(self.plan.segments):
            ps = [ph for ph in self.phases if ph.seg == i]
            if not ps:
                continue
            end = ps[-1]
            t1 = min(end.t1, t_rec)
            out.append({"segment": i + 1, "kind": seg["kind"], "t_start": ps[0].t0, "t_end": t1,
                        "md_start": ps[0].md0, "md_end": end.md0 + end.v * (t1 - end.t0)})
        return out

    def connections(self) -> list[dict]:
        """Stationary connection holds: t_start, t_end (s) and md (m)."""
        return [{"t_start": ph.t0, "t_end": ph.t1, "md": ph.md0} for ph in self.phases
                if ph.mode == "connection" and ph.kind == "const"]

    def channels13(self) -> np.ndarray:
        """(n, 13) in ``tx_sensors.CHANNELS`` order and units: acc m/s^2, gyro deg/s,
        mag uT, WOB N, torque N m, bend x, bend y N m (for the HIL's downhole sensors)."""
        return np.hstack((self.acc, np.degrees(self.gyro), self.mag, self.strain))

    # ------------------------------------------------------------------ writers
    def to_npy(self, path) -> Path:
        """(n, 10) float64, columns ``NPY_COLUMNS``: t, gyro xyz (rad/s), acc xyz (m/s^2), mag xyz (uT)."""
        path = Path(path)
        np.save(path, np.column_stack((self.t, self.gyro, self.acc, self.mag)))
        return path

    def to_csv(self, path) -> Path:
        """CSV with header ``CSV_HEADER``: the NPY columns, then truth qw..qz, azimuth,
        inclination, toolface (deg), md (m)."""
        path = Path(path)
        az, inc, tf = self._angles()
        fmt = ",".join(["%.6f"] + ["%.9g"] * 9 + ["%.12g"] * 4 + ["%.6f"] * 3 + ["%.6f"])
        with open(path, "w", newline="") as f:
            f.write(CSV_HEADER + "\n")
            for a in range(0, len(self), _CHUNK):
                b = min(len(self), a + _CHUNK)
                block = np.column_stack((self.t[a:b], self.gyro[a:b], self.acc[a:b], self.mag[a:b],
                                         self.q_true[a:b], az[a:b], inc[a:b], tf[a:b], self.md_m[a:b]))
                np.savetxt(f, block, fmt=fmt)
        return path

    # ------------------------------------------------------------------ plot
    def plot(self, path_png, max_points: int = 20000) -> Path:
        """3D trajectory (N, E, TVD down) plus time series of the measurements and the
        truth angles, measured depth and mode (matplotlib Agg); at most ``max_points``
        samples (a seeded random subset) per series."""
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        path = Path(path_png)
        n = len(self)
        # a seeded random subset, not a stride: a stride commensurate with the rotation
        # would strobe the rotating channels into constants
        sl = np.sort(np.random.default_rng(0).choice(n, max_points, replace=False)) if n > max_points else slice(None)
        th = self.t[sl] / 60.0
        fig = plt.figure(figsize=(15, 11))
        gs = fig.add_gridspec(6, 2, width_ratios=(1, 1.6))
        ax3 = fig.add_subplot(gs[:4, 0], projection="3d")
        pn = self.pos_ned_m[sl]
        mc = self.mode_code[sl]
        colours = {"rotate": "0.4", "slide": "tab:blue", "hold": "tab:purple", "connection": "tab:green",
                   "orient": "tab:orange"}
        for i, m in enumerate(MODES):
            sel = mc == i
            if sel.any():
                ax3.scatter(pn[sel, 0], pn[sel, 1], pn[sel, 2], s=2, c=colours[m], label=m)
        ax3.set_xlabel("north (m)")
        ax3.set_ylabel("east (m)")
        ax3.set_zlabel("TVD (m)")
        ax3.invert_zaxis()
        ax3.legend(loc="upper left", fontsize=8, markerscale=4)
        ax3.set_title("trajectory")
        axm = fig.add_subplot(gs[4:, 0])
        axm.plot(th, self.md_m[sl], "k", lw=1)
        axm.set_ylabel("MD (m)")
        axm.set_xlabel("t (min)")
        axm2 = axm.twinx()
        axm2.plot(th, mc, ".", ms=1, color="tab:red")
        axm2.set_yticks(range(len(MODES)), MODES, fontsize=7)
        rows = [("acc (m/s²)", self.acc[sl]), ("gyro (rad/s)", self.gyro[sl]), ("mag (µT)", self.mag[sl]),
                ("WOB (kN), torque (kN·m)", np.column_stack((self.strain[sl, 0] / 1e3, self.strain[sl, 1] / 1e3))),
                ("bending (kN·m)", self.strain[sl, 2:] / 1e3)]
        axes: list[Axes] = []
        for r, (lab, y) in enumerate(rows):
            a = fig.add_subplot(gs[r, 1], sharex=axes[0] if axes else None)
            names = ("x", "y", "z") if y.shape[1] == 3 else (("WOB", "torque") if r == 3 else ("about x", "about y"))
            for j in range(y.shape[1]):
                a.plot(th, y[:, j], lw=0.5, label=names[j])
            a.set_ylabel(lab, fontsize=8)
            a.legend(loc="upper right", fontsize=7, ncol=3)
            a.tick_params(labelbottom=False)
            axes.append(a)
        az, inc, tf = (x[sl] for x in self._angles())
        a = fig.add_subplot(gs[5, 1], sharex=axes[0])
        a.plot(th, az, lw=0.8, label="azimuth")
        a.plot(th, inc, lw=0.8, label="inclination")
        a.plot(th, tf, ".", ms=0.5, label="toolface")
        a.set_ylabel("truth (deg)", fontsize=8)
        a.set_xlabel("t (min)")
        a.legend(loc="upper right", fontsize=7, ncol=3, markerscale=8)
        fig.suptitle(f"drill plan: {len(self.plan.segments)} segments, {self.t[-1] / 60:.1f} min at "
                     f"{self.fs_hz:g} Hz, sensors {self.sensors.name}")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        return path


# ============================================================================ scenarios
_PLAN_TOP = {"azimuth_deg", "inclination_deg", "toolface_deg", "stand_m", "segments", "update_hz"}
_SEG_KINDS = {"rotate": ("length_m", "rpm", "wob_n", "rop_m_h", "build_deg_30m", "walk_deg_30m"),
              "slide": ("build_deg", "toolface_deg", "dls_deg_30m", "wob_n", "rop_m_h"),
              "hold": ("duration_s", "rpm")}


def plan_from_table(table: dict, where: str = "[downhole.plan]") -> tuple[DrillPlan, float]:
    """A scenario's plan table -> (DrillPlan, attitude update rate in Hz).  Layout::

        [downhole.plan]
        inclination_deg = 20.0        # start of the hole (azimuth_deg, toolface_deg too)
        stand_m = 0                   # no connections (default: the DrillParams stand)
        update_hz = 20                # how often the HIL takes the plan's attitude
        segments = [{kind = "rotate", length_m = 2.0, rop_m_h = 60},
                    {kind = "slide", build_deg = 5, toolface_deg = 0, dls_deg_30m = 60, rop_m_h = 120}]

    Raises ValueError naming ``where``, the segment and the key.
    """
    if not isinstance(table, dict):
        raise ValueError(f"{where}: must be a table")
    bad = set(table) - _PLAN_TOP
    if bad:
        raise ValueError(f"{where}: unknown key {sorted(bad)[0]!r} (allowed: {', '.join(sorted(_PLAN_TOP))})")
    # DrillPlan's keywords: start attitude, DrillParams overrides (Any: mypy would match them to params=)
    kw: dict[str, Any] = {k: float(table[k]) for k in ("azimuth_deg", "inclination_deg", "toolface_deg")
                          if k in table}
    over: dict[str, Any] = {"stand_m": float(table["stand_m"])} if "stand_m" in table else {}
    segs = table.get("segments")
    if not isinstance(segs, list) or not segs:
        raise ValueError(f"{where}: key 'segments' must be a non-empty array of tables")
    try:
        plan = DrillPlan(**kw, **over)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where}: {e}") from e
    for i, s in enumerate(segs):
        w = f"{where} segment #{i + 1}"
        if not isinstance(s, dict) or s.get("kind") not in _SEG_KINDS:
            raise ValueError(f"{w}: needs kind = rotate, slide or hold")
        args = {k: v for k, v in s.items() if k != "kind"}
        extra = set(args) - set(_SEG_KINDS[s["kind"]])
        if extra:
            raise ValueError(f"{w}: unknown key {sorted(extra)[0]!r} for {s['kind']} "
                             f"(allowed: {', '.join(_SEG_KINDS[s['kind']])})")
        try:
            if s["kind"] == "rotate":
                plan.rotate(**args)
            elif s["kind"] == "slide":
                plan.slide(args.pop("build_deg", None), args.pop("toolface_deg", None), **args)
            else:
                plan.hold(**args)
        except (TypeError, ValueError) as e:
            raise ValueError(f"{w}: {e}") from e
    hz = float(table.get("update_hz", 20.0))
    if not 0 < hz <= 1000:
        raise ValueError(f"{where}: key 'update_hz' = {hz}: must be in (0, 1000]")
    return plan, hz
