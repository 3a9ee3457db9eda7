/* The simulator's plant in C (see plant.h): one call integrates a segment of fixed RK4 steps
 * at one held torque, with the environments' forces, and records what sim.simulator records.
 *
 * Every expression is sim/simulator.py's, runtime.fake_hardware.rk4_step's or
 * sim/environments.py's in the same order of operations (Python evaluates a + b + c as
 * (a + b) + c, a * b * c as (a * b) * c; sum() starts from 0), so that with the same generated
 * C functions the numbers are the Python plant's bit for bit (tests/test_sim_cplant.py).
 * math.hypot and math.dist are CPython's correctly rounded vector_norm, not libm's hypot:
 * plant_hypot below is that algorithm. C99; no allocation; no state outside the arguments. */
#include <math.h>
#include <float.h>
#include PLANT_HEADER
#include "plant.h"

#define PLANT_CAT2(a, b) a##_##b
#define PLANT_CAT(a, b) PLANT_CAT2(a, b)
#define FN(name) PLANT_CAT(PLANT_ARM, name)

const char *plant_source_sha256(void) { return PLANT_SOURCE_SHA256; }
int plant_max_n(void) { return PLANT_N; }

/* sizes of the structures, for the Python side's check of its ctypes mirror */
int plant_sizes(int *out)
{
    out[0] = (int)sizeof(plant_model);
    out[1] = (int)sizeof(plant_segment_args);
    return 2;
}

/* ------------------------------------------------------------ CPython's vector_norm */
typedef struct { double hi, lo; } plant_dl;

static plant_dl dl_fast_sum(double a, double b)
{
    plant_dl r;
    r.hi = a + b, r.lo = (a - r.hi) + b;
    return r;
}

/* the exact product x * y = hi + lo (Veltkamp-Dekker: no fma needed, exact for |x|, |y| < 1) */
static plant_dl dl_mul(double x, double y)
{
    const double c = 134217729.0;       /* 2^27 + 1 */
    double xc = c * x, yc = c * y;
    double xh = xc - (xc - x), xl = x - xh;
    double yh = yc - (yc - y), yl = y - yh;
    plant_dl r;
    r.hi = x * y;
    r.lo = (((xh * yh - r.hi) + xh * yl) + xl * yh) + xl * yl;
    return r;
}

static double vector_norm(int n, double *vec, double max, int found_nan)
{
    double x, h, scale, csum = 1.0, frac1 = 0.0, frac2 = 0.0;
    plant_dl pr, sm;
    int max_e, i;
    if (isinf(max)) return max;
    if (found_nan) return NAN;
    if (max == 0.0 || n <= 1) return max;
    frexp(max, &max_e);
    if (max_e < -1023) {
        for (i = 0; i < n; i++) vec[i] /= DBL_MIN;
        return DBL_MIN * vector_norm(n, vec, max / DBL_MIN, found_nan);
    }
    scale = ldexp(1.0, -max_e);
    for (i = 0; i < n; i++) {
        x = vec[i] * scale;
        pr = dl_mul(x, x);
        sm = dl_fast_sum(csum, pr.hi);
        csum = sm.hi;
        frac1 += pr.lo;
        frac2 += sm.lo;
    }
    h = sqrt(csum - 1.0 + (frac1 + frac2));
    pr = dl_mul(-h, h);
    sm = dl_fast_sum(csum, pr.hi);
    csum = sm.hi;
    frac1 += pr.lo;
    frac2 += sm.lo;
    x = csum - 1.0 + (frac1 + frac2);
    h += x / (2.0 * h);
    return h / scale;
}

/* math.hypot(*v) (n <= 3) */
double plant_hypot(int n, const double *v)
{
    double c[3], max = 0.0;
    int i, found_nan = 0;
    for (i = 0; i < n && i < 3; i++) {
        c[i] = fabs(v[i]);
        found_nan |= isnan(c[i]);
        if (c[i] > max) max = c[i];
    }
    return vector_norm(n < 3 ? n : 3, c, max, found_nan);
}

static double py_dist3(const double *p, const double *c)
{
    double d[3];
    d[0] = p[0] - c[0], d[1] = p[1] - c[1], d[2] = p[2] - c[2];
    return plant_hypot(3, d);
}

