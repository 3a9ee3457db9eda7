/* step_core.c -- the hand-written C control step core (C99).
 *
 * Encoder estimation (paper Appendix, eqs. ), two Butterworth low-passes, eq. 8
 * through the generated model, the sensorless force estimate, the contact detector,
 * eq. 29 and the unified strategy (RLS), gain blending, saturation, the torque-rate limit
 * and the fault latch: everything of the control step that does not depend on the arm.
 *
 * The Python runtime (runtime/controller.py, estimation.py, unified.py) is the normative
 * implementation; this file follows it operation for operation, and the parity tests
 * (tests/test_runtime_cstep.py, test_c_float.py, test_runtime_fuzz.py, ...) hold it to the
 * Python step to rounding, fault code for fault code.
 *
 * How it is built: the generator copies this file verbatim into every generated
 * <arm>_step.c (between "BEGIN step_core.c" and "END step_core.c"). Before it, the
 * generated file defines the parameters of runtime/c/step_core.h and these:
 *   STEP_FLOAT          1 for a float build (no tanf, float literals, float libm)
 *   STEP_LIT(x)         the literal x in STEP_REAL (x##f for float)
 *   STEP_MAIN           the name of the step function (<arm>_step)
 *   STEP_CODE(x)        the arm's macro <ARM>_##x: fault codes, configuration codes, ...
 *   STEP_PSD_TOL        tolerance of the semidefinite gain check
 *   STEP_GLUE           the storage class of the glue functions (static)
 * and the glue functions, the only place the arm's model is reached (static, so the
 * compiler inlines them: no function pointers, the same code as a hand-expanded step):
 *   model_force_estimate(space, q, qd, qdd, tau, Fe, status)
 *   model_impedance_torque(space, q, qd, qdd, X0, Xd0, Xdd0, M, B, K, tau)
 *   model_motion(space, q, qd, X, J, jdqd)     (fk, Jacobian, Jdot*qd; eq. 29 / unified)
 *   model_inertia(q, I)                         (the unified strategy)
 *   check_config(cfg)                           (the configuration rule table's rows)
 * After it, the generated file defines check_config, the defaults and the messages.
 *
 * Options (#if only): STEP_NO_UNIFIED, STEP_NO_ERROR_ZEROING (from <ARM>_STEP_NO_...);
 * a task space left out (<ARM>_STEP_NO_<SPACE>) is the glue's business.
 *
 * Compiled on its own (no STEP_N defined), it includes step_core_example.h, an example
 * instance: 3 joints, external model and rule functions, the real fault and configuration
 * codes, double or, with -DSTEP_FLOAT=1, float. tests/test_step_core.py compiles it so with
 * -std=c99 -Wall -Wextra -pedantic -Werror in every option combination.
 */
#ifndef STEP_N
#include "step_core_example.h"   /* compiled on its own: the example instance (not copied) */
#endif

#include <math.h>

typedef STEP_NAME(state) step_state;
typedef STEP_NAME(config) step_config;
typedef STEP_NAME(unified) step_unified;
typedef STEP_NAME(status) step_status;

#if STEP_FLOAT
#define S_SQRT sqrtf
#define S_FABS fabsf
#define S_EXP expf
#define S_CEIL ceilf
#define S_TAN tan_open         /* below: no tanf */
#else
#define S_SQRT sqrt
#define S_FABS fabs
#define S_EXP exp
#define S_CEIL ceil
#define S_TAN tan
#endif
#define PI_ STEP_LIT(3.141592653589793)
#define V_FLUSH_ STEP_LIT(1e-12)
#define LIM_ STEP_CODE(STEP_INPUT_LIMIT)
#if STEP_N > 64
#define BIT_(i) ((i) < 64 ? 1ULL << (i) : 0ULL)     /* status bits: the first 64 joints */
#else
#define BIT_(i) (1ULL << (i))
#endif

/* the configuration rules (runtime/config_rules.py CONFIG_RULES, written by the generator) */
STEP_GLUE int check_config(const step_config *cfg);

/* 2nd-order Butterworth low-pass, as runtime.estimation.butter2_lowpass (the cut-off rules
 * 0 < fc < fs / 2 hold when this is called). */
#if STEP_FLOAT
/* tan x for 0 < x < pi/2 in float without libm's tanf (whose argument reduction would add
 * 3-4 KB to a microcontroller image): Taylor sin and cos on [0, pi/4] (truncation below
 * 2e-8), tan x = cos y / sin y with y = pi/2 - x above pi/4. Only used by _step_init. */
static STEP_REAL tan_open(float x)
{
    const int upper = x > 0.785398163f;
    const float y = upper ? 1.57079633f - x : x;
    const float z = y * y;
    const float sn = y * (1.0f - z / 6.0f * (1.0f - z / 20.0f * (1.0f - z / 42.0f * (1.0f - z / 72.0f))));
    const float cs = 1.0f - z / 2.0f * (1.0f - z / 12.0f * (1.0f - z / 30.0f * (1.0f - z / 56.0f
        * (1.0f - z / 90.0f))));
    return upper ? cs / sn : sn / cs;
}

/* ceil(x) for 0 <= x <= 2^53 as a long long without the soft-double conversion routines
 * libgcc uses for float -> 64-bit integer: two exact 32-bit conversions. */
static long long ceil_count(float x)
{
    float hi;
    x = ceilf(x);
    if (x < 2147483648.0f) {
        return (long long)(long)x;
    }
    hi = floorf(x / 4294967296.0f);
    return (long long)(((unsigned long long)(unsigned long)hi << 32)
                       + (unsigned long long)(unsigned long)(x - hi * 4294967296.0f));
}
#else
/* ceil(x) for 0 <= x <= 2^53 as a long long */
static long long ceil_count(STEP_REAL x)
{
    return (long long)S_CEIL(x);
}
#endif

static void butter2(STEP_REAL fc, STEP_REAL fs, STEP_REAL c[5])
{
    STEP_REAL k, r2, n, b0;
    k = S_TAN(PI_ * fc / fs);
    r2 = S_SQRT(STEP_LIT(2.0));
    n = STEP_LIT(1.0) + r2 * k + k * k;
    b0 = k * k / n;
    c[0] = b0;
    c[1] = STEP_LIT(2.0) * b0;
    c[2] = b0;
    c[3] = STEP_LIT(2.0) * (k * k - STEP_LIT(1.0)) / n;
    c[4] = (STEP_LIT(1.0) - r2 * k + k * k) / n;
}

