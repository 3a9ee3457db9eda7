/* The environments of the simulator's C plant (see plant.h): sim/environments.py's forces and
 * energies, formula for formula and in the same order of operations (Python evaluates
 * a + b + c as (a + b) + c, a * b * c as (a * b) * c; sum() starts from 0), and CPython's
 * math.hypot / math.dist (its correctly rounded vector_norm, not libm's hypot), so that the
 * numbers are the Python environments' bit for bit (tests/test_sim_cplant.py). C99; pure. */
#include <math.h>
#include <float.h>
#include "plant.h"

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

/* sim.environments.RaisedCosinePath: Q = start[3], u[3], t_on, Tp, amp, gap -> (h, hv) */
static void raised_cosine(const double *Q, double t, double *out)
{
    const double x = t - Q[6], Tp = Q[7], amp = Q[8], gap = Q[9];
    double s = -gap, sd = 0.0;
    int i;
    if (0.0 < x && x < Tp) {
        const double w = 2.0 * 3.141592653589793 / Tp;
        s = -gap + amp * 0.5 * (1.0 - cos(w * x));
        sd = amp * 0.5 * w * sin(w * x);
    }
    for (i = 0; i < 3; i++) {
        out[i] = Q[i] + s * Q[3 + i];
        out[3 + i] = sd * Q[3 + i];
    }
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
    case PLANT_HAND: {      /* k, b, full vector, u[3], path: 1 + RaisedCosinePath (10) or 0 and
                             * x: h[3], hv[3] sampled in Python */
        const double k = P[0], b = P[1], *u = P + 3, *hp = x, *hv = x + 3;
        double gap, fn, path[6];
        if (P[6] != 0.0) {
            raised_cosine(P + 7, t, path);
            hp = path, hv = path + 3;
        }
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
            E += (P[13] != 0.0) ? (P[11] * pow(d, P[14] + 1.0) / (P[14] + 1.0))
                                : 0.5 * P[11] * d * d;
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
