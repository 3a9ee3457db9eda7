/* Input ring-buffer layout shared by the benchmark harnesses (bench/run.py writes it).
 * One state of an n-joint arm = a block of 4 n + 39 doubles:
 *   q[n] qd[n] qdd[n] X0[3] Xd0[3] Xdd0[3] M[9] B[9] K[9] tau[n] Fe[3]
 * Matrices are row-major, as in the generated API.
 *
 * The STATE_*(n) macros take the joint count as an expression, so a harness can use a
 * joint count read at run time (bench_pinocchio.cpp: one build for every arm). With
 * -DNJ=<n> (bench_generated.c, built per arm) the OFF_* / STATE_LEN / OUT_MAX constants
 * are those macros at n = NJ. */
#ifndef BENCH_STATE_H
#define BENCH_STATE_H

#define STATE_OFF_Q(n)    0
#define STATE_OFF_QD(n)   (n)
#define STATE_OFF_QDD(n)  (2 * (n))
#define STATE_OFF_X0(n)   (3 * (n))
#define STATE_OFF_XD0(n)  (3 * (n) + 3)
#define STATE_OFF_XDD0(n) (3 * (n) + 6)
#define STATE_OFF_M(n)    (3 * (n) + 9)
#define STATE_OFF_B(n)    (3 * (n) + 18)
#define STATE_OFF_K(n)    (3 * (n) + 27)
#define STATE_OFF_TAU(n)  (3 * (n) + 36)
#define STATE_OFF_FE(n)   (4 * (n) + 36)
#define STATE_LEN_N(n)    (4 * (n) + 39)

/* Largest output of any benchmarked function: I is n x n, J is 3 x n, Fe + status = 5. */
#define STATE_MAX2_(a, b) ((a) > (b) ? (a) : (b))
#define STATE_OUT_MAX(n)  STATE_MAX2_(STATE_MAX2_((n) * (n), 3 * (n)), 5)

#ifdef NJ
#define OFF_Q     STATE_OFF_Q(NJ)
#define OFF_QD    STATE_OFF_QD(NJ)
#define OFF_QDD   STATE_OFF_QDD(NJ)
#define OFF_X0    STATE_OFF_X0(NJ)
#define OFF_XD0   STATE_OFF_XD0(NJ)
#define OFF_XDD0  STATE_OFF_XDD0(NJ)
#define OFF_M     STATE_OFF_M(NJ)
#define OFF_B     STATE_OFF_B(NJ)
#define OFF_K     STATE_OFF_K(NJ)
#define OFF_TAU   STATE_OFF_TAU(NJ)
#define OFF_FE    STATE_OFF_FE(NJ)
#define STATE_LEN STATE_LEN_N(NJ)
#define OUT_MAX   STATE_OUT_MAX(NJ)
#endif

#endif