/* Whether the symmetric part of the row-major 3x3 A is positive definite (strict) or
 * semidefinite: runtime.config.definite, operation for operation. Every entry must be
 * finite; the symmetric part is scaled by its largest |entry|; definite: the leading
 * principal minors are > 0; semidefinite: all seven principal minors are >= -STEP_PSD_TOL. */
static int definite(const STEP_REAL A[9], int strict)
{
    STEP_REAL s[9], scale = STEP_LIT(0.0), a, b, c, d, e, f, m_ad, det, tol;
    int r, k;
    for (k = 0; k < 9; ++k) {
        if (!(A[k] - A[k] == STEP_LIT(0.0))) {
            return 0;
        }
    }
    for (r = 0; r < 3; ++r) {
        for (k = 0; k < 3; ++k) {
            s[3 * r + k] = STEP_LIT(0.5) * A[3 * r + k] + STEP_LIT(0.5) * A[3 * k + r];
        }
    }
    for (k = 0; k < 9; ++k) {
        STEP_REAL ax = S_FABS(s[k]);
        if (ax > scale) {
            scale = ax;
        }
    }
    if (scale == STEP_LIT(0.0)) {
        return !strict;
    }
    a = s[0] / scale;
    b = s[1] / scale;
    c = s[2] / scale;
    d = s[4] / scale;
    e = s[5] / scale;
    f = s[8] / scale;
    m_ad = a * d - b * b;
    det = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c);
    if (strict) {
        return a > STEP_LIT(0.0) && m_ad > STEP_LIT(0.0) && det > STEP_LIT(0.0);
    }
    tol = -STEP_PSD_TOL;
    return a >= tol && d >= tol && f >= tol && m_ad >= tol && a * f - c * c >= tol
        && d * f - e * e >= tol && det >= tol;
}

/* The gain rules of runtime/config_rules.py GAIN_RULES, in its order: M and K positive definite,
 * B positive semidefinite (derive.backends.cstep refuses a table that says otherwise). */
static int check_gains(const STEP_REAL M[9], const STEP_REAL B[9], const STEP_REAL K[9])
{
    if (!definite(M, 1)) {
        return STEP_CODE(CONFIG_M);
    }
    if (!definite(K, 1)) {
        return STEP_CODE(CONFIG_K);
    }
    if (!definite(B, 0)) {
        return STEP_CODE(CONFIG_B);
    }
    return STEP_CODE(CONFIG_OK);
}

#if !defined(STEP_NO_UNIFIED)
static void u_reset(step_state *s);
static void u_gains(step_state *s);
#endif


void STEP_NAME(reset)(step_state *s)
{
    int i;
    s->fault = STEP_CODE(FAULT_NONE);
    s->fault_joint = -1;
    s->started = 0;
    s->applied = 0;
    s->now_prev = 0;
    for (i = 0; i < STEP_N; ++i) {
        s->q[i] = s->qd[i] = s->qdd[i] = s->v_raw[i] = s->v_prev[i] = STEP_LIT(0.0);
        s->zv1[i] = s->zv2[i] = s->za1[i] = s->za2[i] = STEP_LIT(0.0);
        s->ref_valid[i] = 0;
        s->dir[i] = 0;
        s->interval[i] = STEP_LIT(0.0);
        s->tau[i] = STEP_LIT(0.0);
        s->zt1[i] = s->zt2[i] = STEP_LIT(0.0);
    }
    s->tau_primed = 0;
    for (i = 0; i < 3; ++i) {
        s->contact[i] = s->above[i] = s->below[i] = 0;
    }
    s->started_bits = s->released_bits = 0;
#if !defined(STEP_NO_UNIFIED)
    if (s->unified) {
        /* the free-space target, at once (no blending) */
        u_reset(s);
        u_gains(s);
        for (i = 0; i < 9; ++i) {
            s->M[i] = s->M_to[i] = s->u_M9[i];
            s->B[i] = s->B_to[i] = s->u_B9[i];
            s->K[i] = s->K_to[i] = s->u_K9[i];
        }
        s->blending = s->blend_pending = 0;
    }
#endif
}

static void latch(step_state *s, int code, int joint)
{
    int i;
    s->fault = code;
    s->fault_joint = joint;
    s->applied = 0;
    s->tau_primed = 0;
    s->saturated = 0;
    s->rate_limited = 0;
    for (i = 0; i < STEP_N; ++i) {
        s->tau[i] = STEP_LIT(0.0);
        s->tau_cmd[i] = STEP_LIT(0.0);
    }
    for (i = 0; i < 3; ++i) {
        s->Fe[i] = STEP_LIT(0.0);
    }
}

void STEP_NAME(trip)(step_state *s, int code)
{
    latch(s, code > 0 ? code : STEP_CODE(FAULT_EXTERNAL), -1);
}

/* The derived constants of a checked configuration (init and, in the pose space,
 * pose_init: runtime/c/step_pose.c); the caller sets the gains and resets. */
