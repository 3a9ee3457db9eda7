/* step_friction.c -- the Coulomb-friction compensation laws of both steps (runtime/friction.py
 * FrictionCompensation, operation for operation; the configuration's friction_law,
 * friction_velocity, friction_ratio). "model" (0) is the generated eq. 8's and force
 * estimate's Cr sgn(qd) (or tanh) as it is: nothing here runs. The others replace it:
 *   sign      Cr sgn(qd), the force estimate made consistent with it
 *   none      no compensation
 *   deadband  Cr sgn(qd) where |qd| > velocity, else 0
 *   tanh      Cr tanh(qd / velocity)
 *   hybrid    Cr sgn(qd) where |qd| > velocity, within the band the commanded direction
 *             Cr clip(u / (ratio Cr), -1, 1), u = tau_cmd - c(q, qd) - g(q) - Dv qd
 * and the force estimate reads the applied torque less the compensation it held, plus the
 * model's Coulomb term the generated estimate subtracts again. A law runs ("active") where
 * some joint has Cr > 0. STEP_NO_FRICTION_LAWS compiles this out (the paper's embedded
 * step: the law is "model", as check_config then requires).
 *
 * Glue (the generated file; the arm's model): model_coulomb(qd, m) = friction(qd) - Dv qd,
 * model_nonlinear(q, qd, u) = c(q, qd) + g(q), STEP_COULOMB (Cr[N], N*m) and STEP_VISCOUS
 * (Dv[N], N*m*s/rad).
 * Part of the hand-written C step core (C99); the parts, their order and their parameters:
 * runtime/c/step_internal.h. */
#ifndef STEP_INTERNAL_H
#include "step_internal.h"   /* compiled on its own (not copied) */
#endif
#if !defined(STEP_NO_FRICTION_LAWS)

STEP_PRIVATE void friction_init(step_state *s, const step_config *cfg)
{
    int i;
    s->fr_law = cfg->friction_law;
    s->fr_ratio = cfg->friction_ratio;
    s->fr_active = 0;
    for (i = 0; i < STEP_N; ++i) {
        STEP_REAL v = cfg->friction_velocity[i];
        /* 0: 4 counts per period (runtime.friction's default) */
        s->fr_v[i] = v != STEP_LIT(0.0) ? v : STEP_LIT(4.0) * STEP_LIT(2.0) * PI_
            / (STEP_REAL)cfg->counts_per_rev[i] / cfg->period;
        if (s->fr_law != STEP_CODE(FRICTION_MODEL) && STEP_COULOMB[i] > STEP_LIT(0.0)) {
            s->fr_active = 1;
        }
        s->fr_m[i] = s->fr_comp[i] = STEP_LIT(0.0);
    }
}

STEP_PRIVATE void friction_reset(step_state *s)
{
    int i;
    for (i = 0; i < STEP_N; ++i) {
        s->fr_comp[i] = STEP_LIT(0.0);
    }
}

/* The force estimate's torque (step 5 of both steps, FrictionCompensation.estimate_torque):
 * the applied torque less the compensation it held, aligned (force_alignment), plus the
 * model's Coulomb term at qd (kept in fr_m for friction_apply); without an active law the
 * applied torque, aligned. */
STEP_PRIVATE const STEP_REAL *friction_torque(step_state *s)
{
    STEP_REAL *out;
    int i;
    if (!s->fr_active) {
        return aligned_torque(s, s->tau);
    }
    for (i = 0; i < STEP_N; ++i) {
        s->fr_in[i] = s->tau[i] - s->fr_comp[i];
    }
    (void)aligned_torque(s, s->fr_in);
    out = s->force_alignment ? s->tau_f : s->fr_in;
    model_coulomb(s->qd, s->fr_m);
    for (i = 0; i < STEP_N; ++i) {
        out[i] += s->fr_m[i];
    }
    return out;
}

/* The law in the eq. 8 command tau_cmd (after the posture task and eq. 29, before the limits;
 * FrictionCompensation.apply): the model's Coulomb term replaced by the law's. */
STEP_PRIVATE void friction_apply(step_state *s)
{
    const STEP_REAL *Cr = STEP_COULOMB, *Dv = STEP_VISCOUS;
    int i, law = s->fr_law;
    if (!s->fr_active) {
        return;
    }
    if (law == STEP_CODE(FRICTION_HYBRID)) {
        model_nonlinear(s->q, s->qd, s->fr_u);
    }
    for (i = 0; i < STEP_N; ++i) {
        STEP_REAL c = Cr[i], v = s->qd[i], vb = s->fr_v[i], f;
        if (c == STEP_LIT(0.0)) {
            s->fr_comp[i] = STEP_LIT(0.0);
            continue;
        }
        if (law == STEP_CODE(FRICTION_SIGN)) {
            f = c * (STEP_REAL)((v > STEP_LIT(0.0)) - (v < STEP_LIT(0.0)));
        } else if (law == STEP_CODE(FRICTION_NONE)) {
            f = STEP_LIT(0.0);
        } else if (law == STEP_CODE(FRICTION_TANH)) {
            f = c * S_TANH(v / vb);
        } else if (law == STEP_CODE(FRICTION_DEADBAND) || S_FABS(v) > vb) {
            f = c * (STEP_REAL)((v > vb) - (v < -vb));
        } else {                    /* hybrid, within the band: the commanded direction */
            f = (s->tau_cmd[i] - s->fr_u[i] - Dv[i] * v) / s->fr_ratio;
            f = f > c ? c : (f < -c ? -c : f);
        }
        s->tau_cmd[i] += f - s->fr_m[i];
        s->fr_comp[i] = f;
    }
}

#endif /* STEP_NO_FRICTION_LAWS */
