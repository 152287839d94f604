/* Compiled per-sample kernels of the cueing toolkit (CPython extension, no numpy C API).
 *
 * Every function here has a numpy twin with the same signature in
 * cueing/kernels/reference.py, the readable reference it is tested against
 * (tests/test_kernels.py, equal to 1e-12). The formulas are documented there and in the
 * module docstrings of cueing/hexapod.py, cueing/platform.py and cueing/safety.py; this
 * file only spells them out with scalars and fixed-size loops.
 *
 * Arrays are passed as C-contiguous float64 buffers (numpy arrays); outputs are written
 * into caller-allocated arrays. Built by setuptools (setup.py, `pip install -e .`) for the
 * library and by build_fmu.py into each FMU, both with -O2 -ffp-contract=off (no fused
 * multiply-add, so both builds round alike).
 */
#define PY_SSIZE_T_CLEAN
#include <Python.h>
#include <math.h>
#include <string.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* ------------------------------------------------------------------------ C kernels */

/* numpy.minimum / numpy.maximum / numpy.sign of two doubles: a NaN argument gives NaN
 * (C's `a < b ? a : b` would drop it), so the kernels agree with reference.py on NaN. */
static double np_min(double a, double b) { return (a != a || b != b) ? a + b : (b < a ? b : a); }
static double np_max(double a, double b) { return (a != a || b != b) ? a + b : (b > a ? b : a); }
static double np_sign(double a) { return a != a ? a : (double)((a > 0.0) - (a < 0.0)); }

/* 6x6 (n x n) solve A x = b by Gaussian elimination with partial pivoting (LAPACK gesv's
 * algorithm); A and b are copied. Returns 0, or -1 for an exactly zero pivot (what makes
 * numpy.linalg.solve raise LinAlgError). */
static int solve_n(int n, const double *A_in, const double *b_in, double *x)
{
    double A[36], b[6];
    memcpy(A, A_in, sizeof(double) * n * n);
    memcpy(b, b_in, sizeof(double) * n);
    for (int k = 0; k < n; k++) {
        int p = k;
        double best = fabs(A[k * n + k]);
        for (int i = k + 1; i < n; i++) {
            double v = fabs(A[i * n + k]);
            if (v > best) { best = v; p = i; }
        }
        if (!(best != 0.0)) return -1; /* zero (or NaN) pivot */
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double t = A[k * n + j]; A[k * n + j] = A[p * n + j]; A[p * n + j] = t;
            }
            double t = b[k]; b[k] = b[p]; b[p] = t;
        }
        double piv = A[k * n + k];
        for (int i = k + 1; i < n; i++) {
            double f = A[i * n + k] / piv;
            if (f != 0.0) {
                for (int j = k + 1; j < n; j++) A[i * n + j] -= f * A[k * n + j];
                b[i] -= f * b[k];
            }
        }
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int j = i + 1; j < n; j++) s -= A[i * n + j] * x[j];
        x[i] = s / A[i * n + i];
    }
    return 0;
}

/* R = Rz(yaw) Ry(pitch) Rx(roll) (cueing.frames.rotation_matrix), T the Euler-rate matrix
 * (euler_rate_matrix, may be NULL), trig = (cos, sin) of roll and pitch (may be NULL). */
static void rotation(double roll, double pitch, double yaw, double R[9], double T[9],
                     double trig[4])
{
    double cr = cos(roll), sr = sin(roll), cp = cos(pitch), sp = sin(pitch);
    double cy = cos(yaw), sy = sin(yaw);
    if (trig) { trig[0] = cr; trig[1] = sr; trig[2] = cp; trig[3] = sp; }
    R[0] = cy * cp; R[1] = cy * sp * sr - sy * cr; R[2] = cy * sp * cr + sy * sr;
    R[3] = sy * cp; R[4] = sy * sp * sr + cy * cr; R[5] = sy * sp * cr - cy * sr;
    R[6] = -sp;     R[7] = cp * sr;                R[8] = cp * cr;
    if (T) {
        T[0] = 1.0; T[1] = 0.0; T[2] = -sp;
        T[3] = 0.0; T[4] = cr;  T[5] = sr * cp;
        T[6] = 0.0; T[7] = -sr; T[8] = cr * cp;
    }
}

/* Exact leg lengths, Jacobian and J_dot q_dot (the leg accelerations at zero pose
 * acceleration) at one pose; J or c may be NULL. */
static void kin(const double *q, const double *qd, const double *b, const double *hma,
                double *legs, double *J, double *c)
{
    double R[9], T[9], tr[4];
    rotation(q[3], q[4], q[5], R, T, tr);
    double w[3] = {0, 0, 0}, d[3] = {0, 0, 0};
    if (c) {
        double cr = tr[0], sr = tr[1], cp = tr[2], sp = tr[3];
        double rd = qd[3], pd = qd[4], yd = qd[5];
        w[0] = rd - sp * yd; w[1] = cr * pd + sr * cp * yd; w[2] = -sr * pd + cr * cp * yd;
        d[0] = -cp * pd * yd;
        d[1] = -sr * rd * pd + (cr * cp * rd - sr * sp * pd) * yd;
        d[2] = -cr * rd * pd + (-sr * cp * rd - cr * sp * pd) * yd;
    }
    for (int i = 0; i < 6; i++) {
        const double *bi = b + 3 * i;
        double L[3], u[3];
        for (int r = 0; r < 3; r++)
            L[r] = q[r] + (R[3 * r] * bi[0] + R[3 * r + 1] * bi[1] + R[3 * r + 2] * bi[2])
                   + hma[3 * i + r];
        double l = sqrt(L[0] * L[0] + L[1] * L[1] + L[2] * L[2]);
        legs[i] = l;
        for (int r = 0; r < 3; r++) u[r] = L[r] / l;
        if (J) {
            double y[3]; /* R^T u */
            for (int r = 0; r < 3; r++) y[r] = R[r] * u[0] + R[3 + r] * u[1] + R[6 + r] * u[2];
            double bx[3] = {bi[1] * y[2] - bi[2] * y[1], bi[2] * y[0] - bi[0] * y[2],
                            bi[0] * y[1] - bi[1] * y[0]};
            double *Ji = J + 6 * i;
            Ji[0] = u[0]; Ji[1] = u[1]; Ji[2] = u[2];
            for (int j = 0; j < 3; j++)
                Ji[3 + j] = bx[0] * T[j] + bx[1] * T[3 + j] + bx[2] * T[6 + j];
        }
        if (c) {
            double wb[3] = {w[1] * bi[2] - w[2] * bi[1], w[2] * bi[0] - w[0] * bi[2],
                            w[0] * bi[1] - w[1] * bi[0]};
            double ww[3] = {w[1] * wb[2] - w[2] * wb[1], w[2] * wb[0] - w[0] * wb[2],
                            w[0] * wb[1] - w[1] * wb[0]};
            double db[3] = {d[1] * bi[2] - d[2] * bi[1], d[2] * bi[0] - d[0] * bi[2],
                            d[0] * bi[1] - d[1] * bi[0]};
            double Ld[3], Ldd[3];
            for (int r = 0; r < 3; r++) {
                Ld[r] = qd[r] + (R[3 * r] * wb[0] + R[3 * r + 1] * wb[1] + R[3 * r + 2] * wb[2]);
                double a0 = ww[0] + db[0], a1 = ww[1] + db[1], a2 = ww[2] + db[2];
                Ldd[r] = R[3 * r] * a0 + R[3 * r + 1] * a1 + R[3 * r + 2] * a2;
            }
            double ld = u[0] * Ld[0] + u[1] * Ld[1] + u[2] * Ld[2];
            double LdLd = Ld[0] * Ld[0] + Ld[1] * Ld[1] + Ld[2] * Ld[2];
            c[i] = (u[0] * Ldd[0] + u[1] * Ldd[1] + u[2] * Ldd[2]) + (LdLd - ld * ld) / l;
        }
    }
}

/* Damped Newton forward kinematics (the algorithm of Hexapod.forward_kinematics).
 * Returns 0 converged, 1 no convergence (q_out = last iterate), 2 singular Jacobian. */
static int fk(const double *target, const double *q0, const double *b, const double *hma,
              double tol, int max_iter, double *q_out, double *err_out)
{
    double q[6], J[36], ln[6], res[6];
    memcpy(q, q0, sizeof q);
    kin(q, NULL, b, hma, ln, J, NULL);
    for (int i = 0; i < 6; i++) res[i] = ln[i] - target[i];
    double err = 0.0;
    for (int i = 0; i < 6; i++) { double v = fabs(res[i]); if (v > err || v != v) err = v; }
    int status = 1;
    for (int it = 0; it < max_iter; it++) {
        if (err <= tol) { status = 0; break; }
        double step[6];
        if (solve_n(6, J, res, step) != 0) { memcpy(q_out, q, sizeof q); *err_out = err; return 2; }
        double alpha = 1.0, qn[6], Jn[36], lnn[6], resn[6], errn = 0.0;
        int accepted = 0;
        for (int k = 0; k < 30; k++) {
            for (int i = 0; i < 6; i++) qn[i] = q[i] - alpha * step[i];
            kin(qn, NULL, b, hma, lnn, Jn, NULL);
            errn = 0.0;
            for (int i = 0; i < 6; i++) {
                resn[i] = lnn[i] - target[i];
                double v = fabs(resn[i]);
                if (v > errn || v != v) errn = v;
            }
            if (errn < err || errn <= tol) { accepted = 1; break; }
            alpha *= 0.5;
        }
        if (!accepted) break;
        memcpy(q, qn, sizeof q); memcpy(J, Jn, sizeof J); memcpy(res, resn, sizeof res);
        err = errn;
    }
    if (err <= tol) status = 0;
    memcpy(q_out, q, sizeof q);
    *err_out = err;
    return status;
}

/* ------------------------------------------------------------------------ argument glue */

typedef struct {
    Py_buffer view[20];
    int n;
} Buffers;

static void release(Buffers *bufs)
{
    for (int i = 0; i < bufs->n; i++) PyBuffer_Release(&bufs->view[i]);
    bufs->n = 0;
}

/* A C-contiguous float64 buffer of exactly n doubles (writable if asked). */
static double *arg_array(Buffers *bufs, PyObject *obj, Py_ssize_t n, int writable,
                         const char *fn, int pos)
{
    Py_buffer *v = &bufs->view[bufs->n];
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, v, flags) != 0) {
        PyErr_Format(PyExc_TypeError, "%s: argument %d: expected a C-contiguous%s float64 array",
                     fn, pos, writable ? " writable" : "");
        return NULL;
    }
    bufs->n++;
    if (v->itemsize != 8 || v->format == NULL || strcmp(v->format, "d") != 0 ||
        v->len != n * 8) {
        PyErr_Format(PyExc_ValueError, "%s: argument %d: expected %zd float64 values, got %zd "
                     "bytes of format %s", fn, pos, n, v->len, v->format ? v->format : "?");
        return NULL;
    }
    return (double *)v->buf;
}

static int check_nargs(Py_ssize_t nargs, Py_ssize_t want, const char *fn)
{
    if (nargs != want) {
        PyErr_Format(PyExc_TypeError, "%s: expected %zd arguments, got %zd", fn, want, nargs);
        return -1;
    }
    return 0;
}

#define ARR(var, idx, n, w)                                                   \
    double *var = arg_array(&bufs, args[idx], (n), (w), FN, (idx));           \
    if (var == NULL) { release(&bufs); return NULL; }

