/* step_posture.c -- the pose space's null-space posture task (runtime/nullspace.py
 * Posture, operation for operation): the factorisations of I(q) and J I^-1 J^T, the task's
 * part of the acceleration feedback and the posture torque N^T tau_0.
 * Part of the hand-written C step core (C99); the parts, their order and their parameters:
 * runtime/c/step_internal.h. */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
#endif
#if defined(STEP_POSE)

/* out = (L L^T)^-1 b for a factor from chol_in_place; b and out may be the same array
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

/* Factorise I(q) and J I^-1 J^T (runtime.nullspace.Posture.update); sets posture_ok. */
STEP_PRIVATE void posture_update(step_state *s)
{
    const int n = STEP_N;
    int k, c, r;
    STEP_REAL tr = STEP_LIT(0.0);
    s->posture_ok = 0;
    model_pose_inertia(s->q, s->pI);
    if (!chol_in_place(s->pI, n)) {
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
    s->posture_ok = chol_in_place(s->pG, 6);
}

/* out = B^T (J I^-1 J^T)^-1 A v for the 6 x n A and B (row-major): the step both posture
 * products share (pa holds the 6-vector). */
static void posture_project(step_state *s, const STEP_REAL *A, const STEP_REAL *B,
                            const STEP_REAL *v, STEP_REAL *out)
{
    const int n = STEP_N;
    int r, c, k;
    for (r = 0; r < 6; ++r) {
        STEP_REAL x = STEP_LIT(0.0);
        for (c = 0; c < n; ++c) {
            x += A[n * r + c] * v[c];
        }
        s->pa[r] = x;
    }
    pose_solve(s->pG, 6, s->pa, s->pa);
    for (c = 0; c < n; ++c) {
        STEP_REAL x = STEP_LIT(0.0);
        for (k = 0; k < 6; ++k) {
            x += B[n * k + c] * s->pa[k];
        }
        out[c] = x;
    }
}

/* qdd_t = Jbar J qdd = I^-1 J^T Lambda J qdd (0 where the factorisation failed). */
STEP_PRIVATE void posture_task_qdd(step_state *s)
{
    int c;
    if (!s->posture_ok) {
        for (c = 0; c < STEP_N; ++c) {
            s->pqdd_t[c] = STEP_LIT(0.0);
        }
        return;
    }
    posture_project(s, s->pJ, s->pY, s->qdd, s->pqdd_t);
}

/* tau += N^T tau_0, tau_0 = -K_n (q - q_null) - B_n qd (Posture.add_torque):
 * N^T tau_0 = tau_0 - J^T Lambda J I^-1 tau_0. */
STEP_PRIVATE void posture_add_torque(step_state *s)
{
    int i;
    if (!s->posture_ok || !s->q_null_set) {
        return;
    }
    for (i = 0; i < STEP_N; ++i) {
        s->pt0[i] = -s->nK[i] * (s->q[i] - s->q_null[i]) - s->nB[i] * s->qd[i];
    }
    posture_project(s, s->pY, s->pJ, s->pt0, s->pv);
    for (i = 0; i < STEP_N; ++i) {
        s->tau_cmd[i] += s->pt0[i] - s->pv[i];
    }
}

#endif /* STEP_POSE */
