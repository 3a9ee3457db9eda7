/* step_pose.c -- the pose space of the hand-written C control step (C99).
 *
 * Eq. 8 of the tool frame in 6-D with the paper's acceleration feedback, the sensorless
 * wrench estimate (damped near singularities by the generated force_estimate_pose), gain
 * blending of the 6x6 M, B, K, the null-space posture task with the task-space split of
 * the acceleration feedback, saturation, the torque-rate limit and the fault latch. The
 * Python runtime is the normative implementation (runtime/pose.py PoseController,
 * runtime/nullspace.py Posture); this file follows it operation for operation and
 * tests/test_runtime_cpose.py holds the two together to 1e-9.
 *
 * Conventions (docs/runtime.md "The pose space"): X0 = [p0 (m), R0 row-major], Xd0 =
 * [v0, w0], Xdd0 = [a0, dw0]; the orientation error log(R R0^T) in base axes; M, B, K
 * row-major 6x6, translation first; Fe = [f (N), m (N*m)] in base axes.
 *
 * How it is built: the generator copies this file verbatim into <arm>_step.c last, after
 * the 3-D core and step_posture.c, for an arm generated with the pose space (the parts:
 * runtime/c/step_internal.h); everything here is inside #if defined(STEP_POSE), so
 * <ARM>_STEP_NO_POSE (or an arm without the space) compiles it out. It uses the core's inputs check, estimator, gains, latch and init_state, and this glue:
 *   model_pose_force_estimate(q, qd, qdd, tau, Fe[6], status[2])
 *   model_pose_impedance_torque(q, qd, qdd, X0[12], Xd0[6], Xdd0[6], M, B, K, tau)
 *   model_pose_jacobian(q, J[6 N]), model_pose_inertia(q, I[N N])
 * and the parameters STEP_SPACE_POSE (the space's index) and STEP_ROT_TOL (the tolerance
 * of a rotation: runtime.pose.ROTATION_TOLERANCE in double).
 */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
#endif
#if defined(STEP_POSE)

/* 1 if the 9 row-major R are a rotation: finite, R^T R = 1 and det R = 1 to STEP_ROT_TOL
 * (runtime.pose.rotation_problem). */
static int is_rotation(const STEP_REAL R[9])
{
    int r, c, k;
    STEP_REAL det;
    for (k = 0; k < 9; ++k) {
        if (!isfinite(R[k])) {
            return 0;
        }
    }
    for (r = 0; r < 3; ++r) {
        for (c = 0; c < 3; ++c) {
            STEP_REAL d = STEP_LIT(0.0);
            for (k = 0; k < 3; ++k) {
                d += R[3 * k + r] * R[3 * k + c];
            }
            d -= r == c ? STEP_LIT(1.0) : STEP_LIT(0.0);
            if (S_FABS(d) > STEP_ROT_TOL) {
                return 0;
            }
        }
    }
    det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6])
        + R[2] * (R[3] * R[7] - R[4] * R[6]);
    return !(S_FABS(det - STEP_LIT(1.0)) > STEP_ROT_TOL);
}

int STEP_NAME(pose_check_reference)(const STEP_REAL X0[12])
{
    int k;
    for (k = 0; k < 3; ++k) {
        if (!isfinite(X0[k])) {
            return STEP_CODE(CONFIG_X_HOLD);
        }
    }
    return is_rotation(X0 + 3) ? STEP_CODE(CONFIG_OK) : STEP_CODE(CONFIG_X_HOLD);
}

int STEP_NAME(pose_set_q_null)(step_state *s, const STEP_REAL *q_null, int length)
{
    int i;
    if (length == 0 && q_null == NULL) {
        s->q_null_set = 0;               /* the first measured posture */
        return STEP_CODE(CONFIG_OK);
    }
    if (length != STEP_N || q_null == NULL) {
        return STEP_CODE(CONFIG_Q_NULL);
    }
    for (i = 0; i < STEP_N; ++i) {
        if (!isfinite(q_null[i])) {
            return STEP_CODE(CONFIG_Q_NULL);
        }
    }
    for (i = 0; i < STEP_N; ++i) {
        s->q_null[i] = q_null[i];
    }
    s->q_null_set = 1;
    return STEP_CODE(CONFIG_OK);
}

