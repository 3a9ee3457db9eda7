/* step_estimate.c -- the step's inputs and the encoder estimators (paper
 * Appendix, eqs.: pulse interval, difference, single interval) with the low-passes.
 * Part of the hand-written C step core (C99); the parts, their order and their parameters:
 * runtime/c/step_internal.h. */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
#endif

/* Step 1 of both steps: t finite; counts and ticks within +-LIM_, so that every difference
 * the estimator forms fits a long long (no overflow whatever the caller passes). A fault
 * code (and s->fault_joint, as estimate) or FAULT_NONE. */
STEP_PRIVATE int check_inputs(step_state *s, STEP_REAL t, long long now_ticks,
                              const long long counts[STEP_N], const long long edge_ticks[STEP_N],
                              const long long prev_edge_ticks[STEP_N])
{
    int i;
    s->fault_joint = -1;
    if (!isfinite(t)) {
        return STEP_CODE(FAULT_INPUT_NONFINITE);
    }
    if (now_ticks > LIM_ || now_ticks < -LIM_) {
        return STEP_CODE(FAULT_INPUT_RANGE);
    }
    if (s->method == STEP_CODE(METHOD_SINGLE_INTERVAL) && prev_edge_ticks == NULL) {
        return STEP_CODE(FAULT_INPUT_INVALID);
    }
    for (i = 0; i < STEP_N; ++i) {
        if (counts[i] > LIM_ || counts[i] < -LIM_ || edge_ticks[i] > LIM_ || edge_ticks[i] < -LIM_
            || (s->method == STEP_CODE(METHOD_SINGLE_INTERVAL)
                && (prev_edge_ticks[i] > LIM_ || prev_edge_ticks[i] < -LIM_))) {
            s->fault_joint = i;
            return STEP_CODE(FAULT_INPUT_RANGE);
        }
    }
    return STEP_CODE(FAULT_NONE);
}

/* Estimator update; returns a fault code and sets s->fault_joint. */
STEP_PRIVATE int estimate(step_state *s, long long now, const long long counts[STEP_N],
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