static void init_state(step_state *s, const step_config *cfg)
{
    int i;
    STEP_REAL T;
    T = cfg->period;
    butter2(cfg->velocity_cutoff, STEP_LIT(1.0) / T, s->bv);
    butter2(cfg->accel_cutoff, STEP_LIT(1.0) / T, s->ba);
    s->T = T;
    s->inv_T = STEP_LIT(1.0) / T;
    s->decay = S_EXP(-T / cfg->decay_tau);
    s->dmax = cfg->torque_rate_limit * T;     /* inf: no rate limit */
    s->blend_time = cfg->blend_time;
    s->method = cfg->method;
    s->space = cfg->space;
    s->accel_feedback = cfg->accel_feedback != 0;
    s->force_alignment = cfg->force_alignment != 0;
    s->mode = cfg->mode;
    s->velocity_cutoff = cfg->velocity_cutoff;
    s->unified = 0;
    s->contact_on = cfg->contact_on;
    s->contact_off = cfg->contact_off;
    /* times in samples, rounded up, at least 1 (runtime.unified.ContactDetector) */
    /* the stale-sensor watchdog: a step's tick advance in [tick_min, tick_max] */
    s->tick_min = cfg->clock_min_advance * T * cfg->f_clock;
    s->tick_max = cfg->clock_max_advance * T * cfg->f_clock;
    s->onset_steps = (int)S_CEIL(cfg->onset_time / T - STEP_LIT(1e-9));
    s->release_steps = (int)S_CEIL(cfg->release_time / T - STEP_LIT(1e-9));
    if (s->onset_steps < 1) {
        s->onset_steps = 1;
    }
    if (s->release_steps < 1) {
        s->release_steps = 1;
    }
#if !defined(STEP_NO_ERROR_ZEROING)
    for (i = 0; i < 9; ++i) {
        s->Mo[i] = s->Bo[i] = s->Ko[i] = STEP_LIT(0.0);
    }
    for (i = 0; i < 3; ++i) {
        s->X1[i] = s->Xd1[i] = s->Xdd1[i] = STEP_LIT(0.0);
    }
#endif
    for (i = 0; i < STEP_N; ++i) {
        STEP_REAL a;
        a = STEP_LIT(2.0) * PI_ / (STEP_REAL)cfg->counts_per_rev[i];
        s->apc[i] = a;
        s->apc_fclock[i] = a * cfg->f_clock;
        s->half_apc_fclock[i] = STEP_LIT(0.5) * a * cfg->f_clock;
        s->apc_over_T[i] = a / T;
        s->max_counts[i] = ceil_count(cfg->max_speed * T / a) + 1;   /* <= 2^52 + 1 */
        s->offsets[i] = cfg->offsets[i];
        s->torque_limits[i] = cfg->torque_limits[i];
    }
    s->blend_pending = 0;
    s->blending = 0;
    s->blend_t0 = STEP_LIT(0.0);
    s->saturated = 0;
    s->rate_limited = 0;
    s->steps = 0;
    s->fe_damped = 0;
    s->fe_manipulability = STEP_LIT(0.0);
    for (i = 0; i < 3; ++i) {
        s->Fe[i] = STEP_LIT(0.0);
    }
    for (i = 0; i < STEP_N; ++i) {
        s->tau_cmd[i] = STEP_LIT(0.0);
    }
}

int STEP_NAME(init)(step_state *s, const step_config *cfg,
                           const STEP_REAL M[9], const STEP_REAL B[9],
                           const STEP_REAL K[9])
{
    int i, rc;
    rc = check_config(cfg);
#if defined(STEP_POSE)
    if (rc == STEP_CODE(CONFIG_OK) && cfg->space == STEP_SPACE_POSE) {
        rc = STEP_CODE(CONFIG_SPACE);     /* 6-D: pose_init (runtime/c/step_pose.c) */
    }
#endif
    if (rc == STEP_CODE(CONFIG_OK)) {
        rc = check_gains(M, B, K);
    }
    if (rc != STEP_CODE(CONFIG_OK)) {
        return rc;
    }
    init_state(s, cfg);
    for (i = 0; i < 9; ++i) {
        s->M[i] = s->M_from[i] = s->M_to[i] = M[i];
        s->B[i] = s->B_from[i] = s->B_to[i] = B[i];
        s->K[i] = s->K_from[i] = s->K_to[i] = K[i];
    }
    STEP_NAME(reset)(s);
    return STEP_CODE(CONFIG_OK);
}

int STEP_NAME(set_object)(step_state *s, const STEP_REAL Mo[9], const STEP_REAL Bo[9],
                                 const STEP_REAL Ko[9], const STEP_REAL X1[3], const STEP_REAL Xd1[3],
                                 const STEP_REAL Xdd1[3])
{
#if defined(STEP_NO_ERROR_ZEROING)
    (void)s; (void)Mo; (void)Bo; (void)Ko; (void)X1; (void)Xd1; (void)Xdd1;
    return STEP_CODE(CONFIG_MODE);      /* eq. 29 compiled out */
#else
    int k;
    for (k = 0; k < 9; ++k) {
        if (!isfinite(Mo[k]) || !isfinite(Bo[k]) || !isfinite(Ko[k])) {
            return STEP_CODE(CONFIG_MODE);
        }
    }
    for (k = 0; k < 3; ++k) {
        if (!isfinite(X1[k]) || !isfinite(Xd1[k]) || !isfinite(Xdd1[k])) {
            return STEP_CODE(CONFIG_MODE);
        }
    }
    for (k = 0; k < 9; ++k) {
        s->Mo[k] = Mo[k];
        s->Bo[k] = Bo[k];
        s->Ko[k] = Ko[k];
    }
    for (k = 0; k < 3; ++k) {
        s->X1[k] = X1[k];
        s->Xd1[k] = Xd1[k];
        s->Xdd1[k] = Xdd1[k];
    }
    return STEP_CODE(CONFIG_OK);
#endif
}

/* ---- the unified strategy (runtime/unified.py, operation for operation) ---- */
#if !defined(STEP_NO_UNIFIED)
static void u_start(step_state *s, int i, STEP_REAL Xc)
{
    int j, k;
    for (j = 0; j < 4; ++j) {
        s->u_theta[4 * i + j] = STEP_LIT(0.0);
        for (k = 0; k < 4; ++k) {
            s->u_P[16 * i + 4 * j + k] = j == k ? s->u_P0[j] : STEP_LIT(0.0);
        }
    }
    s->u_s2[i] = STEP_LIT(0.0);
    s->u_samples[i] = 0;
    s->u_Xc[i] = Xc;
}

static void u_rls2(step_state *s, int i, const STEP_REAL phi[4], int a, STEP_REAL e)
{
    STEP_REAL *P = s->u_P + 16 * i, *th = s->u_theta + 4 * i;
    int b = a + 1;
    STEP_REAL lam = s->u_lam, paa, pab, pbb, ua, ub, den, inv_lam, v;
    if (P[4 * a + a] > s->u_P0[a] || P[4 * b + b] > s->u_P0[b]) {
        lam = STEP_LIT(1.0);                /* no excitation: do not forget (no wind-up) */
    }
    paa = P[4 * a + a];
    pab = P[4 * a + b];
    pbb = P[4 * b + b];
    ua = paa * phi[a] + pab * phi[b];
    ub = pab * phi[a] + pbb * phi[b];
    den = lam + phi[a] * ua + phi[b] * ub;
    th[a] += ua * e / den;
    th[b] += ub * e / den;
    inv_lam = STEP_LIT(1.0) / lam;
    P[4 * a + a] = (paa - ua * ua / den) * inv_lam;
    v = (pab - ua * ub / den) * inv_lam;
    P[4 * a + b] = v;
    P[4 * b + a] = v;
    P[4 * b + b] = (pbb - ub * ub / den) * inv_lam;
}

