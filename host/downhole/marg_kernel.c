/* The MARG filter of host/marg.py (MargFilter.step), sample by sample, in C for
 * speed: rigloop orient runs this over whole logs.  It must stay line-for-line the
 * same algorithm as the Python reference; tests/test_orient.py compares the two.
 *
 * Built by rigloop.downhole.marg_c (cc -O2 -shared -fPIC) and called through ctypes.
 */
#include <math.h>
#include <stdint.h>

#define G 9.80665
enum { OK = 0, NEG_DT = -200, BIG_DT = -201, REPEATED_T = -202, ACC_BAD = -300, MAG_BAD = -301,
       MAG_FAR = -302, GYRO_BAD = -303 };

typedef struct {
    int ned, adaptive, use_mag, bias_estimation;
    double acc_gain, acc_gain_fixed, mag_gain, t1, t2, lerp, big_dt;
    double still_rate, still_acc, still_s, bias_gain, mag_ref, mag_tol, acc_range, sensor_radius;
} settings_t;

typedef struct { double w, x, y, z; } quat;

static quat qmul(quat a, quat b) {
    quat r = {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
              a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
              a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
              a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
    return r;
}

static quat qnorm(quat q) {
    double n = sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
    quat id = {1, 0, 0, 0};
    if (!(n > 0.0) || !isfinite(n)) return id;
    q.w /= n; q.x /= n; q.y /= n; q.z /= n;
    return q;
}

static void rotate(quat q, const double v[3], double out[3]) {
    double tx = 2.0 * (q.y * v[2] - q.z * v[1]);
    double ty = 2.0 * (q.z * v[0] - q.x * v[2]);
    double tz = 2.0 * (q.x * v[1] - q.y * v[0]);
    out[0] = v[0] + q.w * tx + (q.y * tz - q.z * ty);
    out[1] = v[1] + q.w * ty + (q.z * tx - q.x * tz);
    out[2] = v[2] + q.w * tz + (q.x * ty - q.y * tx);
}

static quat scale(quat dq, double gain, double thr) {
    quat r;
    if (dq.w > thr) {
        r.w = 1.0 - gain + gain * dq.w; r.x = gain * dq.x; r.y = gain * dq.y; r.z = gain * dq.z;
        return qnorm(r);
    }
    double c = dq.w < -1.0 ? -1.0 : (dq.w > 1.0 ? 1.0 : dq.w);
    double om = acos(c), so = sin(om);
    if (so < 1e-12) { quat id = {1, 0, 0, 0}; return id; }
    double a = sin((1.0 - gain) * om) / so, b = sin(gain * om) / so;
    r.w = a + b * dq.w; r.x = b * dq.x; r.y = b * dq.y; r.z = b * dq.z;
    return qnorm(r);
}

static quat tilt_delta(const double v[3], int ned) {
    double gx = ned ? -v[0] : v[0], gy = ned ? -v[1] : v[1], gz = ned ? -v[2] : v[2];
    double c = 1.0 + gz;
    if (c < 1e-9) { quat r = {0, 1, 0, 0}; return r; }
    double s = sqrt(2.0 * c);
    quat r = {0.5 * s, gy / s, -gx / s, 0.0};
    return r;
}

static quat heading_delta(const double l[3], int ned) {
    double hx = ned ? l[0] : l[1], hy = ned ? l[1] : l[0];
    double g = hx * hx + hy * hy;
    quat id = {1, 0, 0, 0};
    if (g < 1e-18) return id;
    double c = hx / sqrt(g);
    double w = sqrt(fmax(0.0, (1.0 + c) / 2.0)), s = sqrt(fmax(0.0, (1.0 - c) / 2.0));
    if (hy < 0) s = -s;
    quat r = {w, 0.0, 0.0, ned ? -s : s};
    return r;
}

static int finite3(const double *v) { return isfinite(v[0]) && isfinite(v[1]) && isfinite(v[2]); }

/* Run the filter over n samples.  Arrays are row-major (n, 3); mag may be NULL.
 * Outputs q_out (n, 4) and status (n); bias_out (3) the final gyro bias. */
int marg_run(int64_t n, const double *t, const double *gyro, const double *acc, const double *mag,
             const settings_t *s, double *q_out, int32_t *status, double *bias_out) {
    quat q = {1, 0, 0, 0};
    int init = 0, have_t = 0;
    double bias[3] = {0, 0, 0}, still = 0.0, t_last = 0.0, mag_ref = s->mag_ref;
    for (int64_t k = 0; k < n; k++) {
        const double *w = gyro + 3 * k, *a0 = acc + 3 * k;
        double ac[3] = {a0[0], a0[1], a0[2]};
        if (s->sensor_radius != 0.0 && finite3(w)) ac[0] = a0[0] + w[2] * w[2] * s->sensor_radius;
        const double *a = ac;
        const double *m = mag ? mag + 3 * k : 0;
        int code = OK;
        double na = 0.0, nm = 0.0, dt = 0.0;
        if (finite3(a) && fabs(a[0]) < s->acc_range && fabs(a[1]) < s->acc_range && fabs(a[2]) < s->acc_range)
            na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        if (s->use_mag && m && finite3(m)) nm = sqrt(m[0] * m[0] + m[1] * m[1] + m[2] * m[2]);
        int skip = 0;
        if (have_t) {
            dt = t[k] - t_last;
            if (!isfinite(dt) || dt < 0) { code = NEG_DT; skip = 1; }
            else if (dt == 0) { code = REPEATED_T; skip = 1; }
            else if (dt > s->big_dt) { init = 0; code = BIG_DT; }
        }
        if (!skip) {
            t_last = t[k];
            have_t = 1;
            if (nm > 0 && mag_ref <= 0) mag_ref = nm;
            if (!init) {
                if (na <= 0) {
                    if (code == OK) code = ACC_BAD;
                } else {
                    double v[3] = {a[0] / na, a[1] / na, a[2] / na};
                    quat q0 = tilt_delta(v, s->ned);
                    if (nm > 0 && fabs(nm - mag_ref) <= s->mag_tol * mag_ref && s->use_mag) {
                        double mn[3] = {m[0] / nm, m[1] / nm, m[2] / nm}, l[3];
                        rotate(q0, mn, l);
                        q0 = qmul(heading_delta(l, s->ned), q0);
                    }
                    q = qnorm(q0);
                    init = 1;
                }
            } else {
                int gyro_ok = finite3(w);
                double wx = 0, wy = 0, wz = 0;
                if (gyro_ok) {
                    wx = w[0] - bias[0]; wy = w[1] - bias[1]; wz = w[2] - bias[2];
                    quat om = {0.0, wx, wy, wz};
                    quat dq = qmul(q, om);
                    quat p = {q.w + 0.5 * dt * dq.w, q.x + 0.5 * dt * dq.x, q.y + 0.5 * dt * dq.y,
                              q.z + 0.5 * dt * dq.z};
                    q = qnorm(p);
                } else {
                    code = GYRO_BAD;
                }
                if (na > 0) {
                    double e = fabs(na - G) / G, alpha;
                    if (s->adaptive) {
                        double f = e <= s->t1 ? 1.0 : (e >= s->t2 ? 0.0 : (s->t2 - e) / (s->t2 - s->t1));
                        alpha = s->acc_gain * f;
                    } else {
                        alpha = s->acc_gain_fixed;
                    }
                    if (alpha > 0) {
                        double an[3] = {a[0] / na, a[1] / na, a[2] / na}, v[3];
                        rotate(q, an, v);
                        q = qnorm(qmul(scale(tilt_delta(v, s->ned), alpha, s->lerp), q));
                    }
                    if (s->bias_estimation && gyro_ok) {
                        double rate = sqrt(wx * wx + wy * wy + wz * wz);
                        if (rate < s->still_rate && e < s->still_acc) {
                            still += dt;
                            if (still >= s->still_s)
                                for (int i = 0; i < 3; i++) bias[i] += s->bias_gain * (w[i] - bias[i]);
                        } else {
                            still = 0.0;
                        }
                    }
                } else if (code == OK) {
                    code = ACC_BAD;
                }
                if (s->use_mag) {
                    if (nm <= 0) {
                        if (code == OK) code = MAG_BAD;
                    } else if (fabs(nm - mag_ref) > s->mag_tol * mag_ref) {
                        if (code == OK) code = MAG_FAR;
                    } else {
                        double mn[3] = {m[0] / nm, m[1] / nm, m[2] / nm}, l[3];
                        rotate(q, mn, l);
                        q = qnorm(qmul(scale(heading_delta(l, s->ned), s->mag_gain, s->lerp), q));
                    }
                }
            }
        }
        q_out[4 * k] = q.w; q_out[4 * k + 1] = q.x; q_out[4 * k + 2] = q.y; q_out[4 * k + 3] = q.z;
        status[k] = code;
    }
    bias_out[0] = bias[0]; bias_out[1] = bias[1]; bias_out[2] = bias[2];
    return 0;
}

/* 3-2-3 Euler angles (inclination, azimuth, toolface in degrees) of n quaternions
 * (n, 4) into out (n, 3); the same definition as marg.euler_323.  ENU quaternions are
 * turned into NED first (180 deg about (1, 1, 0)/sqrt 2, from the left). */
int marg_euler(int64_t n, const double *qin, int ned, double *out) {
    const double e = sqrt(0.5), r2d = 57.29577951308232;
    for (int64_t k = 0; k < n; k++) {
        double w = qin[4 * k], x = qin[4 * k + 1], y = qin[4 * k + 2], z = qin[4 * k + 3];
        if (!ned) {
            double w2 = -e * (x + y), x2 = e * (w + z), y2 = e * (w - z), z2 = e * (y - x);
            w = w2; x = x2; y = y2; z = z2;
        }
        double r22 = 1 - 2 * (x * x + y * y);
        if (r22 > 1) r22 = 1;
        if (r22 < -1) r22 = -1;
        double inc = acos(r22) * r2d, az, tf;
        if (inc < 0.05 || inc > 179.95) {
            az = 0.0;
            tf = atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z)) * r2d;
        } else {
            az = atan2(2 * (y * z - w * x), 2 * (x * z + w * y)) * r2d;
            tf = atan2(2 * (y * z + w * x), -2 * (x * z - w * y)) * r2d;
        }
        az = fmod(az, 360.0); if (az < 0) az += 360.0;
        tf = fmod(tf, 360.0); if (tf < 0) tf += 360.0;
        out[3 * k] = inc; out[3 * k + 1] = az; out[3 * k + 2] = tf;
    }
    return 0;
}
