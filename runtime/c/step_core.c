/* step_core.c -- the 3-D control step (<arm>_step): inputs, estimation, gain blending, the
 * sensorless force estimate, the contact detector, the unified strategy, eq. 8 through the
 * generated model plus eq. 29's object term, saturation, the torque-rate limit and the
 * fault latch. The Python runtime (runtime/controller.py) is the normative implementation.
 * Part of the hand-written C step core (C99); the parts, their order and their parameters:
 * runtime/c/step_internal.h. */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
#endif

/* One more sample of a run (the contact detector's onset and release): 1 once it has
 * lasted `need` samples. */
static int run_reached(int *run, int need)
{
    *run += 1;
    return *run >= need;
}

/* Steps 7-8 of both steps: the friction law in tau_cmd (step_friction.c), then tau = tau_cmd
 * saturated at the torque limits and rate limited to dmax per step (bits in s->saturated,
 * s->rate_limited), and the force estimate Fe[m] finite: FAULT_TORQUE_NONFINITE for a
 * non-finite command (*joint: the joint) or estimate, else FAULT_NONE (a torque is applied). */
STEP_PRIVATE int limit_torque(step_state *s, int *joint, const STEP_REAL *Fe, int m)
{
    unsigned long long sat = 0, rl = 0;
    int i;
#if !defined(STEP_NO_FRICTION_LAWS)
    friction_apply(s);          /* the friction law in place of the model's Coulomb term */
#endif
    for (i = 0; i < STEP_N; ++i) {
        STEP_REAL x = s->tau_cmd[i], lim = s->torque_limits[i], p, d;
        if (!isfinite(x)) {
            *joint = i;
            return STEP_CODE(FAULT_TORQUE_NONFINITE);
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
    for (i = 0; i < m; ++i) {
        if (!isfinite(Fe[i])) {
            return STEP_CODE(FAULT_TORQUE_NONFINITE);
        }
    }
    s->saturated = sat;
    s->rate_limited = rl;
    s->applied = 1;
    return STEP_CODE(FAULT_NONE);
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
    step_gains g = { s->M, s->B, s->K, s->M_from, s->B_from, s->K_from, s->M_to, s->B_to, s->K_to, 9 };
    int i, code, bad, joint = -1;   /* of a fault: goto fault (a non-finite torque: no joint) */
    if (s->fault) {
        return step_out(s, tau_out, Fe_out, s->Fe, 3);
    }
    s->steps += 1;
    /* 1. inputs */
    code = check_inputs(s, t, now_ticks, counts, edge_ticks, prev_edge_ticks);
    /* 2. estimation */
    if (!code) {
        code = estimate(s, now_ticks, counts, edge_ticks, prev_edge_ticks);
    }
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
    gains_blend(s, &g, t);
    /* 5. force estimate from the torque applied during the last period, aligned: through
     * the acceleration filter (force_alignment; primed with the first applied torque) */
    model_force_estimate(s->space, s->q, s->qd, s->qdd, friction_torque(s), s->Fe, fe_status);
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
    /* 7. the friction law, saturation and rate limit, 8. finite check */
    code = limit_torque(s, &bad, s->Fe, 3);
    if (!code) {
        return step_out(s, tau_out, Fe_out, s->Fe, 3);
    }
fault:
    latch(s, code, joint);
    return step_out(s, tau_out, Fe_out, s->Fe, 3);
}