/* ------------------------------------------------------------ environments */
static double contact_force(double k, double b, double d, double dd, int hc, double e)
{
    double f;
    if (d <= 0.0) return 0.0;
    if (hc) {
        double dn = pow(d, e);
        f = k * dn + b * dn * dd;
    } else {
        f = k * d + b * dd;
    }
    return f > 0.0 ? f : 0.0;
}

static double contact_energy(double k, double d, int hc, double e)
{
    if (d <= 0.0) return 0.0;
    if (hc) return k * pow(d, e + 1.0) / (e + 1.0);
    return 0.5 * k * d * d;
}

static double window(double t, double t_on, double t_off, double ramp)
{
    double m = 1.0, a, b;
    if (t < t_on || t >= t_off) return 0.0;
    if (ramp <= 0.0) return 1.0;
    a = (t - t_on) / ramp;
    b = (t_off - t) / ramp;
    if (a < m) m = a;
    if (b < m) m = b;
    return m;
}

static void pendulum_bob(const double *P, const double *s, double *pos, double *tg)
{
    const double th = s[0], S = sin(th), C = cos(th), L = P[6];
    int i;
    for (i = 0; i < 3; i++) {
        pos[i] = P[i] + L * S * P[3 + i];
        tg[i] = C * P[3 + i];
    }
    pos[2] -= L * C;
    tg[2] += S;
}

/* one environment: F (3) and its state derivative sd */
static void env_force(int kind, const double *P, double t, const double *p, const double *v,
                      const double *s, const double *x, double *F, double *sd)
{
    double d, dd, f, acc;
    int i;
    F[0] = F[1] = F[2] = 0.0;
    switch (kind) {
    case PLANT_PLANE:       /* n[3], point[3], k, b, hc, exp */
        acc = 0.0;
        for (i = 0; i < 3; i++) acc += (p[i] - P[3 + i]) * P[i];
        d = -acc;
        if (d <= 0.0) return;
        acc = 0.0;
        for (i = 0; i < 3; i++) acc += v[i] * P[i];
        dd = -acc;
        f = contact_force(P[6], P[7], d, dd, P[8] != 0.0, P[9]);
        F[0] = f * P[0];
        F[1] = f * P[1];
        F[2] = f * P[2];
        return;
    case PLANT_CYLINDER: {  /* R, k, b, tip, hc, exp */
        double r, er0, er1;
        r = plant_hypot(2, p);
        d = r + P[3] - P[0];
        if (d <= 0.0 || r == 0.0) return;
        er0 = p[0] / r, er1 = p[1] / r;
        dd = v[0] * er0 + v[1] * er1;
        f = contact_force(P[1], P[2], d, dd, P[4] != 0.0, P[5]);
        F[0] = -f * er0;
        F[1] = -f * er1;
        F[2] = 0.0;
        return;
    }
    case PLANT_BALL: {      /* c[3], rho, k, b, tip, hc, exp */
        double dx[3], dist, nn[3];
        for (i = 0; i < 3; i++) dx[i] = p[i] - P[i];
        dist = sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]);
        d = P[3] + P[6] - dist;
        if (d <= 0.0 || dist == 0.0) return;
        for (i = 0; i < 3; i++) nn[i] = dx[i] / dist;
        dd = -(v[0] * nn[0] + v[1] * nn[1] + v[2] * nn[2]);
        f = contact_force(P[4], P[5], d, dd, P[7] != 0.0, P[8]);
        F[0] = f * nn[0];
        F[1] = f * nn[1];
        F[2] = f * nn[2];
        return;
    }
    case PLANT_PENDULUM: {  /* pivot[3], u[3], L, m, Ip, cp, rho, k, b, hc, exp, g */
        double pos[3], tg[3], vb[3], dx[3], dist, nn[3] = {0.0, 0.0, 0.0}, tq, alpha;
        const double th = s[0], om = s[1];
        pendulum_bob(P, s, pos, tg);
        for (i = 0; i < 3; i++) vb[i] = P[6] * om * tg[i];
        for (i = 0; i < 3; i++) dx[i] = p[i] - pos[i];
        dist = sqrt(dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]);
        d = P[10] - dist;
        f = 0.0;
        if (d > 0.0 && dist > 0.0) {
            for (i = 0; i < 3; i++) nn[i] = dx[i] / dist;
            acc = 0.0;
            for (i = 0; i < 3; i++) acc += (v[i] - vb[i]) * nn[i];
            dd = -acc;
            f = contact_force(P[11], P[12], d, dd, P[13] != 0.0, P[14]);
        }
        F[0] = f * nn[0];
        F[1] = f * nn[1];
        F[2] = f * nn[2];
        acc = 0.0;
        for (i = 0; i < 3; i++) acc += F[i] * tg[i];
        tq = -P[6] * acc;
        alpha = (tq - P[7] * P[15] * P[6] * sin(th) - P[9] * om) / P[8];
        sd[0] = om;
        sd[1] = alpha;
        return;
    }
    case PLANT_STRIKER: {   /* u[3], mass, k, b */
        double pu = 0.0, vu = 0.0;
        for (i = 0; i < 3; i++) pu += P[i] * p[i];
        for (i = 0; i < 3; i++) vu += P[i] * v[i];
        f = contact_force(P[4], P[5], s[0] - pu, s[1] - vu, 0, 1.0);
        F[0] = f * P[0];
        F[1] = f * P[1];
        F[2] = f * P[2];
        sd[0] = s[1];
        sd[1] = -f / P[3];
        return;
    }
    case PLANT_PUSH: {      /* F[3], t_on, t_off, ramp */
        const double a = window(t, P[3], P[4], P[5]);
        F[0] = a * P[0];
        F[1] = a * P[1];
        F[2] = a * P[2];
        return;
    }
    case PLANT_HAND: {      /* k, b, full vector (bilateral or no direction), u[3]; x: h[3], hv[3] */
        const double k = P[0], b = P[1], *u = P + 3, *hp = x, *hv = x + 3;
        double gap, fn;
        if (P[2] != 0.0) {
            for (i = 0; i < 3; i++) F[i] = k * (hp[i] - p[i]) + b * (hv[i] - v[i]);
            return;
        }
        gap = (hp[0] - p[0]) * u[0] + (hp[1] - p[1]) * u[1] + (hp[2] - p[2]) * u[2];
        if (gap <= 0.0) return;
        fn = k * gap + b * ((hv[0] - v[0]) * u[0] + (hv[1] - v[1]) * u[1] + (hv[2] - v[2]) * u[2]);
        if (fn <= 0.0) return;
        F[0] = fn * u[0];
        F[1] = fn * u[1];
        F[2] = fn * u[2];
        return;
    }
    case PLANT_SIGNAL:      /* u[3]; x: f(t) */
        F[0] = x[0] * P[0];
        F[1] = x[0] * P[1];
        F[2] = x[0] * P[2];
        return;
    default:                /* PLANT_FREE */
        return;
    }
}