static void u_update(step_state *s, int i, STEP_REAL Xf, STEP_REAL Xdf, STEP_REAL Xdd, STEP_REAL Fe)
{
    STEP_REAL phi[4], e, e1, e2;
    const STEP_REAL *th = s->u_theta + 4 * i;
    phi[0] = -Xdd;
    phi[1] = -Xdf;
    phi[2] = -(Xf - s->u_Xc[i]);
    phi[3] = STEP_LIT(1.0);
    e = Fe - (phi[0] * th[0] + phi[1] * th[1] + phi[2] * th[2] + phi[3] * th[3]);
    e1 = Fe - (phi[2] * th[2] + phi[3] * th[3]);
    u_rls2(s, i, phi, 2, e1);
    e2 = Fe - (phi[2] * th[2] + phi[3] * th[3]) - (phi[0] * th[0] + phi[1] * th[1]);
    u_rls2(s, i, phi, 0, e2);
    if (s->u_samples[i] == 0) {
        s->u_s2[i] = e * e;
    } else {
        s->u_s2[i] = s->u_lam * s->u_s2[i] + (STEP_LIT(1.0) - s->u_lam) * e * e;
    }
    s->u_samples[i] += 1;
}

static STEP_REAL u_k_rel_sd(const step_state *s, int i)
{
    STEP_REAL k = s->u_theta[4 * i + 2];
    if (!(k > STEP_LIT(0.0))) {
        return INFINITY;
    }
    return S_SQRT(s->u_P[16 * i + 10] * s->u_s2[i]) / k;
}

/* The arm's apparent inertia along task axis i: 1 / (J I^-1 J^T)_ii (Cholesky in place). */
static STEP_REAL u_arm_mass(step_state *s, int i)
{
    STEP_REAL *I = s->u_I, *Y = s->u_Y, acc = STEP_LIT(0.0);
    int j, k, r;
    model_inertia(s->q, I);
    for (j = 0; j < STEP_N; ++j) {
        STEP_REAL d = I[STEP_N * j + j];
        for (k = 0; k < j; ++k) {
            d -= I[STEP_N * j + k] * I[STEP_N * j + k];
        }
        if (!(d > STEP_LIT(0.0))) {
            return INFINITY;
        }
        d = S_SQRT(d);
        I[STEP_N * j + j] = d;
        for (r = j + 1; r < STEP_N; ++r) {
            STEP_REAL x = I[STEP_N * r + j];
            for (k = 0; k < j; ++k) {
                x -= I[STEP_N * r + k] * I[STEP_N * j + k];
            }
            I[STEP_N * r + j] = x / d;
        }
    }
    for (r = 0; r < STEP_N; ++r) {
        STEP_REAL x = s->J[STEP_N * i + r];
        for (k = 0; k < r; ++k) {
            x -= I[STEP_N * r + k] * Y[k];
        }
        x /= I[STEP_N * r + r];
        Y[r] = x;
        acc += x * x;
    }
    return acc > STEP_LIT(0.0) ? STEP_LIT(1.0) / acc : INFINITY;
}

/* runtime.unified.retune_axis */
static int u_retune_axis(STEP_REAL M_free, STEP_REAL K_free, STEP_REAL m_obj, STEP_REAL b_obj, STEP_REAL k_obj,
                         STEP_REAL B_max, STEP_REAL B_min, STEP_REAL *M, STEP_REAL *B)
{
    STEP_REAL k2, b;
    m_obj = m_obj > STEP_LIT(0.0) ? m_obj : STEP_LIT(0.0);
    b_obj = b_obj > STEP_LIT(0.0) ? b_obj : STEP_LIT(0.0);
    k2 = K_free + k_obj;
    b = STEP_LIT(2.0) * S_SQRT((M_free + m_obj) * k2) - b_obj;
    *M = M_free;
    if (b <= B_max) {
        *B = b > B_min ? b : B_min;
        return 1;
    }
    *B = B_max > B_min ? B_max : B_min;
    return 0;
}

static void u_reset(step_state *s)
{
    int i;
    for (i = 0; i < 3; ++i) {
        s->u_zx1[i] = s->u_zx2[i] = s->u_zv1[i] = s->u_zv2[i] = STEP_LIT(0.0);
        u_start(s, i, STEP_LIT(0.0));
        s->u_k_rel_sd[i] = s->u_b_rel_sd[i] = INFINITY;
        s->u_retuned[i] = s->u_critical[i] = 0;
        s->u_k_applied[i] = STEP_LIT(0.0);
        s->u_M_use[i] = s->u_M_free[i];
        s->u_B_use[i] = s->u_B_free[i];
    }
    s->u_primed = 0;
}

static void u_gains(step_state *s)
{
    int i;
    for (i = 0; i < 3; ++i) {
        s->u_M9[4 * i] = s->u_M_use[i];
        s->u_B9[4 * i] = s->u_B_use[i];
        s->u_K9[4 * i] = s->u_K_free[i];
    }
}

