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
 * How it is built: the generator copies this file verbatim into <arm>_step.c right after
 * step_core.c, for an arm generated with the pose space; everything here is inside
 * #if defined(STEP_POSE), so <ARM>_STEP_NO_POSE (or an arm without the space) compiles it
 * out. It uses the core's estimator, latch and init_state, and these glue functions:
 *   model_pose_force_estimate(q, qd, qdd, tau, Fe[6], status[2])
 *   model_pose_impedance_torque(q, qd, qdd, X0[12], Xd0[6], Xdd0[6], M, B, K, tau)
 *   model_pose_jacobian(q, J[6 N]), model_pose_inertia(q, I[N N])
 * and the parameters STEP_SPACE_POSE (the space's index) and STEP_ROT_TOL (the tolerance
 * of a rotation: runtime.pose.ROTATION_TOLERANCE in double).
 */
#if defined(STEP_POSE)

/* In-place Cholesky (lower triangle) of the row-major n x n A; 0 if not positive definite
 * (runtime.nullspace._chol). */
static int pose_chol(STEP_REAL *A, int n)
{
    int j, k, r;
    for (j = 0; j < n; ++j) {
        STEP_REAL d = A[n * j + j];
        for (k = 0; k < j; ++k) {
            d -= A[n * j + k] * A[n * j + k];
        }
        if (!(d > STEP_LIT(0.0)) || !(d - d == STEP_LIT(0.0))) {
            return 0;
        }
        d = S_SQRT(d);
        A[n * j + j] = d;
        for (r = j + 1; r < n; ++r) {
            STEP_REAL x = A[n * r + j];
            for (k = 0; k < j; ++k) {
                x -= A[n * r + k] * A[n * j + k];
            }
            A[n * r + j] = x / d;
        }
    }
    return 1;
}

/* out = (L L^T)^-1 b for a factor from pose_chol; b and out may be the same array
 * (runtime.nullspace._solve). */
static void pose_solve(const STEP_REAL *L, int n, const STEP_REAL *b, STEP_REAL *out)
{
    int r, k;
    for (r = 0; r < n; ++r) {
        STEP_REAL x = b[r];
        for (k = 0; k < r; ++k) {
            x -= L[n * r + k] * out[k];
        }
        out[r] = x / L[n * r + r];
    }
    for (r = n - 1; r >= 0; --r) {
        STEP_REAL x = out[r];
        for (k = r + 1; k < n; ++k) {
            x -= L[n * k + r] * out[k];
        }
        out[r] = x / L[n * r + r];
    }
}

/* Whether the symmetric part of the row-major 6x6 A is positive definite (strict) or
 * semidefinite (runtime.pose._definite6): finite entries, Cholesky of the part scaled by
 * its largest |entry| (semidefinite: with 6 STEP_PSD_TOL added to the diagonal). */
static int definite6(const STEP_REAL A[36], int strict)
{
    STEP_REAL S[36], scale = STEP_LIT(0.0);
    int r, c;
    for (r = 0; r < 36; ++r) {
        if (!(A[r] - A[r] == STEP_LIT(0.0))) {
            return 0;
        }
    }
    for (r = 0; r < 6; ++r) {
        for (c = 0; c < 6; ++c) {
            STEP_REAL x = STEP_LIT(0.5) * (A[6 * r + c] + A[6 * c + r]);
            S[6 * r + c] = x;
            if (S_FABS(x) > scale) {
                scale = S_FABS(x);
            }
        }
    }
    if (scale == STEP_LIT(0.0)) {
        return !strict;
    }
    for (r = 0; r < 36; ++r) {
        S[r] = S[r] / scale;
    }
    if (!strict) {
        for (r = 0; r < 6; ++r) {
            S[7 * r] += STEP_LIT(6.0) * STEP_PSD_TOL;
        }
    }
    return pose_chol(S, 6);
}