static double env_energy(int kind, const double *P, const double *p, const double *s)
{
    double d, acc;
    int i;
    switch (kind) {
    case PLANT_PLANE:
        acc = 0.0;
        for (i = 0; i < 3; i++) acc += (p[i] - P[3 + i]) * P[i];
        return contact_energy(P[6], -acc, P[8] != 0.0, P[9]);
    case PLANT_CYLINDER:
        d = plant_hypot(2, p) + P[3] - P[0];
        return contact_energy(P[1], d, P[4] != 0.0, P[5]);
    case PLANT_BALL:
        d = P[3] + P[6] - py_dist3(p, P);
        return contact_energy(P[4], d, P[7] != 0.0, P[8]);
    case PLANT_PENDULUM: {
        double pos[3], tg[3], E;
        const double th = s[0], om = s[1];
        E = 0.5 * P[8] * om * om + P[7] * P[15] * P[6] * (1.0 - cos(th));
        pendulum_bob(P, s, pos, tg);
        d = P[10] - py_dist3(p, pos);
        if (d > 0.0)
            E += (P[13] != 0.0) ? (P[11] * pow(d, P[14] + 1.0) / (P[14] + 1.0)) : 0.5 * P[11] * d * d;
        return E;
    }
    case PLANT_STRIKER: {
        double pu = 0.0;
        for (i = 0; i < 3; i++) pu += P[i] * p[i];
        d = s[0] - pu;
        return 0.5 * P[3] * pow(s[1], 2.0) + (d > 0.0 ? 0.5 * P[4] * d * d : 0.0);
    }
    default:
        return 0.0;
    }
}

int plant_force(const plant_model *M, double t, const double *p, const double *v,
                const double *s, const double *x, double *F, double *sd)
{
    int e;
    if (M->nenv == 0) {
        F[0] = F[1] = F[2] = 0.0;
        return 0;
    }
    if (!M->combined) {
        env_force(M->kind[0], M->par[0], t, p, v, s, x + M->xoff[0], F, sd);
        return 0;
    }
    F[0] = F[1] = F[2] = 0.0;
    for (e = 0; e < M->nenv; e++) {
        double f[3];
        env_force(M->kind[e], M->par[e], t, p, v, s + M->soff[e], x + M->xoff[e], f,
                  sd + M->soff[e]);
        F[0] += f[0];
        F[1] += f[1];
        F[2] += f[2];
    }
    return 0;
}

