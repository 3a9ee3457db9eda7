/* step_core.h -- the types of the hand-written C control step core (runtime/c/step_core.c).
 *
 * Hand-written C99, not a template. The generator copies this file verbatim into every
 * generated <arm>_step.h (between "BEGIN step_core.h" and "END step_core.h"), after the
 * arm's parameters below; a generated folder thus needs nothing of the source tree.
 *
 * Parameters (macros defined before this text; the generated header defines them):
 *   STEP_N                 the number of joints (>= 1)
 *   STEP_REAL              the scalar, float or double (<ARM>_REAL)
 *   STEP_NAME(x)           the public name of x: <arm>_step_##x (types and functions)
 *   STEP_NO_UNIFIED        defined: the unified strategy is compiled out (<ARM>_STEP_NO_UNIFIED)
 *   STEP_NO_ERROR_ZEROING  defined: eq. 29 is compiled out (<ARM>_STEP_NO_ERROR_ZEROING)
 *   STEP_NO_FRICTION_LAWS  defined: the friction laws but "model" are compiled out
 *                          (<ARM>_STEP_NO_FRICTION_LAWS; the paper's embedded step)
 *   STEP_POSE              defined: the pose space's state (runtime/c/step_pose.c), for an
 *                          arm generated with it, unless <ARM>_STEP_NO_POSE
 * Compiled on its own (tests/test_step_core.py), the parts set example values first.
 *
 * No include guard on purpose: this text is instantiated once per arm, inside that arm's
 * header guard. The config and status layouts are also described, field by field, by
 * derive.backends.cstep.CONFIG_FIELDS / STATUS_FIELDS (the ctypes binding and the defaults);
 * tests/test_step_core.py checks that both agree, offset by offset.
 */

/* The configuration, checked by <arm>_step_init against runtime/config_rules.py CONFIG_RULES. */
typedef struct {
    STEP_REAL period;           /* s, control period (paper: 0.0035) */
    STEP_REAL f_clock;          /* Hz, edge time-stamp clock (1e6) */
    STEP_REAL velocity_cutoff;  /* Hz, 0 < fc < 1/(2 period) */
    STEP_REAL accel_cutoff;     /* Hz, 0 < fc < 1/(2 period) */
    STEP_REAL decay_tau;        /* s, decay of an overdue pulse-interval estimate */
    STEP_REAL max_speed;        /* rad/s, larger count jumps are faults */
    STEP_REAL torque_rate_limit; /* N*m/s, > 0; HUGE_VAL (inf) = no limit */
    STEP_REAL blend_time;       /* s, gain blending; 0 = immediate */
    STEP_REAL torque_limits[STEP_N]; /* N*m, finite, > 0 */
    STEP_REAL offsets[STEP_N];  /* rad, q = count * angle_per_count + offset */
    long long counts_per_rev[STEP_N]; /* encoder counts per revolution, 1 .. 2^53 */
    int method;                 /* METHOD_PULSE_INTERVAL, _DIFFERENCE or _SINGLE_INTERVAL */
    int space;                  /* SPACE_* */
    int accel_feedback;         /* 0: the qdd term of eq. 8 is omitted */
    int allow_self_motion;      /* more than 3 joints: 1 accepts accel_feedback */
    int force_alignment;        /* 1: tau through the acceleration filter for Fe */
    STEP_REAL contact_on;       /* N, contact starts above this |Fe_i| */
    STEP_REAL contact_off;      /* N, contact ends below this |Fe_i| (< contact_on) */
    STEP_REAL onset_time;       /* s, |Fe_i| > contact_on this long starts contact */
    STEP_REAL release_time;     /* s, |Fe_i| < contact_off this long ends contact */
    int mode;                   /* MODE_IMPEDANCE (eq. 8) or MODE_ERROR_ZEROING (eq. 29) */
    STEP_REAL clock_min_advance; /* periods, [0, 1): least tick advance per step (0: none) */
    STEP_REAL clock_max_advance; /* periods, > 1: largest tick advance per step (inf: none) */
    int friction_law;           /* FRICTION_MODEL (0), _SIGN, _NONE, _DEADBAND, _TANH, _HYBRID (5) */
    STEP_REAL friction_velocity[STEP_N]; /* rad/s, > 0: the laws' rate band; 0: 4 counts per period */
    STEP_REAL friction_ratio;   /* (0, 1]: the hybrid law's share of the band */
} STEP_NAME(config);

/* Settings of the unified strategy (runtime.config_rules.UNIFIED_DEFAULTS; <arm>_step_unified_default). */
typedef struct {
    STEP_REAL window;           /* s of estimation after the contact's detection (> 0) */
    STEP_REAL forgetting;       /* RLS forgetting factor per step, (0, 1] */
    STEP_REAL confidence;       /* retune when sd(B) / B of the retune is below this (> 0) */
    int min_samples;            /* samples before a retune (>= 4) */
    STEP_REAL retune_change;    /* re-apply when M or B moves by more than this (relative, >= 0) */
    STEP_REAL B_min;            /* N*s/m, >= 0 */
    STEP_REAL compute_delay;    /* s, sample-to-torque delay of the loop (>= 0) */
    STEP_REAL phase_margin;     /* rad, [0, pi/2) */
    STEP_REAL prior_sd[4];      /* M' kg, B' N*s/m, K' N/m, c N (> 0) */
} STEP_NAME(unified);