/* UnifiedStrategy.update: returns 1 when the gains change, -1 for a non-finite estimate. */
static int u_step(step_state *s)
{
    int i, change = 0;
    if (!s->u_primed) {
        for (i = 0; i < 3; ++i) {
            s->u_zx1[i] = s->X[i] * (STEP_LIT(1.0) - s->ba[0]);
            s->u_zx2[i] = s->X[i] * (s->ba[2] - s->ba[4]);
        }
        s->u_primed = 1;
    }
    for (i = 0; i < 3; ++i) {
        STEP_REAL x = s->X[i], y;
        y = s->ba[0] * x + s->u_zx1[i];
        s->u_zx1[i] = s->ba[1] * x - s->ba[3] * y + s->u_zx2[i];
        s->u_zx2[i] = s->ba[2] * x - s->ba[4] * y;
        s->Xf[i] = y;
        x = s->Xd_raw[i];
        y = s->ba[0] * x + s->u_zv1[i];
        s->u_zv1[i] = s->ba[1] * x - s->ba[3] * y + s->u_zv2[i];
        s->u_zv2[i] = s->ba[2] * x - s->ba[4] * y;
        s->Xdf[i] = y;
    }
    for (i = 0; i < 3; ++i) {
        int bit = 1 << i;
        STEP_REAL sd, k, bsd, m_obj, b_obj, Bmax, M, B;
        const STEP_REAL *th = s->u_theta + 4 * i, *P = s->u_P + 16 * i;
        int crit;
        if (s->started_bits & bit) {
            u_start(s, i, s->Xf[i]);
        }
        if (s->released_bits & bit) {
            if (s->u_retuned[i]) {
                s->u_M_use[i] = s->u_M_free[i];
                s->u_B_use[i] = s->u_B_free[i];
                change = 1;
            }
            s->u_retuned[i] = s->u_critical[i] = 0;
            s->u_k_applied[i] = STEP_LIT(0.0);
            s->u_k_rel_sd[i] = s->u_b_rel_sd[i] = INFINITY;
        }
        if (!s->contact[i] || s->u_samples[i] >= s->u_window_steps) {
            continue;
        }
        u_update(s, i, s->Xf[i], s->Xdf[i], s->Xdd[i], s->Fe[i]);
        sd = u_k_rel_sd(s, i);
        s->u_k_rel_sd[i] = sd;
        k = th[2];
        bsd = k > STEP_LIT(0.0) ? STEP_LIT(0.5) * sd * k / (s->u_K_free[i] + k) : INFINITY;
        s->u_b_rel_sd[i] = bsd;
        if (s->u_samples[i] < s->u_min_samples || !(bsd < s->u_confidence)) {
            continue;
        }
        m_obj = th[0] - STEP_LIT(2.0) * S_SQRT(P[0] * s->u_s2[i]);
        b_obj = th[1] - STEP_LIT(2.0) * S_SQRT(P[4 + 1] * s->u_s2[i]);
        m_obj = m_obj > STEP_LIT(0.0) ? m_obj : STEP_LIT(0.0);
        b_obj = b_obj > STEP_LIT(0.0) ? b_obj : STEP_LIT(0.0);
        Bmax = s->u_budget * (u_arm_mass(s, i) + m_obj) / s->u_loop_delay;
        crit = u_retune_axis(s->u_M_free[i], s->u_K_free[i], m_obj, b_obj, k, Bmax, s->u_B_min, &M, &B);
        if (s->u_retuned[i]) {
            STEP_REAL dB = B - s->u_B_use[i], dM = M - s->u_M_use[i];
            if ((dB >= STEP_LIT(0.0) ? dB : -dB) <= s->u_change * s->u_B_use[i]
                && (dM >= STEP_LIT(0.0) ? dM : -dM) <= s->u_change * s->u_M_use[i]) {
                continue;
            }
        }
        s->u_B_max[i] = Bmax;
        s->u_object_used[3 * i] = m_obj;
        s->u_object_used[3 * i + 1] = b_obj;
        s->u_object_used[3 * i + 2] = k;
        s->u_M_use[i] = M;
        s->u_B_use[i] = B;
        s->u_critical[i] = crit;
        s->u_retuned[i] = 1;
        s->u_k_applied[i] = k;
        s->u_retunes += 1;
        change = 1;
    }
    for (i = 0; i < 3; ++i) {
        if (!isfinite(s->u_theta[4 * i]) || !isfinite(s->u_s2[i]) || !isfinite(s->u_theta[4 * i + 2])) {
            return -1;
        }
    }
    return change;
}

#endif

int STEP_NAME(set_unified)(step_state *s, const step_unified *u)
{
#if defined(STEP_NO_UNIFIED)
    (void)s; (void)u;
    return 3;                   /* the unified strategy is compiled out */
#else
    int i, j;
    STEP_REAL tc;
    if (!(isfinite(u->window) && u->window > STEP_LIT(0.0)) || !(u->forgetting > STEP_LIT(0.0) && u->forgetting <= STEP_LIT(1.0))
        || !(isfinite(u->confidence) && u->confidence > STEP_LIT(0.0)) || u->min_samples < 4
        || !(isfinite(u->retune_change) && u->retune_change >= STEP_LIT(0.0))
        || !(isfinite(u->B_min) && u->B_min >= STEP_LIT(0.0))
        || !(isfinite(u->phase_margin) && u->phase_margin >= STEP_LIT(0.0) && u->phase_margin < PI_ / STEP_LIT(2.0))
        || !(u->compute_delay < STEP_LIT(0.0) || isfinite(u->compute_delay))) {
        return 1;
    }
    for (j = 0; j < 4; ++j) {
        if (!(isfinite(u->prior_sd[j]) && u->prior_sd[j] > STEP_LIT(0.0))) {
            return 1;
        }
    }
    for (i = 0; i < 9; ++i) {
        if (i % 4 != 0 && (s->M[i] != STEP_LIT(0.0) || s->B[i] != STEP_LIT(0.0) || s->K[i] != STEP_LIT(0.0))) {
            return 2;
        }
    }
    tc = u->compute_delay < STEP_LIT(0.0) ? s->T : u->compute_delay;
    s->u_lam = u->forgetting;
    s->u_confidence = u->confidence;
    s->u_min_samples = u->min_samples;
    s->u_change = u->retune_change;
    s->u_B_min = u->B_min;
    s->u_loop_delay = S_SQRT(STEP_LIT(2.0)) / (STEP_LIT(2.0) * PI_ * s->velocity_cutoff) + tc + s->T;
    s->u_budget = PI_ / STEP_LIT(2.0) - u->phase_margin;
    s->u_window_steps = (int)S_CEIL(u->window / s->T - STEP_LIT(1e-9));
    for (j = 0; j < 4; ++j) {
        s->u_P0[j] = u->prior_sd[j] * u->prior_sd[j];
    }
    for (i = 0; i < 9; ++i) {
        s->u_M9[i] = s->u_B9[i] = s->u_K9[i] = STEP_LIT(0.0);
    }
    for (i = 0; i < 3; ++i) {
        s->u_M_free[i] = s->M[4 * i];
        s->u_B_free[i] = s->B[4 * i];
        s->u_K_free[i] = s->K[4 * i];
        s->u_B_max[i] = INFINITY;
        s->u_object_used[3 * i] = s->u_object_used[3 * i + 1] = s->u_object_used[3 * i + 2] = STEP_LIT(0.0);
    }
    s->u_retunes = 0;
    u_reset(s);
    s->unified = 1;
    return 0;
#endif
}