double plant_energy_env(const plant_model *M, const double *p, const double *s)
{
    double E = 0.0;
    int e;
    if (M->nenv == 0) return 0.0;
    if (!M->combined) return env_energy(M->kind[0], M->par[0], p, s);
    for (e = 0; e < M->nenv; e++) E += env_energy(M->kind[e], M->par[e], p, s + M->soff[e]);
    return E;
}

/* ------------------------------------------------------------ the arm */
/* Simulator._deriv: qdd, sd, F, p, v at (t, q, qd, s) under the joint torque tau */
static int deriv(const plant_model *M, double t, const double *q, const double *qd,
                 const double *s, const double *tau, const double *x, double *qdd, double *sd,
                 double *F, double *p, double *v)
{
    double J[3 * PLANT_N], tq[PLANT_N];
    int r, i;
    const int n = PLANT_N;
    FN(fk_cartesian)(q, p);
    FN(jacobian_cartesian)(q, J);
    for (r = 0; r < 3; r++) {
        double acc = 0.0;
        for (i = 0; i < n; i++) acc += J[r * n + i] * qd[i];
        v[r] = acc;
    }
    plant_force(M, t, p, v, s, x, F, sd);
    for (i = 0; i < n; i++) {
        if (M->coulomb == 1) {
            const double sg = (double)((qd[i] > 0.0) - (qd[i] < 0.0));
            tq[i] = tau[i] + M->Cr[i] * (sg - tanh(qd[i] / M->cv));
        } else {
            tq[i] = tau[i];
        }
    }
    return FN(forward_dynamics_cartesian)(q, qd, tq, F, qdd) != 0;
}

/* Simulator.energy: T + V of the arm plus the environment's stored energy at p = fk(q) */
static double energy(const plant_model *M, const double *q, const double *qd, const double *s,
                     const double *p)
{
    double TV[2], E;
    FN(energy)(q, qd, TV);
    E = TV[0] + TV[1];
    if (M->has_energy) E += plant_energy_env(M, p, s);
    return E;
}

static int write_row(const plant_model *M, plant_segment_args *a, double t, const double *q,
                     const double *qd, const double *s, const double *qdd, const double *p,
                     const double *v, const double *F)
{
    const int n = PLANT_N, ns = M->ns;
    double *row;
    int i;
    if (a->rec_row >= a->rec_cap) return PLANT_RECORD_FULL;
    row = a->rec + a->rec_row * (long long)(2 + 4 * n + 9 + ns);
    *row++ = t;
    for (i = 0; i < n; i++) *row++ = q[i];
    for (i = 0; i < n; i++) *row++ = qd[i];
    for (i = 0; i < n; i++) *row++ = qdd[i];
    for (i = 0; i < 3; i++) *row++ = p[i];
    for (i = 0; i < 3; i++) *row++ = v[i];
    for (i = 0; i < 3; i++) *row++ = F[i];
    for (i = 0; i < ns; i++) *row++ = s[i];
    *row++ = energy(M, q, qd, s, p);
    for (i = 0; i < n; i++) *row++ = a->tau[i];
    a->rec_row++;
    return PLANT_OK;
}

/* floor(q / delta + offset) as runtime.fake_hardware.EncoderModel._level; 0 when it is not a
 * finite number in range (the step is then flagged: Python's advance() decides) */
static int level_of(const plant_model *M, int i, double qi, long long *out)
{
    const double l = floor(qi / M->enc_delta[i] + M->enc_off[i]);
    if (!(l > -4.0e18 && l < 4.0e18)) return 0;
    *out = (long long)l;
    return 1;
}

int plant_record(const plant_model *M, plant_segment_args *a)
{
    double qdd[PLANT_N], sd[PLANT_MAX_S], F[3], p[3], v[3];
    if (deriv(M, a->t, a->q, a->qd, a->s, a->tau, a->x, qdd, sd, F, p, v)) return PLANT_FD_FAILED;
    return write_row(M, a, a->t, a->q, a->qd, a->s, qdd, p, v, F);
}

