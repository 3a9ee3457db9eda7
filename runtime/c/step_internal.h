/* step_internal.h -- what the parts of the hand-written C control step core share (C99).
 *
 * The core is split by job into these hand-written files (runtime/c/), which the generator
 * pastes verbatim, in this order, into every generated <arm>_step.c, one translation unit
 * (derive.backends.cstep.CORE_PARTS / POSE_PARTS; each between "BEGIN <file>" and
 * "END <file>"; the file's header names each part with its sha256):
 *   step_internal.h   this file: the scalar's libm, constants, the private functions' list
 *   step_filters.c    Butterworth low-passes, the force-alignment filter, float helpers
 *   step_gains.c      the gain checks (3x3, 6x6: Cholesky), setting and blending
 *   step_state.c      init, reset, the fault latch, eq. 29's object, get
 *   step_unified.c    the unified strategy (RLS; STEP_NO_UNIFIED compiles it out)
 *   step_estimate.c   the input checks and the encoder estimators (eqs.)
 *   step_friction.c   the Coulomb-friction compensation laws (runtime/friction.py)
 *   step_core.c       the 3-D step: eq. 8, the force estimate, contact, eq. 29, limits
 *   step_posture.c    the pose space's null-space posture task (STEP_POSE only)
 *   step_pose.c       the pose space's init, gains and step (STEP_POSE only)
 *
 * The Python runtime (runtime/controller.py, estimation.py, unified.py, pose.py) is the
 * normative implementation; the core follows it operation for operation, and the parity
 * tests (tests/test_runtime_cstep.py, test_runtime_cpose.py, test_c_float.py,
 * test_runtime_fuzz.py, ...) hold it to the Python step to rounding, fault for fault.
 *
 * Before the parts, the generated file defines the parameters of runtime/c/step_core.h and:
 *   STEP_FLOAT          1 for a float build (no tanf, float literals, float libm)
 *   STEP_LIT(x)         the literal x in STEP_REAL (x##f for float)
 *   STEP_MAIN           the name of the step function (<arm>_step)
 *   STEP_CODE(x)        the arm's macro <ARM>_##x: fault codes, configuration codes, ...
 *   STEP_PSD_TOL        tolerance of the semidefinite gain check
 *   STEP_GLUE           the storage class of the glue functions (static)
 *   STEP_PRIVATE        the storage class of the functions the parts share (static)
 * and the glue functions, the only place the arm's model is reached (static, so the
 * compiler inlines them: no function pointers, the same code as a hand-expanded step):
 *   model_force_estimate(space, q, qd, qdd, tau, Fe, status)
 *   model_impedance_torque(space, q, qd, qdd, X0, Xd0, Xdd0, M, B, K, tau)
 *   model_motion(space, q, qd, X, J, jdqd)     (fk, Jacobian, Jdot*qd; eq. 29 / unified)
 *   model_inertia(q, I)                         (the unified strategy)
 *   check_config(cfg)                           (the configuration rule table's rows)
 * After them, the generated file defines check_config, the defaults and the messages.
 *
 * Options (#if only): STEP_NO_UNIFIED, STEP_NO_ERROR_ZEROING, STEP_NO_FRICTION_LAWS (from
 * <ARM>_STEP_NO_...);
 * a task space left out (<ARM>_STEP_NO_<SPACE>) is the glue's business.
 *
 * Compiled on its own (no STEP_N defined), every part includes this file, and this file
 * step_core_example.h, an example instance: 3 joints, external model and rule functions,
 * the real fault and configuration codes, the pose space, double or (-DSTEP_FLOAT=1)
 * float; the shared functions then have external linkage (STEP_PRIVATE empty).
 * tests/test_step_core.py compiles every part so, with -std=c99 -Wall -Wextra -pedantic
 * -Werror, in every option combination.
 */
#ifndef STEP_INTERNAL_H
#define STEP_INTERNAL_H
#ifndef STEP_N
#include "step_core_example.h"   /* compiled on its own: the example instance (not copied) */
#endif

#include <math.h>

typedef STEP_NAME(state) step_state;
typedef STEP_NAME(config) step_config;
typedef STEP_NAME(unified) step_unified;
typedef STEP_NAME(status) step_status;