int STEP_NAME(object)(const step_state *s, int i, STEP_REAL theta[4], STEP_REAL sd[2])
{
#if defined(STEP_NO_UNIFIED)
    (void)s; (void)i; (void)theta; (void)sd;
    return 0;
#else
    int j;
    if (i < 0 || i > 2) {
        return 0;
    }
    for (j = 0; j < 4; ++j) {
        theta[j] = s->u_theta[4 * i + j];
    }
    sd[0] = s->u_k_rel_sd[i];
    sd[1] = s->u_b_rel_sd[i];
    return s->u_retuned[i];
#endif
}

int STEP_NAME(contact)(const step_state *s, int i)
{
    return i >= 0 && i < 3 ? s->contact[i] : 0;
}

int STEP_NAME(set_impedance)(step_state *s, const STEP_REAL M[9],
                                    const STEP_REAL B[9], const STEP_REAL K[9])
{
    int rc = check_gains(M, B, K);
    int k;
    if (rc != STEP_CODE(CONFIG_OK)) {
        return rc;
    }
    for (k = 0; k < 9; ++k) {
        s->M_from[k] = s->M[k];
        s->B_from[k] = s->B[k];
        s->K_from[k] = s->K[k];
        s->M_to[k] = M[k];
        s->B_to[k] = B[k];
        s->K_to[k] = K[k];
    }
    if (s->blend_time == STEP_LIT(0.0)) {
        for (k = 0; k < 9; ++k) {
            s->M[k] = M[k];
            s->B[k] = B[k];
            s->K[k] = K[k];
        }
        s->blending = s->blend_pending = 0;
    } else {
        s->blend_pending = 1;
    }
    return STEP_CODE(CONFIG_OK);
}

/* Estimator update; returns a fault code and sets s->fault_joint. */
static int estimate(step_state *s, long long now, const long long counts[STEP_N],
                    const long long edges[STEP_N], const long long prev_edges[STEP_N])
{
    int i;
    STEP_REAL x;
    if (!s->started) {
        for (i = 0; i < STEP_N; ++i) {
            long long c = counts[i];
            s->count_prev[i] = c;
            s->edge_prev[i] = edges[i];
            s->ref_valid[i] = 0;
            s->anchor_count[i] = c;
            s->anchor_ticks[i] = now;
            s->interval[i] = STEP_LIT(0.0);
            s->q[i] = (STEP_REAL)c * s->apc[i] + s->offsets[i];
        }
        s->now_prev = now;
        s->started = 1;
        return STEP_CODE(FAULT_NONE);
    }
    /* the sample clock: backwards, or (the stale-sensor watchdog) an advance outside
     * [tick_min, tick_max] (tick_min >= 0, so a negative advance is outside) */
    x = (STEP_REAL)(now - s->now_prev);
    if (x < s->tick_min || x > s->tick_max) {
        s->fault_joint = -1;
        return now < s->now_prev ? STEP_CODE(FAULT_CLOCK_BACKWARDS) : STEP_CODE(FAULT_CLOCK_STALE);
    }
    s->now_prev = now;
    for (i = 0; i < STEP_N; ++i) {
        long long c = counts[i];
        long long e = edges[i];
        long long dn = c - s->count_prev[i];
        STEP_REAL v, vf, x, af;
        if (dn > s->max_counts[i] || dn < -s->max_counts[i]) {
            s->fault_joint = i;
            return STEP_CODE(FAULT_ENCODER_JUMP);
        }
        if (s->method == STEP_CODE(METHOD_DIFFERENCE)) {
            v = (STEP_REAL)dn * s->apc_over_T[i];
            s->count_prev[i] = c;
        } else if (e != s->edge_prev[i]) {
            if (e < s->edge_prev[i]) {
                s->fault_joint = i;
                return STEP_CODE(FAULT_EDGE_BACKWARDS);
            }
            if (e > now) {
                s->fault_joint = i;
                return STEP_CODE(FAULT_EDGE_IN_FUTURE);
            }
            if (dn == 0) {
                v = STEP_LIT(0.0);
                s->ref_valid[i] = 0;
                s->anchor_count[i] = c;
                s->anchor_ticks[i] = e;
                s->interval[i] = STEP_LIT(0.0);
                s->dir[i] = 0;
            } else if (s->method == STEP_CODE(METHOD_SINGLE_INTERVAL)) {
                /* eq. A-2 literally: the latest pulse interval alone */
                int d = dn > 0 ? 1 : -1;
                long long ep = prev_edges[i];
                if (ep > e) {
                    s->fault_joint = i;
                    return STEP_CODE(FAULT_EDGE_BACKWARDS);
                }
                if (ep < 0 || d != s->dir[i]) {
                    v = STEP_LIT(0.0);           /* no previous edge, or a reversal */
                    s->interval[i] = STEP_LIT(0.0);
                } else {
                    long long dt = e - ep;
                    if (dt < 1) {
                        dt = 1;
                    }
                    v = (STEP_REAL)d * s->apc_fclock[i] / (STEP_REAL)dt;
                    s->interval[i] = (STEP_REAL)dt;
                }
                s->dir[i] = d;
                s->ref_valid[i] = 1;
                s->ref_ticks[i] = e;
            } else {
                long long d = dn > 0 ? 1 : -1;
                long long e2 = 2 * c - d;
                if (s->ref_valid[i]) {
                    long long dt = e - s->ref_ticks[i];
                    long long de2 = e2 - s->ref_e2[i];
                    v = (STEP_REAL)de2 * s->half_apc_fclock[i] / (STEP_REAL)dt;
                    s->interval[i] = de2 != 0 ? STEP_LIT(2.0) * (STEP_REAL)dt / (STEP_REAL)(de2 > 0 ? de2 : -de2)
                                              : (STEP_REAL)dt;
                } else {
                    long long am = (dn > 0 ? dn : -dn) - 1;
                    long long dta = e - s->anchor_ticks[i];
                    if (am > 0 && dta > 0) {
                        v = (STEP_REAL)(d * am) * s->apc_fclock[i] / (STEP_REAL)dta;
                        s->interval[i] = (STEP_REAL)dta / (STEP_REAL)am;
                    } else {
                        v = STEP_LIT(0.0);
                        s->interval[i] = STEP_LIT(0.0);
                    }
                }
                s->ref_valid[i] = 1;
                s->ref_e2[i] = e2;
                s->ref_ticks[i] = e;
            }
            s->count_prev[i] = c;
            s->edge_prev[i] = e;
        } else {
            if (dn != 0) {
                s->fault_joint = i;
                return STEP_CODE(FAULT_COUNT_WITHOUT_EDGE);
            }
            v = s->v_raw[i];
            if (v != STEP_LIT(0.0) && s->ref_valid[i]) {
                long long elapsed = now - s->ref_ticks[i];
                if ((STEP_REAL)elapsed > s->interval[i]) {
                    STEP_REAL bound = s->apc_fclock[i] / (STEP_REAL)elapsed;
                    STEP_REAL m = (v > STEP_LIT(0.0) ? v : -v) * s->decay;
                    if (m > bound) {
                        m = bound;
                    }
                    if (m < V_FLUSH_) {
                        m = STEP_LIT(0.0);
                    }
                    v = v > STEP_LIT(0.0) ? m : -m;
                }
            }
        }
        s->v_raw[i] = v;
        s->q[i] = (STEP_REAL)c * s->apc[i] + s->offsets[i];
        vf = s->bv[0] * v + s->zv1[i];
        s->zv1[i] = s->bv[1] * v - s->bv[3] * vf + s->zv2[i];
        s->zv2[i] = s->bv[2] * v - s->bv[4] * vf;
        s->qd[i] = vf;
        x = (v - s->v_prev[i]) * s->inv_T;
        af = s->ba[0] * x + s->za1[i];
        s->za1[i] = s->ba[1] * x - s->ba[3] * af + s->za2[i];
        s->za2[i] = s->ba[2] * x - s->ba[4] * af;
        s->qdd[i] = af;
        s->v_prev[i] = v;
    }
    return STEP_CODE(FAULT_NONE);
}