int STEP_NAME(pose_init)(step_state *s, const step_config *cfg, const STEP_REAL M[36],
                         const STEP_REAL B[36], const STEP_REAL K[36],
                         const STEP_REAL *stiffness, const STEP_REAL *damping,
                         const STEP_REAL *q_null, int q_null_length)
{
    step_config c = *cfg;
    int i, rc, posture = stiffness != NULL && STEP_N > 6;
    /* 6 task axes: self-motion only for n > 6, and the posture task gives it a behaviour */
    if (STEP_N <= 6 || posture) {
        c.allow_self_motion = 1;
    }
    rc = check_config(&c);
    if (rc == STEP_CODE(CONFIG_OK) && c.space != STEP_SPACE_POSE) {
        rc = STEP_CODE(CONFIG_SPACE);
    }
    if (rc == STEP_CODE(CONFIG_OK) && c.mode != STEP_CODE(MODE_IMPEDANCE)) {
        rc = STEP_CODE(CONFIG_MODE);          /* eq. 29 is not available in the pose space */
    }
    if (rc == STEP_CODE(CONFIG_OK)) {
        rc = check_gains6(M, B, K);
    }
    if (rc == STEP_CODE(CONFIG_OK) && posture) {
        if (damping == NULL) {
            rc = STEP_CODE(CONFIG_NULLSPACE);
        } else {
            for (i = 0; i < STEP_N; ++i) {
                if (!(isfinite(stiffness[i]) && stiffness[i] >= STEP_LIT(0.0)
                      && isfinite(damping[i]) && damping[i] >= STEP_LIT(0.0))) {
                    rc = STEP_CODE(CONFIG_NULLSPACE);
                }
            }
        }
        if (rc == STEP_CODE(CONFIG_OK) && (q_null != NULL || q_null_length != 0)) {
            if (q_null_length != STEP_N || q_null == NULL) {
                rc = STEP_CODE(CONFIG_Q_NULL);
            } else {
                for (i = 0; i < STEP_N; ++i) {
                    if (!isfinite(q_null[i])) {
                        rc = STEP_CODE(CONFIG_Q_NULL);
                    }
                }
            }
        }
    }
    if (rc != STEP_CODE(CONFIG_OK)) {
        return rc;
    }
    init_state(s, &c);
    for (i = 0; i < 36; ++i) {
        s->pM[i] = s->pM_from[i] = s->pM_to[i] = M[i];
        s->pB[i] = s->pB_from[i] = s->pB_to[i] = B[i];
        s->pK[i] = s->pK_from[i] = s->pK_to[i] = K[i];
    }
    for (i = 0; i < 6; ++i) {
        s->pFe[i] = STEP_LIT(0.0);
    }
    s->posture = posture;
    s->posture_ok = 0;
    s->q_null_set = 0;
    for (i = 0; i < STEP_N; ++i) {
        s->nK[i] = posture ? stiffness[i] : STEP_LIT(0.0);
        s->nB[i] = posture ? damping[i] : STEP_LIT(0.0);
        s->q_null[i] = STEP_LIT(0.0);
    }
    if (posture && q_null != NULL) {
        (void)STEP_NAME(pose_set_q_null)(s, q_null, q_null_length);
    }
    STEP_NAME(reset)(s);
    return STEP_CODE(CONFIG_OK);
}

int STEP_NAME(pose_set_impedance)(step_state *s, const STEP_REAL M[36], const STEP_REAL B[36],
                                  const STEP_REAL K[36])
{
    step_gains g = { s->pM, s->pB, s->pK, s->pM_from, s->pB_from, s->pK_from, s->pM_to, s->pB_to,
                     s->pK_to, 36 };
    int rc = check_gains6(M, B, K);
    if (rc == STEP_CODE(CONFIG_OK)) {
        gains_set(s, &g, M, B, K);
    }
    return rc;
}

