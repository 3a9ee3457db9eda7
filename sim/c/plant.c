/* The simulator's plant in C (see plant.h): one call integrates a segment of fixed RK4 steps
 * at one held torque, with the environments' forces, and records what sim.simulator records.
 *
 * Every expression is sim/simulator.py's, runtime.fake_hardware.rk4_step's or
 * sim/environments.py's in the same order of operations (Python evaluates a + b + c as
 * (a + b) + c, a * b * c as (a * b) * c; sum() starts from 0), so that with the same generated
 * C functions the numbers are the Python plant's bit for bit (tests/test_sim_cplant.py).
 * The environments are in plant_env.c. C99; no allocation; no state outside the arguments. */
#include <math.h>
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
        if (deriv(M, t + 0.5 * h, qa, va, sa, a->tau, xh, a2, s2, Fx, px, vx))
            return PLANT_FD_FAILED;
        for (i = 0; i < n; i++) {
            qb[i] = q[i] + 0.5 * h * va[i];
            vb[i] = qd[i] + 0.5 * h * a2[i];
        }
        for (i = 0; i < ns; i++) sb[i] = s[i] + 0.5 * h * s2[i];
        if (deriv(M, t + 0.5 * h, qb, vb, sb, a->tau, xh, a3, s3, Fx, px, vx))
            return PLANT_FD_FAILED;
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