/* Filled by <arm>_step_get. */
typedef struct {
    int fault;                  /* latched fault code (FAULT_*), 0 = none */
    int fault_joint;            /* joint of a per-joint fault, else -1 */
    int damped;                 /* 1: the force estimate's damping is active */
    STEP_REAL manipulability;   /* w of the force estimate (units of det J) */
    unsigned long long saturated; /* bit i: joint i at its torque limit */
    unsigned long long rate_limited; /* bit i: joint i rate limited */
    long long steps;            /* steps since init */
} STEP_NAME(status);

/* The state: caller-owned, opaque (use the functions of <arm>_step.h). */
typedef struct {
    /* derived constants */
    STEP_REAL T, inv_T, decay, dmax, blend_time;
    STEP_REAL apc[STEP_N], apc_fclock[STEP_N], half_apc_fclock[STEP_N], apc_over_T[STEP_N];
    STEP_REAL offsets[STEP_N], torque_limits[STEP_N];
    STEP_REAL bv[5], ba[5];     /* b0 b1 b2 a1 a2 of the two Butterworth low-passes */
    STEP_REAL tick_min, tick_max; /* the watchdog's bounds of now_ticks - now_prev (ticks) */
    long long max_counts[STEP_N];
    int method, space, accel_feedback, force_alignment, mode;
    /* estimator state */
    int started;
    int applied;                /* a torque has been output since start/reset: Fe is valid */
    long long now_prev;
    long long count_prev[STEP_N], edge_prev[STEP_N], ref_e2[STEP_N], ref_ticks[STEP_N];
    long long anchor_count[STEP_N], anchor_ticks[STEP_N];
    int ref_valid[STEP_N], dir[STEP_N];
    STEP_REAL interval[STEP_N], v_raw[STEP_N], v_prev[STEP_N];
    STEP_REAL zv1[STEP_N], zv2[STEP_N], za1[STEP_N], za2[STEP_N];
    STEP_REAL q[STEP_N], qd[STEP_N], qdd[STEP_N];
    /* controller state */
    STEP_REAL M[9], B[9], K[9], M_from[9], B_from[9], K_from[9], M_to[9], B_to[9], K_to[9];
    int blend_pending, blending;
    STEP_REAL blend_t0;
    STEP_REAL tau[STEP_N], tau_cmd[STEP_N], Fe[3], fe_manipulability;
    int fe_damped;
    /* force-estimate alignment: the applied torque through the acceleration filter */
    STEP_REAL zt1[STEP_N], zt2[STEP_N], tau_f[STEP_N];
    int tau_primed;
    /* contact detector (per task axis) */
    STEP_REAL contact_on, contact_off;
    int onset_steps, release_steps;
    int contact[3], above[3], below[3];
#if !defined(STEP_NO_ERROR_ZEROING)
    /* eq. 29: the known object (set by _step_set_object) */
    STEP_REAL Mo[9], Bo[9], Ko[9], X1[3], Xd1[3], Xdd1[3];
#endif
#if !defined(STEP_NO_UNIFIED) || !defined(STEP_NO_ERROR_ZEROING)
    /* the tool's task-space motion (eq. 29, the unified strategy) */
    STEP_REAL X[3], Xd[3], Xdd[3], J[3 * STEP_N], jdqd[3];
#endif
    int started_bits, released_bits;
    int unified;                /* 1: the unified strategy runs */
    STEP_REAL velocity_cutoff;
#if !defined(STEP_NO_UNIFIED)
    /* the unified strategy (runtime/unified.py), per task axis */
    int u_primed, u_min_samples, u_window_steps, u_retunes;
    STEP_REAL u_lam, u_confidence, u_change, u_B_min, u_loop_delay, u_budget, u_P0[4];
    STEP_REAL u_zx1[3], u_zx2[3], u_zv1[3], u_zv2[3], Xf[3], Xdf[3], Xd_raw[3];
    STEP_REAL u_theta[12], u_P[48], u_s2[3], u_Xc[3];
    int u_samples[3], u_retuned[3], u_critical[3];
    STEP_REAL u_M_free[3], u_B_free[3], u_K_free[3], u_M_use[3], u_B_use[3];
    STEP_REAL u_k_rel_sd[3], u_b_rel_sd[3], u_k_applied[3], u_B_max[3], u_object_used[9];
    STEP_REAL u_I[STEP_N * STEP_N], u_Y[STEP_N], u_M9[9], u_B9[9], u_K9[9];
#endif
#if defined(STEP_POSE)
    /* the pose space (runtime/c/step_pose.c): 6x6 gains, the wrench and the posture task */
    STEP_REAL pM[36], pB[36], pK[36], pM_from[36], pB_from[36], pK_from[36];
    STEP_REAL pM_to[36], pB_to[36], pK_to[36], pFe[6];
    STEP_REAL pJ[6 * STEP_N], pI[STEP_N * STEP_N], pY[6 * STEP_N], pG[36], pa[6];
    STEP_REAL pv[STEP_N], pqdd_t[STEP_N], pt0[STEP_N], nK[STEP_N], nB[STEP_N], q_null[STEP_N];
    int posture, q_null_set, posture_ok;
#endif
#if !defined(STEP_NO_FRICTION_LAWS)
    /* the friction law (runtime/friction.py; runtime/c/step_friction.c): settings, the model's
     * Coulomb term at qd, the compensation in this step's torque, scratch */
    int fr_law, fr_active;
    STEP_REAL fr_ratio, fr_v[STEP_N], fr_m[STEP_N], fr_comp[STEP_N], fr_u[STEP_N], fr_in[STEP_N];
#endif
    int fault, fault_joint;
    unsigned long long saturated, rate_limited;
    long long steps;
} STEP_NAME(state);
