/* step_unified.c -- the unified strategy (runtime/unified.py, operation for
 * operation): per task axis, RLS of the object's M, B, K and the retune of the gains.
 * Part of the hand-written C step core (C99); the parts, their order and their parameters:
 * runtime/c/step_internal.h. */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
#endif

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
    int k, r;
    model_inertia(s->q, I);
    if (!chol_in_place(I, STEP_N)) {
        return INFINITY;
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

STEP_PRIVATE void u_reset(step_state *s)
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

STEP_PRIVATE void u_gains(step_state *s)
{
    int i;
    for (i = 0; i < 3; ++i) {
        s->u_M9[4 * i] = s->u_M_use[i];
        s->u_B9[4 * i] = s->u_B_use[i];
        s->u_K9[4 * i] = s->u_K_free[i];
    }
}

/* UnifiedStrategy.update: returns 1 when the gains change, -1 for a non-finite estimate. */
STEP_PRIVATE int u_step(step_state *s)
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