#if STEP_FLOAT
#define S_SQRT sqrtf
#define S_FABS fabsf
#define S_EXP expf
#define S_CEIL ceilf
#define S_TAN tan_open         /* step_filters.c: no tanf */
#define S_TANH tanhf
#else
#define S_SQRT sqrt
#define S_FABS fabs
#define S_EXP exp
#define S_CEIL ceil
#define S_TAN tan
#define S_TANH tanh
#endif
#define PI_ STEP_LIT(3.141592653589793)
#define V_FLUSH_ STEP_LIT(1e-12)
#define LIM_ STEP_CODE(STEP_INPUT_LIMIT)
#if STEP_N > 64
#define BIT_(i) ((i) < 64 ? 1ULL << (i) : 0ULL)     /* status bits: the first 64 joints */
#else
#define BIT_(i) (1ULL << (i))
#endif

/* the configuration rules (runtime/config_rules.py CONFIG_RULES, written by the generator) */
STEP_GLUE int check_config(const step_config *cfg);

/* One step's gains (3-D: 3x3, pose: 6x6, n entries each), the blend's start and target. */
typedef struct {
    STEP_REAL *M, *B, *K, *M_from, *B_from, *K_from, *M_to, *B_to, *K_to;
    int n;
} step_gains;

/* public functions one part calls in another (declared by <arm>_step.h as well) */
void STEP_NAME(reset)(step_state *s);
int STEP_NAME(set_impedance)(step_state *s, const STEP_REAL M[9], const STEP_REAL B[9],
                             const STEP_REAL K[9]);
/* step_filters.c */
STEP_PRIVATE long long ceil_count(STEP_REAL x);
STEP_PRIVATE void butter2(STEP_REAL fc, STEP_REAL fs, STEP_REAL c[5]);
STEP_PRIVATE const STEP_REAL *aligned_torque(step_state *s, const STEP_REAL *tau);
/* step_gains.c */
STEP_PRIVATE int check_gains(const STEP_REAL M[9], const STEP_REAL B[9], const STEP_REAL K[9]);
#if !defined(STEP_NO_UNIFIED) || defined(STEP_POSE)
STEP_PRIVATE int chol_in_place(STEP_REAL *A, int n);
#endif
#if defined(STEP_POSE)
STEP_PRIVATE int check_gains6(const STEP_REAL M[36], const STEP_REAL B[36], const STEP_REAL K[36]);
#endif
STEP_PRIVATE void gains_set(step_state *s, const step_gains *g, const STEP_REAL *M,
                            const STEP_REAL *B, const STEP_REAL *K);
STEP_PRIVATE void gains_blend(step_state *s, const step_gains *g, STEP_REAL t);
/* step_state.c */
STEP_PRIVATE void latch(step_state *s, int code, int joint);
STEP_PRIVATE void init_state(step_state *s, const step_config *cfg);
STEP_PRIVATE int step_out(const step_state *s, STEP_REAL *tau_out, STEP_REAL *Fe_out,
                          const STEP_REAL *Fe, int m);
/* step_estimate.c */
STEP_PRIVATE int check_inputs(step_state *s, STEP_REAL t, long long now_ticks,
                              const long long counts[STEP_N], const long long edge_ticks[STEP_N],
                              const long long prev_edge_ticks[STEP_N]);
STEP_PRIVATE int estimate(step_state *s, long long now, const long long counts[STEP_N],
                          const long long edges[STEP_N], const long long prev_edges[STEP_N]);
/* step_friction.c: the force estimate's torque, the law in the command */
#if !defined(STEP_NO_FRICTION_LAWS)
STEP_PRIVATE void friction_init(step_state *s, const step_config *cfg);
STEP_PRIVATE void friction_reset(step_state *s);
STEP_PRIVATE const STEP_REAL *friction_torque(step_state *s);
STEP_PRIVATE void friction_apply(step_state *s);
#else
#define friction_torque(s) aligned_torque((s), (s)->tau)
#endif
/* step_core.c */
STEP_PRIVATE int limit_torque(step_state *s, int *joint, const STEP_REAL *Fe, int m);
#if !defined(STEP_NO_UNIFIED)
/* step_unified.c */
STEP_PRIVATE void u_reset(step_state *s);
STEP_PRIVATE void u_gains(step_state *s);
STEP_PRIVATE int u_step(step_state *s);
#endif
#if defined(STEP_POSE)
/* step_posture.c */
STEP_PRIVATE void posture_update(step_state *s);
STEP_PRIVATE void posture_task_qdd(step_state *s);
STEP_PRIVATE void posture_add_torque(step_state *s);
#endif

#endif /* STEP_INTERNAL_H */