/* m RK4 steps (runtime.fake_hardware.rk4_step) at the held torque a->tau, recording every
 * record_every-th fine step before it is taken (Simulator.run's record()) */
int plant_segment(const plant_model *M, plant_segment_args *a)
{
    const int n = PLANT_N, ns = M->ns, nx = M->nx;
    const double h = M->h;
    double *q = a->q, *qd = a->qd, *s = a->s;
    double a1[PLANT_N], a2[PLANT_N], a3[PLANT_N], a4[PLANT_N];
    double s1[PLANT_MAX_S], s2[PLANT_MAX_S], s3[PLANT_MAX_S], s4[PLANT_MAX_S];
    double qa[PLANT_N], va[PLANT_N], qb[PLANT_N], vb[PLANT_N], qc[PLANT_N], vc[PLANT_N];
    double sa[PLANT_MAX_S], sb[PLANT_MAX_S], sc[PLANT_MAX_S];
    double F[3], p[3], v[3], Fx[3], px[3], vx[3];
    long long lev[PLANT_N];
    int j, i, ok[PLANT_N];
    double t = a->t;
    for (i = 0; i < n; i++) {
        lev[i] = M->enc_level[i];
        ok[i] = 1;
    }
    a->nflag = 0;
    a->tq[0] = t;
    for (i = 0; i < n; i++) a->tq[1 + i] = q[i];
    for (j = 0; j < a->m; j++) {
        const double *x0 = a->x + (long long)(2 * j) * nx;
        const double *xh = x0 + nx, *x1 = x0 + 2 * nx;
        double h6;
        int changed = 0;
        if (deriv(M, t, q, qd, s, a->tau, x0, a1, s1, F, p, v)) return PLANT_FD_FAILED;
        if (a->k_fine % a->record_every == 0) {
            int rc = write_row(M, a, t, q, qd, s, a1, p, v, F);
            if (rc) return rc;
        }
        for (i = 0; i < n; i++) {
            qa[i] = q[i] + 0.5 * h * qd[i];
            va[i] = qd[i] + 0.5 * h * a1[i];
        }
        for (i = 0; i < ns; i++) sa[i] = s[i] + 0.5 * h * s1[i];
        if (deriv(M, t + 0.5 * h, qa, va, sa, a->tau, xh, a2, s2, Fx, px, vx)) return PLANT_FD_FAILED;
        for (i = 0; i < n; i++) {
            qb[i] = q[i] + 0.5 * h * va[i];
            vb[i] = qd[i] + 0.5 * h * a2[i];
        }
        for (i = 0; i < ns; i++) sb[i] = s[i] + 0.5 * h * s2[i];
        if (deriv(M, t + 0.5 * h, qb, vb, sb, a->tau, xh, a3, s3, Fx, px, vx)) return PLANT_FD_FAILED;
        for (i = 0; i < n; i++) {
            qc[i] = q[i] + h * vb[i];
            vc[i] = qd[i] + h * a3[i];
        }
        for (i = 0; i < ns; i++) sc[i] = s[i] + h * s3[i];
        if (deriv(M, t + h, qc, vc, sc, a->tau, x1, a4, s4, Fx, px, vx)) return PLANT_FD_FAILED;
        h6 = h / 6.0;
        for (i = 0; i < n; i++) {
            const double qn = q[i] + h6 * (qd[i] + 2.0 * va[i] + 2.0 * vb[i] + vc[i]);
            const double vn = qd[i] + h6 * (a1[i] + 2.0 * a2[i] + 2.0 * a3[i] + a4[i]);
            q[i] = qn;
            qd[i] = vn;
        }
        for (i = 0; i < ns; i++) s[i] = s[i] + h6 * (s1[i] + 2.0 * s2[i] + 2.0 * s3[i] + s4[i]);
        t = t + h;
        a->k_fine++;
        a->tq[(long long)(j + 1) * (n + 1)] = t;
        for (i = 0; i < n; i++) {
            long long l;
            a->tq[(long long)(j + 1) * (n + 1) + 1 + i] = q[i];
            if (!ok[i] || !level_of(M, i, q[i] + 0.0, &l)) {
                ok[i] = 0;
                changed = 1;
            } else if (l != lev[i]) {
                lev[i] = l;
                changed = 1;
            }
        }
        if (!M->enc_skip) changed = 1;
        a->flags[j] = changed;
        a->nflag += changed;
    }
    a->t = t;
    return PLANT_OK;
}
