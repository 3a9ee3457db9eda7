/* step_gains.c -- the step's gains: the rules M, K positive definite and B
 * semidefinite (3x3), setting new gains and blending to them (3-D and pose).
 * Part of the hand-written C step core (C99); the parts, their order and their parameters:
 * runtime/c/step_internal.h. */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
#endif

/* The symmetric part S of the row-major n x n A, as the Python checks form it (halves:
 * 0.5 A + 0.5 A^T, runtime.config.definite; else 0.5 (A + A^T), runtime.pose._definite6),
 * and its largest |entry| (the scale); -1 if an entry of A is not finite. */
static STEP_REAL sym_part(const STEP_REAL *A, int n, int halves, STEP_REAL *S)
{
    STEP_REAL scale = STEP_LIT(0.0);
    int r, c;
    for (r = 0; r < n * n; ++r) {
        if (!(A[r] - A[r] == STEP_LIT(0.0))) {
            return -STEP_LIT(1.0);
        }
    }
    for (r = 0; r < n; ++r) {
        for (c = 0; c < n; ++c) {
            STEP_REAL x = halves ? STEP_LIT(0.5) * A[n * r + c] + STEP_LIT(0.5) * A[n * c + r]
                                 : STEP_LIT(0.5) * (A[n * r + c] + A[n * c + r]);
            S[n * r + c] = x;
            if (S_FABS(x) > scale) {
                scale = S_FABS(x);
            }
        }
    }
    return scale;
}

/* Whether the symmetric part of the row-major 3x3 A is positive definite (strict) or
 * semidefinite: runtime.config.definite, operation for operation. Every entry must be
 * finite; the symmetric part is scaled by its largest |entry|; definite: the leading
 * principal minors are > 0; semidefinite: all seven principal minors are >= -STEP_PSD_TOL. */
static int definite(const STEP_REAL *A, int strict)
{
    STEP_REAL s[9], scale, a, b, c, d, e, f, m_ad, det, tol;
    scale = sym_part(A, 3, 1, s);
    if (scale < STEP_LIT(0.0)) {
        return 0;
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

#if !defined(STEP_NO_UNIFIED) || defined(STEP_POSE)
/* In-place Cholesky (lower triangle) of the row-major n x n A; 0 if not positive definite
 * (runtime.linalg.cholesky_in_place). */
STEP_PRIVATE int chol_in_place(STEP_REAL *A, int n)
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

#endif

#if defined(STEP_POSE)
/* Whether the symmetric part of the row-major 6x6 A is positive definite (strict) or
 * semidefinite (runtime.pose._definite6): finite entries, Cholesky of the part scaled by
 * its largest |entry| (semidefinite: with 6 STEP_PSD_TOL added to the diagonal). */
static int definite6(const STEP_REAL A[36], int strict)
{
    STEP_REAL S[36], scale;
    int r;
    scale = sym_part(A, 6, 0, S);
    if (scale < STEP_LIT(0.0)) {
        return 0;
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
    return chol_in_place(S, 6);
}

#endif

/* The gain rules of runtime/config_rules.py GAIN_RULES, in its order: M and K positive definite,
 * B positive semidefinite (derive.backends.cstep refuses a table that says otherwise), by
 * the test `definite_n` of the gains' size. */
static int check_gains_by(int (*definite_n)(const STEP_REAL *, int), const STEP_REAL *M,
                          const STEP_REAL *B, const STEP_REAL *K)
{
    if (!definite_n(M, 1)) {
        return STEP_CODE(CONFIG_M);
    }
    if (!definite_n(K, 1)) {
        return STEP_CODE(CONFIG_K);
    }
    if (!definite_n(B, 0)) {
        return STEP_CODE(CONFIG_B);
    }
    return STEP_CODE(CONFIG_OK);
}

STEP_PRIVATE int check_gains(const STEP_REAL M[9], const STEP_REAL B[9], const STEP_REAL K[9])
{
    return check_gains_by(definite, M, B, K);
}

#if defined(STEP_POSE)
STEP_PRIVATE int check_gains6(const STEP_REAL M[36], const STEP_REAL B[36], const STEP_REAL K[36])
{
    return check_gains_by(definite6, M, B, K);
}
#endif

/* A new target for the gains g: at once (blend_time 0) or blended from the present gains
 * over blend_time, starting at the next step (set_impedance, pose_set_impedance). */
STEP_PRIVATE void gains_set(step_state *s, const step_gains *g, const STEP_REAL *M,
                            const STEP_REAL *B, const STEP_REAL *K)
{
    int k;
    for (k = 0; k < g->n; ++k) {
        g->M_from[k] = g->M[k];
        g->B_from[k] = g->B[k];
        g->K_from[k] = g->K[k];
        g->M_to[k] = M[k];
        g->B_to[k] = B[k];
        g->K_to[k] = K[k];
    }
    if (s->blend_time == STEP_LIT(0.0)) {
        for (k = 0; k < g->n; ++k) {
            g->M[k] = M[k];
            g->B[k] = B[k];
            g->K[k] = K[k];
        }
        s->blending = s->blend_pending = 0;
    } else {
        s->blend_pending = 1;
    }
}

/* Gain blending (step 4 of both steps): linear from the gains at the blend's first step
 * (time t0) to the target, reached at t0 + blend_time. */
STEP_PRIVATE void gains_blend(step_state *s, const step_gains *g, STEP_REAL t)
{
    STEP_REAL a;
    int k;
    if (s->blend_pending) {
        s->blend_pending = 0;
        s->blending = 1;
        s->blend_t0 = t;
    }
    if (!s->blending) {
        return;
    }
    a = (t - s->blend_t0) / s->blend_time;
    if (a >= STEP_LIT(1.0)) {
        a = STEP_LIT(1.0);
        s->blending = 0;
    } else if (a < STEP_LIT(0.0)) {
        a = STEP_LIT(0.0);
    }
    for (k = 0; k < g->n; ++k) {
        g->M[k] = g->M_from[k] + a * (g->M_to[k] - g->M_from[k]);
        g->B[k] = g->B_from[k] + a * (g->B_to[k] - g->B_from[k]);
        g->K[k] = g->K_from[k] + a * (g->K_to[k] - g->K_from[k]);
    }
}

int STEP_NAME(set_impedance)(step_state *s, const STEP_REAL M[9],
                                    const STEP_REAL B[9], const STEP_REAL K[9])
{
    step_gains g = { s->M, s->B, s->K, s->M_from, s->B_from, s->K_from, s->M_to, s->B_to, s->K_to, 9 };
    int rc = check_gains(M, B, K);
    if (rc == STEP_CODE(CONFIG_OK)) {
        gains_set(s, &g, M, B, K);
    }
    return rc;
}