static int check_gains6(const STEP_REAL M[36], const STEP_REAL B[36], const STEP_REAL K[36])
{
    if (!definite6(M, 1)) {
        return STEP_CODE(CONFIG_M);
    }
    if (!definite6(K, 1)) {
        return STEP_CODE(CONFIG_K);
    }
    if (!definite6(B, 0)) {
        return STEP_CODE(CONFIG_B);
    }
    return STEP_CODE(CONFIG_OK);
}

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
    int rc = check_gains6(M, B, K);
    int k;
    if (rc != STEP_CODE(CONFIG_OK)) {
        return rc;
    }
    for (k = 0; k < 36; ++k) {
        s->pM_from[k] = s->pM[k];
        s->pB_from[k] = s->pB[k];
        s->pK_from[k] = s->pK[k];
        s->pM_to[k] = M[k];
        s->pB_to[k] = B[k];
        s->pK_to[k] = K[k];
    }
    if (s->blend_time == STEP_LIT(0.0)) {
        for (k = 0; k < 36; ++k) {
            s->pM[k] = M[k];
            s->pB[k] = B[k];
            s->pK[k] = K[k];
        }
        s->blending = s->blend_pending = 0;
    } else {
        s->blend_pending = 1;
    }
    return STEP_CODE(CONFIG_OK);
}

void STEP_NAME(pose_trip)(step_state *s, int code)
{
    int i;
    latch(s, code > 0 ? code : STEP_CODE(FAULT_EXTERNAL), -1);
    for (i = 0; i < 6; ++i) {
        s->pFe[i] = STEP_LIT(0.0);
    }
}

/* Factorise I(q) and J I^-1 J^T (runtime.nullspace.Posture.update); sets posture_ok. */
static void posture_update(step_state *s)
{
    const int n = STEP_N;
    int k, c, r;
    STEP_REAL tr = STEP_LIT(0.0);
    s->posture_ok = 0;
    model_pose_inertia(s->q, s->pI);
    if (!pose_chol(s->pI, n)) {
        return;
    }
    for (k = 0; k < 6; ++k) {
        for (c = 0; c < n; ++c) {
            s->pv[c] = s->pJ[n * k + c];
        }
        pose_solve(s->pI, n, s->pv, s->pv);
        for (c = 0; c < n; ++c) {
            s->pY[n * k + c] = s->pv[c];
        }
    }
    for (r = 0; r < 6; ++r) {
        for (k = 0; k <= r; ++k) {
            STEP_REAL x = STEP_LIT(0.0);
            for (c = 0; c < n; ++c) {
                x += s->pJ[n * r + c] * s->pY[n * k + c];
            }
            s->pG[6 * r + k] = s->pG[6 * k + r] = x;
        }
        tr += s->pG[6 * r + r];
    }
    if (!(tr > STEP_LIT(0.0)) || !(tr - tr == STEP_LIT(0.0))) {
        return;
    }
    s->posture_ok = pose_chol(s->pG, 6);
}

/* qdd_t = Jbar J qdd = I^-1 J^T Lambda J qdd (0 where the factorisation failed). */
static void posture_task_qdd(step_state *s)
{
    const int n = STEP_N;
    int r, c, k;
    if (!s->posture_ok) {
        for (c = 0; c < n; ++c) {
            s->pqdd_t[c] = STEP_LIT(0.0);
        }
        return;
    }
    for (r = 0; r < 6; ++r) {
        STEP_REAL x = STEP_LIT(0.0);
        for (c = 0; c < n; ++c) {
            x += s->pJ[n * r + c] * s->qdd[c];
        }
        s->pa[r] = x;
    }
    pose_solve(s->pG, 6, s->pa, s->pa);
    for (c = 0; c < n; ++c) {
        STEP_REAL x = STEP_LIT(0.0);
        for (k = 0; k < 6; ++k) {
            x += s->pY[n * k + c] * s->pa[k];
        }
        s->pqdd_t[c] = x;
    }
}

