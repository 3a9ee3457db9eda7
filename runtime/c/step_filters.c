/* step_filters.c -- the step's filters: the 2nd-order Butterworth low-passes of
 * the estimators, the force-alignment filter of the applied torque, and the float helpers.
 * Part of the hand-written C step core (C99); the parts, their order and their parameters:
 * runtime/c/step_internal.h. */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
#endif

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
STEP_PRIVATE long long ceil_count(float x)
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
STEP_PRIVATE long long ceil_count(STEP_REAL x)
{
    return (long long)S_CEIL(x);
}
#endif

STEP_PRIVATE void butter2(STEP_REAL fc, STEP_REAL fs, STEP_REAL c[5])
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

/* The force estimate's torque (step 5 of both steps): tau, the torque applied during the
 * last period (less a friction law's compensation: step_friction.c), aligned with the
 * estimated acceleration (force_alignment) by the same filter, primed with the first
 * applied torque; else tau itself. */
STEP_PRIVATE const STEP_REAL *aligned_torque(step_state *s, const STEP_REAL *tau)
{
    int i;
    if (!s->force_alignment) {
        return tau;
    }
    if (s->applied && !s->tau_primed) {
        for (i = 0; i < STEP_N; ++i) {
            s->zt1[i] = tau[i] * (STEP_LIT(1.0) - s->ba[0]);
            s->zt2[i] = tau[i] * (s->ba[2] - s->ba[4]);
        }
        s->tau_primed = 1;
    }
    for (i = 0; i < STEP_N; ++i) {
        STEP_REAL x = tau[i];
        STEP_REAL y = s->ba[0] * x + s->zt1[i];
        s->zt1[i] = s->ba[1] * x - s->ba[3] * y + s->zt2[i];
        s->zt2[i] = s->ba[2] * x - s->ba[4] * y;
        s->tau_f[i] = y;
    }
    return s->tau_f;
}