void STEP_NAME(pose_trip)(step_state *s, int code)
{
    latch(s, code > 0 ? code : STEP_CODE(FAULT_EXTERNAL), -1);    /* the wrench too */
}

int STEP_NAME(pose)(step_state *s, STEP_REAL t, long long now_ticks,
                    const long long counts[STEP_N], const long long edge_ticks[STEP_N],
                    const long long prev_edge_ticks[STEP_N], const STEP_REAL X0[12],
                    const STEP_REAL Xd0[6], const STEP_REAL Xdd0[6],
                    STEP_REAL tau_out[STEP_N], STEP_REAL Fe_out[6])
{
    static const STEP_REAL zeros[STEP_N] = { STEP_LIT(0.0) };
    STEP_REAL fe_status[2] = { STEP_LIT(0.0), STEP_LIT(0.0) };
    const STEP_REAL *a;
    step_gains g = { s->pM, s->pB, s->pK, s->pM_from, s->pB_from, s->pK_from, s->pM_to, s->pB_to,
                     s->pK_to, 36 };
    int i, first, code, joint = -1;
    if (s->fault) {
        return step_out(s, tau_out, Fe_out, s->pFe, 6);
    }
    s->steps += 1;
    /* 1. inputs (as the 3-D step) */
    code = check_inputs(s, t, now_ticks, counts, edge_ticks, prev_edge_ticks);
    /* 2. estimation; the posture defaults to the first measured one */
    first = !s->started;
    if (!code) {
        code = estimate(s, now_ticks, counts, edge_ticks, prev_edge_ticks);
    }
    if (code) {
        joint = s->fault_joint;
        goto fault;
    }
    if (first && s->posture && !s->q_null_set) {
        for (i = 0; i < STEP_N; ++i) {
            s->q_null[i] = s->q[i];
        }
        s->q_null_set = 1;
    }
    /* 3. reference: finite, and R0 a rotation */
    for (i = 0; i < 12; ++i) {
        if (!isfinite(X0[i]) || (i < 6 && (!isfinite(Xd0[i]) || !isfinite(Xdd0[i])))) {
            code = STEP_CODE(FAULT_REFERENCE_NONFINITE);
            goto fault;
        }
    }
    if (!is_rotation(X0 + 3)) {
        code = STEP_CODE(FAULT_REFERENCE_NONFINITE);
        goto fault;
    }
    /* 4. gain blending */
    gains_blend(s, &g, t);
    /* 5. the wrench estimate from the applied torque, aligned (as the 3-D step) */
    model_pose_force_estimate(s->q, s->qd, s->qdd, friction_torque(s), s->pFe, fe_status);
    s->fe_damped = fe_status[0] != STEP_LIT(0.0);
    s->fe_manipulability = fe_status[1];
    if (!s->applied) {
        for (i = 0; i < 6; ++i) {
            s->pFe[i] = STEP_LIT(0.0);
        }
    }
    /* 6. eq. 8 in 6-D; with the posture task the acceleration feedback is the task's
     * part Jbar J qdd, and the posture torque N^T tau_0 is added */
    a = s->accel_feedback ? s->qdd : zeros;
    if (s->posture) {
        model_pose_jacobian(s->q, s->pJ);
        posture_update(s);
        if (s->accel_feedback) {
            posture_task_qdd(s);
            a = s->pqdd_t;
        }
    }
    model_pose_impedance_torque(s->q, s->qd, a, X0, Xd0, Xdd0, s->pM, s->pB, s->pK, s->tau_cmd);
    if (s->posture) {
        posture_add_torque(s);
    }
    /* 7. the friction law, saturation and rate limit, 8. finite checks */
    code = limit_torque(s, &joint, s->pFe, 6);
    if (!code) {
        return step_out(s, tau_out, Fe_out, s->pFe, 6);
    }
fault:
    latch(s, code, joint);
    return step_out(s, tau_out, Fe_out, s->pFe, 6);
}

#endif /* STEP_POSE */