/* tau += N^T tau_0, tau_0 = -K_n (q - q_null) - B_n qd (Posture.add_torque). */
static void posture_add_torque(step_state *s)
{
    const int n = STEP_N;
    int i, k, c;
    if (!s->posture_ok || !s->q_null_set) {
        return;
    }
    for (i = 0; i < n; ++i) {
        s->pt0[i] = -s->nK[i] * (s->q[i] - s->q_null[i]) - s->nB[i] * s->qd[i];
    }
    for (k = 0; k < 6; ++k) {
        STEP_REAL x = STEP_LIT(0.0);
        for (c = 0; c < n; ++c) {
            x += s->pY[n * k + c] * s->pt0[c];
        }
        s->pa[k] = x;
    }
    pose_solve(s->pG, 6, s->pa, s->pa);
    for (c = 0; c < n; ++c) {
        STEP_REAL x = STEP_LIT(0.0);
        for (k = 0; k < 6; ++k) {
            x += s->pJ[n * k + c] * s->pa[k];
        }
        s->pt0[c] -= x;
    }
    for (i = 0; i < n; ++i) {
        s->tau_cmd[i] += s->pt0[i];
    }
}

static int pose_out(const step_state *s, STEP_REAL tau_out[STEP_N], STEP_REAL Fe_out[6])
{
    int i;
    for (i = 0; i < STEP_N; ++i) {
        tau_out[i] = s->tau[i];
    }
    for (i = 0; i < 6; ++i) {
        Fe_out[i] = s->pFe[i];
    }
    return s->fault;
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
    int i, first, code, joint = -1;
    unsigned long long sat = 0, rl = 0;
    if (s->fault) {
        return pose_out(s, tau_out, Fe_out);
    }
    s->steps += 1;
    /* 1. inputs (as the 3-D step) */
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
    /* 2. estimation; the posture defaults to the first measured one */
    first = !s->started;
    code = estimate(s, now_ticks, counts, edge_ticks, prev_edge_ticks);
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
    if (s->blend_pending) {
        s->blend_pending = 0;
        s->blending = 1;
        s->blend_t0 = t;
    }
    if (s->blending) {
        STEP_REAL b = (t - s->blend_t0) / s->blend_time;
        int k;
        if (b >= STEP_LIT(1.0)) {
            b = STEP_LIT(1.0);
            s->blending = 0;
        } else if (b < STEP_LIT(0.0)) {
            b = STEP_LIT(0.0);
        }
        for (k = 0; k < 36; ++k) {
            s->pM[k] = s->pM_from[k] + b * (s->pM_to[k] - s->pM_from[k]);
            s->pB[k] = s->pB_from[k] + b * (s->pB_to[k] - s->pB_from[k]);
            s->pK[k] = s->pK_from[k] + b * (s->pK_to[k] - s->pK_from[k]);
        }
    }
    /* 5. the wrench estimate from the applied torque, aligned (as the 3-D step) */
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
    model_pose_force_estimate(s->q, s->qd, s->qdd, s->force_alignment ? s->tau_f : s->tau,
                              s->pFe, fe_status);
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
    /* 7. saturation and rate limit, 8. finite checks */
    for (i = 0; i < STEP_N; ++i) {
        STEP_REAL x = s->tau_cmd[i], lim = s->torque_limits[i], p, d;
        if (!isfinite(x)) {
            code = STEP_CODE(FAULT_TORQUE_NONFINITE);
            joint = i;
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
    for (i = 0; i < 6; ++i) {
        if (!isfinite(s->pFe[i])) {
            code = STEP_CODE(FAULT_TORQUE_NONFINITE);
            goto fault;
        }
    }
    s->saturated = sat;
    s->rate_limited = rl;
    s->applied = 1;
    return pose_out(s, tau_out, Fe_out);
fault:
    latch(s, code, joint);
    for (i = 0; i < 6; ++i) {
        s->pFe[i] = STEP_LIT(0.0);
    }
    return pose_out(s, tau_out, Fe_out);
}

#endif /* STEP_POSE */