/* kinematics(q, qd, b, hma, legs, J, c) -> None */
static PyObject *py_kinematics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "kinematics";
    if (check_nargs(nargs, 7, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(q, 0, 6, 0) ARR(qd, 1, 6, 0) ARR(b, 2, 18, 0) ARR(hma, 3, 18, 0)
    ARR(legs, 4, 6, 1) ARR(J, 5, 36, 1) ARR(c, 6, 6, 1)
    kin(q, qd, b, hma, legs, J, c);
    release(&bufs);
    Py_RETURN_NONE;
}

/* forward_kinematics(target, q0, b, hma, tol, max_iter, q_out) -> (status, err) */
static PyObject *py_forward_kinematics(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "forward_kinematics";
    if (check_nargs(nargs, 7, FN)) return NULL;
    double tol = PyFloat_AsDouble(args[4]);
    long max_iter = PyLong_AsLong(args[5]);
    if (PyErr_Occurred()) return NULL;
    Buffers bufs = {.n = 0};
    ARR(target, 0, 6, 0) ARR(q0, 1, 6, 0) ARR(b, 2, 18, 0) ARR(hma, 3, 18, 0) ARR(q, 6, 6, 1)
    double err;
    int status = fk(target, q0, b, hma, tol, (int)max_iter, q, &err);
    release(&bufs);
    return Py_BuildValue("(id)", status, err);
}

/* The arithmetic of leg_demand (also run by the Hexapod FMU's direct step): the flags. */
static int leg_demand_core(const double *q, const double *qd, const double *qdd,
                           const double *b, const double *hma, const double *lim, double *legs,
                           double *vel, double *acc, double *util)
{
    double J[36], c[6];
    kin(q, qd, b, hma, legs, J, c);
    double mid = 0.5 * (lim[0] + lim[1]), half = 0.5 * (lim[1] - lim[0]);
    int finite = 1, over = 0, outside = 0;
    for (int i = 0; i < 6; i++) {
        double v = 0.0, a = 0.0;
        for (int j = 0; j < 6; j++) { v += J[6 * i + j] * qd[j]; a += J[6 * i + j] * qdd[j]; }
        vel[i] = v;
        acc[i] = a + c[i];
        util[i] = fabs(legs[i] - mid) / half;
        util[6 + i] = fabs(vel[i]) / lim[2];
        util[12 + i] = fabs(acc[i]) / lim[3];
        finite = finite && isfinite(legs[i]) && isfinite(vel[i]) && isfinite(acc[i]);
        for (int k = 0; k < 3; k++) over = over || util[6 * k + i] > 1.0 + 1e-9;
        outside = outside || legs[i] < lim[0] || legs[i] > lim[1];
    }
    return finite | (over << 1) | (outside << 2);
}

/* leg_demand(q, qd, qdd, b, hma, limits[4], legs, vel, acc, util[18]) -> flags
 * limits = (min_length, max_length, max_velocity, max_acceleration); flags: 1 every output
 * finite, 2 a utilisation above 1 + 1e-9, 4 a leg length outside [min_length, max_length] */
static PyObject *py_leg_demand(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "leg_demand";
    if (check_nargs(nargs, 10, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(q, 0, 6, 0) ARR(qd, 1, 6, 0) ARR(qdd, 2, 6, 0) ARR(b, 3, 18, 0) ARR(hma, 4, 18, 0)
    ARR(lim, 5, 4, 0) ARR(legs, 6, 6, 1) ARR(vel, 7, 6, 1) ARR(acc, 8, 6, 1) ARR(util, 9, 18, 1)
    int flags = leg_demand_core(q, qd, qdd, b, hma, lim, legs, vel, acc, util);
    release(&bufs);
    return PyLong_FromLong(flags);
}

/* platform_step(l_d, v_d, a_d, l, v, pose, params[12], b, hma,
 *               l_out, v_out, a_out, pose_out, rate_out, acc_out, cab_out[6], sat_out)
 *   -> (status, end_stop_hits)
 * params = (bandwidth, damping, feedforward, dt, l_min, l_max, v_max, a_max, r_x, r_y, r_z,
 * g); cab_out = (specific_force, angular_velocity); sat_out 1.0 where saturated.
 * status: 0 ok, 1/2 forward kinematics failed (1 no convergence, 2 singular Jacobian),
 * 3 singular Jacobian at the new pose; outputs are then undefined. */
/* The arithmetic of platform_step (also run by the Platform FMU's direct step): the
 * status; the end-stop hits in *hits_out (status 0 only), the Newton residual in *err_out. */
static int platform_step_core(const double *ld, const double *vd, const double *ad,
                              const double *l, const double *v, const double *pose0,
                              const double *par, const double *b, const double *hma, double *ln,
                              double *vn, double *an, double *qn, double *rn, double *accn,
                              double *out, double *sat, int *hits_out, double *err_out)
{
    double w = 2.0 * M_PI * par[0], zeta = par[1], kff = par[2], dt = par[3];
    double lmin = par[4], lmax = par[5], vmax = par[6], amax = par[7];
    int hits = 0;
    for (int i = 0; i < 6; i++) {
        double a_cmd = kff * ad[i] + 2.0 * zeta * w * (kff * vd[i] - v[i]) + w * w * (ld[i] - l[i]);
        double ai = a_cmd < -amax ? -amax : (a_cmd > amax ? amax : a_cmd);
        double vraw = v[i] + ai * dt;
        double vi = vraw < -vmax ? -vmax : (vraw > vmax ? vmax : vraw);
        double li = l[i] + vi * dt;
        int stop = (li < lmin) || (li > lmax);
        if (stop) {
            hits++;
            li = li < lmin ? lmin : (li > lmax ? lmax : li);
            vi = 0.0;
        }
        sat[i] = (fabs(a_cmd) > amax) || (fabs(vraw) > vmax) || stop;
        an[i] = (vi - v[i]) / dt;
        vn[i] = vi;
        ln[i] = li;
    }
    double err, J[36], c[6], legs[6], rhs[6];
    int status = fk(ln, pose0, b, hma, 1e-12, 50, qn, &err);
    if (status == 0) {
        kin(qn, NULL, b, hma, legs, J, NULL);
        if (solve_n(6, J, vn, rn) != 0) status = 3;
    }
    if (status == 0) {
        kin(qn, rn, b, hma, legs, NULL, c);
        for (int i = 0; i < 6; i++) rhs[i] = an[i] - c[i];
        if (solve_n(6, J, rhs, accn) != 0) status = 3;
    }
    *err_out = err;
    if (status != 0)
        return status;
    const double *pose = qn, *rate = rn, *pacc = accn;
    /* cab motion at the head offset r */
    double R[9], T[9], tr[4];
    rotation(pose[3], pose[4], pose[5], R, T, tr);
    double cr = tr[0], sr = tr[1], cp = tr[2], sp = tr[3];
    double rd = rate[3], pd = rate[4], yd = rate[5];
    double Td[9] = {0.0, 0.0, -cp * pd,
                    0.0, -sr * rd, cr * cp * rd - sr * sp * pd,
                    0.0, -cr * rd, -sr * cp * rd - cr * sp * pd};
    double om[3], al[3];
    for (int r = 0; r < 3; r++) {
        om[r] = T[3 * r] * rd + T[3 * r + 1] * pd + T[3 * r + 2] * yd;
        al[r] = (Td[3 * r] * rd + Td[3 * r + 1] * pd + Td[3 * r + 2] * yd)
                + (T[3 * r] * pacc[3] + T[3 * r + 1] * pacc[4] + T[3 * r + 2] * pacc[5]);
    }
    const double *hr = par + 8;
    double axr[3] = {al[1] * hr[2] - al[2] * hr[1], al[2] * hr[0] - al[0] * hr[2],
                     al[0] * hr[1] - al[1] * hr[0]};
    double oxr[3] = {om[1] * hr[2] - om[2] * hr[1], om[2] * hr[0] - om[0] * hr[2],
                     om[0] * hr[1] - om[1] * hr[0]};
    double ooxr[3] = {om[1] * oxr[2] - om[2] * oxr[1], om[2] * oxr[0] - om[0] * oxr[2],
                      om[0] * oxr[1] - om[1] * oxr[0]};
    double body[3] = {axr[0] + ooxr[0], axr[1] + ooxr[1], axr[2] + ooxr[2]};
    double ah[3];
    for (int r = 0; r < 3; r++)
        ah[r] = pacc[r] + (R[3 * r] * body[0] + R[3 * r + 1] * body[1] + R[3 * r + 2] * body[2]);
    ah[2] += par[11];
    for (int r = 0; r < 3; r++) {
        out[r] = R[r] * ah[0] + R[3 + r] * ah[1] + R[6 + r] * ah[2];
        out[3 + r] = om[r];
    }
    *hits_out = hits;
    return 0;
}

static PyObject *py_platform_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "platform_step";
    if (check_nargs(nargs, 17, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(ld, 0, 6, 0) ARR(vd, 1, 6, 0) ARR(ad, 2, 6, 0) ARR(l, 3, 6, 0) ARR(v, 4, 6, 0)
    ARR(pose0, 5, 6, 0) ARR(par, 6, 12, 0) ARR(b, 7, 18, 0) ARR(hma, 8, 18, 0)
    ARR(ln, 9, 6, 1) ARR(vn, 10, 6, 1) ARR(an, 11, 6, 1) ARR(qn, 12, 6, 1) ARR(rn, 13, 6, 1)
    ARR(accn, 14, 6, 1) ARR(out, 15, 6, 1) ARR(sat, 16, 6, 1)
    int hits = 0;
    double err = 0.0;
    int status = platform_step_core(ld, vd, ad, l, v, pose0, par, b, hma, ln, vn, an, qn, rn,
                                    accn, out, sat, &hits, &err);
    release(&bufs);
    if (status != 0)
        return Py_BuildValue("(id)", status, err);
    return Py_BuildValue("(ii)", 0, hits);
}

/* The arithmetic of ss_step (n <= 256 states, m <= 64 inputs; also run by direct steps). */
static void ss_step_core(const double *M, Py_ssize_t n, Py_ssize_t m, Py_ssize_t p,
                         const double *x, const double *u, double *xn, double *y)
{
    double xu[320];
    memcpy(xu, x, sizeof(double) * n);
    memcpy(xu + n, u, sizeof(double) * m);
    Py_ssize_t cols = n + m;
    for (Py_ssize_t r = 0; r < n + p; r++) {
        const double *row = M + r * cols;
        double s = 0.0;
        for (Py_ssize_t j = 0; j < cols; j++) s += row[j] * xu[j];
        if (r < n) xn[r] = s; else y[r - n] = s;
    }
}

/* ss_step(M, x, u, x_out, y) -> None: [x_out; y] = M [x; u], M of shape (n+p, n+m) */
static PyObject *py_ss_step(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "ss_step";
    if (check_nargs(nargs, 5, FN)) return NULL;
    Buffers bufs = {.n = 0};
    Py_ssize_t len[3];
    for (int k = 0; k < 3; k++) {
        Py_buffer *vb = &bufs.view[bufs.n];
        if (PyObject_GetBuffer(args[k == 0 ? 1 : (k == 1 ? 2 : 4)], vb,
                               PyBUF_C_CONTIGUOUS | PyBUF_FORMAT)) {
            release(&bufs);
            return NULL;
        }
        bufs.n++;
        if (strcmp(vb->format, "d") != 0) {
            release(&bufs);
            PyErr_SetString(PyExc_ValueError, "ss_step: expected float64 arrays");
            return NULL;
        }
        len[k] = vb->len / 8;
    }
    Py_ssize_t n = len[0], m = len[1], p = len[2];
    if (n > 256 || m > 64) {
        release(&bufs);
        PyErr_SetString(PyExc_ValueError, "ss_step: at most 256 states and 64 inputs");
        return NULL;
    }
    double *x = (double *)bufs.view[0].buf, *u = (double *)bufs.view[1].buf;
    ARR(M, 0, (n + p) * (n + m), 0) ARR(xn, 3, n, 1) ARR(y, 4, p, 1)
    ss_step_core(M, n, m, p, x, u, xn, y);
    release(&bufs);
    Py_RETURN_NONE;
}

/* safety_evaluate(q, qd, qdd, l_prev, w_prev, b, hma, params[6], legs, v, w, J, c) -> ok
 * params = (dt, l_min, l_max, v_max, a_max, a_stop); the leg-limit checks of
 * SafetyLayer._evaluate (without the singularity-distance constraint). Returns -1 (and
 * fills nothing) when q, qd or qdd is not finite. */
/* The arithmetic of safety_evaluate (also run by the Cueing FMU's direct step): -1 for a
 * non-finite q, qd or qdd (nothing written), else 1 when every leg check passes, 0 if not. */
static int safety_evaluate_core(const double *q, const double *qd, const double *qdd,
                                const double *lp, const double *wp, const double *b,
                                const double *hma, const double *par, double *legs, double *v,
                                double *w, double *J, double *c)
{
    for (int i = 0; i < 6; i++)
        if (!isfinite(q[i]) || !isfinite(qd[i]) || !isfinite(qdd[i])) return -1;
    double dt = par[0], lmin = par[1], lmax = par[2], vm = par[3], am = par[4], as = par[5];
    kin(q, qd, b, hma, legs, J, c);
    int ok = 1;
    for (int i = 0; i < 6; i++) {
        double vi = 0.0, ai = 0.0;
        for (int j = 0; j < 6; j++) { vi += J[6 * i + j] * qd[j]; ai += J[6 * i + j] * qdd[j]; }
        v[i] = vi;
        ai += c[i];
        w[i] = (legs[i] - lp[i]) / dt;
        double fd = (w[i] - wp[i]) / dt;
        double d = (w[i] >= 0.0) ? lmax - legs[i] : legs[i] - lmin;
        if (!(legs[i] >= lmin) || !(legs[i] <= lmax) || !(fabs(vi) <= vm) ||
            !(fabs(w[i]) <= vm) || !(fabs(ai) <= am) || !(fabs(fd) <= am) ||
            !(2.0 * as * d - w[i] * w[i] >= 0.0))
            ok = 0;
    }
    return ok;
}

static PyObject *py_safety_evaluate(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "safety_evaluate";
    if (check_nargs(nargs, 13, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(q, 0, 6, 0) ARR(qd, 1, 6, 0) ARR(qdd, 2, 6, 0) ARR(lp, 3, 6, 0) ARR(wp, 4, 6, 0)
    ARR(b, 5, 18, 0) ARR(hma, 6, 18, 0) ARR(par, 7, 6, 0)
    ARR(legs, 8, 6, 1) ARR(v, 9, 6, 1) ARR(w, 10, 6, 1) ARR(J, 11, 36, 1) ARR(c, 12, 6, 1)
    int ok = safety_evaluate_core(q, qd, qdd, lp, wp, b, hma, par, legs, v, w, J, c);
    release(&bufs);
    return PyLong_FromLong(ok);
}

/* safety_track(q_d, qd_d, qdd_d, q, qd, params[4], a_ref) -> status
 * params = (dt, kq, kv, consistency_tol): the consistency test and tracking reference of
 * SafetyLayer.step. status -1 the demand is not finite (a_ref untouched), 0 inconsistent,
 * 1 consistent; a_ref = qdd_d + kq e_q + kv e_v. */
/* The arithmetic of safety_track (also run by the Cueing FMU's direct step). */
static int safety_track_core(const double *qd_, const double *vd, const double *ad,
                             const double *q, const double *v, const double *par, double *aref)
{
    for (int i = 0; i < 6; i++)
        if (!isfinite(qd_[i]) || !isfinite(vd[i]) || !isfinite(ad[i])) return -1;
    double dt = par[0], kq = par[1], kv = par[2], tol = par[3], mq = 0.0, mv = 0.0;
    for (int i = 0; i < 6; i++) {
        double pred = v[i] + ad[i] * dt;
        double ev = vd[i] - pred;
        double eq = qd_[i] - (q[i] + pred * dt);
        if (fabs(eq) > mq || eq != eq) mq = fabs(eq);
        if (fabs(ev) > mv || ev != ev) mv = fabs(ev);
        aref[i] = ad[i] + kq * eq + kv * ev;
    }
    return mq <= tol && mv <= tol;
}

static PyObject *py_safety_track(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "safety_track";
    if (check_nargs(nargs, 7, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(qd_, 0, 6, 0) ARR(vd, 1, 6, 0) ARR(ad, 2, 6, 0) ARR(q, 3, 6, 0) ARR(v, 4, 6, 0)
    ARR(par, 5, 4, 0) ARR(aref, 6, 6, 1)
    int status = safety_track_core(qd_, vd, ad, q, v, par, aref);
    release(&bufs);
    return PyLong_FromLong(status);
}

/* safety_bounds(legs, w, J, c, a_ref, params[8], lam_ref, lo, hi, lam_b) -> (within, hits)
 * params = (dt, l_min, l_max, length_margin, a_sp, v_plan, a_plan, a_brake): the per-leg
 * admissible leg-acceleration interval [lo, hi] of SafetyLayer._limit, the reference
 * lam_ref = J a_ref + c and the leg brake lam_b; within = lam_ref inside [lo, hi];
 * hits = bit mask of the limit kinds the reference breaks (bits 0-5 acceleration, 6-11
 * velocity, 12-17 stroke, by leg). */
/* The arithmetic of safety_bounds (also run by the Cueing FMU's direct step): within. */
static int safety_bounds_core(const double *legs, const double *v, const double *J,
                              const double *c, const double *aref, const double *par,
                              double *lref, double *lo, double *hi, double *lb, long *hits_out)
{
    double dt = par[0], lmin = par[1], lmax = par[2], marg = par[3], asp = par[4];
    double vplan = par[5], aplan = par[6], abrake = par[7];
    double ad = asp * dt;
    int within = 1;
    long hits = 0;
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int j = 0; j < 6; j++) s += J[6 * i + j] * aref[j];
        lref[i] = s + c[i];
        double dup = np_max(lmax - marg - legs[i], 0.0);
        double ddn = np_max(legs[i] - lmin - marg, 0.0);
        double cap_up = -ad + sqrt(ad * ad + 2.0 * asp * dup);
        double cap_dn = -ad + sqrt(ad * ad + 2.0 * asp * ddn);
        double vhi = np_min(vplan, cap_up);
        double vlo = np_max(-vplan, -cap_dn);
        double l_ = np_max(-aplan, (vlo - v[i]) / dt);
        double h_ = np_min(aplan, (vhi - v[i]) / dt);
        lb[i] = -np_sign(v[i]) * np_min(abrake, fabs(v[i]) / dt);
        lo[i] = np_min(l_, lb[i]);
        hi[i] = np_max(h_, lb[i]);
        double vref = v[i] + lref[i] * dt;
        if (fabs(lref[i]) > aplan) hits |= 1L << i;
        if (fabs(vref) > vplan) hits |= 1L << (6 + i);
        if (vref > cap_up || vref < -cap_dn) hits |= 1L << (12 + i);
        if (!(lref[i] >= lo[i]) || !(lref[i] <= hi[i])) within = 0;
    }
    *hits_out = hits;
    return within;
}

static PyObject *py_safety_bounds(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "safety_bounds";
    if (check_nargs(nargs, 10, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(legs, 0, 6, 0) ARR(v, 1, 6, 0) ARR(J, 2, 36, 0) ARR(c, 3, 6, 0) ARR(aref, 4, 6, 0)
    ARR(par, 5, 8, 0) ARR(lref, 6, 6, 1) ARR(lo, 7, 6, 1) ARR(hi, 8, 6, 1) ARR(lb, 9, 6, 1)
    long hits = 0;
    int within = safety_bounds_core(legs, v, J, c, aref, par, lref, lo, hi, lb, &hits);
    release(&bufs);
    return Py_BuildValue("(il)", within, hits);
}

/* safety_report(acc, pose, qdd_d, q_d, J, c, lam_ref, corr, leg_corr, dev, max_corr,
 *               max_dev) -> max |leg_corr|
 * corr = acc - qdd_d, leg_corr = J acc + c - lam_ref, dev = pose - q_d; max_corr and
 * max_dev updated in place with |corr|, |dev|. */
/* The arithmetic of safety_report (also run by the Cueing FMU's direct step). */
static double safety_report_core(const double *acc, const double *pose, const double *add,
                                 const double *qdes, const double *J, const double *c,
                                 const double *lref, double *corr, double *lcorr, double *dev,
                                 double *mcorr, double *mdev)
{
    double m = 0.0;
    for (int i = 0; i < 6; i++) {
        double s = 0.0;
        for (int j = 0; j < 6; j++) s += J[6 * i + j] * acc[j];
        corr[i] = acc[i] - add[i];
        lcorr[i] = (s + c[i]) - lref[i];
        dev[i] = pose[i] - qdes[i];
        double a = fabs(corr[i]), d = fabs(dev[i]), l = fabs(lcorr[i]);
        if (a > mcorr[i] || a != a) mcorr[i] = a;
        if (d > mdev[i] || d != d) mdev[i] = d;
        if (l > m || l != l) m = l;
    }
    return m;
}

static PyObject *py_safety_report(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "safety_report";
    if (check_nargs(nargs, 12, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(acc, 0, 6, 0) ARR(pose, 1, 6, 0) ARR(add, 2, 6, 0) ARR(qdes, 3, 6, 0) ARR(J, 4, 36, 0)
    ARR(c, 5, 6, 0) ARR(lref, 6, 6, 0) ARR(corr, 7, 6, 1) ARR(lcorr, 8, 6, 1) ARR(dev, 9, 6, 1)
    ARR(mcorr, 10, 6, 1) ARR(mdev, 11, 6, 1)
    double m = safety_report_core(acc, pose, add, qdes, J, c, lref, corr, lcorr, dev, mcorr,
                                  mdev);
    release(&bufs);
    return PyFloat_FromDouble(m);
}

/* Python's builtin min/max of two floats (the same NaN behaviour as the reference). */
static double pymin(double a, double b) { return (b < a) ? b : a; }
static double pymax(double a, double b) { return (b > a) ? b : a; }

/* classical_advance(y[17], state[10], params[14], state_out[10], pose, vel, acc) -> None
 * The per-sample part of ClassicalWashout._advance after the filter product: y the filter
 * outputs, state = (tilt[2], tilt_rate[2], euler_hp[3], euler_rate_hp[3]), params = (dt,
 * enable_tilt, tilt_angle_limit, tilt_rate_limit, tilt_gain, tilt_rate_step,
 * tilt_acceleration_limit, g, initial_pose[6]). */
/* The arithmetic of classical_advance (also run by the Cueing FMU's direct step): 0, or -1
 * when the Euler-rate matrix is singular (pitch at +-90 deg). */
static int classical_advance_core(const double *y, const double *st, const double *par,
                                  double *so, double *pose, double *vel, double *acc)
{
    double dt = par[0], lim = par[2], rate_lim = par[3], gain = par[4], rstep = par[5];
    double alim = par[6], g = par[7];
    const double *p0 = par + 8;
    double tilt[2] = {st[0], st[1]}, trate[2] = {0.0, 0.0}, tacc[2] = {0.0, 0.0};
    double st_in[10];
    memcpy(st_in, st, sizeof st_in); /* st and so may be the same array */
    for (int k = 0; k < 3; k++) {
        pose[k] = p0[k] + y[3 * k];
        vel[k] = y[3 * k + 1];
        acc[k] = y[3 * k + 2];
    }
    if (par[1] != 0.0) {
        double pitch_t = -asin(pymin(1.0, pymax(-1.0, y[15] / g)));
        pitch_t = pymin(lim, pymax(-lim, pitch_t));
        double roll_t = asin(pymin(1.0, pymax(-1.0, y[16] / (g * cos(pitch_t)))));
        roll_t = pymin(lim, pymax(-lim, roll_t));
        double target[2] = {roll_t, pitch_t}, rate[2] = {st_in[2], st_in[3]};
        for (int i = 0; i < 2; i++) {
            double e = target[i] - st_in[i];
            double cmd = pymin(rate_lim, gain * fabs(e));
            if (rstep < INFINITY) cmd = pymin(cmd, sqrt(2.0 * alim * fabs(e)));
            cmd = copysign(cmd, e);
            rate[i] += pymin(rstep, pymax(-rstep, cmd - rate[i]));
        }
        for (int i = 0; i < 2; i++) {
            double nt = st_in[i] + rate[i] * dt;
            nt = nt < -lim ? -lim : (nt > lim ? lim : nt); /* np.clip */
            trate[i] = (nt - st_in[i]) / dt;
            tacc[i] = (trate[i] - st_in[2 + i]) / dt;
            tilt[i] = nt;
        }
        so[0] = tilt[0]; so[1] = tilt[1]; so[2] = trate[0]; so[3] = trate[1];
    } else {
        so[0] = st_in[0]; so[1] = st_in[1]; so[2] = st_in[2]; so[3] = st_in[3];
    }
    double euler[3], rate_hp[3], T[9], R[9];
    for (int k = 0; k < 3; k++) euler[k] = st_in[4 + k] + p0[3 + k];
    rotation(euler[0], euler[1], 0.0, R, T, NULL);
    if (solve_n(3, T, y + 9, rate_hp) != 0) {
        return -1;
    }
    for (int k = 0; k < 3; k++) {
        double acc_hp = (rate_hp[k] - st_in[7 + k]) / dt;
        pose[3 + k] = euler[k];
        vel[3 + k] = rate_hp[k];
        acc[3 + k] = acc_hp;
        so[7 + k] = rate_hp[k];
        so[4 + k] = st_in[4 + k];
    }
    for (int i = 0; i < 2; i++) {
        pose[3 + i] += tilt[i];
        vel[3 + i] += trate[i];
        acc[3 + i] += tacc[i];
    }
    const double *dth = y + 12;
    if (dth[0] != 0.0 || dth[1] != 0.0 || dth[2] != 0.0) {
        double mid[3], inc[3];
        for (int k = 0; k < 3; k++) mid[k] = euler[k] + (0.5 * dt) * rate_hp[k];
        rotation(mid[0], mid[1], 0.0, R, T, NULL);
        if (solve_n(3, T, dth, inc) != 0) {
            return -1;
        }
        for (int k = 0; k < 3; k++) so[4 + k] = st_in[4 + k] + inc[k];
    }
    return 0;
}


static PyObject *py_classical_advance(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "classical_advance";
    if (check_nargs(nargs, 7, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(y, 0, 17, 0) ARR(st, 1, 10, 0) ARR(par, 2, 14, 0) ARR(so, 3, 10, 1)
    ARR(pose, 4, 6, 1) ARR(vel, 5, 6, 1) ARR(acc, 6, 6, 1)
    int status = classical_advance_core(y, st, par, so, pose, vel, acc);
    release(&bufs);
    if (status != 0) {
        PyErr_SetString(PyExc_ArithmeticError,
                        "classical_advance: Euler-rate matrix singular (pitch at +-90 deg)");
        return NULL;
    }
    Py_RETURN_NONE;
}

/* safety_candidate(anchor, s, a_ref, q, qd, dt, qdd_out, q_out, qd_out) -> None
 * qdd = anchor + s (a_ref - anchor), integrated with the layer's semi-implicit scheme:
 * qd' = qd + qdd dt, q' = q + qd' dt. */
/* The arithmetic of safety_candidate (also run by the Cueing FMU's direct step). */
static void safety_candidate_core(const double *anc, double s, const double *aref,
                                  const double *q, const double *qd, double dt, double *qdd_o,
                                  double *q_o, double *qd_o)
{
    for (int i = 0; i < 6; i++) {
        double a = anc[i] + s * (aref[i] - anc[i]);
        double v = qd[i] + a * dt;
        qdd_o[i] = a;
        qd_o[i] = v;
        q_o[i] = q[i] + v * dt;
    }
}

static PyObject *py_safety_candidate(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "safety_candidate";
    if (check_nargs(nargs, 9, FN)) return NULL;
    double s = PyFloat_AsDouble(args[1]), dt = PyFloat_AsDouble(args[5]);
    if (PyErr_Occurred()) return NULL;
    Buffers bufs = {.n = 0};
    ARR(anc, 0, 6, 0) ARR(aref, 2, 6, 0) ARR(q, 3, 6, 0) ARR(qd, 4, 6, 0)
    ARR(qdd_o, 6, 6, 1) ARR(q_o, 7, 6, 1) ARR(qd_o, 8, 6, 1)
    safety_candidate_core(anc, s, aref, q, qd, dt, qdd_o, q_o, qd_o);
    release(&bufs);
    Py_RETURN_NONE;
}

/* all_finite(a, b, c) -> bool: every entry of three float64 arrays finite */
static PyObject *py_all_finite(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "all_finite";
    if (check_nargs(nargs, 3, FN)) return NULL;
    Buffers bufs = {.n = 0};
    int ok = 1;
    for (int k = 0; k < 3 && ok; k++) {
        Py_buffer *v = &bufs.view[bufs.n];
        if (PyObject_GetBuffer(args[k], v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) {
            release(&bufs);
            return NULL;
        }
        bufs.n++;
        if (strcmp(v->format, "d") != 0) {
            release(&bufs);
            PyErr_Format(PyExc_ValueError, "%s: argument %d: expected float64 values", FN, k);
            return NULL;
        }
        const double *x = (const double *)v->buf;
        for (Py_ssize_t i = 0; i < v->len / 8; i++) if (!isfinite(x[i])) { ok = 0; break; }
    }
    release(&bufs);
    return PyBool_FromLong(ok);
}

/* The arithmetic of frobenius_distance (also run by the Cueing FMU's direct step). */
static double frobenius_core(const double *A, const double *B)
{
    double s = 0.0;
    for (int i = 0; i < 36; i++) { double d = A[i] - B[i]; s += d * d; }
    return sqrt(s);
}

/* frobenius_distance(A, B) -> float: sqrt(sum((A - B)**2)) of two 6x6 arrays */
static PyObject *py_frobenius_distance(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "frobenius_distance";
    if (check_nargs(nargs, 2, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(A, 0, 36, 0) ARR(B, 1, 36, 0)
    double s = frobenius_core(A, B);
    release(&bufs);
    return PyFloat_FromDouble(s);
}

/* solve6(A, b, x) -> int: 0, or -1 for a singular A */
static PyObject *py_solve6(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "solve6";
    if (check_nargs(nargs, 3, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(A, 0, 36, 0) ARR(bb, 1, 6, 0) ARR(x, 2, 6, 1)
    double xt[6];
    int s = solve_n(6, A, bb, xt);
    if (s == 0) memcpy(x, xt, sizeof xt);
    release(&bufs);
    return PyLong_FromLong(s);
}


/* The arithmetic of motion_sample (also run by the Vehicle FMU's direct step). */
static void motion_sample_core(const double *time, Py_ssize_t n, const double *table,
                               Py_ssize_t m, double t, int uniform, double t0, double step,
                               double *out)
{
    double t_first = time[0], t_end = time[n - 1];
    if (t != t) { /* NaN: NaN out (no index from it) */
        for (Py_ssize_t j = 0; j < m; j++) out[j] = NAN;
        return;
    }
    if (t <= t_first || t >= t_end) {
        const double *row = table + (t <= t_first ? 0 : (n - 1) * m);
        memcpy(out, row, sizeof(double) * m);
        return;
    }
    Py_ssize_t last = n - 2, i;
    if (uniform) {
        /* truncation = int(), clamped to [0, last] in double before the cast (t0 and
         * step come from the object: never an index outside the table) */
        double k = trunc((t - t0) / step);
        i = k >= (double)last ? last : (k > 0.0 ? (Py_ssize_t)k : 0);
        /* The grid is uniform only to a relative 1e-6 of a step: fix an off-by-one. */
        if (t < time[i] && i > 0) i -= 1;
        else if (t > time[i + 1] && i < last) i += 1;
    } else {
        /* searchsorted(time, t, side="right") - 1: the last index with time <= t */
        Py_ssize_t lo = 0, hi = n;
        while (lo < hi) {
            Py_ssize_t mid = lo + (hi - lo) / 2;
            if (time[mid] <= t) lo = mid + 1; else hi = mid;
        }
        i = lo - 1;
        if (i > last) i = last;
        if (i < 0) i = 0;
    }
    double t_i = time[i];
    double w = (t - t_i) / (time[i + 1] - t_i);
    const double *a = table + i * m, *b = a + m;
    for (Py_ssize_t j = 0; j < m; j++) out[j] = a[j] + w * (b[j] - a[j]);
}

/* motion_sample(time, table, t, uniform, t0, step, out) -> None: one row of a motion table
 * (cueing.vehicle.Motion) at time t, linearly interpolated, held at the ends. time: (N,),
 * table: (N, m), out: (m,). */
static PyObject *py_motion_sample(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "motion_sample";
    if (check_nargs(nargs, 7, FN)) return NULL;
    Buffers bufs = {.n = 0};
    Py_buffer *tv = &bufs.view[0];
    if (PyObject_GetBuffer(args[0], tv, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) != 0) return NULL;
    bufs.n = 1;
    Py_ssize_t n = tv->len / 8;
    if (strcmp(tv->format, "d") != 0 || n < 2) {
        release(&bufs);
        PyErr_Format(PyExc_ValueError, "%s: argument 0: expected >= 2 float64 times", FN);
        return NULL;
    }
    Py_buffer *ov = &bufs.view[1];
    if (PyObject_GetBuffer(args[6], ov, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) != 0) {
        release(&bufs);
        return NULL;
    }
    bufs.n = 2;
    Py_ssize_t m = ov->len / 8;
    if (strcmp(ov->format, "d") != 0 || m < 1) {
        release(&bufs);
        PyErr_Format(PyExc_ValueError, "%s: argument 6: expected float64 values", FN);
        return NULL;
    }
    const double *time = (const double *)tv->buf;
    double *out = (double *)ov->buf;
    ARR(table, 1, n * m, 0)
    double t = PyFloat_AsDouble(args[2]);
    int uniform = PyObject_IsTrue(args[3]);
    double t0 = PyFloat_AsDouble(args[4]), step = PyFloat_AsDouble(args[5]);
    if (PyErr_Occurred() || uniform < 0) { release(&bufs); return NULL; }
    motion_sample_core(time, n, table, m, t, uniform, t0, step, out);
    release(&bufs);
    Py_RETURN_NONE;
}

/* ------------------------------------------------------------------------ the layer's limiting */

/* Smallest singular value of a 6x6 matrix: one-sided (Hestenes) Jacobi on a copy, column
 * pairs rotated until every pair is orthogonal to 1e-15 relative (at most 60 sweeps), the
 * singular values are then the column norms. One-sided Jacobi computes small singular
 * values to high relative accuracy (LAPACK's bidiagonal SVD, numpy's, to eps * sigma_max
 * absolute): tests/test_kernels.py compares both. A non-finite entry gives NaN. */
static double sigma_min_core(const double *J)
{
    double A[36];
    for (int i = 0; i < 36; i++) {
        if (!isfinite(J[i])) return NAN;
        A[i] = J[i];
    }
    for (int sweep = 0; sweep < 60; sweep++) {
        int rotated = 0;
        for (int p = 0; p < 5; p++)
            for (int q = p + 1; q < 6; q++) {
                double a = 0.0, b = 0.0, g = 0.0;
                for (int i = 0; i < 6; i++) {
                    double x = A[6 * i + p], y = A[6 * i + q];
                    a += x * x; b += y * y; g += x * y;
                }
                if (g == 0.0 || !(fabs(g) > 1e-15 * sqrt(a * b))) continue;
                rotated = 1;
                double zeta = (b - a) / (2.0 * g);
                double t = (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                double cs = 1.0 / sqrt(1.0 + t * t), sn = cs * t;
                for (int i = 0; i < 6; i++) {
                    double x = A[6 * i + p], y = A[6 * i + q];
                    A[6 * i + p] = cs * x - sn * y;
                    A[6 * i + q] = sn * x + cs * y;
                }
            }
        if (!rotated) break;
    }
    double m = INFINITY;
    for (int j = 0; j < 6; j++) {
        double s = 0.0;
        for (int i = 0; i < 6; i++) s += A[6 * i + j] * A[6 * i + j];
        s = sqrt(s);
        if (s < m) m = s;
    }
    return m;
}

/* sigma_min(J) -> float */
static PyObject *py_sigma_min(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "sigma_min";
    if (check_nargs(nargs, 1, FN)) return NULL;
    Buffers bufs = {.n = 0};
    ARR(J, 0, 36, 0)
    double s = sigma_min_core(J);
    release(&bufs);
    return PyFloat_FromDouble(s);
}

/* The singularity-distance constraint of one candidate (SafetyLayer._regular, _sigma,
 * _stop_regular; numpy twin reference.safety_regular): rp = (dt, a_brake, sigma_min,
 * sigma_brake, sigma_check_stop, fk_tol, fk_max_iter). sref_J/sref (the last exactly
 * decomposed J and its sigma_min) are updated in place when an SVD runs; *hit is set
 * when an ordinary candidate fails. Returns 1 (regular) or 0. */
static int regular_core(const double *q, const double *legs, const double *w, const double *J,
                        int brake, int check_stop, const double *b, const double *hma,
                        const double *rp, double *sref_J, double *sref, int *hit)
{
    double dt = rp[0], abrake = rp[1], smin = rp[2], sbrake = rp[3], scheck = rp[4];
    double level = brake ? sbrake : scheck;
    /* _sigma: Weyl's bound against the reference, the SVD only below the level */
    double sig = *sref - frobenius_core(J, sref_J);
    if (!(sig >= level)) {
        sig = sigma_min_core(J);
        memcpy(sref_J, J, 36 * sizeof(double));
        *sref = sig;
    }
    if (brake) return sig >= sbrake;
    int moving = 0;
    for (int i = 0; i < 6; i++) moving = moving || w[i] != 0.0;
    if (sig >= scheck && !(check_stop && moving)) return 1;
    int ok = 0;
    if (sig >= smin) {
        /* _stop_regular: the leg brake's stop lengths, Newton from q (the branch of q) */
        double a_dt = abrake * dt, target[6], res[6], x[6], Jx[36], lx[6];
        for (int i = 0; i < 6; i++) {
            double speed = fabs(w[i]), n = floor(speed / a_dt);
            target[i] = legs[i] + (np_sign(w[i]) * dt) * (n * speed - ((a_dt * n) * (n + 1.0)) * 0.5);
            res[i] = legs[i] - target[i];
        }
        memcpy(x, q, sizeof x);
        memcpy(Jx, J, sizeof Jx);
        /* rp[6] comes from the layer's parameters (a saved state checks shape and
           finiteness only): a count outside [0, 1000] is not one the layer sets. */
        int iters = (rp[6] >= 0.0 && rp[6] <= 1000.0) ? (int)rp[6] : 0;
        for (int it = 0; it < iters; it++) {
            double step[6];
            if (solve_n(6, Jx, res, step) != 0) break;
            for (int i = 0; i < 6; i++) x[i] = x[i] - step[i];
            kin(x, NULL, b, hma, lx, Jx, NULL);
            double err = 0.0;
            for (int i = 0; i < 6; i++) {
                res[i] = lx[i] - target[i];
                double v = fabs(res[i]);
                if (v > err || v != v) err = v;
            }
            if (err <= rp[5]) {
                ok = sigma_min_core(Jx) >= smin;
                break;
            }
        }
    }
    if (!ok) *hit = 1;
    return ok;
}

/* safety_regular(q, legs, w, J, brake, check_stop, b, hma, params[7], sig_ref_J, sig_ref)
 *   -> (flags, sig_ref): flags bit 0 regular, bit 1 an ordinary candidate failed;
 * sig_ref_J updated in place when an SVD ran (sig_ref returned either way). */
static PyObject *py_safety_regular(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "safety_regular";
    if (check_nargs(nargs, 11, FN)) return NULL;
    long brake = PyLong_AsLong(args[4]), check_stop = PyLong_AsLong(args[5]);
    double sref = PyFloat_AsDouble(args[10]);
    if (PyErr_Occurred()) return NULL;
    Buffers bufs = {.n = 0};
    ARR(q, 0, 6, 0) ARR(legs, 1, 6, 0) ARR(w, 2, 6, 0) ARR(J, 3, 36, 0) ARR(b, 6, 18, 0)
    ARR(hma, 7, 18, 0) ARR(rp, 8, 7, 0) ARR(sref_J, 9, 36, 1)
    int hit = 0;
    int ok = regular_core(q, legs, w, J, brake != 0, check_stop != 0, b, hma, rp, sref_J, &sref,
                          &hit);
    release(&bufs);
    return Py_BuildValue("(id)", ok | (hit << 1), sref);
}

/* reach(p, q): the largest t in [0, 1] with p + t (q - p) inside [lo, hi] (SafetyLayer.
 * _limit's helper; numpy's NaN-propagating min, then Python's min and isfinite). */
static double reach_core(const double *p, const double *q, const double *lo, const double *hi)
{
    double mh = INFINITY, ml = INFINITY;
    int nan_h = 0, nan_l = 0;
    for (int i = 0; i < 6; i++) {
        double dq = q[i] - p[i];
        double th = q[i] > hi[i] ? (hi[i] - p[i]) / dq : 1.0;
        double tl = q[i] < lo[i] ? (lo[i] - p[i]) / dq : 1.0;
        if (th != th) nan_h = 1; else if (th < mh) mh = th;
        if (tl != tl) nan_l = 1; else if (tl < ml) ml = tl;
    }
    if (nan_h) mh = NAN;
    if (nan_l) ml = NAN;
    double t = mh; /* Python's min(mh, ml, 1.0) */
    if (ml < t) t = ml;
    if (1.0 < t) t = 1.0;
    return isfinite(t) ? (t > 0.0 ? t : 0.0) : 0.0;
}

/* SafetyLayer._pose_brake_rate: the smallest kappa in [0, 1/dt] with c - kappa v inside
 * [lo, hi] for every leg; returns 0 and *kappa, or -1 (None). */
static int pose_brake_rate_core(const double *v, const double *c, const double *lo,
                                const double *hi, double dt, double *kappa)
{
    double k_lo = 0.0, k_hi = 1.0 / dt;
    double min_b1p = INFINITY, max_b2p = -INFINITY, min_b2n = INFINITY, max_b1n = -INFINITY;
    int any_p = 0, any_n = 0, nan_b1p = 0, nan_b2p = 0, nan_b2n = 0, nan_b1n = 0;
    for (int i = 0; i < 6; i++) {
        int pos = v[i] > 0.0, neg = v[i] < 0.0;
        if (!pos && !neg) {
            if (c[i] < lo[i] || c[i] > hi[i]) return -1;
            continue;
        }
        double b1 = (c[i] - lo[i]) / v[i], b2 = (c[i] - hi[i]) / v[i];
        if (pos) {
            any_p = 1;
            if (b1 != b1) nan_b1p = 1; else if (b1 < min_b1p) min_b1p = b1;
            if (b2 != b2) nan_b2p = 1; else if (b2 > max_b2p) max_b2p = b2;
        } else {
            any_n = 1;
            if (b2 != b2) nan_b2n = 1; else if (b2 < min_b2n) min_b2n = b2;
            if (b1 != b1) nan_b1n = 1; else if (b1 > max_b1n) max_b1n = b1;
        }
    }
    /* Python's min/max of a float and numpy's NaN-propagating reduction: a NaN is ignored */
    if (any_p) {
        if (!nan_b1p && min_b1p < k_hi) k_hi = min_b1p;
        if (!nan_b2p && max_b2p > k_lo) k_lo = max_b2p;
    }
    if (any_n) {
        if (!nan_b2n && min_b2n < k_hi) k_hi = min_b2n;
        if (!nan_b1n && max_b1n > k_lo) k_lo = max_b1n;
    }
    if (!(k_lo <= k_hi)) return -1;
    *kappa = k_lo;
    return 0;
}

/* What safety_limit_core produces: the emitted sample and its exact parts, the report,
 * the updated maxima and singularity reference, and the step's flags. */
typedef struct {
    double q[6], qd[6], qdd[6], legs[6], v[6], w[6], J[36], c[6];
    double corr[6], lcorr[6], dev[6], mcorr[6], mdev[6], sref_J[36], sref, scale, largest;
    long hits;
    int within, backoffs, sing_hit, active;
} LimitOut;

/* SafetyLayer._limit (numpy twin reference.safety_limit): the per-leg intervals, the
 * candidates (pose-space anchor, leg anchor, back-offs), each verified with the exact
 * checks and the singularity-distance constraint, else the brake at a_brake, then a_max;
 * the report of the chosen sample. st = the tracked state (q, qd, l, v, w, c: 6 x 6),
 * J its Jacobian. Returns 0 (o filled), 1 the brake's pose acceleration is singular (a
 * fault), 2 no candidate and neither brake verified (a guarantee breach): on 1 and 2 o
 * holds nothing to commit (the caller's Python path decides). */
static int safety_limit_core(const double *aref, const double *qdes, const double *add,
                             const double *st, const double *J, const double *b,
                             const double *hma, const double *bpar, const double *epar,
                             const double *rpar, const double *sref_J, double sref,
                             const double *mcorr, const double *mdev, LimitOut *o)
{
    const double *q = st, *qd = st + 6, *l = st + 12, *v = st + 18, *w = st + 24, *c = st + 30;
    double dt = bpar[0], lref[6], lo[6], hi[6], lb[6], rhs[6], ab[6];
    o->within = safety_bounds_core(l, w, J, c, aref, bpar, lref, lo, hi, lb, &o->hits);
    for (int i = 0; i < 6; i++) rhs[i] = lb[i] - c[i];
    if (solve_n(6, J, rhs, ab) != 0) return 1; /* _pose_acc of the leg brake */
    memcpy(o->sref_J, sref_J, sizeof o->sref_J);
    o->sref = sref;
    o->backoffs = 0;
    o->sing_hit = 0;
    o->active = !o->within;
    /* candidates (s, anchor): at most 3 pose-anchored + 3 leg-anchored + 1 */
    double cs[7], ca[7][6];
    int nc = 0;
    if (o->within) {
        cs[0] = 1.0;
        memset(ca[0], 0, sizeof ca[0]);
        nc = 1;
    } else {
        double kappa, lam_p[6], a_p[6], lam_a[6];
        if (pose_brake_rate_core(v, c, lo, hi, dt, &kappa) == 0) {
            for (int i = 0; i < 6; i++) {
                lam_p[i] = c[i] - kappa * v[i];
                a_p[i] = -kappa * qd[i];
            }
            double s_p = reach_core(lam_p, lref, lo, hi);
            cs[nc] = s_p; memcpy(ca[nc++], a_p, sizeof a_p);
            if (s_p > 0.0) { cs[nc] = 0.5 * s_p; memcpy(ca[nc++], a_p, sizeof a_p); }
            cs[nc] = 0.0; memcpy(ca[nc++], a_p, sizeof a_p);
        }
        double t = reach_core(lb, c, lo, hi);
        for (int i = 0; i < 6; i++) lam_a[i] = lb[i] + t * (c[i] - lb[i]);
        double s = reach_core(lam_a, lref, lo, hi);
        double anchor[6];
        for (int i = 0; i < 6; i++) anchor[i] = (1.0 - t) * ab[i];
        cs[nc] = s; memcpy(ca[nc++], anchor, sizeof anchor);
        if (s > 0.0) {
            cs[nc] = 0.5 * s; memcpy(ca[nc++], anchor, sizeof anchor);
            cs[nc] = 0.0; memcpy(ca[nc++], anchor, sizeof anchor);
        }
        if (t > 0.0) {
            cs[nc] = 0.0;
            for (int i = 0; i < 6; i++) ca[nc][i] = (1.0 - 0.5 * t) * ab[i];
            nc++;
        }
    }
    int sing_on = rpar[2] > 0.0, chosen = 0;
    for (int k = 0; k < nc && !chosen; k++) {
        safety_candidate_core(ca[k], cs[k], aref, q, qd, dt, o->qdd, o->q, o->qd);
        int ok = safety_evaluate_core(o->q, o->qd, o->qdd, l, w, b, hma, epar, o->legs, o->v,
                                      o->w, o->J, o->c) == 1;
        if (ok && sing_on)
            ok = regular_core(o->q, o->legs, o->w, o->J, 0, !o->within, b, hma, rpar, o->sref_J,
                              &o->sref, &o->sing_hit);
        if (ok) {
            if (k > 0) o->active = 1;
            o->scale = cs[k];
            chosen = 1;
        } else {
            o->backoffs++;
        }
    }
    if (!chosen) { /* _emit_brake: the leg brake at a_brake, then at a_max */
        o->active = 1;
        o->scale = 0.0;
        const double decel[2] = {bpar[7], epar[4]}; /* a_brake, a_max */
        for (int k = 0; k < 2 && !chosen; k++) {
            double lam[6];
            for (int i = 0; i < 6; i++) {
                lam[i] = -np_sign(w[i]) * np_min(decel[k], fabs(w[i]) / dt);
                rhs[i] = lam[i] - c[i];
            }
            if (solve_n(6, J, rhs, o->qdd) != 0) continue;
            for (int i = 0; i < 6; i++) {
                o->qd[i] = qd[i] + o->qdd[i] * dt;
                o->q[i] = q[i] + o->qd[i] * dt;
            }
            int ok = safety_evaluate_core(o->q, o->qd, o->qdd, l, w, b, hma, epar, o->legs,
                                          o->v, o->w, o->J, o->c) == 1;
            if (ok && sing_on)
                ok = regular_core(o->q, o->legs, o->w, o->J, 1, 0, b, hma, rpar, o->sref_J,
                                  &o->sref, &o->sing_hit);
            if (ok) chosen = 1;
            else o->backoffs++;
        }
        if (!chosen) {
            o->backoffs = nc; /* the caller's brake counts its own back-offs */
            return 2;
        }
    }
    memcpy(o->mcorr, mcorr, sizeof o->mcorr);
    memcpy(o->mdev, mdev, sizeof o->mdev);
    o->largest = safety_report_core(o->qdd, o->q, add, qdes, J, c, lref, o->corr, o->lcorr,
                                    o->dev, o->mcorr, o->mdev);
    return 0;
}

/* safety_limit(a_ref, q_d, qdd_d, state[36], J, b, hma, bounds_params[8],
 *              evaluate_params[6], regular_params[7], sig_ref_J, sig_ref, max_corr,
 *              max_dev, out[60], out_J)
 *   -> (status, hits, within, backoffs, flags, scale, largest, sig_ref)
 * state rows (q, qd, l, v, w, c) of the tracked state, J its Jacobian; out rows (q, qd,
 * qdd, legs, v, w, c, corr, leg_corr, dev) of the emitted sample and out_J its Jacobian;
 * flags bit 0 active, bit 1 a singularity-constraint hit. status 0: out, out_J, sig_ref_J,
 * max_corr, max_dev written; 1 (fault) or 2 (breach): nothing written but the counts. */
static PyObject *py_safety_limit(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "safety_limit";
    if (check_nargs(nargs, 16, FN)) return NULL;
    double sref = PyFloat_AsDouble(args[11]);
    if (PyErr_Occurred()) return NULL;
    Buffers bufs = {.n = 0};
    ARR(aref, 0, 6, 0) ARR(qdes, 1, 6, 0) ARR(add, 2, 6, 0) ARR(st, 3, 36, 0) ARR(J, 4, 36, 0)
    ARR(b, 5, 18, 0) ARR(hma, 6, 18, 0) ARR(bpar, 7, 8, 0) ARR(epar, 8, 6, 0) ARR(rpar, 9, 7, 0)
    ARR(sref_J, 10, 36, 1) ARR(mcorr, 12, 6, 1) ARR(mdev, 13, 6, 1) ARR(out, 14, 60, 1)
    ARR(out_J, 15, 36, 1)
    LimitOut o;
    int status = safety_limit_core(aref, qdes, add, st, J, b, hma, bpar, epar, rpar, sref_J,
                                   sref, mcorr, mdev, &o);
    if (status == 0) {
        const double *rows[10] = {o.q, o.qd, o.qdd, o.legs, o.v, o.w, o.c, o.corr, o.lcorr, o.dev};
        for (int k = 0; k < 10; k++) memcpy(out + 6 * k, rows[k], 6 * sizeof(double));
        memcpy(out_J, o.J, sizeof o.J);
        memcpy(sref_J, o.sref_J, sizeof o.sref_J);
        memcpy(mcorr, o.mcorr, sizeof o.mcorr);
        memcpy(mdev, o.mdev, sizeof o.mdev);
        sref = o.sref;
    }
    release(&bufs);
    if (status == 1)
        return Py_BuildValue("(iliiiddd)", 1, o.hits, o.within, 0, 0, 0.0, 0.0, sref);
    return Py_BuildValue("(iliiiddd)", status, o.hits, o.within, o.backoffs,
                         o.active | (o.sing_hit << 1), status == 0 ? o.scale : 0.0,
                         status == 0 ? o.largest : 0.0, sref);
}

/* ------------------------------------------------------------------------ coupled MPC rows */

/* A C-contiguous buffer of any length: float64 (ints = 0) or int64 (ints = 1); its number
 * of items in *n. */
static void *arg_any(Buffers *bufs, PyObject *obj, Py_ssize_t *n, int writable, int ints,
                     const char *fn, int pos)
{
    Py_buffer *v = &bufs->view[bufs->n];
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, v, flags) != 0) {
        PyErr_Format(PyExc_TypeError, "%s: argument %d: expected a C-contiguous%s %s array",
                     fn, pos, writable ? " writable" : "", ints ? "int64" : "float64");
        return NULL;
    }
    bufs->n++;
    const char *f = v->format ? v->format : "?";
    int ok = v->itemsize == 8 &&
             (ints ? (strcmp(f, "l") == 0 || strcmp(f, "q") == 0 || strcmp(f, "=q") == 0 ||
                      strcmp(f, "<q") == 0)
                   : strcmp(f, "d") == 0);
    if (!ok) {
        PyErr_Format(PyExc_ValueError, "%s: argument %d: expected %s values, got format %s",
                     fn, pos, ints ? "int64" : "float64", f);
        return NULL;
    }
    *n = v->len / 8;
    return v->buf;
}

/* mpc_leg_rows(pose, rate, b, hma, free, init, fq, fv, stroke_k, gam_stroke, rate_k,
 *              gam_rate, acc_k, acc_sel, bounds, A, lower, upper) -> None
 * (the per-leg rows of the coupled MPC; formulas and the compact (i, f, block) layout of
 * the maps in reference.mpc_leg_rows) */
static PyObject *py_mpc_leg_rows(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "mpc_leg_rows";
    if (check_nargs(nargs, 18, FN)) return NULL;
    Buffers bufs = {.n = 0};
    Py_ssize_t np6, nr6, nf, nfq, nfv, ns, ngs, nr, ngr, na, nga, nA, nlo, nup;
    double *pose = arg_any(&bufs, args[0], &np6, 0, 0, FN, 0);
    if (!pose) goto fail;
    double *rate = arg_any(&bufs, args[1], &nr6, 0, 0, FN, 1);
    if (!rate) goto fail;
    ARR(b, 2, 18, 0) ARR(hma, 3, 18, 0)
    long long *free_ = arg_any(&bufs, args[4], &nf, 0, 1, FN, 4);
    if (!free_) goto fail;
    ARR(init, 5, 6, 0)
    double *fq = arg_any(&bufs, args[6], &nfq, 0, 0, FN, 6);
    if (!fq) goto fail;
    double *fv = arg_any(&bufs, args[7], &nfv, 0, 0, FN, 7);
    if (!fv) goto fail;
    long long *sk = arg_any(&bufs, args[8], &ns, 0, 1, FN, 8);
    if (!sk) goto fail;
    double *gs = arg_any(&bufs, args[9], &ngs, 0, 0, FN, 9);
    if (!gs) goto fail;
    long long *rk = arg_any(&bufs, args[10], &nr, 0, 1, FN, 10);
    if (!rk) goto fail;
    double *gr = arg_any(&bufs, args[11], &ngr, 0, 0, FN, 11);
    if (!gr) goto fail;
    long long *ak = arg_any(&bufs, args[12], &na, 0, 1, FN, 12);
    if (!ak) goto fail;
    double *ga = arg_any(&bufs, args[13], &nga, 0, 0, FN, 13);
    if (!ga) goto fail;
    ARR(bounds, 14, 4, 0)
    double *A = arg_any(&bufs, args[15], &nA, 1, 0, FN, 15);
    if (!A) goto fail;
    double *lower = arg_any(&bufs, args[16], &nlo, 1, 0, FN, 16);
    if (!lower) goto fail;
    double *upper = arg_any(&bufs, args[17], &nup, 1, 0, FN, 17);
    if (!upper) goto fail;
    Py_ssize_t n = np6 / 6, rows = 6 * (ns + nr + na);
    Py_ssize_t nvar = rows > 0 ? nA / rows : 0, nb = nf > 0 ? nvar / nf : 0;
    if (n < 2 || np6 != 6 * n || nr6 != np6 || nf < 1 || nf > 6 || nfq != (n - 1) * nf ||
        nfv != nfq || rows == 0 || nb < 1 || nA != rows * nvar || nvar != nb * nf ||
        nlo != rows || nup != rows || ngs != ns * nf * nb || ngr != nr * nf * nb ||
        nga != na * nf * nb) {
        PyErr_Format(PyExc_ValueError, "%s: inconsistent array sizes (poses %zd, freedoms %zd, "
                     "rows %zd, A %zd values)", FN, n, nf, rows, nA);
        goto fail;
    }
    for (Py_ssize_t i = 0; i < nf; i++)
        if (free_[i] < 0 || free_[i] > 5) {
            PyErr_Format(PyExc_ValueError, "%s: free coordinate %lld outside 0..5", FN, free_[i]);
            goto fail;
        }
    for (Py_ssize_t i = 0; i < ns + nr + na; i++) {
        long long k = i < ns ? sk[i] : (i < ns + nr ? rk[i - ns] : ak[i - ns - nr]);
        if (k < (i < ns + nr ? 1 : 0) || k >= n) {
            PyErr_Format(PyExc_ValueError, "%s: sample index %lld outside the trajectory "
                         "(%zd poses)", FN, k, n);
            goto fail;
        }
    }
    double *legs = PyMem_Malloc(sizeof(double) * n * 48);
    if (!legs) { PyErr_NoMemory(); goto fail; }
    double *J = legs + 6 * n, *c = legs + 42 * n;
    for (Py_ssize_t k = 0; k < n; k++)
        kin(pose + 6 * k, rate + 6 * k, b, hma, legs + 6 * k, J + 36 * k, c + 6 * k);
    double lmin = bounds[0], lmax = bounds[1], vmax = bounds[2], amax = bounds[3];
    Py_ssize_t row = 0;
    /* three blocks: stroke, velocity, acceleration */
    for (int blk = 0; blk < 3; blk++) {
        Py_ssize_t m = blk == 0 ? ns : (blk == 1 ? nr : na);
        const long long *ks = blk == 0 ? sk : (blk == 1 ? rk : ak);
        const double *G = blk == 0 ? gs : (blk == 1 ? gr : ga);
        for (Py_ssize_t i = 0; i < m; i++) {
            long long s = ks[i];
            const double *Js = J + 36 * s, *Gi = G + i * nf * nb;
            double vec[6]; /* stroke: init + fq - q_bar; velocity: fv */
            for (Py_ssize_t f = 0; f < nf; f++) {
                if (blk == 0)
                    vec[f] = init[free_[f]] + fq[(s - 1) * nf + f] - pose[6 * s + free_[f]];
                else if (blk == 1)
                    vec[f] = fv[(s - 1) * nf + f];
            }
            for (int leg = 0; leg < 6; leg++, row++) {
                const double *Jl = Js + 6 * leg;
                double *Ar = A + row * nvar;
                double base = 0.0;
                for (Py_ssize_t f = 0; f < nf; f++) {
                    double jf = Jl[free_[f]];
                    const double *Gf = Gi + f * nb; /* variable (block k, freedom f) */
                    for (Py_ssize_t k = 0; k < nb; k++) Ar[k * nf + f] = jf * Gf[k];
                    if (blk < 2) base += jf * vec[f];
                }
                if (blk == 0) {
                    base += legs[6 * s + leg];
                    lower[row] = lmin - base; upper[row] = lmax - base;
                } else if (blk == 1) {
                    lower[row] = -vmax - base; upper[row] = vmax - base;
                } else {
                    double ca = c[6 * s + leg];
                    lower[row] = -amax - ca; upper[row] = amax - ca;
                }
            }
        }
    }
    PyMem_Free(legs);
    release(&bufs);
    Py_RETURN_NONE;
fail:
    release(&bufs);
    return NULL;
}

/* mpc_advance(q, qd, u, dt, free, init, pose, vel, acc) -> None
 * (one loop step of the coupled MPC between solves; reference.mpc_advance) */
static PyObject *py_mpc_advance(PyObject *self, PyObject *const *args, Py_ssize_t nargs)
{
    static const char FN[] = "mpc_advance";
    if (check_nargs(nargs, 9, FN)) return NULL;
    double dt = PyFloat_AsDouble(args[3]);
    if (dt == -1.0 && PyErr_Occurred()) return NULL;
    Buffers bufs = {.n = 0};
    Py_ssize_t nf, nfree;
    double *q = arg_any(&bufs, args[0], &nf, 1, 0, FN, 0);
    if (!q) goto fail;
    long long *free_ = arg_any(&bufs, args[4], &nfree, 0, 1, FN, 4);
    if (!free_) goto fail;
    if (nf < 1 || nf > 6 || nfree != nf) {
        PyErr_Format(PyExc_ValueError, "%s: %zd pose deviations for %zd free coordinates "
                     "(expected 1..6 of each)", FN, nf, nfree);
        goto fail;
    }
    for (Py_ssize_t i = 0; i < nf; i++)
        if (free_[i] < 0 || free_[i] > 5) {
            PyErr_Format(PyExc_ValueError, "%s: free coordinate %lld outside 0..5", FN, free_[i]);
            goto fail;
        }
    ARR(qd, 1, nf, 1) ARR(u, 2, nf, 0) ARR(init, 5, 6, 0)
    ARR(pose, 6, 6, 1) ARR(vel, 7, 6, 1) ARR(acc, 8, 6, 1)
    for (int j = 0; j < 6; j++) { pose[j] = init[j]; vel[j] = 0.0; acc[j] = 0.0; }
    for (Py_ssize_t i = 0; i < nf; i++) {
        long long j = free_[i];
        pose[j] += q[i]; vel[j] = qd[i]; acc[j] = u[i];
        q[i] = q[i] + qd[i] * dt + 0.5 * u[i] * dt * dt;
        qd[i] = qd[i] + u[i] * dt;
    }
    release(&bufs);
    Py_RETURN_NONE;
fail:
    release(&bufs);
    return NULL;
}

/* ------------------------------------------------------------------------ direct steps */

/* A direct step: one FMI doStep of an FMU done entirely here, on the FMU slave's own numpy
 * buffers, called by the FMU's binary shim without Python and without the GIL
 * (fmu_src/shim/fmi2_shim.c, "Direct doStep"; the policy of when it may run is the
 * slave's: fmu_src/fmu_common.py, CueingSlave._direct_arm). ctx is the slave's context, a
 * uint64 numpy array the slave fills in Python:
 *   [0] armed (0: the slave's Python doStep must run)
 *   [1] reserved (0)
 *   [2] start_time, [3] dt (bits of doubles), [4] int64 *n_steps, [5] double *time
 *   [6] the publish program (uint64 rows: kind, dst, src, count), [7] its number of rows
 *   [8...] the addresses the kernel works on (below, per FMU).
 * A step function returns 0 when it did the step (state, clock and output buffers written
 * exactly as the slave's Python doStep would write them) and 1 when the step is not for it
 * (not armed, a step size that is not one internal sample dt, or a sample that needs
 * the Python path: a fault, a log message). It decides that before it writes anything: on 1 nothing was changed. */
#include <stdint.h>

typedef int (*direct_step_fn)(const uint64_t *ctx, double step_size);

static double bits_double(uint64_t u) { double d; memcpy(&d, &u, sizeof d); return d; }
#define CTX_PTR(type, k) ((type *)(uintptr_t)ctx[k])

/* Accepted step? Armed, and the step is one internal sample as the slave's do_step tests
 * it (math.isclose(1 * dt, step_size, rel_tol=1e-9, abs_tol=1e-12); a NaN fails). Then the
 * new sample count and time (start_time + n_steps * dt, as do_step computes them). */
static int direct_clock(const uint64_t *ctx, double step_size, int64_t *n, double *t)
{
    double dt = bits_double(ctx[3]);
    double big = fabs(dt) > fabs(step_size) ? fabs(dt) : fabs(step_size);
    double tol = 1e-9 * big > 1e-12 ? 1e-9 * big : 1e-12;
    if (!ctx[0] || !(fabs(dt - step_size) <= tol)) return 0;
    *n = *CTX_PTR(int64_t, 4) + 1;
    *t = bits_double(ctx[2]) + (double)*n * dt;
    return 1;
}

/* Commit the clock and run the publish program (the slave's _publish, as data). Rows:
 * 1 copy count doubles; 2 int64 -> int32; 3 int64 -> int32 0/1 (value != 0); 4 one int32
 * 0/1: any of count bytes (a numpy bool array) non-zero. */
static void direct_commit(const uint64_t *ctx, int64_t n, double t)
{
    *CTX_PTR(int64_t, 4) = n;
    *CTX_PTR(double, 5) = t;
    const uint64_t *row = CTX_PTR(const uint64_t, 6);
    for (uint64_t r = 0; r < ctx[7]; r++, row += 4) {
        uint64_t count = row[3];
        if (row[0] == 1) {
            memcpy((void *)(uintptr_t)row[1], (const void *)(uintptr_t)row[2], 8 * count);
        } else if (row[0] == 4) {
            const unsigned char *src = (const unsigned char *)(uintptr_t)row[2];
            int32_t any = 0;
            for (uint64_t i = 0; i < count; i++) any = any || src[i] != 0;
            *(int32_t *)(uintptr_t)row[1] = any;
        } else {
            int32_t *dst = (int32_t *)(uintptr_t)row[1];
            const int64_t *src = (const int64_t *)(uintptr_t)row[2];
            for (uint64_t i = 0; i < count; i++)
                dst[i] = row[0] == 2 ? (int32_t)src[i] : (int32_t)(src[i] != 0);
        }
    }
}

/* Hexapod FMU (fmu_src/hexapod_slave.py), the usual sample: every leg output finite and
 * every leg inside its stroke (else the Python path holds or clamps and logs). ctx[8...]:
 * pose, pose_rate, pose_acc, b, h_minus_a, limits[4], length, velocity, acceleration,
 * utilisation[18], counters (int64: violation, violation_count, fault_code, fault_count). */
static int direct_hexapod(const uint64_t *ctx, double step_size)
{
    int64_t n;
    double t, legs[6], vel[6], acc[6], util[18];
    if (!direct_clock(ctx, step_size, &n, &t)) return 1;
    int flags = leg_demand_core(CTX_PTR(double, 8), CTX_PTR(double, 9), CTX_PTR(double, 10),
                                CTX_PTR(double, 11), CTX_PTR(double, 12), CTX_PTR(double, 13),
                                legs, vel, acc, util);
    if (!(flags & 1) || (flags & 4)) return 1;
    memcpy(CTX_PTR(double, 14), legs, sizeof legs);
    memcpy(CTX_PTR(double, 15), vel, sizeof vel);
    memcpy(CTX_PTR(double, 16), acc, sizeof acc);
    memcpy(CTX_PTR(double, 17), util, sizeof util);
    int64_t *counters = CTX_PTR(int64_t, 18);
    counters[0] = (flags & 2) ? 1 : 0;
    counters[1] += counters[0];
    counters[2] = 0;
    direct_commit(ctx, n, t);
    return 0;
}

/* Vehicle FMU (fmu_src/vehicle_slave.py): one row of its motion table at the new time.
 * ctx[8...]: time (N,), N, table (N, m), m, uniform, t0 and step (bits), out (m,). */
static int direct_vehicle(const uint64_t *ctx, double step_size)
{
    int64_t n;
    double t;
    if (!direct_clock(ctx, step_size, &n, &t) || !isfinite(t)) return 1;
    motion_sample_core(CTX_PTR(const double, 8), (Py_ssize_t)ctx[9], CTX_PTR(const double, 10),
                       (Py_ssize_t)ctx[11], t, ctx[12] != 0, bits_double(ctx[13]),
                       bits_double(ctx[14]), CTX_PTR(double, 15));
    direct_commit(ctx, n, t);
    return 0;
}

/* Platform FMU (fmu_src/platform_slave.py, cueing.platform.MotionSystem.step): servo loops,
 * forward kinematics, cab motion, then the vestibular filter; a sample whose forward
 * kinematics fails is left to the Python path (it raises with the message). ctx[8...]:
 * length, velocity and acceleration demand (inputs), the model's length, velocity, pose,
 * kernel parameters[12], b, h_minus_a, acceleration, pose_rate, pose_acc, specific_force,
 * angular_velocity, saturated (numpy bool[6]), end-stop hits (int64), the vestibular
 * filter's M, its number of states, its state, perceived[6]. */
static int direct_platform(const uint64_t *ctx, double step_size)
{
    int64_t n;
    double t, ln[6], vn[6], an[6], qn[6], rn[6], accn[6], cab[6], sat[6], err, xn[256], y[6];
    int hits;
    if (!direct_clock(ctx, step_size, &n, &t)) return 1;
    if (platform_step_core(CTX_PTR(double, 8), CTX_PTR(double, 9), CTX_PTR(double, 10),
                           CTX_PTR(double, 11), CTX_PTR(double, 12), CTX_PTR(double, 13),
                           CTX_PTR(double, 14), CTX_PTR(double, 15), CTX_PTR(double, 16),
                           ln, vn, an, qn, rn, accn, cab, sat, &hits, &err) != 0)
        return 1;
    Py_ssize_t ns = (Py_ssize_t)ctx[25];
    if (ns > 256) return 1;
    double *state = CTX_PTR(double, 26);
    ss_step_core(CTX_PTR(double, 24), ns, 6, 6, state, cab, xn, y);
    memcpy(CTX_PTR(double, 11), ln, sizeof ln);
    memcpy(CTX_PTR(double, 12), vn, sizeof vn);
    memcpy(CTX_PTR(double, 13), qn, sizeof qn);
    memcpy(CTX_PTR(double, 17), an, sizeof an);
    memcpy(CTX_PTR(double, 18), rn, sizeof rn);
    memcpy(CTX_PTR(double, 19), accn, sizeof accn);
    memcpy(CTX_PTR(double, 20), cab, 3 * sizeof(double));
    memcpy(CTX_PTR(double, 21), cab + 3, 3 * sizeof(double));
    unsigned char *saturated = CTX_PTR(unsigned char, 22);
    for (int i = 0; i < 6; i++) saturated[i] = sat[i] != 0.0;
    *CTX_PTR(int64_t, 23) += hits;
    memcpy(state, xn, sizeof(double) * (size_t)ns);
    memcpy(CTX_PTR(double, 27), y, sizeof y);
    direct_commit(ctx, n, t);
    return 0;
}

/* Cueing FMU (fmu_src/cueing_slave.py, cueing.safety.SafeCueing.step) with the classical
 * washout, the (unswitched, tilt-free) LQG or the MPC between its solves: a finite,
 * plausible car input well inside the fault bounds; the washout
 * (cueing.algorithms.classical: ss_step, classical_advance), the LQG's filter or the MPC's
 * driver model and held plan (MPCCueing.step without a solve: ss_step, mpc_advance; its
 * solve samples run in Python); a finite demand; the layer (SafetyLayer.step) passing it unchanged
 * (consistent and passing its exact checks and the singularity constraint, regular_core)
 * or limiting it (safety_limit_core: tracking, candidates, back-offs, the brake, SVDs and
 * stop-pose checks), all in locals. Left to the Python path, before anything is written:
 * a fault (bad input, non-finite demand, a singular Jacobian) and a guarantee breach (no
 * candidate and no brake verified). The slave arms it only with the phase rule "none"
 * outside the fault mode. ctx[8...]:
 *   8 car specific force[3], 9 angular velocity[3];
 *   10 the algorithm's M, 11 its number of states nz, 12 its state z[nz]; classical:
 *   13 state[10], 14 parameters[14]; LQG: 13 reference gain[6], 14 initial pose[6];
 *   MPC: 10-12 the car driver's vestibular model M_car1 [A, B diag(gains), c], its number
 *   of states, its state x_car; 13 the MPC's own context (uint64[11]: q[nf], qd[nf],
 *   u[nf] (written: q, qd), nf, free (int64[nf]), initial pose[6], dt (bits),
 *   n_substeps, int64 *k (the slave's mirror of MPCCueing._k, written), double *the lap
 *   distance input, double *the mirror of MPCCueing.lap_distance (written)); 14 its
 *   [f; w; 1] (written);
 *   15-22 the layer's q, qd, qdd, l, v, w, J, c; 23 b, 24 h_minus_a, 25 track parameters[4],
 *   26 evaluate parameters[6], 27 the singularity reference J (written), 28-30
 *   last_correction, last_leg_correction, last_deviation;
 *   31-33 the demand out (pose, velocity, acceleration);
 *   34 checks[7] = (unused here: singularity constraint on, reference sigma at arming,
 *   sigma_check_stop; then check_stop, max_specific_force, max_angular_velocity, g);
 *   35 the slave's int64 mirror of the Python scalars (layer.n_steps, chain.n_steps,
 *   layer.active, layer.fault, layer.consistent, layer._sing_hit,
 *   layer.n_inconsistent_steps, layer.n_active_steps, layer.n_singularity_steps,
 *   layer.n_backoffs), 36 its float64 one (layer.last_scale, layer.max_leg_correction,
 *   layer._sig_ref);
 *   37 max_correction[6], 38 max_deviation[6], 39 bounds parameters[8];
 *   40 the algorithm: 0 classical, 1 LQG, 2 MPC (between its solves);
 *   41-43 layer.limit_counts (int64[6]: acceleration, velocity, stroke), 44 the regular
 *   parameters[7]. */
static int direct_cueing(const uint64_t *ctx, double step_size)
{
    int64_t n;
    double t;
    if (!direct_clock(ctx, step_size, &n, &t)) return 1;
    const double *f = CTX_PTR(const double, 8), *om = CTX_PTR(const double, 9);
    const double *chk = CTX_PTR(const double, 34);
    /* check_car_motion: finite, and the magnitudes clearly inside the bounds (the numpy
     * dot may round differently: a sample within 1e-12 relative of a bound goes to Python) */
    double f2 = 0.0, w2 = 0.0;
    for (int i = 0; i < 3; i++) {
        if (!isfinite(f[i]) || !isfinite(om[i])) return 1;
        f2 += f[i] * f[i];
        w2 += om[i] * om[i];
    }
    if (!(sqrt(f2) <= chk[4] * (1.0 - 1e-12)) || !(sqrt(w2) <= chk[5] * (1.0 - 1e-12)))
        return 1;
    Py_ssize_t nz = (Py_ssize_t)ctx[11];
    if (nz > 256) return 1;
    double raw[6] = {f[0], f[1], f[2] - chk[6], om[0], om[1], om[2]};
    double zn[256], y[18], st_wash[10], pose[6], vel[6], acc[6];
    double mpc_q[6], mpc_qd[6], fw1_new[7]; /* the MPC's, written when decided */
    const double *M = CTX_PTR(const double, 10), *z = CTX_PTR(const double, 12);
    if (ctx[40] == 0) {
        /* classical washout: [z'; y] = M [z; u], then the tilt coordination and Euler
         * rates (ClassicalWashout._advance) */
        ss_step_core(M, nz, 6, 17, z, raw, zn, y);
        if (classical_advance_core(y, CTX_PTR(const double, 13), CTX_PTR(const double, 14),
                                   st_wash, pose, vel, acc) != 0)
            return 1;
    } else if (ctx[40] == 2) {
        /* the MPC between its solves (MPCCueing.step with no _mpc_update): the car driver's
         * vestibular state x <- M [x; f; w; 1] (ss_step), the held accelerations applied
         * (mpc_advance); a solve sample (k % n_substeps == 0) or a non-finite lap distance
         * (set_lap_distance raises) is left to Python */
        const uint64_t *m = CTX_PTR(const uint64_t, 13);
        const int64_t *k_mirror = (const int64_t *)(uintptr_t)m[8];
        int64_t nsub = (int64_t)m[7];
        Py_ssize_t nf = (Py_ssize_t)m[3];
        double lap = *(const double *)(uintptr_t)m[9];
        if (nsub < 1 || *k_mirror < 0 || *k_mirror % nsub == 0 || !isfinite(lap) || nf < 1 ||
            nf > 6)
            return 1;
        const int64_t *fr = (const int64_t *)(uintptr_t)m[4];
        for (Py_ssize_t i = 0; i < nf; i++)
            if (fr[i] < 0 || fr[i] > 5) return 1;
        double *fw1 = CTX_PTR(double, 14);
        double fwn[7] = {f[0], f[1], f[2], om[0], om[1], om[2], fw1[6]};
        ss_step_core(M, nz, 7, 0, z, fwn, zn, y);
        const double *q = (const double *)(uintptr_t)m[0], *qd = (const double *)(uintptr_t)m[1];
        const double *u = (const double *)(uintptr_t)m[2], *p0 = (const double *)(uintptr_t)m[5];
        double dt = bits_double(m[6]);
        for (int j = 0; j < 6; j++) { pose[j] = p0[j]; vel[j] = 0.0; acc[j] = 0.0; }
        for (Py_ssize_t i = 0; i < nf; i++) { /* mpc_advance, into locals */
            int64_t j = fr[i];
            pose[j] += q[i]; vel[j] = qd[i]; acc[j] = u[i];
            mpc_q[i] = q[i] + qd[i] * dt + 0.5 * u[i] * dt * dt;
            mpc_qd[i] = qd[i] + u[i] * dt;
        }
        memcpy(fw1_new, fwn, sizeof fwn);
    } else {
        /* LQG, unswitched and without a tilt limiter (LQGCueing._advance): u = gain raw,
         * [z'; y] = M [z; u], pose = initial_pose + y[0::3], rate y[1::3], acc y[2::3] */
        const double *gain = CTX_PTR(const double, 13), *p0 = CTX_PTR(const double, 14);
        double u[6];
        for (int i = 0; i < 6; i++) u[i] = gain[i] * raw[i];
        ss_step_core(M, nz, 6, 18, z, u, zn, y);
        for (int k = 0; k < 6; k++) {
            pose[k] = p0[k] + y[3 * k];
            vel[k] = y[3 * k + 1];
            acc[k] = y[3 * k + 2];
        }
    }
    for (int i = 0; i < 6; i++)
        if (!isfinite(pose[i]) || !isfinite(vel[i]) || !isfinite(acc[i])) return 1;
    /* the layer (SafetyLayer.step): pass-through, else _limit, in locals until decided */
    const double *tpar = CTX_PTR(const double, 25), *epar = CTX_PTR(const double, 26);
    const double *bpar = CTX_PTR(const double, 39), *rpar = CTX_PTR(const double, 44);
    const double *b = CTX_PTR(const double, 23), *hma = CTX_PTR(const double, 24);
    const double *lJ = CTX_PTR(const double, 21);
    double *mf = CTX_PTR(double, 36);
    double st[36], aref[6], sref_J[36], sref = mf[2];
    for (int k = 0; k < 6; k++) /* the tracked state: q, qd, l, v, w, c */
        memcpy(st + 6 * k, CTX_PTR(const double, (k < 2 ? 15 + k : (k < 5 ? 16 + k : 22))),
               6 * sizeof(double));
    memcpy(sref_J, CTX_PTR(const double, 27), sizeof sref_J);
    int track = safety_track_core(pose, vel, acc, st, st + 6, tpar, aref);
    if (track < 0) return 1;
    int sing_on = rpar[2] > 0.0, sing_hit = 0, active = 0, limited = 1;
    LimitOut o;
    o.backoffs = 0;
    o.within = 1;
    o.hits = 0;
    if (track == 1) { /* consistent: emitted unchanged if it passes its own checks */
        int ok = safety_evaluate_core(pose, vel, acc, st + 12, st + 24, b, hma, epar, o.legs,
                                      o.v, o.w, o.J, o.c) == 1;
        if (ok && sing_on)
            ok = regular_core(pose, o.legs, o.w, o.J, 0, chk[3] != 0.0, b, hma, rpar, sref_J,
                              &sref, &sing_hit);
        if (ok) {
            limited = 0;
            memcpy(o.q, pose, sizeof o.q);
            memcpy(o.qd, vel, sizeof o.qd);
            memcpy(o.qdd, acc, sizeof o.qdd);
            memset(o.corr, 0, sizeof o.corr);
            memset(o.lcorr, 0, sizeof o.lcorr);
            memset(o.dev, 0, sizeof o.dev);
            o.scale = 1.0;
        }
    }
    if (limited) { /* _limit: a fault or a guarantee breach is left to Python */
        if (safety_limit_core(aref, pose, acc, st, lJ, b, hma, bpar, epar, rpar, sref_J, sref,
                              CTX_PTR(const double, 37), CTX_PTR(const double, 38), &o) != 0)
            return 1;
        sing_hit = sing_hit || o.sing_hit;
        active = o.active || track == 1 || sing_hit;
        memcpy(sref_J, o.sref_J, sizeof sref_J);
        sref = o.sref;
    }
    /* decided: the washout's state, the layer's state, the demand, the counters */
    memcpy(CTX_PTR(double, 12), zn, sizeof(double) * (size_t)nz);
    if (ctx[40] == 0) memcpy(CTX_PTR(double, 13), st_wash, sizeof st_wash);
    if (ctx[40] == 2) { /* the MPC: q, qd, [f; w; 1], k += 1, the lap distance it was given */
        const uint64_t *m = CTX_PTR(const uint64_t, 13);
        size_t nf = (size_t)m[3];
        memcpy((double *)(uintptr_t)m[0], mpc_q, sizeof(double) * nf);
        memcpy((double *)(uintptr_t)m[1], mpc_qd, sizeof(double) * nf);
        memcpy(CTX_PTR(double, 14), fw1_new, sizeof fw1_new);
        *(int64_t *)(uintptr_t)m[8] += 1;
        *(double *)(uintptr_t)m[10] = *(const double *)(uintptr_t)m[9];
    }
    const double *dem[3] = {o.q, o.qd, o.qdd};
    for (int k = 0; k < 3; k++) {
        memcpy(CTX_PTR(double, 15 + k), dem[k], 6 * sizeof(double));
        memcpy(CTX_PTR(double, 31 + k), dem[k], 6 * sizeof(double));
    }
    memcpy(CTX_PTR(double, 18), o.legs, sizeof o.legs);
    memcpy(CTX_PTR(double, 19), o.v, sizeof o.v);
    memcpy(CTX_PTR(double, 20), o.w, sizeof o.w);
    memcpy(CTX_PTR(double, 21), o.J, sizeof o.J);
    memcpy(CTX_PTR(double, 22), o.c, sizeof o.c);
    memcpy(CTX_PTR(double, 27), sref_J, sizeof sref_J);
    memcpy(CTX_PTR(double, 28), o.corr, sizeof o.corr);
    memcpy(CTX_PTR(double, 29), o.lcorr, sizeof o.lcorr);
    memcpy(CTX_PTR(double, 30), o.dev, sizeof o.dev);
    if (limited) {
        memcpy(CTX_PTR(double, 37), o.mcorr, sizeof o.mcorr);
        memcpy(CTX_PTR(double, 38), o.mdev, sizeof o.mdev);
        if (!o.within)
            for (int k = 0; k < 3; k++) { /* limit_counts: acceleration, velocity, stroke */
                int64_t *counts = CTX_PTR(int64_t, 41 + k);
                for (int i = 0; i < 6; i++) counts[i] += (o.hits >> (6 * k + i)) & 1;
            }
    }
    int64_t *mi = CTX_PTR(int64_t, 35);
    mi[0] += 1; /* layer.n_steps */
    mi[1] += 1; /* chain.n_steps */
    mi[2] = active; /* layer.active */
    mi[3] = 0;  /* layer.fault */
    mi[4] = track == 1; /* layer.consistent */
    mi[5] = sing_hit;  /* layer._sing_hit */
    mi[6] += track != 1; /* layer.n_inconsistent_steps */
    mi[7] += active; /* layer.n_active_steps */
    mi[8] += sing_hit; /* layer.n_singularity_steps */
    mi[9] += o.backoffs; /* layer.n_backoffs */
    mf[0] = o.scale; /* layer.last_scale */
    if (limited && o.largest > mf[1]) mf[1] = o.largest; /* max(max_leg_correction, .) */
    mf[2] = sref; /* layer._sig_ref */
    direct_commit(ctx, n, t);
    return 0;
}

static const struct { const char *name; direct_step_fn fn; } DIRECT_STEPS[] = {
    {"platform", direct_platform},
    {"hexapod", direct_hexapod},
    {"vehicle", direct_vehicle},
    {"cueing", direct_cueing},
};

/* direct_step_address(name) -> int: the address of the direct step function `name`
 * (int direct_step(const uint64_t *ctx, double step_size)), for the FMU's shim. */
static PyObject *py_direct_step_address(PyObject *self, PyObject *arg)
{
    const char *name = PyUnicode_AsUTF8(arg);
    if (name == NULL) return NULL;
    for (size_t i = 0; i < sizeof DIRECT_STEPS / sizeof DIRECT_STEPS[0]; i++)
        if (strcmp(name, DIRECT_STEPS[i].name) == 0)
            return PyLong_FromUnsignedLongLong((unsigned long long)(uintptr_t)DIRECT_STEPS[i].fn);
    PyErr_Format(PyExc_ValueError, "direct_step_address: no direct step %R", arg);
    return NULL;
}

static PyMethodDef methods[] = {
    {"kinematics", (PyCFunction)(void (*)(void))py_kinematics, METH_FASTCALL, NULL},
    {"forward_kinematics", (PyCFunction)(void (*)(void))py_forward_kinematics, METH_FASTCALL, NULL},
    {"leg_demand", (PyCFunction)(void (*)(void))py_leg_demand, METH_FASTCALL, NULL},
    {"platform_step", (PyCFunction)(void (*)(void))py_platform_step, METH_FASTCALL, NULL},
    {"ss_step", (PyCFunction)(void (*)(void))py_ss_step, METH_FASTCALL, NULL},
    {"safety_evaluate", (PyCFunction)(void (*)(void))py_safety_evaluate, METH_FASTCALL, NULL},
    {"safety_track", (PyCFunction)(void (*)(void))py_safety_track, METH_FASTCALL, NULL},
    {"safety_bounds", (PyCFunction)(void (*)(void))py_safety_bounds, METH_FASTCALL, NULL},
    {"safety_report", (PyCFunction)(void (*)(void))py_safety_report, METH_FASTCALL, NULL},
    {"classical_advance", (PyCFunction)(void (*)(void))py_classical_advance, METH_FASTCALL, NULL},
    {"safety_candidate", (PyCFunction)(void (*)(void))py_safety_candidate, METH_FASTCALL, NULL},
    {"all_finite", (PyCFunction)(void (*)(void))py_all_finite, METH_FASTCALL, NULL},
    {"frobenius_distance", (PyCFunction)(void (*)(void))py_frobenius_distance, METH_FASTCALL, NULL},
    {"solve6", (PyCFunction)(void (*)(void))py_solve6, METH_FASTCALL, NULL},
    {"motion_sample", (PyCFunction)(void (*)(void))py_motion_sample, METH_FASTCALL, NULL},
    {"sigma_min", (PyCFunction)(void (*)(void))py_sigma_min, METH_FASTCALL, NULL},
    {"safety_regular", (PyCFunction)(void (*)(void))py_safety_regular, METH_FASTCALL, NULL},
    {"safety_limit", (PyCFunction)(void (*)(void))py_safety_limit, METH_FASTCALL, NULL},
    {"mpc_leg_rows", (PyCFunction)(void (*)(void))py_mpc_leg_rows, METH_FASTCALL, NULL},
    {"mpc_advance", (PyCFunction)(void (*)(void))py_mpc_advance, METH_FASTCALL, NULL},
    {"direct_step_address", py_direct_step_address, METH_O, NULL},
    {NULL, NULL, 0, NULL},
};

static struct PyModuleDef module = {
    PyModuleDef_HEAD_INIT, "_ckernels",
    "Compiled per-sample kernels (see cueing/kernels/reference.py for their numpy twins).",
    -1, methods, NULL, NULL, NULL, NULL,
};

PyMODINIT_FUNC PyInit__ckernels(void) { return PyModule_Create(&module); }
