"""The near-bit sensor channels of the transmitter sub: the one definition of their
order, sign conventions and ADC scales.  The HIL's downhole sensor models
(``hil/downhole.py``) produce counts with these scales, and the firmware converts
counts back to engineering units with them.

Sampling: every channel at ``FS_HZ`` (2 kHz) by a signed 16-bit ADC; counts are
ints in [-32768, 32767], the rails (-32768, 32767) mean saturated.

Sensor frame (rotates with the bit): z along the tool axis pointing downhole
(towards the bit), x and y lateral, right-handed.  So:

- the accelerometer measures specific force f = a - g: a still, vertical tool
  reads acc_z = -9.81 m/s^2;
- gyro_z is positive for normal drilling rotation (clockwise seen from the surface);
- the magnetometer measures the field in the same frame.

Strain channels are calibrated bridges: counts are proportional to the load, with
the full scale of the rig's sub (``FULL_SCALE_LAB`` / ``FULL_SCALE_FIELD``).

``CHANNELS`` rows: (name, unit, full scale of the lab sub in that unit); one count is
full_scale / 32768.  The field sub differs only in the strain full scales.
"""
try:
    from micropython import const
except ImportError:
    def const(x):  # type: ignore[misc]  # CPython shim of micropython.const
        return x

FS_HZ = const(2000)          # sampling rate of every channel
N_CH = const(13)

ACC_X = const(0)
ACC_Y = const(1)
ACC_Z = const(2)
GYRO_X = const(3)
GYRO_Y = const(4)
GYRO_Z = const(5)
MAG_X = const(6)
MAG_Y = const(7)
MAG_Z = const(8)
WOB = const(9)               # downhole weight on bit from the axial bridge, compression +
TORQUE = const(10)           # downhole torque from the shear bridge, drilling direction +
BEND_X = const(11)           # bending moment about x
BEND_Y = const(12)           # bending moment about y

ADC_MIN = const(-32768)
ADC_MAX = const(32767)

# name, unit, full scale (lab sub)
CHANNELS = (
    ("acc_x", "m/s2", 64 * 9.80665),      # +-64 g: lateral shocks of a whirling bit
    ("acc_y", "m/s2", 64 * 9.80665),
    ("acc_z", "m/s2", 64 * 9.80665),
    ("gyro_x", "deg/s", 2000.0),
    ("gyro_y", "deg/s", 2000.0),
    ("gyro_z", "deg/s", 12000.0),         # 2000 rpm: the lab bit turns up to 1200 rpm
    ("mag_x", "uT", 100.0),
    ("mag_y", "uT", 100.0),
    ("mag_z", "uT", 100.0),
    ("wob", "N", 1000.0),
    ("torque", "N*m", 10.0),
    ("bend_x", "N*m", 5.0),
    ("bend_y", "N*m", 5.0),
)

# strain full scales of the field sub (8.5 in bit): 400 kN, 60 kN*m, 60 kN*m bending
FULL_SCALE_FIELD = (64 * 9.80665, 64 * 9.80665, 64 * 9.80665, 2000.0, 2000.0, 12000.0,
                    100.0, 100.0, 100.0, 400000.0, 60000.0, 60000.0, 60000.0)
FULL_SCALE_LAB = tuple(c[2] for c in CHANNELS)

# gyro_z counts per 0.1 rpm is 32768 / (12000 deg/s) * 0.6 deg/s: 1 count = 0.6104 0.1 rpm.
# Integer conversion used by the firmware: drpm = counts * GYROZ_DRPM_NUM >> GYROZ_DRPM_SHIFT
# (12000 deg/s = 2000 rpm = 20000 0.1 rpm full scale: drpm = counts * 20000 / 32768).
GYROZ_DRPM_NUM = const(20000)
GYROZ_DRPM_SHIFT = const(15)
