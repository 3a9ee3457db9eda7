/* step_core_example.h -- the example instance of the step core, for compiling
 * every part of the core (runtime/c/step_internal.h) on its own (lint, tests/test_step_core.py):
 * 3 joints, double or (-DSTEP_FLOAT=1) float, the pose space (unless -DSTEP_NO_POSE), the
 * model and the rule table as external functions, the real fault and configuration codes.
 * Not copied into generated files: a generated <arm>_step.c defines these parameters from
 * the arm instead (templates/runtime/step.c.j2).
 */
#ifndef STEP_CORE_EXAMPLE_H
#define STEP_CORE_EXAMPLE_H
#include <stddef.h>
#define STEP_N 3
#ifndef STEP_FLOAT
#define STEP_FLOAT 0
#endif
#if STEP_FLOAT
#define STEP_REAL float
#define STEP_LIT(x) x##f
#else
#define STEP_REAL double
#define STEP_LIT(x) x
#endif
#define STEP_NAME(x) step_core_##x
#define STEP_MAIN step_core_step
#define STEP_CODE(x) STEP_CORE_##x
#define STEP_GLUE extern
#ifndef STEP_PRIVATE
#define STEP_PRIVATE    /* the parts' shared functions: external when compiled alone */
#endif
#ifndef STEP_NO_POSE
#define STEP_POSE                   /* the pose space (runtime/c/step_posture.c, step_pose.c) */
#define STEP_SPACE_POSE 3
#define STEP_ROT_TOL STEP_LIT(1e-6)
#endif
#define STEP_PSD_TOL STEP_LIT(1e-12)
#define STEP_CORE_STEP_INPUT_LIMIT 4611686018427387903LL
/* the codes of runtime/faults.py and runtime/config_rules.py (tests/test_step_core.py checks) */
enum {
    STEP_CORE_FAULT_NONE = 0, STEP_CORE_FAULT_INPUT_NONFINITE = 1,
    STEP_CORE_FAULT_CLOCK_BACKWARDS = 2, STEP_CORE_FAULT_EDGE_BACKWARDS = 3,
    STEP_CORE_FAULT_EDGE_IN_FUTURE = 4, STEP_CORE_FAULT_COUNT_WITHOUT_EDGE = 5,
    STEP_CORE_FAULT_ENCODER_JUMP = 6, STEP_CORE_FAULT_REFERENCE_NONFINITE = 7,
    STEP_CORE_FAULT_TORQUE_NONFINITE = 8, STEP_CORE_FAULT_EXTERNAL = 9,
    STEP_CORE_FAULT_INPUT_RANGE = 10, STEP_CORE_FAULT_INPUT_INVALID = 11,
    STEP_CORE_FAULT_ESTIMATE_NONFINITE = 14, STEP_CORE_FAULT_CLOCK_STALE = 15,
    STEP_CORE_CONFIG_OK = 0, STEP_CORE_CONFIG_MODE = 19, STEP_CORE_CONFIG_M = 22,
    STEP_CORE_CONFIG_K = 23, STEP_CORE_CONFIG_B = 24, STEP_CORE_CONFIG_SPACE = 13,
    STEP_CORE_CONFIG_X_HOLD = 25, STEP_CORE_CONFIG_Q_NULL = 26, STEP_CORE_CONFIG_NULLSPACE = 27,
    STEP_CORE_METHOD_PULSE_INTERVAL = 0, STEP_CORE_METHOD_DIFFERENCE = 1,
    STEP_CORE_METHOD_SINGLE_INTERVAL = 2, STEP_CORE_MODE_IMPEDANCE = 0,
    STEP_CORE_MODE_ERROR_ZEROING = 1, STEP_CORE_CONFIG_FRICTION = 28,
    STEP_CORE_CONFIG_FRICTION_VELOCITY = 29, STEP_CORE_CONFIG_FRICTION_RATIO = 30,
    STEP_CORE_FRICTION_MODEL = 0, STEP_CORE_FRICTION_SIGN = 1, STEP_CORE_FRICTION_NONE = 2,
    STEP_CORE_FRICTION_DEADBAND = 3, STEP_CORE_FRICTION_TANH = 4, STEP_CORE_FRICTION_HYBRID = 5
};
#include "step_core.h"
extern void model_force_estimate(int space, const STEP_REAL q[STEP_N], const STEP_REAL qd[STEP_N],
                                 const STEP_REAL qdd[STEP_N], const STEP_REAL tau[STEP_N],
                                 STEP_REAL Fe[3], STEP_REAL status[2]);
extern void model_impedance_torque(int space, const STEP_REAL q[STEP_N], const STEP_REAL qd[STEP_N],
                                   const STEP_REAL qdd[STEP_N], const STEP_REAL X0[3],
                                   const STEP_REAL Xd0[3], const STEP_REAL Xdd0[3],
                                   const STEP_REAL M[9], const STEP_REAL B[9], const STEP_REAL K[9],
                                   STEP_REAL tau[STEP_N]);
extern void model_motion(int space, const STEP_REAL q[STEP_N], const STEP_REAL qd[STEP_N],
                         STEP_REAL X[3], STEP_REAL J[3 * STEP_N], STEP_REAL jdqd[3]);
extern void model_inertia(const STEP_REAL q[STEP_N], STEP_REAL I[STEP_N * STEP_N]);
extern void model_coulomb(const STEP_REAL qd[STEP_N], STEP_REAL m[STEP_N]);
extern void model_nonlinear(const STEP_REAL q[STEP_N], const STEP_REAL qd[STEP_N],
                            STEP_REAL u[STEP_N]);
extern const STEP_REAL step_core_coulomb[STEP_N], step_core_viscous[STEP_N];
#define STEP_COULOMB step_core_coulomb
#define STEP_VISCOUS step_core_viscous
#if defined(STEP_POSE)
extern void model_pose_force_estimate(const STEP_REAL q[STEP_N], const STEP_REAL qd[STEP_N],
                                      const STEP_REAL qdd[STEP_N], const STEP_REAL tau[STEP_N],
                                      STEP_REAL Fe[6], STEP_REAL status[2]);
extern void model_pose_impedance_torque(const STEP_REAL q[STEP_N], const STEP_REAL qd[STEP_N],
                                        const STEP_REAL qdd[STEP_N], const STEP_REAL X0[12],
                                        const STEP_REAL Xd0[6], const STEP_REAL Xdd0[6],
                                        const STEP_REAL M[36], const STEP_REAL B[36],
                                        const STEP_REAL K[36], STEP_REAL tau[STEP_N]);
extern void model_pose_jacobian(const STEP_REAL q[STEP_N], STEP_REAL J[6 * STEP_N]);
extern void model_pose_inertia(const STEP_REAL q[STEP_N], STEP_REAL I[STEP_N * STEP_N]);
#endif

#endif /* STEP_CORE_EXAMPLE_H */
