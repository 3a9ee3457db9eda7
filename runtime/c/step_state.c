/* step_state.c -- the step's state: init and its derived constants, reset, the
 * fault latch and trip, eq. 29's known object, and what _get and _contact report.
 * Part of the hand-written C step core (C99); the parts, their order and their parameters:
 * runtime/c/step_internal.h. */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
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
#if !defined(STEP_NO_FRICTION_LAWS)
    friction_reset(s);
#endif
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

STEP_PRIVATE void latch(step_state *s, int code, int joint)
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
#if defined(STEP_POSE)
    for (i = 0; i < 6; ++i) {
        s->pFe[i] = STEP_LIT(0.0);      /* the pose step's wrench */
    }
#endif
}

/* The outputs of a step (both steps): the applied torque and the force estimate Fe (m
 * entries); returns the latched fault code (0: none). */
STEP_PRIVATE int step_out(const step_state *s, STEP_REAL *tau_out, STEP_REAL *Fe_out,
                          const STEP_REAL *Fe, int m)
{
    int i;
    for (i = 0; i < STEP_N; ++i) {
        tau_out[i] = s->tau[i];
    }
    for (i = 0; i < m; ++i) {
        Fe_out[i] = Fe[i];
    }
    return s->fault;
}

void STEP_NAME(trip)(step_state *s, int code)
{
    latch(s, code > 0 ? code : STEP_CODE(FAULT_EXTERNAL), -1);
}

/* The derived constants of a checked configuration (init and, in the pose space,
 * pose_init: runtime/c/step_pose.c); the caller sets the gains and resets. */
STEP_PRIVATE void init_state(step_state *s, const step_config *cfg)
{
    int i;
    STEP_REAL T;
    T = cfg->period;
#if !defined(STEP_NO_FRICTION_LAWS)
    friction_init(s, cfg);
#endif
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

int STEP_NAME(contact)(const step_state *s, int i)
{
    return i >= 0 && i < 3 ? s->contact[i] : 0;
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