/* One more sample of a run (the contact detector's onset and release): 1 once it has
 * lasted `need` samples. */
static int run_reached(int *run, int need)
{
    *run += 1;
    return *run >= need;
}

static void out_copy(const step_state *s, STEP_REAL tau_out[STEP_N], STEP_REAL Fe_out[3])
{
    int i;
    for (i = 0; i < STEP_N; ++i) {
        tau_out[i] = s->tau[i];
    }
    for (i = 0; i < 3; ++i) {
        Fe_out[i] = s->Fe[i];
    }
}

int STEP_MAIN(step_state *s, STEP_REAL t, long long now_ticks,
                      const long long counts[STEP_N],
                      const long long edge_ticks[STEP_N],
                      const long long prev_edge_ticks[STEP_N],
                      const STEP_REAL X0[3], const STEP_REAL Xd0[3],
                      const STEP_REAL Xdd0[3],
                      STEP_REAL tau_out[STEP_N], STEP_REAL Fe_out[3])
{
    static const STEP_REAL zeros[STEP_N] = { STEP_LIT(0.0) };
    STEP_REAL fe_status[2] = { STEP_LIT(0.0), STEP_LIT(0.0) };
    int i, code, joint = -1;   /* of a fault: goto fault */
    unsigned long long sat = 0, rl = 0;
    if (s->fault) {
        out_copy(s, tau_out, Fe_out);
        return s->fault;
    }
    s->steps += 1;
    /* 1. inputs: t finite; counts and ticks within +-LIM_, so that every difference the
     * estimator forms fits a long long (no overflow whatever the caller passes) */
    if (!isfinite(t)) {
        code = STEP_CODE(FAULT_INPUT_NONFINITE);
        goto fault;
    }
    if (now_ticks > LIM_ || now_ticks < -LIM_) {
        code = STEP_CODE(FAULT_INPUT_RANGE);
        goto fault;
    }
    if (s->method == STEP_CODE(METHOD_SINGLE_INTERVAL) && prev_edge_ticks == NULL) {
        code = STEP_CODE(FAULT_INPUT_INVALID);
        goto fault;
    }
    for (i = 0; i < STEP_N; ++i) {
        if (counts[i] > LIM_ || counts[i] < -LIM_ || edge_ticks[i] > LIM_ || edge_ticks[i] < -LIM_
            || (s->method == STEP_CODE(METHOD_SINGLE_INTERVAL)
                && (prev_edge_ticks[i] > LIM_ || prev_edge_ticks[i] < -LIM_))) {
            code = STEP_CODE(FAULT_INPUT_RANGE);
            joint = i;
            goto fault;
        }
    }
    /* 2. estimation */
    code = estimate(s, now_ticks, counts, edge_ticks, prev_edge_ticks);
    if (code) {
        joint = s->fault_joint;
        goto fault;
    }
    /* 3. reference */
    for (i = 0; i < 3; ++i) {
        if (!isfinite(X0[i]) || !isfinite(Xd0[i]) || !isfinite(Xdd0[i])) {
            code = STEP_CODE(FAULT_REFERENCE_NONFINITE);
            goto fault;
        }
    }
    /* 4. gain blending */
    if (s->blend_pending) {
        s->blend_pending = 0;
        s->blending = 1;
        s->blend_t0 = t;
    }
    if (s->blending) {
        STEP_REAL a = (t - s->blend_t0) / s->blend_time;
        int k;
        if (a >= STEP_LIT(1.0)) {
            a = STEP_LIT(1.0);
            s->blending = 0;
        } else if (a < STEP_LIT(0.0)) {
            a = STEP_LIT(0.0);
        }
        for (k = 0; k < 9; ++k) {
            s->M[k] = s->M_from[k] + a * (s->M_to[k] - s->M_from[k]);
            s->B[k] = s->B_from[k] + a * (s->B_to[k] - s->B_from[k]);
            s->K[k] = s->K_from[k] + a * (s->K_to[k] - s->K_from[k]);
        }
    }
    /* 5. force estimate from the torque applied during the last period, aligned: through
     * the acceleration filter (force_alignment; primed with the first applied torque) */
    if (s->force_alignment) {
        if (s->applied && !s->tau_primed) {
            for (i = 0; i < STEP_N; ++i) {
                s->zt1[i] = s->tau[i] * (STEP_LIT(1.0) - s->ba[0]);
                s->zt2[i] = s->tau[i] * (s->ba[2] - s->ba[4]);
            }
            s->tau_primed = 1;
        }
        for (i = 0; i < STEP_N; ++i) {
            STEP_REAL x = s->tau[i];
            STEP_REAL y = s->ba[0] * x + s->zt1[i];
            s->zt1[i] = s->ba[1] * x - s->ba[3] * y + s->zt2[i];
            s->zt2[i] = s->ba[2] * x - s->ba[4] * y;
            s->tau_f[i] = y;
        }
    }
    model_force_estimate(s->space, s->q, s->qd, s->qdd, s->force_alignment ? s->tau_f : s->tau,
                         s->Fe, fe_status);
    s->fe_damped = fe_status[0] != STEP_LIT(0.0);
    s->fe_manipulability = fe_status[1];
    if (!s->applied) {
        /* no torque applied yet: gravity etc. would read as an external force */
        for (i = 0; i < 3; ++i) {
            s->Fe[i] = STEP_LIT(0.0);
        }
    }
    /* 6. contact detection per task axis: threshold, hysteresis, onset and release times */
    s->started_bits = s->released_bits = 0;
    for (i = 0; i < 3; ++i) {
        STEP_REAL fa = s->Fe[i] >= STEP_LIT(0.0) ? s->Fe[i] : -s->Fe[i];
        if (!s->contact[i]) {
            if (!(fa > s->contact_on)) {
                s->above[i] = 0;
            } else if (run_reached(&s->above[i], s->onset_steps)) {
                s->contact[i] = 1;
                s->above[i] = s->below[i] = 0;
                s->started_bits |= 1 << i;
            }
        } else if (!(fa < s->contact_off)) {
            s->below[i] = 0;
        } else if (run_reached(&s->below[i], s->release_steps)) {
            s->contact[i] = 0;
            s->above[i] = s->below[i] = 0;
            s->released_bits |= 1 << i;
        }
    }
    /* the tool's task-space motion (eq. 29, the unified strategy) */
#if !defined(STEP_NO_UNIFIED) || !defined(STEP_NO_ERROR_ZEROING)
    if (s->mode == STEP_CODE(MODE_ERROR_ZEROING) || s->unified) {
        int r, k;
        model_motion(s->space, s->q, s->qd, s->X, s->J, s->jdqd);
        for (r = 0; r < 3; ++r) {
            STEP_REAL a = STEP_LIT(0.0), b = STEP_LIT(0.0), c = STEP_LIT(0.0);
            for (k = 0; k < STEP_N; ++k) {
                STEP_REAL j = s->J[STEP_N * r + k];
                a += j * s->qd[k];
                b += j * s->v_raw[k];
                c += j * s->qdd[k];
            }
            s->Xd[r] = a;
#if !defined(STEP_NO_UNIFIED)
            s->Xd_raw[r] = b;
#else
            (void)b;
#endif
            s->Xdd[r] = c + s->jdqd[r];
        }
    }
#endif
#if !defined(STEP_NO_UNIFIED)
    if (s->unified) {
        int rc = u_step(s);
        if (rc < 0) {
            code = STEP_CODE(FAULT_ESTIMATE_NONFINITE);
            goto fault;
        }
        if (rc > 0) {
            u_gains(s);
            (void)STEP_NAME(set_impedance)(s, s->u_M9, s->u_B9, s->u_K9);
        }
    }
#endif
    /* 7. eq. 8, plus eq. 29's object term on the axes in contact */
    model_impedance_torque(s->space, s->q, s->qd, s->accel_feedback ? s->qdd : zeros, X0, Xd0, Xdd0,
                           s->M, s->B, s->K, s->tau_cmd);
#if !defined(STEP_NO_ERROR_ZEROING)
    if (s->mode == STEP_CODE(MODE_ERROR_ZEROING)) {
        STEP_REAL Fo[3];
        int r, k;
        for (r = 0; r < 3; ++r) {
            STEP_REAL fo = STEP_LIT(0.0);
            if (s->contact[r]) {
                for (k = 0; k < 3; ++k) {
                    fo += (s->Mo[3 * r + k] * (s->Xdd[k] - s->Xdd1[k]) + s->Bo[3 * r + k] * (s->Xd[k] - s->Xd1[k])
                           + s->Ko[3 * r + k] * (s->X[k] - s->X1[k]));
                }
                {
                    STEP_REAL d = s->Fe[r] + fo;
                    STEP_REAL af = fo >= STEP_LIT(0.0) ? fo : -fo;
                    if (!((d >= STEP_LIT(0.0) ? d : -d) <= STEP_LIT(0.5) * af + s->contact_on)) {
                        fo = STEP_LIT(0.0);     /* the measured reaction is not this object's */
                    }
                }
            }
            Fo[r] = fo;
        }
        for (k = 0; k < STEP_N; ++k) {
            s->tau_cmd[k] += s->J[k] * Fo[0] + s->J[STEP_N + k] * Fo[1] + s->J[2 * STEP_N + k] * Fo[2];
        }
    }
#endif
    /* 7. saturation and rate limit, 8. finite check */
    for (i = 0; i < STEP_N; ++i) {
        STEP_REAL x = s->tau_cmd[i], lim = s->torque_limits[i], p, d;
        if (!isfinite(x)) {
            code = STEP_CODE(FAULT_TORQUE_NONFINITE);
            goto fault;
        }
        if (x > lim) {
            x = lim;
            sat |= BIT_(i);
        } else if (x < -lim) {
            x = -lim;
            sat |= BIT_(i);
        }
        p = s->tau[i];
        d = x - p;
        if (d > s->dmax) {
            x = p + s->dmax;
            rl |= BIT_(i);
        } else if (d < -s->dmax) {
            x = p - s->dmax;
            rl |= BIT_(i);
        }
        s->tau[i] = x;
    }
    if (!isfinite(s->Fe[0]) || !isfinite(s->Fe[1]) || !isfinite(s->Fe[2])) {
        code = STEP_CODE(FAULT_TORQUE_NONFINITE);
        goto fault;
    }
    s->saturated = sat;
    s->rate_limited = rl;
    s->applied = 1;
    out_copy(s, tau_out, Fe_out);
    return STEP_CODE(FAULT_NONE);
fault:
    latch(s, code, joint);
    out_copy(s, tau_out, Fe_out);
    return s->fault;
}

void STEP_NAME(get)(const step_state *s, STEP_REAL q[STEP_N],
                           STEP_REAL qd[STEP_N], STEP_REAL qdd[STEP_N],
                           step_status *status)
{
    int i;
    for (i = 0; i < STEP_N; ++i) {
        q[i] = s->q[i];
        qd[i] = s->qd[i];
        qdd[i] = s->qdd[i];
    }
    status->fault = s->fault;
    status->fault_joint = s->fault_joint;
    status->damped = s->fe_damped;
    status->manipulability = s->fe_manipulability;
    status->saturated = s->saturated;
    status->rate_limited = s->rate_limited;
    status->steps = s->steps;
}
